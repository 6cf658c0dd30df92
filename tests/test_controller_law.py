"""Each mode's control law against a direct numpy evaluation of the SPEC's equations."""
import math

import numpy as np
import pytest

from controller.law import ControllerConfig, ControllerState, Measurement, Mode, advance, control
from controller.rmac import PDGains
from controller.trajectory import Circle, Sample
from harness.engine.master import LoopSolver
from plant import PAPER_ARM, augmented_jacobian, augmented_jacobian_dot_qd, forward_dynamics
from plant import mass_matrix, tip_position, tip_velocity

RNG = np.random.default_rng(11)
KT = PAPER_ARM.kt_nm_per_a


def sym6(m):
    return (m[0, 0], m[0, 1], m[0, 2], m[1, 1], m[1, 2], m[2, 2])


def random_case():
    q = RNG.uniform([-0.7, 0.8, -1.3], [0.1, 2.1, -0.35])
    meas = Measurement(tuple(q), tuple(RNG.normal(size=3)), tuple(RNG.normal(size=3) * 5),
                       tuple(RNG.normal(size=3) * 0.1))
    ref = Sample(*RNG.uniform([0.4, 0.1, -0.2, -0.2, -0.4, -0.4], [0.6, 0.3, 0.2, 0.2, 0.4, 0.4]))
    a = RNG.normal(size=(3, 3)) * 0.01
    inertia = mass_matrix(q) + a @ a.T  # some symmetric positive definite IN
    return meas, ref, inertia


def spec_equations(meas, ref, inertia, gains, phi0, mode):
    """SPEC section 3, written out with numpy."""
    q, qd = np.array(meas.q), np.array(meas.qd)
    x = np.r_[tip_position(q), q.sum()]
    xd = np.r_[tip_velocity(q, qd), qd.sum()]
    x_bar = np.array([ref.x, ref.y, phi0])
    xd_bar = np.array([ref.xd, ref.yd, 0.0])
    xdd_bar = np.array([ref.xdd, ref.ydd, 0.0])
    xdd_ref = xdd_bar + gains.kd * (xd_bar - xd) + gains.kp * (x_bar - x)
    qdd_ref = np.linalg.solve(augmented_jacobian(q), xdd_ref - augmented_jacobian_dot_qd(q, qd))
    td = np.array(meas.tau) - inertia @ np.array(meas.qdd)
    ic = inertia @ qdd_ref / KT
    ia = ic if mode == Mode.PD else ic + td / KT
    return ia, td, qdd_ref


@pytest.mark.parametrize("mode", list(Mode))
def test_each_mode_against_the_spec_equations(mode):
    config = ControllerConfig(mode=mode, gains=PDGains(800, 600), phi0_rad=0.379083)
    for _ in range(30):
        meas, ref, inertia = random_case()
        out = control(config, lambda q: sym6(inertia), ControllerState(), 0.0, meas, ref)
        ia, td, qdd_ref = spec_equations(meas, ref, inertia, config.gains, config.phi0_rad, mode)
        np.testing.assert_allclose(out.rmac.qdd_ref, qdd_ref, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(out.td_raw, td, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(out.current, ia, rtol=1e-10, atol=1e-10)
        assert not out.rmac.damped


def test_solved_loop_gives_qdd_equal_to_qdd_ref_for_any_inertia():
    """The key property behind SPEC section 4: with the algebraic loop solved, the AFC
    current makes the plant's acceleration equal to qdd_ref whatever IN is."""
    config = ControllerConfig(mode=Mode.AFCAFL)
    for _ in range(10):
        meas, ref, inertia = random_case()
        diag = np.diag(np.diag(inertia)) * RNG.uniform(0.5, 2.0)
        est = lambda q: sym6(diag)
        tau_d, f = RNG.normal(size=3), RNG.normal(size=2)

        def closed(i):
            i = np.asarray(i)
            qdd = forward_dynamics(meas.q, meas.qd, i, tau_d, f)
            m = Measurement(meas.q, meas.qd, tuple(qdd), tuple(KT * i))
            return np.array(control(config, est, ControllerState(), 0.0, m, ref).current) - i

        current = LoopSolver().solve(closed, np.zeros(3))
        qdd = forward_dynamics(meas.q, meas.qd, current, tau_d, f)
        out = control(config, est, ControllerState(), 0.0, meas, ref)
        np.testing.assert_allclose(qdd, out.rmac.qdd_ref, rtol=1e-8, atol=1e-8)


def test_stretched_arm_gets_a_damped_solve_not_an_exception():
    config = ControllerConfig(mode=Mode.AFCAFL)
    meas = Measurement((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    out = control(config, lambda q: sym6(mass_matrix(q)), ControllerState(), 0.0, meas,
                  Circle().start)
    assert out.rmac.damped and abs(out.rmac.det_ja) < 1e-12
    assert all(math.isfinite(c) for c in out.current)


def test_td_filter_is_a_first_order_low_pass_advanced_only_by_advance():
    tau_f, h = 0.004, 1e-3
    config = ControllerConfig(mode=Mode.AFC_MODEL, td_filter_s=tau_f)
    est = lambda q: sym6(mass_matrix(q))
    meas, ref, _ = random_case()
    state = ControllerState()
    first = control(config, est, state, 0.0, meas, ref)
    np.testing.assert_array_equal(first.td_estimate, first.td_raw)  # initialised at t = 0
    state = advance(config, state, first, 0.0, h)
    meas2 = Measurement(meas.q, meas.qd, tuple(np.array(meas.qdd) + 1.0), meas.tau)
    again = [control(config, est, state, h, meas2, ref) for _ in range(2)]
    assert again[0] == again[1]  # no hidden state change without advance
    a = h / (tau_f + h)
    want = np.array(first.td_estimate) + a * (np.array(again[0].td_raw) - first.td_estimate)
    np.testing.assert_allclose(again[0].td_estimate, want, rtol=1e-13)


def test_inertia_sample_and_hold():
    calls = []

    def est(q):
        calls.append(q)
        return sym6(mass_matrix(q))

    config = ControllerConfig(mode=Mode.AFCAFL_FULL, in_sample_s=0.01)
    state = ControllerState()
    meas, ref, _ = random_case()
    h = 1e-3
    held = None
    for k in range(25):
        q = tuple(np.array(meas.q) + 0.01 * k)
        m = Measurement(q, meas.qd, meas.qdd, meas.tau)
        out = control(config, est, state, k * h, m, ref)
        if k % 10 == 0:
            held = out.inertia
            assert calls[-1] == q
        assert out.inertia == held
        state = advance(config, state, out, k * h, h)
    assert len(calls) == 3  # at 0, 10 and 20 ms


def test_bad_configuration_names_the_parameter():
    with pytest.raises(ValueError, match="Kp = -1"):
        PDGains(-1, 600)
    with pytest.raises(ValueError, match=r"Kt = 0.0 must be > 0"):
        ControllerConfig(kt_nm_per_a=0.0)
    with pytest.raises(ValueError, match=r"l\[2\] = nan is not finite"):
        ControllerConfig(lengths_m=(0.25, float("nan"), 0.2))


def test_in_scale_multiplies_the_estimate():
    meas, ref, inertia = random_case()
    base = control(ControllerConfig(mode=Mode.AFCAFL_FULL), lambda q: sym6(inertia),
                   ControllerState(), 0.0, meas, ref)
    half = control(ControllerConfig(mode=Mode.AFCAFL_FULL, in_scale=0.5),
                   lambda q: sym6(inertia), ControllerState(), 0.0, meas, ref)
    np.testing.assert_allclose(half.inertia, 0.5 * np.array(base.inertia), rtol=1e-15)
