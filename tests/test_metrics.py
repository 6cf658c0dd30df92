"""Issue 14: the settled and disturbance errors, the on-path start, and the checks of
``start`` and ``settle_s`` before any run."""
import json
import math
from dataclasses import replace

import numpy as np
import pytest
from fmpy.util import read_csv

from harness import cli
from harness.studies.campaign import _baseline_jobs, run_campaign
from harness.experiment.disturbances import Clock
from harness.experiment.runner import (TipTrack, TrackingMonitor, apply_baseline, build_master,
                            disturbance_error_m, on_path_start, run_tracked, settle_step)
from harness.experiment.scenario import Scenario, ScenarioError
from harness.studies.campaign import load_campaign
from harness.studies.sweep import StudyError, load_study
from plant.kinematics import tip_position, tip_velocity

NEW_KEYS = {"start", "settle_s", "settled_max_error_mm", "disturbance_error_mm",
            "baseline_diverged"}
EARLY_PULSE = {"force_n": [100.0, 0.0], "first_s": 0.02, "width_s": 0.01, "period_s": 0.5}


# --- the metrics on hand-made series -------------------------------------------------------

def test_settled_max_on_a_synthetic_series():
    """Errors 3, 1, 2, 0.5, 1.5 mm at t = 0, 0.05, ..., 0.2 s; settle at 0.1 s: the max is 3
    mm, the settled max (points 2, 3, 4) 2 mm, the RMS sqrt(mean of squares)."""
    s = Scenario(step_s=0.05, t_end_s=0.2, settle_s=0.1)
    assert settle_step(s) == 2
    monitor = TrackingMonitor(settle_step=settle_step(s))
    errors_mm = [3.0, 1.0, 2.0, 0.5, 1.5]
    for k, e in enumerate(errors_mm):
        # tip 3-4-5 off the reference: |(0.6 e, 0.8 e)| = e
        x_ref, y_ref = 0.5 + 0.01 * k, 0.2
        values = [x_ref + 0.6e-3 * e, y_ref - 0.8e-3 * e, x_ref, y_ref, 0.07, 0.04, 0.0087]
        assert monitor.update(Clock(k, s.step_s), values) is None
    assert monitor.max_m * 1e3 == pytest.approx(3.0, rel=1e-12)
    assert monitor.settled_max_m * 1e3 == pytest.approx(2.0, rel=1e-12)
    assert monitor.settled_count == 3
    assert monitor.rms_m * 1e3 == pytest.approx(math.sqrt(sum(e * e for e in errors_mm) / 5))
    track = monitor.track(False)
    assert track.x[1] == pytest.approx(0.51 + 0.6e-3) and len(track.y) == 5


def test_settle_step_lands_on_the_grid():
    # 0.1 / 1e-4 = 999.99999999999989 in floating point: the point at t = 0.1 s is k = 1000
    assert settle_step(Scenario(step_s=1e-4, t_end_s=1.0)) == 1000
    assert settle_step(Scenario(step_s=3e-4, t_end_s=1.0, settle_s=0.1)) == 334  # 0.1002 s
    assert settle_step(Scenario(step_s=1e-4, t_end_s=1.0, settle_s=0.0)) == 0


def test_disturbance_error_on_synthetic_tracks():
    """Tip offsets from the undisturbed run: 0, (3, 4) mm, (-1, 0) mm: the error is 5 mm."""
    base = TipTrack(np.array([0.6, 0.61, 0.62]), np.array([0.2, 0.21, 0.22]), False)
    run = TipTrack(base.x + [0.0, 3e-3, -1e-3], base.y + [0.0, 4e-3, 0.0], False)
    assert disturbance_error_m(run, base) * 1e3 == pytest.approx(5.0, rel=1e-12)
    assert disturbance_error_m(base, base) == 0.0
    diverged = TipTrack(run.x, run.y, True)
    assert disturbance_error_m(diverged, base) is None
    assert disturbance_error_m(run, diverged) is None
    with pytest.raises(ValueError, match="not the same step and stop time"):
        disturbance_error_m(TipTrack(run.x[:2], run.y[:2], False), base)

    class S:  # what apply_baseline fills in
        disturbance_error_mm = baseline_diverged = "unset"
    got = apply_baseline(S(), run, base)
    assert got.disturbance_error_mm == pytest.approx(5.0) and got.baseline_diverged is False
    got = apply_baseline(S(), run, diverged)
    assert got.disturbance_error_mm is None and got.baseline_diverged is True
    got = apply_baseline(S(), run, None)
    assert got.disturbance_error_mm is None and got.baseline_diverged is None
    got = apply_baseline(S(), run, None, disturbed=False)  # no disturbance: 0 by definition
    assert got.disturbance_error_mm == 0.0 and got.baseline_diverged is False


# --- on the co-simulation ------------------------------------------------------------------

def test_a_run_reports_the_settled_and_disturbance_errors(plant_fmu):
    """The disturbance error from run_tracked equals max |tip - tip undisturbed| over the
    recorded points (every point recorded); a run without its baseline reports None."""
    s = Scenario(disturbance="pulse", disturbance_params=EARLY_PULSE, mode="afcafl",
                 coupling="strong", t_end_s=0.05, settle_s=0.03, record_every=1)
    rb, base_summary, base = run_tracked(s.undisturbed(), plant_fmu.parent)
    assert base_summary.disturbance_error_mm == 0.0 and base_summary.start == "rest"
    r, summary, track = run_tracked(s, plant_fmu.parent, baseline=base)
    d, b = r.data, rb.data
    assert len(d) == len(b) == 501 and len(track.x) == 501
    by_hand = np.max(np.hypot(d["plant.x"] - b["plant.x"], d["plant.y"] - b["plant.y"])) * 1e3
    assert summary.disturbance_error_mm == pytest.approx(by_hand, rel=1e-12)
    assert summary.disturbance_error_mm > 1e-6 and summary.baseline_diverged is False
    err = np.hypot(d["plant.x"] - d["controller.x_ref"], d["plant.y"] - d["controller.y_ref"])
    settled = d["time"] >= 0.03 - 1e-12
    assert summary.settled_max_error_mm == pytest.approx(np.max(err[settled]) * 1e3, rel=1e-12)
    assert summary.max_error_mm == pytest.approx(np.max(err) * 1e3, rel=1e-12)
    assert summary.settle_s == 0.03
    assert run_tracked(s, plant_fmu.parent)[1].disturbance_error_mm is None  # no baseline
    loose = run_tracked(replace(s, coupling="loose"), plant_fmu.parent, baseline=base)[1]
    assert loose.diverged  # the sampled diagonal loop: no settled or disturbance error
    assert loose.settled_max_error_mm is None and loose.disturbance_error_mm is None


def test_on_path_start_state():
    s = Scenario(start="on_path")
    ref = s.make_trajectory().at(0.0)
    q0, qd0 = on_path_start(s)
    assert tip_position(q0) == pytest.approx([ref.x, ref.y], abs=1e-12)
    assert tip_velocity(q0, qd0) == pytest.approx([ref.xd, ref.yd], abs=1e-12)
    assert sum(qd0) == pytest.approx(0.0, abs=1e-12)  # phi held at phi0
    assert sum(q0) == pytest.approx(0.379083, abs=1e-12)
    assert q0 == pytest.approx((-0.098071, 0.836220, -0.359066), abs=1e-6)  # SPEC section 2


def test_on_path_start_in_the_fmus(plant_fmu):
    """The plant starts at q0, qd0 on the path; the controller's q, qd inputs agree; the
    start transient is gone (rest: about 0.2/Kd = 0.3 mm)."""
    s = Scenario(start="on_path", mode="afcafl", coupling="strong", t_end_s=0.2,
                 record_every=1, settle_s=0.1)
    q0, qd0 = on_path_start(s)
    names = ([f"plant.q[{i}]" for i in (1, 2, 3)] + [f"plant.qd[{i}]" for i in (1, 2, 3)]
             + [f"controller.q[{i}]" for i in (1, 2, 3)]
             + [f"controller.qd[{i}]" for i in (1, 2, 3)]
             + ["plant.x", "plant.y", "plant.xd", "plant.yd", "controller.x_ref",
                "controller.y_ref", "controller.xd_ref", "controller.yd_ref"])
    with build_master(s, plant_fmu.parent) as master:
        master.initialize(s.step_s, s.t_end_s)
        v = master._list_reader(names)()
    assert v[0:3] == pytest.approx(q0, abs=1e-15) and v[3:6] == pytest.approx(qd0, abs=1e-15)
    assert v[6:9] == v[0:3] and v[9:12] == v[3:6]
    x, y, xd, yd, x_ref, y_ref, xd_ref, yd_ref = v[12:]
    assert math.hypot(x - x_ref, y - y_ref) < 1e-12
    assert math.hypot(xd - xd_ref, yd - yd_ref) < 1e-12
    r, on_path, _ = run_tracked(s, plant_fmu.parent)
    assert r.data["time"][0] == 0.0
    _, rest, _ = run_tracked(replace(s, start="rest"), plant_fmu.parent)
    assert on_path.start == "on_path" and not on_path.diverged
    assert on_path.max_error_mm < 1e-3 < 0.2 < rest.max_error_mm


# --- bad input: named, before any run ------------------------------------------------------

@pytest.mark.parametrize("fields, message", [
    ({"start": "moving"}, "start = 'moving' must be one of 'rest', 'on_path'"),
    ({"settle_s": 4.0}, "settle_s = 4.0 must be in [0, t_end_s) = [0, 3.14159) s"),
    ({"settle_s": -0.1}, "settle_s = -0.1 must be in [0, t_end_s)"),
    ({"settle_s": 0.5, "t_end_s": 0.5}, "settle_s = 0.5 must be in [0, t_end_s) = [0, 0.5) s"),
    ({"settle_s": "0.1"}, "settle_s = '0.1'"),
    ({"start": "on_path", "plant_parameters": {"q0[1]": 0.0, "qd0[2]": 1.0}},
     "remove q0[1], qd0[2] from plant_parameters"),
])
def test_bad_start_and_settle(fields, message):
    with pytest.raises(ScenarioError) as e:
        Scenario(**fields)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_a_default_settle_time_longer_than_a_short_run_is_no_error():
    s = Scenario(t_end_s=0.05)  # settle_s unset: 0.1 s applies, the run has no settled part
    assert s.settle_time_s == 0.1 and settle_step(s) == 1000


def test_bad_start_in_a_campaign_file(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('[defaults]\nstart = "flying"\n[disturbances.none]\n[[controllers]]\nmode = "pd"\n')
    with pytest.raises(ScenarioError, match="start = 'flying' must be one of"):
        load_campaign(f)


def test_bad_settle_in_a_study_fails_before_any_run(tmp_path, monkeypatch, capsys):
    import harness.studies.executor as executor
    f = tmp_path / "s.toml"
    f.write_text('[study]\nbase_run = "pulse-pd-loose"\n[base]\nt_end_s = 0.5\n'
                 '[grid]\nsettle_s = [0.1, 0.6]\n')
    with pytest.raises(StudyError, match=r"axis 'settle_s' = 0.6: settle_s = 0.6 must be in"):
        load_study(f)

    def no_cluster(*a, **k):
        raise AssertionError("a cluster was started")
    monkeypatch.setattr(executor, "make_client", no_cluster)
    assert cli.main(["sweep", str(f), "--out", str(tmp_path / "out")]) == 2
    assert "settle_s = 0.6 must be in" in capsys.readouterr().err
    f.write_text('[study]\nbase_run = "pulse-pd-loose"\n[grid]\nstart = ["rest", "teleport"]\n')
    with pytest.raises(StudyError, match="start = 'teleport' must be one of"):
        load_study(f)


def test_bad_settle_on_the_command_line(capsys, monkeypatch):
    import harness.experiment.runner as runner

    def no_run(*a, **k):
        raise AssertionError("a run was started")
    monkeypatch.setattr(runner, "run_scenario", no_run)
    assert cli.main(["run", "--scenario", "pulse", "--controller", "afcafl", "--t-end", "0.05",
                     "--settle", "0.2", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "settle_s = 0.2 must be in [0, t_end_s) = [0, 0.05) s" in err


# --- the campaign --------------------------------------------------------------------------

def test_campaign_baselines_are_its_own_undisturbed_runs():
    _, runs = load_campaign()
    assert _baseline_jobs(runs) == []  # every controller has a "none" run
    disturbed = [r for r in runs if r.disturbance != "none"]
    extra = _baseline_jobs(disturbed)  # one per controller entry, not one per disturbance
    assert len(extra) == 5 and all(e.disturbance == "none" for e in extra)
    assert len({e.baseline_key() for e in extra}) == 5
    on_path = [replace(r, start="on_path") for r in runs if r.disturbance == "none"]
    assert len(_baseline_jobs(disturbed + on_path)) == 5  # another start: another baseline


@pytest.mark.slow
def test_campaign_reports_the_new_metrics(tmp_path, plant_fmu):
    runs = [Scenario(disturbance=d, disturbance_params=p, mode="afcafl", coupling=c,
                     t_end_s=0.05, settle_s=0.03, record_every=1, controller_name="afcafl", disturbance_name=d)
            for d, p in (("none", {}), ("pulse", EARLY_PULSE)) for c in ("strong", "loose")]
    summary = run_campaign(runs, tmp_path, plant_fmu.parent, workers=2, progress=False,
                           figures=False)  # test_campaign.py's end-to-end test draws them
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert all(NEW_KEYS <= set(r) for r in doc["runs"])
    by = {(r["scenario"], r["coupling"]): r for r in doc["runs"]}
    assert by[("none", "strong")]["disturbance_error_mm"] == 0.0
    pulse = by[("pulse", "strong")]
    d = read_csv(str(tmp_path / "runs" / "pulse-afcafl-strong" / "result.csv"))
    b = read_csv(str(tmp_path / "runs" / "none-afcafl-strong" / "result.csv"))
    by_hand = np.max(np.hypot(d["plant.x"] - b["plant.x"], d["plant.y"] - b["plant.y"])) * 1e3
    assert pulse["disturbance_error_mm"] == pytest.approx(by_hand, rel=1e-6)  # CSV: 8+ digits
    assert pulse["baseline_diverged"] is False and pulse["settle_s"] == 0.03
    for key in (("none", "loose"), ("pulse", "loose")):  # diverged: no numbers
        assert by[key]["diverged"] and by[key]["settled_max_error_mm"] is None
        assert by[key]["disturbance_error_mm"] is None
    saved = json.loads((tmp_path / "runs" / "pulse-afcafl-strong" / "run.json").read_text())
    assert saved["summary"]["disturbance_error_mm"] == pulse["disturbance_error_mm"]
    report = (tmp_path / "report.md").read_text()
    assert "| disturbance | paper (max, AFCAFL) | controller | max | settled (t >= 0.03 s) " \
           "| disturbance |" in report
    assert f"{pulse['disturbance_error_mm']:.3g}" in report
    assert summary["runs"][0]["start"] == "rest"
    assert not list(tmp_path.glob("*.png")) and summary["cpu_s"]["figures"] == 0  # none drawn
