"""The FMI 3.0 FMUs' bad-input and FMU-state rules (fmus/native/fmi3/fmi3_layer.c over the
FMI 2.0 layer), through FMPy's FMI 3.0 host.

The FMI 2.0 standalone FMUs' rules hold for FMI 3.0 hosts, in FMI 3.0's words: a refused
call is fmi3Error with one line naming the fmi3* function called (not the FMI 2.0 one
underneath) and the variable; the instance goes on after a refused set. And what FMI 3.0
adds: the instantiationToken, one value reference per array, nValues, the types these FMUs
do not have, the interfaces they do not provide, time as the independent variable.
"""
from __future__ import annotations

import math
import re

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback

from fmus.controller_fmu import MODE
from fmus.fmi3_build import FMI3_DIR

MODELS = ("ThreeLinkArm", "AfcaflController", "Trajectory", "Disturbance", "AfcaflArm")

#: what the FMI 2.0 layer underneath says in FMI 2.0's words: its functions, arguments,
#: attributes and states, none of which an FMI 3.0 host knows
FMI2_WORDS = re.compile(r"fmi2|fmuGUID|fmuResourceLocation|numberOf|'step complete'|"
                        r"'step failed'|\b(nx|ni|dvKnown|vKnown_ref|vUnknown_ref)\b")
#: every message list of the test running (Host's and the instantiations' without one)
HEARD: list = []


def heard(messages: list) -> list:
    """``messages`` (a list the FMU's logger appends to) checked after the test."""
    HEARD.append(messages)
    return messages


@pytest.fixture(autouse=True)
def no_message_in_fmi2_words():
    """Every message of every test here, refusals above all, in FMI 3.0's words."""
    HEARD.clear()
    yield
    said = [m[1] if isinstance(m, tuple) else m for messages in HEARD for m in messages]
    fmi2 = [m for m in said if FMI2_WORDS.search(m)]
    assert not fmi2, fmi2


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    root = tmp_path_factory.mktemp("fmi3_rules")
    out = {}
    for model in MODELS:
        fmu = FMI3_DIR / f"{model}.fmu"
        if not fmu.exists():
            pytest.fail(f"{fmu} is missing: run `make fmus`")
        out[model] = (read_model_description(str(fmu)), extract(str(fmu), str(root / model)))
    return out


class Logged:
    """What an FMI 3.0 instance through FMPy logged (``messages``), and its refusals."""

    def _log(self, env, status, category, message):
        self.messages.append((status, message.decode("utf-8")))

    def refused(self, call, *args) -> str:
        """The one message of a call that must be fmi3Error."""
        before = len(self.messages)
        with pytest.raises(FMICallException) as e:
            call(*args)
        assert e.value.status == 3, e.value
        said = self.messages[before:]
        assert len(said) == 1 and said[0][0] == 3, said
        return said[0][1]


class Host(Logged):
    """One FMI 3.0 Co-Simulation instance through FMPy, with the messages it logged."""

    def __init__(self, unzipped, model, token=None, **instantiate):
        self.md, folder = unzipped[model]
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = heard([])
        self.fmu = FMU3Slave(guid=token or self.md.guid, unzipDirectory=folder,
                             modelIdentifier=model, instanceName="rules")
        self.fmu.instantiate(logMessage=self._log, **instantiate)

    def start(self):
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()


@pytest.fixture
def plant(unzipped):
    h = Host(unzipped, "ThreeLinkArm")
    yield h
    h.fmu.freeInstance()


@pytest.fixture
def controller(unzipped):
    h = Host(unzipped, "AfcaflController")
    yield h
    h.fmu.freeInstance()


def _instantiate_messages(unzipped, model, **kwargs):
    messages = heard([])
    md, folder = unzipped[model]
    fmu = FMU3Slave(guid=kwargs.pop("token", md.guid), unzipDirectory=folder,
                    modelIdentifier=model, instanceName="x")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(logMessage=lambda e, s, c, m: messages.append((s, m.decode())),
                        **kwargs)
    return messages


def test_another_token_is_refused_naming_both(unzipped):
    messages = _instantiate_messages(unzipped, "ThreeLinkArm", token="{not-this-one}")
    md, _ = unzipped["ThreeLinkArm"]
    assert len(messages) == 1 and messages[0][0] == 3
    assert messages[0][1].startswith("fmi3InstantiateCoSimulation: instantiationToken "
                                     "{not-this-one} is not this FMU's " + md.guid)


def test_the_fmi2_guid_is_not_the_token(unzipped):
    """The FMI 2.0 FMU's GUID is another build's: the FMI 3.0 FMU refuses it."""
    from fmus.plant_fmu import ThreeLinkArm
    messages = _instantiate_messages(unzipped, "ThreeLinkArm",
                                     token=ThreeLinkArm.guid_text("standalone"))
    assert "instantiationToken" in messages[0][1]


def test_event_mode_is_refused_at_instantiation(unzipped):
    messages = _instantiate_messages(unzipped, "AfcaflArm", eventModeUsed=True)
    assert messages == [(3, 'fmi3InstantiateCoSimulation: this FMU has no event mode '
                            '(hasEventMode="false")')]


def test_model_exchange_is_refused_by_a_co_simulation_only_fmu(unzipped, controller):
    from ctypes import c_void_p
    messages = heard([])
    cb = fmi3LogMessageCallback(lambda e, s, c, m: messages.append(m.decode()))
    inst = controller.fmu.fmi3InstantiateModelExchange(
        b"me", controller.md.guid.encode(), b"/tmp/", False, False, c_void_p(), cb)
    assert not inst
    assert messages == ["fmi3InstantiateModelExchange: this FMU supports Co-Simulation only "
                        "(its modelDescription.xml has no <ModelExchange>)"]


def test_an_unknown_value_reference_names_the_fmi3_function(plant):
    plant.start()
    said = plant.refused(plant.fmu.getFloat64, [999])
    assert said == "fmi3GetFloat64: no variable has value reference 999"


def test_a_value_reference_of_another_type_says_what_it_is(unzipped):
    h = Host(unzipped, "AfcaflController")
    said = h.refused(h.fmu.setFloat64, [h.vr["mode"]], [2.0])
    assert said == (f"fmi3SetFloat64: value reference {h.vr['mode']} is mode, of type "
                    "Enumeration (fmi3Get/SetInt64), not Float64")
    said = h.refused(h.fmu.setInt32, [h.vr["mode"]], [2])
    assert "is mode, of type Enumeration" in said and said.endswith("not Int32")
    said = h.refused(h.fmu.setInt64, [h.vr["Kt"]], [2])
    assert "is Kt, of type Float64, not Int64" in said
    said = h.refused(h.fmu.setBoolean, [h.vr["Kt"]], [True])
    assert said.startswith("fmi3SetBoolean: value reference") and "not Boolean" in said
    h.fmu.freeInstance()


def test_an_array_is_one_value_reference_and_nValues_must_match(plant):
    plant.start()
    q = plant.vr["q"]
    assert len(plant.fmu.getFloat64([q], 3)) == 3
    said = plant.refused(plant.fmu.getFloat64, [q], 2)
    assert said == "fmi3GetFloat64: nValues is 2, but the 1 value references have 3 values"
    # a whole list of arrays and scalars, and time
    values = plant.fmu.getFloat64([plant.vr["time"], q, plant.vr["x"], plant.vr["qd"]], 8)
    assert values[0] == 0.0 and values[1:4] == plant.fmu.getFloat64([q], 3)


def test_time_is_the_fmus_time_and_cannot_be_set(plant):
    plant.start()
    plant.fmu.doStep(0.0, 1e-3)
    plant.fmu.doStep(1e-3, 1e-3)
    assert plant.fmu.getFloat64([0]) == [2e-3]
    said = plant.refused(plant.fmu.setFloat64, [0], [1.0])
    assert said == ("fmi3SetFloat64: time (value reference 0) is the independent variable: "
                    "it may not be set")


def test_range_errors_are_the_layers_in_fmi3_words(controller):
    h = controller
    said = h.refused(h.fmu.setFloat64, [h.vr["Kt"]], [math.nan])
    assert said == "fmi3SetFloat64: Kt = nan is not finite"
    said = h.refused(h.fmu.setInt64, [h.vr["mode"]], [len(MODE.items) + 1])
    assert said == f"fmi3SetInt64: mode = {len(MODE.items) + 1} is above its maximum " \
                   f"{len(MODE.items)}"
    # a value an Int32 cannot hold is not wrapped into the range
    said = h.refused(h.fmu.setInt64, [h.vr["mode"]], [2 ** 32 + 1])
    assert said == f"fmi3SetInt64: mode = {2 ** 32 + 1} is not a value of its enumeration"
    # the instance goes on: a valid value is taken and used
    h.fmu.setInt64([h.vr["mode"]], [2])
    h.start()
    assert h.fmu.getInt64([h.vr["mode"]]) == [2]


def test_an_element_of_an_array_is_named_in_a_range_error(plant):
    said = plant.refused(plant.fmu.setFloat64, [plant.vr["l"]], [0.3, math.inf, 0.3])
    assert said == "fmi3SetFloat64: l[2] = inf is not finite"


def test_a_call_in_the_wrong_state_names_the_fmi3_function(plant):
    said = plant.refused(plant.fmu.doStep, 0.0, 1e-3)
    assert said == "fmi3DoStep is not allowed in state 'instantiated'"
    plant.start()
    said = plant.refused(plant.fmu.setFloat64, [plant.vr["Kt"]], [1.0])
    assert said == "fmi3SetFloat64: Kt may not be set in state 'step mode'"


def test_a_bad_start_time_names_fmi3EnterInitializationMode(plant):
    said = plant.refused(plant.fmu.enterInitializationMode, None, math.inf)
    assert said.startswith("fmi3EnterInitializationMode: invalid arguments")


CS_INSTANCE = ("this instance was made for Co-Simulation (fmi3InstantiateCoSimulation): "
               "Model Exchange functions are refused")


@pytest.mark.parametrize("call,args,why", [
    ("fmi3EnterEventMode", (), "this FMU has no event mode in Co-Simulation"),
    ("fmi3EnterStepMode", (), "this FMU has no event mode in Co-Simulation"),
    ("fmi3EnterConfigurationMode", (), "this FMU has no structural parameters"),
    ("fmi3EnterContinuousTimeMode", (), CS_INSTANCE),
    ("fmi3SetTime", (0.5,), CS_INSTANCE),
])
def test_what_these_fmus_do_not_provide_is_refused_in_one_line(plant, call, args, why):
    said = plant.refused(getattr(plant.fmu, call), plant.fmu.component, *args)
    assert said.startswith(f"{call}: {why}")


def _step(h, n, t0=0.0, dt=1e-3):
    q = h.vr["q"]
    rows = []
    for k in range(n):
        h.fmu.setFloat64([h.vr["I"]], [0.3 * math.sin(k / 7), 0.2, -0.1])
        h.fmu.doStep(t0 + k * dt, dt)
        rows.append(h.fmu.getFloat64([q, h.vr["qd"]], 6))
    return rows


def test_fmu_state_get_set_and_serialize_continue_bit_for_bit(unzipped):
    a = Host(unzipped, "ThreeLinkArm")
    a.start()
    _step(a, 50)
    state = a.fmu.getFMUState()
    blob = a.fmu.serializeFMUState(state)
    reference = _step(a, 50, 0.05)
    a.fmu.setFMUState(state)
    assert _step(a, 50, 0.05) == reference
    b = Host(unzipped, "ThreeLinkArm")
    b.start()
    restored = b.fmu.deserializeFMUState(blob)
    b.fmu.setFMUState(restored)
    assert b.fmu.getFloat64([0]) == [0.05]
    assert _step(b, 50, 0.05) == reference
    b.fmu.freeFMUState(restored)
    a.fmu.freeFMUState(state)
    a.fmu.freeInstance()
    b.fmu.freeInstance()


def test_a_state_of_another_fmu_is_refused(unzipped):
    a, b = Host(unzipped, "ThreeLinkArm"), Host(unzipped, "AfcaflController")
    a.start()
    b.start()
    blob = a.fmu.serializeFMUState(a.fmu.getFMUState())
    said = b.refused(b.fmu.deserializeFMUState, blob)
    assert said.startswith("fmi3DeserializeFMUState:"), said
    said = b.refused(b.fmu.deserializeFMUState, b"\0" * 7)
    assert said.startswith("fmi3DeserializeFMUState:"), said
    a.fmu.freeInstance()
    b.fmu.freeInstance()


def test_the_fmi2_words_check_can_fail():
    """The check sees the FMI 2.0 layer's words (as the messages said them before FMI 3.0's
    were mapped in the front end)."""
    for said in ("fmi3DoStep: this instance was made for Model Exchange (fmi2Instantiate "
                 "with fmi2ModelExchange): its host integrates it",
                 "fmi3SetFloat64: Kt may not be set in state 'step complete'",
                 "fmi3GetContinuousStates: nx is 8, but this FMU has 9 continuous states "
                 "(numberOfContinuousStates)"):
        assert FMI2_WORDS.search(said), said
    assert not FMI2_WORDS.search("fmi3GetContinuousStates: nContinuousStates is 8, but "
                                 "this FMU has 9 continuous states "
                                 "(fmi3GetNumberOfContinuousStates)")


def test_reset_gives_a_new_instance(plant):
    plant.start()
    first = _step(plant, 20)
    plant.fmu.reset()
    plant.start()
    assert _step(plant, 20) == first


# --- fmi3GetVariableDependencies: the ModelStructure's lists --------------------------------

def _dependencies(h, vr):
    """(count, [(element of dependent, independent, its element, kind)]) by the raw calls
    (FMPy's getNumberOfVariableDependencies passes a type, not a variable)."""
    from ctypes import POINTER, byref, c_int, c_size_t, c_uint32, c_void_p
    lib, inst = h.fmu.dll, c_void_p(h.fmu.component)
    lib.fmi3GetNumberOfVariableDependencies.argtypes = [c_void_p, c_uint32, POINTER(c_size_t)]
    lib.fmi3GetVariableDependencies.argtypes = [c_void_p, c_uint32, POINTER(c_size_t),
                                                POINTER(c_uint32), POINTER(c_size_t),
                                                POINTER(c_int), c_size_t]
    n = c_size_t()
    assert lib.fmi3GetNumberOfVariableDependencies(inst, vr, byref(n)) == 0
    n = n.value
    e, ind, ei, kind = (c_size_t * n)(), (c_uint32 * n)(), (c_size_t * n)(), (c_int * n)()
    assert lib.fmi3GetVariableDependencies(inst, vr, e, ind, ei, kind, n) == 0
    return n, list(zip(e, ind, ei, kind))


def _structure(md, initial):
    unknowns = md.initialUnknowns if initial else md.outputs + md.derivatives
    return {u.variable.valueReference: sorted(d.valueReference for d in u.dependencies)
            for u in unknowns}


@pytest.mark.parametrize("model", MODELS)
def test_variable_dependencies_are_the_model_descriptions_structure(unzipped, model):
    h = Host(unzipped, model)
    checked = 0
    for initial in (True, False):
        if not initial:
            h.start()
        listed = _structure(h.md, initial)
        for v in h.md.modelVariables:
            n, rows = _dependencies(h, v.valueReference)
            want = listed.get(v.valueReference, [])  # not an unknown of the phase: none
            assert n == len(want) and [r[1] for r in rows] == want, (v.name, initial)
            # whole variables (element index 0), all of kind dependent (fmi3Dependent = 5)
            assert all((r[0], r[2], r[3]) == (0, 0, 5) for r in rows)
            checked += n
    assert checked > 0
    h.fmu.freeInstance()


def test_variable_dependencies_refusals(plant):
    from ctypes import byref, c_size_t, c_void_p
    lib, inst = plant.fmu.dll, c_void_p(plant.fmu.component)
    before = len(plant.messages)
    assert lib.fmi3GetNumberOfVariableDependencies(inst, 999, byref(c_size_t())) == 3
    assert plant.messages[before:] == [
        (3, "fmi3GetNumberOfVariableDependencies: no variable has value reference 999")]
    qdd = plant.vr["qdd"]
    n, _ = _dependencies(plant, qdd)
    assert n > 1
    assert lib.fmi3GetVariableDependencies(inst, qdd, None, None, None, None, n - 1) == 3
    assert plant.messages[-1] == (3, f"fmi3GetVariableDependencies: nDependencies is {n - 1}, "
                                     f"but qdd has {n} (fmi3GetNumberOfVariableDependencies)")


def test_scheduled_execution_is_refused_in_one_line(plant):
    from ctypes import c_void_p
    messages = heard([])
    cb = fmi3LogMessageCallback(lambda e, s, c, m: messages.append(m.decode()))
    from fmpy.fmi3 import (fmi3ClockUpdateCallback, fmi3LockPreemptionCallback,
                           fmi3UnlockPreemptionCallback)
    assert not plant.fmu.fmi3InstantiateScheduledExecution(
        b"se", plant.md.guid.encode(), b"/tmp/", False, False, c_void_p(), cb,
        fmi3ClockUpdateCallback(), fmi3LockPreemptionCallback(), fmi3UnlockPreemptionCallback())
    assert messages == ["fmi3InstantiateScheduledExecution: this FMU has no Scheduled "
                        "Execution"]


def test_no_description_of_the_model_descriptions_is_in_fmi2_words():
    """What a tool shows of the FMU (the log categories' descriptions above all) names FMI
    3.0's statuses, not FMI 2.0's."""
    import zipfile
    import xml.etree.ElementTree as ET
    for model in MODELS:
        with zipfile.ZipFile(FMI3_DIR / f"{model}.fmu") as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        said = [e.get("description") for e in root.iter() if e.get("description")]
        assert len(said) > 10, model
        assert not [d for d in said if FMI2_WORDS.search(d)], model
