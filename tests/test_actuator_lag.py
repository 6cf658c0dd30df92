"""The actuator lag (issue 14, item 3): the plant's parameter tau_a (s).

With tau_a > 0 the motor current i_a follows the commanded current I through
di_a/dt = (I - i_a) / tau_a from i_a = 0, the motor torque (and the torque sensor, output
tau) is Kt i_a, and i_a is part of the plant's state. With tau_a = 0 (the default) the plant
is the ideal current source of before, bit for bit (also tests/test_regression.py,
tests/test_dynamics_kernel.py, tests/test_integrate.py).

Over a (sub-)step the command is held, so every solver advances i_a by its closed form
I + (i_a - I) exp(-t / tau_a) (plant/integrate.py): the step response is exact up to
rounding, whatever tau_a is against the step. The bound used below: each RK4 sub-step
computes i <- I + (i - I) e with e = exp(-h / tau_a) correctly rounded to within 1 ulp by
libm; each sub-step adds at most about 2 ulps of |I| (the subtraction, product and sum) and
the error of e makes e^N off by at most N ulps relative, so after N sub-steps
|i_a - I (1 - exp(-t/tau_a))| <= 4 N eps |I|, plus 2 ulps for tau / Kt (eps = 2^-52).
(Integrating i_a with RK4 itself would have given a relative error of about
(h/tau_a)^5 / 120 per sub-step: 3e-7 at h = tau_a / 10, 2 % at h = tau_a, and RK4 diverges
for h > 2.79 tau_a; the closed form has none of that.)
"""
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from harness.engine.fmu import FmuError, Instance
from plant import PAPER_ARM, SOLVERS, Inputs, advance
from plant.integrate import (IntegrationError, advance_lagged, lag_decays, lagged_current,
                             python_definition, step_rk4_lag)

EPS = 2.0 ** -52
Q = ["q[1]", "q[2]", "q[3]"]
QD = ["qd[1]", "qd[2]", "qd[3]"]
QDD = ["qdd[1]", "qdd[2]", "qdd[3]"]
TAU = ["tau[1]", "tau[2]", "tau[3]"]
I = ["I[1]", "I[2]", "I[3]"]
INPUTS = I + ["tau_d[1]", "tau_d[2]", "tau_d[3]", "F_tip[1]", "F_tip[2]"]
OUTPUTS = Q + QD + QDD + TAU + ["x", "y", "xd", "yd"]
KT = PAPER_ARM.kt_nm_per_a
COMMAND_A = (1.5, -0.8, 0.3)
Q0 = (0.3, -1.1, 0.7)
QD0 = (2.0, -3.0, 4.5)


def lagged_arm(tau_a_s):
    return replace(PAPER_ARM, tau_a_s=tau_a_s)


# --- the step response, through the FMU -------------------------------------------------------

@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("tau_a, steps", [
    (1e-3, [1e-4] * 80),                              # 8 time constants, 1 sub-step each
    (1e-4, [1e-4] * 10 + [1e-3] * 2),                 # the step as long as tau_a, then 10x
    (2e-5, [1e-4] * 5),                               # tau_a 5x below the sub-step
    (1e-3, [3e-4, 7e-4, 1e-4, 2.5e-3, 1e-3, 5e-4]),   # variable communication steps
], ids=["tau1ms", "tau0.1ms", "tau20us-stiff", "variable-steps"])
def test_step_response_is_the_closed_form(plant_fmu, solver, tau_a, steps):
    """A constant commanded current from rest: tau / Kt follows I (1 - exp(-t/tau_a)) to the
    rounding bound of the module docstring, in every solver, at t = 0 too (tau = 0: the
    motors start at rest)."""
    with Instance(plant_fmu, "arm") as arm:
        arm.initialize({"tau_a": tau_a, "solver": SOLVERS.index(solver) + 1})
        arm.set_real(INPUTS, [*COMMAND_A, 0.0, 0.0, 0.0, 0.0, 0.0])
        assert arm.get_real(TAU).tolist() == [0.0, 0.0, 0.0]
        t, substeps, worst = 0.0, 0, 0.0
        for h in steps:
            arm.do_step(t, h)
            t += h
            substeps += max(1, math.ceil(h / 1e-4 * (1 - 1e-12))) if solver == "rk4" else 1
            want = np.array(COMMAND_A) * -math.expm1(-t / tau_a)
            err = np.abs(arm.get_real(TAU) / KT - want)
            bound = (4 * substeps + 2) * EPS * np.abs(COMMAND_A)
            assert (err <= bound).all(), (t, err, bound)
            worst = max(worst, (err / np.abs(COMMAND_A)).max())
        print(f"{solver}, tau_a = {tau_a:g} s: max |tau/Kt - I (1 - exp(-t/tau_a))| / |I| = "
              f"{worst:.2e} over {t:g} s ({substeps} sub-steps)")


def test_the_lag_follows_a_changing_command(plant_fmu):
    """A command that changes at every communication point: i_a by the recurrence of the
    closed form over each step, from the value it had."""
    tau_a, h = 5e-4, 2e-4
    rng = np.random.default_rng(3)
    with Instance(plant_fmu, "arm") as arm:
        arm.initialize({"tau_a": tau_a})
        i_a = np.zeros(3)
        for k in range(50):
            command = rng.normal(size=3)
            arm.set_real(I, command)
            np.testing.assert_allclose(arm.get_real(TAU), KT * i_a, rtol=0, atol=1e-14)
            arm.do_step(k * h, h)
            i_a = command + (i_a - command) * math.exp(-h / tau_a)
            np.testing.assert_allclose(arm.get_real(TAU) / KT, i_a, rtol=0, atol=1e-14)


# --- tau_a = 0 is the ideal current source, bit for bit ----------------------------------------

def run_outputs(fmu, parameters, steps=200, h=1e-3):
    rng = np.random.default_rng(11)
    rows = []
    with Instance(fmu, "arm") as arm:
        arm.initialize(parameters)
        for k in range(steps):
            arm.set_real(INPUTS, [*rng.normal(size=3), *rng.normal(scale=0.01, size=3),
                                  *rng.normal(scale=0.5, size=2)])
            rows.append(arm.get_real(OUTPUTS))
            arm.do_step(k * h, h)
        rows.append(arm.get_real(OUTPUTS))
    return np.array(rows)


@pytest.mark.slow
@pytest.mark.parametrize("solver", SOLVERS)
def test_tau_a_zero_is_todays_plant_bit_for_bit(plant_fmu, solver):
    """tau_a = 0 set explicitly is the default, and is the library's ideal-current-source
    ``advance`` (the code of before the lag): tau = Kt I exactly."""
    s = SOLVERS.index(solver) + 1
    default = run_outputs(plant_fmu, {"solver": s})
    explicit = run_outputs(plant_fmu, {"solver": s, "tau_a": 0.0})
    assert default.tobytes() == explicit.tobytes()
    rng = np.random.default_rng(11)
    q, qd = tuple(default[0, 0:3].tolist()), (0.0, 0.0, 0.0)
    for k in range(200):
        v = [*rng.normal(size=3), *rng.normal(scale=0.01, size=3), *rng.normal(scale=0.5, size=2)]
        assert default[k, 9:12].tolist() == [KT * x for x in v[:3]]  # tau = Kt I
        q, qd = advance(PAPER_ARM, q, qd, Inputs(tuple(v[0:3]), tuple(v[3:6]), tuple(v[6:8])),
                        1e-3, solver)
        assert default[k + 1, 0:6].tolist() == [*q, *qd]


def test_the_lagged_fmu_is_the_library_bit_for_bit(plant_fmu):
    """The FMU with tau_a > 0 is a thin map onto plant.integrate.advance_lagged: the same
    doubles; its tau is Kt i_a and its qdd the acceleration with the actual current."""
    from plant.integrate import joint_accelerations
    tau_a = 3e-4
    arm_params = lagged_arm(tau_a)
    got = run_outputs(plant_fmu, {"tau_a": tau_a})
    rng = np.random.default_rng(11)
    q, qd, i_a = tuple(got[0, 0:3].tolist()), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for k in range(200):
        v = [*rng.normal(size=3), *rng.normal(scale=0.01, size=3), *rng.normal(scale=0.5, size=2)]
        u = Inputs(tuple(v[0:3]), tuple(v[3:6]), tuple(v[6:8]))
        assert got[k, 9:12].tolist() == [KT * x for x in i_a]
        assert got[k, 6:9].tolist() == list(joint_accelerations(arm_params, q, qd,
                                                                u._replace(current=i_a)))
        q, qd, i_a = advance_lagged(arm_params, q, qd, i_a, u, 1e-3)
        assert got[k + 1, 0:6].tolist() == [*q, *qd]


# --- the physics against an independent integration ---------------------------------------------

def augmented_reference(arm, q, qd, i_a, u, t_end, rtol=1e-12, atol=1e-14):
    """i_a as three more states of one ODE, di_a/dt = (I - i_a)/tau_a (no closed form), by
    DOP853 at tight tolerances: an independent check of advance_lagged."""
    from scipy.integrate import solve_ivp
    from plant.integrate import joint_accelerations_py

    def rhs(_t, y):
        q, qd, i = y[0:3].tolist(), y[3:6].tolist(), y[6:9].tolist()
        qdd = joint_accelerations_py(arm, q, qd, u._replace(current=tuple(i)))
        return [*qd, *qdd, *((c - x) / arm.tau_a_s for c, x in zip(u.current, i))]

    sol = solve_ivp(rhs, (0.0, t_end), [*q, *qd, *i_a], method="DOP853", rtol=rtol, atol=atol)
    assert sol.success
    return sol.y[:, -1]


U = Inputs(current=(0.4, -0.2, 0.1), tau_d=(0.01, 0, -0.02), f_tip=(0.5, -0.3))


@pytest.mark.parametrize("tau_a", [2e-5, 1e-4, 1e-3, 1e-2])
def test_rk4_with_the_lag_agrees_with_the_augmented_ode(tau_a):
    """The current is exact (its closed form); the arm's RK4 sees it at the stage times only,
    so the current's transient costs the arm an error of 4th order in h / tau_a: about
    8.5e-3 h^4 / tau_a^3 rad/s in qd here (measured: 8.2e-7 at tau_a = h = 0.1 ms, 8.5e-10
    at tau_a = 1 ms; the RK4 error of the ideal source is 1e-13). The tolerance is that law
    with a margin of 2.4, and halving the sub-step must divide the error by about 16: keep
    max_substep <= tau_a (docs/fmus.md). At h > tau_a the law overestimates: the stages then see
    the old current for about h/6 and the command after, a bounded error."""
    arm = lagged_arm(tau_a)
    i0 = (-0.3, 0.5, 0.0)  # |I - i_a(0)| <= 0.5 A
    ref = augmented_reference(arm, Q0, QD0, i0, U, 0.05)
    errors = []
    for h in (1e-4, 5e-5):
        q, qd, i_a = Q0, QD0, i0
        for _ in range(50):
            q, qd, i_a = advance_lagged(arm, q, qd, i_a, U, 1e-3, max_substep_s=h)
        err = np.abs(np.r_[q, qd, i_a] - ref)
        print(f"tau_a = {tau_a:g} s, h = {h:g} s: |q - ref| {err[:3].max():.1e}, "
              f"|qd - ref| {err[3:6].max():.1e}, |i_a - ref| {err[6:].max():.1e}")
        law = 2e-2 * h ** 4 / tau_a ** 3
        assert err[3:6].max() <= law + 1e-12
        assert err[:3].max() <= 0.1 * law + 1e-12
        assert err[6:].max() <= 1e-12  # the closed form, against DOP853 at rtol 1e-12
        errors.append(err[3:6].max())
    if tau_a >= 1e-4 and errors[1] > 1e-11:  # h <= tau_a and above the reference's error:
        # the order shows (at h = 5 tau_a, tau_a = 20 us, the error is bounded, not 4th order)
        assert 12 < errors[0] / errors[1] < 20


@pytest.mark.parametrize("solver", ["dop853", "lsoda"])
def test_adaptive_solvers_with_the_lag_agree_with_the_augmented_ode(solver):
    arm = lagged_arm(2e-4)
    i0 = (-0.3, 0.5, 0.0)
    ref = augmented_reference(arm, Q0, QD0, i0, U, 0.05)
    q, qd, i_a = advance_lagged(arm, Q0, QD0, i0, U, 0.05, solver=solver, rtol=1e-10,
                                atol=1e-12)
    np.testing.assert_allclose(np.r_[q, qd], ref[:6], rtol=0, atol=1e-7)  # as test_integrate
    np.testing.assert_allclose(i_a, ref[6:], rtol=0, atol=1e-12)
    # and in many communication steps, with RK4 beside it (at sub-steps of tau_a / 10: its
    # error law, 2e-2 h^4 / tau_a^3 = 2.5e-11 rad/s, is then far below the tolerance)
    q, qd, i_a = Q0, QD0, i0
    qr, qdr, ir = Q0, QD0, i0
    for _ in range(50):
        q, qd, i_a = advance_lagged(arm, q, qd, i_a, U, 1e-3, solver=solver, rtol=1e-10,
                                    atol=1e-12)
        qr, qdr, ir = advance_lagged(arm, qr, qdr, ir, U, 1e-3, max_substep_s=2e-5)
    np.testing.assert_allclose(np.r_[q, qd], ref[:6], rtol=0, atol=1e-7)
    np.testing.assert_allclose(np.r_[q, qd], np.r_[qr, qdr], rtol=0, atol=1e-7)
    np.testing.assert_allclose(i_a, ir, rtol=0, atol=1e-13)


def test_a_vanishing_lag_tends_to_the_ideal_source():
    """As tau_a -> 0 the lagged arm from i_a = I tends to the ideal source: with i_a(0) = I
    the current stays I exactly (the gap is 0 at every stage), and the result is the ideal
    source's, bit for bit, whatever tau_a."""
    q, qd = advance(PAPER_ARM, Q0, QD0, U, 0.01)
    for tau_a in (1e-3, 1e-9):
        ql, qdl, i_a = advance_lagged(lagged_arm(tau_a), Q0, QD0, U.current, U, 0.01)
        assert i_a == U.current
        assert (ql, qdl) == (q, qd)
    # from rest, the difference shrinks with tau_a (a lost impulse of about Kt I tau_a)
    gaps = []
    for tau_a in (1e-3, 1e-4, 1e-5):
        ql, qdl, _ = advance_lagged(lagged_arm(tau_a), Q0, QD0, (0.0, 0.0, 0.0), U, 0.01)
        gaps.append(np.abs(np.r_[qdl] - np.r_[qd]).max())
    assert gaps[0] > 5 * gaps[1] > 25 * gaps[2] > 0


def test_the_lag_needs_advance_lagged_and_the_ideal_source_advance():
    with pytest.raises(ValueError, match=r"^advance: the arm has an actuator lag \(tau_a = "
                                         r"0.001 s\); its state includes the current: use "
                                         r"advance_lagged$"):
        advance(lagged_arm(1e-3), Q0, QD0, U, 1e-3)
    with pytest.raises(ValueError, match=r"advance_lagged needs an arm with tau_a > 0"):
        advance_lagged(PAPER_ARM, Q0, QD0, (0.0,) * 3, U, 1e-3)


HUGE = Inputs(current=(1e12, 0.0, 0.0))


@pytest.mark.parametrize("compiled", [True, False], ids=["kernel", "python definition"])
def test_rk4_overflow_with_the_lag_is_an_integration_error(compiled):
    import contextlib
    with python_definition() if not compiled else contextlib.nullcontext():
        with pytest.raises(IntegrationError, match=r"^rk4: the state or its acceleration "
                                                   r"overflowed to non-finite values in "
                                                   r"sub-step \d+ of 10 \(from \|q\| <= "):
            advance_lagged(lagged_arm(1e-4), Q0, QD0, (0.0,) * 3, HUGE, 1e-3)


@pytest.mark.parametrize("solver", ["dop853", "lsoda"])
def test_adaptive_solvers_with_the_lag_keep_their_budget_and_overflow_checks(solver):
    with pytest.raises(IntegrationError, match=rf"^{solver} used up its budget of 5 "):
        advance_lagged(lagged_arm(1e-4), Q0, QD0, (0.0,) * 3, U, 0.05, solver=solver,
                       max_evaluations=5)
    with pytest.raises(IntegrationError, match=rf"^{solver}: the state or its acceleration "
                                               r"overflowed to non-finite values$"):
        advance_lagged(lagged_arm(1e-4), Q0, QD0, (1e308,) * 3, Inputs((-1e308,) * 3),
                       1e-3, solver=solver)


def test_the_python_definition_of_the_lag():
    """step_rk4_lag from i_a = I is step_rk4 (the same operations, the current unchanged)."""
    from plant.integrate import step_rk4
    arm = lagged_arm(1e-3)
    decays = lag_decays(1e-3, 1e-4)
    assert decays == (math.exp(-(0.5 * 1e-4) / 1e-3), math.exp(-1e-4 / 1e-3))
    assert decays == pytest.approx((math.exp(-0.05), math.exp(-0.1)), rel=1e-15)
    q, qd, i_a = step_rk4_lag(arm, Q0, QD0, U.current, U, 1e-4, *decays)
    assert (q, qd) == step_rk4(PAPER_ARM, Q0, QD0, U, 1e-4) and i_a == U.current
    assert lagged_current((0.0,) * 3, (1.0, 2.0, -1.0), 1e-3, 1e-3) == pytest.approx(
        tuple(c * -math.expm1(-1.0) for c in (1.0, 2.0, -1.0)), rel=1e-15)


# --- FMU state ----------------------------------------------------------------------------------

def test_fmu_state_round_trips_the_current_bit_for_bit(plant_fmu):
    """Save at 2 ms (in the lag's transient), run on, restore and run again: the same doubles;
    the same from a serialized state in a fresh instance (which has tau_a in the state's
    variables). The current is in the state: a state saved before the command changed
    restores the current of then."""
    h, tau_a = 1e-4, 1e-3

    def run_on(arm, t0, n):
        rows = []
        for k in range(n):
            arm.set_real(I, [math.sin(3 * (t0 + k * h) + j) for j in range(3)])
            arm.do_step(t0 + k * h, h)
            rows.append(arm.get_real(OUTPUTS))
        return np.array(rows)

    with Instance(plant_fmu, "arm") as arm:
        arm.initialize({"tau_a": tau_a})
        run_on(arm, 0.0, 20)
        saved = arm.get_state()
        at_save = arm.get_real(OUTPUTS)
        first = run_on(arm, 2e-3, 30)
        arm.set_state(saved)
        assert arm.get_real(OUTPUTS).tobytes() == at_save.tobytes()
        again = run_on(arm, 2e-3, 30)
        assert again.tobytes() == first.tobytes()
        data = arm.serialize_state(saved)
        assert b'"i_a"' in data
        arm.free_state(saved)
    with Instance(plant_fmu, "fresh") as fresh:
        fresh.initialize()  # tau_a = 0 here: the state brings tau_a = 1 ms with it
        state = fresh.deserialize_state(data)
        fresh.set_state(state)
        assert fresh.get_real(["tau_a"]).tolist() == [tau_a]
        assert fresh.get_real(OUTPUTS).tobytes() == at_save.tobytes()
        assert run_on(fresh, 2e-3, 30).tobytes() == first.tobytes()
        fresh.free_state(state)


def test_reset_starts_the_current_at_rest_again(plant_fmu):
    with Instance(plant_fmu, "arm") as arm:
        arm.initialize({"tau_a": 1e-3})
        arm.set_real(I, [1.0, 1.0, 1.0])
        arm.do_step(0.0, 1e-3)
        assert arm.get_real(TAU).min() > 0.1
        arm.reset()
        arm.initialize({"tau_a": 1e-3})
        arm.set_real(I, [1.0, 1.0, 1.0])
        assert arm.get_real(TAU).tolist() == [0.0, 0.0, 0.0]


# --- bad input ----------------------------------------------------------------------------------

@pytest.mark.parametrize("value, text", [
    (-1e-3, "fmi2SetReal: tau_a = -0.001 is below its minimum 0.0"),
    (float("inf"), "fmi2SetReal: tau_a = inf is not finite"),
    (float("nan"), "fmi2SetReal: tau_a = nan is not finite"),
])
def test_bad_tau_a_is_refused_at_the_set_naming_it(plant_fmu, value, text):
    """Outside its declared range (finite, >= 0) the layer refuses the value itself: fmi2Error
    with one line, the value not stored, the instance goes on with the one it had."""
    with Instance(plant_fmu, "arm") as arm:
        arm.setup()
        with pytest.raises(FmuError) as e:
            arm.set({"tau_a": value})
        assert e.value.status == 3  # fmi2Error
        errors = [m.text for m in arm.errors()]
        assert len(errors) == 1 and "\n" not in errors[0] and text in errors[0]
        arm.enter_initialization()
        assert arm.get("tau_a") == [0.0]


@pytest.mark.parametrize("value", [-1e-3, float("nan"), float("inf"), "1 ms", True])
def test_bad_tau_a_in_a_scenario_is_refused_naming_the_field(value):
    from harness.experiment.scenario import Scenario, ScenarioError
    with pytest.raises(ScenarioError, match=r"^plant_parameters.tau_a = .* must be a finite "
                                            r"number >= 0 s") as e:
        Scenario(plant_parameters={"tau_a": value})
    assert "\n" not in str(e.value)
    Scenario(plant_parameters={"tau_a": 0})  # an int is a number
    Scenario(plant_parameters={"tau_a": 1e-3})


@pytest.mark.slow
def test_bad_tau_a_in_a_campaign_file_stops_the_cli_before_any_run(tmp_path):
    from harness.experiment.scenario import PAPER_CAMPAIGN
    text = PAPER_CAMPAIGN.read_text().replace(
        "controller_parameters = { Kp = 800.0, Kd = 600.0 }",
        "controller_parameters = { Kp = 800.0, Kd = 600.0 }\nplant_parameters = { tau_a = -1e-4 }")
    assert "tau_a" in text
    path = tmp_path / "bad.toml"
    path.write_text(text)
    r = subprocess.run([sys.executable, "-m", "harness.cli", "run", "--scenario", "pulse",
                        "--controller", "afcafl", "--scenarios", str(path), "--out",
                        str(tmp_path / "out"), "--quiet"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode != 0
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, r.stderr
    assert "plant_parameters.tau_a = -0.0001 must be a finite number >= 0 s" in lines[0]
    assert not (tmp_path / "out").exists()  # nothing ran


# --- the closed loop ----------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("coupling", ["strong", "loose"])
def test_closed_loop_runs_with_a_lag(coupling):
    """A short AFCAFL run with tau_a = 1 ms: the master's loop solver copes with the loop
    that the lag breaks (strong: tau and qdd no longer move with I within the point)."""
    from harness.experiment.runner import run_scenario
    from harness.experiment.scenario import Scenario
    controller = "afcafl" if coupling == "strong" else "afcafl_full"
    s = Scenario(disturbance="pulse", mode=controller, coupling=coupling, t_end_s=0.05,
                 plant_parameters={"tau_a": 1e-3})
    _, r = run_scenario(s)
    assert not r.diverged
    assert r.max_error_mm < 1.0
