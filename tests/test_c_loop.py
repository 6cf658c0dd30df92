"""The master's stepping loop in C (harness/engine/cloop.c) against the Python loop, the
reference: the same recorded doubles, summaries, errors and fallbacks."""
import math
from dataclasses import replace

import numpy as np
import pytest

from harness.engine import fmu as fmu_module
from harness.engine.clock import Clock
from harness.engine.master import C_CHUNK
from harness.experiment.runner import RECORD, TrackingMonitor, build_master, run_tracked
from harness.experiment.scenario import Scenario
from harness.studies.campaign import paper_scenarios

pytestmark = pytest.mark.skipif(not hasattr(fmu_module._fmi_calls, "loop_plan"),
                                reason="harness.engine._fmi_calls is not built")

# the runs over their first second (every divergence, the latest at 0.104 s, and two pulses;
# the other 2.1 s step through the same code); the Python FMUs cost a hundred times more per
# step: their runs end after the first pulse
T_END_S = {"standalone": 1.0, "python": 0.42}
CAMPAIGN = [(flavour, i) for flavour in T_END_S for i in range(len(paper_scenarios()[1]))]


def _campaign_run(flavour: str, number: int) -> Scenario:
    s = paper_scenarios(fmus=flavour)[1][number]
    return replace(s, t_end_s=T_END_S[flavour])


def _both(scenario: Scenario):
    """(C, Python): each (RunResult, summary dict without the wall time, TipTrack)."""
    out = []
    for loop in ("c", "python"):
        result, summary, track = run_tracked(scenario, loop=loop)
        assert result.loop == loop, result.why_python
        summary = summary.to_dict()
        for key in ("wall_s", "loop"):
            summary.pop(key)
        out.append((result, summary, track))
    return out


def _assert_same(c, python):
    (rc, sc, tc), (rp, sp, tp) = c, python
    assert rc.data.dtype == rp.data.dtype
    assert rc.data.tobytes() == rp.data.tobytes()  # bit for bit, every recorded value
    assert sc == sp  # errors, IN ranges, divergence time and reason, loop iterations
    assert tc.x.tobytes() == tp.x.tobytes() and tc.y.tobytes() == tp.y.tobytes()
    assert (rc.steps, rc.residual_evaluations) == (rp.steps, rp.residual_evaluations)


@pytest.mark.slow
@pytest.mark.parametrize("flavour, number", CAMPAIGN)
def test_every_campaign_run_records_the_same_doubles_in_both_loops(flavour, number,
                                                                    standalone_build):
    c, python = _both(_campaign_run(flavour, number))
    _assert_same(c, python)
    assert len(c[0].data) > 1


@pytest.mark.slow
@pytest.mark.parametrize("coupling, jacobi", [("strong", False), ("loose", True),
                                              ("loose", False)])
def test_source_fmus_in_the_loop_record_the_same_doubles(coupling, jacobi, standalone_build):
    """sources = "fmu": the reference and the load from Trajectory.fmu and Disturbance.fmu,
    coupled as the Python sources are (the master's source instances)."""
    s = Scenario(disturbance="spring", mode="afcafl", coupling=coupling, jacobi=jacobi,
                 step_s=1e-4, t_end_s=0.3, fmus="standalone", sources="fmu", record_every=1)
    _assert_same(*_both(s))


@pytest.mark.slow
@pytest.mark.parametrize("disturbance, params", [
    ("sine", {"amplitude_nm": [3.0, 2.0, 1.0], "frequency_hz": 5.0}),
    ("torque", {"start_s": 0.05}),
    ("spring", {"horizontal_only": False, "stiffness_n_m": 200.0})])
@pytest.mark.parametrize("trajectory", ["line", "figure8"])
def test_every_native_source_gives_the_python_values(disturbance, params, trajectory,
                                                     standalone_build):
    s = Scenario(disturbance=disturbance, disturbance_params=params, trajectory=trajectory,
                 trajectory_params={}, mode="afc_model", coupling="loose", step_s=1e-4,
                 t_end_s=0.2, fmus="standalone", record_every=1)
    _assert_same(*_both(s))


def test_a_run_longer_than_a_chunk_with_every_point_recorded(standalone_build):
    s = Scenario(disturbance="pulse", mode="afcafl", coupling="strong", step_s=1e-4,
                 t_end_s=(2 * C_CHUNK + 7) * 1e-4, fmus="standalone", record_every=1)
    c, python = _both(s)
    _assert_same(c, python)
    assert len(c[0].data) == 2 * C_CHUNK + 8


def test_an_fmu_error_names_the_fmu_the_function_and_the_time(standalone_build):
    """The plant given a sub-step so small that the first step would take more sub-steps
    than the FMU allows rejects it, which the C loop reports as the Python loop does."""
    s = Scenario(disturbance="pulse", mode="afc_model", coupling="loose", step_s=1e-4,
                 t_end_s=0.01, fmus="standalone", sources="fmu")
    reasons = []
    for loop in ("c", "python"):
        with build_master(s, loop=loop) as master:
            plant = master.components["plant"]
            master.components["plant"] = replace(plant, parameters={**plant.parameters,
                                                                    "max_substep": 1e-13})
            result = master.run(s.step_s, s.t_end_s, RECORD, monitor=TrackingMonitor())
        assert result.loop == loop and result.diverged and result.steps == 1
        reasons.append((result.reason, result.diverged_at_s, result.data.tobytes()))
    assert reasons[0] == reasons[1]
    assert reasons[0][0].startswith("plant: fmi2DoStep returned discard: doStep rejected: the "
                                    "step from 0 s to 0.0001 s needs 1e+09 RK4 sub-steps")
    assert reasons[0][1] == pytest.approx(1e-4)


def test_a_failing_step_ends_the_run_as_in_the_python_loop(standalone_build):
    """The PD baseline, strongly coupled at 1 ms, goes unstable: the plant rejects a step."""
    s = Scenario(disturbance="spring", mode="pd", coupling="strong", step_s=1e-3,
                 t_end_s=1.0, fmus="standalone")
    c, python = _both(s)
    _assert_same(c, python)
    assert c[0].diverged and c[0].reason.startswith("plant: fmi2DoStep returned")


def test_the_python_loop_runs_what_the_c_loop_cannot(standalone_build, monkeypatch):
    noisy = Scenario(mode="afc_model", coupling="loose", step_s=1e-3, t_end_s=0.05,
                     fmus="standalone", noise={"q": 1e-4})
    result, summary, _ = run_tracked(noisy)
    assert result.loop == summary.loop == "python"
    assert result.why_python == "the noise source has no native form"
    plain = replace(noisy, noise={})
    with build_master(plain) as master:  # the timing hook times the Python loop
        assert master.run(1e-3, 0.05, RECORD, timing={}).loop == "python"
    assert run_tracked(plain)[1].loop == "c"
    monkeypatch.setattr(fmu_module, "_fmi_calls", None)
    result = run_tracked(plain)[0]
    assert (result.loop, result.why_python) == ("python", "harness.engine._fmi_calls is not built")


def test_the_monitor_block_is_the_monitor_point_by_point():
    """update_block: the same statistics and the same end as update at every point (NaN
    among the IN values, a non-finite tip, a point over the bound)."""
    rng = np.random.default_rng(3)
    for case in range(40):
        rows = rng.normal(scale=0.02, size=(50, 7))
        rows[rng.random(50) < 0.1, 4 + case % 3] = math.nan
        if case % 5 == 3:  # signed zeros as the smallest and the largest IN values: the
            a, b = 4 + case % 3, 4 + (case + 1) % 3  # first of equals is kept
            rows[:, a], rows[:, b] = np.abs(rows[:, a]), -np.abs(rows[:, b])
            for column in (a, b):
                rows[rng.random(50) < 0.3, column] = 0.0
                rows[rng.random(50) < 0.3, column] = -0.0
        if case % 6 == 4:  # the tip on the reference: errors of +0.0
            rows[::3, 2:4] = rows[::3, 0:2]
        if case % 4 == 1:
            rows[30 + case % 7, case % 4] = math.nan
        if case % 4 == 2:
            rows[25:, 0] += 1.0  # over the 0.5 m bound from point 25
        first = 10 * case
        by_point, block = (TrackingMonitor(settle_step=first + case % 20) for _ in range(2))
        end = None
        for j, values in enumerate(rows.tolist()):
            why = by_point.update(Clock(first + j, 1e-4), values)
            if why:
                end = (first + j, why)
                break
        # in two blocks, as the C loop's chunks come: the statistics carry over
        got = block.update_block(first, rows[:17]) or block.update_block(first + 17, rows[17:])
        assert got == end
        for name in ("max_m", "sum_sq", "count", "settled_max_m", "settled_count", "in_min",
                     "in_max"):
            got, want = getattr(block, name), getattr(by_point, name)
            assert repr(got) == repr(want), (case, name)  # repr: -0.0 is not 0.0
        assert block.x == by_point.x and block.y == by_point.y


def test_a_bad_plan_is_a_one_line_error():
    with pytest.raises(KeyError, match="the plan has no instances"):
        fmu_module._fmi_calls.loop_plan({})
    with pytest.raises(TypeError, match="plan must be a dict"):
        fmu_module._fmi_calls.loop_plan([])


@pytest.mark.parametrize("flavour", ["standalone", "python"])
def test_instances_reset_for_reuse_give_the_doubles_of_new_ones(flavour, standalone_build):
    """The campaign's workers reuse their instances (fmi2Reset) from run to run."""
    from harness.engine.fmu import InstancePool
    pool = InstancePool()
    runs = [Scenario(disturbance="spring", mode="afcafl", coupling="strong", step_s=1e-4,
                     t_end_s=0.02, fmus=flavour, record_every=1),
            Scenario(disturbance="pulse", mode="pd", coupling="loose", step_s=1e-4,
                     t_end_s=0.02, fmus=flavour, record_every=1,
                     disturbance_params={"first_s": 0.01})]
    for s in runs + runs:
        fresh, reused = run_tracked(s)[0], run_tracked(s, pool=pool)[0]
        assert reused.data.tobytes() == fresh.data.tobytes()
        assert (reused.loop_iterations, reused.steps) == (fresh.loop_iterations, fresh.steps)


def test_a_spring_that_reads_no_tip_is_a_bad_plan(standalone_build):
    """The plan's checks: the spring's load needs the tip it reads."""
    s = Scenario(disturbance="spring", mode="afc_model", coupling="loose", step_s=1e-3,
                 t_end_s=0.01, fmus="standalone")
    with build_master(s) as master:
        master.initialize(s.step_s, s.t_end_s)
        plan, why = master._c_plan(s.step_s, 10, RECORD, 1, None)
        assert plan is not None, why
        spec, read, write, last = plan["sources"][1]
        plan["sources"][1] = (spec, -1, write, last)
        with pytest.raises(ValueError, match="source type 2 kind 4: bad parameters"):
            fmu_module._fmi_calls.loop_plan(plan)
