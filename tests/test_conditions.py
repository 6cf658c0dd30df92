"""Which hidden condition gives the paper's numbers: the ranking of a conditions study
(harness/studies/conditions.py), its study file and its report section."""
import csv
import json
import math

import pytest

from harness.studies import conditions, paper
from harness.studies.sweep import STUDIES, load_study, expand, read_table

AXES = ["mode", "step_s", "disturbance"]
PAPER = paper.MAX_ERROR_MM


def _rows():
    """Four combinations of (mode, step_s): exactly the paper, e times the paper, one with
    a diverged run, one with a run missing; rows shuffled across combinations."""
    rows = []
    for d, ref in PAPER.items():
        rows.append({"mode": "afcafl", "step_s": 1e-3, "disturbance": d,
                     "max_error_mm": ref * math.e, "diverged": False, "error": None})
        rows.append({"mode": "afcafl", "step_s": 1e-4, "disturbance": d,
                     "max_error_mm": ref, "diverged": False, "error": None})
        rows.append({"mode": "afcafl_full", "step_s": 1e-4, "disturbance": d,
                     "max_error_mm": None if d == "pulse" else ref, "diverged": d == "pulse",
                     "error": None})
        if d != "spring":
            rows.append({"mode": "afcafl_full", "step_s": 1e-3, "disturbance": d,
                         "max_error_mm": ref, "diverged": False, "error": None})
    return rows


def test_distance_is_the_rms_of_the_log_ratio():
    assert conditions.distance(PAPER) == (0.0, 1.0)
    # one disturbance twice the paper, the others exact: sqrt(ln(2)^2 / 4) = ln(2) / 2
    d, worst = conditions.distance({**PAPER, "pulse": 2 * PAPER["pulse"]})
    assert d == pytest.approx(math.log(2) / 2) and worst == pytest.approx(2.0)
    # half is as far as twice
    assert conditions.distance({**PAPER, "pulse": PAPER["pulse"] / 2})[0] == pytest.approx(d)
    assert conditions.distance({**PAPER, "none": None}) == (math.inf, math.inf)
    assert conditions.distance({**PAPER, "none": 0.0})[0] == math.inf


def test_rank_groups_rows_by_combination_and_orders_by_distance():
    ranking = conditions.rank(_rows(), AXES)
    assert [dict(c.values) for c in ranking] == [
        {"mode": "afcafl", "step_s": 1e-4}, {"mode": "afcafl", "step_s": 1e-3},
        {"mode": "afcafl_full", "step_s": 1e-4}, {"mode": "afcafl_full", "step_s": 1e-3}]
    exact, scaled, diverged, missing = ranking
    assert exact.distance == 0.0 and exact.errors_mm == PAPER
    assert scaled.distance == pytest.approx(1.0) and scaled.worst_factor == pytest.approx(math.e)
    assert not diverged.complete and diverged.status["pulse"] == "diverged"
    assert diverged.errors_mm["pulse"] is None and diverged.status["none"] == "ok"
    assert not missing.complete and missing.status["spring"] == "missing"
    text = conditions.ranking_text(ranking)
    assert "4 combinations, 2 with all four disturbances stable" in text
    assert "| div |" in text and "| - |" in text and "| 1.000 | 2.72x |" in text
    with pytest.raises(ValueError, match="disturbance"):
        conditions.rank(_rows(), ["mode", "step_s"])


def _write_study(folder, rows, axes=AXES):
    folder.mkdir(parents=True)
    (folder / "study.json").write_text(json.dumps({"name": "cond", "runs": 16, "axes": axes}))
    cols = axes + ["max_error_mm", "diverged", "error"]
    with (folder / "runs.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in cols})
    return folder / "runs.csv"


def test_rank_table_reads_runs_csv_and_study_json(tmp_path):
    table = _write_study(tmp_path / "cond", _rows())
    ranking = conditions.rank_table(table)
    assert len(ranking) == 4 and ranking[0].distance == 0.0
    assert dict(ranking[0].values) == {"mode": "afcafl", "step_s": 1e-4}
    assert ranking[2].status["pulse"] == "diverged"


def test_paper_conditions_study_file_expands_to_the_expected_runs():
    study = load_study(STUDIES / "paper_conditions.toml")
    runs = expand(study)
    assert "disturbance" in study.axes
    assert len(runs) == 2 * 2 ** 5 * 4 == 256
    assert study.base.t_end_s == pytest.approx(math.pi)  # the paper's max is over the whole run
    combos = {tuple(v for k, v in r.values.items() if k != "disturbance") for r in runs}
    assert len(combos) == 64
    by = {r.values["disturbance"]: r.scenario for r in runs[:4]}
    assert sorted(by) == sorted(PAPER)
    # each run is the paper campaign's disturbance, named after it
    assert by["pulse"].make_disturbance().force_n == (100.0, 0.0)
    assert by["spring"].make_disturbance().stiffness_n_m == 400.0
    assert by["torque"].run_id == "torque-afcafl-strong"
    loops = {(r.scenario.mode, r.scenario.coupling) for r in runs}
    assert loops == {("afcafl", "strong"), ("afcafl_full", "loose")}


def _summary(conditions_result):
    run = {"scenario": "none", "controller": "afcafl", "coupling": "strong", "mode": "afcafl",
           "step_s": 1e-4, "steps": 100, "max_error_mm": 0.32, "rms_error_mm": 0.1,
           "diverged": False, "diverged_at_s": None, "IN_min": [None] * 3,
           "IN_max": [None] * 3, "run_id": "none-afcafl-strong", "settled_max_error_mm": 0.28,
           "disturbance_error_mm": 0.0, "start": "rest", "settle_s": 0.1}
    return {"campaign": {"name": "t"}, "runs": [run], "wall_s": 1.0, "workers": 1,
            "conditions": conditions_result}


def test_report_section_with_and_without_a_study_result(tmp_path):
    from harness.studies.report import markdown  # here: it imports matplotlib
    without = markdown(_summary(None))
    assert "## Which hidden condition gives the paper's numbers" in without
    assert conditions.HOW_TO in without
    assert conditions.summary(tmp_path / "nothing" / "runs.csv") is None

    result = conditions.summary(_write_study(tmp_path / "cond", _rows()))
    assert result["combinations"] == 4 and result["complete"] == 2 and result["runs"] == 15
    text = markdown(_summary(result))
    assert "No conditions study result" not in text
    assert ("Nearest: **mode = afcafl, step = 0.1 ms**: 0.24 / 0.22 / 0.88 / 0.98 mm against "
            "the paper's 0.24 / 0.22 / 0.88 / 0.98 mm") in text
    assert "| | **paper** | 0.24 | 0.22 | 0.88 | 0.98 | | |" in text
    assert "No combination gets close" not in text  # the nearest is the paper itself
    far = conditions.summary(_write_study(tmp_path / "far", [
        r for r in _rows() if r["step_s"] == 1e-3 and r["mode"] == "afcafl"]))
    assert ("**No combination gets close**: even the nearest is more than 1.5 times off in "
            "none (0.652 mm against 0.24), torque") in markdown(_summary(far))
    assert "| 2 | mode = afcafl, step = 1 ms | 0.652 | 0.598 | 2.39 | 2.66 | 1.000 | 2.72x |" in text
    json.dumps(result)  # it goes into summary.json


def test_cli_conditions_prints_the_ranking(tmp_path, capsys):
    from harness.cli import main
    table = _write_study(tmp_path / "cond", _rows())
    assert main(["conditions", str(table), "--top", "2"]) == 0
    out = capsys.readouterr().out
    assert "4 combinations" in out and "| 2 | mode = afcafl, step = 1 ms |" in out
    assert "| 3 |" not in out
    assert main(["conditions", str(tmp_path / "none" / "runs.csv")]) == 2  # bad input
    assert "paper_conditions.toml" in capsys.readouterr().err

