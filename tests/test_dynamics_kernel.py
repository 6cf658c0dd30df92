"""plant/_dynamics_kernel.c held to plant/'s Python definition: the same doubles, bit for bit.

The Python code (dynamics.py, integrate.step_rk4) is itself held to an RNEA and to
conservation laws in test_dynamics.py / test_integrate.py; the kernel repeats its operations
in the same order, so any difference at all is a defect.
"""
import math

import numpy as np
import pytest

from plant import PAPER_ARM, ArmParameters, Inputs
from plant import integrate
from plant.integrate import (advance, advance_lagged, joint_accelerations,
                             joint_accelerations_py, lag_decays, python_definition, step_rk4,
                             step_rk4_lag)

kernel = integrate._kernel
RNG = np.random.default_rng(17)
ARMS = (PAPER_ARM,
        ArmParameters(lengths_m=(0.3, 0.25, 0.12), masses_kg=(2.0, 1.2, 0.5), payload_kg=0.3,
                      kt_nm_per_a=0.7))


def random_case():
    q = tuple(RNG.uniform(-math.pi, math.pi, 3).tolist())
    qd = tuple(RNG.normal(scale=3.0, size=3).tolist())
    f_tip = tuple(RNG.normal(scale=50.0, size=2).tolist()) if RNG.random() < 0.7 else (0.0, 0.0)
    u = Inputs(tuple(RNG.normal(size=3).tolist()), tuple(RNG.normal(scale=5, size=3).tolist()),
               f_tip)
    return q, qd, u


def test_the_kernel_is_built_and_used():
    # pip install builds it; without it the plant runs the (slower) Python definition
    assert integrate.COMPILED


@pytest.mark.parametrize("arm", ARMS, ids=("paper", "other"))
def test_accelerations_are_bit_identical(arm):
    for _ in range(2000):
        q, qd, u = random_case()
        assert joint_accelerations(arm, q, qd, u) == joint_accelerations_py(arm, q, qd, u)


@pytest.mark.parametrize("arm", ARMS, ids=("paper", "other"))
def test_rk4_steps_are_bit_identical(arm):
    for _ in range(300):
        q, qd, u = random_case()
        h, n = float(RNG.uniform(1e-5, 1e-3)), int(RNG.integers(1, 12))
        want = (q, qd)
        for _ in range(n):
            want = step_rk4(arm, *want, u, h)
        got = kernel.advance_rk4(arm.coeffs, arm.kt_nm_per_a, q, qd, *u, h, n)
        assert got == want


@pytest.mark.parametrize("arm", ARMS, ids=("paper", "other"))
def test_rk4_steps_with_the_actuator_lag_are_bit_identical(arm):
    """dynamics_core.h's step_rk4_lag (and its lag_decays) against integrate.step_rk4_lag:
    the same doubles, for time constants from far below to far above the step."""
    from dataclasses import replace
    for _ in range(300):
        q, qd, u = random_case()
        i_a = tuple(RNG.normal(size=3).tolist())
        tau_a = float(10.0 ** RNG.uniform(-7, -1))
        h, n = float(RNG.uniform(1e-5, 1e-3)), int(RNG.integers(1, 12))
        want = (q, qd, i_a)
        for _ in range(n):
            want = step_rk4_lag(replace(arm, tau_a_s=tau_a), *want[:2], want[2], u, h,
                                *lag_decays(tau_a, h))
        got = kernel.advance_rk4_lag(arm.coeffs, arm.kt_nm_per_a, q, qd, *u, h, n, i_a, tau_a)
        assert got == want


def test_advance_lagged_is_the_python_definition_bit_for_bit():
    from dataclasses import replace
    arm = replace(PAPER_ARM, tau_a_s=3e-4)
    q, qd, u = random_case()
    i_a = (0.2, -0.1, 0.4)
    got = advance_lagged(arm, q, qd, i_a, u, 0.05, max_substep_s=1e-4)   # 500 sub-steps
    with python_definition():
        assert advance_lagged(arm, q, qd, i_a, u, 0.05, max_substep_s=1e-4) == got
    want = (q, qd, i_a)
    for _ in range(500):
        want = step_rk4_lag(arm, *want[:2], want[2], u, 0.05 / 500, *lag_decays(3e-4, 1e-4))
    assert got == want


def test_advance_uses_the_kernel_for_rk4_and_matches_a_long_python_run():
    q, qd, u = random_case()
    got = advance(PAPER_ARM, q, qd, u, 0.05, max_substep_s=1e-4)     # 500 sub-steps
    want = (q, qd)
    for _ in range(500):
        want = step_rk4(PAPER_ARM, *want, u, 0.05 / 500)
    assert got == want


def test_errors_are_pythons():
    arm, u = PAPER_ARM, Inputs((0.1, 0.2, 0.3), (0.0, 0.0, 0.0), (1.0, 0.0))
    for q in ((0.0, math.inf, 0.0), (math.inf, 0.0, 0.0), (0.0, 0.0, -math.inf)):
        with pytest.raises(ValueError, match="math domain error"):
            joint_accelerations_py(arm, q, (0.0, 0.0, 0.0), u)
        with pytest.raises(ValueError, match="math domain error"):
            joint_accelerations(arm, q, (0.0, 0.0, 0.0), u)
    nan = (0.0, math.nan, 0.0)
    for f in (joint_accelerations_py, joint_accelerations):
        with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
            f(arm, nan, (0.0, 0.0, 0.0), u)
    with pytest.raises(ValueError, match="q: expected 3 values, got 2"):
        kernel.accelerations(arm.coeffs, 1.0, (0.0, 0.0), (0.0,) * 3, *u)
    with pytest.raises(TypeError, match="7 arguments"):
        kernel.accelerations(arm.coeffs, 1.0)
    with pytest.raises(TypeError, match="11 arguments"):
        kernel.advance_rk4_lag(arm.coeffs, 1.0, (0.0,) * 3, (0.0,) * 3, *u, 1e-4, 1)
    with pytest.raises(ValueError, match="i_a: expected 3 values, got 2"):
        kernel.advance_rk4_lag(arm.coeffs, 1.0, (0.0,) * 3, (0.0,) * 3, *u, 1e-4, 1,
                               (0.0, 0.0), 1e-3)
    with pytest.raises(ValueError, match="math domain error"):
        kernel.advance_rk4_lag(arm.coeffs, 1.0, (0.0, math.inf, 0.0), (0.0,) * 3, *u, 1e-4, 1,
                               (0.0,) * 3, 1e-3)
