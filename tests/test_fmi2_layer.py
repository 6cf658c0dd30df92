"""The FMI layer alone (fmus/native/fmi2/), linked with a model in plain C
(tests/layer_model.c) as the standalone FMUs link theirs: no Python in the binary, the fmi2*
functions its only exports, and the layer's rules (call sequence, value references and
when each may be set, declared ranges, log categories, lazy outputs, the fmuGUID, FMU states:
their format, checks, owners and lifetime, the messages' form) with no Python model behind
them."""
import ctypes
import re
import struct
import subprocess
import zlib
from pathlib import Path
from typing import Optional

import fmpy
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2LastSuccessfulTime,
                       fmi2Terminated)

from fmus.standalone import LAYER, ROOT
from harness.conformance.common import build_host, run_host

HERE = Path(__file__).resolve().parent
MODEL = "LayerModel"
GUID = "{layer-model-1}"
U, Y, X, T, REFRESHES = range(5)
FMI2_FUNCTIONS = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal",
    "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger",
    "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus",
    "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
    # Model Exchange (a model without its hooks refuses fmi2ModelExchange at instantiation)
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
    "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates"}


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """An extracted FMU folder holding the layer + the C model (no model description: the
    hosts here need none)."""
    out = tmp_path_factory.mktemp("layer")
    binary = out / "binaries" / "linux64" / f"{MODEL}.so"
    binary.parent.mkdir(parents=True)
    (out / "resources").mkdir()
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror",
                    "-fvisibility=hidden", f"-I{headers}", f"-I{ROOT}",
                    *(str(ROOT / f) for f in LAYER if f.endswith(".c")),
                    str(HERE / "layer_model.c"), "-o", str(binary), "-lm", "-lpthread"],
                   check=True, capture_output=True)
    return out


def test_the_access_mask_bits_are_the_variable_declarations():
    from fmus import variables
    header = (ROOT / "fmus" / "native" / "fmi2" / "fmi2_layer.h").read_text()
    for name in ("SET_INSTANTIATED", "SET_INIT", "SET_STEP", "IS_INPUT", "NO_FEEDTHROUGH",
                 "FINITE"):
        assert f"#define FMI_{name} {getattr(variables, name)}" in " ".join(header.split())


@pytest.mark.slow
def test_the_binary_exports_the_fmi_functions_alone_and_needs_no_python(folder):
    binary = folder / "binaries" / "linux64" / f"{MODEL}.so"
    nm = subprocess.run(["nm", "-D", "--defined-only", str(binary)], check=True,
                        capture_output=True, text=True).stdout
    assert {line.split()[-1] for line in nm.splitlines() if line.strip()} == FMI2_FUNCTIONS
    needed = subprocess.run(["readelf", "-d", str(binary)], check=True, capture_output=True,
                            text=True).stdout
    assert "NEEDED" in needed and "python" not in needed.lower()


def test_the_native_host_gets_errors_and_replays_a_state(folder, tmp_path):
    exe = build_host(tmp_path)
    p, v = run_host(exe, folder, MODEL, GUID, X, "errors")
    assert p.returncode == 0, p.stdout + p.stderr
    for key in ("doStep_before_init", "exit_before_enter", "get_unknown_vr", "negative_step",
                "zero_step", "wrong_time", "enter_again"):
        assert v[key] == "3", key
    logs = [line for line in p.stdout.splitlines() if line.startswith("log ")]
    assert len(logs) == 7 and "log native 3 logStatusError fmi2GetReal is not allowed in state " \
                              "'instantiated'" in logs
    p, v = run_host(exe, folder, MODEL, GUID, X, "state")
    assert p.returncode == 0 and v["replay_identical"] == "1" and v["reset"] == "0", p.stdout
    # x followed u = 0.5 over 50 Euler steps of 1 ms with T = 0.1 s, from 0
    assert float(v["replay_values"].split()[0]) == pytest.approx(0.5 * (1 - 0.99 ** 50))


class Slave:
    """The C model through fmpy's FMU2Slave, its log messages collected."""

    def __init__(self, folder: Path, name: str = "c", guid: str = GUID, logging_on=False):
        self.messages = []
        self.fmu = FMU2Slave(guid=guid, unzipDirectory=str(folder), modelIdentifier=MODEL,
                             instanceName=name)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)

    def _log(self, env, name, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def refused(self, call, *args) -> str:
        """The one message of a call that must be fmi2Error."""
        mark = len(self.messages)
        with pytest.raises(FMICallException) as e:
            call(*args)
        assert e.value.status == 3
        new = self.messages[mark:]
        assert len(new) == 1 and new[0][0] == 3, new
        return new[0][2]

    def start(self, t=None, u=None):
        self.fmu.setupExperiment(startTime=0.0)
        for vr, value in ((T, t), (U, u)):
            if value is not None:
                self.fmu.setReal([vr], [value])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()


def test_calls_in_the_wrong_state_and_unknown_value_references_are_refused(folder):
    s = Slave(folder)
    f = s.fmu
    assert s.refused(f.doStep, 0.0, 0.1) == "fmi2DoStep is not allowed in state 'instantiated'"
    assert s.refused(f.getReal, [X]) == "fmi2GetReal is not allowed in state 'instantiated'"
    assert s.refused(f.setReal, [5], [1.0]) == "fmi2SetReal: no Real variable has value " \
                                               "reference 5"
    assert s.refused(f.getBoolean, [0]) == "fmi2GetBoolean is not allowed in state " \
                                           "'instantiated'"
    f.setString([0], ["first"])
    s.start(t=0.5)
    assert s.refused(f.setReal, [T], [1.0]) == "fmi2SetReal: T may not be set in state " \
                                               "'step complete'"
    assert s.refused(f.setString, [0], ["x"]) == "fmi2SetString: label may not be set in " \
                                                  "state 'step complete'"
    assert s.refused(f.getString, [1]) == "fmi2GetString: no String variable has value " \
                                          "reference 1"
    assert s.refused(f.getBoolean, [0]) == "fmi2GetBoolean: no Boolean variable has value " \
                                           "reference 0"
    f.setInteger([0], [7])  # tunable
    assert f.getInteger([0]) == [7] and f.getString([0]) == [b"first"]
    assert s.refused(f.doStep, 1.0, 0.1).startswith("fmi2DoStep: currentCommunicationPoint 1 ")
    f.doStep(0.0, 0.1)  # still usable
    f.freeInstance()


@pytest.mark.parametrize("value, why", [
    (float("nan"), "nan is not finite"), (float("inf"), "inf is not finite"),
    (float("-inf"), "-inf is not finite"), (1000.5, "1000.5 is above its maximum 1000.0")])
def test_a_real_outside_its_declared_range_is_refused_and_not_stored(folder, value, why):
    s = Slave(folder)
    f = s.fmu
    f.setReal([U], [0.25])
    # all or nothing: u is in range (it may even be NaN: it is not declared finite), T not
    assert s.refused(f.setReal, [U, T], [0.5, value]) == f"fmi2SetReal: T = {why}"
    s.start()
    assert f.getReal([U, T]) == [0.25, 0.1]  # neither value was stored
    f.freeInstance()


def test_an_integer_outside_its_declared_range_is_refused(folder):
    s = Slave(folder)
    f = s.fmu
    assert s.refused(f.setInteger, [0], [11]) == "fmi2SetInteger: n = 11 is above its " \
                                                 "maximum 10"
    assert s.refused(f.setInteger, [0], [-1]) == "fmi2SetInteger: n = -1 is below its " \
                                                 "minimum 0"
    f.setInteger([0], [10])  # the bounds are in the range
    s.start()
    assert f.getInteger([0]) == [10]
    f.freeInstance()


def test_the_instance_goes_on_after_a_refused_set(folder):
    s = Slave(folder)
    f = s.fmu
    s.start(t=0.5, u=1.0)
    assert s.refused(f.setReal, [T], [float("nan")]).endswith("may not be set in state "
                                                              "'step complete'")
    assert s.refused(f.setInteger, [0], [99]) == "fmi2SetInteger: n = 99 is above its " \
                                                 "maximum 10"
    f.doStep(0.0, 0.1)  # not in the error state: the step is taken as usual
    assert f.getReal([X]) == [pytest.approx(0.2)] and f.getInteger([0]) == [0]
    f.setInteger([0], [3])
    assert f.getInteger([0]) == [3]
    f.freeInstance()


def test_outputs_are_refreshed_only_when_stale_and_inputs_stale_only_feedthrough(folder):
    s = Slave(folder)
    f = s.fmu
    s.start(t=0.5, u=1.0)
    f.doStep(0.0, 0.1)
    x, r = f.getReal([X, REFRESHES])  # stale after the step: one refresh
    assert x == pytest.approx(0.2) and f.getReal([REFRESHES]) == [r]
    f.setReal([U], [2.0])
    assert f.getReal([X]) == [x] and f.getReal([REFRESHES]) == [r]  # x needs no refresh
    assert f.getReal([Y]) == [x + 2.0] and f.getReal([REFRESHES]) == [r + 1]
    f.setReal([U], [2.0])  # the same value: nothing is stale
    assert f.getReal([Y, REFRESHES]) == [x + 2.0, r + 1]
    f.freeInstance()


def test_log_categories_are_checked_and_filter_the_models_messages(folder):
    s = Slave(folder, logging_on=True)
    assert s.messages == [(0, "logEvents", "instantiated c (100\uff05 C)")]
    s.fmu.setDebugLogging(True, ["logStatusError"])
    assert s.refused(s.fmu.setDebugLogging, True, ["logStatusWarning", "bogus"]) == (
        "fmi2SetDebugLogging: unknown log category 'bogus'; this FMU has logEvents, "
        "logStatusWarning, logStatusDiscard, logStatusError, logAll")
    s.start(u=float("nan"))  # the model logs an fmi2Discard: with any categories
    with pytest.raises(FMICallException) as e:
        s.fmu.doStep(0.0, 0.1)
    assert e.value.status == 2
    assert s.messages[-1] == (2, "logStatusDiscard", "u is not finite at t = 0 s (FMU time "
                                                     "0 s)")
    assert s.fmu.getBooleanStatus(fmi2Terminated)  # the step failed
    assert s.refused(s.fmu.doStep, 0.0, 0.1) == "fmi2DoStep is not allowed in state " \
                                                "'step failed'"
    s.fmu.reset()
    assert s.refused(s.start, -1.0) == "T = -1 must be positive"  # from the model
    assert s.refused(s.fmu.exitInitializationMode) == (
        "fmi2ExitInitializationMode is not allowed in state 'error'")
    s.fmu.reset()  # usable again
    s.start()
    s.fmu.freeInstance()


# a serialized state's header (fmi2_layer.c, SerHeader): magic, byte order, format version,
# header size, FMI state, time, model identifier and GUID lengths, payload size, CRC-32
HEADER = struct.Struct("=8sIIIIdIIQII")


def header(data: bytes) -> dict:
    names = ("magic", "byte_order", "version", "header_size", "fmi_state", "time",
             "model_length", "guid_length", "payload_size", "checksum", "reserved")
    return dict(zip(names, HEADER.unpack_from(data)))


def resealed(data: bytes) -> bytes:
    """data with its checksum made right again (what a deliberate host can do)."""
    zeroed = data[:48] + bytes(4) + data[52:]
    return zeroed[:48] + struct.pack("=I", zlib.crc32(zeroed)) + zeroed[52:]


def test_a_serialized_state_is_the_layers_header_and_the_models_struct(folder):
    a = Slave(folder, "a")
    a.start(u=1.0)
    a.fmu.doStep(0.0, 0.1)
    data = bytes(a.fmu.serializeFMUstate(a.fmu.getFMUstate()))
    h = header(data)
    assert h["magic"] == b"AFCAFLfs" and h["version"] == 3 and h["header_size"] == HEADER.size
    assert h["time"] == pytest.approx(0.1) and h["reserved"] == 0
    identity = data[HEADER.size:HEADER.size + h["model_length"] + h["guid_length"]]
    assert identity == MODEL.encode() + GUID.encode()
    # the model's State: reals[5], ints[1], label[64], x (with its padding)
    assert h["payload_size"] == len(data) - HEADER.size - len(identity) == 120
    payload = data[-120:]
    assert struct.unpack_from("=5d", payload)[0] == 1.0  # u
    x = 0.0 + 0.1 * (1.0 - 0.0) / 0.1  # one Euler step of 0.1 s with u = 1, T = 0.1 s
    assert payload[44:49] == b"none\0" and struct.unpack_from("=d", payload, 112)[0] == x
    assert resealed(data) == data  # the checksum is zlib's CRC-32 over it all
    a.fmu.freeInstance()


def test_states_round_trip_and_move_between_instances_of_the_fmu(folder):
    a, b = Slave(folder, "a"), Slave(folder, "b")
    a.start(u=1.0)
    a.fmu.doStep(0.0, 0.1)
    saved = a.fmu.getFMUstate()
    data = bytes(a.fmu.serializeFMUstate(saved))
    a.fmu.doStep(0.1, 0.1)
    later = a.fmu.getReal([X])
    a.fmu.setFMUstate(saved)
    assert a.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(0.1)
    a.fmu.doStep(0.1, 0.1)
    assert a.fmu.getReal([X]) == later
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(data))  # another instance: the same run
    b.fmu.doStep(0.1, 0.1)
    assert b.fmu.getReal([X]) == later
    freed = ctypes.c_void_p(saved.value)
    a.fmu.freeFMUstate(saved)
    assert a.refused(a.fmu.setFMUstate, freed) == (
        f"fmi2SetFMUstate: {hex(freed.value)} is not an FMU state made by fmi2GetFMUstate or "
        "fmi2DeSerializeFMUstate of this FMU (or it was freed)")
    a.fmu.freeInstance()
    b.fmu.freeInstance()


def test_damaged_or_foreign_bytes_are_refused_before_the_model_sees_them(folder):
    a = Slave(folder, "a")
    a.start(u=1.0)
    data = bytes(a.fmu.serializeFMUstate(a.fmu.getFMUstate()))
    h = header(data)
    deserialize = a.fmu.deSerializeFMUstate
    assert a.refused(deserialize, data[:20]) == (
        "fmi2DeSerializeFMUstate: 20 bytes are too few for a serialized FMU state (its header "
        "alone has 56)")
    assert a.refused(deserialize, b"x" * 100) == (
        "fmi2DeSerializeFMUstate: the bytes are not a serialized FMU state of an afcafl FMU "
        "(no AFCAFLfs header)")
    assert a.refused(deserialize, data[:-1]) == (
        f"fmi2DeSerializeFMUstate: the FMU state's lengths (model {len(MODEL)}, GUID "
        f"{len(GUID)}, payload 120 bytes) do not add up to its {len(data) - 1} bytes: it was "
        "cut or changed")
    damaged = bytearray(data)
    damaged[-10] ^= 1
    assert a.refused(deserialize, bytes(damaged)).startswith(
        f"fmi2DeSerializeFMUstate: the FMU state's checksum is 0x{h['checksum']:08x}, its "
        "bytes give 0x")
    foreign = resealed(data.replace(GUID.encode(), b"{layer-model-2}"))
    assert a.refused(deserialize, foreign) == (
        f"fmi2DeSerializeFMUstate: the FMU state belongs to another FMU (LayerModel, GUID "
        f"{{layer-model-2}}), not to this one (LayerModel, GUID {GUID})")
    version = resealed(data[:12] + struct.pack("=I", 2) + data[16:])
    assert a.refused(deserialize, version) == (
        "fmi2DeSerializeFMUstate: the FMU state has format version 2 (header of 56 bytes); "
        "this FMU reads version 3 (56)")
    # a checksum made right again does not get a field out of range past the model's check
    endless = bytearray(data)
    endless[-120 + 44:-120 + 108] = b"x" * 64
    assert a.refused(deserialize, resealed(bytes(endless))) == (
        "fmi2DeSerializeFMUstate: the label has no end")
    assert a.fmu.getString([0]) == [b"none"]  # the instance is as it was, and usable
    a.fmu.doStep(0.0, 0.1)
    a.fmu.freeInstance()


def test_the_states_an_instance_made_are_freed_with_it(folder):
    a, b = Slave(folder, "a"), Slave(folder, "b")
    a.start()
    made = a.fmu.getFMUstate()
    data = bytes(a.fmu.serializeFMUstate(made))
    read = a.fmu.deSerializeFMUstate(data)
    kept = b.fmu.getFMUstate()
    a.fmu.freeInstance()  # the host never freed made and read
    for state in (made, read):
        assert b.refused(b.fmu.setFMUstate, state).endswith("(or it was freed)")
    b.fmu.setFMUstate(kept)  # b's own is alive
    b.fmu.freeInstance()


def test_a_wrong_guid_is_refused_at_instantiation_naming_both(folder):
    messages = []
    fmu = FMU2Slave(guid="{layer-model-0}", unzipDirectory=str(folder), modelIdentifier=MODEL,
                    instanceName="old")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(callbacks=callbacks_of(messages))
    assert messages == [(3, "fmi2Instantiate: fmuGUID {layer-model-0} is not this FMU's GUID "
                            f"{GUID}: the modelDescription.xml read is not the one this "
                            "binary was built with")]


def callbacks_of(messages: list, names: Optional[list] = None) -> fmi2CallbackFunctions:
    """Callbacks whose logger decodes as FMPy's does (strict UTF-8): the status and message
    into messages, the instance name into names."""
    def log(env, name, status, category, message):
        messages.append((status, message.decode("utf-8")))
        if names is not None:
            names.append(name.decode("utf-8"))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    callbacks._keep = callbacks.logger  # ctypes callbacks must outlive their use
    return callbacks


def test_messages_are_utf8_one_line_and_capped(folder):
    lib = ctypes.CDLL(str(folder / "binaries" / "linux64" / f"{MODEL}.so"))
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    messages, names = [], []
    callbacks = callbacks_of(messages, names)

    def refusal(name: bytes, uri: bytes) -> str:
        mark = len(messages)
        assert not lib.fmi2Instantiate(name, 1, GUID.encode(), uri, ctypes.byref(callbacks),
                                       0, 0)
        assert len(messages) == mark + 1
        return messages[-1][1]

    prefix = "fmi2Instantiate: fmuResourceLocation must be a file URI of this machine " \
             "(file:///...), got "
    # bytes that are not UTF-8 (and a control character) as \xNN; valid UTF-8 kept
    assert refusal(b"n\xe9", b"http://h/\xff\xc3\xa9\xed\xa0\x80\x01") == (
        prefix + "'http://h/\\xFF\u00e9\\xED\\xA0\\x80\\x01'")
    assert names[-1] == "n\\xE9"
    # line breaks: one " | " for each run of them
    assert refusal(b"n", b"http://h/a\r\nb\n\nc\n") == prefix + "'http://h/a | b | c | '"
    # a long message keeps its start and its end around the mark of the cut
    text = refusal(b"n", b"http://h/" + b"\xc3\xa9" * 3000 + b"/end")
    assert len(text.encode("utf-8")) <= 2048 and text.startswith(prefix + "'http://h/\u00e9")
    assert text.endswith("\u00e9/end'") and re.search(r" \[\.\.\. \d+ bytes cut \.\.\.\] ", text)


def test_instantiation_is_refused_with_a_message(folder):
    lib = ctypes.CDLL(str(folder / "binaries" / "linux64" / f"{MODEL}.so"))
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    messages = []
    logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: messages.append(
        msg.decode()))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = logger
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    for name, guid, uri, text in (
            (b"raw", b"", b"file:///tmp", "fmi2Instantiate: fmuGUID is empty"),
            (b"", b"{g}", b"file:///tmp", "fmi2Instantiate: instanceName must not be empty"),
            (b"raw", GUID.encode(), b"https://example.org/r",
             "fmi2Instantiate: fmuResourceLocation must be a file URI of this machine "
             "(file:///...), got 'https://example.org/r'")):
        mark = len(messages)
        assert not lib.fmi2Instantiate(name, 1, guid, uri, ctypes.byref(callbacks), 0, 0)
        assert messages[mark:] and messages[mark].startswith(text), messages[mark:]
