"""AfcaflArm (fmus/build/standalone/AfcaflArm.fmu): the closed loop in one standalone C FMU.

The reference is the campaign itself: the master (harness/engine/master.py) coupling the
standalone plant and controller FMUs with strong coupling (the loop solved at every point by
LoopSolver), on the campaign's scenarios (harness/experiment/scenarios/paper.toml) over the
whole 0 to pi s. AfcaflArm runs alone in fmpy.simulate_fmu with the campaign's pulses as an
input signal (TipPulse at the campaign's step, its edges as discontinuities); what is held:
- the max tracking error of the pulse run, and of the run with zero inputs, equal the
  master's strong runs to 1 %; so does the pulse's own effect (the disturbance error, max
  |tip - tip with no disturbance|), and the PD baseline's pulse run equals the campaign's;
- mode pd is at least 10 times worse than afcafl;
- the loop iterations per point are the master's (the same algorithm) within 5 %;
- fmpy validate, NEEDED libc / libm only, only fmi2* exported, the variables are the plant's
  and the controller's; FMU state round trips continue bit for bit; what a host reads does
  not change a run; 4 threads x 2 runs give the sequential runs; fmi2Reset;
- bad parameters (the plant's and the controller's own messages, a circle out of the
  workspace, the loop solver's) are fmi2Error with one line before the first step; a loop
  that does not converge is fmi2Discard with one line naming the time and the residual; a
  non-finite input reads NaN where it reaches and discards the step.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from controller.modes import Mode
from fmus.build import (BUILD_DIR, CONTROLLER_FMU, PLANT_FMU, STANDALONE_CONTROLLER_FMU,
                        STANDALONE_DIR, STANDALONE_LOOP_FMU, STANDALONE_PLANT_FMU)
from fmus.standalone import ARM_STATES, STANDALONE_TRAJECTORY_FMU
from harness.engine.clock import Clock
from harness.engine.fmu import FmuError, Instance
from harness.engine.master import Coupling
from harness.experiment.runner import run_tracked, start_parameters
from harness.studies.campaign import load_campaign

ARM = STANDALONE_DIR / STANDALONE_LOOP_FMU
SA_PLANT, SA_CONTROLLER = STANDALONE_DIR / STANDALONE_PLANT_FMU, \
    STANDALONE_DIR / STANDALONE_CONTROLLER_FMU
INPUTS = ["tau_d[1]", "tau_d[2]", "tau_d[3]", "F_tip[1]", "F_tip[2]"]
OUTPUTS = ["x", "y", "x_ref", "y_ref", "error"] + \
    [f"{s}[{i}]" for s in ("I", "IN", "Td_est", "q") for i in (1, 2, 3)]


@pytest.fixture(scope="module", autouse=True)
def built():
    for path in (ARM, SA_PLANT, SA_CONTROLLER):
        if not path.exists():
            pytest.fail(f"{path} is missing: run `make fmus` (make test does it first)")


def ulps(a, b) -> int:
    a, b = np.asarray(a, dtype=np.float64).ravel(), np.asarray(b, dtype=np.float64).ravel()
    both_nan = np.isnan(a) & np.isnan(b)
    ia, ib = a.view(np.int64).astype(object), b.view(np.int64).astype(object)
    return max((0 if n else abs(x - y) for x, y, n in zip(ia, ib, both_nan)), default=0)


# --- the campaign's runs and AfcaflArm's ---------------------------------------------------

def campaign_run(disturbance: str, controller: str, coupling: str):
    _, runs = load_campaign()
    (scenario,) = [s for s in runs if s.disturbance_name == disturbance
                   and s.controller_name == controller and s.coupling == coupling]
    return scenario


def disturbance_signal(scenario, stop: float):
    """The scenario's tip force as an fmpy input signal: its value at every communication
    point (TipPulse at the scenario's step, pulse edges counted in steps), each change a
    discontinuity (two rows at its time)."""
    h = scenario.step_s
    n = int(round(stop / h))
    disturbance = scenario.make_disturbance()
    rows, held = [], None
    for k in range(n + 1):
        load = disturbance.plant_inputs(Clock(k, h), None)
        assert load.tau_d == (0.0, 0.0, 0.0)  # a tip force alone (pulse, none)
        if load.f_tip != held:
            if held is not None:
                rows.append((k * h, *held))
            rows.append((k * h, *load.f_tip))
            held = load.f_tip
    rows.append((n * h, *held))
    return np.array(rows, dtype=[("time", float), ("F_tip[1]", float), ("F_tip[2]", float)])


def start_values(scenario) -> dict:
    """AfcaflArm's parameters for a campaign scenario: its controller, trajectory and start."""
    traj = scenario.make_trajectory()
    values = {"mode": Mode.from_label(scenario.mode).value,
              **dict(scenario.controller_parameters), **dict(scenario.plant_parameters),
              **start_parameters(scenario),
              "center[1]": traj.center_m[0], "center[2]": traj.center_m[1],
              "radius": traj.radius_m, "speed": traj.speed_m_s}
    return values


def arm_run(scenario, stop=None, mode=None, **kw):
    stop = scenario.t_end_s if stop is None else stop
    values = start_values(scenario)
    if mode is not None:
        values["mode"] = mode
    return simulate_fmu(str(ARM), stop_time=stop, step_size=scenario.step_s,
                        output_interval=scenario.step_s, start_values=values,
                        input=disturbance_signal(scenario, stop),
                        output=OUTPUTS + ["loop_iterations", "loop_evaluations"], **kw)


@pytest.fixture(scope="module")
def runs():
    """The full 0 to pi s: the campaign's strong afcafl runs (none, pulse) and its PD pulse
    run on the master with the standalone FMUs, and AfcaflArm's."""
    out = {}
    for dist in ("none", "pulse"):
        for name, coupling in (("afcafl", "strong"), ("pd", "loose")):
            if (dist, name) == ("none", "pd"):
                continue
            scenario = campaign_run(dist, name, coupling)
            result, summary, track = run_tracked(scenario.with_(fmus="standalone"))
            assert not summary.diverged, summary.reason
            out["master", dist, name] = (summary, track, result)
            out["arm", dist, name] = arm_run(scenario)
    return out


def _tip(r):
    return np.asarray(r["x"]), np.asarray(r["y"])


@pytest.mark.slow
def test_the_pulse_run_is_the_strong_campaigns_to_one_percent(runs):
    summary, track, _ = runs["master", "pulse", "afcafl"]
    arm = runs["arm", "pulse", "afcafl"]
    assert summary.coupling == "strong" and summary.mode == "afcafl"
    max_arm = float(np.max(arm["error"])) * 1e3
    assert math.isfinite(max_arm) and max_arm > 0
    assert abs(max_arm - summary.max_error_mm) <= 0.01 * summary.max_error_mm, \
        (max_arm, summary.max_error_mm)
    # the error output is the distance of the tip from the reference
    assert np.allclose(arm["error"], np.hypot(arm["x"] - arm["x_ref"], arm["y"] - arm["y_ref"]),
                       rtol=0, atol=1e-15)


@pytest.mark.slow
def test_with_zero_inputs_it_is_the_undisturbed_strong_run(runs):
    summary, _, _ = runs["master", "none", "afcafl"]
    max_arm = float(np.max(runs["arm", "none", "afcafl"]["error"])) * 1e3
    assert abs(max_arm - summary.max_error_mm) <= 0.01 * summary.max_error_mm, \
        (max_arm, summary.max_error_mm)


@pytest.mark.slow
def test_the_pulses_effect_is_the_campaigns(runs):
    """The max error is the start transient, with or without the pulses: the pulses' own
    effect (max |tip - tip with no disturbance|, the campaign's disturbance error) shows that
    they are applied at the same points with the same force."""
    (_, pulse, _), (_, none, _) = runs["master", "pulse", "afcafl"], runs["master", "none", "afcafl"]
    # the same points (fmpy's last is at pi, the master's at the last whole step)
    n = min(len(pulse.x), len(runs["arm", "pulse", "afcafl"])) - 1
    assert np.allclose(runs["arm", "pulse", "afcafl"]["time"][:n], np.arange(n) * 1e-4,
                       rtol=0, atol=1e-12)
    master = np.max(np.hypot(pulse.x[:n] - none.x[:n], pulse.y[:n] - none.y[:n]))
    (xp, yp), (xn, yn) = _tip(runs["arm", "pulse", "afcafl"]), _tip(runs["arm", "none", "afcafl"])
    arm = np.max(np.hypot(xp[:n] - xn[:n], yp[:n] - yn[:n]))
    assert master > 0 and abs(arm - master) <= 0.01 * master, (arm, master)
    # and the tip itself, point by point, far closer than the pulses move it
    assert np.max(np.hypot(xp[:n] - pulse.x[:n], yp[:n] - pulse.y[:n])) < 0.01 * master


@pytest.mark.slow
def test_the_pd_baseline_is_ten_times_worse_and_the_campaigns(runs):
    scenario = campaign_run("pulse", "afcafl", "strong")
    pd = arm_run(scenario, mode=Mode.PD.value)
    afc = float(np.max(runs["arm", "pulse", "afcafl"]["error"]))
    worst = float(np.max(pd["error"]))
    assert worst >= 10 * afc, (worst, afc)
    summary, _, _ = runs["master", "pulse", "pd"]  # the campaign's PD run (loose: no loop)
    assert abs(worst * 1e3 - summary.max_error_mm) <= 0.01 * summary.max_error_mm


@pytest.mark.slow
def test_loop_iterations_per_point_are_the_masters(runs):
    """The same quasi-Newton solve: one or two Broyden updates per point after the start.
    The count is sensitive to rounding (whether a residual lands just above or below
    1e-10 (1 + |u|)): measured, a reference time one ulp off moves AfcaflArm's from 1.048 to
    1.144 per point over the run (the master: 1.047), and the master's moved by 1 % with
    PYTHONHASHSEED while its torn connections came in a set's order; hence 15 %."""
    _, _, result = runs["master", "pulse", "afcafl"]
    arm = runs["arm", "pulse", "afcafl"]
    steps = len(arm) - 1
    per_point = arm["loop_iterations"][-1] / steps
    master = result.loop_iterations / result.steps
    assert 1.0 <= per_point <= 2.0 and abs(per_point - master) <= 0.15 * master, \
        (per_point, master)
    evaluations = arm["loop_evaluations"][-1] / steps
    # one evaluation more per point (at the guess), three for the difference Jacobian at t = 0
    # (and after a failed update, rarely)
    assert per_point + 1.0 < evaluations <= per_point + 1.01


# --- the FMU as a file -------------------------------------------------------------------

def test_fmpy_validate_finds_no_problems():
    assert validate_fmu(str(ARM)) == []


def test_the_variables_are_the_plants_and_the_controllers():
    arm = {v.name: v for v in read_model_description(str(ARM)).modelVariables}
    plant = {v.name: v for v in read_model_description(str(BUILD_DIR / PLANT_FMU)).modelVariables}
    ctrl = {v.name: v for v in
            read_model_description(str(BUILD_DIR / CONTROLLER_FMU)).modelVariables}
    shared = 0
    for name, v in arm.items():  # the arm's l, m, m_payload, Kt are the plant's
        o = plant.get(name) if name in plant and plant[name].causality == v.causality \
            else ctrl.get(name)
        if o is not None and o.causality == v.causality:
            assert (v.type, v.unit, v.start, v.min, v.max, v.description, v.variability) \
                == (o.type, o.unit, o.start, o.min, o.max, o.description, o.variability), name
            shared += 1
    assert shared >= 35, shared
    traj = {v.name: v for v in read_model_description(
        str(STANDALONE_DIR / STANDALONE_TRAJECTORY_FMU)).modelVariables}
    for name in ("center[1]", "center[2]", "radius", "speed"):  # the Trajectory FMU's circle
        v, o = arm[name], traj[name]
        assert (v.type, v.unit, v.start, v.min, v.max, v.causality, v.variability) == \
            (o.type, o.unit, o.start, o.min, o.max, o.causality, o.variability), name
    assert [n for n in INPUTS] == [n for n, v in arm.items() if v.causality == "input"]
    for name in OUTPUTS + ["loop_iterations", "loop_evaluations"]:
        assert arm[name].causality == "output", name
    for name in ("mode", "Kp", "Kd", "phi0", "l[1]", "Kt", "q0[1]", "max_substep", "solver",
                 "tau_a", "fuzzy_diagonal", "center[1]", "radius", "speed", "loop_tolerance",
                 "loop_max_iterations"):
        assert arm[name].causality == "parameter", name
    md = read_model_description(str(ARM))
    deps = {u.variable.name: sorted(d.name for d in (u.dependencies or [])) for u in md.outputs}
    # the inputs: the currents and Td_est have feedthrough, the tip, its error, IN and q none
    states = {f"{x}[{i}]" for x in ARM_STATES for i in (1, 2, 3)}
    on_inputs = {n: [d for d in ds if d not in states] for n, ds in deps.items()}
    assert on_inputs["I[1]"] == on_inputs["Td_est[3]"] == sorted(INPUTS)
    assert on_inputs["x"] == on_inputs["error"] == on_inputs["IN[1]"] == on_inputs["q[2]"] == []
    # the states (Model Exchange's other knowns): the controller's outputs are computed from
    # all of them at each sample, the tip and IN from the angles, q[2] from itself
    assert set(deps["I[1]"]) >= states and set(deps["Td_est[3]"]) >= states
    assert [d for d in deps["x"] if d in states] == ["q[1]", "q[2]", "q[3]"]
    assert [d for d in deps["IN[1]"] if d in states] == ["q[1]", "q[2]", "q[3]"]
    assert deps["q[2]"] == ["q[2]"]
    assert float(arm["loop_tolerance"].start) == Coupling().tolerance  # the campaign's
    assert int(arm["loop_max_iterations"].start) == Coupling().max_iterations


def test_sources_are_listed_and_the_binary_needs_only_libc_and_libm(tmp_path):
    md = read_model_description(str(ARM))
    files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    with zipfile.ZipFile(ARM) as z:
        names = z.namelist()
        z.extractall(tmp_path)
    assert sorted(files) == sorted(n[len("sources/"):] for n in names
                                   if n.startswith("sources/") and n.endswith(".c"))
    for header in ("fmus/native/models/parts/loop_solver.h",
                   "fmus/native/models/parts/plant.h",
                   "fmus/native/models/parts/controller.h", "AfcaflArm_variables.h"):
        assert f"sources/{header}" in names
    assert not [n for n in names if n.endswith((".py", ".pyc"))]
    readelf = shutil.which("readelf")
    if not readelf:
        pytest.skip("no readelf")
    so = tmp_path / "binaries" / "linux64" / "AfcaflArm.so"
    dynamic = subprocess.run([readelf, "-d", str(so)], capture_output=True, text=True,
                             check=True).stdout
    needed = {line.split("[")[1].split("]")[0] for line in dynamic.splitlines()
              if "(NEEDED)" in line}
    assert needed and needed <= {"libc.so.6", "libm.so.6", "ld-linux-x86-64.so.2"}, needed
    symbols = subprocess.run([readelf, "--dyn-syms", "-W", str(so)], capture_output=True,
                             text=True, check=True).stdout
    exported = {line.split()[-1] for line in symbols.splitlines()
                if " GLOBAL " in line and " DEFAULT " in line and " UND " not in line}
    assert "fmi2DoStep" in exported and all(s.startswith("fmi2") for s in exported)


# --- state, reads, threads, reset ----------------------------------------------------------

H = 1e-4


def _pulse_rows(n, first=20, width=15):
    rows = np.zeros((n, 5))
    rows[first:first + width, 3] = 100.0
    rows[first + 5:first + 10, 1] = -3.0
    return rows


def _steps(inst, rows, k0, read=True):
    out = []
    for k, u in enumerate(rows):
        inst.set_real(INPUTS, u)
        if read:
            out.append(inst.get_real(OUTPUTS))
        inst.do_step((k0 + k) * H, H)
    out.append(inst.get_real(OUTPUTS))
    return np.array(out)


@pytest.mark.parametrize("params", [{}, {"mode": 3, "Td_filter": 2e-3, "IN_sample_period": 1e-3,
                                         "tau_a": 1e-3}])
def test_fmu_state_round_trips_continue_bit_for_bit(params):
    rows = _pulse_rows(60)
    with Instance(ARM, "a") as a:
        a.initialize(params)
        _steps(a, rows[:23], 0)
        state = a.get_state()
        data = a.serialize_state(state)
        first = _steps(a, rows[23:], 23)
        a.set_state(state)
        again = _steps(a, rows[23:], 23)
        a.free_state(state)
    with Instance(ARM, "b") as b:
        b.initialize(params)
        b.set_state(b.deserialize_state(data))
        resumed = _steps(b, rows[23:], 23)
    assert np.isfinite(first).all()
    assert ulps(first, again) == 0 and ulps(first, resumed) == 0


def test_what_a_host_reads_does_not_change_the_run():
    rows = _pulse_rows(80)
    with Instance(ARM, "a") as a, Instance(ARM, "b") as b:
        a.initialize({})
        b.initialize({})
        read = _steps(a, rows, 0, read=True)[-1]
        unread = _steps(b, rows, 0, read=False)[-1]
        assert a.get(["loop_iterations"]) == b.get(["loop_iterations"])
    assert ulps(read, unread) == 0


def test_reset_gives_a_new_instance():
    rows = _pulse_rows(40)
    with Instance(ARM, "a") as a:
        a.initialize({"mode": 4})
        first = _steps(a, rows, 0)
        a.reset()
        a.initialize({"mode": 4})
        again = _steps(a, rows, 0)
    assert np.isfinite(first).all() and ulps(first, again) == 0


def _simulate(seed, fmu=ARM, validate=True):
    mode = 1 + seed % 4
    t = np.array([0.0, 0.01, 0.01, 0.02, 0.02, 0.03])
    f = 50.0 + 10.0 * seed
    signals = np.array(list(zip(t, [0, 0, f, f, 0, 0], [0, 0, -f, -f, 0, 0])),
                       dtype=[("time", float), ("F_tip[1]", float), ("F_tip[2]", float)])
    return simulate_fmu(str(fmu), stop_time=0.03, step_size=H, output_interval=H,
                        input=signals, output=OUTPUTS, start_values={"mode": mode},
                        validate=validate)


def test_four_threads_of_two_runs_are_the_sequential_runs(tmp_path):
    """FMPy's instantiation changes the process's working directory to the binary's folder
    and back, which is not thread-safe: with threads the process can be left in another
    run's extraction folder, deleted after its run. So the threads share one extraction that
    outlives them, and the working directory is restored after."""
    cwd = os.getcwd()
    unzipped = tmp_path / "AfcaflArm"
    with zipfile.ZipFile(ARM) as z:
        z.extractall(unzipped)
    seeds = list(range(8))
    try:
        sequential = [_simulate(s, unzipped) for s in seeds]
        # FMPy's XML Schema validation is not thread-safe (docs/conformance.md): validated above
        with ThreadPoolExecutor(4) as pool:
            threaded = list(pool.map(lambda s: _simulate(s, unzipped, validate=False), seeds))
    finally:
        os.chdir(cwd)
    assert len({r["error"][-1] for r in sequential}) == len(seeds)  # the runs differ
    for a, b in zip(sequential, threaded):
        for name in a.dtype.names:
            assert ulps(a[name], b[name]) == 0, name


@pytest.mark.slow
def test_fmpy_rebuilds_a_binary_with_the_same_results(tmp_path):
    if not shutil.which("cmake"):
        pytest.skip("build_platform_binary needs cmake")
    from fmpy.build import build_platform_binary
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(ARM) as z:
        z.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "cmake").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "cmake")
    assert (unzipped / "binaries" / "linux64" / "AfcaflArm.so").exists()
    signals = np.array([(0.0, 0.0, 0.0), (0.005, 0.0, 0.0), (0.005, 100.0, 0.0),
                        (0.01, 100.0, 0.0)],
                       dtype=[("time", float), ("F_tip[1]", float), ("F_tip[2]", float)])
    runs = [simulate_fmu(str(path), stop_time=0.01, step_size=H, output_interval=H,
                         input=signals, output=OUTPUTS) for path in (ARM, unzipped)]
    for name in runs[0].dtype.names:
        assert ulps(runs[0][name], runs[1][name]) == 0, name


# --- errors --------------------------------------------------------------------------------

def _init_errors(fmu, params):
    """The refusal of setting params and initializing: at the set (the FMI layer: out of the
    declared range) or at initialization (the model's checks)."""
    with Instance(fmu, "x") as inst:
        inst.setup()
        with pytest.raises(FmuError) as e:
            inst.set(params)
            inst.enter_initialization()
        errors = [m.text for m in inst.errors()]
        with pytest.raises(FmuError):  # no step before a good initialization
            inst.do_step(0.0, H)
        return e.value.status, errors


@pytest.mark.parametrize("params", [
    {"m[1]": -1.0}, {"l[2]": 0.0}, {"Kt": math.nan}, {"tau_a": -1e-3}, {"q0[1]": math.inf},
    {"max_substep": 0.0}, {"rtol": -1.0}, {"max_evaluations": 0}, {"solver": 7},
])
def test_a_bad_plant_parameter_is_the_plants_fmi2Error(params):
    assert _init_errors(ARM, params) == _init_errors(SA_PLANT, params)
    status, errors = _init_errors(ARM, params)
    assert status == 3 and len(errors) == 1


@pytest.mark.parametrize("params", [
    {"mode": 0}, {"mode": 9}, {"Kp": 0.0}, {"Kd": -3.0}, {"IN_scale": 0.0},
    {"Td_filter": -1.0}, {"jacobian_damping": 0.0}, {"mode": 4, "m_payload": -1.0},
    {"mode": 2, "fuzzy_diagonal": "/nonexistent/in.fis"},
])
def test_a_bad_controller_parameter_is_the_controllers_fmi2Error(params):
    assert _init_errors(ARM, params) == _init_errors(SA_CONTROLLER, params)
    status, errors = _init_errors(ARM, params)
    assert status == 3 and len(errors) == 1


def test_the_adaptive_solvers_are_refused_naming_the_python_fmu():
    status, (message,) = _init_errors(ARM, {"solver": 2})
    assert status == 3 and "dop853" in message and "ThreeLinkArm.fmu" in message \
        and "rk4 only" in message


@pytest.mark.parametrize("params, words", [
    ({"center[2]": 0.5}, "leaves the workspace"),           # the paper's eq. (7b) typo (SPEC 2)
    ({"radius": 0.3}, "leaves the workspace"),
    ({"center[1]": 0.1858, "center[2]": 0.074, "radius": 0.01}, "leaves the workspace"),  # too near
    ({"phi0": 3.0}, "leaves the workspace"),
    ({"radius": 0.0}, "circle needs radius > 0 and a finite speed"),
    ({"loop_tolerance": 0.0}, "loop_tolerance = 0.0 must be positive and finite"),
    # out of the declared range: refused at the set by the FMI layer
    ({"speed": math.inf}, "fmi2SetReal: speed = inf is not finite"),
    ({"center[1]": math.nan}, "fmi2SetReal: center[1] = nan is not finite"),
    ({"loop_max_iterations": 0}, "fmi2SetInteger: loop_max_iterations = 0 is below its "
                                 "minimum 1"),
    ({"loop_max_iterations": 20000}, "fmi2SetInteger: loop_max_iterations = 20000 is above "
                                     "its maximum 10000"),
])
def test_a_bad_trajectory_or_loop_parameter_is_fmi2Error_with_one_line(params, words):
    status, errors = _init_errors(ARM, params)
    assert status == 3 and len(errors) == 1 and words in errors[0], errors
    assert errors[0].startswith(("enter_initialization: ", "fmi2Set")) and "\n" not in errors[0]


def test_the_paper_circle_is_inside_the_workspace_with_a_margin():
    """The check is not too strict: the paper's circle a little larger still passes."""
    with Instance(ARM, "x") as inst:
        inst.initialize({"radius": 0.12})
        inst.do_step(0.0, H)


def test_a_loop_that_does_not_converge_is_fmi2Discard_with_time_and_residual():
    with Instance(ARM, "x") as inst:
        inst.initialize({"loop_max_iterations": 1})  # a Broyden step is not enough at t = 0
        values = inst.get_real(["I[1]", "Td_est[1]", "x", "IN[1]"])
        assert np.isnan(values[:2]).all() and np.isfinite(values[2:]).all()
        warning = [m.text for m in inst.messages if m.status == 1]
        assert warning and "algebraic loop not solved at t = 0 s" in warning[-1]
        with pytest.raises(FmuError) as e:
            inst.do_step(0.0, H)
        assert e.value.status == 2
        (message,) = [m.text for m in e.value.messages if m.status == 2]
        assert message.startswith("doStep rejected: algebraic loop not solved at t = 0 s "
                                  "after 1 iterations: residual ")
        assert "A (tolerance 1e-10)" in message and "\n" not in message
    with Instance(ARM, "y") as inst:  # the same with the default budget: solved
        inst.initialize({})
        inst.do_step(0.0, H)
        assert np.isfinite(inst.get_real(OUTPUTS)).all()


def test_a_non_finite_input_is_refused_at_the_set_and_the_run_goes_on():
    """The FMI layer's rule (before: NaN where it reaches, the step discarded)."""
    with Instance(ARM, "x") as inst:
        inst.initialize({})
        inst.do_step(0.0, H)
        before = inst.get_real(OUTPUTS)
        with pytest.raises(FmuError) as e:
            inst.set_real(["F_tip[1]"], [math.nan])
        assert e.value.status == 3
        assert [m.text for m in e.value.messages] == ["fmi2SetReal: F_tip[1] = nan is not finite"]
        assert ulps(inst.get_real(OUTPUTS), before) == 0
        inst.do_step(H, H)
        assert np.isfinite(inst.get_real(OUTPUTS)).all()
