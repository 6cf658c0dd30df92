"""One scenario end to end: build the co-simulation of the two FMUs, run it, measure it.

``run_scenario`` returns the recorded arrays and a ``RunSummary`` (the per-run record of
summary.json); ``save_run`` writes result.csv and run.json (scenario, parameters, versions,
metrics) next to each other.
"""
from __future__ import annotations

import json
import math
import platform
import sys
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import List, Optional

import numpy as np
from fmpy.util import write_csv

from controller.law import Mode
from plant.kinematics import inverse_kinematics
from plant.params import PHI0_RAD, ArmParameters

from .fmu import load
from .master import Component, Connection, Coupling, Master, RunResult
from .scenario import Scenario
from .sources import DisturbanceSource, ReferenceSource, SensorNoise

ROOT = Path(__file__).resolve().parent.parent
FMU_DIR = ROOT / "fmus" / "build"
PLANT_FMU, CONTROLLER_FMU = "ThreeLinkArm.fmu", "AfcaflController.fmu"
DIVERGENCE_BOUND_M = 0.5   # a tip this far from its reference has diverged
SIGNALS = ("q", "qd", "qdd", "tau")
ORDER = ("reference", "noise", "controller", "disturbance", "plant")  # loose: Gauss-Seidel
RECORD = (["plant.x", "plant.y", "controller.x_ref", "controller.y_ref"]
          + [f"plant.q[{i}]" for i in (1, 2, 3)] + [f"controller.I[{i}]" for i in (1, 2, 3)]
          + [f"controller.IN[{i}]" for i in (1, 2, 3)]
          + [f"controller.Td_est[{i}]" for i in (1, 2, 3)]
          + [f"plant.tau_d[{i}]" for i in (1, 2, 3)] + ["plant.F_tip[1]", "plant.F_tip[2]"])


@dataclass
class RunSummary:
    """What summary.json keeps of a run (units in the names)."""

    scenario: str
    controller: str
    coupling: str
    step_s: float
    max_error_mm: Optional[float]
    rms_error_mm: Optional[float]
    diverged: bool
    diverged_at_s: Optional[float]
    IN_min: List[float]
    IN_max: List[float]
    mode: str = ""
    run_id: str = ""
    reason: str = ""
    steps: int = 0
    wall_s: float = 0.0
    loop_iterations: int = 0
    residual_evaluations: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


class TrackingMonitor:
    """Tracking error |tip - reference| and IN ranges at every communication point; ends
    the run when the error passes the divergence bound. The reference is the one the
    controller was given (its inputs x_ref, y_ref)."""

    reads = ("plant.x", "plant.y", "controller.x_ref", "controller.y_ref",
             "controller.IN[1]", "controller.IN[2]", "controller.IN[3]")

    def __init__(self, bound_m: float = DIVERGENCE_BOUND_M):
        self.bound_m = bound_m
        self.max_m, self.sum_sq, self.count = 0.0, 0.0, 0
        self.in_min = [math.inf] * 3
        self.in_max = [-math.inf] * 3

    def update(self, clock, values) -> Optional[str]:
        x, y, x_ref, y_ref, in1, in2, in3 = values
        err = math.hypot(x - x_ref, y - y_ref)
        if not math.isfinite(err):
            return "non-finite tip position"
        if err > self.max_m:
            self.max_m = err
        self.sum_sq += err * err
        self.count += 1
        lo, hi = self.in_min, self.in_max  # written out: this runs at every point
        if in1 < lo[0]:
            lo[0] = in1
        if in1 > hi[0]:
            hi[0] = in1
        if in2 < lo[1]:
            lo[1] = in2
        if in2 > hi[1]:
            hi[1] = in2
        if in3 < lo[2]:
            lo[2] = in3
        if in3 > hi[2]:
            hi[2] = in3
        if err > self.bound_m:
            return f"tracking error {err * 1e3:.4g} mm exceeds the {self.bound_m * 1e3:g} mm bound"
        return None

    @property
    def rms_m(self) -> float:
        return math.sqrt(self.sum_sq / self.count) if self.count else math.nan


def scenario_start_q(scenario: Scenario) -> tuple:
    """q0 that puts the tip on the trajectory's start with phi = phi0 (elbow up)."""
    start = scenario.make_trajectory().at(0.0)
    p = dict(scenario.plant_parameters)
    lengths = tuple(p.get(f"l[{i}]", ArmParameters().lengths_m[i - 1]) for i in (1, 2, 3))
    phi0 = scenario.controller_parameters.get("phi0", PHI0_RAD)
    return tuple(inverse_kinematics((start.x, start.y), phi0, ArmParameters(lengths_m=lengths)))


def build_master(scenario: Scenario, fmu_dir: Path = FMU_DIR, pool=None) -> Master:
    plant_params = dict(scenario.plant_parameters)
    if not any(k.startswith("q0[") for k in plant_params):
        plant_params.update({f"q0[{i + 1}]": v for i, v in enumerate(scenario_start_q(scenario))})
    controller_params = {"mode": Mode.from_label(scenario.controller).value,
                         **dict(scenario.controller_parameters)}
    components = [Component("plant", str(Path(fmu_dir) / PLANT_FMU), plant_params),
                  Component("controller", str(Path(fmu_dir) / CONTROLLER_FMU), controller_params)]
    noisy = {s: sd for s, sd in scenario.noise.items() if sd > 0}
    connections = [Connection(f"plant.{s}[{i}]", f"controller.{s}[{i}]")
                   for s in SIGNALS if s not in noisy for i in (1, 2, 3)]
    connections += [Connection(f"controller.I[{i}]", f"plant.I[{i}]") for i in (1, 2, 3)]
    sources = [ReferenceSource(scenario.make_trajectory()),
               DisturbanceSource(scenario.make_disturbance())]
    if noisy:  # the noisy signals reach the controller through the noise source instead
        sources.append(SensorNoise([(f"plant.{s}[{i}]", f"controller.{s}[{i}]", sd)
                                    for s, sd in noisy.items() for i in (1, 2, 3)],
                                   scenario.noise_seed))
    present = {"plant", "controller"} | {s.name for s in sources}
    coupling = Coupling(kind=scenario.coupling, order=tuple(n for n in ORDER if n in present),
                        jacobi=scenario.jacobi)
    return Master(components, connections, sources, coupling, pool=pool)


def run_scenario(scenario: Scenario, fmu_dir: Path = FMU_DIR, progress=None, pool=None):
    """Run one scenario; returns (RunResult, RunSummary). With an InstancePool the FMU
    instances are reused (fmi2Reset) instead of instantiated anew."""
    monitor = TrackingMonitor()
    with build_master(scenario, fmu_dir, pool) as master:
        result = master.run(scenario.step_s, scenario.t_end_s, RECORD, scenario.record_every,
                            monitor=monitor, progress=progress)
    finite = monitor.count > 0
    summary = RunSummary(
        scenario=scenario.scenario, controller=scenario.controller_label,
        coupling=scenario.coupling, step_s=scenario.step_s,
        max_error_mm=monitor.max_m * 1e3 if finite else None,
        rms_error_mm=monitor.rms_m * 1e3 if finite else None,
        diverged=result.diverged, diverged_at_s=result.diverged_at_s,
        IN_min=monitor.in_min if finite else [None] * 3,
        IN_max=monitor.in_max if finite else [None] * 3,
        mode=scenario.controller, run_id=scenario.run_id, reason=result.reason,
        steps=result.steps, wall_s=result.wall_s, loop_iterations=result.loop_iterations,
        residual_evaluations=result.residual_evaluations)
    return result, summary


def versions(fmu_dir: Path = FMU_DIR) -> dict:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for dist in ("afcafl", "fmpy", "pythonfmu", "numpy", "scipy", "scikit-fuzzy", "control"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    for name in (PLANT_FMU, CONTROLLER_FMU):
        path = Path(fmu_dir) / name
        if path.exists():
            fmu = load(path)
            out[name] = {"guid": fmu.model_description.guid, "sha256": fmu.sha256}
    return out


def save_run(out_dir: Path, scenario: Scenario, result: RunResult, summary: RunSummary,
             fmu_dir: Path = FMU_DIR) -> Path:
    """result.csv and run.json in out_dir/<run_id>/; returns that folder."""
    folder = Path(out_dir) / scenario.run_id
    folder.mkdir(parents=True, exist_ok=True)
    write_csv(str(folder / "result.csv"), result.data)
    (folder / "run.json").write_text(json.dumps(
        {"scenario": scenario.to_dict(), "summary": summary.to_dict(),
         "versions": versions(fmu_dir)}, indent=2, default=float))
    return folder
