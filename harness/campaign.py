"""The paper campaign: every scenario of a campaign file on all cores, then the report.

``run_campaign`` runs the scenarios in worker processes (one co-simulation each, FMUs
extracted once per worker), writes each run's result.csv / run.json as it finishes, runs
the loop analysis, and writes summary.json, the plots and report.md.
"""
from __future__ import annotations

import json
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path
from typing import List, Optional, Sequence

from tqdm import tqdm

from .runner import FMU_DIR, RunSummary, run_scenario, save_run, versions
from .scenario import PAPER_CAMPAIGN, Scenario, load_campaign

RESULTS = Path("results") / "paper"


def _run_one(args):
    scenario, out_dir, fmu_dir = args
    t0 = time.perf_counter()
    try:
        result, summary = run_scenario(scenario, fmu_dir)
        save_run(Path(out_dir) / "runs", scenario, result, summary, fmu_dir)
    except Exception as e:  # a broken run is recorded, the campaign goes on
        summary = RunSummary(scenario.scenario, scenario.controller_label, scenario.coupling,
                             scenario.step_s, None, None, True, 0.0, [None] * 3, [None] * 3,
                             mode=scenario.controller, run_id=scenario.run_id,
                             reason=f"{type(e).__name__}: {e}")
    summary.wall_s = time.perf_counter() - t0
    return summary.to_dict()


def run_campaign(scenarios: Sequence[Scenario], out_dir: Path = RESULTS,
                 fmu_dir: Path = FMU_DIR, workers: Optional[int] = None,
                 meta: Optional[dict] = None, progress: bool = True) -> dict:
    """Run the scenarios (in parallel), analyse, report; returns the summary dict."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in ("ThreeLinkArm.fmu", "AfcaflController.fmu"):
        if not (Path(fmu_dir) / name).exists():
            raise FileNotFoundError(f"{Path(fmu_dir) / name} is missing: run `make fmus`")
    workers = max(1, min(workers or os.cpu_count() or 1, len(scenarios)))
    t0 = time.perf_counter()
    runs: List[dict] = []
    jobs = [(s, str(out_dir), str(fmu_dir)) for s in scenarios]
    bar = tqdm(total=len(jobs), desc="campaign", unit="run", disable=not progress)
    if workers == 1:
        for job in jobs:
            runs.append(_run_one(job))
            bar.set_postfix_str(runs[-1]["run_id"])
            bar.update()
    else:
        ctx = multiprocessing.get_context("spawn")  # a clean interpreter for each worker
        with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
            futures = [pool.submit(_run_one, job) for job in jobs]
            for f in as_completed(futures):
                runs.append(f.result())
                bar.set_postfix_str(runs[-1]["run_id"])
                bar.update()
    bar.close()
    order = {s.run_id: i for i, s in enumerate(scenarios)}
    runs.sort(key=lambda r: order[r["run_id"]])
    wall = time.perf_counter() - t0

    from .report import write_report  # plotting imports only when reporting
    summary = {"campaign": meta or {}, "runs": runs, "wall_s": wall, "workers": workers,
               "versions": versions(fmu_dir)}
    summary = write_report(summary, scenarios, out_dir)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return summary


def paper_scenarios(path: Path = PAPER_CAMPAIGN, step_s: Optional[float] = None):
    meta, scenarios = load_campaign(path)
    if step_s is not None:
        scenarios = [replace(s, step_s=step_s) for s in scenarios]
    return meta, scenarios
