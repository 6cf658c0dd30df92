"""The FMI 3.0 FMUs as outside Python users run them (`afcafl check`'s host checks, on the FMI
3.0 plant and controller): FMPy from 4 threads at once, repeated extraction with memory flat,
and a fresh venv with only fmpy giving the same numbers bit for bit, a .fis estimator
included. The native C host, wine and qemu runs are test_fmi3_platforms.py's."""
import pytest

from fmus.fmi3_build import FMI3_DIR
from harness.conformance import hosts

PLANT, CONTROLLER = FMI3_DIR / "ThreeLinkArm.fmu", FMI3_DIR / "AfcaflController.fmu"


@pytest.fixture(scope="module", autouse=True)
def built():
    for path in (PLANT, CONTROLLER):
        if not path.exists():
            pytest.fail(f"{path} is missing: run `make fmus`")


def _passed(checks):
    for c in checks:
        print(c.line())
    assert checks and all(c.passed for c in checks), [c.line() for c in checks]


@pytest.mark.slow
def test_first_instantiations_from_four_threads_are_the_sequential_runs():
    _passed(hosts.threaded_first_instantiation(PLANT, CONTROLLER))


@pytest.mark.slow
def test_repeated_extraction_keeps_memory_flat():
    _passed(hosts.repeated_extraction(PLANT, CONTROLLER))


@pytest.mark.slow
def test_a_fresh_venv_with_only_fmpy_gives_the_same_numbers():
    _passed(hosts.fresh_venv(PLANT, CONTROLLER))
