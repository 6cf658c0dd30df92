"""Scenario files, the campaign end to end on a small matrix, the CLI, the analysis."""
import json
import math

import pytest

from harness import cli
from harness.studies.analysis import pd_step_limit
from harness.studies.campaign import paper_scenarios, run_campaign
from harness.experiment.scenario import PAPER_CAMPAIGN, Scenario, ScenarioError
from harness.studies.campaign import load_campaign

RUN_KEYS = {"scenario", "controller", "coupling", "step_s", "max_error_mm", "rms_error_mm",
            "diverged", "diverged_at_s", "IN_min", "IN_max"}


def test_paper_campaign_file():
    meta, runs = load_campaign(PAPER_CAMPAIGN)
    assert meta["name"] == "paper" and len(runs) == 20
    assert len({r.run_id for r in runs}) == 20
    assert {(r.controller, r.coupling) for r in runs} == {
        ("pd", "loose"), ("afcafl", "strong"), ("afcafl", "loose"), ("afcafl_full", "loose"),
        ("afc_model", "loose")}
    assert all(r.step_s == 1e-4 for r in runs)
    assert {r.scenario for r in runs} == {"none", "torque", "pulse", "spring"}
    _, fast = paper_scenarios(step_s=2e-4)
    assert all(r.step_s == 2e-4 for r in fast)


@pytest.mark.parametrize("text, message", [
    ('[disturbances.a]\nkind = "gust"\n[[controllers]]\nmode = "pd"\n', "unknown disturbance 'gust'"),
    ('[disturbances.a]\nkind = "none"\n[[controllers]]\nmode = "lqr"\n', "#1 mode = 'lqr' must be one of"),
    ('[defaults]\nstep = 1e-4\n[disturbances.a]\n[[controllers]]\nmode = "pd"\n', "unknown key `step`; did you mean `step_s`?"),
    ('[defaults]\nstep_s = 0.0\n[disturbances.none]\n[[controllers]]\nmode = "pd"\n', "step_s = 0.0"),
    ('[disturbances.none]\n', "needs [disturbances.NAME] tables and [[controllers]]"),
    ('not toml at all = = =', "cannot read campaign"),
])
def test_bad_campaign_files_say_what_is_wrong(tmp_path, text, message):
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as e:
        load_campaign(f)
    assert message in str(e.value)


@pytest.mark.slow
def test_small_campaign_end_to_end(tmp_path, plant_fmu):
    s = [Scenario(disturbance=d, mode=c, coupling=cp, step_s=1e-4, t_end_s=0.05,
                  controller_name=c, disturbance_name=d)
         for d in ("none", "pulse") for c, cp in (("afcafl", "strong"), ("afcafl", "loose"))]
    summary = run_campaign(s, tmp_path, plant_fmu.parent, workers=2, meta={"name": "tiny"},
                           progress=False)
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert len(doc["runs"]) == 4 and all(RUN_KEYS <= set(r) for r in doc["runs"])
    by = {(r["scenario"], r["coupling"]): r for r in doc["runs"]}
    assert not by[("none", "strong")]["diverged"] and by[("none", "loose")]["diverged"]
    assert all(p["agree"] for p in doc["analysis"]["predictions"])
    report = (tmp_path / "report.md").read_text()
    assert "Table 2" in report and "Table 3" in report and "predicted" in report
    for name in ("fig_none.png", "fig_pulse.png", "fig_spectral_radius.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    run = tmp_path / "runs" / "pulse-afcafl-strong"
    meta = json.loads((run / "run.json").read_text())
    assert meta["versions"]["fmpy"] and meta["scenario"]["disturbance"] == "pulse"
    assert (run / "result.csv").read_text().startswith('"time"')
    assert summary["targets"]
    assert {r["loop"] for r in doc["runs"]} == {"c"}  # the summary says which loop ran
    assert "the master's c stepping loop" in report
    assert 0 < doc["startup_s"] < doc["wall_s"] and doc["report_s"] > 0
    cpu = doc["cpu_s"]  # CPU seconds by part: every part has some, the workers' own included
    assert set(cpu) == {"FMU extraction and loading", "runs", "figures",
                        "loop analysis and its figure", "report (tables, report.md)",
                        "the report's imports (matplotlib)",
                        "executor: this process (scheduler, client, results)",
                        "executor: the workers' start, imports and the rest of their CPU"}
    workers_rest = cpu.pop("executor: the workers' start, imports and the rest of their CPU")
    assert all(v > 0 for v in cpu.values()) and workers_rest >= 0, cpu  # (forked: ~0)
    assert doc["executor"] == "forked processes"  # no scheduler, no client: this machine
    # where and when, for the docs that print the tables (docs/hooks.py)
    assert doc["machine"]["cores"] >= 1 and doc["machine"]["measured_at"].endswith("Z")
    import importlib.util
    from pathlib import Path
    spec = importlib.util.spec_from_file_location(
        "docs_hooks", Path(__file__).resolve().parent.parent / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    hooks.ROOT = tmp_path.parent
    page = hooks.campaign_results(tmp_path / "summary.json")
    assert doc["machine"]["measured_at"] in page and "4 runs of afcafl" in page
    assert "### Table 2" in page and "### Table 3" in page
    assert "diverged" in page.split("### Table 3")[0]  # the loose runs
    assert "| diagonal |" in hooks.loop_analysis(tmp_path / "summary.json")


@pytest.mark.slow
def test_cli_runs_one_scenario(tmp_path, capsys, plant_fmu):
    rc = cli.main(["run", "--scenario", "pulse", "--controller", "afcafl", "--t-end", "0.02",
                   "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    out = capsys.readouterr().out
    assert '"diverged": false' in out and "pulse-afcafl-strong" in out


def test_cli_errors_are_clear(capsys):
    assert cli.main(["run", "--scenario", "gale", "--controller", "afcafl"]) == 2
    assert "error: no run gale/afcafl" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["campaign", "--step", "0"])
    assert "the step must be in (0, 0.1]" in capsys.readouterr().err


@pytest.mark.slow
def test_pd_stability_limits():
    assert pd_step_limit(1.0) == pytest.approx(2 / 600, rel=1e-6)  # RMAC, exact linearisation
    assert pd_step_limit(12.0) == pytest.approx(2 / (12 * 600), rel=1e-6)


def test_result_files_are_fmpy_s_bytes_and_values(tmp_path):
    """write_result_csv writes what FMPy's write_csv writes, read_result_csv reads what its
    read_csv reads, special values included."""
    import numpy as np
    from fmpy.util import read_csv, write_csv

    from harness.experiment.runner import read_result_csv, write_result_csv
    values = [0.0, -0.0, 1e-300, 5e-324, 1e16, -123456.789, 0.1, 2.0 / 3.0, math.pi,
              float("nan"), float("inf"), -float("inf"), 1e-5, 12345678901234567.0]
    rng = np.random.default_rng(5)
    data = np.zeros(len(values), dtype=[("time", float), ("a.x", float), ("b.y[1]", float)])
    data["time"] = np.arange(len(values)) * 1e-4
    data["a.x"] = values
    data["b.y[1]"] = rng.normal(size=len(values)) * 10.0 ** rng.integers(-8, 8, len(values))
    write_csv(str(tmp_path / "fmpy.csv"), data)
    write_result_csv(tmp_path / "ours.csv", data)
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "fmpy.csv").read_bytes()
    ours, theirs = read_result_csv(tmp_path / "ours.csv"), read_csv(str(tmp_path / "fmpy.csv"))
    assert ours.dtype == theirs.dtype and ours.tobytes() == theirs.tobytes()
    write_result_csv(tmp_path / "empty.csv", data[:0])
    assert (tmp_path / "empty.csv").read_text() == '"time","a.x","b.y[1]"\n'
