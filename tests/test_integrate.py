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


def test_unknown_solver():
    with pytest.raises(ValueError, match="unknown solver"):
        advance(PAPER_ARM, tuple(Q0), tuple(QD0), Inputs(), 1e-3, solver="euler")
