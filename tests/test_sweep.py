"""Batch studies on a dask LocalCluster: end to end, resume, a failing run recorded."""
from pathlib import Path

import pytest

from harness.experiment.scenario import Scenario
from harness.studies.executor import make_client
from harness.studies.sweep import (Draw, Study, StudyError, expand, load_study, read_table,
                           run_study, set_path)

STUDY = """
[study]
name = "tiny"
base_run = "pulse-afcafl_full-loose"
metrics = ["max_error_mm", "diverged", "diverged_at_s", "IN_max"]
[base]
t_end_s = 0.03
[[variants]]
mode = "afcafl_full"
[[variants]]
mode = "afcafl"
[grid]
step_s = [1e-4, 2e-4]
"controller_parameters.Kp" = [800.0, -5.0]
"""


@pytest.fixture(scope="module")
def client():
    c, cluster = make_client(workers=2)
    yield c
    c.close()
    cluster.close()


def test_study_file_expands_to_valid_runs(tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text(STUDY)
    study = load_study(f)
    runs = expand(study)
    assert len(runs) == 8 and [r.index for r in runs] == list(range(8))
    assert runs[5].scenario.mode == "afcafl" and runs[5].scenario.step_s == 1e-4
    assert runs[5].scenario.controller_parameters["Kp"] == -5.0
    assert study.axes == ["mode", "step_s", "controller_parameters.Kp"]


def test_set_path_and_draws():
    s = Scenario(disturbance="pulse", disturbance_params={"force_n": [100.0, 0.0]})
    assert set_path(s, "disturbance_params.force_n[0]", 50.0).disturbance_params["force_n"] == [50.0, 0.0]
    assert set_path(s, "noise.q", 1e-5).noise == {"q": 1e-5}
    with pytest.raises(StudyError, match="does not name a scenario field"):
        set_path(s, "stepsize", 1e-3)
    import random
    d = Draw("uniform", (0.05, 0.3), step=1e-4)
    v = d.sample(random.Random(1))
    assert 0.05 <= v <= 0.3 and abs(v / 1e-4 - round(v / 1e-4)) < 1e-9
    study = Study("mc", s, draws=(("disturbance_params.first_s", d),), samples=5, seed=3)
    a, b = expand(study), expand(study)
    assert [r.values for r in a] == [r.values for r in b]  # seeded


def test_bad_study_files(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[study]\nbase_run = "nope"\n')
    with pytest.raises(StudyError, match="base_run 'nope' is not a run"):
        load_study(f)
    f.write_text('[study]\nbase_run = "pulse-pd-loose"\n[grid]\nstep = [1e-4]\n')
    with pytest.raises(StudyError, match="axis 'step' does not name a scenario field"):
        load_study(f)
    f.write_text('[study]\nbase_run = "pulse-pd-loose"\n[grid]\nstep_s = [3e-4]\n[base]\nt_end_s=0.1\n')
    with pytest.raises(StudyError, match=r"axis .step_s. = 0.0003: pulse start \(0.4 s\) is "
                       "not a whole number of communication steps of 0.0003 s"):  # no run
        load_study(f)


@pytest.mark.slow
def test_study_end_to_end_with_a_failing_run_and_resume(tmp_path, client, plant_fmu):
    f = tmp_path / "tiny.toml"
    f.write_text(STUDY)
    study = load_study(f)
    out = tmp_path / "out"
    table = run_study(study, out, plant_fmu.parent, client=client, progress=False, limit=3)
    assert len(read_table(table)) == 3
    with pytest.raises(StudyError, match="exists"):
        run_study(study, out, plant_fmu.parent, client=client, progress=False)
    run_study(study, out, plant_fmu.parent, client=client, progress=False, resume=True)
    rows = {int(r["index"]): r for r in read_table(table)}
    assert sorted(rows) == list(range(8))  # every run once, none lost, none repeated
    ok = rows[0]  # afcafl_full, 1e-4, Kp 800
    assert ok["error"] is None and ok["diverged"] is False and 0.1 < ok["max_error_mm"] < 1
    assert ok["IN_max_1"] > 0.1
    bad = rows[1]  # Kp = -5: the controller FMU refuses it (its declared minimum is 0), the
    # study goes on
    assert bad["max_error_mm"] is None and "Kp = -5.0 is below its minimum 0.0" in bad["error"]
    sampled_diagonal = rows[4]
    assert sampled_diagonal["diverged"] is True, str(sampled_diagonal)
    assert len({r["worker"] for r in rows.values()}) >= 1
    from harness.studies.sweep_plot import plot_study  # matplotlib: not at collection
    plots = plot_study(study, table)
    assert plots and plots[0].stat().st_size > 10_000


@pytest.mark.slow
def test_an_existing_cluster_by_address(tmp_path, plant_fmu):
    """--scheduler tcp://HOST:PORT: the FMUs travel to the workers (scattered once)."""
    from dask.distributed import LocalCluster
    f = tmp_path / "tiny.toml"
    f.write_text(STUDY)
    study = load_study(f)
    scratch = tmp_path / "dask"
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0",
                      silence_logs=40, local_directory=str(scratch)) as cluster:
        table = run_study(study, tmp_path / "out", plant_fmu.parent,
                          scheduler=cluster.scheduler_address, progress=False, limit=4)
    rows = read_table(table)
    assert len(rows) == 4 and all((r["error"] is None) == (r["controller_parameters.Kp"] > 0)
                                  for r in rows)
    # the FMU copies went with the workers: nothing left in the temp folder or the scratch
    import tempfile
    left = [p for pid in {int(r["worker"]) for r in rows}
            for p in Path(tempfile.gettempdir()).glob(f"afcafl_sweep_fmus_{pid}_*")]
    assert not left and not list(scratch.rglob("afcafl_sweep_fmus_*"))


DISTURBANCE_STUDY = """
[study]
name = "dist"
base_run = "pulse-afcafl-strong"
metrics = ["max_error_mm", "settled_max_error_mm", "disturbance_error_mm", "diverged",
           "baseline_diverged"]
[base]
t_end_s = 0.04
settle_s = 0.02
disturbance_params = { force_n = [100.0, 0.0], first_s = 0.02, width_s = 0.01, period_s = 0.5 }
[[variants]]
mode = "afcafl"
coupling = "strong"
[[variants]]
mode = "afcafl"
coupling = "loose"
[grid]
"disturbance_params.force_n[0]" = [50.0, 100.0]
"""


@pytest.mark.slow
def test_study_disturbance_error_against_one_baseline_per_key(tmp_path, client, plant_fmu):
    """Each row's disturbance error is the one computed by hand from its own run and the
    undisturbed run; the two magnitudes of a variant share one baseline."""
    from harness.experiment.runner import run_tracked
    f = tmp_path / "dist.toml"
    f.write_text(DISTURBANCE_STUDY)
    study = load_study(f)
    specs = expand(study)
    assert len({s.scenario.baseline_key() for s in specs}) == 2  # one per variant
    rows = {int(r["index"]): r for r in read_table(run_study(
        study, tmp_path / "out", plant_fmu.parent, client=client, progress=False))}
    _, _, base = run_tracked(specs[0].scenario.undisturbed(), plant_fmu.parent)
    for i in (0, 1):  # afcafl, loop solved: 50 N and 100 N
        _, want, _ = run_tracked(specs[i].scenario, plant_fmu.parent, baseline=base)
        # dask workers run BLAS on one thread: the loop solver's first Jacobian inverse
        # differs in the last bits, so the tips (0.6 m) differ by a few 1e-15 m; the
        # disturbance error (3e-8 m here) is a difference of tips, hence an absolute bound
        assert rows[i]["disturbance_error_mm"] == pytest.approx(want.disturbance_error_mm,
                                                                rel=0, abs=1e-10)
        assert rows[i]["settled_max_error_mm"] == pytest.approx(want.settled_max_error_mm,
                                                                rel=1e-9)
        assert rows[i]["baseline_diverged"] is False
    assert 0 < rows[0]["disturbance_error_mm"] < rows[1]["disturbance_error_mm"]
    for i in (2, 3):  # the sampled diagonal loop diverges, so does its baseline
        assert rows[i]["diverged"] is True and rows[i]["disturbance_error_mm"] is None
        assert rows[i]["settled_max_error_mm"] is None
    from harness.studies.sweep_plot import plot_study  # matplotlib: not at collection
    plots = plot_study(study, tmp_path / "out" / "runs.csv")
    assert [p.name for p in plots] == ["line_disturbance_error_mm.png",
                                       "line_settled_max_error_mm.png", "line_max_error_mm.png"]


@pytest.mark.slow
def test_heat_map_over_a_text_axis(tmp_path):
    """A grid axis of words (start = ["rest", "on_path"]) gets its words as tick labels."""
    from harness.studies.sweep import Study
    from harness.studies.sweep_plot import heat_maps
    from harness.experiment.scenario import Scenario
    study = Study("t", Scenario(), grid=(("start", ("rest", "on_path")), ("step_s", (1e-4, 1e-3))))
    rows = [{"start": s, "step_s": h, "max_error_mm": 0.3, "diverged": False, "error": None}
            for s in ("rest", "on_path") for h in (1e-4, 1e-3)]
    assert heat_maps(study, rows, tmp_path).stat().st_size > 5_000
