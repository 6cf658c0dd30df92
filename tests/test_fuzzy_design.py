"""The shipped fuzzy IN systems: what SPEC sections 3 and 4 ask of them."""
import numpy as np
import pytest

from controller.design import diagonal_system, full_system, path_configurations, region_configurations
from controller.estimators import DIAGONAL_FILE, FULL_FILE, FuzzyInertia
from controller.fuzzy import load_system
from harness.studies.analysis import afc_spectral_radius
from harness.studies.paper import IN_ENVELOPE
from plant import mass_matrix

PATH = path_configurations(n=315)


@pytest.fixture(scope="module")
def diagonal():
    return FuzzyInertia.from_file(DIAGONAL_FILE)


@pytest.fixture(scope="module")
def full():
    return FuzzyInertia.from_file(FULL_FILE)


def test_shipped_files_are_what_the_generator_makes():
    assert load_system(DIAGONAL_FILE) == diagonal_system()
    assert load_system(FULL_FILE) == full_system()


def test_diagonal_is_the_papers_structure(diagonal):
    s = diagonal.system
    assert [v.name for v in s.inputs] == ["q1", "q2", "q3"]
    assert len(s.rules) == 125 and all(len(v.terms) == 5 for v in s.inputs)
    assert diagonal.structure == "diagonal"


def test_diagonal_stays_in_table3_and_follows_diag_h(diagonal):
    inn = np.array([diagonal(tuple(q)) for q in PATH])[:, [0, 3, 5]]
    h = np.array([np.diag(mass_matrix(q)) for q in PATH])
    for i in range(3):
        lo, hi = IN_ENVELOPE[i]
        assert lo <= inn[:, i].min() and inn[:, i].max() <= hi, f"IN{i + 1} leaves Table 3"
    # IN1 and IN2 rise and fall with H11 and H22 ...
    assert np.corrcoef(inn[:, 0], h[:, 0])[0, 1] > 0.98
    assert np.corrcoef(inn[:, 1], h[:, 1])[0, 1] > 0.95
    assert inn[:, 0].max() - inn[:, 0].min() > 0.004  # it really varies along the path
    # ... and IN3 is constant, as H33 is
    assert np.ptp(h[:, 2]) < 1e-15 and np.ptp(inn[:, 2]) < 1e-12


def test_diagonal_in_is_unstable_when_sampled(diagonal):
    """SPEC section 4: with a diagonal IN the sampled AFC loop's factor exceeds 1."""
    assert afc_spectral_radius(diagonal, PATH).min() > 1


def test_full_in_keeps_the_sampled_loop_stable(full):
    rho_path = afc_spectral_radius(full, PATH)
    rho_region = afc_spectral_radius(full, region_configurations(n=105))
    print(f"rho(I - H^-1 IN_full): path {rho_path.max():.3f}, region {rho_region.max():.3f}")
    assert rho_path.max() < 0.5
    assert rho_region.max() < 0.5


def test_full_in_approximates_h(full):
    """Relative Frobenius error along the path (3.3 % when the design was made); element-wise
    errors reach 5 % on IN12 but are smooth, which is why rho stays near 0.1."""
    worst = 0.0
    for q in PATH:
        h = mass_matrix(q)
        m = np.array(full(tuple(q)))
        got = np.array([[m[0], m[1], m[2]], [m[1], m[3], m[4]], [m[2], m[4], m[5]]])
        worst = max(worst, np.linalg.norm(got - h) / np.linalg.norm(h))
    assert worst < 0.05


def test_shipped_matlab_exports_match_the_systems():
    from controller.fuzzy.fis import read_fis
    for path in (DIAGONAL_FILE, FULL_FILE):
        assert read_fis(path.with_name(path.name.replace(".fuzzy.json", ".fis"))) == load_system(path)
