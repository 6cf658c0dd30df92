"""The loop analysis' batched linear algebra gives the per-configuration results bit for bit,
and the scenario figures read the result files' drawn columns as the result reader does."""
from pathlib import Path

import numpy as np
import pytest

from controller.design import path_configurations, region_configurations
from controller.estimators import DIAGONAL_FILE, FULL_FILE, FuzzyInertia, ModelInertia
from harness.experiment.runner import read_result_csv, write_result_csv
from harness.studies.analysis import afc_spectral_radius, analyse, loop_gains
from harness.studies.report import DRAWN_COLUMNS, read_drawn_columns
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


def test_drawn_columns_are_the_readers_doubles(tmp_path):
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
    path = Path(tmp_path) / "result.csv"
    path.write_text('"time","plant.x"\n0,1\n')
    with pytest.raises(ValueError, match=r"no column plant.y, controller.x_ref"):
        read_drawn_columns(path)
