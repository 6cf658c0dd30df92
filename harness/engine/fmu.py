"""FMU loading and instances by variable name, on top of fmpy's FMU2Slave and FMU3Slave.

``load`` reads and extracts an FMU once per process (keyed by the file's hash);
``Instance`` wraps one fmpy instance with name-based access, value references resolved once,
the FMU's log messages captured, and failures raised as ``FmuError`` with those messages;
``open_instance`` makes the one its FMU's FMI version needs.

An FMI 3.0 FMU's arrays are seen under FMI 2.0's element names (``q[2]``, the second value
of the array ``q``: an ``Element``), so that the master plans an FMI 3.0 system with the
names it plans an FMI 2.0 one with; ``Instance3`` gets and sets the named elements as the
whole arrays that hold them (FMI 3.0 has no access to one element of an array).
"""
from __future__ import annotations

import ctypes
import hashlib
import itertools
import multiprocessing.util
import os
import shutil
import tempfile
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave

try:  # the per-step FMI calls made from C (harness/_fmi_calls.c); ctypes when not built
    from . import _fmi_calls
except ImportError:
    _fmi_calls = None

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


def _address(fn) -> int:
    """The address of a ctypes function (for _fmi_calls)."""
    return ctypes.cast(fn, ctypes.c_void_p).value


@dataclass(frozen=True)
class LogMessage:
    status: int
    category: str
    text: str

    def __str__(self):
        return f"[{STATUS[self.status] if 0 <= self.status < 6 else self.status}] {self.text}"


class FmuError(RuntimeError):
    """An FMI call failed; carries the status and what the FMU logged."""

    def __init__(self, instance: str, function: str, status: int, messages: Sequence[LogMessage]):
        self.instance, self.function, self.status = instance, function, status
        self.messages = list(messages)
        label = STATUS[status] if 0 <= status < 6 else str(status)
        detail = "; ".join(m.text.strip().splitlines()[0] if m.text.strip() else ""
                           for m in self.messages if m.status >= 1)
        super().__init__(f"{instance}: {function} returned {label}"
                         + (f": {detail}" if detail else ""))


@dataclass
class LoadedFmu:
    """A model description and the folder the FMU is extracted to."""

    path: Path
    sha256: str
    unzipdir: str
    model_description: object
    variables: Dict[str, object] = field(default_factory=dict)

    @property
    def model_identifier(self) -> str:
        return self.model_description.coSimulation.modelIdentifier

    @property
    def fmi3(self) -> bool:
        return self.model_description.fmiVersion.startswith("3.")

    def variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise KeyError(f"{self.path.name} has no variable {name!r}; it has "
                           f"{', '.join(self.variables)}") from None

    def names(self, causality: str) -> List[str]:
        return [n for n, v in self.variables.items() if v.causality == causality]

    def element_names(self, variable) -> List[str]:
        """The names ``variables`` has for a model description's variable: its own in FMI
        2.0, each element's for an FMI 3.0 array."""
        return [e.name for e in elements(variable)] if self.fmi3 else [variable.name]

    def direct_dependencies(self) -> Dict[str, List[str]]:
        """Output name -> names of the inputs it depends on directly (ModelStructure; an
        FMI 3.0 array's every element on every element of the arrays it names)."""
        out = {}
        for unknown in self.model_description.outputs:
            deps = unknown.dependencies
            if deps is None:  # no attribute: may depend on every input
                inputs = self.names("input")
            else:
                inputs = [n for v in deps if v.causality == "input"
                          for n in self.element_names(v)]
            for name in self.element_names(unknown.variable):
                out[name] = inputs
        return out


#: FMI 3.0's types under the FMI 2.0 names the master and its checks know them by
FMI2_TYPE_OF = {"Float64": "Real", "Int32": "Integer", "Enumeration": "Enumeration",
                "Boolean": "Boolean", "String": "String"}


@dataclass(frozen=True)
class Element:
    """One value of an FMI 3.0 variable under its FMI 2.0 element name (``q[2]``; a scalar
    keeps its name): the variable's attributes (causality, valueReference of the whole
    array, min, max, ...) with its type by FMI 2.0's name, its own start value and
    ``index``, its place among the array's values."""

    variable: object
    name: str
    index: int = 0

    def __getattr__(self, attr):
        if attr.startswith("__") or attr == "variable":  # copy and pickle ask before init
            raise AttributeError(attr)
        return getattr(self.variable, attr)

    @property
    def type(self) -> str:
        return FMI2_TYPE_OF.get(self.variable.type, self.variable.type)

    @property
    def size(self) -> int:
        """How many values the whole array holds."""
        return int(np.prod(self.variable.shape or ()))

    @property
    def start(self):
        start = self.variable.start
        return start.split()[self.index] if self.variable.shape and start else start


def elements(variable) -> List[Element]:
    """An FMI 3.0 variable's elements in the order of its values (row-major, FMI 3.0's),
    named as FMI 2.0 names them: ``q[1]`` .. ``q[3]``, ``A[1,2]``, ``der(q[1])``."""
    shape = tuple(variable.shape or ())
    if not shape:
        return [Element(variable, variable.name)]
    name, around = variable.name, "{}"
    if name.startswith("der(") and name.endswith(")"):  # der(q) -> der(q[1]) .. der(q[3])
        name, around = name[4:-1], "der({})"
    return [Element(variable, around.format(f"{name}[{','.join(str(i + 1) for i in at)}]"), k)
            for k, at in enumerate(np.ndindex(*shape))]


_LOADED: Dict[str, LoadedFmu] = {}
_TMP_ROOT: Optional[Path] = None


def _hash(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _tmp_root() -> Path:
    global _TMP_ROOT
    if _TMP_ROOT is None:
        _TMP_ROOT = Path(tempfile.mkdtemp(prefix="afcafl_fmus_"))
        # removed at this process's exit, a forked worker's included (multiprocessing runs
        # these where it skips atexit; a forked copy of the finalizer ignores other processes)
        multiprocessing.util.Finalize(None, shutil.rmtree, args=(_TMP_ROOT, True),
                                      exitpriority=0)
    return _TMP_ROOT


def _forget_tmp_root():
    """A forked process extracts into a folder of its own: two children writing one FMU's
    library into the parent's folder would overwrite the copy the other has mapped. What the
    parent extracted (in _LOADED) stays readable there."""
    global _TMP_ROOT
    _TMP_ROOT = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_tmp_root)


def load(path) -> LoadedFmu:
    """Read and extract an FMU, once per process for the same file content."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no FMU at {path} (build them with `make fmus`)")
    digest = _hash(path)
    if digest not in _LOADED:
        md = read_model_description(str(path), validate=True)
        if md.coSimulation is None:
            raise ValueError(f"{path} is not a Co-Simulation FMU")
        unzipdir = extract(str(path), unzipdir=str(_tmp_root() / digest[:16]))
        loaded = LoadedFmu(path, digest, unzipdir, md)
        loaded.variables = ({e.name: e for v in md.modelVariables for e in elements(v)}
                            if loaded.fmi3 else {v.name: v for v in md.modelVariables})
        _LOADED[digest] = loaded
    return _LOADED[digest]


_ENV_IDS = itertools.count(1)
_INSTANCES: Dict[int, "weakref.ref"] = {}


def _dispatch(env, instance_name, status, category, message):
    ref = _INSTANCES.get(env or 0)
    inst = ref() if ref else None
    if inst is not None:
        inst._log(env, instance_name, status, category, message)


_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)


class Instance:
    """One FMU instance with name-based access and captured log messages.

    Every failing call raises FmuError with the messages the FMU logged during it.
    """

    def __init__(self, fmu: LoadedFmu | str | Path, name: str = "instance",
                 logging_on: bool = False, echo=None):
        self.fmu = fmu if isinstance(fmu, LoadedFmu) else load(fmu)
        if self.fmu.fmi3:
            raise ValueError(f"{self.fmu.path} is an FMI 3.0 FMU: open it with open_instance "
                             "(an Instance3)")
        self.name = name
        self.messages: List[LogMessage] = []
        self._echo = echo
        md = self.fmu.model_description
        self._slave = FMU2Slave(guid=md.guid, unzipDirectory=self.fmu.unzipdir,
                                modelIdentifier=self.fmu.model_identifier, instanceName=name)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _DISPATCH
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # fmpy's native proxy formats printf-style messages but keeps one Python logger for
        # the whole process: all instances share one dispatcher, routed by the environment
        self._env_id = next(_ENV_IDS)
        self._callbacks.componentEnvironment = self._env_id
        _INSTANCES[self._env_id] = weakref.ref(self)
        try:
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(ctypes.byref(self._callbacks))
        except Exception:  # pragma: no cover - the proxy is optional
            pass
        self._vr_cache: Dict[Tuple[str, ...], Tuple[str, list]] = {}
        self._native = None
        self._alive = False
        self._call("instantiate", lambda: self._slave.instantiate(callbacks=self._callbacks,
                                                                  loggingOn=logging_on))
        self._alive = True

    # --- logging and errors ------------------------------------------------------------------

    def _log(self, env, instance_name, status, category, message):
        msg = LogMessage(int(status), (category or b"").decode("utf-8", "replace"),
                         (message or b"").decode("utf-8", "replace"))
        self.messages.append(msg)
        if self._echo:
            self._echo(f"{self.name}: {msg}")

    def _call(self, function: str, thunk):
        mark = len(self.messages)
        try:
            return thunk()
        except FMICallException as e:
            raise FmuError(self.name, function, e.status, self.messages[mark:]) from None
        except Exception as e:
            if function == "instantiate":
                raise FmuError(self.name, function, 3, self.messages[mark:]) from e
            raise

    def _fail(self, function: str, status: int):
        """Raise FmuError for a raw call that failed (messages since the last failure)."""
        mark = getattr(self, "_mark", 0)
        self._mark = len(self.messages)
        raise FmuError(self.name, function, status, self.messages[mark:])

    def port(self, names: Sequence[str], write: bool = False) -> "RealPort":
        """Fast access to these Real variables (``write``: the port will set them)."""
        return RealPort(self, names)

    def errors(self) -> List[LogMessage]:
        return [m for m in self.messages if m.status >= 3]

    # --- lifecycle ---------------------------------------------------------------------------

    def setup(self, start_time: float = 0.0, stop_time: Optional[float] = None,
              tolerance: Optional[float] = None):
        self._call("fmi2SetupExperiment", lambda: self._slave.setupExperiment(
            tolerance=tolerance, startTime=start_time, stopTime=stop_time))

    def enter_initialization(self):
        self._call("fmi2EnterInitializationMode", self._slave.enterInitializationMode)

    def exit_initialization(self):
        self._call("fmi2ExitInitializationMode", self._slave.exitInitializationMode)

    def initialize(self, parameters: Optional[dict] = None, start_time: float = 0.0,
                   stop_time: Optional[float] = None):
        """setup, parameters, enter and exit initialization mode."""
        self.setup(start_time, stop_time)
        if parameters:
            self.set(parameters)
        self.enter_initialization()
        self.exit_initialization()

    def do_step(self, t: float, h: float):
        return self._call("fmi2DoStep", lambda: self._slave.doStep(t, h))

    def native(self, release_gil: bool = False):
        """The FMU's shared library for the fast paths (ports, stepper), on fmpy's handle (no
        second dlopen). Its functions get no argtypes: callers pass ready ctypes objects,
        so ctypes converts nothing (a third of the cost of fmpy's typed functions). A call
        keeps the GIL (this layer's FMUs take it at once anyway) unless ``release_gil``,
        for calls that may run long in native code."""
        if self._native is None:
            dll = self._slave.dll
            self._native = (ctypes.PyDLL(dll._name, handle=dll._handle),
                            ctypes.CDLL(dll._name, handle=dll._handle))
        return self._native[1 if release_gil else 0]

    def stepper(self):
        """A fast ``step(t, h)``: one raw fmi2DoStep call (FmuError on failure). The GIL is
        released during the step (another thread may run while a native model computes)."""
        raw = self.native(release_gil=True).fmi2DoStep
        raw.restype = ctypes.c_int
        if _fmi_calls is not None:
            do_step, fn, address = _fmi_calls.do_step, _address(raw), self._slave.component

            def step(t: float, h: float):
                status = do_step(fn, address, t, h)
                if status > 1:
                    self._fail("fmi2DoStep", status)
            return step
        component, double, true = ctypes.c_void_p(self._slave.component), ctypes.c_double, 1

        def step(t: float, h: float):
            status = raw(component, double(t), double(h), true)
            if status > 1:
                self._fail("fmi2DoStep", status)
        return step

    def c_functions(self) -> tuple:
        """The instance for cloop.c: its fmi2Component and its fmi2DoStep, fmi2GetReal and
        fmi2SetReal (the addresses of the functions of the binary fmpy loaded)."""
        lib = self.native()
        return (self._slave.component, _address(lib.fmi2DoStep), _address(lib.fmi2GetReal),
                _address(lib.fmi2SetReal))

    def c_port(self, names: Sequence[str]) -> tuple:
        """The named Real variables as cloop.c's port takes them: their value references."""
        kind, vrs = self.resolve(names)
        if kind != "Real":
            raise TypeError(f"{list(names)} are {kind}, not Real")
        return (vrs,)

    def terminate(self):
        self._call("fmi2Terminate", self._slave.terminate)

    def reset(self):
        self._call("fmi2Reset", self._slave.reset)

    def free(self):
        if self._alive:
            self._alive = False
            self._slave.freeInstance()
        _INSTANCES.pop(self._env_id, None)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()

    # --- values ------------------------------------------------------------------------------

    def resolve(self, names: Sequence[str]) -> Tuple[str, list]:
        """(type, value references) of names that all have one type; cached."""
        key = tuple(names)
        if key not in self._vr_cache:
            variables = [self.fmu.variable(n) for n in names]
            types = {v.type for v in variables}
            if len(types) != 1:
                raise TypeError(f"{names} mix types {types}")
            self._vr_cache[key] = (types.pop(), [v.valueReference for v in variables])
        return self._vr_cache[key]

    def get(self, names: Sequence[str]) -> list:
        names = [names] if isinstance(names, str) else list(names)
        kind, vrs = self.resolve(names)
        getter = {"Real": self._slave.getReal, "Integer": self._slave.getInteger,
                  "Enumeration": self._slave.getInteger, "Boolean": self._slave.getBoolean,
                  "String": self._slave.getString}[kind]
        return self._call(f"fmi2Get{kind}", lambda: getter(vrs))

    def get_real(self, names: Sequence[str]) -> np.ndarray:
        kind, vrs = self.resolve(names)
        return np.asarray(self._call("fmi2GetReal", lambda: self._slave.getReal(vrs)))

    def set(self, values: dict):
        by_kind: Dict[str, Tuple[list, list]] = {}
        for name, value in values.items():
            v = self.fmu.variable(name)
            if v.type in ("Integer", "Enumeration") and isinstance(value, str):
                raise TypeError(f"{name} is an {v.type}: give its number ({v.description})")
            vrs, vals = by_kind.setdefault(v.type, ([], []))
            vrs.append(v.valueReference)
            vals.append(value)
        for kind, (vrs, vals) in by_kind.items():
            setter = {"Real": self._slave.setReal, "Integer": self._slave.setInteger,
                      "Enumeration": self._slave.setInteger, "Boolean": self._slave.setBoolean,
                      "String": self._slave.setString}[kind]
            self._call(f"fmi2Set{kind}", lambda: setter(vrs, vals))

    def set_real(self, names: Sequence[str], values: Iterable[float]):
        _, vrs = self.resolve(names)
        self._call("fmi2SetReal", lambda: self._slave.setReal(vrs, list(values)))

    # --- FMU state ---------------------------------------------------------------------------

    def get_state(self):
        return self._call("fmi2GetFMUstate", self._slave.getFMUstate)

    def set_state(self, state):
        self._call("fmi2SetFMUstate", lambda: self._slave.setFMUstate(state))

    def free_state(self, state):
        self._call("fmi2FreeFMUstate", lambda: self._slave.freeFMUstate(state))

    def serialize_state(self, state) -> bytes:
        return bytes(self._call("fmi2SerializeFMUstate",
                                lambda: self._slave.serializeFMUstate(state)))

    def deserialize_state(self, data: bytes):
        return self._call("fmi2DeSerializeFMUstate",
                          lambda: self._slave.deSerializeFMUstate(bytes(data)))


class Instance3(Instance):
    """An FMI 3.0 Co-Simulation instance (fmpy's FMU3Slave) with Instance's interface and
    its names: an element name reads or writes its value inside the whole array. Where
    FMI 3.0 differs from FMI 2.0: no fmi2SetupExperiment (the start and stop time go with
    fmi3EnterInitializationMode), fmi3DoStep's extra results (these FMUs neither stop
    early nor have events: a failed step is its status), one log callback per instance
    (FMI 3.0 messages come formatted). A port's arrays are written whole (``write``)."""

    def __init__(self, fmu: LoadedFmu | str | Path, name: str = "instance",
                 logging_on: bool = False, echo=None):
        self.fmu = fmu if isinstance(fmu, LoadedFmu) else load(fmu)
        if not self.fmu.fmi3:
            raise ValueError(f"{self.fmu.path} is an FMI {self.fmu.model_description.fmiVersion}"
                             " FMU, not an FMI 3.0 one")
        self.name = name
        self.messages: List[LogMessage] = []
        self._echo = echo
        md = self.fmu.model_description
        self._slave = FMU3Slave(guid=md.guid, unzipDirectory=self.fmu.unzipdir,
                                modelIdentifier=self.fmu.model_identifier, instanceName=name)
        me = weakref.ref(self)

        def log_message(env, status, category, message):
            inst = me()
            if inst is not None:
                inst._log(env, None, status, category, message)

        self._vr_cache = {}
        self._native = None
        self._alive = False
        self._experiment: Tuple[float, Optional[float], Optional[float]] = (0.0, None, None)
        self._given: Dict[str, float] = {}  # the elements set since instantiate or reset
        self._call("instantiate", lambda: self._slave.instantiate(
            loggingOn=logging_on, logMessage=log_message))
        self._env_id = None
        self._alive = True

    # --- lifecycle ---------------------------------------------------------------------------

    def setup(self, start_time: float = 0.0, stop_time: Optional[float] = None,
              tolerance: Optional[float] = None):
        self._experiment = (start_time, stop_time, tolerance)

    def enter_initialization(self):
        start, stop, tolerance = self._experiment
        self._call("fmi3EnterInitializationMode", lambda: self._slave.enterInitializationMode(
            tolerance=tolerance, startTime=start, stopTime=stop))

    def exit_initialization(self):
        self._call("fmi3ExitInitializationMode", self._slave.exitInitializationMode)

    def do_step(self, t: float, h: float):
        return self._call("fmi3DoStep", lambda: self._slave.doStep(t, h))

    def stepper(self):
        """``step(t, h)``: fmi3DoStep through FMU3Slave (FmuError on failure)."""
        return self.do_step

    def terminate(self):
        self._call("fmi3Terminate", self._slave.terminate)

    def reset(self):
        self._call("fmi3Reset", self._slave.reset)
        self._given.clear()

    def free(self):
        if self._alive:
            self._alive = False
            self._slave.freeInstance()

    def c_functions(self) -> tuple:
        """The instance for cloop.c: its fmi3Instance and its fmi3DoStep, fmi3GetFloat64 and
        fmi3SetFloat64, and 3 (the FMI version whose signatures they have)."""
        lib = self.native()
        return (self._slave.component, _address(lib.fmi3DoStep), _address(lib.fmi3GetFloat64),
                _address(lib.fmi3SetFloat64), 3)

    def c_port(self, names: Sequence[str]) -> tuple:
        """cloop.c's port of the named Float64 elements: the arrays' value references, each
        element's place among their values, how many values they hold."""
        kind, _ = self.resolve(names)
        if kind != "Real":
            raise TypeError(f"{list(names)} are {kind}, not Float64")
        return self.layout(names)

    # --- values ------------------------------------------------------------------------------

    def layout(self, names: Sequence[str]) -> Tuple[List[int], List[int], int]:
        """(the value references of the arrays holding the named elements, in the order of
        first use; each name's place among the arrays' values as FMI 3.0 lays them out one
        after the other; how many values that is)."""
        es = [self.fmu.variable(n) for n in names]
        offsets: Dict[int, int] = {}
        size = 0
        for e in es:
            if e.valueReference not in offsets:
                offsets[e.valueReference] = size
                size += e.size
        return list(offsets), [offsets[e.valueReference] + e.index for e in es], size

    def whole(self, names: Sequence[str]) -> None:
        """ValueError unless the names hold every element of their arrays, once each."""
        _, at, size = self.layout(names)
        if sorted(at) != list(range(size)):
            missing = sorted({e.name for n in names
                              for e in elements(self.fmu.variable(n).variable)} - set(names))
            raise ValueError(f"{self.name}: FMI 3.0 writes an array whole, and "
                             f"{', '.join(missing) or 'an element named twice'} "
                             f"{'is' if len(missing) == 1 else 'are'} not among "
                             f"{', '.join(names)}")

    #: the fmi3Get* / fmi3Set* of each FMI 3.0 type (an enumeration's are Int64's)
    _FUNCTIONS = {"Float64": "Float64", "Int32": "Int32", "Enumeration": "Int64",
                  "Boolean": "Boolean", "String": "String"}

    def _function(self, names: Sequence[str]) -> str:
        self.resolve(names)  # one type, or TypeError
        return self._FUNCTIONS[self.fmu.variable(names[0]).variable.type]

    def get(self, names: Sequence[str]) -> list:
        names = [names] if isinstance(names, str) else list(names)
        vrs, at, size = self.layout(names)
        fn = self._function(names)
        got = self._call(f"fmi3Get{fn}", lambda: getattr(self._slave, f"get{fn}")(vrs, size))
        return [got[i] for i in at]

    def get_real(self, names: Sequence[str]) -> np.ndarray:
        return np.asarray(self.get(names), dtype=float)

    def set(self, values: dict):
        """Set the named elements; an array named in part keeps its other elements' values
        (the ones given since instantiate or reset, else its start values)."""
        by_kind: Dict[str, List[str]] = {}
        for name, value in values.items():
            v = self.fmu.variable(name)
            if v.type in ("Integer", "Enumeration") and isinstance(value, str):
                raise TypeError(f"{name} is an {v.type}: give its number ({v.description})")
            by_kind.setdefault(v.type, []).append(name)
        for names in by_kind.values():
            full = list(dict.fromkeys(e.name for n in names
                                      for e in elements(self.fmu.variable(n).variable)))
            given = {**self._given, **{n: values[n] for n in names}}
            vals = [given[n] if n in given else self._start_value(n) for n in full]
            vrs, at, size = self.layout(full)
            ordered = [None] * size
            for i, value in zip(at, vals):
                ordered[i] = value
            fn = self._function(full)
            self._call(f"fmi3Set{fn}",
                       lambda: getattr(self._slave, f"set{fn}")(vrs, ordered))
            self._given.update({n: values[n] for n in names})

    def _start_value(self, name: str):
        e = self.fmu.variable(name)
        if e.start is None:
            raise ValueError(f"{self.name}: {name} has no start value to keep when the "
                             "other elements of its array are set")
        kind = self._FUNCTIONS[e.variable.type]
        return {"Float64": float, "Int32": int, "Int64": int,
                "Boolean": lambda s: s in ("true", "1"), "String": str}[kind](e.start)

    def set_real(self, names: Sequence[str], values: Iterable[float]):
        self.set(dict(zip(names, values)))

    def port(self, names: Sequence[str], write: bool = False) -> "Float64Port":
        return Float64Port(self, names, write)

    # --- FMU state ---------------------------------------------------------------------------

    def get_state(self):
        return self._call("fmi3GetFMUState", self._slave.getFMUState)

    def set_state(self, state):
        self._call("fmi3SetFMUState", lambda: self._slave.setFMUState(state))

    def free_state(self, state):
        self._call("fmi3FreeFMUState", lambda: self._slave.freeFMUState(state))

    def serialize_state(self, state) -> bytes:
        return bytes(self._call("fmi3SerializeFMUState",
                                lambda: self._slave.serializeFMUState(state)))

    def deserialize_state(self, data: bytes):
        return self._call("fmi3DeserializeFMUState",
                          lambda: self._slave.deserializeFMUState(bytes(data)))


def open_instance(fmu: LoadedFmu | str | Path, name: str = "instance",
                  logging_on: bool = False, echo=None) -> Instance:
    """An Instance of the FMU, FMI 2.0 or 3.0 as its model description says."""
    loaded = fmu if isinstance(fmu, LoadedFmu) else load(fmu)
    return (Instance3 if loaded.fmi3 else Instance)(loaded, name, logging_on, echo)


class InstancePool:
    """Instances kept for reuse across runs in one process (keyed by FMU hash and instance
    name): a run takes one, fmi2Reset makes it as good as new, and it goes back afterwards.
    Instantiating (importing the model, building the fuzzy evaluator) costs far more."""

    def __init__(self):
        self._free: Dict[Tuple[str, str], List[Instance]] = {}

    def acquire(self, fmu, name: str, logging_on: bool = False, echo=None) -> "Instance":
        loaded = fmu if isinstance(fmu, LoadedFmu) else load(fmu)
        free = self._free.get((loaded.sha256, name), [])
        while free:
            inst = free.pop()
            try:
                inst.reset()
            except FmuError:
                inst.free()
                continue
            inst.messages.clear()
            inst._echo = echo
            return inst
        return open_instance(loaded, name, logging_on=logging_on, echo=echo)

    def release(self, inst: "Instance"):
        if inst._alive:
            self._free.setdefault((inst.fmu.sha256, inst.name), []).append(inst)

    def clear(self):
        for insts in self._free.values():
            for inst in insts:
                inst.free()
        self._free.clear()


class RealPort:
    """Fast access to a fixed list of Real variables of one instance: value references and
    buffers are built once, each get/set is one raw FMI call (made from C by _fmi_calls
    when it is built, else through ctypes). ``values`` is a numpy view of the buffer (copy
    it to keep it)."""

    def __init__(self, instance: "Instance", names: Sequence[str]):
        kind, vrs = instance.resolve(list(names))
        if kind != "Real":
            raise TypeError(f"{names} are {kind}, not Real")
        self.instance, self.names, self.n = instance, list(names), len(vrs)
        self._vr = (ctypes.c_uint * self.n)(*vrs)
        self._buf = (ctypes.c_double * self.n)()
        self.values = np.ctypeslib.as_array(self._buf) if self.n else np.zeros(0)
        lib = instance.native()
        self._get, self._set = lib.fmi2GetReal, lib.fmi2SetReal
        self._get.restype = self._set.restype = ctypes.c_int
        self._component = ctypes.c_void_p(instance._slave.component)
        self._n = ctypes.c_size_t(self.n)
        if _fmi_calls is not None:  # the same calls from C, as closures over plain integers
            self._c = (instance._slave.component, ctypes.addressof(self._vr), self.n,
                       ctypes.addressof(self._buf), _address(self._get), _address(self._set))
            self.get, self.set, self.get_list = self._c_calls()

    def _c_calls(self):
        # The closures hold the port (``port``, in their failure branches): the buffers
        # whose addresses they pass live as long as the closures do.
        port, real, values = self, _fmi_calls.real, self.values
        component, vr, n, address, get_fn, set_fn = self._c

        def get() -> np.ndarray:
            status = real(get_fn, component, vr, n, address)
            if status > 1:
                port.instance._fail("fmi2GetReal", status)
            return values

        def set_(new=None):
            status = (real(set_fn, component, vr, n, address) if new is None
                      else real(set_fn, component, vr, n, address, new))
            if status > 1:
                port.instance._fail("fmi2SetReal", status)

        def get_list() -> list:
            status = real(get_fn, component, vr, n, address)
            if status > 1:
                port.instance._fail("fmi2GetReal", status)
            return values.tolist()
        return get, set_, get_list

    def get_list(self) -> list:
        """The values as a list of floats (what the master's loops work on)."""
        return self.get().tolist()

    def transferer(self, source: "RealPort"):
        """A function that gets ``source``'s values and sets them here, straight from its
        buffer (the same count, in order): one connection group, two FMI calls, no copies;
        one call from C when _fmi_calls is built. (It ignores an argument if given one: the
        master's coupling passes call each of their steps with the clock.)"""
        if source.n != self.n:
            raise ValueError(f"transfer of {source.n} values to {self.n}: {source.names} -> "
                             f"{self.names}")
        if not isinstance(source, RealPort):  # an FMI 3.0 instance's (Float64Port)
            return lambda _clock=None: self.set(source.get_list())
        if not (hasattr(source, "_c") and hasattr(self, "_c")):
            return lambda _clock=None: self._ctypes_transfer(source)
        transfer, target = _fmi_calls.transfer, self  # both ports held (see _c_calls)
        s_component, s_vr, _, s_address, get_fn, _ = source._c
        component, vr, n, _, _, set_fn = self._c

        def transfer_values(_clock=None):
            code = transfer(get_fn, s_component, s_vr, set_fn, component, vr, n, s_address)
            if code:
                if code < 32:
                    source.instance._fail("fmi2GetReal", code - 16)
                target.instance._fail("fmi2SetReal", code - 32)
        return transfer_values

    def get(self) -> np.ndarray:
        status = self._get(self._component, self._vr, self._n, self._buf)
        if status > 1:
            self.instance._fail("fmi2GetReal", status)
        return self.values

    def set(self, values=None):
        if values is not None:
            self._buf[:] = values
        status = self._set(self._component, self._vr, self._n, self._buf)
        if status > 1:
            self.instance._fail("fmi2SetReal", status)

    def transfer_from(self, source: "RealPort"):
        """Get ``source``'s values and set them here (see ``transferer``, for loops)."""
        self.transferer(source)()

    def _ctypes_transfer(self, source: "RealPort"):
        status = source._get(source._component, source._vr, source._n, source._buf)
        if status > 1:
            source.instance._fail("fmi2GetReal", status)
        status = self._set(self._component, self._vr, self._n, source._buf)
        if status > 1:
            self.instance._fail("fmi2SetReal", status)


class Float64Port:
    """RealPort's interface over an FMI 3.0 instance (Instance3): the named elements in one
    fmi3GetFloat64 / fmi3SetFloat64 call through FMU3Slave on the whole arrays that hold
    them, gathered from and scattered into their places (the Python loop's reference; the C
    loop makes the same calls). A port that writes (``write``) names whole arrays."""

    def __init__(self, instance: Instance3, names: Sequence[str], write: bool = False):
        kind, _ = instance.resolve(list(names))
        if kind != "Real":
            raise TypeError(f"{names} are {kind}, not Float64")
        if write:
            instance.whole(names)
        self.instance, self.names, self.n = instance, list(names), len(names)
        self._vrs, self._at, self._size = instance.layout(names)
        self.values = np.zeros(self.n)
        slave, call = instance._slave, instance._call
        vrs, at, size = self._vrs, self._at, self._size

        def get_list() -> list:
            got = call("fmi3GetFloat64", lambda: slave.getFloat64(vrs, size))
            return [got[i] for i in at]

        def set_(values=None):
            values = self.values if values is None else values
            ordered = [0.0] * size
            for i, value in zip(at, values):
                ordered[i] = float(value)
            call("fmi3SetFloat64", lambda: slave.setFloat64(vrs, ordered))

        self.get_list, self.set = get_list, set_

    def get(self) -> np.ndarray:
        self.values[:] = self.get_list()
        return self.values

    def transferer(self, source):
        """A function that gets ``source``'s values and sets them here (see RealPort's)."""
        if source.n != self.n:
            raise ValueError(f"transfer of {source.n} values to {self.n}: {source.names} -> "
                             f"{self.names}")
        get, set_ = source.get_list, self.set
        return lambda _clock=None: set_(get())

    def transfer_from(self, source) -> None:
        self.transferer(source)()
