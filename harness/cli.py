"""The ``afcafl`` command line: campaign, run, analyze, build (and more as they land)."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from controller import modes
from controller.rmac import DEFAULT_GAINS

from .engine.errors import BadInput
from .experiment.flavours import DEFAULT_FLAVOUR, FLAVOURS, RUN_FLAVOURS
from .experiment.runner import FMU_DIR

FMU_DIR_HELP = ("the build folder: the python FMUs, the standalone ones in its standalone/ "
                f"(default {FMU_DIR})")


def _add_flavour(p: argparse.ArgumentParser, default, what: str) -> None:
    p.add_argument("--fmus", choices=RUN_FLAVOURS, default=default,
                   help=f"which FMUs: python (pythonfmu), standalone (plain C) or fmi3 (the "
                   f"plain C ones as FMI 3.0 FMUs) ({what})")


def _positive_step(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}")
    if not 0 < v <= 0.1:
        raise argparse.ArgumentTypeError(f"the step must be in (0, 0.1] s, got {v:g}")
    return v


def check_runs(scenarios, fmu_dir, source: Path, what: str = "run") -> None:
    """Every run's plant and controller parameters against its FMUs, before any run: a
    BadInput naming the file (the line that sets the parameter), the run and the problem."""
    from .experiment.scenario import ScenarioError
    from .experiment.schema import check_fmu_parameters, line_of_key
    for s in scenarios:
        try:
            check_fmu_parameters(s, fmu_dir)
        except ScenarioError as e:
            key = str(e).partition(" ")[0].partition(":")[0].rpartition(".")[2]
            line = line_of_key(source, key)
            raise BadInput(f"{source}{f':{line}' if line else ''}: {what} "
                           f"{getattr(s, 'run_id', '')}: {e}") from None


def _count(text: str) -> int:
    """A whole number >= 1 (repeats, workers, passes, limits: 0 or less means nothing to do)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}")
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be 1 or more, got {v}")
    return v


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}")
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0 s, got {text}")
    return v


def cmd_campaign(args) -> int:
    from .studies.campaign import paper_scenarios, run_campaign
    meta, scenarios = paper_scenarios(args.scenarios, args.step, args.fmus)
    check_runs(scenarios, args.fmu_dir, args.scenarios)
    try:
        summary = run_campaign(scenarios, args.out, args.fmu_dir, args.workers, meta,
                               progress=not args.quiet)
    except Exception as e:  # nothing lost: the runs written stay, the missing ones named
        raise _campaign_stopped(e, scenarios, Path(args.out)) from e
    print(f"\n{len(summary['runs'])} runs in {summary['wall_s']:.1f} s; report: "
          f"{Path(args.out) / 'report.md'}")
    for t in summary["targets"]:
        print(f"  [{'met' if t['met'] else 'NOT MET'}] {t['target']}: {t['measured']}")
    from .studies import conditions
    found = summary.get("conditions")
    if found and found["top"]:
        best = found["top"][0]
        print(f"nearest the paper of {found['combinations']} conditions ({found['table']}): "
              + ", ".join(f"{k} = {v}" for k, v in best["values"].items()) + ": "
              + " / ".join("div" if v is None else f"{v:.3g}" for v in best["errors_mm"].values())
              + " mm against " + " / ".join(f"{v:g}" for v in found["paper_mm"].values())
              + f" mm, distance {best['distance']:.3f}")
    else:
        print(f"no conditions study result at {conditions.TABLE}: `{conditions.HOW_TO}` makes it")
    return 0


def _campaign_stopped(error: Exception, scenarios, out: Path) -> Exception:
    """The error of a campaign stopped after some runs, saying which runs are kept in
    OUT/runs (each written as it finished) and which are missing; of the same kind (bad
    input, a failed run) as the error."""
    from .engine.errors import RunFailed
    kept = [s.run_id for s in scenarios if (out / "runs" / s.run_id / "run.json").is_file()]
    missing = [s.run_id for s in scenarios if s.run_id not in kept]
    what = " ".join(str(error).split()) or type(error).__name__
    text = (f"the campaign stopped: {what}; kept {len(kept)} of {len(scenarios)} runs in "
            f"{out / 'runs'}" + (f"; missing: {', '.join(missing)}" if missing else
                                 "; no run is missing (summary.json and the report are)"))
    return BadInput(text) if isinstance(error, (BadInput, FileNotFoundError)) else RunFailed(text)


def _find(scenarios, scenario: str, controller: str, coupling):
    hits = [s for s in scenarios if s.scenario == scenario and s.controller == controller
            and (coupling is None or s.coupling == coupling)]
    if not hits:
        have = sorted({(s.scenario, s.controller, s.coupling) for s in scenarios})
        raise BadInput(f"no run {scenario}/{controller}/{coupling or '*'} in the campaign "
                       "file; it has: " + ", ".join("/".join(h) for h in have))
    return hits[0]


def cmd_run_ssp(args) -> int:
    """`afcafl run --ssp FILE`: the options of a scenario run that apply to an archive, the
    same summary and output folder; the others refused (before anything runs)."""
    from .experiment.runner import run_ssp
    refused = [(args.scenario is not None or args.controller is not None,
                "--scenario / --controller: --ssp runs the archive's parameter set "
                "(--parameter-set)"),
               (args.scenarios is not None, "--scenarios: the archive is the system"),
               (args.start is not None, "--start: the archive's parameter set gives the "
                "plant's start (q0, qd0)"),
               (args.fmus is not None, "--fmus: the archive's own FMUs run"),
               (args.fmu_dir is not None, "--fmu-dir: the archive's own FMUs run")]
    for given, why in refused:
        if given:
            raise BadInput(f"--ssp cannot take {why}")
    coupling = args.coupling or "loose"
    if args.gauss_seidel and coupling != "loose":
        raise BadInput("--gauss-seidel orders a loose coupling: not with --coupling strong")
    bar = _ProgressBar(args, "ssp")
    result, summary, system = run_ssp(
        args.ssp, args.parameter_set, args.step, args.t_end, coupling,
        jacobi=coupling == "loose" and not args.gauss_seidel,
        initial_passes=args.initial_passes, progress=bar.progress, settle_s=args.settle,
        out_dir=args.out)
    bar.close()
    print(json.dumps(summary.to_dict(), indent=2))
    print(f"results: {Path(args.out) / summary.run_id}")
    print(f"parameter set {system.parameter_set}; the archive has: "
          + ", ".join(system.parameter_sets))
    return 0


class _ProgressBar:
    """tqdm over a run's steps, off with --quiet. The bar starts at the first step (its total
    ``n + 1`` from that call): input refused before the run shows its one line alone."""

    def __init__(self, args, desc: str):
        self.desc, self.quiet = desc, args.quiet
        self.bar = None
        self.last = 0

    def progress(self, k, n):
        if self.bar is None:
            from tqdm import tqdm
            self.bar = tqdm(total=n + 1, desc=self.desc, unit="step", disable=self.quiet,
                            mininterval=0.5)
        if k - self.last >= 200 or k == n:
            self.bar.update(k + 1 - self.bar.n)
            self.last = k

    def close(self):
        if self.bar is not None:
            self.bar.close()


def cmd_run(args) -> int:
    from dataclasses import replace

    if args.ssp is not None:
        if args.interface != "cs":
            raise BadInput("--ssp runs the archive in Co-Simulation: not with --interface me")
        return cmd_run_ssp(args)
    for given, option in ((args.parameter_set is not None, "--parameter-set"),
                          (args.gauss_seidel, "--gauss-seidel"),
                          (args.initial_passes != 1, "--initial-passes")):
        if given:
            raise BadInput(f"{option} needs --ssp FILE")
    if args.scenario is None or args.controller is None:
        raise BadInput("--scenario and --controller are required (or --ssp FILE)")

    from .studies.campaign import paper_scenarios
    from .experiment.runner import run_scenario, save_run
    from .experiment.scenario import PAPER_CAMPAIGN
    source = args.scenarios or PAPER_CAMPAIGN
    fmu_dir = args.fmu_dir or FMU_DIR
    _, scenarios = paper_scenarios(source)
    s = _find(scenarios, args.scenario, args.controller, args.coupling)
    changes = {field: value for field, value in (
        ("step_s", args.step), ("t_end_s", args.t_end), ("start", args.start),
        ("settle_s", args.settle), ("fmus", args.fmus)) if value is not None}
    if args.interface == "me":
        return cmd_run_me(args, replace(s, **changes), fmu_dir)
    s = replace(s, **changes)  # together: settle_s is checked against the new t_end_s
    check_runs([s], fmu_dir, source)
    bar = _ProgressBar(args, s.run_id)
    result, summary = run_scenario(s, fmu_dir, bar.progress)
    bar.close()
    folder = save_run(Path(args.out), s, result, summary, fmu_dir)
    print(json.dumps(summary.to_dict(), indent=2))
    print(f"results: {folder}")
    return 0


def cmd_run_me(args, s, fmu_dir: Path) -> int:
    """`afcafl run --interface me`: the scenario on AfcaflArm's Model Exchange side (the
    standalone FMUs' folder); its summary, result.csv and run.json in OUT/<run_id>-me."""
    from dataclasses import replace
    from .experiment import model_exchange as me
    from .experiment.flavours import flavour_dir
    from .experiment.runner import write_result_csv
    if args.coupling == "loose":
        raise BadInput("--interface me solves the loop inside AfcaflArm (as --coupling "
                       "strong): not with --coupling loose")
    flavour = args.fmus or me.ME_FLAVOUR
    fmu = me.arm_fmu(flavour_dir(flavour, fmu_dir), flavour)
    s = replace(s, fmus=me.ME_FLAVOUR)
    rows, summary = me.run_model_exchange(s, fmu)
    folder = Path(args.out) / f"{s.run_id}-me"
    folder.mkdir(parents=True, exist_ok=True)
    write_result_csv(folder / "result.csv", rows)
    (folder / "run.json").write_text(json.dumps({"scenario": s.to_dict(), "summary": summary},
                                                indent=2, default=float))
    print(json.dumps(summary, indent=2))
    print(f"results: {folder}")
    return 0


def cmd_analyze(args) -> int:
    from .studies.analysis import analyse
    from .studies.report import estimators
    a = analyse(estimators(), args.kp, args.kd)
    print(f"sampled PD loop: loop gain up to {a.pd_gain_max:.4g}, stable for step < "
          f"{a.pd_limit_s * 1e3:.4g} ms (exact linearisation: < {a.exact_limit_s * 1e3:.4g} ms)")
    for name in a.rho_path:
        print(f"AFC loop, IN {name:8s}: rho(I - H^-1 IN) along the path "
              f"{a.rho_path[name][0]:.4g}-{a.rho_path[name][1]:.4g}, over the region "
              f"{a.rho_region[name][0]:.4g}-{a.rho_region[name][1]:.4g} -> "
              f"{'stable' if a.rho_path[name][1] < 1 else 'UNSTABLE'} when sampled")
    return 0


def cmd_bench(args) -> int:
    from .studies import bench
    return bench.command(args)


def cmd_sweep(args) -> int:
    from .studies.sweep import load_study, run_study
    from .studies.sweep_plot import plot_study
    study = load_study(args.study)
    if args.fmus is not None:
        from .studies.sweep import with_flavour
        study = with_flavour(study, args.fmus)
    from .studies.study import expand
    check_runs([r.scenario for r in expand(study)], args.fmu_dir, args.study, "study run")
    out = args.out or Path("results") / "sweeps" / study.name
    table = run_study(study, out, args.fmu_dir, args.scheduler, args.workers, args.resume,
                      progress=not args.quiet, limit=args.limit)
    plots = plot_study(study, table)
    print(f"table: {table}" + "".join(f"\nplot: {p}" for p in plots))
    from .studies import conditions
    if conditions.DISTURBANCE_AXIS in study.axes:  # a conditions study: nearest the paper
        print(conditions.ranking_text(conditions.rank_table(table)))
    return 0


def cmd_conditions(args) -> int:
    from .studies import conditions
    if not args.table.exists():
        raise BadInput(f"no study result at {args.table}: `{conditions.HOW_TO}` makes it")
    print(conditions.ranking_text(conditions.rank_table(args.table), args.top))
    return 0


def cmd_check(args) -> int:
    from .conformance.check import run_checks
    from .experiment.flavours import flavour_dir
    checks = []
    for flavour in (FLAVOURS if args.fmus == "all" else (args.fmus,)):
        print(f"--- the {flavour} FMUs", flush=True)
        checks += run_checks(flavour_dir(flavour, args.fmu_dir), args.native_runs,
                             report=lambda c: print(c.line(), flush=True))
    failed = [c for c in checks if not c.passed]
    skipped = sum(c.skipped for c in checks)
    print(f"\n{len(checks) - len(failed) - skipped} passed, {len(failed)} failed, "
          f"{skipped} skipped")
    return 1 if failed else 0


def cmd_build(args) -> int:
    from fmus.build import main as build_main
    return build_main(["--out", str(args.out)])


def _add_campaign(sub) -> None:
    """`afcafl campaign`: the paper campaign."""
    from .experiment.scenario import PAPER_CAMPAIGN
    c = sub.add_parser("campaign", help="run the paper campaign and write the report",
                       description="Run every scenario of a campaign file (default: the "
                       "paper's), the loop analysis, and write summary.json, plots and report.md.")
    c.add_argument("--scenarios", type=Path, default=PAPER_CAMPAIGN, help="campaign TOML file")
    c.add_argument("--step", type=_positive_step, default=None,
                   help="communication step (s) for every run (default: the file's, 1e-4)")
    c.add_argument("--out", type=Path, default=Path("results/paper"), help="output folder")
    c.add_argument("--workers", type=_count, default=None, help="processes (default: cores)")
    c.add_argument("--fmu-dir", type=Path, default=FMU_DIR, help=FMU_DIR_HELP)
    _add_flavour(c, None, "default: the file's, python")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=cmd_campaign)


def _add_run(sub) -> None:
    """`afcafl run`: one scenario."""
    from .experiment.scenario import PAPER_CAMPAIGN
    r = sub.add_parser("run", help="run one scenario of the campaign",
                       description="Run one disturbance/controller pair, e.g. "
                       "`afcafl run --scenario pulse --controller afcafl`.")
    r.add_argument("--scenario", default=None,
                   help="disturbance: none, torque, pulse, spring (required without --ssp)")
    r.add_argument("--controller", default=None,
                   help=f"controller entry: {modes.legend()} (required without --ssp)")
    r.add_argument("--coupling", choices=("strong", "loose"), default=None,
                   help="coupling (default: the first entry of that controller in the file)")
    r.add_argument("--step", type=_positive_step, default=None,
                   help="communication step (s); with --ssp default the one its SSD gives "
                        "(OMSimulator's or libcosim's annotation), else 1e-4")
    r.add_argument("--t-end", type=_finite, default=None, help="stop time (s)")
    r.add_argument("--start", choices=("rest", "on_path"), default=None,
                   help="start at rest on the path's start point (default) or on the path, "
                   "moving with the reference (no start transient)")
    r.add_argument("--settle", type=_finite, default=None,
                   help="settle time (s): the settled error is the max over t >= it (default 0.1)")
    r.add_argument("--scenarios", type=Path, default=None,
                   help=f"campaign TOML file (default {PAPER_CAMPAIGN})")
    r.add_argument("--out", type=Path, default=Path("results/runs"), help="output folder")
    r.add_argument("--fmu-dir", type=Path, default=None, help=FMU_DIR_HELP)
    _add_flavour(r, None, "default: the file's, python")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--ssp", type=Path, default=None,
                   help="run an SSP archive instead (fmus/build/AfcaflArm.ssp): its components, "
                   "connections and bound parameter set, loose Jacobi coupling by default")
    r.add_argument("--parameter-set", default=None,
                   help="with --ssp: the parameter set to apply (default: the bound one)")
    r.add_argument("--gauss-seidel", action="store_true",
                   help="with --ssp and loose coupling: Gauss-Seidel order instead of Jacobi")
    r.add_argument("--initial-passes", type=_count, default=1,
                   help="with --ssp: coupling passes at initialization (libcosim makes 5 for "
                   "this system: 5 reproduces its run)")
    r.add_argument("--interface", choices=("cs", "me"), default="cs",
                   help="cs: the plant and controller FMUs under our master (default); me: "
                   "the closed loop AfcaflArm.fmu's Model Exchange side, integrated by "
                   "FMPy's CVode (variable step; the controller sampled every --step), a "
                   "reference for the fixed-step runs (standalone FMUs)")
    r.set_defaults(func=cmd_run)


def _add_analyze(sub) -> None:
    """`afcafl analyze`: the loop analysis."""
    a = sub.add_parser("analyze", help="loop analysis: stability limits and spectral radii")
    a.add_argument("--kp", type=float, default=DEFAULT_GAINS.kp, help="Kp (1/s2)")
    a.add_argument("--kd", type=float, default=DEFAULT_GAINS.kd, help="Kd (1/s)")
    a.set_defaults(func=cmd_analyze)


def _add_bench(sub) -> None:
    """`afcafl bench`: the benchmarks."""
    k = sub.add_parser("bench", help="benchmarks: print figures, write results/bench.json",
                       description="Benchmarks measured in one invocation (no option: all). "
                       "Speeds are medians over repeats, with ratios to baselines of the same run.")
    k.add_argument("--loop", action="store_true",
                   help="(a)-(c): closed loop through the FMUs, strong and loose, and direct")
    k.add_argument("--fuzzy", action="store_true",
                   help="(d): one fuzzy evaluation, fast evaluator vs skfuzzy")
    k.add_argument("--campaign", action="store_true", help="(e): the full paper campaign")
    k.add_argument("--plant", action="store_true", help="one plant doStep, FMU vs library")
    k.add_argument("--sweep", action="store_true",
                   help="runs per second of a dask study with 1 and 2 local workers")
    k.add_argument("--pair", action="store_true",
                   help="the standalone pair alone, our master against libcosim")
    k.add_argument("--instructions", action="store_true",
                   help="instructions per step under valgrind's callgrind instead (slow)")
    k.add_argument("--study", action="store_true",
                   help="16 of the paper-conditions study's runs on the Python and the C loop")
    k.add_argument("--repeats", type=_count, default=5, help="repeats of each loop measurement")
    k.add_argument("--profile", choices=("strong", "loose"), default=None,
                   help="print a pyinstrument profile of the benchmark run instead")
    k.add_argument("--sections", action="store_true",
                   help="print what each part of a loose-coupling step costs instead")
    k.add_argument("--fmu-dir", type=Path, default=FMU_DIR, help=FMU_DIR_HELP)
    _add_flavour(k, DEFAULT_FLAVOUR, "of --profile, --sections, --plant, --sweep and --study; "
                 "--loop and --campaign measure both, --pair the standalone ones")
    k.set_defaults(func=cmd_bench)


def _add_sweep(sub) -> None:
    """`afcafl sweep`: a batch study."""
    w = sub.add_parser("sweep", help="a batch study (grid or Monte Carlo) on dask",
                       description="Run a study file's runs on a dask.distributed cluster (a "
                       "local one by default) and plot them. Rows go to OUT/runs.csv as runs "
                       "finish; --resume continues an interrupted study.")
    w.add_argument("study", type=Path, help="study TOML file (see harness/studies/)")
    w.add_argument("--out", type=Path, default=None, help="folder (default results/sweeps/NAME)")
    w.add_argument("--scheduler", default=None,
                   help="address of an existing dask scheduler, e.g. tcp://10.0.0.5:8786")
    w.add_argument("--workers", type=_count, default=None,
                   help="local worker processes (default: the cores); ignored with --scheduler")
    w.add_argument("--resume", action="store_true", help="continue the study in OUT")
    w.add_argument("--limit", type=_count, default=None, help="run at most this many new runs")
    w.add_argument("--fmu-dir", type=Path, default=FMU_DIR, help=FMU_DIR_HELP)
    _add_flavour(w, None, "every run; default: the study's, python")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.set_defaults(func=cmd_sweep)


def _add_conditions(sub) -> None:
    """`afcafl conditions`: ranking a conditions study."""
    cd = sub.add_parser("conditions", help="rank a conditions study's combinations by "
                        "their distance to the paper's max errors",
                        description="Read a finished (or partial) conditions study "
                        "(harness/studies/paper_conditions.toml) and print its combinations "
                        "nearest the paper's Table 2 first: the RMS of ln(ours / paper) over "
                        "the four disturbances.")
    cd.add_argument("table", type=Path, nargs="?",
                    default=Path("results/sweeps/paper_conditions/runs.csv"),
                    help="the study's runs.csv (default results/sweeps/paper_conditions/runs.csv)")
    cd.add_argument("--top", type=_count, default=10, help="how many combinations to print")
    cd.set_defaults(func=cmd_conditions)


def _add_check(sub) -> None:
    """`afcafl check`: the conformance suite."""
    ch = sub.add_parser("check", help="the FMI conformance suite on the built FMUs",
                        description="fmpy validation, model description completeness, call "
                        "sequence, FMU state round trips, cross-check references, a native C "
                        "host, libcosim (FMI Library) and, when built, the FMU Compliance Checker as "
                        "second importers; on both flavours of the FMUs.")
    ch.add_argument("--fmu-dir", type=Path, default=FMU_DIR, help=FMU_DIR_HELP)
    ch.add_argument("--native-runs", type=_count, default=10,
                    help="how many times the native host runs each FMU (teardown check)")
    ch.add_argument("--fmus", choices=FLAVOURS + ("all",), default="all",
                    help="which FMUs: python, standalone or all (default: all, one after the "
                    "other)")
    ch.set_defaults(func=cmd_check)


def _add_build(sub) -> None:
    """`afcafl build`: the FMU build."""
    b = sub.add_parser("build", help="build the FMUs (what `make fmus` runs)")
    b.add_argument("--out", type=Path, default=FMU_DIR, help="output folder")
    b.set_defaults(func=cmd_build)


class _Parser(argparse.ArgumentParser):
    """argparse's errors as one line (and where the help is), not the whole usage."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="afcafl", description="AFCAFL three-link arm: FMI 2.0 "
                                "co-simulation of active force control with a fuzzy IN.")
    p.add_argument("--debug", action="store_true",
                   help="show the full traceback of an error (anywhere on the command line)")
    sub = p.add_subparsers(dest="command", required=True)
    for add in (_add_campaign, _add_run, _add_analyze, _add_bench, _add_sweep, _add_conditions,
                _add_check, _add_build):
        add(sub)
    return p


EXIT_BAD_INPUT, EXIT_RUN_FAILED = 2, 1
REPORT_BUG = ("this is a bug in afcafl, not in your input: please report it on the project's "
              "issue tracker with the command and the output of `afcafl --debug ...`")


def _where(e: BaseException) -> str:
    """The innermost frame of a traceback as file:line (function)."""
    import traceback
    frames = traceback.extract_tb(e.__traceback__)
    if not frames:
        return "unknown place"
    f = frames[-1]
    return f"{Path(f.filename).name}:{f.lineno} ({f.name})"


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    return text if text.startswith("error") else f"error: {text}"


def main(argv=None) -> int:
    """The command line; every error it meets is one line on stderr (--debug: the traceback):
    exit 2 for bad input, 1 for a run that failed, 1 and a request to report it for a bug."""
    from .engine.errors import RunFailed
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # taken anywhere, not only before the subcommand
    args = parser().parse_args([a for a in argv if a != "--debug"])
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if debug:
            import traceback
            traceback.print_exc()
        if isinstance(e, (BadInput, FileNotFoundError, IsADirectoryError, NotADirectoryError,
                          PermissionError)):
            print(_one_line(e), file=sys.stderr)
            return EXIT_BAD_INPUT
        from .engine.fmu import FmuError
        from .engine.master import Diverged, LoopNotConverged
        if isinstance(e, (RunFailed, FmuError, Diverged, LoopNotConverged, OSError)):
            print(_one_line(e) + " (the run failed)", file=sys.stderr)
            return EXIT_RUN_FAILED
        print(f"internal error: {type(e).__name__}: {' '.join(str(e).split())} at {_where(e)}; "
              + REPORT_BUG, file=sys.stderr)
        return EXIT_RUN_FAILED


if __name__ == "__main__":
    sys.exit(main())
