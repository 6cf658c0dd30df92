"""Time integration of the arm with inputs held constant over a step (zero-order hold).

The default is classical RK4 on floats with internal sub-steps no longer than
``max_substep_s``: a communication step of 0.1-1 ms costs one to ten RK4 steps. The
adaptive solvers (scipy's DOP853 and LSODA; LSODA switches to Adams methods on non-stiff
problems, the family of the paper's ode113) take ``rtol`` / ``atol``.

``step_rk4`` and ``joint_accelerations_py`` are the definition in Python. When the package
is installed, ``advance`` and ``joint_accelerations`` run the same operations compiled
(plant/_dynamics_kernel.c, ``COMPILED``), which give the same doubles, bit for bit
(tests/test_dynamics_kernel.py), at about a tenth of the cost.
"""
from __future__ import annotations

import contextlib
import math
from typing import Callable, NamedTuple, Sequence, Tuple

import numpy as np
from scipy.integrate import solve_ivp

from .dynamics import accelerations, generalized_forces
from .params import ArmParameters

try:
    from . import _dynamics_kernel as _kernel
except ImportError:  # not built: the Python definition serves
    _kernel = None

COMPILED = _kernel is not None


@contextlib.contextmanager
def python_definition():
    """Inside the block, ``advance`` and ``joint_accelerations`` run the Python definition
    even when the kernel is built (the benchmarks' measure of what the kernel buys)."""
    global _kernel
    saved, _kernel = _kernel, None
    try:
        yield
    finally:
        _kernel = saved

Vec3 = Tuple[float, float, float]

#: Solver names accepted by ``advance`` (index = the FMU's ``solver`` enumeration value - 1).
SOLVERS = ("rk4", "dop853", "lsoda")


class Inputs(NamedTuple):
    """Plant inputs held over a step: armature currents (A), joint disturbance torques
    (N.m, acting on the arm) and a tip force (N, base frame, acting on the arm)."""

    current: Vec3 = (0.0, 0.0, 0.0)
    tau_d: Vec3 = (0.0, 0.0, 0.0)
    f_tip: Tuple[float, float] = (0.0, 0.0)


def joint_accelerations_py(arm: ArmParameters, q, qd, inputs: Inputs) -> Vec3:
    """qdd (rad/s2) for the state and the held inputs (the Python definition)."""
    tau = generalized_forces(arm, q, inputs.current, inputs.tau_d, inputs.f_tip)
    return accelerations(arm, q, qd, tau)


def joint_accelerations(arm: ArmParameters, q, qd, inputs: Inputs) -> Vec3:
    """qdd (rad/s2) for the state and the held inputs."""
    if _kernel is None:
        return joint_accelerations_py(arm, q, qd, inputs)
    return _kernel.accelerations(arm.coeffs, arm.kt_nm_per_a, q, qd, *inputs)


def step_rk4(arm: ArmParameters, q, qd, inputs: Inputs, h: float):
    """One classical Runge-Kutta step of length h (s); returns (q, qd) as float tuples.

    Written out per joint: this is the inner loop of every plant step (the definition; the
    compiled kernel repeats it operation for operation)."""
    f = joint_accelerations_py
    q0, q1, q2 = q
    v0, v1, v2 = qd
    a = f(arm, q, qd, inputs)
    hh = 0.5 * h
    qb = (q0 + hh * v0, q1 + hh * v1, q2 + hh * v2)
    vb = (v0 + hh * a[0], v1 + hh * a[1], v2 + hh * a[2])
    b = f(arm, qb, vb, inputs)
    qc = (q0 + hh * vb[0], q1 + hh * vb[1], q2 + hh * vb[2])
    vc = (v0 + hh * b[0], v1 + hh * b[1], v2 + hh * b[2])
    c = f(arm, qc, vc, inputs)
    qe = (q0 + h * vc[0], q1 + h * vc[1], q2 + h * vc[2])
    ve = (v0 + h * c[0], v1 + h * c[1], v2 + h * c[2])
    d = f(arm, qe, ve, inputs)
    h6 = h / 6.0
    return ((q0 + h6 * (v0 + 2.0 * (vb[0] + vc[0]) + ve[0]),
             q1 + h6 * (v1 + 2.0 * (vb[1] + vc[1]) + ve[1]),
             q2 + h6 * (v2 + 2.0 * (vb[2] + vc[2]) + ve[2])),
            (v0 + h6 * (a[0] + 2.0 * (b[0] + c[0]) + d[0]),
             v1 + h6 * (a[1] + 2.0 * (b[1] + c[1]) + d[1]),
             v2 + h6 * (a[2] + 2.0 * (b[2] + c[2]) + d[2])))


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
        if _kernel is not None:
            return _kernel.advance_rk4(arm.coeffs, arm.kt_nm_per_a, q, qd, *inputs, h, n)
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
