"""The two flavours of the FMUs (python, standalone): the scenario field and its folder, the
command line's --fmus, the campaign on both agreeing to 1e-9, and the C-direct loop of the
benchmarks giving the master's loose run. The tests that run the standalone FMUs skip until
fmus/build/standalone/*.fmu exist (fixture standalone_build)."""
import functools
import json
import shutil
from pathlib import Path
from argparse import Namespace
from dataclasses import replace

import numpy as np
import pytest

from harness import cli
from harness.experiment.flavours import FLAVOURS, FMU_FILES, flavour_dir, fmu_paths
from harness.experiment.runner import FMU_DIR, RECORD, run_scenario
from harness.experiment.scenario import Scenario, ScenarioError
from harness.studies import bench, c_direct
from harness.studies.campaign import load_campaign, paper_scenarios, run_campaign
from harness.studies.study import Study, StudyError
from harness.studies.sweep import with_flavour

# --- the field, the folders, the errors --------------------------------------------------


def test_flavours_and_their_folders():
    assert FLAVOURS == ("python", "standalone")
    assert flavour_dir("python") == FMU_DIR
    assert flavour_dir("standalone") == FMU_DIR / "standalone"
    assert flavour_dir("standalone", "/x") == Path("/x/standalone")
    with pytest.raises(ValueError, match=r"'c' is not a flavour.*'python', 'standalone'"):
        flavour_dir("c")


def test_scenario_field_defaults_to_python_and_is_checked():
    s = Scenario(disturbance="pulse", mode="afcafl")
    assert s.fmus == "python" and s.run_id == "pulse-afcafl-strong"
    t = s.with_(fmus="standalone")
    assert t.run_id == "pulse-afcafl-strong-standalone"
    assert t.baseline_key() != s.baseline_key()  # each flavour its own undisturbed run
    with pytest.raises(ScenarioError, match=r"fmus = 'c' must be one of 'python', 'standalone'"):
        Scenario(fmus="c")
    with pytest.raises(ScenarioError, match="standalone plant FMU integrates with rk4 only"):
        Scenario(fmus="standalone", plant_parameters={"solver": "dop853"})
    Scenario(fmus="standalone", plant_parameters={"solver": "rk4"})
    Scenario(fmus="python", plant_parameters={"solver": "dop853"})


def test_campaign_files_and_the_command_line_set_the_flavour(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('[defaults]\nfmus = "standalone"\nt_end_s = 0.01\n[disturbances.none]\n'
                 '[[controllers]]\nmode = "pd"\ncoupling = "loose"\n'
                 '[[controllers]]\nmode = "afcafl"\nfmus = "python"\n')
    _, runs = load_campaign(f)
    assert [r.fmus for r in runs] == ["standalone", "python"]
    _, runs = paper_scenarios(f, fmus="python")
    assert {r.fmus for r in runs} == {"python"}
    f.write_text('[defaults]\nfmus = "fortran"\n[disturbances.none]\n[[controllers]]\nmode = "pd"\n')
    with pytest.raises(ScenarioError, match="fmus = 'fortran' must be one of"):
        load_campaign(f)


def test_a_missing_fmu_is_named_with_make_fmus(tmp_path, capsys):
    shutil.copy(FMU_DIR / FMU_FILES[0], tmp_path)
    shutil.copy(FMU_DIR / FMU_FILES[1], tmp_path)
    fmu_paths("python", tmp_path)
    with pytest.raises(FileNotFoundError) as e:
        fmu_paths("standalone", tmp_path)
    assert str(tmp_path / "standalone" / "ThreeLinkArm.fmu") in str(e.value)
    assert "`make fmus`" in str(e.value)
    rc = cli.main(["run", "--scenario", "none", "--controller", "pd", "--t-end", "0.001",
                   "--fmus", "standalone", "--fmu-dir", str(tmp_path), "--out",
                   str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "standalone/ThreeLinkArm.fmu is missing" in err and "make fmus" in err
    with pytest.raises(FileNotFoundError, match="make fmus"):
        run_campaign([Scenario(fmus="standalone", t_end_s=0.001)], tmp_path / "c", tmp_path,
                     progress=False)


@pytest.mark.parametrize("command", [
    ["run", "--scenario", "none", "--controller", "pd"], ["campaign"],
    ["sweep", "harness/studies/stability_map.toml"], ["bench"]])
def test_bad_flavour_on_the_command_line_names_the_choices(command, capsys):
    with pytest.raises(SystemExit):
        cli.main([*command, "--fmus", "julia"])
    err = capsys.readouterr().err
    assert "--fmus: invalid choice: 'julia'" in err and "'python', 'standalone'" in err


def test_a_study_gets_one_flavour_unless_it_varies_it():
    base = Scenario(mode="afcafl_full", coupling="loose", t_end_s=0.01)
    study = with_flavour(Study("s", base, grid=(("step_s", (1e-4, 2e-4)),)), "standalone")
    assert study.base.fmus == "standalone"
    with pytest.raises(StudyError, match="varies fmus itself"):
        with_flavour(Study("s", base, grid=(("fmus", FLAVOURS),)), "python")
    with pytest.raises(StudyError, match="rk4 only"):
        with_flavour(Study("s", base.with_(plant_parameters={"solver": "lsoda"})), "standalone")


# --- runs on the standalone FMUs ----------------------------------------------------------


def test_cli_runs_a_scenario_on_the_standalone_fmus(standalone_build, tmp_path, capsys):
    rc = cli.main(["run", "--scenario", "pulse", "--controller", "afcafl", "--t-end", "0.02",
                   "--fmus", "standalone", "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    out = capsys.readouterr().out
    assert '"fmus": "standalone"' in out and "pulse-afcafl-strong-standalone" in out
    doc = json.loads((tmp_path / "pulse-afcafl-strong-standalone" / "run.json").read_text())
    assert doc["scenario"]["fmus"] == "standalone" and doc["versions"]["fmus"] == ["standalone"]
    assert doc["versions"]["standalone/ThreeLinkArm.fmu"]["path"].endswith(
        "standalone/ThreeLinkArm.fmu")


def _subset():
    """The four disturbances x PD (loose) and AFCAFL (diagonal, loop solved; full IN,
    sampled; diagonal sampled, which diverges), 60 ms with the first pulse at 20 ms."""
    runs = [s for s in load_campaign()[1]
            if (s.controller, s.coupling) in {("pd", "loose"), ("afcafl", "strong"),
                                              ("afcafl", "loose"), ("afcafl_full", "loose")}]
    out = []
    for s in runs:
        params = ({**dict(s.disturbance_params), "first_s": 0.02} if s.disturbance == "pulse"
                  else s.disturbance_params)
        out.append(replace(s, t_end_s=0.06, settle_s=0.03, disturbance_params=params))
    assert len(out) == 16 and {s.scenario for s in out} == {"none", "torque", "pulse", "spring"}
    return out


def _close(a, b, rtol=1e-9):
    """|a - b| <= rtol |b| elementwise, |b| at least rtol times the column's largest value
    (relative to the signal's scale: a zero force stays zero only within that)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.maximum(np.abs(b), np.max(np.abs(b)) if b.size else 0.0)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= rtol * scale))


@pytest.mark.slow
def test_the_campaign_agrees_between_the_flavours(standalone_build, tmp_path):
    scenarios = _subset()
    docs = {}
    for flavour in FLAVOURS:
        runs = [s.with_(fmus=flavour) for s in scenarios]
        run_campaign(runs, tmp_path / flavour, standalone_build, workers=2, progress=False,
                     figures=False)  # the numbers are compared, not the figures
        docs[flavour] = json.loads((tmp_path / flavour / "summary.json").read_text())
    py, sa = docs["python"], docs["standalone"]
    assert py["fmus"] == ["python"] and sa["fmus"] == ["standalone"]
    assert len(py["runs"]) == len(sa["runs"]) == 16
    diverged = 0
    for p, s in zip(py["runs"], sa["runs"]):
        assert s["run_id"] == p["run_id"] + "-standalone" and s["fmus"] == "standalone"
        assert s["diverged"] == p["diverged"] and s["steps"] == p["steps"], p["run_id"]
        diverged += p["diverged"]
        for key in ("max_error_mm", "rms_error_mm", "settled_max_error_mm",
                    "disturbance_error_mm", "diverged_at_s"):
            if p[key] is None:
                assert s[key] is None, (p["run_id"], key)
            else:
                assert s[key] == pytest.approx(p[key], rel=1e-9, abs=0), (p["run_id"], key)
        for key in ("IN_min", "IN_max"):
            if p["diverged"] and p["steps"] <= 1:
                continue
            assert _close(s[key], p[key]), (p["run_id"], key)
        a = np.genfromtxt(tmp_path / "python" / "runs" / p["run_id"] / "result.csv",
                          delimiter=",", names=True)
        b = np.genfromtxt(tmp_path / "standalone" / "runs" / s["run_id"] / "result.csv",
                          delimiter=",", names=True)
        assert a.dtype.names == b.dtype.names and len(a) == len(b) > 1
        for name in a.dtype.names:
            assert _close(b[name], a[name]), (p["run_id"], name)
    assert 0 < diverged < 16  # the diagonal sampled loop diverges, the others do not


# --- the C-direct loop of the benchmarks --------------------------------------------------


@pytest.fixture(params=FLAVOURS)
def build_of(request):
    if request.param == "standalone":
        return request.param, request.getfixturevalue("standalone_build")
    return request.param, FMU_DIR


@pytest.mark.slow
def test_the_c_loop_is_the_masters_loose_run(build_of):
    """The C loop of the standalone FMUs' kernels, in their loose coupling, gives the
    master's loose run of the benchmark scenario (through the first pulse at 0.4 s)."""
    flavour, build = build_of
    scenario = Scenario(**bench.BENCH_SCENARIO, coupling="loose", t_end_s=0.42, fmus=flavour)
    c = c_direct.run(scenario.with_(fmus="python"))
    result, summary = run_scenario(scenario, build)
    assert not summary.diverged and c.points == summary.steps + 1 == 4201
    data = result.data
    assert len(c.record) == len(data) == 421
    names = {"time": "time", "x": "plant.x", "y": "plant.y"}
    for i, col in enumerate(c_direct.COLUMNS):
        name = names.get(col) or (("plant." if col.startswith("q") else "controller.") + col)
        assert name in RECORD or name == "time"
        assert _close(c.record[:, i], data[name], rtol=1e-12), col
    fx = data["plant.F_tip[1]"]
    assert fx.max() == 100.0  # the pulse is in it


def test_the_c_loop_refuses_what_it_does_not_model():
    for s in (Scenario(coupling="strong"), Scenario(coupling="loose", disturbance="spring"),
              Scenario(coupling="loose", controller_parameters={"Kp": 1.0}),
              Scenario(coupling="loose", start="on_path")):
        with pytest.raises(ValueError, match="the C loop"):
            c_direct.c_scenario(s)


# --- the new benchmark figures ------------------------------------------------------------


@pytest.mark.slow
def test_closed_loop_on_both_flavours_reports_the_new_cases(standalone_build, monkeypatch,
                                                            capsys):
    r = bench.closed_loop(t_end_s=0.005, repeats=2, flavours=FLAVOURS)
    for case in ("strong", "loose", "standalone_strong", "standalone_loose", "c_direct"):
        s = r["us_per_step"][case]
        assert 0 < s["min"] <= s["median"] <= s["max"] < np.inf
    for key in ("standalone_loose_over_c_direct", "loose_over_standalone_loose"):
        q = r["ratios"][key]
        assert 0 < q["min"] <= q["median"] == r[key] <= q["max"]
    monkeypatch.setattr(bench, "closed_loop", functools.partial(bench.closed_loop, t_end_s=0.005))
    figures = bench._report_loop(Namespace(repeats=1, fmu_dir=standalone_build))
    for key in ("us_per_step_standalone_loose", "us_per_step_standalone_strong",
                "us_per_step_c_direct", "us_per_step_loose", "ratio_standalone_loose_c_direct",
                "ratio_loose_standalone_loose"):
        assert figures[key] > 0
    assert set(figures["spread"]) >= {"us_per_step_standalone_loose", "us_per_step_c_direct"}
    assert "target <= 1.5" in capsys.readouterr().out


@pytest.mark.slow
def test_the_pair_on_our_master_and_on_libcosim(standalone_build, monkeypatch, capsys):
    pytest.importorskip("libcosimpy")
    r = bench.pair(steps=200, repeats=2, fmu_dir=standalone_build)
    for key in ("master_pair", "libcosim_pair"):
        s = r["us_per_step"][key]
        assert 0 < s["min"] <= s["median"] <= s["max"] < np.inf
    assert r["master_over_libcosim"]["median"] > 0
    # regulation at the reference held: both stay at the circle's start point
    for tip in r["tip_m"].values():
        assert tip == pytest.approx([0.6, 0.2], abs=1e-6)
    monkeypatch.setattr(bench, "pair", functools.partial(bench.pair, steps=100))
    figures = bench._report_pair(Namespace(repeats=1, fmu_dir=standalone_build))
    assert figures["us_per_step_master_pair"] > 0 and figures["us_per_step_libcosim_pair"] > 0
    assert figures["ratio_master_pair_libcosim_pair"] > 0
    assert "target <= 0.05" in capsys.readouterr().out


def test_bench_json_merges_spreads(tmp_path):
    path = tmp_path / "bench.json"
    bench.write_json({"a": 1.0, "spread": {"a": [0.5, 2.0]}}, path)
    bench.write_json({"b": 2.0, "spread": {"b": [1.0, 3.0]}}, path)
    doc = json.loads(path.read_text())
    machine = doc.pop("machine")  # where and when the latest figures were measured
    assert doc == {"a": 1.0, "b": 2.0, "spread": {"a": [0.5, 2.0], "b": [1.0, 3.0]}}
    assert machine["cores"] >= 1 and machine["measured_at"].endswith("Z") and machine["cpu"]


@pytest.mark.slow
def test_a_study_over_both_flavours_on_a_remote_cluster(standalone_build, tmp_path):
    """A flavour axis; the FMUs of both flavours travel to the workers (scattered); the
    two flavours give the same errors."""
    from dask.distributed import LocalCluster

    from harness.studies.sweep import load_study, read_table, run_study
    f = tmp_path / "both.toml"
    f.write_text('[study]\nname = "both"\nbase_run = "pulse-afcafl_full-loose"\n'
                 'metrics = ["max_error_mm", "rms_error_mm", "diverged"]\n[base]\nt_end_s = 0.02\n'
                 '[grid]\nfmus = ["python", "standalone"]\nstep_s = [1e-4, 2e-4]\n')
    study = load_study(f)
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0",
                      silence_logs=40) as cluster:
        table = run_study(study, tmp_path / "out", standalone_build,
                          scheduler=cluster.scheduler_address, progress=False)
    rows = read_table(table)
    assert len(rows) == 4 and not any(r["error"] for r in rows)
    by = {(r["fmus"], r["step_s"]): r for r in rows}
    for h in (1e-4, 2e-4):
        for key in ("max_error_mm", "rms_error_mm"):
            assert by[("standalone", h)][key] == pytest.approx(by[("python", h)][key], rel=1e-9)
