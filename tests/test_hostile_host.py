"""Every shipped FMU of both flavours (fmus/build/*.fmu, fmus/build/standalone/*.fmu) tried as
a careless or hostile host would: every byte of a serialized state changed in turn, states
left to fmi2FreeInstance, a wrong fmuGUID, bytes that are not UTF-8 in what reaches the
messages, a folder whose name is not UTF-8. The FMI layer's rules behind these are tested one by one in test_fmi2_layer.py;
here they hold for the models as shipped. The state and memory runs are child processes
(tests/hostile_host.py): a crash is the child's, and its last line names the byte.

Every byte of a state is tried, in both flavours (a Python FMU's state is a few hundred bytes
of JSON). The memory runs are 1,000 cycles of 11 states left to fmi2FreeInstance, in both
flavours (a Python FMU's RSS moves by a few hundred kB without a leak: measured 232 and 272
kB over 2,000 cycles, against the ~14 MB a leak of those states would have added; a quarter
of the leak, the limit, is 1.7 MB over 1,000)."""
import ctypes
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from urllib.parse import quote_from_bytes

import fmpy
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

HERE = Path(__file__).resolve().parent
BUILD = HERE.parent / "fmus" / "build"
PYTHON_FMUS = ["ThreeLinkArm", "AfcaflController"]
STANDALONE_FMUS = ["ThreeLinkArm", "AfcaflController", "Trajectory", "Disturbance",
                   "AfcaflArm"]
FMUS = [BUILD / f"{n}.fmu" for n in PYTHON_FMUS] + \
       [BUILD / "standalone" / f"{n}.fmu" for n in STANDALONE_FMUS]
IDS = [f"{p.parent.name}/{p.stem}".replace("build/", "python/") for p in FMUS]


class Shipped:
    def __init__(self, path: Path, tmp: Path):
        if not path.exists():
            pytest.fail(f"{path} is missing: run `make fmus` (make test does it first)")
        self.path = path
        self.standalone = path.parent.name == "standalone"
        self.folder = Path(extract(str(path), str(tmp)))
        md = read_model_description(str(self.folder))
        self.model = md.coSimulation.modelIdentifier
        self.guid = md.guid

    def child(self, *args, timeout=120) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, str(HERE / "hostile_host.py"), args[0],
                               str(self.folder), self.model, self.guid, *map(str, args[1:])],
                              capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module", params=FMUS, ids=IDS)
def fmu(request, tmp_path_factory) -> Shipped:
    return Shipped(request.param, tmp_path_factory.mktemp("hostile"))


@pytest.mark.slow
def test_every_byte_of_a_state_changed_is_refused_and_never_a_crash(fmu):
    p = fmu.child("bytes", 1)
    lines = p.stdout.splitlines()
    if p.returncode != 0:
        last = next((line for line in reversed(lines) if line.startswith("byte ")), "")
        pytest.fail(f"{fmu.path.name}: the host ended with {p.returncode} at {last!r} (the "
                    f"state's byte index and how it was changed): {p.stderr[-2000:]}")
    counts = json.loads(lines[-1].removeprefix("result "))
    assert counts["tried"] == counts["size"] > 56  # every byte, the header's and the model's
    # a checksum that no longer holds: every one refused before a model saw it
    assert counts["refused"] == counts["size"] and counts["unchanged"] == 0
    # resealed: every byte of the header but the time's 8 and the checksum's 4 (rewritten),
    # and of the model identifier and GUID, refused by the layer; the model's field checks
    # refuse what they must; the rest (a value changed) steps without a crash
    assert counts["resealed_refused"] >= 56 - 12 + len(fmu.model) + len(fmu.guid)
    assert counts["resealed_refused"] + counts["resealed_accepted"] == counts["size"]


@pytest.mark.slow
def test_states_left_to_free_instance_are_freed(fmu):
    cycles, states = 1000, 11
    p = fmu.child("memory", cycles, states - 1)  # the last state deserialized: one more
    assert p.returncode == 0, p.stderr[-2000:]
    rss = dict(line.split() for line in p.stdout.splitlines())
    growth = int(rss["end"]) - int(rss["warm"])
    size = len(serialized(fmu))
    leak = states * (cycles - cycles // 10) * size / 1024  # kB, had each state been kept
    assert growth < leak / 4, f"{growth} kB more over the cycles (a leak would be {leak:.0f})"


def serialized(fmu: Shipped) -> bytes:
    s = FMU2Slave(guid=fmu.guid, unzipDirectory=str(fmu.folder), modelIdentifier=fmu.model,
                  instanceName="size")
    messages = []
    s.instantiate(callbacks=callbacks(messages))
    data = bytes(s.serializeFMUstate(s.getFMUstate()))
    s.freeInstance()
    return data


def callbacks(messages: list) -> fmi2CallbackFunctions:
    """A logger that reads as FMPy's does: strict UTF-8 (a raw byte raises inside it)."""
    def log(env, name, status, category, message):
        messages.append((name.decode("utf-8"), status, message.decode("utf-8")))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    return cb


def instantiate(fmu: Shipped, name: bytes, guid: bytes, uri: bytes):
    """fmi2Instantiate as a host calls it; the component (or None) and the messages."""
    lib = ctypes.CDLL(str(fmu.folder / "binaries" / "linux64" / f"{fmu.model}.so"))
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    messages = []
    cb = callbacks(messages)
    c = lib.fmi2Instantiate(name, 1, guid, uri, ctypes.byref(cb), 0, 0)
    if c:
        lib.fmi2FreeInstance(c)
    return c, messages


def one_line(messages):
    assert messages and all("\n" not in m and "\r" not in m and len(m.encode()) <= 2048
                            for _, _, m in messages), messages


def test_a_wrong_guid_is_refused_naming_both(fmu):
    uri = (fmu.folder / "resources").as_uri().encode()
    c, messages = instantiate(fmu, b"old", b"{00000000-0000-0000-0000-000000000000}", uri)
    assert c is None and len(messages) == 1  # one line, naming both
    one_line(messages)
    assert "{00000000-0000-0000-0000-000000000000}" in messages[0][2], messages
    assert fmu.guid in messages[0][2], messages
    c, messages = instantiate(fmu, b"new", fmu.guid.encode(), uri)  # the right one works
    assert c and not messages


def test_bytes_that_are_not_utf8_reach_the_host_as_escapes(fmu):
    # an instance name, a GUID and a resource location with raw bytes and a line break:
    # refused, in messages FMPy's logger reads
    c, messages = instantiate(fmu, b"arm\xff", b"{\xfe}", b"file://host\xe9/r\nx")
    assert c is None
    one_line(messages)
    assert all(name == "arm\\xFF" for name, _, _ in messages)
    c, messages = instantiate(fmu, b"arm\xff", fmu.guid.encode(), b"http://h/\xe9\nx")
    assert c is None
    one_line(messages)
    assert "'http://h/\\xE9 | x'" in messages[-1][2]
    if fmu.model not in ("AfcaflController", "AfcaflArm"):
        return
    # a path of bad input in a String parameter: the estimator file
    s = FMU2Slave(guid=fmu.guid, unzipDirectory=str(fmu.folder), modelIdentifier=fmu.model,
                  instanceName="arm")
    messages = []
    s.instantiate(callbacks=callbacks(messages))
    vr = next(v.valueReference for v in read_model_description(str(fmu.folder)).modelVariables
              if v.name == "fuzzy_diagonal")
    s.fmi2SetString(s.component, (ctypes.c_uint * 1)(vr),
                    1, (ctypes.c_char_p * 1)(b"/nonexistent/\xff\n.fis"))
    s.setupExperiment(startTime=0.0)
    with pytest.raises(Exception):
        s.enterInitializationMode()
    one_line(messages)
    assert any("nonexistent" in m for _, _, m in messages), messages
    s.freeInstance()


def test_a_folder_whose_path_is_not_utf8_runs_and_its_messages_read(fmu, tmp_path):
    # the FMU unpacked under a name with a raw byte and a line break: it runs, and a message
    # naming a file in it (the estimator's) reaches FMPy's logger escaped, on one line
    folder = os.fsencode(tmp_path) + b"/arm\xff\nx"
    zipfile.ZipFile(fmu.path).extractall(os.fsdecode(folder))
    uri = b"file://" + quote_from_bytes(folder + b"/resources").encode()
    lib = ctypes.CDLL(folder + f"/binaries/linux64/{fmu.model}.so".encode())
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    c_void = ctypes.c_void_p
    for name, args in (("fmi2SetupExperiment", [c_void, ctypes.c_int, ctypes.c_double,
                                                 ctypes.c_double, ctypes.c_int,
                                                 ctypes.c_double]),
                       ("fmi2EnterInitializationMode", [c_void]),
                       ("fmi2ExitInitializationMode", [c_void]),
                       ("fmi2DoStep", [c_void, ctypes.c_double, ctypes.c_double, ctypes.c_int]),
                       ("fmi2SetString", [c_void, c_void, ctypes.c_size_t, c_void]),
                       ("fmi2FreeInstance", [c_void])):
        getattr(lib, name).argtypes = args
    messages = []
    cb = callbacks(messages)
    c = lib.fmi2Instantiate(b"arm", 1, fmu.guid.encode(), uri, ctypes.byref(cb), 0, 0)
    assert c, messages
    assert lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == 0
    if fmu.model in ("AfcaflController", "AfcaflArm"):
        vr = next(v.valueReference for v in read_model_description(str(fmu.path)).modelVariables
                  if v.name == "fuzzy_diagonal")
        assert lib.fmi2SetString(c, ctypes.byref(ctypes.c_uint(vr)), 1,
                                 ctypes.byref(ctypes.c_char_p(b"missing.fis"))) == 0
        assert lib.fmi2EnterInitializationMode(c) == 3
        one_line(messages)
        assert "arm\\xFF | x/resources" in messages[-1][2], messages
    else:
        assert lib.fmi2EnterInitializationMode(c) == 0, messages
        assert lib.fmi2ExitInitializationMode(c) == 0, messages
        assert lib.fmi2DoStep(c, 0.0, 1e-4, 1) == 0, messages
    lib.fmi2FreeInstance(c)
