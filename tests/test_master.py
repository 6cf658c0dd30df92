"""The co-simulation master with the two FMUs, against the libraries' direct loop."""
import math

import numpy as np
import pytest

from controller.estimators import DIAGONAL_FILE, FULL_FILE, FuzzyInertia, ModelInertia
from controller.law import ControllerConfig, Mode
from harness.experiment.direct import run_direct
from harness.experiment.disturbances import PAPER_DISTURBANCES
from fmus.build import PLANT_FMU
from harness.engine.master import Component, Coupling, LoopNotConverged, Master, Source
from harness.experiment.flavours import flavour_dir
from harness.experiment.runner import build_master, run_scenario
from harness.experiment.scenario import Scenario
from plant import PAPER_ARM

ESTIMATORS = {"afc_model": lambda: ModelInertia(PAPER_ARM),
              "afcafl_full": lambda: FuzzyInertia.from_file(FULL_FILE),
              "afcafl": lambda: FuzzyInertia.from_file(DIAGONAL_FILE),
              "pd": lambda: FuzzyInertia.from_file(DIAGONAL_FILE)}


@pytest.mark.parametrize("controller, coupling, step, tolerance", [
    ("afc_model", "loose", 1e-3, 0.0), ("afcafl_full", "loose", 1e-3, 0.0),
    ("pd", "loose", 2e-4, 0.0), ("afcafl", "strong", 1e-3, 1e-8),
])
@pytest.mark.slow
@pytest.mark.parametrize("disturbance", ["pulse", "spring"])
def test_fmu_cosimulation_reproduces_the_library_loop(controller, coupling, step, tolerance,
                                                      disturbance):
    """Same physics, same law, same coupling semantics: the same numbers (the strong loop is
    solved to 1e-10 by two different solvers)."""
    s = Scenario(disturbance=disturbance, mode=controller, coupling=coupling, step_s=step,
                 t_end_s=1.0)
    _, summary = run_scenario(s)
    direct = run_direct(ControllerConfig(mode=Mode.from_label(controller)),
                        ESTIMATORS[controller](), PAPER_DISTURBANCES[disturbance](), h_s=step,
                        t_end_s=1.0, coupling=coupling)
    assert not summary.diverged
    assert summary.max_error_mm == pytest.approx(direct.max_error_mm, rel=tolerance, abs=0)


def test_sampled_diagonal_in_diverges_and_is_recorded():
    s = Scenario(disturbance="none", mode="afcafl", coupling="loose", step_s=1e-4,
                 t_end_s=0.5)
    result, summary = run_scenario(s)
    assert summary.diverged and summary.diverged_at_s < 0.005
    assert "tracking error" in summary.reason
    assert len(result.data) >= 1 and result.data["time"][-1] == pytest.approx(summary.diverged_at_s)


def test_strong_coupling_solves_the_loop_at_every_point():
    s = Scenario(disturbance="torque", mode="afcafl", coupling="strong", step_s=1e-4,
                 t_end_s=0.05, record_every=1)
    result, summary = run_scenario(s)
    assert not summary.diverged
    assert summary.loop_iterations <= 3 * summary.steps + 10  # Broyden keeps it at a few


def test_unsolvable_loop_ends_the_run_with_time_and_residual(monkeypatch):
    s = Scenario(disturbance="none", mode="afcafl", coupling="strong", step_s=1e-4,
                 t_end_s=0.01)
    master = build_master(s)
    master.coupling = Coupling(kind="strong", tolerance=1e-300, max_iterations=2)
    with master, pytest.raises(LoopNotConverged, match="not solved at t = 0 s .* residual"):
        master.run(s.step_s, s.t_end_s, ["plant.x"])  # at t = 0 it is a configuration error


@pytest.mark.slow
def test_pulse_edges_fall_on_communication_points():
    s = Scenario(disturbance="pulse", mode="afc_model", coupling="loose", step_s=1e-4,
                 t_end_s=0.92, record_every=1)
    result, _ = run_scenario(s)
    t, f = result.data["time"], result.data["plant.F_tip[1]"]
    k = np.rint(t / 1e-4).astype(int)
    on = f > 0
    assert set(np.unique(f)) == {0.0, 100.0}
    assert np.array_equal(k[on], np.r_[np.arange(4000, 4100), np.arange(9000, 9100)])


def test_pulse_that_misses_the_grid_is_a_clear_error():
    with pytest.raises(ValueError, match="not a whole number of communication steps"):
        run_scenario(Scenario(disturbance="pulse", mode="pd", coupling="loose",
                              step_s=3e-4, t_end_s=0.5))


def test_jacobi_order_runs_and_differs_from_gauss_seidel():
    base = Scenario(disturbance="none", mode="afc_model", coupling="loose", step_s=1e-4,
                    t_end_s=0.2)
    _, gs = run_scenario(base)
    _, jacobi = run_scenario(base.with_(jacobi=True))
    assert not gs.diverged and not jacobi.diverged
    assert jacobi.max_error_mm != gs.max_error_mm


def test_results_are_structured_arrays_with_time_first():
    result, _ = run_scenario(Scenario(mode="afc_model", coupling="loose", step_s=1e-3,
                                      t_end_s=0.1, record_every=10))
    assert result.data.dtype.names[0] == "time"
    assert len(result.data) == 11 and math.isclose(result.data["time"][-1], 0.1)


def test_recorded_columns_are_the_named_variables_in_any_order():
    """Names of the two instances interleaved: each column holds its own variable."""
    s = Scenario(mode="afc_model", coupling="loose", step_s=1e-3, t_end_s=0.02)
    names = ["controller.I[2]", "plant.q[3]", "controller.x_ref", "plant.x", "plant.q[1]",
             "controller.IN[1]"]
    with build_master(s) as master:
        result = master.run(s.step_s, s.t_end_s, names)
        last = {n: master.instances[n.split(".")[0]].get([n.split(".", 1)[1]])[0]
                for n in names}
    assert list(result.data.dtype.names) == ["time"] + names
    assert [result.data[n][-1] for n in names] == [last[n] for n in names]
    assert len(set(last.values())) == len(names)  # distinct values: a swap would show


def test_a_source_writes_only_when_its_values_change(monkeypatch):
    """The pulse is zero most of the time: its zeros are set once, then each edge; the
    reference changes at every point and is set at every point."""
    import harness.engine.fmu as fmu_module
    counts = {}

    def counting(method):
        def set_(self, values=None):
            counts[self.names[0]] = counts.get(self.names[0], 0) + 1
            return method(self, values)
        return set_
    monkeypatch.setattr(fmu_module, "_fmi_calls", None)  # the ports' methods: countable
    monkeypatch.setattr(fmu_module.RealPort, "set", counting(fmu_module.RealPort.set))
    s = Scenario(disturbance="pulse", mode="afc_model", coupling="loose", step_s=1e-3,
                 t_end_s=0.45, record_every=1)
    result, summary = run_scenario(s)
    assert not summary.diverged and summary.steps == 450
    assert counts["tau_d[1]"] == 3  # zeros at t = 0, the pulse at 0.40 s, zeros at 0.41 s
    assert counts["x_ref"] == 451
    t, fx = result.data["time"], result.data["plant.F_tip[1]"]  # and the plant got them
    assert set(fx[(t >= 0.4 - 1e-9) & (t < 0.41 - 1e-9)]) == {100.0}
    assert not fx[t < 0.4 - 1e-9].any() and not fx[t >= 0.41 - 1e-9].any()


def test_loop_solver_in_c_gives_the_python_iterations_bit_for_bit():
    """_fmi_calls.broyden runs LoopSolver's iterations with the same operations in the same
    order: the same solutions, iteration counts and inverse Jacobians, call after call."""
    import math as _math

    import numpy as _np

    from harness.engine import master as _master
    if _master._broyden is None:
        pytest.skip("harness.engine._fmi_calls is not built (pip install -e .)")
    rng = _np.random.default_rng(7)
    for case in range(20):
        n = 1 + case % 4
        a = rng.normal(size=(n, n)) + 3 * _np.eye(n)
        b = rng.normal(size=n)
        k = 0.3 * rng.random()

        def make_residual(drift):
            def residual(u):
                x = _np.array(u)
                return list(a @ x + k * _np.sin(x) - b - drift)
            return residual
        solvers = [_master.LoopSolver(compiled=True), _master.LoopSolver(compiled=False)]
        for call in range(6):  # the inverse Jacobian is kept across calls (Broyden updates)
            residual = make_residual(0.05 * call)
            got = [s.solve(residual, [0.1 * call] * n) for s in solvers]
            assert got[0] == got[1], (case, call)
            assert solvers[0].iterations == solvers[1].iterations
            assert solvers[0].jinv == solvers[1].jinv
    for compiled in (True, False):  # a loop with no solution: the same error either way
        s = _master.LoopSolver(max_iterations=5, compiled=compiled)
        with pytest.raises(_master.LoopNotConverged, match="after 5 iterations") as e:
            s.solve(lambda u: [u[0] * u[0] + 1.0], [0.5], "at t = 1 s")
        assert "at t = 1 s" in str(e.value) and s.jinv is None
    bad = _master.LoopSolver(compiled=True)
    with pytest.raises(_master.LoopNotConverged):
        bad.solve(lambda u: [_math.nan], [0.0])


@pytest.mark.slow
def test_strong_runs_do_not_depend_on_the_hash_seed(tmp_path, standalone_build):
    # the tears were taken in the order of a set of variable names, which changes with
    # PYTHONHASHSEED: the loop solver's round-off (and its iteration count) did too
    import hashlib
    import os
    import subprocess
    import sys
    digests = set()
    for seed in ("1", "2", "3"):
        out = tmp_path / seed
        subprocess.run([sys.executable, "-m", "harness.cli", "run", "--scenario", "pulse",
                        "--controller", "afcafl", "--coupling", "strong", "--t-end", "0.03",
                        "--fmus", "standalone", "--fmu-dir", str(standalone_build),
                        "--out", str(out), "--quiet"],
                       check=True, capture_output=True, env={**os.environ,
                                                             "PYTHONHASHSEED": seed})
        (table,) = out.glob("*/result.csv")
        digests.add(hashlib.sha256(table.read_bytes()).hexdigest())
    assert len(digests) == 1


class _LoadThatBlowsUp(Source):
    """A joint torque that turns infinite at the third communication point."""

    name = "load"
    targets = ("plant.tau_d[1]",)

    def values(self, clock, read):
        return [math.inf if clock.step >= 3 else 0.0]


@pytest.mark.parametrize("flavour", ["python", "standalone"])
def test_a_value_an_fmu_refuses_ends_the_run_naming_the_fmu_the_variable_and_the_time(flavour):
    """A set the FMI layer refuses (here: inf into an input declared finite; in a loose
    closed loop, a diverging plant's output into the controller) ends the run as diverged
    with one line, not a traceback."""
    fmu = flavour_dir(flavour) / PLANT_FMU
    master = Master([Component("plant", str(fmu))], [], [_LoadThatBlowsUp()],
                    Coupling(kind="loose", order=("load", "plant")))
    with master:
        result = master.run(1e-3, 0.01, ["plant.q[1]"])
    assert result.diverged and result.diverged_at_s == pytest.approx(3e-3)
    assert result.reason == ("plant: fmi2SetReal returned error: fmi2SetReal: tau_d[1] = inf "
                             "is not finite")
    assert result.data["time"][-1] == pytest.approx(2e-3)  # the last point it could take
