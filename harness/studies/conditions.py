"""Which hidden condition gives the paper's numbers: rank a conditions study's combinations.

A conditions study (``paper_conditions.toml``) runs AFCAFL under every combination of the
plausible hidden conditions of the paper's Simulink model, each with the paper's four
disturbances (the ``disturbance`` axis). A *combination* is one setting of every other
axis; its four max tracking errors are compared with the paper's Table 2 (0.24 / 0.22 /
0.88 / 0.98 mm, ``paper.MAX_ERROR_MM``) by

    distance = sqrt(mean over the four disturbances of ln(ours / paper)^2)

the RMS of the log ratio: scale-free (0.24 mm and 0.98 mm count alike, where an absolute
distance would be decided by pulse and spring alone), symmetric (twice the paper's error
is as far as half of it), and exp(distance) reads as a typical factor off (0.1 is about
10 %). A combination with a diverged, failed or missing run is infinitely far (it has no
max error to compare). ``worst`` beside it is the largest factor off of the four.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from . import paper

DISTURBANCE_AXIS = "disturbance"
METRIC = "max_error_mm"
TABLE = Path("results") / "sweeps" / "paper_conditions" / "runs.csv"
HOW_TO = "afcafl sweep harness/studies/paper_conditions.toml"
DISTANCE = "RMS of ln(ours / paper) over the four disturbances"


@dataclass(frozen=True)
class Combination:
    """One setting of the conditions and what the paper's four disturbances did under it."""

    values: Tuple[Tuple[str, object], ...]   # (axis, value) in the study's axis order
    errors_mm: Mapping[str, Optional[float]]   # disturbance -> max error (None: no number)
    status: Mapping[str, str]                  # disturbance -> ok | diverged | failed | missing
    distance: float                            # RMS ln(ours / paper); inf if incomplete
    worst_factor: float                        # max over the four of exp(|ln(ours / paper)|)

    @property
    def complete(self) -> bool:
        return math.isfinite(self.distance)

    def label(self) -> str:
        return ", ".join(f"{_short(k)} = {_fmt_value(v)}" for k, v in self.values)

    def to_dict(self) -> dict:
        return {"values": dict(self.values), "errors_mm": dict(self.errors_mm),
                "status": dict(self.status), "distance": self.distance,
                "worst_factor": self.worst_factor}


def distance(errors_mm: Mapping[str, Optional[float]],
             reference: Mapping[str, float] = paper.MAX_ERROR_MM) -> Tuple[float, float]:
    """(RMS of ln(ours / paper), the largest factor off) over the reference's disturbances;
    (inf, inf) when one of them has no positive finite error."""
    logs = []
    for name, ref in reference.items():
        ours = errors_mm.get(name)
        if not (isinstance(ours, (int, float)) and math.isfinite(ours) and ours > 0):
            return math.inf, math.inf
        logs.append(math.log(ours / ref))
    return (math.sqrt(sum(x * x for x in logs) / len(logs)),
            math.exp(max(abs(x) for x in logs)))


def _row_error(row: Optional[Mapping], metric: str) -> Tuple[Optional[float], str]:
    """(the row's max error or None, its status: ok, diverged, failed or missing)."""
    if row is None:
        return None, "missing"
    if row.get("error"):
        return None, "failed"
    if row.get("diverged") in (True, "True"):
        return None, "diverged"
    v = row.get(metric)
    return (float(v), "ok") if isinstance(v, (int, float)) else (None, "failed")


def rank(rows: Sequence[Mapping], axes: Sequence[str], metric: str = METRIC,
         reference: Mapping[str, float] = paper.MAX_ERROR_MM,
         disturbance_axis: str = DISTURBANCE_AXIS) -> List[Combination]:
    """The combinations of a study's rows, nearest the paper first (ties: study order).

    ``axes`` are the study's axes (``Study.axes`` or study.json's "axes"); every axis except
    ``disturbance_axis`` names the combination."""
    if disturbance_axis not in axes:
        raise ValueError(f"the study has no {disturbance_axis!r} axis: a combination is "
                         f"compared with the paper over its four disturbances")
    keys = [a for a in axes if a != disturbance_axis]
    groups: Dict[Tuple, Dict[str, Mapping]] = {}
    for row in rows:
        key = tuple(row.get(k) for k in keys)
        groups.setdefault(key, {})[str(row.get(disturbance_axis))] = row
    out = []
    for key, by_dist in groups.items():
        errors, status = {}, {}
        for name in reference:
            errors[name], status[name] = _row_error(by_dist.get(name), metric)
        d, worst = distance(errors, reference)
        out.append(Combination(tuple(zip(keys, key)), errors, status, d, worst))
    order = {c.values: i for i, c in enumerate(out)}
    return sorted(out, key=lambda c: (c.distance, order[c.values]))


def rank_table(table: Path = TABLE, metric: str = METRIC) -> List[Combination]:
    """The ranking of a finished (or partial) study: its runs.csv and the study.json beside it."""
    from .study import read_table
    table = Path(table)
    meta = json.loads((table.parent / "study.json").read_text())
    return rank(read_table(table), meta["axes"], metric)


def summary(table: Path = TABLE, top: int = 5) -> Optional[dict]:
    """What the campaign report shows: the study's size and its nearest combinations;
    None when there is no study result at ``table``."""
    table = Path(table)
    if not (table.exists() and (table.parent / "study.json").exists()):
        return None
    ranking = rank_table(table)
    meta = json.loads((table.parent / "study.json").read_text())
    return {"table": str(table), "study": meta.get("name", ""), "runs_expected": meta.get("runs"),
            "runs": sum(1 for _ in open(table)) - 1, "combinations": len(ranking),
            "complete": sum(c.complete for c in ranking), "distance": DISTANCE,
            "paper_mm": dict(paper.MAX_ERROR_MM), "top": [c.to_dict() for c in ranking[:top]]}


# --- text ----------------------------------------------------------------------------------

_SHORT = {"controller_parameters.IN_sample_period": "IN_sample", "step_s": "step",
          "controller_parameters.Td_filter": "Td_filter", "plant_parameters.tau_a": "tau_a"}


def _short(axis: str) -> str:
    return _SHORT.get(axis, axis.rsplit(".", 1)[-1])


def _fmt_value(v) -> str:
    if isinstance(v, float):
        if v == 0:
            return "0"
        return f"{v * 1e3:g} ms" if v < 0.1 else f"{v:g}"
    return str(v)


def _fmt_mm(v: Optional[float], status: str = "ok") -> str:
    return f"{v:.3g}" if status == "ok" else \
        {"diverged": "div", "failed": "failed", "missing": "-"}[status]


def table_lines(combinations: Sequence[Mapping], reference: Mapping[str, float] = paper.MAX_ERROR_MM
                ) -> List[str]:
    """A markdown table of combinations (``Combination.to_dict()`` dicts), the paper first."""
    dists = list(reference)
    lines = ["| # | combination | " + " | ".join(f"{d} (mm)" for d in dists)
             + " | distance | worst factor |", "|---" * (len(dists) + 4) + "|",
             "| | **paper** | " + " | ".join(f"{reference[d]:g}" for d in dists) + " | | |"]
    for i, c in enumerate(combinations, 1):
        label = ", ".join(f"{_short(k)} = {_fmt_value(v)}" for k, v in c["values"].items())
        d = c["distance"]
        tail = f"{d:.3f} | {c['worst_factor']:.2f}x" if math.isfinite(d) else "inf | -"
        lines.append(f"| {i} | {label} | "
                     + " | ".join(_fmt_mm(c["errors_mm"][x], c["status"][x]) for x in dists) + f" | {tail} |")
    return lines


def report_lines(result: Optional[dict]) -> List[str]:
    """The campaign report's section: the nearest combinations beside the paper, or how to
    produce them."""
    lines = ["## Which hidden condition gives the paper's numbers", ""]
    if result is None:
        return lines + [f"No conditions study result at `{TABLE}`. Run `{HOW_TO}` (about 256 "
                        "runs over 0 to pi s), then `afcafl campaign` again (or `afcafl "
                        "conditions` for the ranking alone).", ""]
    best = result["top"][0] if result["top"] else None
    lines += [f"From `{result['table']}` (`{HOW_TO}`; {result['runs']} of {result['runs_expected']} runs, "
              f"{result['combinations']} combinations, {result['complete']} with all four runs "
              f"stable). Distance: {result['distance']}, so 0.1 is about 10 % off; worst "
              "factor: the largest of the four ratios ours/paper or paper/ours.", ""]
    if best is None or not math.isfinite(best["distance"]):
        lines += ["No combination has all four disturbances stable: none can be compared.", ""]
    else:
        label = ", ".join(f"{_short(k)} = {_fmt_value(v)}" for k, v in best["values"].items())
        lines += [f"Nearest: **{label}**: " + " / ".join(
            f"{best['errors_mm'][d]:.3g}" for d in result["paper_mm"]) + " mm against the paper's "
            + " / ".join(f"{v:g}" for v in result["paper_mm"].values())
            + f" mm (none / torque / pulse / spring), distance {best['distance']:.3f}, worst "
            f"factor {best['worst_factor']:.2f}x.", ""]
        factors = {d: max(best["errors_mm"][d] / p, p / best["errors_mm"][d])
                   for d, p in result["paper_mm"].items()}
        far = [d for d, f in factors.items() if f > 1.5]
        if far:
            lines += ["**No combination gets close**: even the nearest is more than 1.5 times "
                      "off in " + ", ".join(f"{d} ({best['errors_mm'][d]:.3g} mm against "
                                            f"{result['paper_mm'][d]:g})" for d in far)
                      + ".", ""]
    return lines + table_lines(result["top"], result["paper_mm"]) + [""]


def ranking_text(ranking: Sequence[Combination], top: int = 10) -> str:
    """What ``afcafl conditions`` and ``afcafl sweep`` print."""
    complete = sum(c.complete for c in ranking)
    head = (f"{len(ranking)} combinations, {complete} with all four disturbances stable; "
            f"distance: {DISTANCE}")
    return "\n".join([head, *table_lines([c.to_dict() for c in ranking[:top]])])


def plot_ranking(table: Path, top: int = 5) -> Path:
    """conditions.png beside the table: (a) the top combinations' four max errors beside the
    paper's, (b) every stable combination's distance, sorted."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ranking = rank_table(table)
    dists = list(paper.MAX_ERROR_MM)
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 5), constrained_layout=True,
                               gridspec_kw={"width_ratios": [3, 2]})
    x = list(range(len(dists)))
    a.plot(x, [paper.MAX_ERROR_MM[d] for d in dists], "k*-", ms=14, lw=2.5, label="paper")
    for i, c in enumerate([c for c in ranking if c.complete][:top], 1):
        a.plot(x, [c.errors_mm[d] for d in dists], "o--", label=f"#{i} ({c.distance:.2f}): "
               + c.label().replace("mode = ", "").replace(", coupling = ", " "), alpha=0.85)
    a.set_yscale("log")
    a.set_xticks(x, dists)
    a.set_ylabel("max tracking error (mm)")
    a.set_title("(a) nearest combinations (RMS ln ours/paper) vs the paper", fontsize=10)
    a.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.08))
    a.grid(True, which="both", alpha=0.3)
    complete = [c for c in ranking if c.complete]
    loops = sorted({str(dict(c.values).get("mode")) for c in complete})
    for loop in loops:
        pts = [(i, c.distance) for i, c in enumerate(complete)
               if str(dict(c.values).get("mode")) == loop]
        b.plot([p[0] + 1 for p in pts], [p[1] for p in pts], "o", ms=4, label=loop)
    b.set_yscale("log")
    b.set_xlabel("rank (stable combinations)")
    b.set_ylabel("distance: RMS of ln(ours / paper)")
    b.set_title(f"(b) {len(complete)} of {len(ranking)} combinations stable in all four",
                fontsize=10)
    b.legend(fontsize=8)
    b.grid(True, which="both", alpha=0.3)
    out = Path(table).parent / "conditions.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
