"""The campaign report: summary.json content, plots in the style of the paper's Figures
12-15, the spectral-radius figure, and report.md with Tables 2 and 3 beside ours."""
from __future__ import annotations

import functools
import math
import re
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import LogFormatterSciNotation, LogLocator  # noqa: E402

from controller.estimators import DIAGONAL_FILE, FULL_FILE, FuzzyInertia, ModelInertia  # noqa: E402
from controller.modes import BY_LABEL, Mode  # noqa: E402
from controller.rmac import DEFAULT_GAINS  # noqa: E402
from plant.params import PAPER_ARM  # noqa: E402

from . import conditions, paper  # noqa: E402
from .analysis import analyse, static_torque_error_m  # noqa: E402
from ..experiment.runner import scenario_start_q  # noqa: E402
from ..experiment.scenario import Scenario  # noqa: E402



def estimators() -> Dict[str, object]:
    return {"diagonal": FuzzyInertia.from_file(DIAGONAL_FILE),
            "full": FuzzyInertia.from_file(FULL_FILE), "model": ModelInertia(PAPER_ARM)}


def _key(run: dict) -> str:
    """A controller entry of the campaign and its coupling (one row, one line in a plot)."""
    return f"{run['controller']}-{run['coupling']}"


def _style(run: dict) -> Tuple[str, str]:
    """(label, colour) of a run's line and row, from its mode (controller/modes.py)."""
    spec = BY_LABEL[run["mode"]]
    label = spec.title
    if spec.compensates:  # the algebraic AFC loop: solved or sampled (PD has none)
        label += ", loop solved" if run["coupling"] == "strong" else ", sampled"
    if run["controller"] != spec.label:
        label += f" ({run['controller']})"
    return label, spec.color(run["coupling"])


def _keys(runs: List[dict]) -> List[str]:
    """The entries in the registry's order, the AFC modes first (loop solved first), the
    baseline last."""
    order = {}
    for r in runs:
        spec = BY_LABEL[r["mode"]]
        order.setdefault(_key(r), (not spec.compensates, spec.value, r["coupling"] != "strong",
                                   r["controller"]))
    return sorted(order, key=order.get)


def _entry(runs: List[dict], mode: Mode, coupling: str) -> Optional[str]:
    """The first entry (in _keys order) of a mode and coupling."""
    keys = [k for k in _keys(runs) if any(_key(r) == k and r["mode"] == mode.label
                                         and r["coupling"] == coupling for r in runs)]
    return keys[0] if keys else None


def _reference_key(runs: List[dict]) -> Optional[str]:
    """The entry the figures centre on and Table 3 shows: the paper's own controller, the
    diagonal fuzzy IN with the loop solved (what its Simulink model did)."""
    return _entry(runs, Mode.AFCAFL, "strong")


def _fmt_mm(run: Optional[dict]) -> str:
    if run is None:
        return "-"
    if run["diverged"]:
        at = run["diverged_at_s"]
        return f"diverged at {at:.4g} s" if at is not None else "failed"
    return f"{run['max_error_mm']:.3g}"


def _fmt_metric(run: Optional[dict], key: str) -> str:
    """A settled or disturbance error cell: diverged runs have none."""
    if run is None:
        return "-"
    if run["diverged"]:
        return "diverged"
    if run.get(key) is None:
        if key == "disturbance_error_mm" and run.get("baseline_diverged"):
            return "baseline diverged"
        return "-"
    return f"{run[key]:.3g}"


def _settle_times(runs: List[dict]) -> List[float]:
    return sorted({r.get("settle_s") for r in runs if r.get("settle_s") is not None})


#: the columns of a result.csv the scenario figures draw
DRAWN_COLUMNS = ("time", "plant.x", "plant.y", "controller.x_ref", "controller.y_ref",
                 "controller.IN[1]", "controller.IN[2]", "controller.IN[3]")


def read_drawn_columns(path: Path) -> np.ndarray:
    """The DRAWN_COLUMNS of a result.csv as read_result_csv reads them (the same doubles),
    the other columns left unparsed: parsing was most of a figure's cost outside drawing."""
    with open(path) as f:
        names = [n.strip('"') for n in f.readline().rstrip("\n").split(",")]
    missing = [c for c in DRAWN_COLUMNS if c not in names]
    if missing:
        raise ValueError(f"{path}: no column {', '.join(missing)}")
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2,
                        usecols=[names.index(c) for c in DRAWN_COLUMNS])
    return np.ascontiguousarray(values).view([(c, np.float64) for c in DRAWN_COLUMNS]).reshape(-1)


@functools.lru_cache(maxsize=16)
def _drawn_columns_of(path: str, mtime_ns: int, size: int) -> np.ndarray:
    """read_drawn_columns of a file as it is (its time and size in the key), kept for this
    process's next figure: every scenario's figure draws the undisturbed runs too (its panel
    (c)), and parsing is a tenth of a figure's instructions. Read-only: it is shared."""
    d = read_drawn_columns(Path(path))
    d.flags.writeable = False
    return d


def _series(out_dir: Path, run: dict):
    path = out_dir / "runs" / run["run_id"] / "result.csv"
    if not path.exists():
        return None
    stat = path.stat()
    d = _drawn_columns_of(str(path), stat.st_mtime_ns, stat.st_size)
    err = np.hypot(d["plant.x"] - d["controller.x_ref"], d["plant.y"] - d["controller.y_ref"])
    return d, err * 1e3


FLOOR_MM = 1e-6  # the error panels are log scale: values below 1 nm are drawn at 1 nm


#: plot_scenario's layout (figure fractions; the sci-notation offsets of the IN panels and
#: the log-scale tick labels included)
SCENARIO_MARGINS = dict(left=0.07, right=0.985, bottom=0.05, top=0.93, wspace=0.32,
                        hspace=0.36)


FIGURE_DPI = 110
#: how a figure is written: zlib level 1, not PIL's 6 (a fifth of a figure's instructions
#: went to compressing it; the file is about a tenth larger, the pixels the same)
SAVE_OPTIONS = dict(dpi=FIGURE_DPI, pil_kwargs={"compress_level": 1})
#: the minor ticks of a log axis: at 2 and 5 of each decade, not at 2 to 9 (an error axis
#: spans up to ten decades in a few hundred pixels, where eight marks a decade ran into each
#: other; each tick is a handful of artists, most of a log axis' drawing)
LOG_MINOR_SUBS = (2.0, 5.0)
_FIGURES: Dict[Tuple[float, float], Figure] = {}  # this process's, one per size


def _figure(size: Tuple[float, float]) -> Figure:
    """An empty figure of ``size`` inches, the same one each time in this process: its canvas
    keeps its renderer from one figure to the next, and with the renderer matplotlib's caches
    of text extents and parsed mathtext (keyed by renderer: a new figure measured and parsed
    every tick label again, a sixth of its cost)."""
    fig = _FIGURES.get(size)
    if fig is None:
        fig = _FIGURES[size] = Figure(figsize=size)
        FigureCanvasAgg(fig)
    fig.clear()
    return fig


_SUPERSCRIPTS = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076"
                              "\u2077\u2078\u2079")
_MATHTEXT_POWER = re.compile(r"\$\\mathdefault\{(?:(.+?)\\times)?10\^\{(-?\d+)\}\}\$")


class PlainLogFormatter(LogFormatterSciNotation):
    """matplotlib's log tick labels (the same ticks labelled) in plain text with Unicode
    superscripts, 10\u207b\u2076 for $10^{-6}$: no text of the figures goes through mathtext,
    whose parser a process built for its first figure and which laid out every label again."""

    def __call__(self, x, pos=None):
        label = super().__call__(x, pos)
        m = _MATHTEXT_POWER.fullmatch(label)
        if m is None:
            return label
        coefficient, exponent = m.groups()
        return f"{coefficient + chr(0xd7) if coefficient else ''}10{exponent.translate(_SUPERSCRIPTS)}"


def _log_axis(ax) -> None:
    """A log y axis: minor ticks at LOG_MINOR_SUBS, PlainLogFormatter labels (a linear one
    left alone)."""
    if ax.get_yscale() == "log":
        ax.yaxis.set_minor_locator(LogLocator(subs=LOG_MINOR_SUBS))
        ax.yaxis.set_major_formatter(PlainLogFormatter())
        ax.yaxis.set_minor_formatter(PlainLogFormatter(labelOnlyBase=False))


def plot_scenario(out_dir: Path, scenario: str, runs: List[dict]) -> Optional[Path]:
    """The paper's Figures 12-15 for one disturbance: (a) the path, (b) the track error
    with the settle time marked, (c) the disturbance error (against the same controller's
    run with no disturbance, from the recorded points), (d-f) IN."""
    by = {_key(r): r for r in runs if r["scenario"] == scenario}
    by_none = {(_key(r), r.get("start")): r for r in runs if r["scenario"] == "none"}
    main_key = _reference_key(runs)
    main = by.get(main_key) or next(iter(by.values()), None)
    if main is None:
        return None
    fig = _figure((12, 11))
    grid = fig.add_gridspec(3, 3)
    ax_xy = fig.add_subplot(grid[0, 0])
    ax_err = fig.add_subplot(grid[0, 1:])
    ax_leg = fig.add_subplot(grid[1, 0])
    ax_dist = fig.add_subplot(grid[1, 1:], sharex=ax_err)
    ax_in = [fig.add_subplot(grid[2, i]) for i in range(3)]
    shown, drawn = False, 0
    for key in _keys(list(by.values())):
        run = by[key]
        label, color = _style(run)
        s = _series(out_dir, run)
        if s is None:
            continue
        d, err = s
        if key in (main_key, _entry(runs, Mode.PD, "loose")):
            ax_xy.plot(d["plant.x"], d["plant.y"], color=color, lw=1, label=label)
        if not shown:
            ax_xy.plot(d["controller.x_ref"], d["controller.y_ref"], "k--", lw=0.8,
                       label="desired")
            shown = True
        tail = f" (diverged at {run['diverged_at_s']:.3g} s)" if run["diverged"] else ""
        ax_err.semilogy(d["time"], np.maximum(err, FLOOR_MM), color=color, lw=0.8,
                        label=label + tail)
        base = by_none.get((key, run.get("start")))
        b = _series(out_dir, base) if base and scenario != "none" else None
        if b is not None and not run["diverged"] and not base["diverged"] \
                and len(b[0]) == len(d):
            derr = np.hypot(d["plant.x"] - b[0]["plant.x"], d["plant.y"] - b[0]["plant.y"])
            ax_dist.semilogy(d["time"], np.maximum(derr * 1e3, FLOOR_MM), color=color, lw=0.8)
            drawn += 1
        if key == main_key:
            for i, ax in enumerate(ax_in):
                ax.plot(d["time"], d[f"controller.IN[{i + 1}]"], color=color, lw=1, label=label)
    _label_panels(scenario, list(by.values()), drawn, ax_xy, ax_err, ax_leg, ax_dist, ax_in)
    fig.suptitle(f"{paper.DISTURBANCE_TITLES.get(scenario, scenario)}: step "
                 f"{main['step_s'] * 1e3:g} ms, start {main.get('start', 'rest')}")
    # fixed margins that fit the panels' labels: tight_layout measured every text of the
    # figure in an extra draw, a third of the figure's cost
    fig.subplots_adjust(**SCENARIO_MARGINS)
    path = out_dir / f"fig_{scenario}.png"
    fig.savefig(path, **SAVE_OPTIONS)
    return path


def _title(ax, text: str) -> None:
    """A panel's title where matplotlib's automatic placement puts it in these figures (on
    the axes' top: their ticks are below and no offset text reaches a title), without that
    placement's cost: it measured every y tick label of the panel once more in each draw,
    for each title, about a third of a figure's drawing."""
    ax.set_title(text, y=1.0)


def _label_panels(scenario: str, runs: List[dict], drawn: int, ax_xy, ax_err, ax_leg, ax_dist,
                  ax_in) -> None:
    """Titles, units, the paper's IN ranges, the settle time and the legends of a
    scenario's figure."""
    for i, ax in enumerate(ax_in):
        lo, hi = paper.IN_RANGES[scenario][i] if scenario in paper.IN_RANGES else (None, None)
        if lo is not None:
            ax.axhspan(lo, hi, color="0.85", label="paper, Table 3")
        _title(ax, f"({'def'[i]}) IN{i + 1}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("kg m\u00b2")
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, -3), useOffset=False)
        ax.legend(fontsize=7)
    _title(ax_xy, "(a) actual and desired trajectory")
    ax_xy.set_xlabel("x (m)")
    ax_xy.set_ylabel("y (m)")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.legend(fontsize=7)
    for settle in _settle_times(runs):
        for ax in (ax_err, ax_dist):
            ax.axvline(settle, color="0.4", lw=0.8, ls=":",
                       label=f"settle time {settle:g} s (settled error: t >= it)")
    for ax in (ax_err, ax_dist):
        _log_axis(ax)
    _title(ax_err, "(b) track error |tip - reference| (mm, log scale)")
    ax_err.set_ylabel("mm")
    _title(ax_dist, "(c) disturbance error |tip - tip with no disturbance| (mm, log scale)")
    ax_dist.set_xlabel("time (s)")
    ax_dist.set_ylabel("mm")
    if not drawn:
        ax_dist.text(0.5, 0.5, "no disturbance: 0" if scenario == "none" else
                     "no undisturbed run to compare with", transform=ax_dist.transAxes,
                     ha="center", va="center")
    handles, labels = ax_err.get_legend_handles_labels()
    ax_leg.axis("off")
    ax_leg.legend(handles, labels, fontsize=7, loc="center", title=f"(b), (c); values below "
                  f"{FLOOR_MM:g} mm drawn at it", title_fontsize=7)


def plot_spectral_radius(out_dir: Path, rho_along_path: Dict[str, np.ndarray]) -> Path:
    """rho along the path, as the loop analysis computed it (LoopAnalysis.rho_along_path)."""
    fig = _figure((8, 4))
    ax = fig.add_subplot()
    for name, rho in rho_along_path.items():
        t = np.linspace(0, math.pi, len(rho))
        ax.semilogy(t, np.maximum(rho, 1e-16), label=f"IN {name}")
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="stability limit")
    _log_axis(ax)
    ax.set_xlabel("time along the circle (s)")
    ax.set_ylabel("rho(I - H\u207b\u00b9 IN)")
    _title(ax, "Per-step factor of the sampled AFC loop along the path")
    ax.legend()
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.13, top=0.9)  # as for plot_scenario
    path = out_dir / "fig_spectral_radius.png"
    fig.savefig(path, **SAVE_OPTIONS)
    return path


def _predictions(summary: dict, scenarios: Sequence[Scenario], analysis, ests) -> List[dict]:
    by_id = {s.run_id: s for s in scenarios}
    rows = []
    for run in summary["runs"]:
        s = by_id[run["run_id"]]
        static = None
        dist = s.make_disturbance()
        if BY_LABEL[run["mode"]].prediction == "pd" and hasattr(dist, "torque_nm"):
            kp = float(s.controller_parameters.get("Kp", analysis.kp))
            static = static_torque_error_m(ests["diagonal"], dist.torque_nm, kp,
                                           scenario_start_q(s))
        pred = analysis.predict(run["mode"], run["coupling"], run["step_s"], static)
        did = "diverged" if run["diverged"] else "stable"
        agree = (pred.verdict == "stable") == (not run["diverged"])
        rows.append({"run_id": run["run_id"], "predicted": pred.verdict, "why": pred.why,
                     "did": did, "agree": agree})
    return rows


def _within(r: dict, envelope) -> bool:
    return all(r["IN_min"][i] is not None and envelope[i][0] <= r["IN_min"][i]
               and r["IN_max"][i] <= envelope[i][1] for i in range(3))


def targets(summary: dict) -> List[dict]:
    runs = summary["runs"]
    by = {(r["scenario"], _key(r)): r for r in runs}
    scen = _scenarios(runs)
    out = []

    def add(name, ok, measured):
        out.append({"target": name, "met": bool(ok), "measured": measured})

    key = {m: _entry(runs, m, c) for m, c in ((Mode.AFCAFL, "strong"), (Mode.AFCAFL_FULL, "loose"),
                                               (Mode.PD, "loose"))}
    strong = [by.get((s, key[Mode.AFCAFL])) for s in scen]
    if all(strong):
        worst = max((r["max_error_mm"] or math.inf) if not r["diverged"] else math.inf for r in strong)
        add("AFCAFL diagonal, strong: max error <= 0.35 mm in all scenarios", worst <= 0.35,
            ", ".join(f"{s} {_fmt_mm(r)}" for s, r in zip(scen, strong)))
        add("AFCAFL diagonal, strong: IN inside Table 3's ranges",
            all(_within(r, paper.IN_ENVELOPE) for r in strong),
            "; ".join(f"{s} IN1 {r['IN_min'][0]:.5f}-{r['IN_max'][0]:.5f}" for s, r in zip(scen, strong)
                      if r["IN_min"][0] is not None))
    full = [by.get((s, key[Mode.AFCAFL_FULL])) for s in scen]
    if all(full):
        worst = max((r["max_error_mm"] or math.inf) if not r["diverged"] else math.inf for r in full)
        add("AFCAFL full IN, loose: max error <= 1.0 mm in all scenarios", worst <= 1.0,
            ", ".join(f"{s} {_fmt_mm(r)}" for s, r in zip(scen, full)))
    pd = [(s, by.get((s, key[Mode.PD])), by.get((s, key[Mode.AFCAFL]))) for s in scen
          if s != "none"]
    if all(p and a for _, p, a in pd):
        ok = all(p["diverged"] or (not a["diverged"] and p["max_error_mm"] >= 10 * a["max_error_mm"])
                 for _, p, a in pd)

        def ratio(p, a):
            if p["diverged"]:
                return "diverged"
            return f"{p['max_error_mm'] / a['max_error_mm']:.3g}x"
        add("PD baseline >= 10x the AFCAFL max error under each disturbance (or diverged)", ok,
            ", ".join(f"{s} {ratio(p, a)}" for s, p, a in pd))
    preds = summary.get("analysis", {}).get("predictions", [])
    if preds:
        add("The analysis verdicts agree with what every run did", all(p["agree"] for p in preds),
            f"{sum(p['agree'] for p in preds)} of {len(preds)} agree")
    add("The whole campaign well under 5 minutes", summary["wall_s"] < 300,
        f"{summary['wall_s']:.1f} s on {summary['workers']} worker(s)")
    return out


def _scenarios(runs: List[dict]) -> List[str]:
    """The paper's disturbances first, in its order, then any others."""
    scen = [s for s in paper.MAX_ERROR_MM if any(r["scenario"] == s for r in runs)]
    return scen + sorted({r["scenario"] for r in runs} - set(scen))


def markdown(summary: dict) -> str:
    """report.md: the header, Tables 2 and 3, the loop analysis, the conditions study, the
    targets, the diverged runs, the figures and the versions."""
    runs = summary["runs"]
    lines = _header(summary)
    lines += _table2(runs)
    lines += _table3(runs)
    lines += _analysis_section(summary.get("analysis", {}), runs)
    lines += [""] + conditions.report_lines(summary.get("conditions"))
    lines += _closing(summary)
    return "\n".join(lines)


def _header(summary: dict) -> List[str]:
    runs = summary["runs"]
    steps = sorted({r["step_s"] for r in runs})
    return [f"# AFCAFL campaign: {summary['campaign'].get('name', '')}", "",
            summary["campaign"].get("description", ""), "",
            f"{len(runs)} runs, communication step {', '.join(f'{h * 1e3:g} ms' for h in steps)}, "
            f"0 to {max(r['step_s'] * r['steps'] for r in runs):.4g} s; wall time "
            f"{summary['wall_s']:.1f} s on {summary['workers']} worker(s), "
            f"{' and '.join(_flavours(runs))} FMUs, the master's "
            f"{' and '.join(sorted({r.get('loop') or 'python' for r in runs}))} stepping loop. "
            "Produced by `afcafl campaign`; every number below comes from `summary.json` "
            "beside this file."]


def _flavours(runs: List[dict]) -> List[str]:
    """The flavours of the FMUs that ran the runs (python, standalone)."""
    return sorted({r.get("fmus", "python") for r in runs})


def _table2(runs: List[dict]) -> List[str]:
    """Table 2: max, settled and disturbance error of every run, by disturbance."""
    scen, keys = _scenarios(runs), _keys(runs)
    by = {(r["scenario"], _key(r)): r for r in runs}
    lines = ["", "## Table 2: trajectory track error (mm)", ""]
    settle = ", ".join(f"{t:g}" for t in _settle_times(runs)) or "-"
    starts = ", ".join(sorted({r.get("start", "rest") for r in runs}))
    lines += [f"Start: {starts}. **max**: max |tip - reference| over the run (the paper's "
              f"measure; from rest it is the start transient). **settled**: the same over t >= "
              f"{settle} s. **disturbance**: max |tip - tip of the same controller's undisturbed "
              f"run| (same coupling, step and start), what the disturbance itself did; 0 with "
              f"none. A diverged run has no settled or disturbance error.", "",
              f"| disturbance | paper (max, AFCAFL) | controller | max | settled (t >= {settle} s)"
              " | disturbance |", "|---|---|---|---|---|---|"]
    for s in scen:
        first = True
        for k in keys:
            r = by.get((s, k))
            if r is None:
                continue
            lines.append(f"| {s if first else ''} | "
                         f"{paper.MAX_ERROR_MM.get(s, '-') if first else ''} | {_style(r)[0]} | "
                         f"{_fmt_mm(r)} | {_fmt_metric(r, 'settled_max_error_mm')} | "
                         f"{_fmt_metric(r, 'disturbance_error_mm')} |")
            first = False
    return lines


def _table3(runs: List[dict]) -> List[str]:
    """Table 3: the IN ranges of the paper's controller beside the paper's."""
    by = {(r["scenario"], _key(r)): r for r in runs}
    lines = []
    lines += ["", "## Table 3: IN ranges (kg m2), paper vs ours (AFCAFL diagonal fuzzy IN, "
              "loop solved)", "", "| disturbance | IN1 paper | IN1 ours | IN2 paper | IN2 ours "
              "| IN3 paper | IN3 ours |", "|---|---|---|---|---|---|---|"]
    for s in _scenarios(runs):
        r = by.get((s, _reference_key(runs)))
        cells = []
        for i in range(3):
            p = paper.IN_RANGES.get(s)
            cells.append(f"{p[i][0]:.5g}-{p[i][1]:.5g}" if p else "-")
            cells.append(f"{r['IN_min'][i]:.5g}-{r['IN_max'][i]:.5g}"
                         if r and r["IN_min"][i] is not None else "-")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return lines


def _analysis_section(a: dict, runs: List[dict]) -> List[str]:
    """The loop analysis' limits and spectral radii, and each run's prediction beside it."""
    lines: List[str] = []
    if a:
        lines += ["", "## Loop analysis and what the runs did", "",
                  f"- Sampled RMAC-PD loop, gains Kp = {a['kp']:g}, Kd = {a['kd']:g}: with the "
                  f"diagonal fuzzy IN the loop gain H^-1 IN reaches {a['pd_gain_max']:.3g}, "
                  f"stable for a step below **{a['pd_limit_s'] * 1e3:.3g} ms**; with exact "
                  f"linearisation (gain 1) below {a['exact_limit_s'] * 1e3:.3g} ms.",
                  "- Sampled AFC loop (one-step delay): per-step factor rho(I - H^-1 IN):", "",
                  "| IN | along the path | over the task region |", "|---|---|---|"]
        for name in a["rho_path"]:
            lo, hi = a["rho_path"][name]
            rlo, rhi = a["rho_region"][name]
            lines.append(f"| {name} | {lo:.3g} - {hi:.3g} | {rlo:.3g} - {rhi:.3g} |")
        lines += ["", "| run | predicted | why | the run | agree |", "|---|---|---|---|---|"]
        by_id = {r["run_id"]: r for r in runs}
        for p in a.get("predictions", []):
            r = by_id[p["run_id"]]
            did = (f"diverged at {r['diverged_at_s']:.4g} s" if r["diverged"]
                   else f"stable, max {r['max_error_mm']:.3g} mm")
            lines.append(f"| {p['run_id']} | {p['predicted']} | {p['why']} | {did} | "
                         f"{'yes' if p['agree'] else '**no**'} |")
    return lines


def _closing(summary: dict) -> List[str]:
    """Targets, diverged runs, figures, versions."""
    runs, lines = summary["runs"], []
    lines += ["## Targets", "", "| target | met | measured |", "|---|---|---|"]
    for t in summary.get("targets", []):
        lines.append(f"| {t['target']} | {'yes' if t['met'] else '**no**'} | {t['measured']} |")
    diverged = [r for r in runs if r["diverged"]]
    if diverged:
        lines += ["", "## Diverged runs", ""]
        lines += [f"- `{r['run_id']}` at {r['diverged_at_s']} s: {r['reason']}" for r in diverged]
    lines += ["", "## Figures", ""]
    lines += [f"![{s}](fig_{s}.png)" for s in _scenarios(runs)]
    lines += ["", "![spectral radius](fig_spectral_radius.png)", "", "## Versions", "", "```"]
    lines += [f"{k}: {v}" for k, v in summary.get("versions", {}).items()]
    lines += ["```", ""]
    return lines


def gains(scenarios: Sequence[Scenario]) -> Tuple[float, float]:
    """(Kp, Kd) of a campaign: its first scenario's, else the defaults."""
    params = scenarios[0].controller_parameters if scenarios else {}
    return (float(params.get("Kp", DEFAULT_GAINS.kp)), float(params.get("Kd", DEFAULT_GAINS.kd)))


def loop_part(out_dir: Path, kp: float, kd: float):
    """What the report needs that no run does: the loop analysis and its figure (the
    campaign computes it beside the runs). Returns the LoopAnalysis."""
    ests = estimators()
    analysis = analyse(ests, kp, kd)
    plot_spectral_radius(Path(out_dir), analysis.rho_along_path)
    return analysis


def figure_runs(runs: Sequence[dict], scenario: str) -> List[dict]:
    """The runs a scenario's figure draws: its own and the undisturbed ones (its panel (c))."""
    return [r for r in runs if r["scenario"] in (scenario, "none")]


def write_report(summary: dict, scenarios: Sequence[Scenario], out_dir: Path,
                 conditions_table: Optional[Path] = conditions.TABLE, analysis=None,
                 drawn: Sequence[str] = ()) -> dict:
    """Analysis, targets, plots and report.md; returns the summary with them added.
    ``conditions_table``: a conditions study's runs.csv (``paper_conditions.toml``); its
    nearest combinations go into the report when it exists (None: not looked for).
    ``analysis``: loop_part's result when it was computed already (its figure drawn);
    ``drawn``: the scenarios whose figures are drawn already."""
    out_dir = Path(out_dir)
    ests = estimators()
    kp, kd = gains(scenarios)
    if analysis is None:
        analysis = analyse(ests, kp, kd)
        plot_spectral_radius(out_dir, analysis.rho_along_path)
    preds = _predictions(summary, scenarios, analysis, ests)
    summary["analysis"] = {"kp": kp, "kd": kd, "rho_path": analysis.rho_path,
                           "rho_region": analysis.rho_region,
                           "pd_gain_max": analysis.pd_gain_max,
                           "pd_limit_s": analysis.pd_limit_s,
                           "exact_limit_s": analysis.exact_limit_s, "predictions": preds}
    summary["paper"] = {"max_error_mm": paper.MAX_ERROR_MM,
                        "IN_ranges": {k: [list(r) for r in v] for k, v in paper.IN_RANGES.items()}}
    summary["targets"] = targets(summary)
    summary["conditions"] = conditions.summary(conditions_table) if conditions_table else None
    for s in sorted({r["scenario"] for r in summary["runs"]} - set(drawn)):
        plot_scenario(out_dir, s, figure_runs(summary["runs"], s))
    (out_dir / "report.md").write_text(markdown(summary))
    return summary
