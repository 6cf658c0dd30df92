"""The plant and controller libraries in one loop at 1 ms (no FMUs): SPEC section 4."""
import pytest

from controller.estimators import DIAGONAL_FILE, FULL_FILE, FuzzyInertia, ModelInertia
from controller.law import ControllerConfig, Mode
from harness.experiment.direct import run_direct
from harness.experiment.disturbances import PAPER_DISTURBANCES
from plant import PAPER_ARM

H = 1e-3
SCENARIOS = list(PAPER_DISTURBANCES)


@pytest.fixture(scope="module")
def estimators():
    return {Mode.AFCAFL: FuzzyInertia.from_file(DIAGONAL_FILE),
            Mode.AFCAFL_FULL: FuzzyInertia.from_file(FULL_FILE),
            Mode.AFC_MODEL: ModelInertia(PAPER_ARM)}


def run(mode, estimators, scenario, coupling="loose", t_end=3.141592653589793):
    return run_direct(ControllerConfig(mode=mode), estimators[mode],
                      PAPER_DISTURBANCES[scenario](), h_s=H, t_end_s=t_end, coupling=coupling)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_sampled_diagonal_in_diverges(estimators, scenario):
    r = run(Mode.AFCAFL, estimators, scenario, t_end=0.2)
    assert r.diverged and r.diverged_at_s < 0.05, r


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_sampled_model_in_tracks_within_half_a_millimetre(estimators, scenario):
    r = run(Mode.AFC_MODEL, estimators, scenario)
    print(f"{scenario}: model IN, sampled, max error {r.max_error_mm:.4f} mm")
    assert not r.diverged and r.max_error_mm <= 0.5


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_sampled_full_fuzzy_in_tracks_within_a_millimetre(estimators, scenario):
    r = run(Mode.AFCAFL_FULL, estimators, scenario)
    print(f"{scenario}: full fuzzy IN, sampled, max error {r.max_error_mm:.4f} mm")
    assert not r.diverged and r.max_error_mm <= 1.0


@pytest.mark.slow
def test_solved_loop_is_independent_of_in(estimators):
    """With the loop solved the diagonal IN tracks like the model IN (SPEC: 0.232 mm)."""
    diag = run(Mode.AFCAFL, estimators, "pulse", coupling="strong")
    model = run(Mode.AFC_MODEL, estimators, "pulse", coupling="strong")
    assert not diag.diverged
    assert abs(diag.max_error_mm - model.max_error_mm) < 1e-6
    assert diag.max_error_mm == pytest.approx(0.232, abs=0.001)
