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
