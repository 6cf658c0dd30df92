"""Model Exchange of the standalone ThreeLinkArm and AfcaflArm (the same FMU and binary as
their Co-Simulation):

- ThreeLinkArm in FMPy with CVode (rtol 1e-10) over 1 s equals an independent integration
  of the same equations (scipy's DOP853 on plant/'s dynamics, rtol 1e-12) to 1e-6 in q and
  qd, with and without the actuator lag;
- the directional derivatives of the states' derivatives by the states and the inputs equal
  central differences of plant/'s dynamics;
- the layer's Model Exchange rules: the call sequence, the arrays' lengths, non-finite
  states, the interfaces kept apart (fmi2DoStep on an ME instance, ME calls on a CS one, an
  FMU state of the other interface), an FMU without Model Exchange refusing it, FMU states
  saved, restored and serialized in Model Exchange;
- AfcaflArm in FMPy with CVode and the paper's tip pulses as an input signal: the max
  tracking error within 3 % of the strong Co-Simulation campaign run's, PD at least 10 times
  worse; its controller samples at time events (nextEventTime every Ts);
- the model description: <ModelExchange> beside <CoSimulation>, derivatives declared,
  <Derivatives> and <InitialUnknowns> complete, FMPy's validation clean;
- ``afcafl run --interface me`` and its refusals.
"""
from __future__ import annotations

import ctypes
import json
import os
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
from fmpy.validation import validate_fmu

from fmus.standalone import (ARM_STATES, STANDALONE_CONTROLLER_FMU, STANDALONE_DIR,
                             STANDALONE_LOOP_FMU, STANDALONE_PLANT_FMU)
from harness import cli
from harness.experiment.model_exchange import run_model_exchange
from harness.studies.campaign import load_campaign
from harness.experiment.runner import run_tracked
from plant.dynamics import forward_dynamics
from plant.params import ArmParameters

PLANT = STANDALONE_DIR / STANDALONE_PLANT_FMU
ARM = STANDALONE_DIR / STANDALONE_LOOP_FMU
CONTROLLER = STANDALONE_DIR / STANDALONE_CONTROLLER_FMU
STATE_NAMES = [f"{v}[{i}]" for v in ARM_STATES for i in (1, 2, 3)]
DERIVATIVE_NAMES = [f"der({v}[{i}])" for v in ARM_STATES for i in (1, 2, 3)]

#: a moving arm: a start off rest, currents that drive it, a disturbance and a tip force
#: (the Jacobian transpose path of the generalized forces)
Q0, QD0 = (0.3, -0.8, 0.5), (0.5, -0.2, 0.1)
I, TAU_D, F_TIP = (0.4, -0.3, 0.15), (0.01, -0.02, 0.005), (0.3, -0.2)


@pytest.fixture(scope="module", autouse=True)
def built():
    for path in (PLANT, ARM, CONTROLLER):
        if not path.exists():
            pytest.fail(f"{path} is missing: run `make fmus` (make test does it first)")


def plant_values(tau_a: float) -> dict:
    values = {"tau_a": tau_a}
    for name, v in (("q0", Q0), ("qd0", QD0), ("I", I), ("tau_d", TAU_D), ("F_tip", F_TIP)):
        values.update({f"{name}[{i + 1}]": x for i, x in enumerate(v)})
    return values


def reference_rhs(tau_a: float):
    """The plant's equations from plant/ (not the FMU's C): q' = qd, qd' = the forward
    dynamics of the actual current, i_a' = (I - i_a) / tau_a (the actual current is I
    without a lag)."""
    arm = ArmParameters()

    def rhs(t, s):
        q, qd, ia = s[:3], s[3:6], s[6:]
        current = ia if tau_a > 0 else I
        qdd = forward_dynamics(q, qd, current, TAU_D, F_TIP, arm)
        dia = (np.array(I) - ia) / tau_a if tau_a > 0 else np.zeros(3)
        return np.concatenate([qd, qdd, dia])
    return rhs


# --- ThreeLinkArm ---------------------------------------------------------------------------

@pytest.mark.parametrize("tau_a", [0.0, 0.02])
def test_three_link_arm_in_cvode_is_an_independent_integration_to_1e_6(tau_a):
    from scipy.integrate import solve_ivp  # here: the only test of the file that needs scipy
    rows = simulate_fmu(str(PLANT), fmi_type="ModelExchange", solver="CVode",
                        relative_tolerance=1e-10, stop_time=1.0, output_interval=0.01,
                        start_values=plant_values(tau_a),
                        output=STATE_NAMES[:6] + ["i_a[1]", "tau[1]"])
    ref = solve_ivp(reference_rhs(tau_a), (0.0, 1.0), np.concatenate([Q0, QD0, np.zeros(3)]),
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    assert ref.success
    expected = ref.sol(rows["time"])
    got = np.array([rows[n] for n in STATE_NAMES[:6]])
    assert np.max(np.abs(got - expected[:6])) < 1e-6
    assert np.ptp(rows["q[1]"]) > 0.1  # the arm moved: the comparison means something
    if tau_a > 0:  # the lag's current is a state; the torque is Kt of it
        assert np.max(np.abs(rows["i_a[1]"] - expected[6])) < 1e-6
        assert np.allclose(rows["tau[1]"], 0.263 * rows["i_a[1]"], rtol=1e-12, atol=1e-15)
        assert rows["i_a[1]"][-1] == pytest.approx(I[0], rel=1e-6)
    else:
        assert np.all(rows["i_a[1]"] == 0.0)


def test_the_outputs_list_every_state_they_depend_on(tmp_path):
    # each output's ModelStructure dependencies hold every state its directional derivative
    # says it depends on (the layer's central differences at a moving, lagged arm)
    m = Me(PLANT, tmp_path)
    m.start(plant_values(0.02))
    m.fmu.newDiscreteStates()
    m.fmu.enterContinuousTimeMode()
    m.set_states(list(Q0) + list(QD0) + [0.1, -0.2, 0.3])
    by_vr = {v.valueReference: v.name for v in m.md.modelVariables if v.type == "Real"}
    states = [m.vr[n] for n in STATE_NAMES]
    checked = 0
    for u in m.md.outputs:
        listed = {d.name for d in u.dependencies}
        for vr in states:
            dd = m.fmu.getDirectionalDerivative([u.variable.valueReference], [vr], [1.0])[0]
            if abs(dd) > 1e-9:
                assert by_vr[vr] in listed, (u.variable.name, by_vr[vr], dd)
                checked += 1
    assert checked >= 3 * 3 + 9 * 3  # q, qd by themselves; qdd by q, qd, i_a at least


class Me:
    """One instance through FMPy's FMU2Model (or FMU2Slave: ``cs``), its messages kept."""

    def __init__(self, fmu: Path, tmp: Path, cs: bool = False, name: str = "me"):
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        folder = extract(str(fmu), str(tmp / name))
        self.messages = []
        cls = FMU2Slave if cs else FMU2Model
        self.fmu = cls(guid=self.md.guid, unzipDirectory=folder, instanceName=name,
                       modelIdentifier=self.md.coSimulation.modelIdentifier)
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(
            lambda env, n, status, cat, msg: self.messages.append((status, msg.decode())))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self._cb = cb
        self.fmu.instantiate(callbacks=cb)
        self.n = self.md.numberOfContinuousStates

    def start(self, values: dict):
        self.fmu.setupExperiment(startTime=0.0)
        for name, v in values.items():
            self.fmu.setReal([self.vr[name]], [v])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def states(self) -> np.ndarray:
        x = (ctypes.c_double * self.n)()
        self.fmu.getContinuousStates(x, self.n)
        return np.array(x)

    def set_states(self, x):
        self.fmu.setContinuousStates((ctypes.c_double * self.n)(*x), self.n)

    def derivatives(self) -> np.ndarray:
        dx = (ctypes.c_double * self.n)()
        self.fmu.getDerivatives(dx, self.n)
        return np.array(dx)

    def raw_refused(self, function: str, *args) -> str:
        """The one message of a function FMPy's class for this interface does not bind
        (fmi2DoStep on Model Exchange, fmi2SetTime on Co-Simulation), called by its symbol:
        fmi2Error."""
        mark = len(self.messages)
        f = getattr(self.fmu.dll, function)
        f.restype = ctypes.c_int
        assert f(ctypes.c_void_p(self.fmu.component), *args) == 3
        new = self.messages[mark:]
        assert len(new) == 1 and new[0][0] == 3, new
        return new[0][1]

    def refused(self, call, *args) -> str:
        """The one message of a call that must be fmi2Error."""
        mark = len(self.messages)
        with pytest.raises(FMICallException) as e:
            call(*args)
        assert e.value.status == 3
        new = self.messages[mark:]
        assert len(new) == 1 and new[0][0] == 3, new
        return new[0][1]


def test_derivatives_are_plants_and_directional_derivatives_its_jacobian(tmp_path):
    m = Me(PLANT, tmp_path)
    m.start(plant_values(0.02))
    m.fmu.newDiscreteStates()
    m.fmu.enterContinuousTimeMode()
    x = np.array(list(Q0) + list(QD0) + [0.1, -0.2, 0.3])
    m.set_states(x)
    rhs = reference_rhs(0.02)
    assert np.allclose(m.derivatives(), rhs(0.0, x), rtol=1e-13, atol=1e-13)
    states = [m.vr[n] for n in STATE_NAMES]
    derivatives = [m.vr[n] for n in DERIVATIVE_NAMES]
    # the Jacobian column by column, against central differences of plant/ (step 1e-5)
    for j, vr in enumerate(states):
        col = np.array(m.fmu.getDirectionalDerivative(derivatives, [vr], [1.0]))
        e = np.zeros(9)
        e[j] = 1e-5
        fd = (rhs(0.0, x + e) - rhs(0.0, x - e)) / 2e-5
        assert np.allclose(col, fd, rtol=1e-6, atol=1e-7), (STATE_NAMES[j], col, fd)
    # by an input: der(qd) by the tip force; der(i_a) by the current command
    col = np.array(m.fmu.getDirectionalDerivative(derivatives, [m.vr["I[2]"]], [1.0]))
    assert np.allclose(col, [0] * 7 + [1 / 0.02, 0], atol=1e-6)
    # a direction of several knowns is their combination; the instance is unchanged
    both = np.array(m.fmu.getDirectionalDerivative(derivatives, states[:2], [1.0, 2.0]))
    one = np.array(m.fmu.getDirectionalDerivative(derivatives, states[:1], [1.0]))
    two = np.array(m.fmu.getDirectionalDerivative(derivatives, states[1:2], [1.0]))
    assert np.allclose(both, one + 2 * two, rtol=1e-6, atol=1e-7)
    assert np.array_equal(m.states(), x)
    # an output by a state: the tip x by q1 is -y
    dx = m.fmu.getDirectionalDerivative([m.vr["x"]], [states[0]], [1.0])[0]
    assert dx == pytest.approx(-m.fmu.getReal([m.vr["y"]])[0], rel=1e-8)
    assert not [msg for msg in m.messages if msg[0] != 0]
    assert "neither a continuous state nor an input" in m.refused(
        m.fmu.getDirectionalDerivative, derivatives, [m.vr["Kt"]], [1.0])


def test_the_layer_owns_the_model_exchange_rules(tmp_path):
    m = Me(PLANT, tmp_path)
    x9 = (ctypes.c_double * 9)()
    assert "not allowed in state 'instantiated'" in m.refused(m.fmu.getDerivatives, x9, 9)
    m.start(plant_values(0.0))
    assert "fmi2DoStep: this instance was made for Model Exchange" in m.raw_refused(
        "fmi2DoStep", ctypes.c_double(0.0), ctypes.c_double(1e-3), ctypes.c_int(1))
    assert "not allowed in state 'event mode'" in m.refused(m.set_states, [0.0] * 9)
    m.fmu.enterContinuousTimeMode()
    assert "nx is 8, but this FMU has 9 continuous states" in m.refused(
        m.fmu.getContinuousStates, x9, 8)
    assert "fmi2SetContinuousStates: qd[2] = nan is not finite" in m.refused(
        m.set_states, [0.0, 0.0, 0.0, 0.0, float("nan"), 0, 0, 0, 0])
    assert np.array_equal(m.states(), list(Q0) + list(QD0) + [0.0] * 3)  # unchanged
    assert "no event indicators" in m.refused(m.fmu.getEventIndicators, x9, 1)
    assert "Kt may not be set in state 'continuous-time mode'" in m.refused(
        m.fmu.setReal, [m.vr["Kt"]], [0.3])
    m.fmu.setReal([m.vr["I[1]"]], [1.0])  # an input may change between events
    assert m.fmu.completedIntegratorStep() == (0, 0)
    m.fmu.setTime(0.5)
    m.fmu.enterEventMode()
    m.fmu.terminate()
    assert not [msg for msg in m.messages if msg[0] == 0]  # every message was an error
    # Model Exchange calls on a Co-Simulation instance, and an FMU without it
    cs = Me(PLANT, tmp_path, cs=True, name="cs")
    cs.start(plant_values(0.0))
    assert "fmi2SetTime: this instance was made for Co-Simulation" in cs.raw_refused(
        "fmi2SetTime", ctypes.c_double(0.1))
    assert "providesDirectionalDerivative is false for Co-Simulation" in cs.refused(
        cs.fmu.getDirectionalDerivative, [0], [0], [1.0])
    md = read_model_description(str(CONTROLLER))
    assert md.modelExchange is None
    ctl = FMU2Model(guid=md.guid, unzipDirectory=extract(str(CONTROLLER), str(tmp_path / "c")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ctl")
    with pytest.raises(Exception):
        ctl.instantiate()
    lib = ctypes.CDLL(str(Path(ctl.unzipDirectory) / "binaries" / "linux64"
                          / "AfcaflController.so"))
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    said = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda e, n, s, c, msg: said.append(msg.decode()))
    uri = Path(ctl.unzipDirectory, "resources").as_uri().encode()
    assert not lib.fmi2Instantiate(b"ctl", 0, md.guid.encode(), uri, ctypes.byref(cb), 0, 0)
    assert said == ["fmi2Instantiate: this FMU supports Co-Simulation only (its "
                    "modelDescription.xml has no <ModelExchange>)"]


def test_fmu_states_in_model_exchange(tmp_path):
    m = Me(PLANT, tmp_path)
    m.start(plant_values(0.02))
    m.fmu.enterContinuousTimeMode()
    x = np.arange(1.0, 10.0) / 10
    m.set_states(x)
    m.fmu.setTime(0.25)
    saved = m.fmu.getFMUstate()
    d0 = m.derivatives()
    m.set_states(x * 2)
    assert not np.array_equal(m.derivatives(), d0)
    m.fmu.setFMUstate(saved)
    assert np.array_equal(m.states(), x) and np.array_equal(m.derivatives(), d0)
    m.fmu.setReal([m.vr["I[1]"]], [2.0])
    other = Me(PLANT, tmp_path, name="other")
    restored = other.fmu.deSerializeFMUstate(m.fmu.serializeFMUstate(saved))
    other.fmu.setFMUstate(restored)
    assert np.array_equal(other.states(), x) and np.array_equal(other.derivatives(), d0)
    other.fmu.setContinuousStates((ctypes.c_double * 9)(*x), 9)  # in continuous-time mode
    # a Co-Simulation state is not one of Model Exchange
    cs = Me(PLANT, tmp_path, cs=True, name="cs")
    cs.start(plant_values(0.0))
    cs_state = m.fmu.deSerializeFMUstate(cs.fmu.serializeFMUstate(cs.fmu.getFMUstate()))
    assert "is one of a Co-Simulation instance (in state 'step complete')" in m.refused(
        m.fmu.setFMUstate, cs_state)


# --- the model descriptions -----------------------------------------------------------------

@pytest.mark.parametrize("fmu", [PLANT, ARM], ids=lambda p: p.stem)
def test_both_interfaces_in_one_model_description(fmu):
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier
    assert md.modelExchange.providesDirectionalDerivative
    assert not md.coSimulation.providesDirectionalDerivative
    assert md.numberOfContinuousStates == 9 and md.numberOfEventIndicators == 0
    by_name = {v.name: v for v in md.modelVariables}
    assert [u.variable.name for u in md.derivatives] == DERIVATIVE_NAMES
    assert [u.variable.derivative.name for u in md.derivatives] == STATE_NAMES
    initial = {u.variable.name for u in md.initialUnknowns}
    for name in STATE_NAMES + DERIVATIVE_NAMES:
        assert name in initial, name
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.derivatives}
    assert deps["der(q[2])"] == ["qd[2]"]
    assert "i_a[1]" in deps["der(qd[1])"] and "F_tip[2]" in deps["der(qd[1])"]
    assert by_name["der(i_a[3])"].unit == "A/s"
    with_i = "I[3]" in deps["der(i_a[3])"]
    assert with_i == (fmu == PLANT)  # the loop's current is a sample held, no input


# --- AfcaflArm --------------------------------------------------------------------------------

def campaign_run(disturbance: str, controller: str, coupling: str):
    _, runs = load_campaign()
    (scenario,) = [s for s in runs if s.disturbance_name == disturbance
                   and s.controller_name == controller and s.coupling == coupling]
    return scenario


@pytest.mark.slow
def test_afcafl_arm_in_cvode_is_the_strong_co_simulation_run_and_pd_ten_times_worse():
    # the campaign's runs over their first second (its first two pulses, at 0.4 and 0.9 s):
    # the whole pi s took 17 s of CVode (measured over 1 s: 0.3195 mm against the strong run's
    # 0.3198, PD 48 times worse)
    first_second = {"t_end_s": 1.0}
    scenario = campaign_run("pulse", "afcafl", "strong").with_(**first_second)
    _, summary, _ = run_tracked(scenario.with_(fmus="standalone"))
    assert not summary.diverged
    rows, me = run_model_exchange(scenario, ARM)
    assert rows["time"][-1] == pytest.approx(scenario.t_end_s)
    assert abs(me["max_error_mm"] - summary.max_error_mm) <= 0.03 * summary.max_error_mm, \
        (me["max_error_mm"], summary.max_error_mm)
    _, pd = run_model_exchange(campaign_run("pulse", "pd", "loose").with_(**first_second), ARM)
    assert pd["max_error_mm"] >= 10 * me["max_error_mm"], (pd, me)


def test_the_controller_samples_at_time_events_and_holds_its_output(tmp_path):
    m = Me(ARM, tmp_path)
    m.start({"Ts": 1e-3})
    info = m.fmu.newDiscreteStates()
    assert (info[4], info[5]) == (1, 1e-3)  # nextEventTimeDefined, nextEventTime
    assert m.fmu.newDiscreteStates()[5] == 1e-3  # no second sample at the same time
    i_vr = [m.vr[f"I[{i}]"] for i in (1, 2, 3)]
    held = m.fmu.getReal(i_vr)
    m.fmu.enterContinuousTimeMode()
    x = m.states()
    m.fmu.setTime(5e-4)
    m.set_states(x + 1e-3)
    assert m.fmu.getReal(i_vr) == held  # between samples the output is held
    m.fmu.enterEventMode()
    m.fmu.setTime(1e-3)
    info = m.fmu.newDiscreteStates()
    assert info[5] == pytest.approx(2e-3, abs=0) and m.fmu.getReal(i_vr) != held
    assert m.fmu.getInteger([m.vr["loop_iterations"]])[0] > 0
    # a host that comes late gets the next sample after its time, not the ones it passed
    m.fmu.enterContinuousTimeMode()
    m.fmu.setTime(10.5e-3)
    m.fmu.enterEventMode()
    assert m.fmu.newDiscreteStates()[5] == pytest.approx(11e-3, rel=1e-12)
    m2 = Me(ARM, tmp_path, name="bad")
    m2.fmu.setupExperiment(startTime=0.0)
    m2.fmu.setReal([m2.vr["Ts"]], [0.0])
    assert "Ts = 0.0 must be positive and finite" in m2.refused(m2.fmu.enterInitializationMode)


def test_afcafl_arm_fmu_states_hold_the_sample_and_the_next_event(tmp_path):
    m = Me(ARM, tmp_path)
    m.start({"Ts": 1e-3})
    m.fmu.newDiscreteStates()
    m.fmu.enterContinuousTimeMode()
    i_vr = [m.vr[f"I[{i}]"] for i in (1, 2, 3)]
    saved, held, x = m.fmu.getFMUstate(), m.fmu.getReal(i_vr), m.states()
    m.fmu.setTime(1e-3)
    m.set_states(x + 1e-4)
    m.fmu.enterEventMode()
    after = m.fmu.newDiscreteStates()[5], m.fmu.getReal(i_vr)
    m.fmu.setFMUstate(saved)  # back before the second sample: it is taken again, the same
    assert m.fmu.getReal(i_vr) == held and np.array_equal(m.states(), x)
    m.fmu.setTime(1e-3)
    m.set_states(x + 1e-4)
    m.fmu.enterEventMode()
    assert (m.fmu.newDiscreteStates()[5], m.fmu.getReal(i_vr)) == after
    other = Me(ARM, tmp_path, name="other")
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(m.fmu.serializeFMUstate(saved)))
    assert other.fmu.getReal(i_vr) == held




# --- the compliance checker and the command line ---------------------------------------------

@pytest.mark.skipif(not os.environ.get("AFCAFL_FMUCHECK"),
                    reason="AFCAFL_FMUCHECK names no built FMU Compliance Checker")
@pytest.mark.parametrize("fmu", [PLANT, ARM], ids=lambda p: p.stem)
def test_the_compliance_checker_finds_nothing_in_model_exchange(fmu, tmp_path):
    from harness.conformance import hosts
    c = hosts.compliance_checker(fmu, tmp_path, interface="me", step_s=1e-4)
    assert c.passed and not c.skipped, c.detail


def _run(argv, capsys):
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_afcafl_run_interface_me(tmp_path, capsys):
    code, out, err = _run(["run", "--scenario", "pulse", "--controller", "afcafl",
                           "--interface", "me", "--fmus", "standalone", "--t-end", "0.05",
                           "--out", str(tmp_path), "--quiet"], capsys)
    assert code == 0, err
    summary = json.loads(out[:out.rindex("}") + 1])
    assert summary["interface"] == "me" and summary["solver"] == "CVode"
    assert 0 < summary["max_error_mm"] < 50
    folder = Path(out.split("results: ")[1].strip())
    assert (folder / "result.csv").is_file() and (folder / "run.json").is_file()


def test_a_model_exchange_run_that_fails_says_why_in_one_line():
    from dataclasses import replace
    from harness.engine.errors import BadInput, RunFailed
    s = campaign_run("pulse", "afcafl", "strong")
    bad = replace(s, plant_parameters={**s.plant_parameters, "Kt": -1.0})
    with pytest.raises(RunFailed, match=r"in Model Exchange: fmi2SetReal: Kt = -1.0 is below"):
        run_model_exchange(bad, ARM)
    unknown = replace(s, controller_parameters={**s.controller_parameters, "nope": 1.0})
    with pytest.raises(BadInput, match="AfcaflArm.fmu has no variable nope"):
        run_model_exchange(unknown, ARM)


@pytest.mark.parametrize("extra, why", [
    (["--fmus", "python"], "the python FMUs have no Model Exchange"),
    (["--fmus", "standalone", "--coupling", "loose"], "--interface me solves the loop"),
    (["--fmus", "standalone", "--fmu-dir", "/nonexistent"], "is missing: run `make fmus`"),
])
def test_afcafl_run_interface_me_refusals(extra, why, tmp_path, capsys):
    code, _, err = _run(["run", "--scenario", "pulse", "--controller", "afcafl",
                         "--interface", "me", "--out", str(tmp_path)] + extra, capsys)
    assert code == 2 and why in err and len(err.strip().splitlines()) == 1, err
