import numpy as np
import pytest

from plant import PAPER_ARM, Inputs, advance, integrate_reference, kinetic_energy
from plant.params import uniform_rods

from reference_rnea import angular_momentum_about_base
from reference_rnea import kinetic_energy as reference_kinetic_energy

Q0 = np.array([0.3, -1.1, 0.7])
QD0 = np.array([2.0, -3.0, 4.5])


def bodies_of(arm):
    bodies = [(i, arm.coms_m[i], arm.masses_kg[i], arm.inertia_kgm2[i]) for i in range(3)]
    bodies.append((2, arm.lengths_m[2], arm.payload_kg, 0.0))
    return bodies


@pytest.mark.parametrize("arm", [PAPER_ARM, uniform_rods()], ids=["point masses", "rods"])
def test_unforced_motion_conserves_energy_and_base_angular_momentum(arm):
    """Our default integrator (RK4, 0.1 ms sub-steps) over 1 s of free motion."""
    bodies = bodies_of(arm)
    q, qd = tuple(Q0), tuple(QD0)
    e0 = reference_kinetic_energy(arm.lengths_m, bodies, Q0, QD0)
    l0 = angular_momentum_about_base(arm.lengths_m, bodies, Q0, QD0)
    assert kinetic_energy(Q0, QD0, arm) == pytest.approx(e0, rel=1e-13)
    worst_e = worst_l = 0.0
    for _ in range(1000):
        q, qd = advance(arm, q, qd, Inputs(), 1e-3)
        worst_e = max(worst_e, abs(reference_kinetic_energy(arm.lengths_m, bodies, q, qd) / e0 - 1))
        worst_l = max(worst_l, abs(angular_momentum_about_base(arm.lengths_m, bodies, q, qd) / l0 - 1))
    assert worst_e < 1e-9
    assert worst_l < 1e-9


def test_adaptive_solvers_agree_with_rk4():
    u = Inputs(current=(0.4, -0.2, 0.1), tau_d=(0.01, 0, -0.02), f_tip=(0.5, -0.3))
    ref = integrate_reference(PAPER_ARM, Q0, QD0, lambda t: u, [0.0, 0.05])[-1]
    q, qd = tuple(Q0), tuple(QD0)
    for _ in range(50):
        q, qd = advance(PAPER_ARM, q, qd, u, 1e-3)
    np.testing.assert_allclose(np.r_[q, qd], ref, atol=1e-10)
    for solver in ("dop853", "lsoda"):
        q, qd = advance(PAPER_ARM, tuple(Q0), tuple(QD0), u, 0.05, solver=solver, rtol=1e-10,
                        atol=1e-12)
        np.testing.assert_allclose(np.r_[q, qd], ref, atol=1e-7)


@pytest.mark.parametrize("solver", ["rk4", "dop853", "lsoda"])
def test_tau_a_zero_is_the_ideal_current_source_of_before(solver):
    """tau_a = 0 (the default) is the arm of before the actuator lag: the same parameters,
    and advance the same code (the numbers of before: test_regression.py)."""
    from dataclasses import replace
    from plant import ArmParameters
    arm = replace(PAPER_ARM, tau_a_s=0.0)
    assert arm == PAPER_ARM == ArmParameters(tau_a_s=0)
    u = Inputs(current=(0.4, -0.2, 0.1), tau_d=(0.01, 0, -0.02), f_tip=(0.5, -0.3))
    assert advance(arm, Q0_, QD0_, u, 1e-3, solver) == advance(PAPER_ARM, Q0_, QD0_, u, 1e-3,
                                                                 solver)


def test_unknown_solver():
    with pytest.raises(ValueError, match="unknown solver"):
        advance(PAPER_ARM, tuple(Q0), tuple(QD0), Inputs(), 1e-3, solver="euler")


HUGE = Inputs(current=(1e12, 0.0, 0.0))  # 2.6e11 N.m on joint 1: no solver can follow
Q0_, QD0_ = tuple(Q0.tolist()), tuple(QD0.tolist())  # floats, as the FMU has them


@pytest.mark.parametrize("solver", ["dop853", "lsoda"])
def test_adaptive_solvers_stop_at_their_budget_of_evaluations(solver):
    """A huge input makes an adaptive solver shrink its steps without end (minutes or
    forever in one step before): the budget of right-hand-side evaluations stops it with
    IntegrationError, naming the solver, the budget and how far it came."""
    import time
    from plant.integrate import IntegrationError
    t0 = time.perf_counter()
    with pytest.raises(IntegrationError, match=rf"^{solver} used up its budget of 500 "
                                               r"right-hand-side evaluations") as e:
        advance(PAPER_ARM, Q0_, QD0_, HUGE, 1e-3, solver=solver,
                max_evaluations=500)
    print(f"{solver}: stopped after {time.perf_counter() - t0:.3f} s at {e.value.at_s:.3g} s "
          f"into the step")
    assert 0.0 <= e.value.at_s < 1e-3
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("solver", ["dop853", "lsoda"])
@pytest.mark.parametrize("qd, u", [
    ((1e200, 0.0, 0.0), Inputs()),  # qd^2 in the bias terms overflows
    (QD0_, Inputs(current=(1e308, 0.0, 0.0), tau_d=(1.7e308, 0.0, 0.0))),  # the torque
], ids=["state", "torque"])
def test_adaptive_solvers_stop_when_the_right_hand_side_overflows(solver, qd, u):
    from plant.integrate import IntegrationError
    with pytest.raises(IntegrationError, match=rf"^{solver}: the state or its acceleration "
                                               r"overflowed to non-finite values$") as e:
        advance(PAPER_ARM, Q0_, qd, u, 1e-3, solver=solver)
    assert e.value.at_s == 0.0


@pytest.mark.parametrize("solver", ["dop853", "lsoda"])
def test_the_guarded_right_hand_side_leaves_normal_solutions_unchanged(solver):
    """The budget and the checks change nothing of a normal step: the same doubles as
    solve_ivp on the plain right-hand side."""
    from scipy.integrate import solve_ivp
    from plant.integrate import _rhs
    u = Inputs(current=(0.4, -0.2, 0.1), tau_d=(0.01, 0, -0.02), f_tip=(0.5, -0.3))
    for dt in (1e-4, 1e-3, 0.05):
        got = advance(PAPER_ARM, Q0_, QD0_, u, dt, solver=solver)
        plain = solve_ivp(_rhs(PAPER_ARM, u), (0.0, dt), [*Q0, *QD0], method=solver.upper(),
                          rtol=1e-8, atol=1e-10).y[:, -1]
        assert got == (tuple(plain[:3].tolist()), tuple(plain[3:].tolist()))


@pytest.mark.parametrize("compiled", [True, False], ids=["kernel", "python definition"])
def test_rk4_overflow_is_an_integration_error_naming_the_sub_step(compiled):
    """RK4 with a huge current: the state overflows in the second 0.1 ms sub-step; that is
    what it says (not 'LinAlgError: matrix is not positive definite')."""
    import contextlib
    from plant.integrate import IntegrationError, python_definition
    with python_definition() if not compiled else contextlib.nullcontext():
        with pytest.raises(IntegrationError, match=r"^rk4: the state or its acceleration "
                                                   r"overflowed to non-finite values in "
                                                   r"sub-step 2 of 10 \(from \|q\| <= ") as e:
            advance(PAPER_ARM, Q0_, QD0_, HUGE, 1e-3)
    assert e.value.at_s == pytest.approx(1e-4, rel=1e-12)


def test_require_solver_names_what_is_missing(monkeypatch):
    import sys
    from plant.integrate import SolverUnavailable, require_solver
    require_solver("rk4")
    require_solver("lsoda")
    with pytest.raises(ValueError, match="unknown solver 'euler'"):
        require_solver("euler")
    monkeypatch.setitem(sys.modules, "scipy", None)  # as if scipy were not installed
    monkeypatch.delitem(sys.modules, "scipy.integrate", raising=False)
    require_solver("rk4")
    with pytest.raises(SolverUnavailable, match=r"^solver dop853 needs scipy, which the Python "
                                                rf"interpreter {sys.executable} cannot import"):
        require_solver("dop853")
