import numpy as np
import pytest

from plant import PAPER_ARM, bias_forces, forward_dynamics, jacobian, mass_matrix
from plant.params import ArmParameters, ParameterError, uniform_rods

from reference_rnea import bias as rnea_bias
from reference_rnea import mass_matrix as rnea_mass_matrix
from reference_rnea import point_mass_bodies

RNG = np.random.default_rng(2024)
STATES = [(RNG.uniform(-np.pi, np.pi, 3), RNG.uniform(-5, 5, 3)) for _ in range(50)]


def bodies_of(arm: ArmParameters):
    """The arm as RNEA bodies, built from the raw parameters (no payload merging)."""
    bodies = [(i, arm.coms_m[i], arm.masses_kg[i], arm.inertia_kgm2[i]) for i in range(3)]
    bodies.append((2, arm.lengths_m[2], arm.payload_kg, 0.0))
    return bodies


ARMS = {
    "paper point masses": PAPER_ARM,
    "uniform rods": uniform_rods(),
    "odd distribution": ArmParameters(lengths_m=(0.3, 0.25, 0.15), masses_kg=(1.2, 0.7, 0.4),
                                      payload_kg=0.3, com_m=(0.1, 0.2, 0.05),
                                      inertia_kgm2=(0.01, 0.004, 0.002)),
}


@pytest.mark.parametrize("name", ARMS)
def test_mass_matrix_and_bias_match_recursive_newton_euler(name):
    arm = ARMS[name]
    for q, qd in STATES:
        np.testing.assert_allclose(mass_matrix(q, arm), rnea_mass_matrix(arm.lengths_m, bodies_of(arm), q),
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(bias_forces(q, qd, arm), rnea_bias(arm.lengths_m, bodies_of(arm), q, qd),
                                   rtol=0, atol=1e-12)


def test_point_mass_reference_model_is_the_papers():
    bodies = point_mass_bodies(PAPER_ARM.lengths_m, PAPER_ARM.masses_kg, PAPER_ARM.payload_kg)
    assert bodies == bodies_of(PAPER_ARM)
    # SPEC section 1: H33 = 0.0084 kg m^2 for point masses
    assert mass_matrix(np.zeros(3))[2, 2] == pytest.approx(0.0084, rel=1e-12)


@pytest.mark.parametrize("name", ARMS)
def test_mass_matrix_symmetric_positive_definite(name):
    for q, _ in STATES:
        h = mass_matrix(q, ARMS[name])
        np.testing.assert_array_equal(h, h.T)
        assert np.linalg.eigvalsh(h).min() > 0


def test_hdot_minus_2c_is_skew_symmetric():
    """With C from the Christoffel symbols of H (by finite differences of H), Hdot - 2C is
    skew-symmetric, and C qd equals h."""
    eps = 1e-6
    for q, qd in STATES:
        dH = [(mass_matrix(q + eps * e) - mass_matrix(q - eps * e)) / (2 * eps) for e in np.eye(3)]
        C = np.zeros((3, 3))
        for i in range(3):
            for j in range(3):
                C[i, j] = sum(0.5 * (dH[k][i, j] + dH[j][i, k] - dH[i][j, k]) * qd[k] for k in range(3))
        Hdot = sum(dH[k] * qd[k] for k in range(3))
        N = Hdot - 2 * C
        np.testing.assert_allclose(N, -N.T, atol=1e-8)
        np.testing.assert_allclose(C @ qd, bias_forces(q, qd), atol=1e-8)


def test_forward_dynamics_inverts_rnea_with_external_loads():
    arm = PAPER_ARM
    bodies = bodies_of(arm)
    for q, qd in STATES[:20]:
        current, tau_d, f = RNG.normal(size=3), RNG.normal(size=3), RNG.normal(size=2)
        qdd = forward_dynamics(q, qd, current, tau_d, f, arm)
        applied = arm.kt_nm_per_a * current + tau_d + jacobian(q, arm).T @ f
        np.testing.assert_allclose(rnea_mass_matrix(arm.lengths_m, bodies, q) @ qdd
                                   + rnea_bias(arm.lengths_m, bodies, q, qd), applied, atol=1e-12)


@pytest.mark.parametrize("kwargs, match", [
    (dict(lengths_m=(0.25, -0.1, 0.2)), r"l\[2\] = -0.1 must be > 0"),
    (dict(masses_kg=(0.25, 0.0, 0.2)), r"m\[2\] = 0.0 must be > 0"),
    (dict(payload_kg=float("nan")), "m_payload = nan is not finite"),
    (dict(kt_nm_per_a=0.0), "Kt = 0.0 must be > 0"),
    (dict(inertia_kgm2=(0, -1, 0)), r"inertia\[2\] = -1.0 must be >= 0"),
    (dict(tau_a_s=-1e-4), "tau_a = -0.0001 must be >= 0"),
    (dict(tau_a_s=float("inf")), "tau_a = inf is not finite"),
])
def test_bad_parameters_are_named(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        ArmParameters(**kwargs)
