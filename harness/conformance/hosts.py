"""Conformance in the hosts other people use (part of ``afcafl check``).

Each check runs the built FMUs in a process of its own, as an outside user would:
- first instantiations from several threads at once: FMPy in a Python host and the native C
  host (harness/native/fmu_host.c), against the same runs made one after the other;
- repeated extraction: hundreds of FMPy ``simulate_fmu`` runs (a new folder each) with
  memory, modules and mapped native files counted;
- a fresh venv with nothing but ``pip install fmpy``: the same numbers as this project's
  venv, bit for bit, without scipy; an estimator file (.fis) given as a parameter;
- a Python host of another version (refused with a message naming both versions, with
  no second libpython loaded) and a native host whose recorded interpreter is gone.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Optional

from .common import Check, is_python_fmu, point_python_at, run_host
from ..engine.fmu import load

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
FMPY_HOST = HERE / "fmpy_host.py"
CTYPES_HOST = HERE / "ctypes_host.py"
FMPY_ONLY_VENV = ROOT / ".venv" / "fmpy-only"   # made once, reused while its pins hold
SHIPPED_FIS = "afcafl/controller/data/in_diagonal.fis"  # relative: from the resources folder
MEMORY_RUNS = 200
MEMORY_GROWTH_MB = 5.0  # over MEMORY_RUNS runs of each FMU; before this check: ~0.5 MB a run


def _json_line(p: subprocess.CompletedProcess) -> Optional[dict]:
    for line in reversed(p.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    return None


def _run_json(python, *args, timeout=600) -> tuple:
    p = subprocess.run([str(python), *map(str, args)], capture_output=True, text=True,
                       timeout=timeout)
    return _json_line(p), (p.stderr.strip().splitlines() or [""])[-1][:200]


def threaded_first_instantiation(plant: Path, controller: Path) -> list:
    out, err = _run_json(sys.executable, FMPY_HOST, "threads", plant, controller)
    ok = bool(out) and not out["failures"] and out["identical"]
    detail = (f"{out['runs']} runs in 4 threads, failures {out['failures'] or 'none'}, "
              f"equal to sequential runs: {out['identical']}") if out else err
    return [Check("both", "FMPy: first instantiations from 4 threads at once, both FMUs", ok,
                  detail)]


def native_threads(path: Path, exe: Path, folder: Path, vr: int):
    p, _ = run_host(exe, folder, path.stem, load(path).model_description.guid, vr, "threads")
    values = [line.split()[2] for line in p.stdout.splitlines()
              if line.startswith("thread_value")]
    ok = p.returncode == 0 and len(values) == 4 and len(set(values)) == 1 and \
        float(values[0]) > -1e299
    return Check(path.stem, "native C host: first instantiations from 4 threads at once", ok,
                 f"values {values}" if values else p.stdout[-200:])


def repeated_extraction(plant: Path, controller: Path, runs: int = MEMORY_RUNS):
    out, err = _run_json(sys.executable, FMPY_HOST, "memory", plant, controller, runs)
    if not out:
        return [Check("both", "FMPy: repeated extraction, memory flat", False, err)]
    growth = out["last"]["rss_mb"] - out["first"]["rss_mb"]
    modules = (out["first"]["modules"], out["last"]["modules"])
    mapped = out["mapped"]
    # the Python FMUs share one Python layer, left mapped (-z nodelete); the C ones have none
    layers = 1 if is_python_fmu(plant) else 0
    ok = growth < MEMORY_GROWTH_MB and modules[0] == modules[1] and \
        mapped["plant binary"] == mapped["controller binary"] == 0 and \
        mapped["python layer"] == layers
    return [Check("both", f"FMPy: {runs} simulate_fmu runs of each FMU (a new extraction each)"
                  ", memory flat", ok,
                  f"RSS {out['first']['rss_mb']:.1f} -> {out['last']['rss_mb']:.1f} MB "
                  f"({growth:+.2f}), modules {modules[0]} -> {modules[1]}, mapped at the end: "
                  + ", ".join(f"{k} {v}" for k, v in mapped.items()))]


def _installer() -> list:
    """How the fmpy-only venv is made and filled: with uv when the project's venv has it (the
    Makefile installs it; a fraction of pip's CPU time), else with venv and pip."""
    uv = Path(sys.executable).parent / "uv"
    return [str(uv)] if uv.exists() else []


def fmpy_only_python(venv: Path = FMPY_ONLY_VENV) -> Path:
    """A venv with nothing but fmpy (and what fmpy needs), pinned like the project's: made
    once and reused while its pins hold, under a lock (the test workers ask for it at once)."""
    import fcntl
    pins = [line for line in (ROOT / "constraints.txt").read_text().splitlines()
            if line.lower().startswith(("fmpy==", "numpy=="))]
    marker = venv / "afcafl-pins.txt"
    python = venv / "bin" / "python"
    venv.parent.mkdir(parents=True, exist_ok=True)
    with open(venv.parent / f"{venv.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if marker.exists() and marker.read_text().splitlines() == pins and python.exists():
            return python
        shutil.rmtree(venv, ignore_errors=True)
        uv = _installer()
        if uv:
            subprocess.run([*uv, "venv", "-q", "--python", sys.executable, str(venv)],
                           check=True, capture_output=True, text=True, timeout=300)
            install = [*uv, "pip", "install", "-q", "--python", str(python)]
        else:
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True,
                           capture_output=True, text=True, timeout=300)
            install = [str(python), "-m", "pip", "install", "-q"]
        subprocess.run([*install, *pins], check=True, capture_output=True, text=True,
                       timeout=900)
        marker.write_text("\n".join(pins) + "\n")
        return python


def fresh_venv(plant: Path, controller: Path) -> list:
    try:
        python = fmpy_only_python()
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as e:
        detail = getattr(e, "stderr", "") or str(e)
        return [Check("both", "a fresh venv with only fmpy", False,
                      f"could not make it: {str(detail).strip()[-200:]}")]
    args = ("results", plant, controller, SHIPPED_FIS)
    theirs, err = _run_json(python, FMPY_HOST, *args)
    ours, _ = _run_json(sys.executable, FMPY_HOST, *args)
    if not theirs:
        return [Check("both", "a fresh venv with only fmpy runs both FMUs", False, err)]
    same = {k: theirs[k] == ours[k] for k in ("plant", "controller", "controller_fis")}
    return [Check("both", "a fresh venv with only fmpy runs both FMUs, the same numbers bit "
                  "for bit, a .fis estimator included, no scipy",
                  all(same.values()) and not theirs["scipy"],
                  f"{python.parent.parent.name}: identical {same}, scipy imported "
                  f"{theirs['scipy']}")]


def _other_python() -> Optional[Path]:
    """An interpreter of another minor version than this one, if the machine has one."""
    mine = f"{sys.version_info.major}.{sys.version_info.minor}"
    for version in ("3.12", "3.13", "3.10"):
        if version == mine:
            continue
        candidates = sorted(Path.home().glob(f".pyenv/versions/{version}*/bin/python3"))
        if shutil.which(f"python{version}"):
            candidates.append(Path(shutil.which(f"python{version}")))
        for candidate in candidates:  # (a pyenv shim of an unselected version fails here)
            if subprocess.run([str(candidate), "-c", "pass"], capture_output=True).returncode == 0:
                return candidate
    return None


def foreign_python(path: Path, work: Path):
    other = _other_python()
    name = "a Python host of another version: refused at instantiation, one libpython"
    if other is None:
        return Check(path.stem, name, True, "no other Python version on this machine",
                     skipped=True)
    folder = work / "foreign"
    with zipfile.ZipFile(path) as z:
        z.extractall(folder)
    out, err = _run_json(other, CTYPES_HOST, folder, path.stem,
                         load(path).model_description.guid)
    if not out:
        return Check(path.stem, name, False, err)
    text = " ".join(m[1] for m in out["messages"])
    mine = f"{sys.version_info.major}.{sys.version_info.minor}"
    ok = not out["instantiated"] and f"Python {mine}" in text and \
        f"Python {out['python']}" in text and len(out["libpython"]) == 1
    return Check(path.stem, name, ok, f"Python {out['python']}: {text[:160]}; libpython "
                                      f"mapped: {[Path(p).name for p in out['libpython']]}")


def recorded_python_gone(path: Path, exe: Path, folder: Path):
    gone = folder.parent / f"{folder.name}-gone"
    shutil.copytree(folder, gone)
    missing = Path("/nonexistent/afcafl/venv/bin/python")
    point_python_at(gone, missing)
    p, v = run_host(exe, gone, path.stem, load(path).model_description.guid, 0, "run")
    text = " ".join(line for line in p.stdout.splitlines() if line.startswith("log "))
    ok = v.get("instantiate") == "null" and str(missing) in text and "not on this machine" in text
    return Check(path.stem, "native C host, recorded interpreter gone: refused naming it", ok,
                 text[text.find("fmi2Instantiate"):][:160])


def native_fis(path: Path, exe: Path, folder: Path):
    """The controller in a native host with the shipped .fis as its diagonal estimator gives
    the IN of the built-in system."""
    fmu = load(path)
    vr = {n: fmu.variable(n).valueReference for n in ("IN[1]", "fuzzy_diagonal", "mode")}
    runs = {}
    for label, extra in (("built in", []), (".fis", [f"S{vr['fuzzy_diagonal']}={SHIPPED_FIS}"])):
        p, v = run_host(exe, folder, path.stem, fmu.model_description.guid, vr["IN[1]"], "run",
                    f"I{vr['mode']}=2", *extra)
        runs[label] = v.get("value") if v.get("steps") == "ok" else None
    ok = runs["built in"] is not None and runs[".fis"] is not None and \
        abs(float(runs[".fis"]) - float(runs["built in"])) <= 1e-12 * abs(float(runs["built in"]))
    return Check(path.stem, "native C host: the shipped .fis (a relative path) as the diagonal "
                 "estimator gives the built-in IN", ok, f"IN[1] {runs}")


FMUCHECK_ENV = "AFCAFL_FMUCHECK"


def _fmucheck() -> Optional[Path]:
    """The FMU Compliance Checker: $AFCAFL_FMUCHECK, or fmuCheck.linux64 on PATH."""
    import os
    given = os.environ.get(FMUCHECK_ENV) or shutil.which("fmuCheck.linux64")
    return Path(given) if given else None


def compliance_checker(path: Path, work: Path, step_s: float = 1e-3, stop_s: float = 0.2,
                       interface: str = "cs"):
    """The FMU Compliance Checker (FMI Library based) simulates the FMU with its start
    values through ``interface`` (its ``-k``: ``cs``, or ``me`` with its own explicit Euler
    at ``step_s``): 0 warnings and 0 errors from the FMU and from the checker."""
    import re
    name = "FMU Compliance Checker: 0 warnings, 0 errors" + \
        (" (Model Exchange)" if interface == "me" else "")
    exe = _fmucheck()
    if exe is None or not exe.exists():
        return Check(path.stem, name, True, f"no checker here (set {FMUCHECK_ENV} to a built fmuCheck.linux64 of "
                     "modelica-tools/FMUComplianceChecker, or put it on PATH)", skipped=True)
    work.mkdir(parents=True, exist_ok=True)
    p = subprocess.run([str(exe), "-k", interface, "-h", repr(step_s), "-s", repr(stop_s),
                        "-o", str(work / f"{path.stem}-fmucheck-{interface}.csv"), "-t",
                        str(work), str(path)],
                       capture_output=True, text=True, timeout=600, cwd=work)
    text = p.stdout + p.stderr
    fmu = re.search(r"FMU reported:\s*(\d+) warning\(s\) and error\(s\)", text)
    checker = re.search(r"Checker reported:\s*(\d+) Warning\(s\)\s*(\d+) Error\(s\)", text)
    if not (fmu and checker):
        return Check(path.stem, name, False, f"exit {p.returncode}: {text.strip()[-300:]}")
    counts = (int(fmu.group(1)), int(checker.group(1)), int(checker.group(2)))
    ok = p.returncode == 0 and counts == (0, 0, 0)
    problems = [l.strip() for l in text.splitlines() if "[WARNING]" in l or "[ERROR]" in l]
    return Check(path.stem, name, ok, f"FMU reported {counts[0]}, checker {counts[1]} warnings "
                 f"and {counts[2]} errors ({stop_s:g} s at {step_s:g} s, -k {interface})"
                 + (f"; {problems[:2]}" if problems else ""))
