"""FMI 3.0 Model Exchange of ThreeLinkArm and AfcaflArm (fmus/build/fmi3/: the same FMU and
binary as their FMI 3.0 Co-Simulation; fmus/native/fmi3/fmi3_layer.c over the FMI 2.0
layer's Model Exchange).

The references are independent of the FMI 3.0 code: the FMI 2.0 standalone FMUs' Model
Exchange (the same models through another description and host interface), FMPy's FMI 3.0
host, its CVode and its validation, the Var records.
- the description: <ModelExchange> beside <CoSimulation>, <ContinuousStateDerivative> in the
  states' order with each derivative's ``derivative`` attribute naming its state, the
  states and derivatives among the initial unknowns, the outputs' dependencies those of the
  FMI 2.0 FMU (states included) as whole variables;
- through FMPy's CVode (the same settings) the FMI 3.0 FMUs give the FMI 2.0 FMUs' results
  bit for bit: ThreeLinkArm with and without its actuator lag, AfcaflArm in AFCAFL and PD
  with the paper's tip pulse;
- the layer's Model Exchange rules in FMI 3.0's words (the call sequence, the array
  lengths, the interfaces kept apart, a Co-Simulation-only FMU refusing Model Exchange);
- fmi3UpdateDiscreteStates' time events, the directional and adjoint derivatives (the FMI
  2.0 layer's central differences: FMI 2.0's numbers bit for bit), FMU states.
"""
from __future__ import annotations

import ctypes
import math
import re
import xml.etree.ElementTree as ET
import zipfile
from collections import defaultdict

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback

from fmus.fmi3_build import FMI3_DIR
from fmus.standalone import ARM_STATES, STANDALONE_DIR
from harness.experiment.model_exchange import disturbance_signal, start_values
from harness.studies.campaign import load_campaign
from test_fmi3_rules import Logged, heard, no_message_in_fmi2_words  # noqa: F401 (autouse fixture)

ME_MODELS = ("ThreeLinkArm", "AfcaflArm")
DERIVATIVES = [f"der({s})" for s in ARM_STATES]


def fmi3_fmu(model):
    return FMI3_DIR / f"{model}.fmu"


def fmi2_fmu(model):
    return STANDALONE_DIR / f"{model}.fmu"


@pytest.fixture(scope="module", autouse=True)
def built():
    for model in ME_MODELS + ("AfcaflController",):
        for path in (fmi3_fmu(model), fmi2_fmu(model)):
            if not path.exists():
                pytest.fail(f"{path} is missing: run `make fmus` (make test does it first)")


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    root = tmp_path_factory.mktemp("fmi3_me")
    return {m: (read_model_description(str(fmi3_fmu(m))), extract(str(fmi3_fmu(m)),
                                                                    str(root / m)))
            for m in ME_MODELS + ("AfcaflController",)}


def _base(name: str) -> str:
    """An FMI 2.0 element's variable: "q[2]" -> "q", "der(q[2])" -> "der(q)"."""
    return re.sub(r"\[\d+\]", "", name)


# --- the description ------------------------------------------------------------------------

@pytest.mark.parametrize("model", ME_MODELS)
def test_model_exchange_beside_co_simulation_with_the_fmi2_fmus_structure(model):
    md3 = read_model_description(str(fmi3_fmu(model)))
    md2 = read_model_description(str(fmi2_fmu(model)))
    me = md3.modelExchange
    assert me is not None and me.modelIdentifier == md3.coSimulation.modelIdentifier == model
    with zipfile.ZipFile(fmi3_fmu(model)) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert [e.tag for e in root][:2] == ["ModelExchange", "CoSimulation"]  # the schema's order
    flags = root.find("ModelExchange").attrib
    assert flags["providesDirectionalDerivatives"] == flags["providesAdjointDerivatives"] \
        == "true" and flags["needsCompletedIntegratorStep"] == "false"
    assert root.find("CoSimulation").get("providesDirectionalDerivatives") == "false"
    assert md3.numberOfContinuousStates == md2.numberOfContinuousStates == 9
    assert md3.numberOfEventIndicators == 0
    # the states and their derivatives, in FMI 2.0's order (its scalars are their elements)
    assert [u.variable.name for u in md3.derivatives] == DERIVATIVES
    assert [u.variable.derivative.name for u in md3.derivatives] == list(ARM_STATES)
    assert list(dict.fromkeys(_base(u.variable.derivative.name) for u in md2.derivatives)) \
        == list(ARM_STATES)
    # dependencies: FMI 2.0's per element, collapsed to whole variables
    def collapsed(unknowns):
        out = defaultdict(set)
        for u in unknowns:
            out[_base(u.variable.name)] |= {_base(d.name) for d in u.dependencies}
        return dict(out)

    def whole(unknowns):
        return {u.variable.name: {d.name for d in u.dependencies} for u in unknowns}

    assert whole(md3.outputs) == collapsed(md2.outputs)
    assert whole(md3.derivatives) == collapsed(md2.derivatives)
    assert whole(md3.initialUnknowns) == collapsed(md2.initialUnknowns)
    for name in ARM_STATES + tuple(DERIVATIVES):
        assert name in whole(md3.initialUnknowns), name
    # the outputs' knowns include states (q among x's: the tip moves with the joints)
    assert "q" in whole(md3.outputs)["x"]


def test_a_co_simulation_only_fmu_has_no_model_exchange():
    md = read_model_description(str(fmi3_fmu("AfcaflController")))
    assert md.modelExchange is None and md.numberOfContinuousStates == 0


# --- the same numbers as FMI 2.0, through CVode -------------------------------------------

def fmi3_start_values(values: dict) -> dict:
    """FMI 2.0 start values by scalar name ("q0[2]") as FMI 3.0's (an array's list)."""
    out, arrays = {}, defaultdict(dict)
    for name, v in values.items():
        if "[" in name:
            arrays[_base(name)][int(re.search(r"\[(\d+)\]", name)[1])] = v
        else:
            out[name] = v
    for name, elements in arrays.items():
        assert sorted(elements) == list(range(1, len(elements) + 1)), name
        out[name] = [elements[i] for i in sorted(elements)]
    return out


def fmi3_signal(signal: np.ndarray) -> np.ndarray:
    """An FMPy input signal of scalar columns ("F_tip[1]") as one of FMI 3.0 arrays."""
    columns = defaultdict(list)
    for name in signal.dtype.names[1:]:
        columns[_base(name)].append(name)
    dtype = [("time", float)] + [(n, float, (len(c),)) for n, c in columns.items()]
    out = np.zeros(len(signal), dtype=dtype)
    out["time"] = signal["time"]
    for n, c in columns.items():
        out[n] = np.stack([signal[x] for x in c], axis=1)
    return out


def _cvode(fmu, start, outputs, stop, step, signal=None):
    return simulate_fmu(str(fmu), fmi_type="ModelExchange", solver="CVode",
                        relative_tolerance=1e-8, stop_time=stop, output_interval=step,
                        start_values=start, input=signal, output=outputs)


def _compare(model, start2, stop, step, signal2=None):
    """(FMI 2.0 rows, FMI 3.0 rows) of every output, as float64 matrices."""
    md2 = read_model_description(str(fmi2_fmu(model)))
    names2 = [v.name for v in md2.modelVariables if v.causality == "output" and v.type == "Real"]
    names3 = list(dict.fromkeys(_base(n) for n in names2))
    r2 = _cvode(fmi2_fmu(model), start2, names2, stop, step, signal2)
    r3 = _cvode(fmi3_fmu(model), fmi3_start_values(start2), names3, stop, step,
                None if signal2 is None else fmi3_signal(signal2))
    assert np.array_equal(r2["time"], r3["time"])
    a = np.column_stack([r2[n] for n in names2])
    b = np.column_stack([r3[n].reshape(len(r3), -1) for n in names3])
    return a, b


@pytest.mark.parametrize("tau_a", [0.0, 0.02])
def test_three_link_arm_in_cvode_is_the_fmi2_fmus_bit_for_bit(tau_a):
    start = {"tau_a": tau_a}
    for name, v in (("q0", (0.3, -0.8, 0.5)), ("qd0", (0.5, -0.2, 0.1)),
                    ("I", (0.4, -0.3, 0.15)), ("tau_d", (0.01, -0.02, 0.005)),
                    ("F_tip", (0.3, -0.2))):
        start.update({f"{name}[{i + 1}]": x for i, x in enumerate(v)})
    fmi2, fmi3 = _compare("ThreeLinkArm", start, 1.0, 0.01)
    assert fmi2.shape == fmi3.shape and fmi2.shape[0] == 101
    assert fmi3.tobytes() == fmi2.tobytes()
    assert np.ptp(fmi2, axis=0).max() > 0.1  # the arm moved: the comparison means something


def _scenario(controller):
    _, runs = load_campaign()
    (s,) = [s for s in runs if s.disturbance_name == "pulse" and s.controller_name == controller
            and s.coupling == ("strong" if controller == "afcafl" else "loose")]
    return s


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["afcafl", "pd"])
def test_afcafl_arm_in_cvode_with_the_tip_pulse_is_the_fmi2_fmus_bit_for_bit(controller):
    s = _scenario(controller)
    stop = 0.45  # the first pulse: 100 N at the tip from 0.40 s for 10 ms
    full = disturbance_signal(s, stop)
    assert full["F_tip[1]"].max() == 100.0
    # the tip force alone: FMPy (0.3.32) stacks a run's Float64 inputs into one table, which
    # arrays of two sizes (tau_d, F_tip) cannot share; the pulse's torque is 0, its start
    assert all(not full[f"tau_d[{i}]"].any() for i in (1, 2, 3))
    signal = full[["time", "F_tip[1]", "F_tip[2]"]]
    fmi2, fmi3 = _compare("AfcaflArm", start_values(s), stop, 10 * s.step_s, signal)
    # FMPy records at every output point and at the time events (the samples) between
    assert fmi2.shape == fmi3.shape and fmi2.shape[0] > 501
    assert fmi3.tobytes() == fmi2.tobytes()
    md2 = read_model_description(str(fmi2_fmu("AfcaflArm")))
    names = [v.name for v in md2.modelVariables if v.causality == "output" and v.type == "Real"]
    error = fmi2[:, names.index("error")]
    assert error.max() > 0 and np.ptp(fmi2, axis=0).max() > 0


# --- the rules, in FMI 3.0's words ----------------------------------------------------------

class Me(Logged):
    """One FMI 3.0 Model Exchange (or Co-Simulation: ``cs``) instance through FMPy, its
    messages kept."""

    def __init__(self, unzipped, model, cs=False, name="me"):
        self.md, folder = unzipped[model]
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = heard([])
        cls = FMU3Slave if cs else FMU3Model
        self.fmu = cls(guid=self.md.guid, unzipDirectory=folder, modelIdentifier=model,
                       instanceName=name)
        self.fmu.instantiate(logMessage=self._log)
        self.n = 9

    def start(self, values=None):
        for name, v in (values or {}).items():
            self.fmu.setFloat64([self.vr[name]], v if isinstance(v, list) else [v])
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()

    def states(self):
        x = (ctypes.c_double * self.n)()
        self.fmu.getContinuousStates(x, self.n)
        return np.array(x)

    def set_states(self, x):
        self.fmu.setContinuousStates((ctypes.c_double * len(x))(*x), len(x))

    def derivatives(self):
        dx = (ctypes.c_double * self.n)()
        self.fmu.getContinuousStateDerivatives(dx, self.n)
        return np.array(dx)

    def update(self):
        return self.fmu.updateDiscreteStates()

    def raw_refused(self, function, *args) -> str:
        """The one message of a function FMPy's class for this interface does not bind
        (fmi3DoStep on Model Exchange, fmi3SetTime on Co-Simulation), called by its symbol."""
        before = len(self.messages)
        f = getattr(self.fmu.dll, function)
        f.restype = ctypes.c_int
        assert f(ctypes.c_void_p(self.fmu.component), *args) == 3
        said = self.messages[before:]
        assert len(said) == 1 and said[0][0] == 3, said
        return said[0][1]


PLANT_START = {"q0": [0.3, -0.8, 0.5], "qd0": [0.5, -0.2, 0.1], "I": [0.4, -0.3, 0.15],
               "tau_a": 0.02}


def test_the_layers_model_exchange_rules_in_fmi3_words(unzipped):
    m = Me(unzipped, "ThreeLinkArm")
    x9 = (ctypes.c_double * 9)()
    assert m.fmu.getNumberOfContinuousStates() == 9
    assert m.fmu.getNumberOfEventIndicators() == 0
    assert m.refused(m.fmu.getContinuousStateDerivatives, x9, 9) == \
        "fmi3GetContinuousStateDerivatives is not allowed in state 'instantiated'"
    m.start()
    said = m.raw_refused("fmi3DoStep", ctypes.c_double(0.0), ctypes.c_double(1e-3),
                         ctypes.c_bool(True), *(ctypes.byref(ctypes.c_bool()),) * 3,
                         ctypes.byref(ctypes.c_double()))
    assert said.startswith("fmi3DoStep: this instance was made for Model Exchange "
                           "(fmi3InstantiateModelExchange)"), said
    assert "not allowed in state 'event mode'" in m.refused(m.set_states, [0.0] * 9)
    assert m.raw_refused("fmi3EnterStepMode").startswith(
        "fmi3EnterStepMode: this instance was made for Model Exchange")
    m.fmu.enterContinuousTimeMode()
    said = m.refused(m.fmu.getContinuousStates, x9, 8)
    assert said.startswith("fmi3GetContinuousStates: nContinuousStates is 8, but this FMU "
                           "has 9 continuous states"), said
    said = m.refused(m.set_states, [0.0, 0.0, 0.0, 0.0, math.nan, 0, 0, 0, 0])
    assert said.startswith("fmi3SetContinuousStates: qd[2] = nan is not finite"), said
    assert "no event indicators" in m.refused(m.fmu.getEventIndicators, x9, 1)
    assert "Kt may not be set in state 'continuous-time mode'" in m.refused(
        m.fmu.setFloat64, [m.vr["Kt"]], [0.3])
    m.fmu.setFloat64([m.vr["I"]], [1.0, 0.0, 0.0])  # an input may change between events
    assert m.fmu.completedIntegratorStep() == (False, False)
    m.fmu.setTime(0.5)
    assert m.fmu.getFloat64([m.vr["time"]]) == [0.5]
    m.fmu.enterEventMode()
    m.fmu.terminate()
    assert not [msg for msg in m.messages if msg[0] == 0]  # every message was an error
    m.fmu.freeInstance()


def test_the_interfaces_are_kept_apart(unzipped):
    cs = Me(unzipped, "ThreeLinkArm", cs=True, name="cs")
    cs.start()
    said = cs.raw_refused("fmi3SetTime", ctypes.c_double(0.1))
    assert said.startswith("fmi3SetTime: this instance was made for Co-Simulation "
                           "(fmi3InstantiateCoSimulation)"), said
    n = ctypes.c_size_t()
    assert "made for Co-Simulation" in cs.raw_refused("fmi3GetNumberOfContinuousStates",
                                                      ctypes.byref(n))
    assert cs.raw_refused("fmi3EnterEventMode").startswith(
        "fmi3EnterEventMode: this FMU has no event mode in Co-Simulation")
    said = cs.refused(cs.fmu.getDirectionalDerivative, [cs.vr["x"]], [cs.vr["q"]],
                      [1.0, 0.0, 0.0])
    assert "providesDirectionalDerivatives is false for Co-Simulation" in said, said
    cs.fmu.freeInstance()
    # a Co-Simulation-only FMU refuses Model Exchange, in one line
    md, folder = unzipped["AfcaflController"]
    messages = heard([])
    ctl = FMU3Model(guid=md.guid, unzipDirectory=folder, modelIdentifier="AfcaflController",
                    instanceName="ctl")
    cb = fmi3LogMessageCallback(lambda e, s, c, msg: messages.append((s, msg.decode())))
    assert not ctl.fmi3InstantiateModelExchange(b"ctl", md.guid.encode(),
                                                f"{folder}/resources/".encode(), False,
                                                False, ctypes.c_void_p(), cb)
    assert messages == [(3, "fmi3InstantiateModelExchange: this FMU supports Co-Simulation "
                            "only (its modelDescription.xml has no <ModelExchange>)")]


def test_a_wrong_token_is_refused_in_model_exchange(unzipped):
    md, folder = unzipped["ThreeLinkArm"]
    messages = heard([])
    fmu = FMU3Model(guid="{other}", unzipDirectory=folder, modelIdentifier="ThreeLinkArm",
                    instanceName="x")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(logMessage=lambda e, s, c, msg: messages.append(msg.decode()))
    assert len(messages) == 1 and messages[0].startswith(
        "fmi3InstantiateModelExchange: instantiationToken {other} is not this FMU's")


def test_the_controller_samples_at_time_events(unzipped):
    m = Me(unzipped, "AfcaflArm")
    m.start({"Ts": 1e-3})
    need, terminate, nominals, values, defined, next_time = m.update()
    assert (need, terminate, nominals, defined, next_time) == (False, False, False, True, 1e-3)
    i_vr = [m.vr["I"]]
    held = m.fmu.getFloat64(i_vr, 3)
    m.fmu.enterContinuousTimeMode()
    x = m.states()
    m.fmu.setTime(5e-4)
    m.set_states(x + 1e-3)
    assert m.fmu.getFloat64(i_vr, 3) == held  # between samples the output is held
    m.fmu.enterEventMode()
    m.fmu.setTime(1e-3)
    assert m.update()[5] == 2e-3 and m.fmu.getFloat64(i_vr, 3) != held
    m.fmu.freeInstance()


def _fmi2_me(model, tmp_path):
    md = read_model_description(str(fmi2_fmu(model)))
    fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(str(fmi2_fmu(model)),
                                                         str(tmp_path / "fmi2")),
                    modelIdentifier=model, instanceName="fmi2")
    fmu.instantiate()
    return md, fmu


def test_directional_and_adjoint_derivatives_are_the_fmi2_layers(unzipped, tmp_path):
    m = Me(unzipped, "ThreeLinkArm")
    m.start(PLANT_START)
    m.update()
    m.fmu.enterContinuousTimeMode()
    x = np.array(PLANT_START["q0"] + PLANT_START["qd0"] + [0.1, -0.2, 0.3])
    m.set_states(x)
    md2, f2 = _fmi2_me("ThreeLinkArm", tmp_path)
    vr2 = {v.name: v.valueReference for v in md2.modelVariables}
    f2.setupExperiment(startTime=0.0)
    for name, v in PLANT_START.items():
        vs = v if isinstance(v, list) else [v]
        f2.setReal([vr2[name] if len(vs) == 1 else vr2[f"{name}[{i + 1}]"]
                    for i in range(len(vs))], vs)
    f2.enterInitializationMode()
    f2.exitInitializationMode()
    f2.newDiscreteStates()
    f2.enterContinuousTimeMode()
    f2.setContinuousStates((ctypes.c_double * 9)(*x), 9)
    unknowns3 = [m.vr[d] for d in DERIVATIVES] + [m.vr["x"]]
    unknowns2 = [vr2[f"{d[:-1]}[{i}])"] for d in DERIVATIVES for i in (1, 2, 3)] + [vr2["x"]]
    knowns3, knowns2 = [m.vr["qd"], m.vr["I"]], [vr2[f"{n}[{i}]"] for n in ("qd", "I")
                                                  for i in (1, 2, 3)]
    seed = [1.0, -0.5, 2.0, 0.3, 0.0, -1.0]
    got = m.fmu.getDirectionalDerivative(unknowns3, knowns3, seed, nSensitivity=10)
    assert got == f2.getDirectionalDerivative(unknowns2, knowns2, seed)
    assert any(abs(g) > 1e-3 for g in got)
    # the adjoint with a unit seed is a row of the same Jacobian, bit for bit
    for i in range(10):
        e = [0.0] * 10
        e[i] = 1.0
        row = m.fmu.getAdjointDerivative(unknowns3, knowns3, e, nSensitivity=6)
        columns = [f2.getDirectionalDerivative(unknowns2, [k], [1.0])[i] for k in knowns2]
        assert row == columns, i
    said = m.refused(m.fmu.getDirectionalDerivative, unknowns3, knowns3, seed[:5], 10)
    assert said == ("fmi3GetDirectionalDerivative: nSeed is 5, but the 2 value references "
                    "have 6 values")
    said = m.refused(m.fmu.getDirectionalDerivative, unknowns3, [m.vr["Kt"]], [1.0], 10)
    assert "Kt is neither a continuous state nor an input" in said, said
    said = m.refused(m.fmu.getAdjointDerivative, unknowns3, [0], [1.0] * 10, 1)
    assert "time (value reference 0) is the independent variable" in said, said
    m.fmu.freeInstance()
    f2.freeInstance()


def test_fmu_states_in_model_exchange(unzipped):
    m = Me(unzipped, "ThreeLinkArm")
    m.start(PLANT_START)
    m.fmu.enterContinuousTimeMode()
    x = np.arange(1.0, 10.0) / 10
    m.set_states(x)
    m.fmu.setTime(0.25)
    saved = m.fmu.getFMUState()
    d0 = m.derivatives()
    m.set_states(x * 2)
    assert not np.array_equal(m.derivatives(), d0)
    m.fmu.setFMUState(saved)
    assert np.array_equal(m.states(), x) and np.array_equal(m.derivatives(), d0)
    other = Me(unzipped, "ThreeLinkArm", name="other")
    other.fmu.setFMUState(other.fmu.deserializeFMUState(m.fmu.serializeFMUState(saved)))
    assert np.array_equal(other.states(), x) and np.array_equal(other.derivatives(), d0)
    assert other.fmu.getFloat64([0]) == [0.25]
    cs = Me(unzipped, "ThreeLinkArm", cs=True, name="cs")
    cs.start()
    cs_state = m.fmu.deserializeFMUState(cs.fmu.serializeFMUState(cs.fmu.getFMUState()))
    said = m.refused(m.fmu.setFMUState, cs_state)
    assert said.startswith("fmi3SetFMUState:") and "Co-Simulation instance" in said, said
    for h in (m, other, cs):
        h.fmu.freeInstance()
