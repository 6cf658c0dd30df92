import math

import numpy as np
import pytest

from plant import (PAPER_ARM, PHI0_RAD, TIP_START_M, UnreachableError, augmented_jacobian,
                   augmented_jacobian_dot_qd, inverse_kinematics, jacobian, jacobian_dot_qd,
                   tip_position, tip_velocity)

RNG = np.random.default_rng(7)


def test_spec_start_configuration():
    q0 = inverse_kinematics(TIP_START_M, PHI0_RAD)
    # SPEC section 2 prints q0 to six decimals
    np.testing.assert_allclose(q0, [-0.098071, 0.836220, -0.359066], atol=5e-6)
    np.testing.assert_allclose(tip_position(q0), TIP_START_M, atol=1e-14)
    assert math.isclose(q0.sum(), PHI0_RAD, abs_tol=1e-15)


@pytest.mark.parametrize("elbow", ["up", "down"])
def test_inverse_kinematics_round_trip(elbow):
    for _ in range(50):
        q = RNG.uniform(-2.5, 2.5, 3)
        q[1] = abs(q[1]) + 0.05 if elbow == "up" else -abs(q[1]) - 0.05
        got = inverse_kinematics(tip_position(q), q.sum(), elbow=elbow)
        np.testing.assert_allclose(tip_position(got), tip_position(q), atol=1e-12)
        np.testing.assert_allclose(np.angle(np.exp(1j * (got - q))), 0, atol=1e-9)


def test_unreachable_point_is_a_clear_error():
    with pytest.raises(UnreachableError, match="unreachable.*reach"):
        inverse_kinematics((0.5, 0.5 + 0.1), PHI0_RAD)  # the paper's typo centre, top of circle
    with pytest.raises(ValueError, match="finite"):
        inverse_kinematics((float("nan"), 0.2), PHI0_RAD)


def test_jacobian_matches_finite_differences():
    for _ in range(20):
        q = RNG.uniform(-3, 3, 3)
        eps = 1e-6
        fd = np.column_stack([(tip_position(q + eps * e) - tip_position(q - eps * e)) / (2 * eps)
                              for e in np.eye(3)])
        np.testing.assert_allclose(jacobian(q), fd, atol=1e-9)
        ja = augmented_jacobian(q)
        np.testing.assert_array_equal(ja[2], np.ones(3))


def test_jdot_qd_matches_finite_differences_along_a_motion():
    for _ in range(20):
        q, qd = RNG.uniform(-3, 3, 3), RNG.uniform(-4, 4, 3)
        eps = 1e-6
        # d/dt (J(q) qd) at constant qd is Jdot qd
        fd = (jacobian(q + eps * qd) @ qd - jacobian(q - eps * qd) @ qd) / (2 * eps)
        np.testing.assert_allclose(jacobian_dot_qd(q, qd), fd, atol=1e-7)
        np.testing.assert_allclose(augmented_jacobian_dot_qd(q, qd)[:2], fd, atol=1e-7)
        np.testing.assert_allclose(tip_velocity(q, qd), jacobian(q) @ qd, atol=1e-15)


def test_reach():
    assert math.isclose(PAPER_ARM.reach_m, 0.6736)
