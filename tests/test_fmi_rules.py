"""The FMI layer's rules on every shipped FMU of both flavours (fmus/build/*.fmu and
fmus/build/standalone/*.fmu): the declared range of every Real and Integer parameter and
input (finite, min, max: what the model description says is what a set enforces), and the
files named by the controllers' estimator parameters (untrusted paths: a device, a FIFO, a
directory or a huge file is refused at once, with bounded memory)."""
import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from controller.fuzzy.bounded_read import MAX_FILE_BYTES
from fmus.build import BUILD_DIR
from fmus.standalone import STANDALONE_DIR
from harness.engine.fmu import FmuError, Instance

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted(BUILD_DIR.glob("*.fmu")) + sorted(STANDALONE_DIR.glob("*.fmu"))
#: the FMUs that read an estimator file (fuzzy_diagonal, in their default mode)
WITH_ESTIMATOR = [BUILD_DIR / "AfcaflController.fmu", STANDALONE_DIR / "AfcaflController.fmu",
                  STANDALONE_DIR / "AfcaflArm.fmu"]


def _id(path: Path) -> str:
    return f"{path.parent.name}/{path.stem}"


def _settable(inst: Instance, types=("Real",)):
    return [v for v in inst.fmu.model_description.modelVariables
            if v.type in types and v.causality in ("parameter", "input")]


def _refusal(inst: Instance, name: str, value) -> str:
    """The one-line error of a set that must be refused."""
    with pytest.raises(FmuError) as e:
        inst.set({name: value})
    assert e.value.status == 3
    errors = [m.text for m in e.value.messages if m.status >= 3]
    assert len(errors) == 1, errors
    return errors[0]


@pytest.fixture(params=SHIPPED, ids=_id)
def instance(request):
    if not request.param.exists():
        pytest.skip(f"{request.param} not built (make fmus)")
    with Instance(request.param, "rules") as inst:
        inst.setup()
        yield inst


def test_every_fmu_is_checked():
    assert len(SHIPPED) == 7, SHIPPED  # two Python, five standalone


def test_nan_and_infinities_are_refused_for_every_real_parameter_and_input(instance):
    variables = _settable(instance)
    assert variables
    for v in variables:
        for x in (math.nan, math.inf, -math.inf):
            assert _refusal(instance, v.name, x) == f"fmi2SetReal: {v.name} = {x!r} is not " \
                                                    f"finite"
    # none was stored: the instance initializes from its start values
    instance.enter_initialization()
    instance.exit_initialization()
    for v in variables:
        assert instance.get([v.name])[0] == float(v.start), v.name


def _below(x, kind):
    return math.nextafter(x, -math.inf) if kind == "Real" else x - 1


def _above(x, kind):
    return math.nextafter(x, math.inf) if kind == "Real" else x + 1


def test_the_declared_min_and_max_are_what_a_set_enforces(instance):
    bounded = 0
    for v in _settable(instance, ("Real", "Integer")):
        kind = v.type
        cast = float if kind == "Real" else int
        text = repr if kind == "Real" else str
        if v.min is not None:
            lo = cast(v.min)
            assert _refusal(instance, v.name, _below(lo, kind)) == (
                f"fmi2Set{kind}: {v.name} = {text(_below(lo, kind))} is below its minimum "
                f"{text(lo)}")
            instance.set({v.name: lo})  # the bound itself is in the range
            bounded += 1
        if v.max is not None:
            hi = cast(v.max)
            assert _refusal(instance, v.name, _above(hi, kind)) == (
                f"fmi2Set{kind}: {v.name} = {text(_above(hi, kind))} is above its maximum "
                f"{text(hi)}")
            instance.set({v.name: hi})
            bounded += 1
        instance.set({v.name: cast(v.start)})
    assert bounded > 0  # every FMU declares some bound (a step, a length, a choice)


# --- files named by a parameter ----------------------------------------------------------

PROBE = textwrap.dedent("""
    import json, resource, sys, time
    from harness.engine.fmu import FmuError, Instance
    fmu, paths = sys.argv[1], json.loads(sys.argv[2])
    out = []
    with Instance(fmu, "files") as inst:
        inst.setup()
        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        # a reader without bound would run out of this, not out of the machine
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        vm = int(open("/proc/self/statm").read().split()[0]) * resource.getpagesize()
        resource.setrlimit(resource.RLIMIT_AS, (vm + (1 << 30), hard))
        for path in paths:
            inst.set({"fuzzy_diagonal": path})
            t0 = time.perf_counter()
            try:
                inst.enter_initialization()
                errors = []
            except FmuError as e:
                errors = [m.text for m in e.messages if m.status >= 3]
            out.append({"path": path, "s": time.perf_counter() - t0, "errors": errors})
            inst.reset()
        grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base
    print(json.dumps({"attempts": out, "grown_kib": grown}))
""")


@pytest.fixture(scope="module")
def hostile_files(tmp_path_factory):
    """A FIFO (no writer), a sparse file larger than the cap, a directory, /dev/zero."""
    folder = tmp_path_factory.mktemp("hostile")
    fifo = folder / "estimator.fuzzy.json"
    os.mkfifo(fifo)
    sparse = folder / "huge.fuzzy.json"
    with open(sparse, "wb") as f:
        f.truncate(MAX_FILE_BYTES + 1)
    directory = folder / "folder.fis"
    directory.mkdir()
    return {"/dev/zero": "not a regular file (a character device)",
            str(fifo): "not a regular file (a FIFO)",
            str(sparse): f"{MAX_FILE_BYTES + 1} bytes, more than the {MAX_FILE_BYTES} a file "
                         f"named by a parameter may have",
            str(directory): f"[Errno 21] Is a directory: {str(directory)!r}"}


@pytest.mark.slow
@pytest.mark.parametrize("fmu", WITH_ESTIMATOR, ids=_id)
def test_a_hostile_estimator_file_is_refused_at_once_with_bounded_memory(fmu, hostile_files):
    if not fmu.exists():
        pytest.skip(f"{fmu} not built (make fmus)")
    paths = list(hostile_files)
    try:  # in a subprocess: a hang (a FIFO read blocks) is a failure, not a stuck suite
        p = subprocess.run([sys.executable, "-c", PROBE, str(fmu), json.dumps(paths)],
                           cwd=ROOT, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{fmu.name}: reading {paths} did not end within 60 s")
    check_hostile_report(p, hostile_files)


def check_hostile_report(p: subprocess.CompletedProcess, hostile_files):
    """A probe's report: each file refused at once, in one line naming it and why, with the
    memory of none of them read."""
    assert p.returncode == 0, p.stderr
    report = json.loads(p.stdout.splitlines()[-1])
    for attempt in report["attempts"]:
        path = attempt["path"]
        assert attempt["s"] < 1.0, attempt
        assert len(attempt["errors"]) == 1, attempt
        assert attempt["errors"][0].endswith(f"{path}: cannot read: {hostile_files[path]}"), \
            attempt
    assert report["grown_kib"] < 64 * 1024, report  # nothing of the size of the files read


def test_the_cap_is_the_layers(hostile_files):
    header = (ROOT / "fmus" / "native" / "fmi2" / "fmi2_layer.h").read_text()
    assert "#define FMI_FILE_MAX_BYTES (16u << 20)" in header and MAX_FILE_BYTES == 16 << 20


def test_the_python_reader_reads_regular_files_to_the_cap_and_as_path_read_text(tmp_path):
    from controller.fuzzy.bounded_read import FileRefused, read_file, read_text
    small = tmp_path / "a.fis"
    small.write_bytes(b"[System]\r\nName='a'\rType='mamdani'\n")
    assert read_text(small) == small.read_text(encoding="utf-8")  # universal newlines
    assert read_file(small, max_bytes=small.stat().st_size) == small.read_bytes()
    with pytest.raises(FileRefused, match=r"^\d+ bytes, more than the 10 a file named by a "
                                          r"parameter may have$"):
        read_file(small, max_bytes=10)
    with pytest.raises(FileNotFoundError):
        read_file(tmp_path / "missing.fis")
