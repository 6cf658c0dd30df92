"""Batch studies on dask.distributed: grids and Monte Carlo draws over scenario parameters.

A study file (TOML) names a base scenario (a run of a campaign file, plus overrides),
variants (sets of fields that go together, e.g. mode and coupling), grid axes
(values) and drawn axes (distributions with a seed): a Study (study.py), whose axis names
address scenario fields.

Runs go to a dask.distributed cluster (a LocalCluster of worker processes by default, or
``scheduler="tcp://HOST:PORT"``). Each run is a small picklable ``RunSpec``; local workers
read the FMUs from the build folder, remote ones get them sent once (scattered bytes);
each worker process extracts each FMU once, keyed by its hash, and reuses instances across
runs with fmi2Reset (harness.fmu.InstancePool).
Rows are appended to DIR/runs.csv as runs finish, so ``resume=True`` continues an
interrupted study; a run that fails, or kills its worker, is recorded with its error.

``disturbance_error_mm`` needs the undisturbed run of each disturbed run
(``Scenario.undisturbed``): when the study asks for it, each distinct baseline
(``Scenario.baseline_key``) is run once as its own task and handed to the runs that need it.
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Dict, List, Mapping, Optional, Sequence

from tqdm import tqdm

from ..experiment.flavours import FLAVOUR_SUBDIRS, FMU_FILES, check_flavour, fmu_paths
from ..experiment.runner import FMU_DIR
from ..experiment.schema import validate_study
from ..experiment.scenario import PAPER_CAMPAIGN, Scenario
from .campaign import load_campaign
from .executor import completed, dask_client
from .study import DEFAULT_METRICS, METRICS, Draw, RunSpec, Study, StudyError  # noqa: F401
from .study import _set_table, expand, read_table, set_path  # noqa: F401  (public here too)

STUDIES = Path(__file__).resolve().parent
# --- study files -----------------------------------------------------------------------------

def _draw(path: str, spec) -> Draw:
    if not isinstance(spec, Mapping):
        raise StudyError(f"draw {path!r} must be a table like {{ uniform = [0, 1] }}")
    spec = dict(spec)
    step = spec.pop("step", None)
    if len(spec) != 1 or next(iter(spec)) not in ("uniform", "normal", "choice", "integers"):
        raise StudyError(f"draw {path!r}: give one of uniform, normal, choice, integers "
                         f"(and optionally step), got {sorted(spec)}")
    kind, args = next(iter(spec.items()))
    if not isinstance(args, list) or (kind != "choice" and len(args) != 2) or not args:
        raise StudyError(f"draw {path!r}: {kind} needs a list of "
                         f"{'values' if kind == 'choice' else 'two numbers'}, got {args!r}")
    return Draw(kind, tuple(args), step)


def load_study(path: Path) -> Study:
    """A study file as a Study: checked against its schema, then every run it makes (a
    StudyError naming the file)."""
    path = Path(path)
    try:
        return _load_study(path)
    except StudyError as e:
        raise StudyError(str(e) if str(e).startswith(str(path)) else f"{path}: {e}") from None


def _load_study(path: Path) -> Study:
    doc = validate_study(path, StudyError)  # every table and key known, the types checked
    meta = dict(doc.get("study", {}))
    unknown = set(meta) - {"name", "description", "campaign", "base_run", "metrics", "seed",
                           "samples"}
    if unknown:
        raise StudyError(f"{path} [study]: unknown keys {sorted(unknown)}")
    campaign = meta.get("campaign")
    campaign = PAPER_CAMPAIGN if campaign in (None, "paper") else (path.parent / campaign)
    runs = {s.run_id: s for s in load_campaign(campaign)[1]}
    base_run = meta.get("base_run")
    if base_run not in runs:
        raise StudyError(f"{path}: base_run {base_run!r} is not a run of {campaign}; it has "
                         f"{', '.join(sorted(runs))}")
    base = runs[base_run]
    for k, v in doc.get("base", {}).items():
        base = _set_table(base, k, v)
    metrics = tuple(meta.get("metrics", DEFAULT_METRICS))
    bad = set(metrics) - set(METRICS)
    if bad:
        raise StudyError(f"{path}: unknown metrics {sorted(bad)}; choose from {list(METRICS)}")
    grid = tuple((k, tuple(v) if isinstance(v, list) else (v,))
                 for k, v in doc.get("grid", {}).items())
    draws_doc = dict(doc.get("draws", {}))
    draws = tuple((k, _draw(k, v)) for k, v in draws_doc.items())
    samples = int(meta.get("samples", 0))
    if draws and samples < 1:
        raise StudyError(f"{path}: [draws] need [study] samples >= 1")
    variants = tuple(dict(v) for v in doc.get("variants", [])) or ({},)
    study = Study(meta.get("name", path.stem), base, variants, grid, draws, samples,
                  int(meta.get("seed", 0)), metrics, meta.get("description", ""))
    expand(study)  # every combination must make a valid scenario: fail now, not on a worker
    return study


def with_flavour(study: Study, fmus: str) -> Study:
    """The study with every run on the FMUs of flavour ``fmus`` (``afcafl sweep --fmus``);
    StudyError if the study varies the flavour itself."""
    check_flavour(fmus)
    if "fmus" in study.axes:
        raise StudyError(f"study {study.name!r} varies fmus itself (an axis); --fmus {fmus} "
                         "would override it: leave --fmus out")
    study = replace(study, base=set_path(study.base, "fmus", fmus))
    expand(study)  # every run must still be valid (the standalone plant has rk4 only)
    return study


# --- running ---------------------------------------------------------------------------------

_WORKER_FMUS: Dict[str, Path] = {}
_WORKER_POOL = None


def _materialize(fmus: Mapping[str, bytes]) -> Path:
    """Write the scattered FMU bytes to this worker's disk once; returns their folder: in the
    worker's local directory, which dask removes with the worker (a temp folder outlived it)."""
    digest = hashlib.sha256(b"".join(fmus[k] for k in sorted(fmus))).hexdigest()[:16]
    if digest not in _WORKER_FMUS:
        try:
            from distributed import get_worker
            base = Path(get_worker().local_directory)
        except ValueError:  # not on a dask worker (a direct call)
            base = Path(tempfile.mkdtemp(prefix="afcafl_sweep_"))
        folder = base / f"afcafl_sweep_fmus_{digest}"
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in fmus.items():  # (a flavour's FMUs in its subfolder)
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(data)
        _WORKER_FMUS[digest] = folder
    return _WORKER_FMUS[digest]


def _worker_pool():
    global _WORKER_POOL
    from ..engine.fmu import InstancePool
    if _WORKER_POOL is None:
        _WORKER_POOL = InstancePool()
    return _WORKER_POOL


def run_baseline(scenario: Scenario, fmus, loop: str = "c"):
    """The undisturbed run's TipTrack (on a worker); a failure is a diverged track."""
    import numpy as np

    from ..experiment.runner import TipTrack, run_tracked
    try:
        folder = _materialize(fmus) if isinstance(fmus, Mapping) else Path(fmus)
        return run_tracked(scenario, folder, pool=_worker_pool(), loop=loop)[2]
    except Exception as e:
        return TipTrack(np.zeros(0), np.zeros(0), True, f"{type(e).__name__}: {e}")


def run_spec(spec: RunSpec, fmus, metrics: Sequence[str], baseline=None,
             loop: str = "c") -> dict:
    """Run one spec (on a worker): a row of the table. Never raises for a failed run.
    ``baseline``: the TipTrack of its undisturbed run, for the disturbance error; ``loop``:
    the master's stepping loop (run_scenario's)."""
    from ..experiment.runner import run_scenario
    t0 = time.perf_counter()
    row = {"index": spec.index, **{k: _cell(v) for k, v in spec.values.items()}}
    try:
        folder = _materialize(fmus) if isinstance(fmus, Mapping) else Path(fmus)
        _, summary = run_scenario(spec.scenario, folder, pool=_worker_pool(),
                                  baseline=baseline, loop=loop)
        got = summary.to_dict()
        for m in metrics:
            value = got[m]
            if isinstance(value, list):
                row.update({f"{m}_{i + 1}": v for i, v in enumerate(value)})
            else:
                row[m] = value
        row["error"] = ""
        row["loop"] = summary.loop  # which stepping loop ran (not a column of runs.csv)
    except Exception as e:  # recorded, the study goes on
        row.update({m: None for m in metrics})
        row["error"] = f"{type(e).__name__}: {e}"
    row["run_wall_s"] = time.perf_counter() - t0
    row["worker"] = os.getpid()
    return row


def _cell(v):
    return json.dumps(v) if isinstance(v, (list, tuple, dict)) else v


def _done(table: Path) -> Dict[int, dict]:
    if not table.exists():
        return {}
    with table.open(newline="") as f:
        return {int(r["index"]): r for r in csv.DictReader(f)}


def _columns(study: Study) -> List[str]:
    cols = ["index"] + study.axes
    for m in study.metrics:
        cols += [f"{m}_{i}" for i in (1, 2, 3)] if m in ("IN_min", "IN_max") else [m]
    return cols + ["error", "run_wall_s", "worker"]


def run_study(study: Study, out_dir: Path, fmu_dir: Path = FMU_DIR,
              scheduler: Optional[str] = None, workers: Optional[int] = None,
              resume: bool = False, progress: bool = True, client=None,
              limit: Optional[int] = None, loop: str = "c") -> Path:
    """Run the study's missing runs on dask; returns DIR/runs.csv. ``limit`` stops after
    that many new runs (for trying a study out); ``loop``: the master's stepping loop of
    every run ("python": the reference loop, for comparing the two)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = out_dir / "runs.csv"
    specs = expand(study)
    if table.exists() and not resume:
        raise StudyError(f"{table} exists: resume it with --resume or write to another --out")
    done = _done(table)
    todo = [s for s in specs if s.index not in done][:limit]
    flavours = sorted({s.scenario.fmus for s in todo})
    for flavour in flavours:
        fmu_paths(flavour, fmu_dir)  # FileNotFoundError naming a missing one
    (out_dir / "study.json").write_text(json.dumps(
        {"name": study.name, "description": study.description, "runs": len(specs),
         "axes": study.axes, "metrics": list(study.metrics), "base": study.base.to_dict()},
        indent=2, default=str))
    columns = _columns(study)
    failed = sum(1 for r in done.values() if r.get("error"))
    bar = tqdm(total=len(specs), initial=len(done), desc=study.name, unit="run",
               disable=not progress)
    with bar, dask_client(scheduler, workers, client) as client:
        if scheduler is None:  # local workers read the FMUs where they are
            shipped = str(Path(fmu_dir).resolve())
        else:  # remote workers get the FMU files themselves, once each
            fmus = {str(FLAVOUR_SUBDIRS[f] / n): (Path(fmu_dir) / FLAVOUR_SUBDIRS[f] / n)
                    .read_bytes() for f in flavours for n in FMU_FILES}
            shipped = client.scatter(fmus, broadcast=True, hash=False) if todo else None
        baselines = {}  # one task per distinct undisturbed run, shared by the runs needing it
        if "disturbance_error_mm" in study.metrics:
            for s in todo:
                key = s.scenario.baseline_key()
                if s.scenario.disturbance != "none" and key not in baselines:
                    baselines[key] = client.submit(run_baseline, s.scenario.undisturbed(),
                                                   shipped, loop, pure=False)
        futures = {client.submit(run_spec, s, shipped, study.metrics,
                                 baselines.get(s.scenario.baseline_key()), loop,
                                 pure=False): s
                   for s in todo}
        with table.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
            if not done:
                writer.writeheader()
            for fut, row, error in completed(futures):
                spec = futures[fut]
                if error:  # the worker died (KilledWorker) or the task broke
                    row = {"index": spec.index, **{k: _cell(v) for k, v in spec.values.items()},
                           "error": error}
                failed += bool(row.get("error"))
                writer.writerow(row)
                f.flush()  # a finished run is never lost
                bar.set_postfix(failed=failed)
                bar.update()
    return table


def finite(x) -> bool:
    return isinstance(x, float) and math.isfinite(x)
