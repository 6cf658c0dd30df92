"""The flavours of the FMUs: which folder of a build holds which, and checking them.

- ``python``: the FMUs of ``fmus/build.py`` (pythonfmu-based, the code in Python inside the
  FMU: hackable, needs a Python with numpy at run time, every solver of the plant);
- ``standalone``: the same two models in plain C (libc and libm only, RK4 only, faster),
  in the build's ``standalone/`` folder;
- ``fmi3``: the standalone C models as FMI 3.0 FMUs (fmus/fmi3_build.py), in ``fmi3/``.

All have the same file names (``PLANT_FMU``, ``CONTROLLER_FMU``) and variables, the FMI 3.0
ones as arrays that the master sees under the same element names (harness/engine/fmu.py),
so everything above only asks for a flavour's folder: ``flavour_dir``. ``FLAVOURS`` are the
two FMI 2.0 ones (what the conformance suite and the benchmark go through); a run takes any
of ``RUN_FLAVOURS``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, Tuple

from fmus.build import BUILD_DIR, CONTROLLER_FMU, PLANT_FMU, STANDALONE_DIR
from fmus.fmi3_build import FMI3_DIR

#: where each flavour's FMUs are, relative to a build folder (``--fmu-dir``, BUILD_DIR)
FLAVOUR_SUBDIRS: Dict[str, Path] = {
    "python": Path("."),
    "standalone": STANDALONE_DIR.relative_to(BUILD_DIR),
    "fmi3": FMI3_DIR.relative_to(BUILD_DIR),
}
#: every flavour a run can take (``--fmus``, a scenario's ``fmus``)
RUN_FLAVOURS: Tuple[str, ...] = tuple(FLAVOUR_SUBDIRS)
#: the FMI 2.0 flavours
FLAVOURS: Tuple[str, ...] = ("python", "standalone")
#: where a flavour's source FMUs are (Trajectory, Disturbance: C models only, so the
#: standalone ones unless the flavour has its own)
SOURCE_FLAVOUR = {"python": "standalone", "standalone": "standalone", "fmi3": "fmi3"}
DEFAULT_FLAVOUR = "python"
FMU_FILES = (PLANT_FMU, CONTROLLER_FMU)


def check_flavour(flavour: str, what: str = "fmus") -> str:
    """The flavour, or ValueError naming the allowed values."""
    if flavour not in FLAVOUR_SUBDIRS:
        raise ValueError(f"{what} = {flavour!r} is not a flavour of the FMUs; choose one of "
                         + ", ".join(repr(f) for f in RUN_FLAVOURS))
    return flavour


def flavour_dir(flavour: str = DEFAULT_FLAVOUR, build_dir: Path = BUILD_DIR) -> Path:
    """The folder of a flavour's two FMUs in the build folder ``build_dir``."""
    return Path(build_dir) / FLAVOUR_SUBDIRS[check_flavour(flavour)]


def fmu_paths(flavour: str = DEFAULT_FLAVOUR, build_dir: Path = BUILD_DIR) -> Tuple[Path, Path]:
    """(plant, controller) of the flavour; FileNotFoundError naming a missing one."""
    folder = flavour_dir(flavour, build_dir)
    paths = tuple(folder / name for name in FMU_FILES)
    for p in paths:
        if not p.exists():
            raise FileNotFoundError(f"{p} is missing (the {flavour} FMUs): run `make fmus`")
    return paths
