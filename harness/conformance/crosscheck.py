"""Cross-check material in the FMI cross-check layout, and the comparison with it.

For each FMU, ``write_material`` makes fmus/build/cross-check/<Model>/ with a copy of the FMU,
<Model>_in.csv (the inputs, sampled at the communication points), <Model>_ref.csv (the
outputs), <Model>_ref.opt and a ReadMe. The references come from the libraries, not from
the FMUs: the plant's from a high-accuracy integration (DOP853, rtol 1e-11) of the same
zero-order-hold inputs, the controller's from controller.law. Sampling follows fmpy's
simulate_fmu: inputs set at t_k, then doStep, outputs recorded at t_k+1.
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Dict, List

import numpy as np
from fmpy import simulate_fmu
from fmpy.util import read_csv, read_ref_opt_file, validate_result, write_csv

from controller.estimators import DIAGONAL_FILE, FuzzyInertia
from controller.law import ControllerConfig, ControllerState, Measurement, Mode, control
from controller.trajectory import Circle, Sample
from plant import PAPER_ARM, Inputs, forward_dynamics, integrate_reference
from plant.kinematics import start_configuration, tip_terms

STEP_S, STOP_S = 1e-3, 1.0
PLANT_INPUTS = ["I[1]", "I[2]", "I[3]", "tau_d[1]", "tau_d[2]", "tau_d[3]", "F_tip[1]", "F_tip[2]"]
PLANT_OUTPUTS = [f"{s}[{i}]" for s in ("q", "qd", "qdd", "tau") for i in (1, 2, 3)] + \
    ["x", "y", "xd", "yd"]
CONTROLLER_INPUTS = [f"{s}[{i}]" for s in ("q", "qd", "qdd", "tau") for i in (1, 2, 3)] + \
    ["x_ref", "y_ref", "xd_ref", "yd_ref", "xdd_ref", "ydd_ref"]
CONTROLLER_OUTPUTS = [f"{s}[{i}]" for s in ("I", "IN", "Td_est") for i in (1, 2, 3)]


def plant_inputs(t: float) -> Inputs:
    """A prescribed profile that exercises every plant input."""
    return Inputs(current=(0.5 * math.sin(3 * t), 0.3 * math.cos(2 * t), -0.2 * math.sin(5 * t)),
                  tau_d=(0.01 * math.cos(t), -0.02, 0.005 * math.sin(7 * t)),
                  f_tip=(0.3 * math.sin(4 * t), -0.2 * math.cos(t)))


def controller_inputs(t: float) -> List[float]:
    """Measurements of a smooth motion near the start configuration, and the circle."""
    a = np.array([0.05, 0.04, -0.03])
    w = np.array([2.0, 3.0, 1.0])
    q = start_configuration() + a * np.sin(w * t)
    qd = a * w * np.cos(w * t)
    qdd = -a * w * w * np.sin(w * t)
    tau = np.array([0.02 * math.sin(t), -0.01, 0.005 * math.cos(2 * t)])
    return [*q, *qd, *qdd, *tau, *Circle().at(t)]


def _times():
    n = int(round(STOP_S / STEP_S))
    return np.arange(n + 1) * STEP_S


def plant_reference():
    t = _times()
    u = [plant_inputs(tk) for tk in t]
    states = integrate_reference(PAPER_ARM, start_configuration(), np.zeros(3),
                                 lambda tk: u[int(round(tk / STEP_S))], t, rtol=1e-11)
    inputs = np.array([[tk, *uk.current, *uk.tau_d, *uk.f_tip] for tk, uk in zip(t, u)])
    rows = []
    for k, tk in enumerate(t):
        held = u[max(k - 1, 0)]  # the inputs held over the step that ended at t_k
        q, qd = states[k, :3], states[k, 3:]
        qdd = forward_dynamics(q, qd, held.current, held.tau_d, held.f_tip, PAPER_ARM)
        kin = tip_terms(PAPER_ARM.lengths_m, q.tolist(), qd.tolist())
        rows.append([tk, *q, *qd, *qdd, *(PAPER_ARM.kt_nm_per_a * np.array(held.current)),
                     kin.x, kin.y, kin.xd, kin.yd])
    return inputs, np.array(rows)


def controller_reference():
    t = _times()
    est = FuzzyInertia.from_file(DIAGONAL_FILE)
    config = ControllerConfig(mode=Mode.AFCAFL)
    u = [controller_inputs(tk) for tk in t]
    inputs = np.array([[tk, *uk] for tk, uk in zip(t, u)])
    rows = []
    for k, tk in enumerate(t):
        x = u[max(k - 1, 0)]
        out = control(config, est, ControllerState(), tk,
                      Measurement(*(tuple(x[3 * i:3 * i + 3]) for i in range(4))),
                      Sample(*x[12:]))
        rows.append([tk, *out.current, out.inertia[0], out.inertia[3], out.inertia[5],
                     *out.td_estimate])
    return inputs, np.array(rows)


MODELS: Dict[str, tuple] = {
    "ThreeLinkArm": (PLANT_INPUTS, PLANT_OUTPUTS, plant_reference),
    "AfcaflController": (CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, controller_reference),
}


def _structured(names, rows, digits: int = 0):
    """Rows as an fmpy-style structured array; ``digits`` > 0 rounds to that many significant
    digits (a reference holds no more, and a constant stays bit-constant: the cross-check
    band of a constant signal is 10 % of its value, of a noisy one 10 % of its noise)."""
    if digits:
        rows = [[float(f"{v:.{digits}g}") for v in r] for r in rows]
    return np.array([tuple(r) for r in rows], dtype=[("time", np.float64)] +
                    [(n, np.float64) for n in names])


def write_material(fmu_dir: Path) -> List[Path]:
    """The cross-check folders for the FMUs in fmu_dir; returns them."""
    out = []
    for model, (in_names, out_names, reference) in MODELS.items():
        fmu = Path(fmu_dir) / f"{model}.fmu"
        if not fmu.exists():
            continue
        folder = Path(fmu_dir) / "cross-check" / model
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copy2(fmu, folder / fmu.name)
        inputs, ref = reference()
        write_csv(str(folder / f"{model}_in.csv"), _structured(in_names, inputs))
        write_csv(str(folder / f"{model}_ref.csv"), _structured(out_names, ref, digits=12))
        (folder / f"{model}_ref.opt").write_text(
            f"StartTime, 0.0\nStopTime, {STOP_S!r}\nStepSize, {STEP_S!r}\nRelTol, 1e-6\n")
        (folder / "ReadMe.md").write_text(
            f"# {model}: cross-check material\n\nCo-Simulation, communication step {STEP_S:g} s, "
            f"0 to {STOP_S:g} s. `{model}_in.csv` holds the inputs at the communication "
            "points (set at t_k, held over the step); `{model}_ref.csv` the outputs at the "
            "end of each step, computed by the project's libraries (plant: DOP853, rtol "
            "1e-11; controller: controller.law), not by the FMU, rounded to 12 significant "
            "digits. Default parameters.\n"
            "Compare with `fmpy.util.validate_result` or `afcafl check`.\n".replace(
                "{model}", model))
        out.append(folder)
    return out


def compare(folder: Path) -> dict:
    """Simulate the folder's FMU with fmpy from its _in.csv and compare with _ref.csv."""
    model = folder.name
    opts = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    inputs = read_csv(str(folder / f"{model}_in.csv"))
    ref = read_csv(str(folder / f"{model}_ref.csv"))
    result = simulate_fmu(str(folder / f"{model}.fmu"), start_time=opts["StartTime"],
                          stop_time=opts["StopTime"], output_interval=opts["StepSize"],
                          input=inputs, output=list(ref.dtype.names[1:]))
    outliers = validate_result(result, ref, stop_time=opts["StopTime"])
    worst = max(float(np.max(np.abs(result[n] - ref[n]))) for n in ref.dtype.names[1:])
    return {"model": model, "outliers": float(outliers), "max_abs_deviation": worst,
            "samples": int(len(result))}


def main(argv=None) -> int:
    import argparse
    from fmus.build import BUILD_DIR
    parser = argparse.ArgumentParser(description="Write the cross-check material of the "
                                     "built FMUs (reference runs by the libraries).")
    parser.add_argument("--fmus", type=Path, default=BUILD_DIR, help="folder of the FMUs")
    for folder in write_material(parser.parse_args(argv).fmus):
        print(f"wrote {folder}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
