"""The paper campaign: every scenario of a campaign file on all cores, then the report.

``run_campaign`` runs the scenarios on the studies' executor (worker processes forked from
this one by default, or dask given a scheduler or a client; one co-simulation a task, FMUs
extracted once per worker),
writes each run's result.csv / run.json as it finishes, runs the loop analysis, and writes
summary.json, the plots and report.md.

The disturbance error of a run compares its tip with the undisturbed run of the same
scenario (``Scenario.undisturbed``): the campaign's own "none" runs serve as those baselines,
and only a baseline the campaign does not contain is run in addition (not reported).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from ..engine.fmu import InstancePool
from ..engine.fmu import load as load_fmu
from ..experiment.flavours import fmu_paths
from ..experiment.runner import (FMU_DIR, RunSummary, TipTrack, apply_baseline, machine, run_tracked, save_run,
                     versions)
from ..experiment.scenario import PAPER_CAMPAIGN, Scenario, ScenarioError, _scenario_fields
from ..experiment.schema import validate_campaign
from .study import Study, StudyError, apply
from .executor import completed, dask_client, local_pool

RESULTS = Path("results") / "paper"
REPORT_PRIORITY = 10  # the executor's priority of the report's tasks (the runs': 0)


def campaign_study(path: Path = PAPER_CAMPAIGN) -> Tuple[dict, Study]:
    """A campaign file as a study: [defaults] the base scenario, its [disturbances.NAME]
    tables and its [[controllers]] entries two variant axes (every disturbance runs with
    every controller)."""
    path = Path(path)
    doc = validate_campaign(path)  # every table and key known, types and ranges checked
    meta = dict(doc.get("campaign", {}))
    defaults = _scenario_fields(doc.get("defaults", {}), f"{path} [defaults]")
    dists: Dict[str, dict] = doc.get("disturbances", {})
    ctrls: List[dict] = doc.get("controllers", [])
    if not dists or not ctrls:
        raise ScenarioError(f"{path}: needs [disturbances.NAME] tables and [[controllers]]")
    disturbances = []
    for name, table in dists.items():
        table = dict(table)
        kind = table.pop("kind", name)
        disturbances.append({"disturbance": kind, "disturbance_params": table,
                             "disturbance_name": name})
    controllers = []
    for i, entry in enumerate(ctrls, start=1):
        entry = _scenario_fields(entry, f"{path} controllers #{i}")
        fields = {k: v for k, v in entry.items() if k not in ("name", "mode")}
        controllers.append({"mode": entry.get("mode", entry.get("name")),
                            "controller_name": entry.get("name", entry.get("mode", "")),
                            **fields})
    try:
        base = Scenario(**defaults)
    except (ScenarioError, TypeError) as e:
        raise ScenarioError(f"{path} [defaults]: {e}") from None
    return meta, Study(meta.get("name", path.stem), base, tuple(controllers),
                       variant_axes=(tuple(disturbances),),
                       description=meta.get("description", ""))


def load_campaign(path: Path = PAPER_CAMPAIGN) -> Tuple[dict, List[Scenario]]:
    """The campaign's runs: its study expanded, disturbance by disturbance; a bad entry is
    a ScenarioError naming the file, the disturbance and the controller."""
    meta, study = campaign_study(path)
    runs = []
    for dist in study.variant_axes[0]:
        for ctrl in study.variants:
            try:
                runs.append(apply(study.base, {**dist, **ctrl}))
            except (StudyError, ScenarioError, TypeError) as e:
                raise ScenarioError(f"{path}: disturbance {dist['disturbance_name']!r}, "
                                    f"controller {ctrl['controller_name']!r}: {e}") from None
    return meta, runs


_POOL: Optional[InstancePool] = None  # a worker's instances, reset between its runs


def _pool() -> InstancePool:
    global _POOL
    if _POOL is None:
        _POOL = InstancePool()
    return _POOL


def _cpu_timed(fn, *args):
    """(fn(*args), the CPU seconds it took in this process): a task's own cost, apart from
    its executor's."""
    t0 = time.process_time()
    out = fn(*args)
    return out, time.process_time() - t0


_INHERITED: List[InstancePool] = []  # a forked worker's copy of its parent's, never used


def _forked_worker():
    """A forked worker's start: the instances it inherited in ``_POOL`` are its parent's
    (their libraries' state is the parent's): kept, so that nothing resets or frees them
    here, and out of the way of the worker's own. BLAS gets one thread, as dask's workers
    have it: with a worker per core, OpenBLAS' threads only wait for each other (a 3x3
    matrix exponential of the loop analysis took 3.5 ms of CPU with two, 0.06 ms with one)."""
    global _POOL
    if _POOL is not None:
        _INHERITED.append(_POOL)
    _POOL = None
    try:
        threadpool_limits(1, user_api="blas")
    except UnicodeDecodeError:
        # threadpoolctl reads the path of every library in the process as UTF-8: one loaded
        # from a folder whose name is not (an FMU unpacked there) stops it, and with it
        # the worker. The worker goes on with BLAS' own thread count instead.
        pass


def _run_one(args):
    """One run: (its summary dict, its TipTrack, the CPU seconds of the FMUs' extraction and
    loading in it); a baseline-only run is not saved. The worker's FMUs are extracted once
    and its instances reused (fmi2Reset) from run to run."""
    scenario, out_dir, fmu_dir, save = args
    t0 = time.perf_counter()
    load_cpu = time.process_time()
    try:
        for path in fmu_paths(scenario.fmus, fmu_dir):
            load_fmu(path)  # extracted the first time in this process, else its hash checked
    except (OSError, ValueError):
        pass  # the run says what is wrong with it
    load_cpu = time.process_time() - load_cpu
    try:
        result, summary, track = run_tracked(scenario, fmu_dir, pool=_pool())
        if save:
            save_run(Path(out_dir) / "runs", scenario, result, summary, fmu_dir)
    except Exception as e:  # a broken run is recorded, the campaign goes on
        summary = RunSummary(scenario.scenario, scenario.controller, scenario.coupling,
                             scenario.step_s, None, None, True, 0.0, [None] * 3, [None] * 3,
                             mode=scenario.mode, run_id=scenario.run_id,
                             reason=f"{type(e).__name__}: {e}", start=scenario.start,
                             settle_s=scenario.settle_time_s)
        track = TipTrack(np.zeros(0), np.zeros(0), True, summary.reason)
    summary.wall_s = time.perf_counter() - t0
    return summary.to_dict(), track, load_cpu


def _update_run_json(path: Path, summary: dict):
    """The run's run.json gets the metrics known only once its baseline has run."""
    if path.exists():
        doc = json.loads(path.read_text())
        doc["summary"] = {**doc["summary"], **{k: summary[k] for k in (
            "disturbance_error_mm", "baseline_diverged")}}
        path.write_text(json.dumps(doc, indent=2, default=float))


def _baseline_jobs(scenarios: Sequence[Scenario]) -> List[Scenario]:
    """The undisturbed runs the disturbed scenarios need and the campaign does not have."""
    have = {s.baseline_key() for s in scenarios if s.disturbance == "none"}
    extra: Dict[str, Scenario] = {}
    for s in scenarios:
        key = s.baseline_key()
        if s.disturbance != "none" and key not in have and key not in extra:
            extra[key] = s.undisturbed().with_(disturbance_name=f"baseline-of-{s.scenario}")
    return list(extra.values())


def run_campaign(scenarios: Sequence[Scenario], out_dir: Path = RESULTS,
                 fmu_dir: Path = FMU_DIR, workers: Optional[int] = None,
                 meta: Optional[dict] = None, progress: bool = True,
                 scheduler: Optional[str] = None, client=None, figures: bool = True) -> dict:
    """Run the scenarios (in parallel), analyse, report; returns the summary dict.
    ``figures=False``: no figure is drawn (the scenarios' nor the spectral radius'), for a
    caller that reads the numbers alone; summary.json and report.md are the same."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    flavours = sorted({s.fmus for s in scenarios})  # which FMUs the runs use
    for flavour in flavours:
        fmu_paths(flavour, fmu_dir)  # FileNotFoundError naming a missing one
    extra = _baseline_jobs(scenarios)
    workers = max(1, min(workers or os.cpu_count() or 1, len(scenarios) + len(extra)))
    t0 = time.perf_counter()
    jobs = ([(s, str(out_dir), str(fmu_dir), True) for s in scenarios]
            + [(s, str(out_dir), str(fmu_dir), False) for s in extra])
    imports_cpu = time.process_time()
    from . import report  # plotting imports only for the report (matplotlib)
    imports_cpu = time.process_time() - imports_cpu
    # the report's parts that wait for no run, or only for some, run on the workers beside
    # the runs: the loop analysis and its figure at once, a scenario's figure as soon as its
    # runs and the undisturbed ones are saved
    needs = {name: {i for i, s in enumerate(scenarios) if s.scenario in (name, "none")}
             for name in {s.scenario for s in scenarios}}
    drawing: Dict[str, object] = {}  # a scenario's figure task
    done: List[tuple] = []  # (job index, summary dict, track)
    cpu = {"load": 0.0, "runs": 0.0}  # the tasks' own CPU seconds, by part
    main_cpu, children_cpu = time.process_time(), _children_cpu()
    local = scheduler is None and client is None  # the workers: this process's children
    bar = tqdm(total=len(jobs), desc="campaign", unit="run", disable=not progress)
    # on this machine alone, forked workers (they have this process's imports: matplotlib and
    # the runner are imported above); dask for a scheduler or a client given
    # a worker that crashes leaves its stack in worker-stacks/ (the folder goes if none did)
    executor = (local_pool(workers, _forked_worker, out_dir / "worker-stacks") if local
                else dask_client(scheduler, workers, client))
    with bar, executor as client:
        startup_s = time.perf_counter() - t0  # the executor's start (its workers' imports)
        # the report's parts go first when they can (dask runs higher priorities first): a
        # part left for after the last run is what the campaign waits for alone
        loop_part = client.submit(_cpu_timed, report.loop_part if figures else _loop_analysis,
                                  out_dir, *report.gains(scenarios), pure=False,
                                  priority=REPORT_PRIORITY)
        futures = {client.submit(_cpu_timed, _run_one, job, pure=False): i
                   for i, job in enumerate(jobs)}
        for fut, result, error in completed(futures):
            if error:  # _run_one records a broken run itself: this is a dead worker
                raise RuntimeError(f"campaign run {jobs[futures[fut]][0].run_id}: {error}")
            (run, track, load_cpu), run_cpu = result
            cpu["load"] += load_cpu
            cpu["runs"] += run_cpu - load_cpu
            done.append((futures[fut], run, track))
            bar.set_postfix_str(done[-1][1]["run_id"])
            bar.update()
            finished = {i for i, _, _ in done}
            for name, need in needs.items():
                if figures and name not in drawing and need <= finished:
                    runs = [r for i, r, _ in sorted(done, key=lambda d: d[0]) if i in need]
                    drawing[name] = client.submit(_cpu_timed, report.plot_scenario, out_dir,
                                                  name, report.figure_runs(runs, name),
                                                  pure=False, priority=REPORT_PRIORITY)
        runs_wall = time.perf_counter() - t0  # the last run is in
        analysis, cpu["loop analysis and its figure"] = loop_part.result()
        cpu["figures"] = sum(future.result()[1] for future in drawing.values())
        tail = {"figures not drawn yet": time.perf_counter() - t0 - runs_wall}
    tail["the cluster's close"] = time.perf_counter() - t0 - runs_wall - sum(tail.values())
    # a local cluster's workers are this process's children, counted once they have ended
    workers_cpu = _children_cpu() - children_cpu
    done.sort(key=lambda d: d[0])
    everything = list(scenarios) + extra
    baselines: Dict[str, TipTrack] = {}
    for i, _, track in done:
        s = everything[i]
        if s.disturbance == "none":
            baselines.setdefault(s.baseline_key(), track)
    runs = []
    for i, run, track in done[:len(scenarios)]:
        s = scenarios[i]
        summary = RunSummary(**run)
        apply_baseline(summary, track, baselines.get(s.baseline_key()),
                       disturbed=s.disturbance != "none")
        runs.append(summary.to_dict())
        _update_run_json(out_dir / "runs" / s.run_id / "run.json", runs[-1])
    summary = {"campaign": meta or {}, "fmus": flavours, "runs": runs, "wall_s": runs_wall,
               "startup_s": startup_s, "workers": workers, "machine": machine(),
               "executor": "forked processes" if local else "dask",
               "versions": versions(fmu_dir, flavours)}
    report_cpu = time.process_time()
    # without figures every scenario counts as drawn: write_report draws none
    drawn = list(drawing) if figures else sorted({s.scenario for s in scenarios})
    summary = report.write_report(summary, scenarios, out_dir, analysis=analysis, drawn=drawn)
    report_cpu = time.process_time() - report_cpu
    summary["report_s"] = time.perf_counter() - t0 - runs_wall  # after the last run
    tail["the report (tables, predictions, report.md)"] = summary["report_s"] - sum(tail.values())
    summary["after_runs_s"] = tail
    main_cpu = time.process_time() - main_cpu
    tasks = sum(cpu.values())
    summary["cpu_s"] = {  # CPU seconds by part (this process and the local workers)
        "FMU extraction and loading": cpu["load"], "runs": cpu["runs"],
        "figures": cpu["figures"], "loop analysis and its figure":
        cpu["loop analysis and its figure"], "report (tables, report.md)": report_cpu,
        "the report's imports (matplotlib)": imports_cpu,
        "executor: this process (scheduler, client, results)": main_cpu - report_cpu,
        "executor: the workers' start, imports and the rest of their CPU":
        max(0.0, workers_cpu - tasks) if local else None}
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return summary


def _loop_analysis(out_dir: Path, kp: float, kd: float):
    """report.loop_part without its figure (a campaign run with ``figures=False``)."""
    from .report import analyse, estimators
    return analyse(estimators(), kp, kd)


def _children_cpu() -> float:
    """CPU seconds of this process's ended (and waited-for) children, 0 where unknown."""
    try:
        import resource
    except ImportError:  # not on Windows
        return 0.0
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def paper_scenarios(path: Path = PAPER_CAMPAIGN, step_s: Optional[float] = None,
                    fmus: Optional[str] = None):
    """The campaign file's runs; ``step_s`` and ``fmus`` (the flavour of the FMUs), when
    given, replace every run's."""
    meta, scenarios = load_campaign(path)
    changes = {k: v for k, v in (("step_s", step_s), ("fmus", fmus)) if v is not None}
    if changes:
        try:
            scenarios = [replace(s, **changes) for s in scenarios]
        except ScenarioError as e:
            raise ScenarioError(f"{path}: {e}") from None
    return meta, scenarios
