"""The FMI 2.0 FMUs' bad-input and hostile-host tests, on the FMI 3.0 FMUs (fmus/build/fmi3/):
the declared range of every Float64, Int32 and Enumeration parameter and input (each element
of an array), a hostile estimator file, every byte of a serialized state changed, states left
to fmi3FreeInstance, bytes that are not UTF-8 in what reaches the messages, unknown log
categories. The FMI 2.0 versions are test_fmi_rules.py, test_hostile_host.py and
test_fmi2_layer.py; the FMI 3.0 rules of their own are test_fmi3_rules.py (whose host this
file uses)."""
from __future__ import annotations

import ctypes
import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from fmpy.fmi3 import fmi3LogMessageCallback
from test_fmi3_rules import MODELS, Host, unzipped  # noqa: F401 (unzipped: a fixture)
from test_fmi_rules import check_hostile_report, hostile_files  # noqa: F401 (a fixture)

from fmus.fmi3_build import FMI3_DIR

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _size(v) -> int:
    return math.prod(d.start for d in v.dimensions)


def _starts(v, cast=float):
    return [cast(x) for x in v.start.split()]


def _settable(md, types):
    return [v for v in md.modelVariables
            if v.type in types and v.causality in ("parameter", "input")]


def _element(v, i: int) -> str:
    return f"{v.name}[{i + 1}]" if v.dimensions else v.name


@pytest.fixture(params=MODELS)
def host(request, unzipped):  # noqa: F811
    h = Host(unzipped, request.param)
    yield h
    h.fmu.freeInstance()


def test_nan_and_infinities_are_refused_for_every_float64_parameter_and_input(host):
    variables = _settable(host.md, ("Float64",))
    assert variables
    for v in variables:
        starts = _starts(v)
        for i in range(_size(v)):
            for x in (math.nan, math.inf, -math.inf):
                values = starts[:i] + [x] + starts[i + 1:]
                said = host.refused(host.fmu.setFloat64, [v.valueReference], values)
                assert said == f"fmi3SetFloat64: {_element(v, i)} = {x!r} is not finite"
    # none was stored, not even the finite elements of a refused array
    host.start()
    for v in variables:
        assert host.fmu.getFloat64([v.valueReference], _size(v)) == _starts(v), v.name


def _bounds(v):
    """(min, max) as declared: on the variable, or its enumeration's first and last item."""
    if v.type == "Enumeration":
        values = [int(item.value) for item in v.declaredType.items]
        return min(values), max(values)
    cast = float if v.type == "Float64" else int
    return (None if v.min is None else cast(v.min)), (None if v.max is None else cast(v.max))


def test_the_declared_min_and_max_are_what_a_set_enforces(host):
    setters = {"Float64": host.fmu.setFloat64, "Int32": host.fmu.setInt32,
               "Enumeration": host.fmu.setInt64}
    bounded = 0
    for v in _settable(host.md, tuple(setters)):
        real = v.type == "Float64"
        starts = _starts(v, float if real else int)
        set_ = setters[v.type]
        text = repr if real else str
        lo, hi = _bounds(v)
        for bound, word, past in ((lo, "below its minimum", -math.inf),
                                  (hi, "above its maximum", math.inf)):
            if bound is None:
                continue
            outside = math.nextafter(bound, past) if real else bound + (1 if past > 0 else -1)
            i = len(starts) - 1  # the last element: the ones before it were fine
            said = host.refused(set_, [v.valueReference], starts[:i] + [outside])
            assert said == (f"fmi3Set{'Int64' if v.type == 'Enumeration' else v.type}: "
                            f"{_element(v, i)} = {text(outside)} is {word} {text(bound)}")
            set_([v.valueReference], [bound] * len(starts))  # the bound is in the range
            bounded += 1
        set_([v.valueReference], starts)
    assert bounded > 0  # every FMU declares some bound (a length, a mass, a choice)


# --- files named by a parameter ----------------------------------------------------------

PROBE = textwrap.dedent("""
    import json, resource, sys, time
    from fmpy import read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave
    folder, model, paths = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
    md = read_model_description(folder)
    vr = next(v.valueReference for v in md.modelVariables if v.name == "fuzzy_diagonal")
    errors = []
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=model,
                    instanceName="files")
    fmu.instantiate(logMessage=lambda e, s, c, m: errors.append(m.decode()) if s >= 3 else 0)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    # a reader without bound would run out of this, not out of the machine
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    vm = int(open("/proc/self/statm").read().split()[0]) * resource.getpagesize()
    resource.setrlimit(resource.RLIMIT_AS, (vm + (1 << 30), hard))
    out = []
    for path in paths:
        fmu.setString([vr], [path])
        del errors[:]
        t0 = time.perf_counter()
        try:
            fmu.enterInitializationMode(startTime=0.0)
        except FMICallException:
            pass
        out.append({"path": path, "s": time.perf_counter() - t0, "errors": list(errors)})
        fmu.reset()
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base
    print(json.dumps({"attempts": out, "grown_kib": grown}))
""")


@pytest.mark.slow
@pytest.mark.parametrize("model", ["AfcaflController", "AfcaflArm"])
def test_a_hostile_estimator_file_is_refused_at_once_with_bounded_memory(
        model, unzipped, hostile_files):  # noqa: F811
    _, folder = unzipped[model]
    paths = list(hostile_files)
    try:  # in a subprocess: a hang (a FIFO read blocks) is a failure, not a stuck suite
        p = subprocess.run([sys.executable, "-c", PROBE, folder, model, json.dumps(paths)],
                           cwd=ROOT, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{model}: reading {paths} did not end within 60 s")
    check_hostile_report(p, hostile_files)


# --- a hostile host: states ----------------------------------------------------------------

def _child(unzipped, model, *args):  # noqa: F811
    md, folder = unzipped[model]
    return subprocess.run([sys.executable, str(HERE / "hostile_host.py"), args[0], str(folder),
                           model, md.guid, *map(str, args[1:])],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_every_byte_of_a_state_changed_is_refused_and_never_a_crash(model, unzipped):  # noqa: F811
    p = _child(unzipped, model, "bytes3", 1)
    lines = p.stdout.splitlines()
    if p.returncode != 0:
        last = next((line for line in reversed(lines) if line.startswith("byte ")), "")
        pytest.fail(f"{model}: the host ended with {p.returncode} at {last!r}: "
                    f"{p.stderr[-2000:]}")
    counts = json.loads(lines[-1].removeprefix("result "))
    token = unzipped[model][0].guid
    assert counts["tried"] == counts["size"] > 56
    assert counts["refused"] == counts["size"] and counts["unchanged"] == 0
    assert counts["resealed_refused"] >= 56 - 12 + len(model) + len(token)
    assert counts["resealed_refused"] + counts["resealed_accepted"] == counts["size"]


@pytest.mark.slow
@pytest.mark.parametrize("model", ["ThreeLinkArm", "AfcaflArm"])
def test_states_left_to_free_instance_are_freed(model, unzipped):  # noqa: F811
    cycles, states = 2000, 11
    p = _child(unzipped, model, "memory3", cycles, states - 1)
    assert p.returncode == 0, p.stderr[-2000:]
    rss = dict(line.split() for line in p.stdout.splitlines())
    growth = int(rss["end"]) - int(rss["warm"])
    h = Host(unzipped, model)
    size = len(h.fmu.serializeFMUState(h.fmu.getFMUState()))
    h.fmu.freeInstance()
    leak = states * (cycles - cycles // 10) * size / 1024  # kB, had each state been kept
    assert growth < leak / 4, f"{growth} kB more over the cycles (a leak would be {leak:.0f})"


# --- a hostile host: text ----------------------------------------------------------------

def _raw_instantiate(unzipped, model, name: bytes, token: bytes, resources: bytes):  # noqa: F811
    """fmi3InstantiateCoSimulation with raw bytes; the instance (or None) and the messages,
    read as FMPy's logger reads them (strict UTF-8)."""
    _, folder = unzipped[model]
    lib = ctypes.CDLL(str(Path(folder) / "binaries" / "x86_64-linux" / f"{model}.so"))
    P = ctypes.c_void_p
    lib.fmi3InstantiateCoSimulation.restype = P
    lib.fmi3InstantiateCoSimulation.argtypes = [
        ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_bool, ctypes.c_bool,
        ctypes.c_bool, ctypes.c_bool, P, ctypes.c_size_t, P, fmi3LogMessageCallback, P]
    lib.fmi3FreeInstance.argtypes = [P]
    messages = []
    log = fmi3LogMessageCallback(lambda e, s, c, m: messages.append(m.decode("utf-8")))
    c = lib.fmi3InstantiateCoSimulation(name, token, resources, False, False, False, False,
                                        None, 0, None, log, None)
    if c:
        lib.fmi3FreeInstance(c)
    return c, messages


def _one_line(messages):
    assert messages and all("\n" not in m and "\r" not in m and len(m.encode()) <= 2048
                            for m in messages), messages


@pytest.mark.parametrize("model", MODELS)
def test_bytes_that_are_not_utf8_reach_the_host_as_escapes(model, unzipped):  # noqa: F811
    md, folder = unzipped[model]
    c, messages = _raw_instantiate(unzipped, model, b"arm\xff", b"{\xfe}\nx",
                                   (str(folder) + "/resources/").encode())
    assert c is None
    _one_line(messages)
    assert "{\\xFE} | x" in messages[0], messages
    # a resource path of raw bytes: the FMU instantiates (nothing is read from it yet)
    c, messages = _raw_instantiate(unzipped, model, b"arm", md.guid.encode(), b"/r\xe9\nx/")
    assert c and not messages


@pytest.mark.parametrize("model", ["AfcaflController", "AfcaflArm"])
def test_an_estimator_path_of_raw_bytes_is_one_line(model, unzipped):  # noqa: F811
    h = Host(unzipped, model)
    vr = h.vr["fuzzy_diagonal"]
    h.fmu.fmi3SetString(h.fmu.component, (ctypes.c_uint * 1)(vr), 1,
                        (ctypes.c_char_p * 1)(b"/nonexistent/\xff\n.fis"), 1)
    said = h.refused(h.fmu.enterInitializationMode, None, 0.0)
    _one_line([said])
    assert "/nonexistent/\\xFF | .fis" in said, said
    h.fmu.freeInstance()


def test_an_unknown_log_category_is_refused_naming_the_known_ones(unzipped):  # noqa: F811
    h = Host(unzipped, "ThreeLinkArm", loggingOn=True)
    known = [c.name for c in h.md.logCategories]
    said = h.refused(h.fmu.setDebugLogging, True, ["logNothingLikeThis"])
    assert said.startswith("fmi3SetDebugLogging: ") and "logNothingLikeThis" in said, said
    assert all(k in said for k in known), said
    h.fmu.setDebugLogging(True, known[:1])  # a known one is taken
    h.fmu.freeInstance()


def test_every_fmi3_fmu_is_tried():
    assert sorted(p.stem for p in FMI3_DIR.glob("*.fmu")) == sorted(MODELS)



# --- a model's checks at initialization ----------------------------------------------------

SHIPPED_DATA = ROOT / "controller" / "data"
#: parameters in their declared ranges that the model refuses at initialization
AT_INITIALIZATION = [
    ("ThreeLinkArm", {"solver": 2}), ("ThreeLinkArm", {"solver": 3}),
    ("AfcaflController", {"mode": 2, "fuzzy_diagonal": str(SHIPPED_DATA / "in_full.fis")}),
    ("AfcaflController", {"mode": 3, "fuzzy_full": str(SHIPPED_DATA / "in_diagonal.fis")}),
    ("AfcaflController", {"mode": 2, "fuzzy_diagonal": "/nonexistent/in.fis"}),
    ("AfcaflController", {"mode": 2,
                          "fuzzy_diagonal": str(SHIPPED_DATA / "in_diagonal.fuzzy.json")}),
    ("AfcaflArm", {"mode": 2, "fuzzy_diagonal": "/nonexistent/in.fis"}),
]


def _fmi3_init_error(unzipped, model, params) -> str:  # noqa: F811
    h = Host(unzipped, model)
    types = {v.name: v.type for v in h.md.modelVariables}
    for name, value in params.items():
        set_ = {"Enumeration": h.fmu.setInt64, "Int32": h.fmu.setInt32,
                "String": h.fmu.setString, "Float64": h.fmu.setFloat64}[types[name]]
        set_([h.vr[name]], [value])
    said = h.refused(h.fmu.enterInitializationMode, None, 0.0)
    h.fmu.freeInstance()
    return said


@pytest.mark.parametrize("model, params", AT_INITIALIZATION,
                         ids=[f"{m}-{'-'.join(map(str, p.values()))[-40:]}"
                              for m, p in AT_INITIALIZATION])
def test_a_models_refusal_at_initialization_is_the_fmi2_fmus_line(model, params,
                                                                    unzipped):  # noqa: F811
    from test_standalone_fmus import _init_errors

    from fmus.standalone import STANDALONE_DIR
    status, (fmi2,) = _init_errors(STANDALONE_DIR / f"{model}.fmu", params)
    assert status == 3
    assert _fmi3_init_error(unzipped, model, params) == fmi2


def test_a_bad_estimator_file_names_file_line_and_field(unzipped, tmp_path):  # noqa: F811
    fis = (SHIPPED_DATA / "in_diagonal.fis").read_text().splitlines()
    k = next(i for i, line in enumerate(fis) if line.startswith("Range="))
    fis[k] = "Range=[0 one]"
    bad = tmp_path / "bad range.fis"
    bad.write_text("\n".join(fis) + "\n")
    for model in ("AfcaflController", "AfcaflArm"):
        said = _fmi3_init_error(unzipped, model, {"mode": 2, "fuzzy_diagonal": str(bad)})
        assert said.startswith(f"enter_initialization: {bad}: line {k + 1}: Range must be "
                               "numbers"), said
