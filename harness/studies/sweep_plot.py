"""Plots of a study's table: a metric over one axis, a heat map over two, Monte Carlo
scatter and histograms; one panel per variant (e.g. controller and coupling)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from .sweep import Study, read_table  # noqa: E402

ERROR_METRICS = ("max_error_mm", "settled_max_error_mm", "disturbance_error_mm", "rms_error_mm")
PLOTTED = ("max_error_mm", "settled_max_error_mm", "disturbance_error_mm")


def _variant_key(study: Study, row: dict) -> Tuple:
    keys = [k for v in study.variants for k in v]
    return tuple(row.get(k) for k in dict.fromkeys(keys))


def _label(study: Study, key: Tuple) -> str:
    keys = list(dict.fromkeys(k for v in study.variants for k in v))
    return ", ".join(f"{k} = {v}" for k, v in zip(keys, key)) or study.name


def _groups(study: Study, rows: List[dict]) -> Dict[Tuple, List[dict]]:
    out: Dict[Tuple, List[dict]] = {}
    for r in rows:
        out.setdefault(_variant_key(study, r), []).append(r)
    return out


def _value(row: dict, metric: str) -> float:
    """The metric, NaN when the run failed; diverged runs count as infinitely bad."""
    if row.get("error"):
        return math.nan
    if row.get("diverged") is True and metric in ERROR_METRICS:
        return math.inf
    v = row.get(metric)
    return float(v) if isinstance(v, (int, float)) else math.nan


def heat_maps(study: Study, rows: List[dict], out: Path, metric: str = "max_error_mm") -> Path:
    (ya, yv), (xa, xv) = study.grid[0], study.grid[1]
    groups = _groups(study, rows)
    n = len(groups)
    cols = min(n, 3)
    rows_n = math.ceil(n / cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(5.6 * cols + 1.5, 4.6 * rows_n),
                             squeeze=False, constrained_layout=True)
    finite = [v for r in rows for v in [_value(r, metric)] if math.isfinite(v) and v > 0]
    norm = LogNorm(min(finite), max(finite)) if finite else None
    for ax, (key, group) in zip(axes.flat, groups.items()):
        z = np.full((len(yv), len(xv)), np.nan)
        for r in group:
            i, j = yv.index(_match(yv, r[ya])), xv.index(_match(xv, r[xa]))
            z[i, j] = _value(r, metric)
        shown = np.where(np.isinf(z), np.nan, z)
        mesh = ax.pcolormesh(np.arange(len(xv) + 1), np.arange(len(yv) + 1), shown,
                             norm=norm, cmap="viridis", shading="flat")
        for i in range(len(yv)):
            for j in range(len(xv)):
                if np.isinf(z[i, j]):
                    ax.text(j + 0.5, i + 0.5, "div", ha="center", va="center", color="red",
                            fontsize=8)
                elif np.isnan(z[i, j]):
                    ax.text(j + 0.5, i + 0.5, "err", ha="center", va="center", fontsize=8)
        ax.set_xticks(np.arange(len(xv)) + 0.5, [_tick(v) for v in xv], rotation=45)
        ax.set_yticks(np.arange(len(yv)) + 0.5, [_tick(v) for v in yv])
        ax.set_xlabel(xa)
        ax.set_ylabel(ya)
        ax.set_title(_label(study, key), fontsize=9)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    if norm is not None:
        fig.colorbar(mesh, ax=axes, shrink=0.8, label=f"{metric} ('div': diverged)")
    fig.suptitle(f"{study.description or study.name}: {metric}", fontsize=10)
    path = out / f"heatmap_{metric}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _tick(v) -> str:
    """A grid value as a tick label: numbers compact, others (start = "rest" ...) as they are."""
    return f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def _match(values, v):
    """The grid value a (float-parsed) cell stands for."""
    for g in values:
        if g == v or (isinstance(g, (int, float)) and isinstance(v, float)
                      and math.isclose(g, v, rel_tol=1e-12)):
            return g
    raise ValueError(f"{v!r} is not one of {values}")


def line_plot(study: Study, rows: List[dict], out: Path, metric: str = "max_error_mm") -> Path:
    axis, values = study.grid[0]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for key, group in _groups(study, rows).items():
        pts = sorted((r[axis], _value(r, metric)) for r in group)
        x = [p[0] for p in pts]
        y = [p[1] if math.isfinite(p[1]) else np.nan for p in pts]
        line, = ax.plot(x, y, "o-", label=_label(study, key))
        div = [p[0] for p in pts if math.isinf(p[1])]
        if div:
            ax.plot(div, [ax.get_ylim()[1]] * len(div), "x", color=line.get_color())
    ax.set_xlabel(axis)
    ax.set_ylabel(f"{metric} (x: diverged)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    path = out / f"line_{metric}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def monte_carlo(study: Study, rows: List[dict], out: Path, metric: str = "max_error_mm") -> Path:
    drawn = [n for n, _ in study.draws]
    fig, axes = plt.subplots(1, len(drawn) + 1, figsize=(5 * (len(drawn) + 1), 4), squeeze=False)
    every = np.array([_value(r, metric) for r in rows])
    every = every[np.isfinite(every) & (every > 0)]
    bins = np.logspace(np.log10(every.min()) - 0.05, np.log10(every.max()) + 0.05, 40) \
        if len(every) else 10
    for key, group in _groups(study, rows).items():
        y = np.array([_value(r, metric) for r in group])
        label = _label(study, key)
        for ax, name in zip(axes[0], drawn):
            ax.scatter([r[name] for r in group], np.where(np.isfinite(y), y, np.nan), s=10,
                       label=label)
            ax.set_xlabel(name)
            ax.set_ylabel(metric)
            ax.set_yscale("log")
        ok = y[np.isfinite(y) & (y > 0)]
        if len(ok):
            axes[0][-1].hist(ok, bins=bins, alpha=0.6, label=f"{label} "
                             f"({int(np.sum(~np.isfinite(y)))} diverged or failed)")
    axes[0][-1].set_xscale("log")
    axes[0][-1].set_xlabel(metric)
    axes[0][-1].set_ylabel("runs")
    axes[0][-1].legend(fontsize=7)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{study.description or study.name}: {metric}", fontsize=10)
    path = out / f"montecarlo_{metric}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_study(study: Study, table: Path, metrics: Sequence[str] = ()) -> List[Path]:
    """The plots that fit the study's shape, next to its table: one per metric (default:
    the max, settled and disturbance errors the study records, disturbance error first)."""
    rows = read_table(table)
    out = Path(table).parent
    metrics = list(metrics) or [m for m in reversed(PLOTTED) if m in study.metrics]
    paths = []
    if any(n == "disturbance" for n, _ in study.grid):
        # a conditions study: its combinations against the paper (conditions.py); a heat map
        # over its first two axes would show one of many combinations per cell
        from .conditions import plot_ranking
        return [plot_ranking(table)]
    for metric in metrics:
        if study.draws:
            paths.append(monte_carlo(study, rows, out, metric))
        elif len(study.grid) >= 2:
            paths.append(heat_maps(study, rows, out, metric))
        elif len(study.grid) == 1:
            paths.append(line_plot(study, rows, out, metric))
    return paths
