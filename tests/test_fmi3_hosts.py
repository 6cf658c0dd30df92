"""The FMI 3.0 FMUs as outside Python users run them (`afcafl check`'s host checks, on the FMI
3.0 plant and controller): FMPy from 4 threads at once, repeated extraction with memory flat,
and a fresh venv with only fmpy giving the same numbers bit for bit, a .fis estimator
included; FMPy compiling the binary from sources/ with buildDescription.xml. The native C
host, wine and qemu runs are test_fmi3_platforms.py's."""
import shutil
import zipfile

import numpy as np
import pytest
from fmpy import simulate_fmu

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
    # 50 runs of each, not `afcafl check`'s 200: FMPy's warm-up is 1.25 MB of the 5 MB allowed
    # by then (measured: 0.9 MB after 10 runs, 1.75 after 200), and a leak of 75 kB a run fails
    _passed(hosts.repeated_extraction(PLANT, CONTROLLER, runs=50))


@pytest.mark.slow
def test_a_fresh_venv_with_only_fmpy_gives_the_same_numbers():
    _passed(hosts.fresh_venv(PLANT, CONTROLLER))


@pytest.mark.slow
@pytest.mark.parametrize("fmu", [PLANT, CONTROLLER], ids=lambda p: p.stem)
def test_fmpy_rebuilds_a_binary_from_the_build_description_with_the_same_results(fmu,
                                                                                 tmp_path):
    """sources/ and buildDescription.xml are what a tool needs to compile the FMU itself."""
    if not shutil.which("cmake"):
        pytest.skip("build_platform_binary needs cmake")
    from fmpy.build import build_platform_binary
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "cmake").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "cmake")
    assert (unzipped / "binaries" / "x86_64-linux" / f"{fmu.stem}.so").exists()
    start = {"I": [0.3, 0.2, -0.1]} if fmu == PLANT else {"mode": 3, "qdd": [0.5, 0, 0]}
    runs = [simulate_fmu(str(path), stop_time=0.05, step_size=1e-3, start_values=start)
            for path in (fmu, unzipped)]
    assert len(runs[0]) > 50
    for name in runs[0].dtype.names:
        assert np.array_equal(runs[0][name], runs[1][name]), name
