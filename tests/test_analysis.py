"""The loop analysis' batched linear algebra gives the per-configuration results bit for bit,
its closed-form sampled PD loop is python-control's (the reference: the campaign itself never
imports it), and the scenario figures read the result files' drawn columns as the result
reader does."""
import subprocess
import sys
import textwrap
from decimal import Decimal, localcontext
from pathlib import Path

import numpy as np
import pytest

from controller.design import path_configurations, region_configurations
from controller.estimators import DIAGONAL_FILE, FULL_FILE, FuzzyInertia, ModelInertia
from harness.experiment.runner import read_result_csv, write_result_csv
from harness.studies.analysis import (afc_spectral_radius, analyse, loop_gains, pd_closed_loop,
                                      pd_poles, pd_spectral_radius, pd_stable, pd_step_limit)
from plant.dynamics import mass_matrix, sym3_to_array
from plant.params import PAPER_ARM

QS = np.concatenate([path_configurations(n=41), region_configurations(n=7)])


@pytest.fixture(scope="module")
def estimators():
    return {"diagonal": FuzzyInertia.from_file(DIAGONAL_FILE),
            "full": FuzzyInertia.from_file(FULL_FILE), "model": ModelInertia(PAPER_ARM)}


def _one_at_a_time(est, q):
    """H^-1 IN at one configuration, solved and decomposed on its own."""
    return np.linalg.solve(mass_matrix(q), sym3_to_array(est(tuple(q))))


@pytest.mark.parametrize("name", ["diagonal", "full", "model"])
def test_batched_radii_and_gains_are_the_per_point_ones(estimators, name):
    est = estimators[name]
    rho = [np.abs(np.linalg.eigvals(np.eye(3) - _one_at_a_time(est, q))).max() for q in QS]
    gains = [np.linalg.eigvals(_one_at_a_time(est, q)).real for q in QS]
    assert afc_spectral_radius(est, QS).tobytes() == np.array(rho).tobytes()
    assert loop_gains(est, QS).tobytes() == np.array(gains).tobytes()


@pytest.mark.slow
def test_analysis_keeps_the_path_radii_it_summarises(estimators):
    a = analyse(estimators)
    path = path_configurations()
    for name, est in estimators.items():
        along = a.rho_along_path[name]
        assert along.tobytes() == afc_spectral_radius(est, path).tobytes()
        assert a.rho_path[name] == [float(along.min()), float(along.max())]
    assert a.pd_gain_max == float(loop_gains(estimators["diagonal"], path).max())


#: loop gains (the campaign's range: 1 with exact linearisation, up to about 10 with the
#: diagonal fuzzy IN), PD gains (the default and two others, over- and underdamped) and the
#: steps a campaign uses
GAINS = (0.1, 0.5, 1.0, 2.0, 10.0, 20.0)
PD_GAINS = ((800.0, 600.0), (2000.0, 100.0), (100.0, 5.0))
STEPS = np.geomspace(1e-4, 0.05, 9)


def _reference_loop(gain, kp, kd, h):
    """python-control's sampled PD loop: the double integrator's zero-order hold and the law."""
    import control as ct
    plant = ct.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [gain]], np.eye(2), np.zeros((2, 1)))
    return ct.feedback(ct.c2d(plant, h, method="zoh"), ct.ss([], [], [], [[kp, kd]], dt=h))


@pytest.mark.slow
def test_the_closed_form_pd_loop_is_python_controls():
    worst = 0.0
    for gain in GAINS:
        for kp, kd in PD_GAINS:
            for h in STEPS:
                ref = _reference_loop(gain, kp, kd, h)
                want = np.sort_complex(ref.poles())
                # the grid keeps clear of double poles, where the eigenvalue problem itself
                # (python-control's eigvals) loses digits: about eps / their distance
                assert abs(want[0] - want[1]) > 1e-4
                scale = max(1.0, np.abs(want).max())
                assert np.abs(pd_closed_loop(gain, kp, kd, h) - ref.A).max() <= 1e-12 * scale
                got = np.sort_complex(pd_poles(gain, kp, kd, h))
                worst = max(worst, np.abs(got - want).max() / scale)
                assert pd_spectral_radius(gain, kp, kd, h) == pytest.approx(
                    np.abs(want).max(), rel=1e-12, abs=0)
    assert worst <= 1e-12


def test_nearly_double_poles_are_the_exact_roots():
    """Near critical damping (kd^2 = 4 kp / gain) the poles nearly coincide: the closed form
    still gives the roots of the loop's exact characteristic polynomial (60 digits) to 1e-15,
    where the textbook discriminant trace^2/4 - det lost about half the digits."""
    worst = 0.0
    with localcontext() as ctx:
        ctx.prec = 60
        for gain, kp, kd in ((1.0, 100.0, 20.0), (0.5, 800.0, 80.0), (2.0, 2000.0, 63.0)):
            for h in np.geomspace(1e-6, 1e-3, 7):
                g, p, d, hh = map(Decimal, (gain, kp, kd, h))
                trace = 2 - g * hh * (d + p * hh / 2)
                det = 1 - g * hh * (d - p * hh / 2)
                disc = trace * trace / 4 - det
                want = sorted([trace / 2 - disc.sqrt(), trace / 2 + disc.sqrt()]) if disc >= 0 \
                    else [trace / 2, trace / 2]  # real parts; the imaginary ones below
                got = np.sort_complex(pd_poles(gain, kp, kd, h))
                worst = max(worst, *(abs(float(w) - z.real) for w, z in zip(want, got)))
                if disc < 0:
                    worst = max(worst, abs(float((-disc).sqrt()) - abs(got[0].imag)))
    assert worst <= 1e-15


def test_stable_is_the_spectral_radius_below_one():
    for gain in GAINS:
        for kp, kd in PD_GAINS:
            for h in np.geomspace(1e-4, 1.0, 60):
                radius = pd_spectral_radius(gain, kp, kd, h)
                if abs(radius - 1) > 1e-9:
                    assert pd_stable(gain, kp, kd, h) == (radius < 1), (gain, kp, kd, h)


def test_the_step_limits_are_python_controls(estimators):
    """The largest stable step is python-control's: stable 1e-12 below, unstable above, for
    the grid and the campaign's own loop gain (the diagonal fuzzy IN along the path)."""
    campaign_gain = round(float(loop_gains(estimators["diagonal"], path_configurations()).max()), 12)
    found = 0
    for gain in (*GAINS, campaign_gain):
        for kp, kd in PD_GAINS:
            limit = pd_step_limit(gain, kp, kd, upper_s=0.05)
            radius = lambda h: np.abs(_reference_loop(gain, kp, kd, h).poles()).max()  # noqa: E731
            assert radius(limit * (1 - 1e-12)) < 1
            if limit < 0.05:  # else stable up to the search's upper end
                found += 1
                assert radius(limit * (1 + 1e-12)) > 1
    assert found >= 15


@pytest.mark.slow
def test_the_campaign_never_imports_control(tmp_path, plant_fmu):
    """A small campaign (runs, the loop analysis, the figures, the report, on forked workers)
    with ``import control`` refused in every process it starts: each refusal is written down
    (a worker's too, which the campaign would only record as a broken run)."""
    seen = tmp_path / "imported"
    script = textwrap.dedent(f"""
        import sys

        class Refuse:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] == "control":
                    with open({str(seen)!r}, "a") as f:
                        print(name, file=f)
                    raise ImportError("the campaign imported control")

        sys.meta_path.insert(0, Refuse())
        import harness.cli
        from harness.experiment.scenario import Scenario
        from harness.studies.campaign import run_campaign
        runs = [Scenario(disturbance=d, mode="afcafl", coupling="strong", step_s=1e-4,
                         t_end_s=0.01, controller_name="afcafl", disturbance_name=d)
                for d in ("none", "pulse")]
        summary = run_campaign(runs, {str(tmp_path / "out")!r}, {str(plant_fmu.parent)!r},
                               workers=2, progress=False)
        assert not any(r["reason"] for r in summary["runs"]), summary["runs"]
        assert "control" not in sys.modules
    """)
    subprocess.run([sys.executable, "-c", script], check=True, cwd=Path(__file__).parent.parent)
    assert not seen.exists(), seen.read_text()
    assert (tmp_path / "out" / "fig_spectral_radius.png").exists()


def test_drawn_columns_are_the_readers_doubles(tmp_path):
    from harness.studies.report import DRAWN_COLUMNS, read_drawn_columns  # not at collection
    names = ("time", "plant.q[1]", *DRAWN_COLUMNS[1:], "controller.u[1]")
    rng = np.random.default_rng(3)
    data = np.zeros(5, dtype=[(n, np.float64) for n in names])
    for n in names:
        data[n] = rng.standard_normal(5) * 10.0 ** rng.integers(-12, 12, 5)
    path = Path(tmp_path) / "result.csv"
    write_result_csv(path, data)
    full, drawn = read_result_csv(path), read_drawn_columns(path)
    assert drawn.dtype.names == DRAWN_COLUMNS
    for c in DRAWN_COLUMNS:
        assert drawn[c].tobytes() == full[c].tobytes()


def test_drawn_columns_missing_says_which(tmp_path):
    from harness.studies.report import read_drawn_columns  # matplotlib: not at collection
    path = Path(tmp_path) / "result.csv"
    path.write_text('"time","plant.x"\n0,1\n')
    with pytest.raises(ValueError, match=r"no column plant.y, controller.x_ref"):
        read_drawn_columns(path)
