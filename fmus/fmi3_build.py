"""The FMI 3.0 versions of the standalone C FMUs: ``fmus/build/fmi3/<Model>.fmu``.

The same model files and parts as the FMI 2.0 standalone FMUs (fmus/standalone.py stages
them: sources/ at their repository paths, the generated ``<Model>_variables.h``,
resources/), under the FMI 3.0 front end fmus/native/fmi3/ over the one FMI 2.0 layer;
from the same Var records fmus/fmi3_description.py writes the FMI 3.0 modelDescription.xml,
sources/buildDescription.xml and the front end's value-reference table
(``<Model>_fmi3_variables.c``). The FMI 2.0 layer is compiled with FMI2_FUNCTION_PREFIX, so
its functions are hidden and the binary exports the fmi3* functions alone; the FMI headers
(the standard's, FMI 3.0's and FMI 2.0's) ship in sources/ with their licence.

Usage: ``python -m fmus.fmi3_build [--out DIR] [--only MODEL ...]`` (``python -m fmus.build``
calls ``build``).
"""
from __future__ import annotations

import dataclasses
import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import List, Sequence, Tuple

from fmus import documentation
from fmus import fmi3_description as d3
from fmus import standalone
from fmus.platforms import FMI3_PLATFORMS, Platform

ROOT = Path(__file__).resolve().parent.parent
BUILD_DIR = ROOT / "fmus" / "build"
FMI3_SUBDIR = "fmi3"                         # under a build's folder (fmus/build)
FMI3_DIR = BUILD_DIR / FMI3_SUBDIR
FRONT_END = "fmus/native/fmi3"
INCLUDE = f"{FRONT_END}/include"             # the standard's headers and their licence
FRONT_END_FILES = (f"{FRONT_END}/fmi3_layer.c", f"{FRONT_END}/fmi3_layer.h")
GENERATION_TOOL = ("afcafl FMI 3.0 build (fmus/fmi3_build.py: model description from the "
                   "Python Var definitions, front end fmus/native/fmi3/ over the layer "
                   "fmus/native/fmi2/, C model files)")


BuildError = standalone.BuildError  # one error for every builder (build_command's)


def _xml(root: ET.Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def header_files() -> List[str]:
    """The FMI headers and their licence (repository paths)."""
    return sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / INCLUDE).iterdir()
                  if p.is_file())


def stage(spec: standalone.StandaloneSpec, folder: Path) -> List[str]:
    """The FMU's tree in ``folder``; returns its .c files (paths under sources/)."""
    c_files = standalone.stage(spec, folder)  # the model's files, header, resources
    cls = spec.python_class()
    src = folder / "sources"
    for repo_path in FRONT_END_FILES + tuple(header_files()):
        dest = src / repo_path
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / repo_path, dest)
    table = d3.table_name(spec.model)
    (src / table).write_text(d3.c_table(cls))
    c_files = c_files + [f for f in FRONT_END_FILES if f.endswith(".c")] + [table]
    (folder / "modelDescription.xml").write_bytes(
        _xml(d3.model_description(cls, GENERATION_TOOL)))
    (src / "buildDescription.xml").write_bytes(_xml(d3.build_description(spec.model, c_files)))
    return c_files


def fmi3_platform(p: Platform) -> Platform:
    """``p`` compiling the FMI 2.0 layer's functions under their hidden prefix."""
    return dataclasses.replace(p, flags=p.flags + (f"-DFMI2_FUNCTION_PREFIX={d3.FMI2_PREFIX}",))


def compile_binaries(sources: Path, model: str, c_files: Sequence[str], folder: Path,
                     platforms: Sequence[Platform] = FMI3_PLATFORMS) -> None:
    """standalone.compile_binaries with the FMI 3.0 headers and the layer's prefix."""
    standalone.compile_binaries(sources, model, c_files, folder,
                                [fmi3_platform(p) for p in platforms], sources / INCLUDE)


def build_fmu(spec: standalone.StandaloneSpec, out_dir: Path = FMI3_DIR) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="afcafl_fmi3_") as tmp:
        folder = Path(tmp)
        c_files = stage(spec, folder)
        compile_binaries(folder / "sources", spec.model, c_files, folder)
        documentation.write(folder)  # of what the zip holds, binaries included
        fmu = out_dir / f"{spec.model}.fmu"
        standalone._zip(folder, fmu)
    return fmu


def build(out_dir: Path = FMI3_DIR, only: Tuple[str, ...] = ()) -> List[Path]:
    return [build_fmu(spec, out_dir) for spec in standalone.SPECS
            if not only or spec.model in only]


def main(argv=None) -> int:
    return standalone.build_command(build, FMI3_DIR, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    sys.exit(main())
