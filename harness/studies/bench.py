"""Benchmarks that print figures (no timed assertions anywhere in the tests).

Every speed is reported with the baseline it is compared with, measured in the same
invocation: machines are shared and noisy, so ratios travel better than microseconds.
Medians and spreads over repeats; the medians also go to results/bench.json.
"""
from __future__ import annotations

import contextlib
import json
import statistics
import time
from pathlib import Path
from typing import Callable, Dict, List

from plant import PAPER_ARM, Inputs
from plant.integrate import advance
from plant.kinematics import start_configuration

from ..engine.fmu import Instance
from ..experiment.runner import FMU_DIR, PLANT_FMU

BENCH_JSON = Path("results") / "bench.json"


def _repeat(fn: Callable[[], int], repeats: int) -> List[float]:
    """Seconds per operation for each repeat; fn returns how many operations it did."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = fn()
        out.append((time.perf_counter() - t0) / n)
    return out


def _stats(samples: List[float], scale: float = 1e6) -> Dict[str, float]:
    s = [x * scale for x in samples]
    return {"median": statistics.median(s), "min": min(s), "max": max(s)}


def plant_step(h_s: float = 1e-3, steps: int = 300, repeats: int = 7,
               fmu_dir: Path = FMU_DIR) -> Dict[str, dict]:
    """Cost of one plant step of h_s: through the FMU with fmpy's doStep (what any fmpy
    host pays), with the master's stepper, and the library called directly."""
    u = Inputs(current=(0.3, -0.2, 0.1))
    q0 = tuple(start_configuration().tolist())

    def library():
        q, qd = q0, (0.0, 0.0, 0.0)
        for _ in range(steps):
            q, qd = advance(PAPER_ARM, q, qd, u, h_s)
        return steps

    with Instance(Path(fmu_dir) / PLANT_FMU, "bench") as arm:
        arm.initialize({"I[1]": 0.3, "I[2]": -0.2, "I[3]": 0.1})
        t = [0.0]

        def fmu():
            for _ in range(steps):
                arm.do_step(t[0], h_s)
                t[0] += h_s
            return steps
        stepper = arm.stepper()

        def fast():
            for _ in range(steps):
                stepper(t[0], h_s)
                t[0] += h_s
            return steps
        fmu_s, fast_s, lib_s = [], [], []
        for _ in range(repeats):  # interleaved
            fmu_s += _repeat(fmu, 1)
            fast_s += _repeat(fast, 1)
            lib_s += _repeat(library, 1)
    return {"plant_fmu_step_us": _stats(fmu_s), "plant_stepper_step_us": _stats(fast_s),
            "plant_library_step_us": _stats(lib_s),
            "plant_fmu_over_library": statistics.median(fmu_s) / statistics.median(lib_s),
            "plant_stepper_over_library": statistics.median(fast_s) / statistics.median(lib_s),
            "h_s": h_s}


#: The benchmark run: the paper's pulse scenario at 0.1 ms with AFCAFL and the full fuzzy IN
#: (the controller that is stable with both couplings).
BENCH_SCENARIO = dict(disturbance="pulse", mode="afcafl_full", step_s=1e-4)


def closed_loop(t_end_s: float = 0.3, repeats: int = 5, fmu_dir: Path = FMU_DIR) -> Dict:
    """(a) FMUs + master, strong; (b) the same, loose; (c) the libraries in one loop, with
    the compiled kernels as the FMUs use them (and, for what the kernels buy, once more with
    the Python definitions). Ratios are the medians of the per-repeat ratios.

    Per step is the stepping loop (every communication point, recording and monitoring
    included); what a run costs before its first step (instantiating the FMUs, parameters,
    initialization) is reported apart, per run, as ``setup_ms``, and with it spread over the
    run's steps as ``us_per_step_with_setup``. The direct loop has no setup to speak of."""
    from controller.estimators import FULL_FILE, FuzzyInertia
    from controller.law import ControllerConfig, Mode

    from plant.integrate import python_definition

    from ..experiment.direct import run_direct
    from ..experiment.disturbances import TipPulse
    from ..experiment.runner import run_scenario
    from ..experiment.scenario import Scenario

    estimator = FuzzyInertia.from_file(FULL_FILE)
    config = ControllerConfig(mode=Mode.AFCAFL_FULL)
    steps = int(round(t_end_s / BENCH_SCENARIO["step_s"]))

    def through_fmus(coupling):
        scenario = Scenario(**BENCH_SCENARIO, coupling=coupling, t_end_s=t_end_s)

        def run():
            t0 = time.perf_counter()
            result = run_scenario(scenario, fmu_dir)[0]
            total = time.perf_counter() - t0
            loop = result.wall_s - result.init_s
            return result.steps, loop, total - loop
        return run

    def direct(coupling, compiled=True):
        def run():  # (the fuzzy evaluator is always compiled; the plant's Python definition)
            with contextlib.nullcontext() if compiled else python_definition():
                t0 = time.perf_counter()
                n = len(run_direct(config, estimator, TipPulse(), h_s=1e-4, t_end_s=t_end_s,
                                   coupling=coupling).t) - 1
                return n, time.perf_counter() - t0, 0.0
        return run

    cases = {"strong": through_fmus("strong"), "loose": through_fmus("loose"),
             "direct": direct("loose"), "direct_strong": direct("strong"),
             "direct_python": direct("loose", compiled=False)}
    samples = {name: [] for name in cases}
    setups = {name: [] for name in cases}
    for _ in range(repeats):  # interleaved, so that a noisy moment hits every case alike
        for name, fn in cases.items():
            n, loop_s, setup_s = fn()
            if n != steps:
                raise RuntimeError(f"benchmark run {name} stopped after {n} of {steps} steps")
            samples[name].append(loop_s / steps)
            setups[name].append(setup_s)
    med = {k: statistics.median(v) for k, v in samples.items()}
    setup = {k: statistics.median(v) for k, v in setups.items()}

    def paired(a: str, b: str) -> Dict[str, float]:
        """a/b in each repeat (the cases of a repeat ran within seconds of each other, so
        a slow moment of the machine mostly cancels), median and spread over the repeats."""
        return _stats([x / y for x, y in zip(samples[a], samples[b])], 1.0)
    ratios = {"strong_over_direct": paired("strong", "direct"),
              "strong_over_direct_strong": paired("strong", "direct_strong"),
              "loose_over_direct": paired("loose", "direct"),
              "kernels_speedup": paired("direct_python", "direct")}
    return {"steps": steps, "step_s": BENCH_SCENARIO["step_s"],
            "us_per_step": {k: _stats(v) for k, v in samples.items()},
            "setup_ms": {k: _stats(v, 1e3) for k, v in setups.items() if k in ("strong", "loose")},
            "us_per_step_with_setup": {k: (med[k] + setup[k] / steps) * 1e6
                                       for k in ("strong", "loose")},
            "rtf": {k: BENCH_SCENARIO["step_s"] / v for k, v in med.items()},
            "overhead_us": {"loose": (med["loose"] - med["direct"]) * 1e6,
                            "strong": (med["strong"] - med["direct_strong"]) * 1e6},
            "ratios": ratios, **{k: v["median"] for k, v in ratios.items()}}


def campaign_wall(fmu_dir: Path = FMU_DIR) -> Dict:
    """(e) The full paper campaign on all cores, written to a scratch folder."""
    import tempfile

    from .campaign import paper_scenarios, run_campaign
    meta, scenarios = paper_scenarios()
    with tempfile.TemporaryDirectory(prefix="afcafl_bench_") as out:
        t0 = time.perf_counter()
        summary = run_campaign(scenarios, Path(out), fmu_dir, meta=meta, progress=False)
        total = time.perf_counter() - t0
    return {"campaign_wall_s": total, "campaign_runs_wall_s": summary["wall_s"],
            "workers": summary["workers"], "runs": len(summary["runs"])}


def fuzzy_evaluation(stock_calls: int = 10) -> Dict[str, dict]:
    """One fuzzy evaluation of each shipped system: the compiled evaluator against skfuzzy's
    ControlSystemSimulation as skfuzzy ships it, and against the tests' rule-order-cached
    skfuzzy and numpy algorithm, in the same call. skfuzzy is a test dependency and the
    reference lives with the tests (tests/fuzzy_reference.py): this needs a checkout with
    the test extra installed (`make` installs it)."""
    import sys

    from controller.estimators import DIAGONAL_FILE, FULL_FILE
    from controller.fuzzy import load_system
    tests = Path(__file__).resolve().parents[2] / "tests"
    if str(tests) not in sys.path:
        sys.path.insert(0, str(tests))
    try:
        from fuzzy_reference import benchmark
    except ImportError as e:
        raise RuntimeError(f"the fuzzy benchmark needs the tests' skfuzzy reference ({tests}) "
                           f"and the test extra (pip install -e '.[test]'): {e}") from None
    out = {}
    for path in (DIAGONAL_FILE, FULL_FILE):
        system = load_system(path)
        out[system.name] = benchmark(system, n=300, repeats=5, n_skfuzzy=30,
                                     stock_calls=stock_calls)
    return out


def sweep_throughput(runs: int = 16, t_end_s: float = 0.2, fmu_dir: Path = FMU_DIR) -> Dict:
    """Runs per second of a small study with 1 and with 2 local dask workers, measured in
    the same call. Each cluster is warmed up (one run per worker: FMUs extracted,
    instances made) before the timed batch."""
    import tempfile

    from ..experiment.scenario import Scenario
    from .executor import make_client
    from .sweep import Study, run_study

    base = Scenario(**BENCH_SCENARIO, coupling="loose", t_end_s=t_end_s, record_every=100)
    study = Study("bench", base, grid=(("controller_parameters.IN_scale",
                                        tuple(1.0 + 1e-3 * i for i in range(runs))),))
    out = {}
    for workers in (1, 2):
        client, cluster = make_client(workers=workers)
        try:
            with tempfile.TemporaryDirectory(prefix="afcafl_bench_sweep_") as tmp:
                warm = Study("warm", base, grid=(("controller_parameters.IN_scale",
                                                  (1.0,) * workers),))
                run_study(warm, Path(tmp) / "warm", fmu_dir, client=client, progress=False)
                t0 = time.perf_counter()
                run_study(study, Path(tmp) / "runs", fmu_dir, client=client, progress=False)
                out[workers] = runs / (time.perf_counter() - t0)
        finally:
            client.close()
            cluster.close()
    return {"runs": runs, "t_end_s": t_end_s, "sweep_runs_per_s_1": out[1],
            "sweep_runs_per_s_2": out[2], "sweep_speedup_2_over_1": out[2] / out[1]}


def loop_sections(t_end_s: float = 0.3, repeats: int = 5, fmu_dir: Path = FMU_DIR) -> Dict:
    """Where a loose-coupling step of the benchmark run goes: ``Master.run`` with its timing
    hook (the steppers, each coupling pass in its order, the monitor), with the direct loop
    (c) run beside it. Median us per step of each part over the repeats (a timer costs about
    0.05 us)."""
    from controller.estimators import FULL_FILE, FuzzyInertia
    from controller.law import ControllerConfig, Mode

    from ..experiment.direct import run_direct
    from ..experiment.disturbances import TipPulse
    from ..experiment.runner import TrackingMonitor, build_master
    from ..experiment.scenario import Scenario

    scenario = Scenario(**BENCH_SCENARIO, coupling="loose", t_end_s=t_end_s)
    h, n = scenario.step_s, int(round(t_end_s / scenario.step_s))
    estimator = FuzzyInertia.from_file(FULL_FILE)
    config = ControllerConfig(mode=Mode.AFCAFL_FULL)
    clock = time.perf_counter
    rounds: List[Dict[str, float]] = []
    for _ in range(repeats):
        parts: Dict[str, float] = {}
        with build_master(scenario, fmu_dir) as master:
            result = master.run(h, t_end_s, monitor=TrackingMonitor(), timing=parts)
        # the loop's wall time less initialization (RunResult: wall_s includes it)
        parts["the rest of the loop"] = result.wall_s - result.init_s - sum(parts.values())
        t0 = clock()
        run_direct(config, estimator, TipPulse(), h_s=h, t_end_s=t_end_s)
        parts["(c) the direct loop, whole step"] = clock() - t0
        rounds.append({k: v / n * 1e6 for k, v in parts.items()})
    return {k: statistics.median(r[k] for r in rounds) for k in rounds[0]}


def profile(coupling: str = "loose", t_end_s: float = 0.3, fmu_dir: Path = FMU_DIR) -> str:
    """pyinstrument's text profile of the benchmark run through the FMUs (where time goes)."""
    try:
        from pyinstrument import Profiler
    except ImportError:
        raise RuntimeError("profiling needs pyinstrument: .venv/bin/pip install pyinstrument")
    from ..experiment.runner import run_scenario
    from ..experiment.scenario import Scenario
    scenario = Scenario(**BENCH_SCENARIO, coupling=coupling, t_end_s=t_end_s)
    run_scenario(scenario, fmu_dir)  # warm: FMUs extracted and imported before profiling
    profiler = Profiler(interval=0.0005)
    profiler.start()
    run_scenario(scenario, fmu_dir)
    profiler.stop()
    return profiler.output_text(unicode=True, color=False, show_all=False)


def write_json(figures: Dict[str, object], path: Path = BENCH_JSON) -> Path:
    """Merge figures into bench.json (medians as plain numbers)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = json.loads(path.read_text()) if path.exists() else {}
    doc.update(figures)
    path.write_text(json.dumps(doc, indent=2))
    return path
