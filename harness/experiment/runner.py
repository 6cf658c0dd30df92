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
from array import array
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import List, Optional

import numpy as np

from controller.law import Mode
from plant.kinematics import augmented_jacobian, inverse_kinematics
from plant.params import PHI0_RAD, ArmParameters

from fmus import disturbance_fmu, trajectory_fmu
from fmus.build import BUILD_DIR, CONTROLLER_FMU, PLANT_FMU
from fmus.standalone import STANDALONE_DISTURBANCE_FMU, STANDALONE_TRAJECTORY_FMU

from ..engine.fmu import load
from ..engine.master import Component, Connection, Coupling, Master, RunResult
from .flavours import DEFAULT_FLAVOUR, SOURCE_FLAVOUR, flavour_dir, fmu_paths
from .scenario import DEFAULT_SETTLE_S, Scenario
from .sources import (LOAD_INPUTS, REFERENCE_INPUTS, DisturbanceSource, ReferenceSource,
                      SensorNoise)

FMU_DIR = BUILD_DIR  # the build folder: a flavour's FMUs are in flavours.flavour_dir of it
DIVERGENCE_BOUND_M = 0.5   # a tip this far from its reference has diverged
NON_FINITE_TIP = "non-finite tip position"
SIGNALS = ("q", "qd", "qdd", "tau")
ORDER = ("reference", "noise", "controller", "disturbance", "plant")  # loose: Gauss-Seidel
SOURCE_INSTANCES = ("reference", "disturbance")  # sources = "fmu": coupled as the sources are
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
    start: str = "rest"
    settle_s: float = 0.0
    # max error over t >= settle_s; None if the run diverged or ended before settle_s
    settled_max_error_mm: Optional[float] = None
    # max |tip - tip of the undisturbed run|: 0 with no disturbance; None if this run or its
    # baseline diverged, or no baseline was given (baseline_diverged says which)
    disturbance_error_mm: Optional[float] = None
    baseline_diverged: Optional[bool] = None
    fmus: str = DEFAULT_FLAVOUR   # which FMUs ran it (python | standalone | fmi3)
    loop: str = ""                # which stepping loop ran it (c | python: Master.run)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class TipTrack:
    """The tip position (m) at every communication point of a run (the baseline of the
    disturbance error), and whether the run diverged (then it is cut short)."""

    x: np.ndarray
    y: np.ndarray
    diverged: bool
    reason: str = ""


def disturbance_error_m(track: TipTrack, baseline: TipTrack) -> Optional[float]:
    """max_k |tip_k - tip_undisturbed_k| (m) over every communication point; None when
    either run diverged (a diverged run has no error to report)."""
    if track.diverged or baseline.diverged:
        return None
    if len(track.x) != len(baseline.x):
        raise ValueError(f"the baseline has {len(baseline.x)} points, the run {len(track.x)}: "
                         "not the same step and stop time")
    if not len(track.x):
        return None
    return float(np.max(np.hypot(track.x - baseline.x, track.y - baseline.y)))


def apply_baseline(summary: "RunSummary", track: TipTrack, baseline: Optional[TipTrack],
                   disturbed: bool = True) -> "RunSummary":
    """Fill the summary's disturbance error from the undisturbed run (``disturbed=False``:
    the run is its own baseline, the error is 0 unless it diverged)."""
    if not disturbed:
        baseline = track
    if baseline is None:
        summary.disturbance_error_mm, summary.baseline_diverged = None, None
        return summary
    err = disturbance_error_m(track, baseline)
    summary.disturbance_error_mm = None if err is None else err * 1e3
    summary.baseline_diverged = baseline.diverged
    return summary


class TrackingMonitor:
    """Tracking error |tip - reference| and IN ranges at every communication point; ends
    the run when the error passes the divergence bound. The reference is the one the
    controller was given (its inputs x_ref, y_ref)."""

    reads = ("plant.x", "plant.y", "controller.x_ref", "controller.y_ref",
             "controller.IN[1]", "controller.IN[2]", "controller.IN[3]")

    def __init__(self, bound_m: float = DIVERGENCE_BOUND_M, settle_step: int = 0):
        self.bound_m = bound_m
        self.settle_step = settle_step          # the settled max is over points k >= this
        self.max_m, self.sum_sq, self.count = 0.0, 0.0, 0
        self.settled_max_m, self.settled_count = 0.0, 0
        self.in_min = [math.inf] * 3
        self.in_max = [-math.inf] * 3
        self.x, self.y = array("d"), array("d")  # the tip at every point

    @property
    def guard(self):
        """For the C loop (Master._c_plan): the tip and reference among ``reads`` (x, y,
        x_ref, y_ref) and the bound; it stops wherever this monitor may end the run."""
        return (0, 1, 2, 3, float(self.bound_m))

    def _verdict(self, err: float) -> Optional[str]:
        if err > self.bound_m:
            return f"tracking error {err * 1e3:.4g} mm exceeds the {self.bound_m * 1e3:g} mm bound"
        return None

    def update(self, clock, values) -> Optional[str]:
        x, y, x_ref, y_ref, in1, in2, in3 = values
        err = math.hypot(x - x_ref, y - y_ref)
        if not math.isfinite(err):
            return NON_FINITE_TIP
        self.x.append(x)
        self.y.append(y)
        if err > self.max_m:
            self.max_m = err
        if clock.step >= self.settle_step:
            self.settled_count += 1
            if err > self.settled_max_m:
                self.settled_max_m = err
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
        return self._verdict(err)

    def update_block(self, first_step: int, rows: np.ndarray):
        """``update`` at points first_step, first_step + 1, ... (rows: their values, one row
        a point) with the same arithmetic (math.hypot, which numpy's hypot is not bit for
        bit; max and min keep the first of equals and pass NaN by, as the comparisons do;
        the sum of squares in order): (point, reason) of the first point that ends the run,
        or None."""
        dx, dy = (rows[:, 0] - rows[:, 2]).tolist(), (rows[:, 1] - rows[:, 3]).tolist()
        e = np.fromiter(map(math.hypot, dx, dy), float, len(dx))
        stop = np.flatnonzero(~np.isfinite(e) | (e > self.bound_m))
        end, hit = len(e), None
        if stop.size:
            j = int(stop[0])
            finite = math.isfinite(e[j])
            end = j + 1 if finite else j  # a point over the bound counts, a non-finite not
            hit = (first_step + j, self._verdict(float(e[j])) if finite else NON_FINITE_TIP)
        if end:
            e = e[:end]
            self.x.frombytes(np.ascontiguousarray(rows[:end, 0]).tobytes())
            self.y.frombytes(np.ascontiguousarray(rows[:end, 1]).tobytes())
            self.max_m = max(self.max_m, float(e.max()))  # errors are >= +0.0: no ties of sign
            settled = e[max(0, self.settle_step - first_step):]
            if settled.size:
                self.settled_count += settled.size
                self.settled_max_m = max(self.settled_max_m, float(settled.max()))
            # accumulate adds in order (a reduction would add pairwise)
            self.sum_sq = float(np.add.accumulate(np.concatenate(([self.sum_sq], e * e)))[-1])
            self.count += end
            for i in range(3):
                column = rows[:end, 4 + i]
                self.in_min[i] = _scan(self.in_min[i], column, np.min, min)
                self.in_max[i] = _scan(self.in_max[i], column, np.max, max)
        return hit

    @property
    def rms_m(self) -> float:
        return math.sqrt(self.sum_sq / self.count) if self.count else math.nan

    def track(self, diverged: bool, reason: str = "") -> TipTrack:
        return TipTrack(np.frombuffer(self.x, dtype=float).copy(),
                        np.frombuffer(self.y, dtype=float).copy(), diverged, reason)


def _scan(current: float, column: np.ndarray, reduce, builtin) -> float:
    """What ``if v < current: current = v`` (min; > for max) over the column leaves: numpy's
    reduction over the values that are not NaN, or the builtin's scan (which keeps the first
    of equals) when the extreme is a zero, whose sign only the order decides."""
    values = column[~np.isnan(column)]
    if not values.size:
        return current
    extreme = float(reduce(values))
    if extreme == 0.0:
        return builtin([current] + values.tolist())
    return builtin(current, extreme)


def settle_step(scenario: Scenario) -> int:
    """The first communication point at or after the scenario's settle time."""
    return math.ceil(scenario.settle_time_s / scenario.step_s - 1e-9)


def _plant_arm(scenario: Scenario) -> ArmParameters:
    p = dict(scenario.plant_parameters)
    lengths = tuple(p.get(f"l[{i}]", ArmParameters().lengths_m[i - 1]) for i in (1, 2, 3))
    return ArmParameters(lengths_m=lengths)


def scenario_start_q(scenario: Scenario) -> tuple:
    """q0 that puts the tip on the trajectory's start with phi = phi0 (elbow up)."""
    start = scenario.make_trajectory().at(0.0)
    phi0 = scenario.controller_parameters.get("phi0", PHI0_RAD)
    return tuple(float(v) for v in inverse_kinematics((start.x, start.y), phi0, _plant_arm(scenario)))


def on_path_start(scenario: Scenario) -> tuple:
    """(q0, qd0) of start = "on_path": the tip on the reference's position at t = 0 with
    phi = phi0 (elbow up), and moving with the reference's velocity with phi held
    (qd0 = Ja^-1 (xd_ref, yd_ref, 0), Ja the augmented Jacobian of the plant's arm)."""
    ref = scenario.make_trajectory().at(0.0)
    q0 = scenario_start_q(scenario)
    qd0 = np.linalg.solve(augmented_jacobian(q0, _plant_arm(scenario)),
                          np.array([ref.xd, ref.yd, 0.0]))
    return q0, tuple(float(v) for v in qd0)


def start_parameters(scenario: Scenario) -> dict:
    """The plant's q0[i] (and qd0[i] on the path) for the scenario's start; with start =
    "rest", q0 given in plant_parameters wins and qd0 stays the FMU's (0)."""
    if scenario.start == "on_path":
        q0, qd0 = on_path_start(scenario)
        return {**{f"q0[{i + 1}]": v for i, v in enumerate(q0)},
                **{f"qd0[{i + 1}]": v for i, v in enumerate(qd0)}}
    if any(k.startswith("q0[") for k in scenario.plant_parameters):
        return {}
    return {f"q0[{i + 1}]": v for i, v in enumerate(scenario_start_q(scenario))}


def arm_components(scenario: Scenario, fmu_dir: Path = FMU_DIR) -> List[Component]:
    """The plant and the controller with the scenario's parameters (the FMUs of its flavour,
    ``scenario.fmus``, in the build folder fmu_dir)."""
    # the controller's q, qd inputs come from the plant's outputs at initialization (the
    # master's t = 0 coupling pass), so they start consistent with q0, qd0
    plant_params = {**dict(scenario.plant_parameters), **start_parameters(scenario)}
    controller_params = {"mode": Mode.from_label(scenario.mode).value,
                         **dict(scenario.controller_parameters)}
    plant, controller = fmu_paths(scenario.fmus, fmu_dir)
    return [Component("plant", str(plant), plant_params),
            Component("controller", str(controller), controller_params)]


def arm_connections() -> List[Connection]:
    """The measurements into the controller and its currents into the plant."""
    return ([Connection(f"plant.{s}[{i}]", f"controller.{s}[{i}]")
             for s in SIGNALS for i in (1, 2, 3)]
            + [Connection(f"controller.I[{i}]", f"plant.I[{i}]") for i in (1, 2, 3)])


def build_master(scenario: Scenario, fmu_dir: Path = FMU_DIR, pool=None,
                 loop: str = "c") -> Master:
    """The scenario's co-simulation; ``loop``: the stepping loop ("c", the default, where
    the plan allows it, else "python": Master.run)."""
    components = arm_components(scenario, fmu_dir)
    noisy = {s: sd for s, sd in scenario.noise.items() if sd > 0}
    connections = [c for c in arm_connections()
                   if c.source.partition(".")[2].partition("[")[0] not in noisy]
    if scenario.sources == "fmu":  # the same reference and load from the source FMUs
        components += source_components(scenario, fmu_dir)
        connections += source_connections()
        sources = []
    else:
        sources = [ReferenceSource(scenario.make_trajectory()),
                   DisturbanceSource(scenario.make_disturbance())]
    if noisy:  # the noisy signals reach the controller through the noise source instead
        sources.append(SensorNoise([(f"plant.{s}[{i}]", f"controller.{s}[{i}]", sd)
                                    for s, sd in noisy.items() for i in (1, 2, 3)],
                                   scenario.noise_seed))
    present = {c.name for c in components} | {s.name for s in sources}
    coupling = Coupling(kind=scenario.coupling, order=tuple(n for n in ORDER if n in present),
                        jacobi=scenario.jacobi,
                        source_instances=SOURCE_INSTANCES if scenario.sources == "fmu" else ())
    return Master(components, connections, sources, coupling, pool=pool, loop=loop)


def source_components(scenario: Scenario, fmu_dir: Path = FMU_DIR) -> List[Component]:
    """The reference and the disturbance of the scenario as the standalone source FMUs
    (``reference``: Trajectory.fmu, ``disturbance``: Disturbance.fmu, from
    ``fmu_dir/standalone``, or ``fmu_dir/fmi3`` for the fmi3 flavour), with the parameters
    that make them the Python sources: the trajectory's and the disturbance's, the plant's
    link lengths and the controller's phi0 for the reach check."""
    folder = flavour_dir(SOURCE_FLAVOUR[scenario.fmus], fmu_dir)
    traj = trajectory_fmu.fmu_parameters(scenario.trajectory, dict(scenario.trajectory_params))
    traj.update({f"l[{i + 1}]": v for i, v in enumerate(_plant_arm(scenario).lengths_m)})
    if "phi0" in scenario.controller_parameters:
        traj["phi0"] = scenario.controller_parameters["phi0"]
    load = disturbance_fmu.fmu_parameters(scenario.disturbance,
                                          dict(scenario.disturbance_params))
    return [Component("reference", str(folder / STANDALONE_TRAJECTORY_FMU), traj),
            Component("disturbance", str(folder / STANDALONE_DISTURBANCE_FMU), load)]


def source_connections() -> List[Connection]:
    """What the source FMUs write and read: the reference into the controller, the tip
    position into the disturbance, its load into the plant (the targets of sources.py)."""
    return ([Connection(f"reference.{v}", f"controller.{v}") for v in REFERENCE_INPUTS]
            + [Connection(f"plant.{v}", f"disturbance.{v}") for v in ("x", "y")]
            + [Connection(f"disturbance.{v}", f"plant.{v}") for v in LOAD_INPUTS])


def run_scenario(scenario: Scenario, fmu_dir: Path = FMU_DIR, progress=None, pool=None,
                 baseline: Optional[TipTrack] = None, loop: str = "c"):
    """Run one scenario; returns (RunResult, RunSummary). With an InstancePool the FMU
    instances are reused (fmi2Reset) instead of instantiated anew. ``baseline``: the
    TipTrack of the undisturbed run (``scenario.undisturbed()``), for the disturbance
    error; without it a disturbed run's disturbance error is None. ``loop``: build_master's."""
    result, summary, _ = run_tracked(scenario, fmu_dir, progress, pool, baseline, loop)
    return result, summary


def run_tracked(scenario: Scenario, fmu_dir: Path = FMU_DIR, progress=None, pool=None,
                baseline: Optional[TipTrack] = None, loop: str = "c"):
    """run_scenario, plus the run's TipTrack: (RunResult, RunSummary, TipTrack)."""
    monitor = TrackingMonitor(settle_step=settle_step(scenario))
    with build_master(scenario, fmu_dir, pool, loop) as master:
        result = master.run(scenario.step_s, scenario.t_end_s, RECORD, scenario.record_every,
                            monitor=monitor, progress=progress)
    finite = monitor.count > 0
    settled = (monitor.settled_max_m * 1e3
               if monitor.settled_count and not result.diverged else None)
    summary = RunSummary(
        scenario=scenario.scenario, controller=scenario.controller,
        coupling=scenario.coupling, step_s=scenario.step_s,
        max_error_mm=monitor.max_m * 1e3 if finite else None,
        rms_error_mm=monitor.rms_m * 1e3 if finite else None,
        diverged=result.diverged, diverged_at_s=result.diverged_at_s,
        IN_min=monitor.in_min if finite else [None] * 3,
        IN_max=monitor.in_max if finite else [None] * 3,
        mode=scenario.mode, run_id=scenario.run_id, reason=result.reason,
        steps=result.steps, wall_s=result.wall_s, loop_iterations=result.loop_iterations,
        residual_evaluations=result.residual_evaluations, start=scenario.start,
        settle_s=scenario.settle_time_s, settled_max_error_mm=settled, fmus=scenario.fmus,
        loop=result.loop)
    track = monitor.track(result.diverged, result.reason)
    apply_baseline(summary, track, baseline, disturbed=scenario.disturbance != "none")
    return result, summary, track


def machine() -> dict:
    """Where and when figures were measured (summary.json's and bench.json's ``machine``:
    the docs print it beside them): the date (UTC), the CPU, its cores, the system."""
    import datetime
    import os
    cpu = platform.processor() or platform.machine()
    try:  # Linux names the model here; platform.processor() often gives 'x86_64'
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f
                        if line.startswith("model name")), cpu)
    except OSError:
        pass
    return {"measured_at": datetime.datetime.now(datetime.timezone.utc).isoformat(
                timespec="seconds").replace("+00:00", "Z"),
            "cpu": cpu, "cores": os.cpu_count(), "system": platform.platform(),
            "python": sys.version.split()[0]}


def versions(fmu_dir: Path = FMU_DIR, flavours=(DEFAULT_FLAVOUR,)) -> dict:
    """The software's versions, and the guid and hash of each flavour's FMUs (``fmus``:
    the flavours, e.g. ``["python"]``)."""
    if isinstance(flavours, str):
        flavours = (flavours,)
    out = {"python": sys.version.split()[0], "platform": platform.platform(),
           "fmus": list(flavours)}
    for dist in ("afcafl", "fmpy", "pythonfmu", "numpy", "scipy", "scikit-fuzzy", "control"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    for flavour in flavours:
        for name in (PLANT_FMU, CONTROLLER_FMU):
            path = flavour_dir(flavour, fmu_dir) / name
            if path.exists():
                fmu = load(path)
                key = name if flavour == DEFAULT_FLAVOUR else f"{flavour}/{name}"
                out[key] = {"guid": fmu.model_description.guid, "sha256": fmu.sha256,
                            "path": str(path)}
    return out


def write_result_csv(path: Path, data: np.ndarray) -> None:
    """A run's recorded values as FMPy's write_csv writes them (the names quoted, each value
    as repr gives it: the same bytes), from a list of floats per row rather than element by
    element (a few times faster on a campaign's runs)."""
    names = data.dtype.names
    rows = data.view(np.float64).reshape(len(data), len(names)).tolist() if len(data) else []
    with open(path, "w") as f:
        f.write(",".join(f'"{n}"' for n in names) + "\n")
        f.writelines(",".join(map(repr, row)) + "\n" for row in rows)


def read_result_csv(path: Path) -> np.ndarray:
    """A result.csv of write_result_csv as FMPy's read_csv reads it (a structured array of
    float64 columns, the same doubles), with numpy's parser."""
    with open(path) as f:
        names = [n.strip('"') for n in f.readline().rstrip("\n").split(",")]
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).reshape(-1, len(names))
    return np.ascontiguousarray(values).view([(n, np.float64) for n in names]).reshape(-1)


def save_run(out_dir: Path, scenario: Scenario, result: RunResult, summary: RunSummary,
             fmu_dir: Path = FMU_DIR) -> Path:
    """result.csv and run.json in out_dir/<run_id>/; returns that folder."""
    folder = Path(out_dir) / scenario.run_id
    folder.mkdir(parents=True, exist_ok=True)
    write_result_csv(folder / "result.csv", result.data)
    (folder / "run.json").write_text(json.dumps(
        {"scenario": scenario.to_dict(), "summary": summary.to_dict(),
         "versions": versions(fmu_dir, scenario.fmus)}, indent=2, default=float))
    return folder


DEFAULT_SSP_STEP_S = 1e-4  # the step of an SSP run when neither the caller nor the SSD gives one


def run_ssp(path: Path, parameter_set: Optional[str] = None, step_s: Optional[float] = None,
            t_end_s: Optional[float] = None, coupling: str = "loose", jacobi: bool = True,
            as_sources: bool = False, initial_passes: int = 1, progress=None,
            settle_s: Optional[float] = None, out_dir: Optional[Path] = None):
    """Run the system of an SSP archive (fmus/build/AfcaflArm.ssp or one like it) on the
    master: its components with the parameter set bound (or ``parameter_set``), its
    connections, its communication step unless ``step_s`` is given (a vendor annotation's,
    else ``DEFAULT_SSP_STEP_S``), loose Jacobi coupling by default (what libcosim and FMPy's
    simulate_ssp do); ``as_sources``: the reference and disturbance components coupled as the master's
    sources are (the same run as the scenario's); ``settle_s`` as a scenario's;
    ``out_dir``: result.csv and run.json written as ``save_run`` writes a scenario's.
    Returns (RunResult, RunSummary, SspSystem) (the run's folder: ``out_dir/run_id``); a
    bad archive, parameter set or option is an SspError before any FMU runs."""
    import tempfile

    from ..engine.ssp import SspError, order_with, read_ssp
    with tempfile.TemporaryDirectory(prefix="afcafl_ssp_") as tmp:
        system = read_ssp(path, tmp, parameter_set)
        t_end = t_end_s if t_end_s is not None else (system.stop_s or math.pi)
        if step_s is None:
            step_s = system.step_s or DEFAULT_SSP_STEP_S
        settle = DEFAULT_SETTLE_S if settle_s is None else settle_s
        if not (math.isfinite(t_end) and t_end > 0):
            raise SspError(f"{path}: the stop time {t_end!r} must be a positive number")
        if settle_s is not None and not (math.isfinite(settle) and 0 <= settle < t_end):
            raise SspError(f"settle = {settle!r} must be in [0, the stop time {t_end:g}) s")
        _check_recorded(path, system)
        present = {c.name for c in system.components}
        sources = SOURCE_INSTANCES if as_sources else ()
        conversions = system.sources()  # SSP 1.0's unit conversions on connections
        if conversions and coupling == "strong":
            raise SspError(f"{path}: {len(system.conversions)} connections convert units "
                           f"({system.conversions[0][0].source} -> "
                           f"{system.conversions[0][0].target} ...), applied between points: "
                           "strong coupling solves the loop through plain connections only; "
                           "use loose coupling")
        order = order_with(tuple(n for n in ORDER if n in present), conversions)
        master = Master(system.components, system.connections, conversions, Coupling(
            kind=coupling, order=order, jacobi=jacobi,
            source_instances=tuple(n for n in sources if n in present),
            initial_passes=initial_passes))
        monitor = TrackingMonitor(settle_step=math.ceil(settle / step_s - 1e-9))
        with master:
            result = master.run(step_s, t_end, RECORD, 10, monitor=monitor, progress=progress)
        mode = next((c.parameters.get("mode") for c in system.components
                     if c.name == "controller"), None)
        finite = monitor.count > 0
        summary = RunSummary(
            scenario=system.parameter_set, controller=Path(path).name,
            coupling=coupling + (" jacobi" if coupling == "loose" and jacobi else ""),
            step_s=step_s, max_error_mm=monitor.max_m * 1e3 if finite else None,
            rms_error_mm=monitor.rms_m * 1e3 if finite else None, diverged=result.diverged,
            diverged_at_s=result.diverged_at_s,
            IN_min=monitor.in_min if finite else [None] * 3,
            IN_max=monitor.in_max if finite else [None] * 3, reason=result.reason,
            steps=result.steps, wall_s=result.wall_s, run_id=f"ssp-{system.parameter_set}",
            mode=Mode(mode).label if mode is not None else "", settle_s=settle,
            settled_max_error_mm=(monitor.settled_max_m * 1e3 if monitor.settled_count
                                  and not result.diverged else None),
            loop_iterations=result.loop_iterations,
            residual_evaluations=result.residual_evaluations, fmus="ssp",
            loop=result.loop)
        if out_dir is not None:  # (while the archive's FMUs are extracted: their hashes)
            save_ssp_run(Path(out_dir), system, result, summary)
    return result, summary, system


def _check_recorded(path, system) -> None:
    """The variables a run records and measures (RECORD, TrackingMonitor) are outputs of the
    archive's components: else an SspError before the run, not a failure in it."""
    from ..engine.ssp import SspError
    have = {c.name: load(c.fmu).variables for c in system.components}
    for name in RECORD + list(TrackingMonitor.reads):
        comp, _, var = name.partition(".")
        if comp not in have:
            raise SspError(f"{path}: `afcafl run --ssp` records {name}: the archive has no "
                           f"component {comp!r} (it has {', '.join(have)})")
        if var not in have[comp]:
            raise SspError(f"{path}: `afcafl run --ssp` records {name}: component {comp!r} "
                           f"has no variable {var!r}")


def save_ssp_run(out_dir: Path, system, result: RunResult, summary: RunSummary) -> Path:
    """result.csv and run.json of an SSP run in out_dir/<run_id>/, as save_run's (run.json's
    "ssp" in place of "scenario": the archive, the parameter set and each component's FMU)."""
    folder = Path(out_dir) / summary.run_id
    folder.mkdir(parents=True, exist_ok=True)
    write_result_csv(folder / "result.csv", result.data)
    fmus = {}
    for c in system.components:
        fmu = load(c.fmu)
        fmus[c.name] = {"fmu": Path(c.fmu).name, "guid": fmu.model_description.guid,
                        "sha256": fmu.sha256}
    ssp = {"path": str(system.path), "system": system.name,
           "parameter_set": system.parameter_set, "components": fmus,
           "connections": len(system.connections)}
    (folder / "run.json").write_text(json.dumps(
        {"ssp": ssp, "summary": summary.to_dict(), "versions": versions(flavours=())},
        indent=2, default=float))
    return folder
