"""The closed loop of the plant and controller *libraries* in one Python loop, no FMUs.

This is the reference the FMU co-simulation is compared with (same physics, same control
law, same coupling semantics), and the baseline of the performance figures.

Coupling at each communication point t_k (the plant holds its inputs over each step):
  loose   the controller sees the plant's outputs at t_k computed with the inputs held over
          the previous step (qdd and tau "from the end of the previous step": the one-step
          delay of a sampled AFC loop); then the plant gets the new current and the
          disturbance for the next step;
  strong  the algebraic loop current -> (qdd, tau) -> current is solved at t_k (the
          master's quasi-Newton LoopSolver)
          with the disturbance of the next step already applied, as a continuous-time
          model with a solved algebraic loop does.
At t = 0 the loop is initialised with the t = 0 measurement, disturbance applied.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from controller.law import ControllerConfig, ControllerState, Measurement, advance, control
from controller.trajectory import Circle
from plant import PAPER_ARM, Inputs, inverse_kinematics
from plant.integrate import advance as advance_plant
from plant.integrate import joint_accelerations
from plant.kinematics import tip_terms
from plant.params import ArmParameters

from ..engine.clock import Clock
from ..engine.master import LoopSolver
from .disturbances import NoDisturbance, Tip
from .runner import DIVERGENCE_BOUND_M as MAX_ERROR_M


@dataclass
class DirectRun:
    t: np.ndarray
    error_m: np.ndarray          # |tip - reference| at each communication point
    inertia_diag: np.ndarray     # IN11, IN22, IN33 in use
    current: np.ndarray
    diverged: bool
    diverged_at_s: Optional[float]
    reason: str = ""
    loop_iterations: int = 0     # quasi-Newton updates in total (strong coupling)

    @property
    def max_error_mm(self) -> float:
        return float(np.nanmax(self.error_m) * 1e3) if len(self.error_m) else math.nan


def run_direct(config: ControllerConfig, estimator, disturbance=NoDisturbance(),
               trajectory=Circle(), h_s: float = 1e-3, t_end_s: float = math.pi,
               arm: ArmParameters = PAPER_ARM, coupling: str = "loose",
               max_substep_s: float = 1e-4) -> DirectRun:
    if coupling not in ("loose", "strong"):
        raise ValueError(f"coupling must be 'loose' or 'strong', got {coupling!r}")
    start = trajectory.at(0.0)
    q = tuple(inverse_kinematics((start.x, start.y), config.phi0_rad, arm).tolist())
    qd = (0.0, 0.0, 0.0)
    current = (0.0, 0.0, 0.0)
    kt = arm.kt_nm_per_a
    state = ControllerState()
    n = int(round(t_end_s / h_s))
    times, errors, diag, currents = [], [], [], []
    diverged_at, reason = None, ""
    held = None  # the disturbance load held over the previous step
    solver = LoopSolver()
    for k in range(n + 1):
        clock = Clock(k, h_s)
        t = clock.t
        kin = tip_terms(arm.lengths_m, q, qd)
        load = disturbance.plant_inputs(clock, Tip(kin.x, kin.y, kin.xd, kin.yd))
        held = load if held is None else held
        ref = trajectory.at(t)
        err = math.hypot(kin.x - ref.x, kin.y - ref.y)
        times.append(t)
        errors.append(err)
        if not math.isfinite(err) or err > MAX_ERROR_M:
            diverged_at, reason = t, f"tracking error {err:.3g} m"
            break

        def measure(i, applied):
            qdd = joint_accelerations(arm, q, qd, Inputs(tuple(i), applied.tau_d, applied.f_tip))
            return Measurement(q, qd, qdd, tuple(kt * c for c in i))

        if coupling == "loose":
            out = control(config, estimator, state, t, measure(current, held), ref)
        else:
            out = control(config, estimator, state, t, measure(current, load), ref)
            # IN (q) and the outer loop (q, qd, reference) stay while the currents move
            inertia, outer = out.inertia, out.rmac
            sol = solver.solve(lambda i: [a - b for a, b in zip(control(
                config, estimator, state, t, measure(i, load), ref, inertia, outer).current, i)],
                out.current, lambda: f"at t = {t:.6g} s")
            out = control(config, estimator, state, t, measure(tuple(sol), load), ref, inertia,
                          outer)
        current, held = out.current, load
        diag.append((out.inertia[0], out.inertia[3], out.inertia[5]))
        currents.append(current)
        if k == n:
            break
        state = advance(config, state, out, t, h_s)
        try:
            q, qd = advance_plant(arm, q, qd, Inputs(current, load.tau_d, load.f_tip), h_s,
                                  max_substep_s=max_substep_s)
        except (ArithmeticError, ValueError) as e:
            diverged_at, reason = t + h_s, f"integration failed: {e}"
            break
    return DirectRun(np.array(times), np.array(errors), np.array(diag), np.array(currents),
                     diverged_at is not None, diverged_at, reason, solver.iterations)
