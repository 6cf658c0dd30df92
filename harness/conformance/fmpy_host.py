"""The FMUs as an outside Python user runs them: FMPy's ``simulate_fmu`` and nothing of this
project, so that it runs in any environment that has fmpy (a fresh venv, another host).
Run by path: ``python harness/fmpy_host.py CASE PLANT.fmu CONTROLLER.fmu [ARGS]``; prints
one JSON line.

- ``threads``: 8 runs (both FMUs) from 4 threads at once in a new process, the first
  instantiations included, then the same runs one after the other: failures and whether
  every threaded run equals its sequential one.
- ``memory N``: N runs of each FMU (a new extraction folder each): resident memory and the
  number of modules after the first and the last, and how many copies of the FMU's native
  files are mapped at the end.
- ``results [FIS]``: fixed runs of both FMUs (the controller also with the estimator file
  FIS, if given), every output at every point, for comparison between environments.
"""
import concurrent.futures
import functools
import json
import os
import sys
import threading

import fmpy
import fmpy.fmi1
import fmpy.validation

# FMPy changes the process's working directory while it loads an FMU's library (fmi1.py
# _FMU.__init__, on every platform) and changes it back to what it saw before: from several
# threads at once one thread can "restore" another's extraction folder, which FMPy then
# deletes, and every later os.getcwd() fails. That is FMPy's race, not the FMU's: the threads
# case holds this lock around the library load alone, everything else runs concurrently.
_LOAD_LOCK = threading.Lock()
_load = fmpy.fmi1._FMU.__init__


def _locked_load(self, *args, **kwargs):
    with _LOAD_LOCK:
        _load(self, *args, **kwargs)


PLANT_START = {"I[1]": 0.4, "I[2]": -0.2, "I[3]": 0.1, "F_tip[1]": 1.0}
CONTROLLER_START = {"mode": 3, "qdd[1]": 0.5, "tau[2]": 0.01, "xd_ref": 0.0, "yd_ref": 0.2}


def _as_arrays(path, start):
    """Start values named by element ("I[1]") for an FMI 3.0 FMU, whose vectors are arrays:
    each array whole, its other elements at their start values."""
    arrays = _array_starts(path)
    if arrays is None:
        return start
    out = {}
    for name, value in start.items():
        array, _, index = name.partition("[")
        if not index:
            out[name] = value
            continue
        values = out.setdefault(array, [float(x) for x in arrays[array].split()])
        values[int(index.rstrip("]")) - 1] = value
    return out


@functools.lru_cache(maxsize=None)
def _array_starts(path):
    """None for an FMI 2.0 FMU; else each variable's start (its text; read once: the memory
    case's hundreds of runs parsed the model description again for each)."""
    md = fmpy.read_model_description(path)
    if not md.fmiVersion.startswith("3"):
        return None
    return {v.name: v.start for v in md.modelVariables}


def _run(path, start=None, stop=0.02, validate=True):
    r = fmpy.simulate_fmu(path, stop_time=stop, step_size=1e-3, output_interval=1e-3,
                          start_values=_as_arrays(path, dict(start or {})), validate=validate)
    # an FMI 3.0 array is a column of rows: its values row by row
    return {name: [float(x) for x in r[name].ravel()] for name in r.dtype.names}


def _rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _mapped(part):
    """How many files whose name contains ``part`` are mapped (deleted ones too)."""
    with open("/proc/self/maps") as f:
        paths = {fields[5].removesuffix(" (deleted)") for fields in
                 (line.rstrip("\n").split(None, 5) for line in f) if len(fields) == 6}
    return len({p for p in paths if part in os.path.basename(p)})


def threads(plant, controller):
    jobs = [(plant, PLANT_START), (controller, CONTROLLER_START)] * 4
    failures = []

    for path in (plant, controller):  # FMPy validates with lxml's XML Schema, which is not
        fmpy.validation.validate_fmu(path)  # thread-safe: once here, not in the threads

    def job(args):
        try:
            return _run(*args, validate=False)
        except Exception as e:  # report, do not stop the others
            failures.append(f"{os.path.basename(args[0])}: {e}")
            return None

    fmpy.fmi1._FMU.__init__ = _locked_load
    try:
        with concurrent.futures.ThreadPoolExecutor(4) as pool:
            threaded = list(pool.map(job, jobs))
    finally:
        fmpy.fmi1._FMU.__init__ = _load
    sequential = [_run(*args) for args in jobs]
    return {"runs": len(jobs), "failures": failures,
            "identical": all(a == b for a, b in zip(threaded, sequential))}


def memory(plant, controller, n):
    n = int(n)
    out = {"runs": n}
    for i in range(n):
        _run(plant, PLANT_START, stop=0.002)
        _run(controller, CONTROLLER_START, stop=0.002)
        if i == 0:
            out["first"] = {"rss_mb": _rss_mb(), "modules": len(sys.modules)}
    out["last"] = {"rss_mb": _rss_mb(), "modules": len(sys.modules)}
    out["mapped"] = {name: _mapped(part) for name, part in (
        ("plant binary", "ThreeLinkArm.so"), ("controller binary", "AfcaflController.so"),
        ("python layer", "libafcafl_pyfmi2-"), ("kernels", "_kernel.cpython-"))}
    return out


def results(plant, controller, fis=None):
    out = {"plant": _run(plant, PLANT_START), "controller": _run(controller, CONTROLLER_START)}
    if fis:
        out["controller_fis"] = _run(controller, dict(CONTROLLER_START, mode=2,
                                                      fuzzy_diagonal=fis))
    out["scipy"] = "scipy" in sys.modules
    return out


if __name__ == "__main__":
    case, args = sys.argv[1], sys.argv[2:]
    print(json.dumps({"threads": threads, "memory": memory, "results": results}[case](*args)))
