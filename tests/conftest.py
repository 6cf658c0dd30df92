import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests' own helper modules
BUILD = ROOT / "fmus" / "build"


def _fmu(name: str) -> Path:
    path = BUILD / f"{name}.fmu"
    if not path.exists():
        pytest.fail(f"{path} is missing: run `make fmus` (make test does it first)")
    return path


@pytest.fixture(scope="session")
def plant_fmu() -> Path:
    return _fmu("ThreeLinkArm")


@pytest.fixture(scope="session")
def controller_fmu() -> Path:
    return _fmu("AfcaflController")



@pytest.fixture(scope="session")
def standalone_build() -> Path:
    """The build folder, once its standalone FMUs (fmus/build/standalone/*.fmu, the plain-C
    flavour) exist; until then the tests that need them skip, saying so."""
    from harness.experiment.flavours import FMU_FILES, flavour_dir
    missing = [flavour_dir("standalone", BUILD) / n for n in FMU_FILES
               if not (flavour_dir("standalone", BUILD) / n).exists()]
    if missing:
        pytest.skip(f"the standalone FMUs are not built: {', '.join(map(str, missing))} "
                    "missing (`make fmus` builds them once the standalone models are merged)")
    return BUILD
