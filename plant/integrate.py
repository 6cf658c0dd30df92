"""Time integration of the arm with inputs held constant over a step (zero-order hold).

The default is classical RK4 on floats with internal sub-steps no longer than
``max_substep_s``: a communication step of 0.1-1 ms costs one to ten RK4 steps. The
adaptive solvers (scipy's DOP853 and LSODA; LSODA switches to Adams methods on non-stiff
problems, the family of the paper's ode113) take ``rtol`` / ``atol`` and at most
``max_evaluations`` evaluations of the right-hand side per call: a diverging state or a huge
input makes them take ever smaller steps, and the budget bounds that work. scipy is imported
only when an adaptive solver is used (``require_solver`` checks it is there): RK4 needs
numpy alone.

Every solver stops with ``IntegrationError`` (the cause, and how far into the step) when
the state or its acceleration overflows to non-finite values or the budget runs out.

``step_rk4`` and ``joint_accelerations_py`` are the definition in Python. When the package
is installed, ``advance`` and ``joint_accelerations`` run the same operations compiled
(plant/_dynamics_kernel.c, ``COMPILED``), which give the same doubles, bit for bit
(tests/test_dynamics_kernel.py), at about a tenth of the cost.

**The actuator lag** (``ArmParameters.tau_a_s`` > 0): the motor current i_a (A) follows the
commanded current I (``Inputs.current``) through di_a/dt = (I - i_a) / tau_a, the motor
torque is Kt i_a, and the state is (q, qd, i_a): ``advance_lagged`` (``step_rk4_lag``,
compiled as ``advance_rk4_lag``). I is held over a step, so i_a has the closed form
I + (i_a(0) - I) exp(-t / tau_a) there: every solver advances i_a by it (exact up to
rounding, and no stiffness however small tau_a is against the step), and integrates the
arm with the actual current at its stage times. ``advance`` (tau_a = 0, the ideal current
source) is the code of before the lag, operation for operation.
"""
from __future__ import annotations

import contextlib
import math
import sys
from typing import Callable, NamedTuple, Sequence, Tuple

import numpy as np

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
#: The solvers that need scipy.
ADAPTIVE = ("dop853", "lsoda")
#: Default budget of right-hand-side evaluations of an adaptive solver in one ``advance``:
#: a normal 1 ms step takes 20-70, a whole 3.14 s run in one step about 4000 at rtol 1e-12.
MAX_EVALUATIONS = 10000


class IntegrationError(ArithmeticError):
    """The integration over a step was stopped: ``cause`` (the message) says why, ``at_s``
    how far into the step (s) the integration had come when it was stopped."""

    def __init__(self, cause: str, at_s: float):
        super().__init__(cause)
        self.cause, self.at_s = cause, float(at_s)


class SolverUnavailable(ImportError):
    """An adaptive solver was chosen and scipy cannot be imported."""


def require_solver(solver: str) -> None:
    """Check that ``solver`` can run here: a known name, and scipy importable for the
    adaptive ones (ValueError / SolverUnavailable with a one-line message otherwise)."""
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {SOLVERS}")
    if solver in ADAPTIVE:
        _solve_ivp(solver)


def _solve_ivp(solver: str):
    try:
        from scipy.integrate import solve_ivp
    except ImportError as e:
        raise SolverUnavailable(
            f"solver {solver} needs scipy, which the Python interpreter {sys.executable} "
            f"cannot import ({type(e).__name__}: {e}); install scipy there or use solver "
            f"rk4") from None
    return solve_ivp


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
    return _rk4(arm, q, qd, inputs, inputs, inputs, h)


def _rk4(arm: ArmParameters, q, qd, ua: Inputs, ub: Inputs, ue: Inputs, h: float):
    """The RK4 step with the inputs of its stages at 0 (ua), h/2 (ub, two stages) and h
    (ue): all the same for an ideal current source, the lagged current's otherwise."""
    f = joint_accelerations_py
    q0, q1, q2 = q
    v0, v1, v2 = qd
    a = f(arm, q, qd, ua)
    hh = 0.5 * h
    qb = (q0 + hh * v0, q1 + hh * v1, q2 + hh * v2)
    vb = (v0 + hh * a[0], v1 + hh * a[1], v2 + hh * a[2])
    b = f(arm, qb, vb, ub)
    qc = (q0 + hh * vb[0], q1 + hh * vb[1], q2 + hh * vb[2])
    vc = (v0 + hh * b[0], v1 + hh * b[1], v2 + hh * b[2])
    c = f(arm, qc, vc, ub)
    qe = (q0 + h * vc[0], q1 + h * vc[1], q2 + h * vc[2])
    ve = (v0 + h * c[0], v1 + h * c[1], v2 + h * c[2])
    d = f(arm, qe, ve, ue)
    h6 = h / 6.0
    return ((q0 + h6 * (v0 + 2.0 * (vb[0] + vc[0]) + ve[0]),
             q1 + h6 * (v1 + 2.0 * (vb[1] + vc[1]) + ve[1]),
             q2 + h6 * (v2 + 2.0 * (vb[2] + vc[2]) + ve[2])),
            (v0 + h6 * (a[0] + 2.0 * (b[0] + c[0]) + d[0]),
             v1 + h6 * (a[1] + 2.0 * (b[1] + c[1]) + d[1]),
             v2 + h6 * (a[2] + 2.0 * (b[2] + c[2]) + d[2])))


def lag_decays(tau_a_s: float, h: float) -> Tuple[float, float]:
    """exp(-(h/2) / tau_a) and exp(-h / tau_a): how much of the gap between the actual and
    the commanded current is left after half a step and a step of h (s)."""
    return math.exp(-(0.5 * h) / tau_a_s), math.exp(-h / tau_a_s)


def step_rk4_lag(arm: ArmParameters, q, qd, i_a, inputs: Inputs, h: float,
                 decay_half: float, decay: float):
    """One RK4 step of length h (s) with the actuator lag; returns (q, qd, i_a).

    i_a (A) is the actual current at the start, ``inputs.current`` the command held over the
    step, (decay_half, decay) = ``lag_decays(arm.tau_a_s, h)``. The arm's stages see the
    actual current at their times (0, h/2, h/2, h), from its closed form; otherwise the
    operations of ``step_rk4``."""
    cmd, tau_d, f_tip = inputs
    g0, g1, g2 = i_a[0] - cmd[0], i_a[1] - cmd[1], i_a[2] - cmd[2]
    ua = Inputs((i_a[0], i_a[1], i_a[2]), tau_d, f_tip)
    ub = Inputs((cmd[0] + g0 * decay_half, cmd[1] + g1 * decay_half, cmd[2] + g2 * decay_half),
                tau_d, f_tip)
    ue = Inputs((cmd[0] + g0 * decay, cmd[1] + g1 * decay, cmd[2] + g2 * decay), tau_d, f_tip)
    q_new, qd_new = _rk4(arm, q, qd, ua, ub, ue, h)
    return q_new, qd_new, ue.current


def lagged_current(i_a, command, tau_a_s: float, t: float) -> Vec3:
    """The actual current (A) t (s) after it was i_a, with the command held: the closed form
    command + (i_a - command) exp(-t / tau_a)."""
    e = math.exp(-t / tau_a_s)
    return (command[0] + (i_a[0] - command[0]) * e, command[1] + (i_a[1] - command[1]) * e,
            command[2] + (i_a[2] - command[2]) * e)


def substeps(dt: float, max_substep_s: float) -> int:
    """Number of equal RK4 sub-steps so that none is longer than max_substep_s."""
    return max(1, math.ceil(dt / max_substep_s * (1.0 - 1e-12)))


def _rhs(arm: ArmParameters, inputs: Inputs):
    def rhs(_t, y):
        q, qd = y[:3].tolist(), y[3:].tolist()
        return [*qd, *joint_accelerations(arm, q, qd, inputs)]
    return rhs


def _finite(values) -> bool:
    # one sum for all (it overflows only if a value is huge: then look at each)
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


def _size(q, qd) -> str:
    return (f"|q| <= {max(map(abs, q)):.3g} rad, |qd| <= {max(map(abs, qd)):.3g} rad/s")


def _guarded_rhs(arm: ArmParameters, inputs: Inputs, solver: str, max_evaluations: int,
                 current_at: Callable[[float], Vec3] | None = None):
    """The right-hand side of ``_rhs`` (the same values), stopping the solver with
    IntegrationError when it is not finite or after ``max_evaluations`` calls. With
    ``current_at`` (the actuator lag) the motor current at time t is ``current_at(t)``."""
    calls = 0

    def rhs(t, y):
        nonlocal calls
        calls += 1
        q, qd = y[:3].tolist(), y[3:].tolist()
        if calls > max_evaluations:
            raise IntegrationError(
                f"{solver} used up its budget of {max_evaluations} right-hand-side "
                f"evaluations (max_evaluations): the state changes too fast to follow "
                f"({_size(q, qd)}; a diverging loop or a huge input?)", t)
        u = inputs if current_at is None else inputs._replace(current=current_at(t))
        try:
            qdd = joint_accelerations(arm, q, qd, u)
        except ValueError:  # cos(inf), H(nan) not positive definite: a non-finite state
            qdd = (math.nan,)
        f = [*qd, *qdd]
        if not _finite(f):
            raise IntegrationError(f"{solver}: the state or its acceleration overflowed to "
                                   f"non-finite values", t)
        return f
    return rhs


def _rk4_failure(arm: ArmParameters, q, qd, inputs: Inputs, h: float, n: int, i_a=None):
    """Where n RK4 sub-steps of h from (q, qd) fail (the sub-steps again, one by one, in the
    Python definition: the same doubles as the kernel): an IntegrationError. With i_a (the
    actual current) the sub-steps are those of the actuator lag."""
    decays = None if i_a is None else lag_decays(arm.tau_a_s, h)
    for k in range(n):
        try:
            if i_a is None:
                qn, qdn = step_rk4(arm, q, qd, inputs, h)
                ian = ()
            else:
                qn, qdn, ian = step_rk4_lag(arm, q, qd, i_a, inputs, h, *decays)
        except (ArithmeticError, ValueError):  # a stage's state was non-finite
            qn = qdn = (math.nan,)
            ian = ()
        if not _finite(qn + qdn + ian):
            return IntegrationError(
                f"rk4: the state or its acceleration overflowed to non-finite values in "
                f"sub-step {k + 1} of {n} (from {_size(q, qd)})", k * h)
        q, qd, i_a = qn, qdn, (ian if i_a is not None else None)
    return IntegrationError(f"rk4: failed in one of {n} sub-steps", 0.0)  # not reached


def advance(arm: ArmParameters, q, qd, inputs: Inputs, dt: float, solver: str = "rk4",
            max_substep_s: float = 1e-4, rtol: float = 1e-8, atol: float = 1e-10,
            max_evaluations: int = MAX_EVALUATIONS):
    """Integrate the state over dt (s) with the inputs held; returns (q, qd) tuples.

    IntegrationError when the state or its acceleration overflows to non-finite values, or
    an adaptive solver needs more than ``max_evaluations`` right-hand-side evaluations.
    The ideal current source only: an arm with an actuator lag needs ``advance_lagged``."""
    if arm.tau_a_s:
        raise ValueError(f"advance: the arm has an actuator lag (tau_a = {arm.tau_a_s!r} s); "
                         f"its state includes the current: use advance_lagged")
    if solver == "rk4":
        n = substeps(dt, max_substep_s)
        h = dt / n
        q0, qd0 = q, qd
        try:
            if _kernel is not None:
                q, qd = _kernel.advance_rk4(arm.coeffs, arm.kt_nm_per_a, q, qd, *inputs, h, n)
            else:
                for _ in range(n):
                    q, qd = step_rk4(arm, q, qd, inputs, h)
            finite = _finite(q + qd)
        except (ArithmeticError, ValueError):  # a non-finite state in some stage
            finite = False
        if not finite:
            with np.errstate(over="ignore", invalid="ignore"):  # (numpy floats in q0, qd0)
                raise _rk4_failure(arm, q0, qd0, inputs, h, n)
        return q, qd
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {SOLVERS}")
    solve_ivp = _solve_ivp(solver)
    with np.errstate(over="ignore", invalid="ignore"):  # (the solver's norms of huge values)
        sol = solve_ivp(_guarded_rhs(arm, inputs, solver, max_evaluations), (0.0, dt),
                        [*q, *qd], method=solver.upper(), rtol=rtol, atol=atol)
    if not sol.success:
        raise IntegrationError(f"{solver} failed: {sol.message}", sol.t[-1])
    y = sol.y[:, -1]
    return tuple(y[:3].tolist()), tuple(y[3:].tolist())


def advance_lagged(arm: ArmParameters, q, qd, i_a, inputs: Inputs, dt: float,
                   solver: str = "rk4", max_substep_s: float = 1e-4, rtol: float = 1e-8,
                   atol: float = 1e-10, max_evaluations: int = MAX_EVALUATIONS):
    """``advance`` with the actuator lag (``arm.tau_a_s`` > 0): the state (q, qd, i_a) over dt
    (s), ``inputs.current`` the commanded current held; returns (q, qd, i_a) tuples.

    i_a goes by its closed form (RK4: sub-step by sub-step, ``step_rk4_lag``; the adaptive
    solvers: the arm with the current at each time t, then i_a at dt). The same sub-steps,
    tolerances, budget and IntegrationError as ``advance``."""
    tau_a = arm.tau_a_s
    if not tau_a > 0:
        raise ValueError(f"advance_lagged needs an arm with tau_a > 0, got {tau_a!r} s: use "
                         f"advance")
    if solver == "rk4":
        n = substeps(dt, max_substep_s)
        h = dt / n
        q0, qd0, i0 = q, qd, i_a
        try:
            if _kernel is not None:
                q, qd, i_a = _kernel.advance_rk4_lag(arm.coeffs, arm.kt_nm_per_a, q, qd, *inputs,
                                                     h, n, i_a, tau_a)
            else:
                decays = lag_decays(tau_a, h)
                for _ in range(n):
                    q, qd, i_a = step_rk4_lag(arm, q, qd, i_a, inputs, h, *decays)
            finite = _finite(q + qd + i_a)
        except (ArithmeticError, ValueError):  # a non-finite state in some stage
            finite = False
        if not finite:
            with np.errstate(over="ignore", invalid="ignore"):
                raise _rk4_failure(arm, q0, qd0, inputs, h, n, i_a=tuple(i0))
        return q, qd, i_a
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {SOLVERS}")
    solve_ivp = _solve_ivp(solver)
    i0, cmd = tuple(i_a), inputs.current

    def current_at(t):
        return lagged_current(i0, cmd, tau_a, t)

    with np.errstate(over="ignore", invalid="ignore"):
        sol = solve_ivp(_guarded_rhs(arm, inputs, solver, max_evaluations, current_at),
                        (0.0, dt), [*q, *qd], method=solver.upper(), rtol=rtol, atol=atol)
    if not sol.success:
        raise IntegrationError(f"{solver} failed: {sol.message}", sol.t[-1])
    y = sol.y[:, -1]
    i_end = current_at(dt)
    if not _finite(i_end):
        raise IntegrationError(f"{solver}: the motor current overflowed to non-finite values",
                               dt)
    return tuple(y[:3].tolist()), tuple(y[3:].tolist()), i_end


def integrate_reference(arm: ArmParameters, q0: Sequence[float], qd0: Sequence[float],
                        inputs_at: Callable[[float], Inputs], times: Sequence[float],
                        rtol: float = 1e-11, atol: float = 1e-13) -> np.ndarray:
    """High-accuracy solution (DOP853) with inputs held over each interval of ``times``.

    ``inputs_at(t_k)`` gives the inputs held on [t_k, t_k+1). Returns an array of shape
    (len(times), 6) with (q, qd) at each time.
    """
    solve_ivp = _solve_ivp("dop853")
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
