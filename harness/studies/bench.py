"""Benchmarks that print figures (no timed assertions anywhere in the tests).

Every speed is reported with the baseline it is compared with, measured in the same
invocation: machines are shared and noisy, so ratios travel better than microseconds.
Medians and spreads over repeats; the medians also go to results/bench.json.

Keys are added, never renamed. Among them (F: the flavour of the FMUs, python or standalone):
``ratio_study_python_loop_c_loop_F`` with ``study_python_loop_s_F``, ``study_c_loop_s_F``,
``study_runs_timed_F`` and ``study_same_results_F`` (``--study``: 16 runs of the
paper-conditions study on both loops); ``instructions_per_step`` (a table by case) and
``ratio_instructions_CASE_c_direct`` (``--instructions``, callgrind); ``campaign_cpu_s_F``
(CPU seconds of the campaign by part) and ``campaign_cpu_fixed_fraction_F`` (``--campaign``:
everything but the runs, as a fraction of the CPU seconds); ``campaign_runs_critical_path_s_F``
and ``campaign_wall_fixed_fraction_critical_path_F`` (the wall time the runs alone need on the
campaign's workers, and the rest as a fraction of the campaign's wall time);
``pair_instructions_per_step`` and ``ratio_instructions_master_pair_libcosim_pair``
(``--instructions``: the pair benchmark's masters by callgrind).
"""
from __future__ import annotations

import contextlib
import functools
import json
import statistics
import time
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from plant import PAPER_ARM, Inputs
from plant.integrate import advance
from plant.kinematics import start_configuration

from ..engine.fmu import Instance
from ..experiment.flavours import DEFAULT_FLAVOUR, FLAVOURS, fmu_paths
from ..experiment.runner import FMU_DIR, machine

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
               fmu_dir: Path = FMU_DIR, fmus: str = DEFAULT_FLAVOUR) -> Dict[str, dict]:
    """Cost of one plant step of h_s: through the FMU with fmpy's doStep (what any fmpy
    host pays), with the master's stepper, and the library called directly."""
    u = Inputs(current=(0.3, -0.2, 0.1))
    q0 = tuple(start_configuration().tolist())

    def library():
        q, qd = q0, (0.0, 0.0, 0.0)
        for _ in range(steps):
            q, qd = advance(PAPER_ARM, q, qd, u, h_s)
        return steps

    with Instance(fmu_paths(fmus, fmu_dir)[0], "bench") as arm:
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


def flavour_case(flavour: str, coupling: str) -> str:
    """The closed-loop case of a flavour of the FMUs and a coupling: the python ones keep
    their names of before (strong, loose), the others are prefixed (standalone_loose)."""
    return coupling if flavour == DEFAULT_FLAVOUR else f"{flavour}_{coupling}"


def python_loop_case(case: str) -> str:
    """The case of the same run on the master's Python stepping loop (the reference, and the
    loop of every figure before the C loop)."""
    return f"{case}_python_loop"


def _through_fmus(coupling: str, flavour: str, t_end_s: float, fmu_dir: Path,
                  loop: str = "c"):
    """A benchmark case: the bench scenario on the master's ``loop`` (steps, loop s, setup
    s)."""
    from ..experiment.runner import run_scenario
    from ..experiment.scenario import Scenario
    scenario = Scenario(**BENCH_SCENARIO, coupling=coupling, t_end_s=t_end_s, fmus=flavour)

    def run():
        t0 = time.perf_counter()
        result = run_scenario(scenario, fmu_dir, loop=loop)[0]
        total = time.perf_counter() - t0
        if result.loop != loop:
            raise RuntimeError(f"the {loop} loop was asked for, the {result.loop} loop ran: "
                               f"{result.why_python}")
        loop_s = result.wall_s - result.init_s
        return result.steps, loop_s, total - loop_s
    return run


def arm_start_values(scenario) -> Dict[str, object]:
    """AfcaflArm.fmu's parameters for a scenario: its controller, plant, start and circle."""
    from controller.law import Mode

    from ..experiment.runner import start_parameters
    traj = scenario.make_trajectory()
    return {"mode": Mode.from_label(scenario.mode).value,
            **dict(scenario.controller_parameters), **dict(scenario.plant_parameters),
            **start_parameters(scenario), "center[1]": traj.center_m[0],
            "center[2]": traj.center_m[1], "radius": traj.radius_m, "speed": traj.speed_m_s}


def _arm_alone(t_end_s: float, fmu_dir: Path):
    """A benchmark case: AfcaflArm.fmu (the bench scenario's loop solved inside one FMU) alone
    on the master's C loop: its doSteps and the recording of the tip, what a plain C host
    does (no connections, no sources, no monitor; its disturbance inputs left at 0)."""
    from fmus.standalone import STANDALONE_LOOP_FMU, STANDALONE_SUBDIR

    from ..engine.master import Component, Coupling, Master
    from ..experiment.scenario import Scenario
    scenario = Scenario(**BENCH_SCENARIO, coupling="strong", t_end_s=t_end_s,
                        fmus="standalone")
    arm = Component("arm", str(Path(fmu_dir) / STANDALONE_SUBDIR / STANDALONE_LOOP_FMU),
                    arm_start_values(scenario))

    def run():
        t0 = time.perf_counter()
        with Master([arm], [], (), Coupling("loose")) as master:
            result = master.run(scenario.step_s, t_end_s, ["arm.x", "arm.y"],
                                scenario.record_every)
        total = time.perf_counter() - t0
        if result.diverged or result.loop != "c":
            raise RuntimeError(f"AfcaflArm alone: {result.reason or result.why_python}")
        loop_s = result.wall_s - result.init_s
        return result.steps, loop_s, total - loop_s
    return run


def _direct(coupling: str, t_end_s: float, compiled: bool = True):
    """A benchmark case: the libraries in one Python loop (the fuzzy evaluator is always
    compiled; ``compiled`` = False runs the plant's Python definition)."""
    from controller.estimators import FULL_FILE, FuzzyInertia
    from controller.law import ControllerConfig, Mode
    from plant.integrate import python_definition

    from ..experiment.direct import run_direct
    from ..experiment.disturbances import TipPulse
    estimator = FuzzyInertia.from_file(FULL_FILE)
    config = ControllerConfig(mode=Mode.AFCAFL_FULL)

    def run():
        with contextlib.nullcontext() if compiled else python_definition():
            t0 = time.perf_counter()
            n = len(run_direct(config, estimator, TipPulse(), h_s=BENCH_SCENARIO["step_s"],
                               t_end_s=t_end_s, coupling=coupling).t) - 1
            return n, time.perf_counter() - t0, 0.0
    return run


def _c_direct(t_end_s: float):
    """A benchmark case: the standalone FMUs' kernels in one C loop, loose (c_direct.py)."""
    from ..experiment.scenario import Scenario
    from . import c_direct as c_loop
    c_loop.library()  # compiled before the timing
    scenario = Scenario(**BENCH_SCENARIO, coupling="loose", t_end_s=t_end_s)

    def run():
        r = c_loop.run(scenario)
        return r.points - 1, r.seconds, 0.0
    return run


def _interleaved(cases: Dict[str, Callable], repeats: int, steps: int):
    """Per-step seconds and setup seconds of each case, the cases interleaved repeat by
    repeat, so that a noisy moment of the machine hits every case alike."""
    samples = {name: [] for name in cases}
    setups = {name: [] for name in cases}
    for _ in range(repeats):
        for name, fn in cases.items():
            n, loop_s, setup_s = fn()
            if n != steps:
                raise RuntimeError(f"benchmark run {name} stopped after {n} of {steps} steps")
            samples[name].append(loop_s / steps)
            setups[name].append(setup_s)
    return samples, setups


def _loop_ratios(samples: Dict[str, List[float]], flavours) -> Dict[str, Dict[str, float]]:
    def paired(a: str, b: str) -> Dict[str, float]:
        """a/b in each repeat (the cases of a repeat ran within seconds of each other, so
        a slow moment of the machine mostly cancels), median and spread over the repeats."""
        return _stats([x / y for x, y in zip(samples[a], samples[b])], 1.0)
    ratios = {"kernels_speedup": paired("direct_python", "direct")}
    if DEFAULT_FLAVOUR in flavours:
        ratios.update({"strong_over_direct": paired("strong", "direct"),
                       "strong_over_direct_strong": paired("strong", "direct_strong"),
                       "loose_over_direct": paired("loose", "direct")})
    py = python_loop_case
    for f in flavours:
        for c in ("strong", "loose"):  # what the C loop buys: the Python loop over it
            case = flavour_case(f, c)
            if py(case) in samples:
                ratios[f"{py(case)}_over_c_loop"] = paired(py(case), case)
        if f != DEFAULT_FLAVOUR:  # the targets of the other flavour: against C, against python
            loose, strong = flavour_case(f, "loose"), flavour_case(f, "strong")
            for old in ("", "_python_loop"):  # the C loop's figure, then the Python loop's
                ratios[f"{f}_loose{old}_over_c_direct"] = paired(loose + old, "c_direct")
                if DEFAULT_FLAVOUR in flavours:
                    ratios[f"loose{old}_over_{f}_loose{old}"] = paired("loose" + old, loose + old)
                if "arm_alone" in samples:
                    ratios[f"{f}_strong{old}_over_arm_alone"] = paired(strong + old, "arm_alone")
    return ratios


def closed_loop(t_end_s: float = 0.3, repeats: int = 5, fmu_dir: Path = FMU_DIR,
                flavours=(DEFAULT_FLAVOUR,)) -> Dict:
    """(a) FMUs + master, strong; (b) the same, loose, for each flavour of the FMUs in
    ``flavours`` (cases ``strong``, ``loose`` for python, ``standalone_strong`` ...); (c) the
    libraries in one loop, with the compiled kernels as the FMUs use them (and, for what the
    kernels buy, once more with the Python definitions); ``c_direct``: the plain-C kernels of
    the standalone FMUs in one C loop, loose (c_direct.py). Every case through the FMUs runs
    on the master's C loop (its name) and on its Python loop (``python_loop_case``: the
    figures of before); ``arm_alone``: AfcaflArm.fmu alone on the C loop (with a standalone
    flavour). Ratios are the medians of the per-repeat ratios.

    Per step is the stepping loop (every communication point, recording and monitoring
    included); what a run costs before its first step (instantiating the FMUs, parameters,
    initialization) is reported apart, per run, as ``setup_ms``, and with it spread over the
    run's steps as ``us_per_step_with_setup``. The direct loop has no setup to speak of."""
    steps = int(round(t_end_s / BENCH_SCENARIO["step_s"]))
    cases = {}
    for f in flavours:
        for c in ("strong", "loose"):
            cases[flavour_case(f, c)] = _through_fmus(c, f, t_end_s, fmu_dir)
            cases[python_loop_case(flavour_case(f, c))] = _through_fmus(c, f, t_end_s, fmu_dir,
                                                                        "python")
    if any(f != DEFAULT_FLAVOUR for f in flavours):
        cases["arm_alone"] = _arm_alone(t_end_s, fmu_dir)
    fmu_cases = list(cases)
    cases.update({"direct": _direct("loose", t_end_s), "direct_strong": _direct("strong", t_end_s),
                  "direct_python": _direct("loose", t_end_s, compiled=False),
                  "c_direct": _c_direct(t_end_s)})
    samples, setups = _interleaved(cases, repeats, steps)
    med = {k: statistics.median(v) for k, v in samples.items()}
    setup = {k: statistics.median(v) for k, v in setups.items()}
    ratios = _loop_ratios(samples, flavours)
    overhead = {}
    if DEFAULT_FLAVOUR in flavours:
        overhead = {"loose": (med["loose"] - med["direct"]) * 1e6,
                    "strong": (med["strong"] - med["direct_strong"]) * 1e6}
    return {"steps": steps, "step_s": BENCH_SCENARIO["step_s"], "flavours": list(flavours),
            "us_per_step": {k: _stats(v) for k, v in samples.items()},
            "setup_ms": {k: _stats(v, 1e3) for k, v in setups.items() if k in fmu_cases},
            "us_per_step_with_setup": {k: (med[k] + setup[k] / steps) * 1e6 for k in fmu_cases},
            "rtf": {k: BENCH_SCENARIO["step_s"] / v for k, v in med.items()},
            "overhead_us": overhead,
            "ratios": ratios, **{k: v["median"] for k, v in ratios.items()}}


def imports_s(with_cpu: bool = False):
    """What `afcafl campaign` spends before its first line of work: a new interpreter
    importing the CLI and the campaign (a process of its own, as the command is): its wall
    seconds, and with ``with_cpu`` (wall, CPU seconds)."""
    import subprocess
    import sys

    from .campaign import _children_cpu
    t0, c0 = time.perf_counter(), _children_cpu()
    subprocess.run([sys.executable, "-c", "import harness.cli, harness.studies.campaign"],
                   check=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    return (wall, cpu) if with_cpu else wall


def cpu_split(imports_cpu: float, campaign_cpu: Dict[str, Optional[float]]) -> Dict:
    """A campaign's CPU seconds by part (run_campaign's ``cpu_s``, the interpreter and
    imports first), the total, and the fixed costs (everything but the runs) as a fraction."""
    parts = {"interpreter and imports": imports_cpu,
             **{k: v for k, v in campaign_cpu.items() if v is not None}}
    total = sum(parts.values())
    return {"parts": parts, "total": total, "fixed_fraction": 1 - parts["runs"] / total}


def critical_path_s(walls: List[float], workers: int) -> float:
    """The wall time of runs taking ``walls`` seconds each on ``workers`` workers, started in
    their order as workers free up (as the campaign's pool starts them), with nothing else
    to run: the part of a campaign's wall time its runs alone need."""
    import heapq
    free = [0.0] * max(1, workers)
    for wall in walls:
        heapq.heappush(free, heapq.heappop(free) + wall)
    return max(free)


def campaign_wall(fmu_dir: Path = FMU_DIR, fmus: str = DEFAULT_FLAVOUR) -> Dict:
    """(e) The full paper campaign on all cores on the FMUs of flavour ``fmus``, written to
    a scratch folder, and where its time goes: the interpreter and imports (measured in a
    process of their own), the cluster's start, the runs (with what of the report runs beside
    them), what is left after the last run (the report), as parts of the whole."""
    import tempfile

    from .campaign import paper_scenarios, run_campaign
    meta, scenarios = paper_scenarios(fmus=fmus)
    start, start_cpu = imports_s(with_cpu=True)
    with tempfile.TemporaryDirectory(prefix="afcafl_bench_") as out:
        t0 = time.perf_counter()
        summary = run_campaign(scenarios, Path(out), fmu_dir, meta=meta, progress=False)
        total = time.perf_counter() - t0 + start
    runs_s = summary["wall_s"] - summary["startup_s"]
    fixed = start + summary["startup_s"] + summary["report_s"]
    path = critical_path_s([r["wall_s"] for r in summary["runs"]], summary["workers"])
    return {"campaign_wall_s": total, "campaign_runs_wall_s": summary["wall_s"],
            "runs_critical_path_s": path, "fixed_fraction_critical_path": 1 - path / total,
            "split_s": {"interpreter and imports": start, "cluster start": summary["startup_s"],
                        "runs (the report's figures beside them)": runs_s,
                        **{f"after the last run: {k}": v
                           for k, v in summary["after_runs_s"].items()}},
            "fixed_fraction": fixed / total, "cpu_s": cpu_split(start_cpu, summary["cpu_s"]),
            "loops": sorted({r.get("loop", "") for r in summary["runs"]}),
            "workers": summary["workers"], "runs": len(summary["runs"]), "fmus": fmus,
            "diverged": sum(bool(r["diverged"]) for r in summary["runs"])}


def campaign_wall_fresh(fmu_dir: Path = FMU_DIR, fmus: str = DEFAULT_FLAVOUR) -> Dict:
    """``campaign_wall`` in a new interpreter of its own, as `afcafl campaign` runs: a campaign
    run after another in the same process found the report's imports (matplotlib) done,
    and its fixed costs looked smaller than they are."""
    import concurrent.futures
    import multiprocessing
    with concurrent.futures.ProcessPoolExecutor(
            1, mp_context=multiprocessing.get_context("spawn")) as fresh:
        return fresh.submit(campaign_wall, fmu_dir, fmus).result()


#: The pair alone: AFCAFL with the full fuzzy IN regulating the arm at the circle's start
#: point, the reference set as the controller's start values (no sources), loose, 0.1 ms
PAIR_MODE = "afcafl_full"
PAIR_STEP_S = 1e-4

def pair_start() -> Dict[str, object]:
    """The controller's start values of the pair: mode, and the reference held at the
    circle's start point (no velocity, no acceleration)."""
    from controller.law import Mode
    from controller.trajectory import Circle
    ref = Circle().at(0.0)
    return {"mode": Mode.from_label(PAIR_MODE).value, "x_ref": ref.x, "y_ref": ref.y,
            "xd_ref": 0.0, "yd_ref": 0.0, "xdd_ref": 0.0, "ydd_ref": 0.0}


def master_pair_run(steps: int, fmu_dir: Path = FMU_DIR, fmus: str = "standalone",
                    loop: str = "c") -> Dict:
    """The pair on our master's ``loop``, loose (Gauss-Seidel, controller then plant), nothing
    recorded or monitored: the stepping loop's wall time (initialization apart)."""
    from ..engine.master import Component, Connection, Coupling, Master
    plant, controller = fmu_paths(fmus, fmu_dir)
    connections = [Connection(f"plant.{s}[{i}]", f"controller.{s}[{i}]")
                   for s in ("q", "qd", "qdd", "tau") for i in (1, 2, 3)]
    connections += [Connection(f"controller.I[{i}]", f"plant.I[{i}]") for i in (1, 2, 3)]
    components = [Component("plant", str(plant)), Component("controller", str(controller),
                                                               pair_start())]
    with Master(components, connections, [], Coupling("loose", ("controller", "plant"))) as m:
        result = m.run(PAIR_STEP_S, steps * PAIR_STEP_S, ["plant.x", "plant.y"], steps,
                       loop=loop)
    if result.diverged:
        raise RuntimeError(f"the pair on the master diverged: {result.reason}")
    tip = [float(result.data["plant.x"][-1]), float(result.data["plant.y"][-1])]
    # the loop of `steps` steps, initialization apart (as libcosim's is)
    return {"wall_s": result.wall_s - result.init_s, "steps": steps, "tip": tip}


def libcosim_pair_run(steps: int, fmu_dir: Path = FMU_DIR, fmus: str = "standalone") -> Dict:
    """The pair on libcosim (its fixed-step algorithm, harness/engine/libcosim.py): the wall
    and CPU time of ``steps`` steps after a first one (with the initialization)."""
    from ..engine import libcosim
    plant, controller = fmu_paths(fmus, fmu_dir)
    try:
        r = libcosim.pair(str(plant), str(controller), PAIR_STEP_S, steps, pair_start(),
                          warmup=1, timeout=600)
    except libcosim.LibcosimError as e:
        raise RuntimeError(f"the pair benchmark: {e}") from None
    if not r["ok"]:
        raise RuntimeError("libcosim pair run: a step failed")
    return {**r, "tip": r["final"]}


def pair(steps: int = 3000, repeats: int = 5, fmu_dir: Path = FMU_DIR,
         fmus: str = "standalone") -> Dict:
    """The pair alone (no sources, loose, 0.1 ms) on our master (its C loop and its Python
    loop) and on libcosim, interleaved repeat by repeat: us per step, the paired ratios
    master / libcosim, libcosim's CPU time (its algorithm may step the FMUs on worker threads)
    and the final tips."""
    samples: Dict[str, List[float]] = {"master_pair": [], "master_pair_python_loop": [],
                                       "libcosim_pair": []}
    cpu, tips = [], {}
    for _ in range(repeats):
        m = master_pair_run(steps, fmu_dir, fmus)
        mp = master_pair_run(steps, fmu_dir, fmus, loop="python")
        lc = libcosim_pair_run(steps, fmu_dir, fmus)
        samples["master_pair"].append(m["wall_s"] / m["steps"])
        samples["master_pair_python_loop"].append(mp["wall_s"] / mp["steps"])
        samples["libcosim_pair"].append(lc["wall_s"] / lc["steps"])
        cpu.append(lc["cpu_s"] / lc["steps"])
        tips = {"master_pair": m["tip"], "master_pair_python_loop": mp["tip"],
                "libcosim_pair": lc["tip"]}

    def over_libcosim(case):
        return _stats([a / b for a, b in zip(samples[case], samples["libcosim_pair"])], 1.0)
    return {"steps": steps, "step_s": PAIR_STEP_S, "fmus": fmus,
            "us_per_step": {k: _stats(v) for k, v in samples.items()},
            "libcosim_cpu_us_per_step": _stats(cpu),
            "master_over_libcosim": over_libcosim("master_pair"),
            "master_python_loop_over_libcosim": over_libcosim("master_pair_python_loop"),
            "tip_m": tips}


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


def sweep_throughput(runs: int = 16, t_end_s: float = 0.2, fmu_dir: Path = FMU_DIR,
                     fmus: str = DEFAULT_FLAVOUR) -> Dict:
    """Runs per second of a small study with 1 and with 2 local dask workers, measured in
    the same call. Each cluster is warmed up (one run per worker: FMUs extracted,
    instances made) before the timed batch."""
    import tempfile

    from ..experiment.scenario import Scenario
    from .executor import make_client
    from .sweep import Study, run_study

    base = Scenario(**BENCH_SCENARIO, coupling="loose", t_end_s=t_end_s, record_every=100,
                    fmus=fmus)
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


#: The paper-conditions study's runs the bench times: every 17th of its 256 (16 runs; with
#: the disturbance innermost and the five binary axes outside it, the stride steps the low four
#: index bits and the high four by one each, so every level of every axis is in 8 of the 16)
STUDY_STRIDE = 17
#: What differs between two runs of one spec besides its results (times, the process)
STUDY_TIMING_COLUMNS = ("wall_s", "run_wall_s", "worker", "loop")


def study_subset(stride: int = STUDY_STRIDE, fmus: str = DEFAULT_FLAVOUR,
                 t_end_s: Optional[float] = None):
    """The paper-conditions study (harness/studies/paper_conditions.toml) on the FMUs of
    flavour ``fmus`` and every ``stride``-th of its runs (RunSpecs, the study's numbers);
    ``t_end_s``: each run cut to that stop time (for a cheap test), else the study's."""
    from dataclasses import replace as _replace

    from .sweep import STUDIES, expand, load_study, with_flavour
    study = with_flavour(load_study(STUDIES / "paper_conditions.toml"), fmus)
    specs = expand(study)[::stride]
    if t_end_s is not None:
        specs = [_replace(s, scenario=_replace(s.scenario, t_end_s=t_end_s)) for s in specs]
    return study, specs


def study_loops(stride: int = STUDY_STRIDE, fmu_dir: Path = FMU_DIR,
                fmus: str = DEFAULT_FLAVOUR, t_end_s: Optional[float] = None) -> Dict:
    """The paper-conditions study's runs (``study_subset``) each on the master's Python loop
    and on its C loop, one after the other in this process (the order alternating run by run,
    instances pooled as on a sweep's worker, one untimed warm-up run first): the summed run
    walls of each loop (a run's whole cost: its setup, steps, metrics), their ratio, and
    whether every row's results are the same (``mismatches``: the runs where they are not)."""
    from dataclasses import replace as _replace

    from .sweep import expand, run_spec
    study, specs = study_subset(stride, fmus, t_end_s)
    warm = _replace(specs[0], scenario=_replace(specs[0].scenario,
                                                t_end_s=20 * specs[0].scenario.step_s))
    for loop in ("python", "c"):
        run_spec(warm, fmu_dir, study.metrics, loop=loop)
    walls = {"python": [], "c": []}
    mismatches, loops = [], set()
    for i, spec in enumerate(specs):
        rows = {}
        for loop in (("python", "c") if i % 2 == 0 else ("c", "python")):
            rows[loop] = run_spec(spec, fmu_dir, study.metrics, loop=loop)
            walls[loop].append(rows[loop]["run_wall_s"])
            loops.add(rows[loop].get("loop"))
        same = [{k: v for k, v in r.items() if k not in STUDY_TIMING_COLUMNS}
                for r in rows.values()]
        if same[0] != same[1] or rows["c"].get("loop") != "c":
            mismatches.append(spec.index)
    py, c = sum(walls["python"]), sum(walls["c"])
    return {"study": study.name, "fmus": fmus, "runs": len(specs), "of_runs": len(expand(study)),
            "stride": stride, "python_loop_s": py, "c_loop_s": c,
            "python_loop_over_c_loop": py / c,
            "per_run_ratio": _stats([a / b for a, b in zip(walls["python"], walls["c"])], 1.0),
            "mismatches": mismatches, "loops": sorted(str(x) for x in loops)}


#: The cases of ``instructions``: the standalone pair alone (``pair``), the bench scenario on
#: the standalone FMUs through the C loop, loose and strong, and its kernels in one C loop
INSTRUCTION_CASES = ("pair", "standalone_loose", "standalone_strong", "c_direct")


def run_case(case: str, steps: int, fmu_dir: Path = FMU_DIR) -> int:
    """One ``INSTRUCTION_CASES`` case for ``steps`` communication steps (what ``instructions``
    runs under callgrind); returns the steps done."""
    from ..experiment.scenario import Scenario
    t_end_s = steps * BENCH_SCENARIO["step_s"]
    if case == "c_direct":
        from . import c_direct as c_loop
        return c_loop.run(Scenario(**BENCH_SCENARIO, coupling="loose", t_end_s=t_end_s)).points - 1
    if case == "pair":
        return master_pair_run(steps, fmu_dir)["steps"]
    flavour, _, coupling = case.partition("_")
    return _through_fmus(coupling, flavour, t_end_s, fmu_dir)()[0]


def _callgrind_command(trace: Path, toggle: Optional[str] = None) -> List[str]:
    """valgrind's callgrind writing ``trace``, counting inside ``toggle`` only if given."""
    import shutil
    if shutil.which("valgrind") is None:
        raise RuntimeError("bench --instructions needs valgrind (apt-get install valgrind)")
    collect = ["--collect-atstart=no", f"--toggle-collect={toggle}"] if toggle else []
    return ["valgrind", "--tool=callgrind", f"--callgrind-out-file={trace}", *collect]


def _callgrind_counts(trace: Path) -> Dict[str, int]:
    """A callgrind trace's instructions (``total``) and, of them, those inside the FMUs' own
    fmi2* entry points (``in_fmus``: their inclusive counts, in the binaries the FMUs
    unpack)."""
    import re
    import subprocess
    total = int(re.search(r"^(?:summary|totals): (\d+)", trace.read_text(), re.M).group(1))
    table = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100",
                            str(trace)], capture_output=True, text=True, check=True).stdout
    # the layer's entry points never call each other: their inclusive counts add up without
    # counting anything twice
    in_fmus = sum(int(m.group(1).replace(",", "")) for m in re.finditer(
        r"^\s*([\d,]+) \([^)]*\)\s+\S*:fmi2[A-Z]\w* \[[^\]]*/binaries/[^\]]*\]", table,
        re.M))
    return {"total": total, "in_fmus": in_fmus}


#: The modules the counted children import before callgrind instruments them: importing them
#: costs the same at any step count (it cancels in ``_per_step``) and, instrumented, it was
#: most of each child's time (the counts inside the loop are the same either way)
COUNTED_IMPORTS = ("harness.studies.bench", "harness.engine.master", "harness.experiment.scenario",
                   "harness.studies.c_direct", "controller.law", "controller.trajectory")
#: the line a counted child prints once it has imported them, and the environment variable
#: naming the file whose creation tells it that callgrind now instruments it
READY_LINE = "afcafl-callgrind: imported"
FLAG_ENV = "AFCAFL_CALLGRIND_FLAG"
#: the line a counted child prints after each of its statements
DONE_LINE = "afcafl-callgrind: done"


def instrumented_from_here() -> None:
    """In a child started by ``_callgrind``: import ``COUNTED_IMPORTS``, say so, and wait
    (spinning: a process blocked in a system call would need vgdb to ptrace it) until the
    parent has turned callgrind's instrumentation on."""
    import importlib
    import os
    for name in COUNTED_IMPORTS:
        importlib.import_module(name)
    flag = Path(os.environ[FLAG_ENV])
    print(READY_LINE, flush=True)
    while not flag.exists():
        pass


def _callgrind(calls: Sequence[str], toggle: Optional[str] = None,
               timeout: float = 3600) -> List[Dict[str, int]]:
    """The Python statements ``calls`` run in turn under callgrind in one child interpreter,
    instrumented only once ``COUNTED_IMPORTS`` are imported (``--instr-atstart=no``, then
    ``callgrind_control -i on``): ``_callgrind_counts`` of each. Counted inside ``toggle``,
    callgrind dumps at each return from it (``--dump-after``): a statement's counts are those
    of the dumps it made. Without a toggle the whole process is counted, so one statement."""
    import os
    import subprocess
    import sys
    import tempfile
    if toggle is None and len(calls) != 1:
        raise ValueError("a process counted whole (no toggle) runs one statement")
    code = "\n".join(["from harness.studies.bench import instrumented_from_here",
                      "instrumented_from_here()",
                      *(f"{call}\nprint({DONE_LINE!r}, flush=True)" for call in calls)])
    with tempfile.TemporaryDirectory(prefix="afcafl_callgrind_") as tmp:
        trace, flag, log = (Path(tmp) / name for name in ("callgrind.out", "instrumented", "log"))
        dumps = [f"--dump-after={toggle}"] if toggle else []
        parts: List[List[Path]] = []  # each statement's dumps
        with open(log, "w") as err:
            child = subprocess.Popen([*_callgrind_command(trace, toggle), "--instr-atstart=no",
                                      *dumps, sys.executable, "-c", code],
                                     stdout=subprocess.PIPE, stderr=err, text=True,
                                     env={**os.environ, FLAG_ENV: str(flag)})
            try:
                ready = any(line.strip() == READY_LINE for line in child.stdout)
                if ready:
                    on = subprocess.run(["callgrind_control", "--instr=on", str(child.pid)],
                                        capture_output=True, text=True, timeout=300)
                    flag.touch()
                    if on.returncode != 0 or "OK" not in on.stdout:
                        said = (on.stdout + on.stderr).strip()[-200:]
                        raise RuntimeError("callgrind_control could not turn callgrind's "
                                           f"instrumentation on: {said}")
                    for line in child.stdout:
                        if line.strip() == DONE_LINE:  # its dumps are written by now
                            made = sorted(Path(tmp).glob("callgrind.out.*"),
                                          key=lambda path: int(path.suffix[1:]))
                            parts.append(made[sum(map(len, parts)):])
                child.wait(timeout=timeout)
            finally:
                if child.poll() is None:
                    child.kill()
                    child.wait()
        if child.returncode != 0 or not trace.exists() or len(parts) != len(calls):
            tail = (log.read_text().strip().splitlines() or [""])[-1]
            raise RuntimeError(f"callgrind on {calls[0][:60]!r} failed: {tail}")
        if not toggle:
            return [_callgrind_counts(trace)]
        counted = [[_callgrind_counts(path) for path in made] for made in parts]
        return [{key: sum(c[key] for c in dumps_of_one) for key in ("total", "in_fmus")}
                for dumps_of_one in counted]


def _per_step(counts: List[Dict[str, int]], steps) -> Dict[str, float]:
    """Instructions per step from the counts of two step counts (what comes before the first
    step cancels)."""
    return {k: (counts[1][k] - counts[0][k]) / (steps[1] - steps[0]) for k in counts[0]}


def instructions(cases=INSTRUCTION_CASES, steps=(200, 1200), fmu_dir: Path = FMU_DIR) -> Dict:
    """Instructions per communication step of each case, counted by valgrind's callgrind
    (repeatable on a loaded machine, where times are not): the case run for two step counts,
    the difference of the counts over the difference of the steps (what a run costs before
    its first step cancels). The FMU cases count inside the C loop (``afcafl_loop_run``)
    only, both runs in one process after a first one uncounted (what a process does once is
    then in neither: the pair's counts are those of a process a run); c_direct the whole
    process once imported (its loop is all that grows), each run in a process of its own."""
    out = {}
    for case in cases:
        code = ("from pathlib import Path; from harness.studies.bench import run_case; "
                "assert run_case({!r}, {}, Path({!r})) == {}")
        if case == "pair":  # the runs ``pair_instructions`` counts too: counted once
            counts = master_pair_counts(steps, fmu_dir)
        elif case == "c_direct":
            counts = [_callgrind([code.format(case, n, str(fmu_dir), n)])[0] for n in steps]
        else:
            counts = _callgrind([code.format(case, n, str(fmu_dir), n)
                                 for n in (steps[0], *steps)], "afcafl_loop_run")[1:]
        out[case] = _per_step(counts, steps)["total"]
    return out


def master_pair_counts(steps: Sequence[int], fmu_dir: Path = FMU_DIR) -> List[Dict[str, int]]:
    """``_callgrind_counts`` of the pair on our master for each of ``steps`` steps, inside its
    C loop: the runs in one process after a first one uncounted (counted once per process
    for the same ``steps`` and folder)."""
    return [dict(c) for c in _master_pair_counts(tuple(steps), Path(fmu_dir).resolve())]


@functools.lru_cache(maxsize=None)
def _master_pair_counts(steps: Tuple[int, ...], fmu_dir: Path) -> List[Dict[str, int]]:
    code = ("from pathlib import Path; from harness.studies.bench import master_pair_run; "
            "assert master_pair_run({0}, Path({1!r}))['steps'] == {0}")
    return _callgrind([code.format(n, str(fmu_dir)) for n in (steps[0], *steps)],
                      "afcafl_loop_run")[1:]


def libcosim_pair_counts(steps: int, fmu_dir: Path = FMU_DIR) -> Dict[str, int]:
    """``_callgrind_counts`` of the pair on libcosim for ``steps`` steps after its first: the
    whole driver process, its worker threads included."""
    import tempfile

    from ..engine import libcosim
    plant, controller = fmu_paths("standalone", fmu_dir)
    with tempfile.TemporaryDirectory(prefix="afcafl_callgrind_") as tmp:
        trace = Path(tmp) / "callgrind.out"
        r = libcosim.pair(str(plant), str(controller), PAIR_STEP_S, steps, pair_start(),
                          warmup=1, timeout=3600, wrapper=_callgrind_command(trace))
        if not r["ok"] or not trace.exists():
            raise RuntimeError(f"libcosim's pair under callgrind ({steps} steps) failed")
        return _callgrind_counts(trace)


def pair_instructions(steps=(200, 1200), fmu_dir: Path = FMU_DIR) -> Dict[str, float]:
    """The pair benchmark's two masters by instructions per step (callgrind, as
    ``instructions``): ours inside its C loop, libcosim's whole driver process (its worker
    threads included; the step counts' difference leaves its stepping alone), each with the
    part spent inside the FMUs' fmi2* calls: what a master without any overhead of its own
    would still cost (the floor of the ratio master / libcosim)."""
    m = _per_step(master_pair_counts(steps, fmu_dir), steps)
    lc = _per_step([libcosim_pair_counts(n, fmu_dir) for n in steps], steps)
    return {"master": m["total"], "master_in_fmus": m["in_fmus"],
            "master_own": m["total"] - m["in_fmus"], "libcosim": lc["total"],
            "libcosim_in_fmus": lc["in_fmus"], "libcosim_own": lc["total"] - lc["in_fmus"],
            "master_over_libcosim": m["total"] / lc["total"],
            "floor_over_libcosim": m["in_fmus"] / lc["total"]}


def loop_sections(t_end_s: float = 0.3, repeats: int = 5, fmu_dir: Path = FMU_DIR,
                  fmus: str = DEFAULT_FLAVOUR) -> Dict:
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

    scenario = Scenario(**BENCH_SCENARIO, coupling="loose", t_end_s=t_end_s, fmus=fmus)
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


def profile(coupling: str = "loose", t_end_s: float = 0.3, fmu_dir: Path = FMU_DIR,
            fmus: str = DEFAULT_FLAVOUR) -> str:
    """pyinstrument's text profile of the benchmark run through the FMUs (where time goes)."""
    try:
        from pyinstrument import Profiler
    except ImportError:
        raise RuntimeError("profiling needs pyinstrument: .venv/bin/pip install pyinstrument")
    from ..experiment.runner import run_scenario
    from ..experiment.scenario import Scenario
    scenario = Scenario(**BENCH_SCENARIO, coupling=coupling, t_end_s=t_end_s, fmus=fmus)
    run_scenario(scenario, fmu_dir)  # warm: FMUs extracted and imported before profiling
    profiler = Profiler(interval=0.0005)
    profiler.start()
    run_scenario(scenario, fmu_dir)
    profiler.stop()
    return profiler.output_text(unicode=True, color=False, show_all=False)


def write_json(figures: Dict[str, object], path: Path = BENCH_JSON) -> Path:
    """Merge figures into bench.json (medians as plain numbers; ``spread``: [min, max] of
    a figure over the repeats, merged key by key)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = json.loads(path.read_text()) if path.exists() else {}
    figures = dict(figures)
    spread = {**doc.get("spread", {}), **figures.pop("spread", {})}
    doc.update(figures)
    doc["machine"] = machine()  # of the latest figures merged in (docs/performance.md)
    if spread:
        doc["spread"] = spread
    path.write_text(json.dumps(doc, indent=2))
    return path


# --- the report of `afcafl bench` ------------------------------------------------------------

def beside_previous(figures: Dict[str, object], path: Path = BENCH_JSON) -> List[str]:
    """Each ratio and fraction measured now beside its value in ``path`` (the figures of an
    earlier `afcafl bench`, with when they were measured), before they are merged in."""
    previous = json.loads(path.read_text()) if path.exists() else {}
    keys = [k for k, v in figures.items() if isinstance(v, (int, float))
            and not isinstance(v, bool) and ("ratio" in k or "fraction" in k)
            and isinstance(previous.get(k), (int, float))]
    if not keys:
        return []
    when = previous.get("machine", {}).get("measured_at", "an earlier run")
    return [f"beside {path} (measured {when}):"] + [
        f"  {k}: {figures[k]:.3g} (was {previous[k]:.3g})" for k in keys]


def _target(name: str, value: float, met: bool, target: str) -> str:
    return f"  {name}: {value:.2f} (target {target}: {'met' if met else 'NOT MET'})"


def command(args) -> int:
    """`afcafl bench` (harness/cli.py's arguments): the figures printed with their targets,
    their medians merged into results/bench.json."""
    if args.profile:
        print(profile(args.profile, fmu_dir=args.fmu_dir, fmus=args.fmus))
        return 0
    if args.sections:
        _report_sections(args)
        return 0
    figures = {}
    if args.instructions:
        figures = _report_instructions(args)
        print("\n".join(beside_previous(figures)))
        print(f"written to {write_json(figures)}")
        return 0
    everything = not (args.plant or args.fuzzy or args.loop or args.campaign or args.sweep
                      or args.pair or args.study)
    for asked, part in ((args.loop, _report_loop), (args.pair, _report_pair),
                        (args.fuzzy, _report_fuzzy), (args.plant, _report_plant),
                        (args.study, _report_study)):
        if asked or everything:
            got = part(args)
            figures.setdefault("spread", {}).update(got.pop("spread", {}))
            figures.update(got)
    if args.campaign or everything:
        walls, fixed = {}, {}
        for flavour in FLAVOURS:  # both, one after the other, in this invocation
            c = campaign_wall_fresh(args.fmu_dir, flavour)
            walls[flavour], fixed[flavour] = c["campaign_wall_s"], c["fixed_fraction"]
            print(f"(e) the full paper campaign on the {flavour} FMUs ({'/'.join(c['loops'])} "
                  f"loop): {c['runs']} runs ({c['diverged']} diverged) in "
                  f"{c['campaign_wall_s']:.1f} s wall on {c['workers']} workers: "
                  + ", ".join(f"{k} {v:.1f} s" for k, v in c["split_s"].items())
                  + f"; fixed costs {100 * c['fixed_fraction']:.0f} %; the runs' critical "
                  f"path {c['runs_critical_path_s']:.1f} s, the rest "
                  f"{100 * c['fixed_fraction_critical_path']:.0f} % of the wall time")
            u = c["cpu_s"]
            print(f"    its CPU seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in
                                                      u["parts"].items())
                  + f"; total {u['total']:.1f}, fixed costs {100 * u['fixed_fraction']:.0f} %")
            figures[f"campaign_split_s_{flavour}"] = c["split_s"]
            figures[f"campaign_cpu_s_{flavour}"] = u["parts"]
            figures[f"campaign_cpu_fixed_fraction_{flavour}"] = u["fixed_fraction"]
            figures[f"campaign_runs_critical_path_s_{flavour}"] = c["runs_critical_path_s"]
            figures[f"campaign_wall_fixed_fraction_critical_path_{flavour}"] = \
                c["fixed_fraction_critical_path"]
        ratio = walls["python"] / walls["standalone"]
        print(_target("campaign python / standalone", ratio, ratio >= 4, ">= 4"))
        print(_target("standalone campaign's fixed costs (fraction)", fixed["standalone"],
                      fixed["standalone"] <= 0.25, "<= 0.25"))
        figures.update(campaign_wall_s=walls["python"],
                       campaign_wall_s_standalone=walls["standalone"],
                       ratio_campaign_python_standalone=ratio,
                       campaign_fixed_fraction_standalone=fixed["standalone"])
    if args.sweep or everything:
        w = sweep_throughput(fmu_dir=args.fmu_dir, fmus=args.fmus)
        print(f"sweep of {w['runs']} runs ({w['t_end_s']:g} s each) on dask: 1 worker "
              f"{w['sweep_runs_per_s_1']:.2f} runs/s, 2 workers {w['sweep_runs_per_s_2']:.2f} "
              f"runs/s, speed-up {w['sweep_speedup_2_over_1']:.2f}x")
        figures.update({k: w[k] for k in ("sweep_runs_per_s_1", "sweep_runs_per_s_2",
                                          "sweep_speedup_2_over_1")})
    print("\n".join(beside_previous(figures)))
    print(f"written to {write_json(figures)}")
    return 0


def _report_sections(args) -> None:
    parts = loop_sections(repeats=args.repeats, fmu_dir=args.fmu_dir, fmus=args.fmus)
    print(f"one loose-coupling step of the benchmark run on the {args.fmus} FMUs, by part "
          f"(median of {args.repeats} repeats, us per step):")
    direct = parts.pop("(c) the direct loop, whole step")
    for name, us in parts.items():
        print(f"  {name:55s} {us:6.2f}")
    print(f"  {'total':55s} {sum(parts.values()):6.2f}")
    print(f"  {'(c) the direct loop, whole step':55s} {direct:6.2f}")


def _report_loop(args) -> dict:
    """(a)-(c): the closed loop through the FMUs and in one loop; its figures."""
    figures = {}
    r = closed_loop(repeats=args.repeats, fmu_dir=args.fmu_dir, flavours=FLAVOURS)
    u = r["us_per_step"]
    print(f"pulse scenario, AFCAFL full fuzzy IN, {r['step_s'] * 1e3:g} ms step, "
          f"{r['steps']} steps, median [min-max] of {args.repeats} repeats:")
    for key, label in (("strong", "(a) FMUs + master, strong coupling"),
                       ("loose", "(b) FMUs + master, loose coupling "),
                       ("direct", "(c) libraries in one loop, loose  "),
                       ("direct_strong", "    libraries in one loop, strong "),
                       ("direct_python", "    (c) with the plant's Python definition"),
                       ("standalone_strong", "(a) standalone FMUs, strong coupling "),
                       ("standalone_loose", "(b) standalone FMUs, loose coupling  "),
                       ("c_direct", "    the standalone's C kernels in one C loop, loose"),
                       ("arm_alone", "    AfcaflArm.fmu alone on the C loop (a C host's work)"),
                       *((python_loop_case(k), f"    {k} on the master's Python loop")
                         for k in ("strong", "loose", "standalone_strong", "standalone_loose"))):
        print(f"  {label} {u[key]['median']:7.1f} us/step [{u[key]['min']:.1f}-"
              f"{u[key]['max']:.1f}]  real-time factor {r['rtf'][key]:.2f}")
    q = {k: f"{v['median']:.2f} [{v['min']:.2f}-{v['max']:.2f}]"
         for k, v in r["ratios"].items()}
    print(f"  ratios in each repeat, median [min-max]: (a)/(c) {q['strong_over_direct']} "
          f"(against the strong direct loop {q['strong_over_direct_strong']}), "
          f"(b)/(c) {q['loose_over_direct']}")
    o = r["overhead_us"]
    print(f"  FMI + master overhead per step: loose {o['loose']:.1f} us over (c), strong "
          f"{o['strong']:.1f} us over the strong direct loop; the compiled kernels make (c) "
          f"{r['kernels_speedup']:.2f}x faster than the Python definitions")
    su, w = r["setup_ms"], r["us_per_step_with_setup"]
    print(f"  before the first step, per run: strong {su['strong']['median']:.0f} ms, loose "
          f"{su['loose']['median']:.0f} ms (FMUs instantiated, initialized); spread over "
          f"these {r['steps']}-step runs: strong {w['strong']:.1f}, loose {w['loose']:.1f} "
          f"us/step")
    figures.update(setup_ms_strong=su["strong"]["median"],
                   setup_ms_loose=su["loose"]["median"],
                   us_per_step_with_setup_strong=w["strong"],
                   us_per_step_with_setup_loose=w["loose"])
    figures.update(us_per_step_strong=u["strong"]["median"],
                   us_per_step_loose=u["loose"]["median"],
                   us_per_step_direct=u["direct"]["median"],
                   us_per_step_direct_strong=u["direct_strong"]["median"],
                   rtf_strong=r["rtf"]["strong"], rtf_loose=r["rtf"]["loose"],
                   ratio_strong_direct=r["strong_over_direct"],
                   ratio_loose_direct=r["loose_over_direct"],
                   ratio_strong_direct_strong=r["strong_over_direct_strong"],
                   us_per_step_direct_python=u["direct_python"]["median"],
                   overhead_us_loose=o["loose"], overhead_us_strong=o["strong"],
                   kernels_speedup_direct=r["kernels_speedup"])
    sl, pl = r["ratios"]["standalone_loose_over_c_direct"], r["ratios"]["loose_over_standalone_loose"]
    print(f"  ratios in each repeat, median [min-max]: standalone loose / C loop "
          f"{sl['median']:.2f} [{sl['min']:.2f}-{sl['max']:.2f}], python loose / standalone "
          f"loose {pl['median']:.2f} [{pl['min']:.2f}-{pl['max']:.2f}]")
    old = {k: r["ratios"][k]["median"] for k in (
        "standalone_loose_python_loop_over_c_direct",
        "loose_python_loop_over_standalone_loose_python_loop",
        "standalone_strong_python_loop_over_arm_alone")}
    sa = r["ratios"]["standalone_strong_over_arm_alone"]
    print(_target("standalone loose / C direct", sl["median"], sl["median"] <= 1.5, "<= 1.5")
          + f" [{sl['min']:.2f}-{sl['max']:.2f}]; on the Python loop "
          f"{old['standalone_loose_python_loop_over_c_direct']:.2f}")
    print(_target("python loose / standalone loose", pl["median"], pl["median"] >= 5, ">= 5")
          + f" [{pl['min']:.2f}-{pl['max']:.2f}]; on the Python loop "
          f"{old['loose_python_loop_over_standalone_loose_python_loop']:.2f}")
    print(_target("standalone strong / AfcaflArm alone", sa["median"], sa["median"] <= 2, "<= 2")
          + f" [{sa['min']:.2f}-{sa['max']:.2f}]; on the Python loop "
          f"{old['standalone_strong_python_loop_over_arm_alone']:.2f}")
    print("  the C loop's speed-up (Python loop / C loop, median of the repeats): " + ", ".join(
        f"{k} {r['ratios'][python_loop_case(k) + '_over_c_loop']['median']:.2f}"
        for k in ("strong", "loose", "standalone_strong", "standalone_loose")))
    figures.update(ratio_standalone_strong_arm_alone=sa["median"],
                   us_per_step_arm_alone=u["arm_alone"]["median"],
                   **{f"ratio_{k}": v for k, v in old.items()},
                   **{f"us_per_step_{python_loop_case(k)}":
                      u[python_loop_case(k)]["median"]
                      for k in ("strong", "loose", "standalone_strong", "standalone_loose")},
                   **{f"ratio_{python_loop_case(k)}_over_c_loop":
                      r["ratios"][python_loop_case(k) + "_over_c_loop"]["median"]
                      for k in ("strong", "loose", "standalone_strong", "standalone_loose")})
    figures.update(us_per_step_standalone_loose=u["standalone_loose"]["median"],
                   us_per_step_standalone_strong=u["standalone_strong"]["median"],
                   us_per_step_c_direct=u["c_direct"]["median"],
                   rtf_standalone_loose=r["rtf"]["standalone_loose"],
                   rtf_standalone_strong=r["rtf"]["standalone_strong"],
                   ratio_standalone_loose_c_direct=sl["median"],
                   ratio_loose_standalone_loose=pl["median"],
                   spread={k: [u[c]["min"], u[c]["max"]] for k, c in (
                       ("us_per_step_standalone_loose", "standalone_loose"),
                       ("us_per_step_standalone_strong", "standalone_strong"),
                       ("us_per_step_c_direct", "c_direct"))})
    figures["spread"].update(ratio_standalone_loose_c_direct=[sl["min"], sl["max"]],
                             ratio_loose_standalone_loose=[pl["min"], pl["max"]])
    return figures


def _report_pair(args) -> dict:
    """The standalone pair alone on our master and on libcosim; its figures."""
    r = pair(repeats=args.repeats, fmu_dir=args.fmu_dir)
    u, q = r["us_per_step"], r["master_over_libcosim"]
    print(f"the standalone pair alone (regulation, no sources, loose, {r['step_s'] * 1e3:g} ms, "
          f"{r['steps']} steps), median [min-max] of {args.repeats} repeats:")
    for key, label in (("master_pair", "our master, C loop     "),
                       ("master_pair_python_loop", "our master, Python loop"),
                       ("libcosim_pair", "libcosim               ")):
        print(f"  {label} {u[key]['median']:7.2f} us/step [{u[key]['min']:.2f}-"
              f"{u[key]['max']:.2f}]")
    c = r["libcosim_cpu_us_per_step"]
    print(f"  libcosim's CPU time {c['median']:.2f} us/step (its algorithm's worker threads); "
          f"final tips: master {r['tip_m']['master_pair']}, libcosim {r['tip_m']['libcosim_pair']}")
    qp = r["master_python_loop_over_libcosim"]
    print(_target("master pair / libcosim pair", q["median"], q["median"] <= 0.05, "<= 0.05")
          + f" [{q['min']:.2f}-{q['max']:.2f}]; on the Python loop {qp['median']:.2f} "
          f"[{qp['min']:.2f}-{qp['max']:.2f}]")
    return {"us_per_step_master_pair": u["master_pair"]["median"],
            "us_per_step_master_pair_python_loop": u["master_pair_python_loop"]["median"],
            "ratio_master_pair_python_loop_libcosim_pair": qp["median"],
            "us_per_step_libcosim_pair": u["libcosim_pair"]["median"],
            "ratio_master_pair_libcosim_pair": q["median"],
            "spread": {"us_per_step_master_pair": [u["master_pair"]["min"], u["master_pair"]["max"]],
                       "us_per_step_libcosim_pair": [u["libcosim_pair"]["min"],
                                                     u["libcosim_pair"]["max"]],
                       "ratio_master_pair_libcosim_pair": [q["min"], q["max"]]}}


def _report_instructions(args) -> dict:
    """Instructions per step under callgrind (not part of a plain `afcafl bench`: slow)."""
    r = instructions(fmu_dir=args.fmu_dir)
    print("instructions per communication step (callgrind, the bench scenario at "
          f"{BENCH_SCENARIO['step_s'] * 1e3:g} ms): " + ", ".join(f"{k} {v:,.0f}"
                                                             for k, v in r.items()))
    base = r["c_direct"]
    for case in ("pair", "standalone_loose", "standalone_strong"):
        print(f"  {case} / c_direct: {r[case] / base:.2f}")
    p = pair_instructions(fmu_dir=args.fmu_dir)
    print(f"the pair benchmark by instructions per step: our master {p['master']:,.0f} (in the "
          f"FMUs' fmi2 calls {p['master_in_fmus']:,.0f}, its own {p['master_own']:,.0f}), "
          f"libcosim {p['libcosim']:,.0f} (in the FMUs {p['libcosim_in_fmus']:,.0f}, its own "
          f"{p['libcosim_own']:,.0f})")
    print(_target("master pair / libcosim pair, instructions", p["master_over_libcosim"],
                  p["master_over_libcosim"] <= 0.05, "<= 0.05")
          + f"; a master of no cost of its own: {p['floor_over_libcosim']:.2f}")
    return {"instructions_per_step": r,
            **{f"ratio_instructions_{k}_c_direct": r[k] / base
               for k in ("pair", "standalone_loose", "standalone_strong")},
            "pair_instructions_per_step": p,
            "ratio_instructions_master_pair_libcosim_pair": p["master_over_libcosim"],
            "ratio_instructions_pair_floor_libcosim_pair": p["floor_over_libcosim"]}


def _report_study(args) -> dict:
    """The paper-conditions study's subset on both loops; its figures."""
    r = study_loops(fmu_dir=args.fmu_dir, fmus=args.fmus)
    q = r["per_run_ratio"]
    print(f"the {r['study']} study on the {r['fmus']} FMUs, {r['runs']} of its {r['of_runs']} "
          f"runs (every {r['stride']}th), each on both loops in this process: Python loop "
          f"{r['python_loop_s']:.1f} s, C loop {r['c_loop_s']:.1f} s; per run "
          f"{q['median']:.2f} [{q['min']:.2f}-{q['max']:.2f}]; "
          + ("the same results in every run" if not r["mismatches"] else
             f"DIFFERENT results in runs {r['mismatches']}"))
    ratio = r["python_loop_over_c_loop"]
    print(_target("paper-conditions study, Python loop / C loop", ratio, ratio >= 3, ">= 3"))
    f = r["fmus"]  # the keys of each flavour of the FMUs apart
    return {f"ratio_study_python_loop_c_loop_{f}": ratio,
            f"study_python_loop_s_{f}": r["python_loop_s"], f"study_c_loop_s_{f}": r["c_loop_s"],
            f"study_runs_timed_{f}": r["runs"], f"study_same_results_{f}": not r["mismatches"],
            "spread": {f"ratio_study_python_loop_c_loop_{f}": [q["min"], q["max"]]}}


def _report_fuzzy(args) -> dict:
    """(d): one fuzzy evaluation against skfuzzy; its figures."""
    figures = {}
    for name, b in fuzzy_evaluation().items():
        compiled = (f"compiled {b['compiled_us']:.2f} us per call, "
                    if "compiled_us" in b else "compiled: not built, ")
        print(f"(d) fuzzy {name} ({b['n']} inputs, median of {b['repeats']} rounds): "
              f"{compiled}numpy {b['numpy_us']:.1f} us; skfuzzy as shipped "
              f"{b['stock_us']:.0f} us ({b['ratio_stock']:.0f}x the {b['fast']}); "
              f"skfuzzy with its rule order cached {b['skfuzzy_us']:.0f} us "
              f"({b['ratio']:.0f}x); max difference from skfuzzy {b['max_abs_diff']:.1e} "
              f"abs, {b['max_rel_diff']:.1e} rel")
        figures[f"fuzzy_{name}"] = b
    b = figures["fuzzy_in_diagonal"]
    figures.update(fuzzy_us_fast=b["fast_us"], fuzzy_us_numpy=b["numpy_us"],
                   fuzzy_us_skfuzzy=b["stock_us"], fuzzy_us_skfuzzy_cached=b["skfuzzy_us"])
    return figures


def _report_plant(args) -> dict:
    """One plant step through the FMU, the master's stepper and the library; its figures."""
    figures = {}
    p = plant_step(fmu_dir=args.fmu_dir, fmus=args.fmus)
    fmu, fast, lib = (p["plant_fmu_step_us"], p["plant_stepper_step_us"],
                      p["plant_library_step_us"])
    print(f"plant, one {p['h_s'] * 1e3:g} ms step (RK4, 0.1 ms sub-steps): through the FMU "
          f"with fmpy's doStep {fmu['median']:.1f} us [{fmu['min']:.1f}-{fmu['max']:.1f}], "
          f"with the master's stepper {fast['median']:.1f} us [{fast['min']:.1f}-"
          f"{fast['max']:.1f}], library call {lib['median']:.1f} us [{lib['min']:.1f}-"
          f"{lib['max']:.1f}]; ratios to the library {p['plant_fmu_over_library']:.2f} and "
          f"{p['plant_stepper_over_library']:.2f}")
    figures.update(plant_fmu_step_1ms_us=fmu["median"],
                   plant_stepper_step_1ms_us=fast["median"],
                   plant_library_step_1ms_us=lib["median"])
    return figures
