"""A scenario on the Model Exchange side of AfcaflArm: the closed loop in one FMU, its plant's
states integrated by FMPy's variable-step solver (CVode), its sampled controller at time
events every communication step of the scenario (the parameter Ts), the scenario's
disturbance as an input signal. A variable-step reference for the fixed-step
Co-Simulation runs (``afcafl run --interface me``).
"""
from __future__ import annotations

import time
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Tuple

import numpy as np

from controller.law import Mode
from fmus.standalone import STANDALONE_LOOP_FMU

from ..engine.clock import Clock
from ..engine.errors import BadInput, RunFailed
from .runner import start_parameters
from .scenario import Scenario

#: the Co-Simulation flavour whose folder holds AfcaflArm.fmu (with Model Exchange)
ME_FLAVOUR = "standalone"
INPUTS = ("tau_d[1]", "tau_d[2]", "tau_d[3]", "F_tip[1]", "F_tip[2]")
OUTPUTS = ("x", "y", "x_ref", "y_ref", "error")
#: CVode's relative tolerance: the run's own error is far below the tracking error
RELATIVE_TOLERANCE = 1e-8


def has_model_exchange(fmu: Path) -> bool:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml")).find("ModelExchange") is not None


def arm_fmu(folder: Path, flavour: str) -> Path:
    """The flavour's AfcaflArm.fmu in ``folder``, which must offer Model Exchange; BadInput
    in one line otherwise."""
    fmu = Path(folder) / STANDALONE_LOOP_FMU
    if flavour != ME_FLAVOUR:
        raise BadInput(f"--interface me: the {flavour} FMUs have no Model Exchange (the "
                       f"closed loop {STANDALONE_LOOP_FMU} is a {ME_FLAVOUR} FMU: use --fmus "
                       f"{ME_FLAVOUR})")
    if not fmu.is_file():
        raise BadInput(f"--interface me: {fmu} is missing: run `make fmus`")
    if not has_model_exchange(fmu):
        raise BadInput(f"--interface me: {fmu} has no <ModelExchange> in its "
                       "modelDescription.xml (an older build: run `make fmus`)")
    return fmu


def start_values(scenario: Scenario) -> dict:
    """AfcaflArm's parameters for a scenario: its controller, plant, start, circle, and the
    controller's sample period Ts (the scenario's communication step)."""
    traj = scenario.make_trajectory()
    return {"mode": Mode.from_label(scenario.mode).value,
            **dict(scenario.controller_parameters), **dict(scenario.plant_parameters),
            **start_parameters(scenario),
            "center[1]": traj.center_m[0], "center[2]": traj.center_m[1],
            "radius": traj.radius_m, "speed": traj.speed_m_s, "Ts": scenario.step_s}


def disturbance_signal(scenario: Scenario, stop: float) -> np.ndarray:
    """The scenario's disturbance as an FMPy input signal: its value at every communication
    point (as the Co-Simulation runs see it), each change a discontinuity (two rows at its
    time)."""
    h = scenario.step_s
    n = int(round(stop / h))
    disturbance = scenario.make_disturbance()
    rows, held = [], None
    for k in range(n + 1):
        load = disturbance.plant_inputs(Clock(k, h), None)
        value = tuple(load.tau_d) + tuple(load.f_tip)
        if value != held:
            if held is not None:
                rows.append((k * h, *held))
            rows.append((k * h, *value))
            held = value
    rows.append((n * h, *held))
    return np.array(rows, dtype=[("time", float)] + [(n, float) for n in INPUTS])


def run_model_exchange(scenario: Scenario, fmu: Path,
                       relative_tolerance: float = RELATIVE_TOLERANCE
                       ) -> Tuple[np.ndarray, dict]:
    """The scenario from 0 to its end on AfcaflArm's Model Exchange side with CVode: the
    recorded outputs at every communication point and a summary (max and RMS error)."""
    from fmpy import read_model_description, simulate_fmu
    stop = scenario.t_end_s
    values = start_values(scenario)
    names = {v.name for v in read_model_description(str(fmu)).modelVariables}
    unknown = sorted(set(values) - names)
    if unknown:
        raise BadInput(f"--interface me: {fmu.name} has no variable {', '.join(unknown)} "
                       f"(run {scenario.run_id})")
    said = []  # the FMU's errors and warnings: a failed run ends with the last one

    def logger(env, name, status, category, message):
        if status >= 1:
            said.append(message.decode("utf-8", "replace"))

    started = time.perf_counter()
    try:
        rows = simulate_fmu(str(fmu), fmi_type="ModelExchange", solver="CVode",
                            relative_tolerance=relative_tolerance, stop_time=stop,
                            output_interval=scenario.step_s, start_values=values,
                            input=disturbance_signal(scenario, stop), output=list(OUTPUTS),
                            logger=logger)
    except Exception as e:  # FMPy's: an FMU's fmi2Error, or CVode giving up
        why = said[-1] if said else " ".join(str(e).split())
        raise RunFailed(f"{scenario.run_id} in Model Exchange: {why}") from None
    wall = time.perf_counter() - started
    error = rows["error"]
    summary = {"scenario": scenario.scenario, "controller": scenario.controller,
               "run_id": scenario.run_id, "interface": "me", "solver": "CVode",
               "relative_tolerance": relative_tolerance, "sample_period_s": scenario.step_s,
               "t_end_s": stop, "max_error_mm": float(np.max(error)) * 1e3,
               "rms_error_mm": float(np.sqrt(np.mean(error ** 2))) * 1e3,
               "points": len(rows), "wall_s": wall, "fmu": str(fmu)}
    return rows, summary
