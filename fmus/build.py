"""Build the project's FMUs into fmus/build/.

pythonfmu packages each model (its Python sources under resources/, the modelDescription
from ``FmuModel.to_xml``); this script then swaps pythonfmu's binary for the project's
native layer (native/pyfmi2.c, compiled here against this Python) and adds the bootstrap
and the descriptor the native layer reads. Usage: ``python -m fmus.build [--out DIR]``.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Tuple

import fmpy
from pythonfmu import FmuBuilder

ROOT = Path(__file__).resolve().parent.parent
HERE = ROOT / "fmus"
BUILD_DIR = HERE / "build"
PLATFORM = "linux64"


@dataclass(frozen=True)
class FmuSpec:
    model: str                 # modelIdentifier and class name
    script: Path               # the module that defines the class
    packages: Tuple[str, ...]  # top-level project packages the FMU carries


FMUS = (
    FmuSpec("ThreeLinkArm", HERE / "plant_fmu.py", ("plant",)),
    FmuSpec("AfcaflController", HERE / "controller_fmu.py", ("plant", "controller")),
)


class BuildError(RuntimeError):
    pass


def python_library() -> Tuple[str, str]:
    """(directory, link name) of the shared libpython this interpreter runs on."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        raise BuildError(f"{sys.executable} has no shared libpython (built without "
                         "--enable-shared); the FMUs need one to be loadable by native hosts")
    return sysconfig.get_config_var("LIBDIR"), f"python{sysconfig.get_config_var('LDVERSION')}"


def compile_native(out: Path) -> Path:
    """Compile the native FMI layer for this interpreter; returns the shared library."""
    libdir, lib = python_library()
    headers = Path(fmpy.__file__).parent / "c-code"  # the FMI 2.0 headers shipped by fmpy
    cmd = [
        "cc", "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror=implicit-function-declaration",
        "-fvisibility=hidden", f"-I{headers}", f"-I{sysconfig.get_paths()['include']}",
        str(HERE / "native" / "pyfmi2.c"), "-o", str(out),
        f"-L{libdir}", f"-l{lib}", f"-Wl,-rpath,{libdir}", "-Wl,-z,nodelete",
        "-Wl,--no-undefined", "-ldl", "-lpthread", "-lm",
    ]
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError("no C compiler 'cc' on PATH: the native FMI layer cannot be built")
    except subprocess.CalledProcessError as e:
        raise BuildError(f"compiling the native FMI layer failed:\n{' '.join(cmd)}\n{e.stderr}")
    return out


def _stage(spec: FmuSpec, staging: Path) -> list:
    """Copy the packages the FMU carries (sources only) and the shared glue."""
    files = []
    for pkg in spec.packages:
        dest = staging / pkg
        shutil.copytree(ROOT / pkg, dest, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        files.append(dest)
    glue = staging / "fmus"
    glue.mkdir()
    for name in ("__init__.py", "framework.py"):
        shutil.copy2(HERE / name, glue / name)
    files.append(glue)
    return files


def _post_process(fmu: Path, spec: FmuSpec, native: Path) -> None:
    """Replace pythonfmu's binaries with the native layer; add bootstrap and descriptor."""
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        guid = ET.fromstring(src.read("modelDescription.xml")).get("guid")
        for item in src.infolist():
            if item.filename.startswith("binaries/") or item.filename == "resources/slavemodule.txt":
                continue
            dst.writestr(item, src.read(item))
        dst.write(native, f"binaries/{PLATFORM}/{spec.model}.so")
        dst.write(HERE / "bootstrap.py", "resources/fmu_bootstrap.py")
        dst.writestr("resources/python.txt", sys.executable + "\n")
        dst.writestr("resources/afcafl_fmu.json", json.dumps(
            {"model": spec.model, "module": spec.script.stem, "class": spec.model, "guid": guid,
             "python_version": sys.version.split()[0]}, indent=2))
    tmp.replace(fmu)


def build_fmu(spec: FmuSpec, out_dir: Path, native: Path) -> Path:
    """One FMU: pythonfmu packages it, then the native layer goes in."""
    with tempfile.TemporaryDirectory(prefix="afcafl_stage_") as staging:
        files = _stage(spec, Path(staging))
        fmu = Path(FmuBuilder.build_FMU(spec.script, dest=Path(out_dir) / f"{spec.model}.fmu",
                                        project_files=files))
    _post_process(fmu, spec, native)
    return fmu


def build(out_dir: Path = BUILD_DIR, only: Tuple[str, ...] = (), cross_check: bool = True) -> list:
    """Build every FMU (or those named in ``only``) and their cross-check material."""
    out_dir.mkdir(parents=True, exist_ok=True)
    native = compile_native(out_dir / "native" / "pyfmi2.so")
    built = [build_fmu(spec, out_dir, native) for spec in FMUS if not only or spec.model in only]
    if cross_check:
        from harness.crosscheck import write_material  # the reference runs use the libraries
        built += write_material(out_dir)
    return built


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=BUILD_DIR, help="output folder")
    parser.add_argument("--only", nargs="*", default=(), help="model identifiers to build")
    parser.add_argument("--no-cross-check", action="store_true",
                        help="skip the cross-check material (reference runs)")
    args = parser.parse_args(argv)
    try:
        for fmu in build(args.out, tuple(args.only), not args.no_cross_check):
            print(f"built {fmu}")
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
