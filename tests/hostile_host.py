"""A host that tries an extracted FMU as a careless or hostile one would, run in its own
process by tests/test_hostile_host.py (so that a crash is the child's, with the last line
saying where):

    python hostile_host.py bytes FOLDER MODEL GUID [STRIDE]   every byte of a state changed
    python hostile_host.py memory FOLDER MODEL GUID CYCLES STATES   states left to freeInstance
    python hostile_host.py bytes3 / memory3 ...   the same for an FMI 3.0 FMU (GUID: its
                                                  instantiationToken)

``bytes``: a state is taken after a few steps and serialized; each byte in turn (every
STRIDE-th, plus all of the header) is changed, once as it is (the checksum no longer holds)
and once resealed (the checksum recomputed, as a deliberate host can), and the bytes
deserialized, set and stepped. A changed state must be refused or give the outputs of the
state it was made from; a resealed one must be refused or step to any status. Before each
attempt a line "byte I MODE" is printed; at the end one "result" line of JSON counts. (One
instance throughout: each set replaces all of its state, an error state's included.)

``memory``: CYCLES times an instance is made, STATES states taken (the last through serialize
and deserialize: one more) and not freed, and the instance freed; the resident set size (kB)
is printed after a warm-up tenth of the cycles and at the end.
"""
import ctypes
import json
import math
import struct
import sys
import zlib
from pathlib import Path

import fmpy
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback

HEADER_SIZE = 56        # fmi2_layer.c's SerHeader
CHECKSUM_AT = 48        # its checksum field (4 bytes)
H = 1e-4                # every shipped FMU's default step


def resealed(data: bytes) -> bytes:
    zeroed = data[:CHECKSUM_AT] + bytes(4) + data[CHECKSUM_AT + 4:]
    return zeroed[:CHECKSUM_AT] + struct.pack("=I", zlib.crc32(zeroed)) + \
        zeroed[CHECKSUM_AT + 4:]


class Host:
    def __init__(self, folder: str, model: str, guid: str):
        self.folder, self.model, self.guid = folder, model, guid
        md = read_model_description(folder)
        self.outputs = [v.valueReference for v in md.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.messages = 0

    def _log(self, env, name, status, category, message):
        name.decode("utf-8"), message.decode("utf-8")  # as FMPy's logger: strict UTF-8
        assert b"\n" not in message and len(message) <= 2048, message
        self.messages += 1

    def started(self) -> FMU2Slave:
        fmu = FMU2Slave(guid=self.guid, unzipDirectory=self.folder,
                        modelIdentifier=self.model, instanceName="hostile")
        fmu.instantiate(callbacks=self.callbacks, loggingOn=False)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        return fmu


class Fmi3Host(Host):
    """The same tries on an FMI 3.0 FMU: its fmi3 calls behind FMU2Slave's names, so that
    changed_bytes runs as it is (the serialized state is the FMI 2.0 layer's, header and
    checksum included)."""

    def __init__(self, folder: str, model: str, token: str):
        self.folder, self.model, self.guid = folder, model, token
        md = read_model_description(folder)
        outputs = [v for v in md.modelVariables
                   if v.causality == "output" and v.type == "Float64"]
        self.outputs = [v.valueReference for v in outputs]
        self.n_outputs = sum(math.prod(d.start for d in v.dimensions) for v in outputs)
        self.log_message = fmi3LogMessageCallback(self._log3)
        self.messages = 0

    def _log3(self, env, status, category, message):
        self._log(env, b"", status, category, message)

    def started(self):
        fmu = FMU3Slave(guid=self.guid, unzipDirectory=self.folder,
                        modelIdentifier=self.model, instanceName="hostile")
        fmu.instantiate(logMessage=self.log_message)
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        n = self.n_outputs
        fmu.getReal = lambda vrs: fmu.getFloat64(vrs, n)
        fmu.getFMUstate, fmu.setFMUstate = fmu.getFMUState, fmu.setFMUState
        fmu.serializeFMUstate = fmu.serializeFMUState
        fmu.deSerializeFMUstate = fmu.deserializeFMUState
        fmu.freeFMUstate = fmu.freeFMUState
        return fmu


def same(a, b) -> bool:
    return all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


def changed_bytes(host: Host, stride: int):
    fmu = host.started()
    t = 0.0
    for _ in range(3):
        fmu.doStep(t, H)
        t += H
    data = bytes(fmu.serializeFMUstate(fmu.getFMUstate()))
    # the reference: the state as made, deserialized, set and stepped
    fmu.setFMUstate(fmu.deSerializeFMUstate(data))
    fmu.doStep(t, H)
    reference = fmu.getReal(host.outputs)
    counts = {"size": len(data), "tried": 0, "refused": 0, "unchanged": 0,
              "resealed_refused": 0, "resealed_accepted": 0}
    indices = sorted(set(range(HEADER_SIZE)) | set(range(0, len(data), stride)))
    for i in indices:
        changed = data[:i] + bytes([(data[i] + 1) & 0xFF]) + data[i + 1:]
        for mode, candidate in (("changed", changed), ("resealed", resealed(changed))):
            print(f"byte {i} {mode}", flush=True)
            try:
                state = fmu.deSerializeFMUstate(candidate)
            except FMICallException:
                counts["refused" if mode == "changed" else "resealed_refused"] += 1
                continue
            try:
                fmu.setFMUstate(state)
                fmu.doStep(t, H)
                outputs = fmu.getReal(host.outputs)
            except FMICallException:  # refused at set, or any status of a step: not a crash
                outputs = None
            finally:
                fmu.freeFMUstate(state)
            if mode == "changed":
                assert outputs is not None and same(outputs, reference), \
                    f"byte {i}: a changed state was accepted and gave other outputs"
                counts["unchanged"] += 1
            else:
                counts["resealed_accepted"] += 1
        counts["tried"] += 1
    fmu.freeInstance()
    print("result " + json.dumps(counts), flush=True)


def rss_kb() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4  # resident pages of 4 KiB


def native_calls(host: Host):
    """The binary's own state calls, by what they do, and a function making an instance
    (FMPy's slaves load and wrap the binary per instance, and their freeInstance unloads it:
    milliseconds a cycle)."""
    P, N = ctypes.c_void_p, ctypes.c_size_t
    fmi3 = isinstance(host, Fmi3Host)
    lib = ctypes.CDLL(str(Path(host.folder, "binaries", "x86_64-linux" if fmi3 else "linux64",
                               host.model + ".so")))
    names = (("get", "fmi3GetFMUState" if fmi3 else "fmi2GetFMUstate", [P, P]),
             ("size", "fmi3SerializedFMUStateSize" if fmi3 else "fmi2SerializedFMUstateSize",
              [P, P, P]),
             ("serialize", "fmi3SerializeFMUState" if fmi3 else "fmi2SerializeFMUstate",
              [P, P, P, N]),
             ("deserialize", "fmi3DeserializeFMUState" if fmi3 else "fmi2DeSerializeFMUstate",
              [P, P, N, P]),
             ("free", "fmi3FreeInstance" if fmi3 else "fmi2FreeInstance", [P]))
    calls = {}
    for what, name, args in names:
        calls[what] = getattr(lib, name)
        calls[what].argtypes = args
    if fmi3:
        new = lib.fmi3InstantiateCoSimulation
        new.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_bool,
                        ctypes.c_bool, ctypes.c_bool, ctypes.c_bool, P, N, P,
                        fmi3LogMessageCallback, P]
        folder = (str(Path(host.folder, "resources")) + "/").encode()
        args = (b"hostile", host.guid.encode(), folder, False, False, False, False, None, 0,
                None, host.log_message, None)
    else:
        new = lib.fmi2Instantiate
        uri = Path(host.folder, "resources").as_uri().encode()
        args = (b"hostile", 1, host.guid.encode(), uri, ctypes.byref(host.callbacks), 0, 0)
    new.restype = P
    return calls, lambda: new(*args)


def left_states(host: Host, cycles: int, states: int):
    calls, instantiate = native_calls(host)
    warm = max(1, cycles // 10)
    for n in range(cycles):
        c = instantiate()
        assert c, "instantiation failed"
        state = ctypes.c_void_p()
        for _ in range(states - 1):
            state = ctypes.c_void_p()
            assert calls["get"](c, ctypes.byref(state)) == 0
        size = ctypes.c_size_t()
        assert calls["size"](c, state, ctypes.byref(size)) == 0
        data = ctypes.create_string_buffer(size.value)
        assert calls["serialize"](c, state, data, size.value) == 0
        read = ctypes.c_void_p()
        assert calls["deserialize"](c, data, size.value, ctypes.byref(read)) == 0
        calls["free"](c)  # the states were never freed by this host
        if n + 1 == warm:
            print(f"warm {rss_kb()}", flush=True)
    print(f"end {rss_kb()}", flush=True)


if __name__ == "__main__":
    what, folder, model, guid = sys.argv[1:5]
    host = (Fmi3Host if what.endswith("3") else Host)(folder, model, guid)
    if what.startswith("bytes"):
        changed_bytes(host, int(sys.argv[5]) if len(sys.argv) > 5 else 1)
    else:
        left_states(host, int(sys.argv[5]), int(sys.argv[6]))
