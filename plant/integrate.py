"""Time integration of the arm with inputs held constant over a step (zero-order hold).

The default is classical RK4 on floats with internal sub-steps no longer than
``max_substep_s``: a communication step of 0.1-1 ms costs one to ten RK4 steps. The
adaptive solvers (scipy's DOP853 and LSODA; LSODA switches to Adams methods on non-stiff
problems, the family of the paper's ode113) take ``rtol`` / ``atol``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence, Tuple

import numpy as np
from scipy.integrate import solve_ivp

from .dynamics import accelerations, generalized_forces
from .params import ArmParameters

Vec3 = Tuple[float, float, float]

#: Solver names accepted by ``advance`` (index = the FMU's ``solver`` enumeration value - 1).
SOLVERS = ("rk4", "dop853", "lsoda")


@dataclass(frozen=True)
class Inputs:
    """Plant inputs held over a step: armature currents (A), joint disturbance torques
    (N.m, acting on the arm) and a tip force (N, base frame, acting on the arm)."""

    current: Vec3 = (0.0, 0.0, 0.0)
    tau_d: Vec3 = (0.0, 0.0, 0.0)
    f_tip: Tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class ArmState:
    q: Vec3
    qd: Vec3


def joint_accelerations(arm: ArmParameters, q, qd, inputs: Inputs) -> Vec3:
    """qdd (rad/s2) for the state and the held inputs."""
    tau = generalized_forces(arm, q, inputs.current, inputs.tau_d, inputs.f_tip)
    return accelerations(arm, q, qd, tau)


def step_rk4(arm: ArmParameters, q, qd, inputs: Inputs, h: float):
    """One classical Runge-Kutta step of length h (s); returns (q, qd) as float tuples."""
    f = joint_accelerations
    a1 = f(arm, q, qd, inputs)
    hh = 0.5 * h
    q2 = [q[i] + hh * qd[i] for i in range(3)]
    v2 = [qd[i] + hh * a1[i] for i in range(3)]
    a2 = f(arm, q2, v2, inputs)
    q3 = [q[i] + hh * v2[i] for i in range(3)]
    v3 = [qd[i] + hh * a2[i] for i in range(3)]
    a3 = f(arm, q3, v3, inputs)
    q4 = [q[i] + h * v3[i] for i in range(3)]
    v4 = [qd[i] + h * a3[i] for i in range(3)]
    a4 = f(arm, q4, v4, inputs)
    h6 = h / 6.0
    q_new = tuple(q[i] + h6 * (qd[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]) for i in range(3))
    qd_new = tuple(qd[i] + h6 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]) for i in range(3))
    return q_new, qd_new


def substeps(dt: float, max_substep_s: float) -> int:
    """Number of equal RK4 sub-steps so that none is longer than max_substep_s."""
    return max(1, math.ceil(dt / max_substep_s * (1.0 - 1e-12)))


def _rhs(arm: ArmParameters, inputs: Inputs):
    def rhs(_t, y):
        q, qd = y[:3].tolist(), y[3:].tolist()
        return [*qd, *joint_accelerations(arm, q, qd, inputs)]
    return rhs


def advance(arm: ArmParameters, q, qd, inputs: Inputs, dt: float, solver: str = "rk4",
            max_substep_s: float = 1e-4, rtol: float = 1e-8, atol: float = 1e-10):
    """Integrate the state over dt (s) with the inputs held; returns (q, qd) tuples."""
    if solver == "rk4":
        n = substeps(dt, max_substep_s)
        h = dt / n
        for _ in range(n):
            q, qd = step_rk4(arm, q, qd, inputs, h)
        return q, qd
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {SOLVERS}")
    sol = solve_ivp(_rhs(arm, inputs), (0.0, dt), [*q, *qd], method=solver.upper(),
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"{solver} failed over a {dt:g} s step: {sol.message}")
    y = sol.y[:, -1]
    return tuple(y[:3].tolist()), tuple(y[3:].tolist())


def integrate_reference(arm: ArmParameters, q0: Sequence[float], qd0: Sequence[float],
                        inputs_at: Callable[[float], Inputs], times: Sequence[float],
                        rtol: float = 1e-11, atol: float = 1e-13) -> np.ndarray:
    """High-accuracy solution (DOP853) with inputs held over each interval of ``times``.

    ``inputs_at(t_k)`` gives the inputs held on [t_k, t_k+1). Returns an array of shape
    (len(times), 6) with (q, qd) at each time.
    """
    times = np.asarray(times, dtype=float)
    out = np.empty((len(times), 6))
    y = np.array([*q0, *qd0], dtype=float)
    out[0] = y
    for k in range(len(times) - 1):
        sol = solve_ivp(_rhs(arm, inputs_at(times[k])), (times[k], times[k + 1]), y,
                        method="DOP853", rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"reference integration failed at t = {times[k]:g} s: "
                               f"{sol.message}")
        y = sol.y[:, -1]
        out[k + 1] = y
    return out
