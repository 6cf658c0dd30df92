"""Build the project's FMUs into fmus/build/.

pythonfmu packages each model (its Python sources under resources/, the modelDescription
from ``FmuModel.to_xml``); this script then
  - moves the Python sources into one package, ``resources/afcafl/``, with the project's
    absolute imports made relative: inside a host the FMU's code is imported under a name
    of its own build (fmu_bootstrap.py), never mixed with a host's ``plant`` or with
    another build's, and shared by every extraction folder of the same build;
  - swaps pythonfmu's binary for the project's native code, compiled here (native/): the
    FMU's binary is a loader with no Python in it (python/loader.c), beside the Python layer
    (the FMI layer fmi2/ with the bridge to the Python model python/pyfmi2.c, for this
    Python's version) and the process-wide guard (python/guard.c);
  - adds the bootstrap, the descriptor and the record of this Python (python.txt), and
    documentation/index.html (fmus/documentation.py).
Usage: ``python -m fmus.build [--out DIR]``.
"""
from __future__ import annotations

import argparse
import ast
import hashlib
import json
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Tuple

import fmpy

from fmus import documentation, fmi3_build, standalone
from fmus.standalone import (STANDALONE_CONTROLLER_FMU, STANDALONE_LOOP_FMU,  # noqa: F401
                             STANDALONE_PLANT_FMU, STANDALONE_SUBDIR)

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
#: the built FMUs' file names, as the harness finds them in BUILD_DIR
PLANT_FMU, CONTROLLER_FMU = (f"{spec.model}.fmu" for spec in FMUS)
#: the standalone C FMUs (fmus/standalone.py: the same models, no Python at run time): their
#: folder (``<out>/standalone`` of a build) and their file names in it
STANDALONE_DIR = BUILD_DIR / STANDALONE_SUBDIR


class BuildError(RuntimeError):
    pass


PACKAGE = "afcafl"                     # resources/afcafl/: the FMU's Python code
GUARD_SONAME = "libafcafl_fmi_guard.so.1"
NATIVE = HERE / "native"
GUARD_SOURCE = "fmus/native/python/guard.c"
#: what the Python layer's library is made of (its file name carries their hash): the FMI
#: layer, the bridge to the Python models, their helpers and the guard's interface
#: (repository paths, as every #include is written from the repository's root)
LAYER_SOURCES = standalone.LAYER + (
    "fmus/native/python/pyfmi2.c", "fmus/native/python/python_record.c",
    "fmus/native/python/python_record.h", GUARD_SOURCE)
#: the loader: no Python, the layer's URI and message rules, the record of the build's Python
LOADER_SOURCES = ("fmus/native/python/loader.c", "fmus/native/python/python_record.c",
                  "fmus/native/fmi2/file_uri.c", "fmus/native/fmi2/host_text.c")


@dataclass(frozen=True)
class Native:
    """The compiled native files every FMU of this build carries in binaries/linux64/."""

    loader: Path  # becomes <modelIdentifier>.so
    layer: Path   # the Python layer (fmi2_layer.c + pyfmi2.c), named by its soname
    guard: Path


def python_library() -> Path:
    """The shared libpython this interpreter runs on (what a native host loads)."""
    libdir, name = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or not (Path(libdir) / name).exists():
        raise BuildError(f"{sys.executable} has no shared libpython (built without "
                         "--enable-shared); the FMUs need one to be loadable by native hosts")
    return Path(libdir) / name


def python_version() -> str:
    return f"{sys.version_info.major}.{sys.version_info.minor}"


def _cc(args: list, what: str) -> None:
    headers = Path(fmpy.__file__).parent / "c-code"  # the FMI 2.0 headers shipped by fmpy
    cmd = ["cc", "-shared", "-fPIC", "-O2", "-Wall", "-Wextra",
           "-Werror=implicit-function-declaration", "-fvisibility=hidden", f"-I{headers}",
           f"-I{ROOT}", *args]
    try:
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError(f"no C compiler 'cc' on PATH: {what} cannot be built") from None
    except subprocess.CalledProcessError as e:
        raise BuildError(f"compiling {what} failed:\n{' '.join(cmd)}\n{e.stderr}") from None


def compile_native(out_dir: Path) -> Native:
    """Compile the loader, the Python layer (for this interpreter) and the guard."""
    out_dir.mkdir(parents=True, exist_ok=True)
    python_library()  # a native host needs one: fail the build, not the host
    tag = hashlib.sha256(b"".join((ROOT / f).read_bytes() for f in LAYER_SOURCES)
                         ).hexdigest()[:12]
    abi = f"cp{sys.version_info.major}{sys.version_info.minor}"
    native = Native(out_dir / "loader.so", out_dir / f"libafcafl_pyfmi2-{abi}-{tag}.so",
                    out_dir / GUARD_SONAME)
    _cc([str(ROOT / GUARD_SOURCE), f"-Wl,-soname,{GUARD_SONAME}", "-o", str(native.guard),
         "-lpthread"], "the process-wide guard")
    # no libpython here: the loader has put the right one in the process before this loads
    _cc([f"-I{sysconfig.get_paths()['include']}",
         *(str(ROOT / f) for f in LAYER_SOURCES if f.endswith(".c") and f != GUARD_SOURCE),
         f"-Wl,-soname,{native.layer.name}", "-Wl,-Bsymbolic", "-o", str(native.layer),
         "-Wl,-rpath,$ORIGIN", str(native.guard), "-ldl", "-lpthread", "-lm"],
        "the native FMI layer")
    _cc([*(str(ROOT / f) for f in LOADER_SOURCES), "-Wl,--no-undefined", "-Wl,-rpath,$ORIGIN",
         "-o", str(native.loader), "-ldl"], "the FMU loader")
    return native


_ABSOLUTE_FROM = re.compile(r"(\s*from\s+)([\w.]+)")


def relative_imports(source: str, depth: int, own: set, where: str) -> str:
    """``source`` with its absolute imports of the packages in ``own`` made relative, for a
    module ``depth`` folders below the FMU's package (0: at its top)."""
    lines = source.splitlines(keepends=True)
    for node in ast.walk(ast.parse(source, where)):
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] in own for a in node.names):
            raise BuildError(f"{where}:{node.lineno}: write 'from ... import' for the "
                             "project's own modules (a plain import cannot be made relative)")
        if not (isinstance(node, ast.ImportFrom) and node.level == 0 and node.module
                and node.module.split(".")[0] in own):
            continue
        i, col = node.lineno - 1, node.col_offset
        m = _ABSOLUTE_FROM.match(lines[i], col)
        if not m or m.group(2) != node.module:
            raise BuildError(f"{where}:{node.lineno}: cannot make this import relative")
        dots = "." * (depth + 1)
        lines[i] = lines[i][:m.start(2)] + dots + node.module + lines[i][m.end(2):]
    return "".join(lines)


#: what a Python FMU does not use: C sources (its compiled kernels ship built; the C code of
#: the standalone FMUs, controller/native/), the tests' reference engine and numpy definition,
#: the rule-base generator, caches
NOT_SHIPPED = ("__pycache__", "*.pyc", "*.c", "*.h", "native", "fuzzy_reference.py",
               "design.py", "definition.py")


def _stage(spec: FmuSpec, staging: Path) -> list:
    """Copy the packages the FMU carries (sources only) and the shared glue."""
    files = []
    for pkg in spec.packages:
        dest = staging / pkg
        shutil.copytree(ROOT / pkg, dest, ignore=shutil.ignore_patterns(*NOT_SHIPPED))
        files.append(dest)
    glue = staging / "fmus"
    glue.mkdir()
    for name in ("__init__.py", "variables.py", "model_description.py", "model.py"):
        shutil.copy2(HERE / name, glue / name)
    files.append(glue)
    return files


def _python_files(src: zipfile.ZipFile) -> dict:
    """pythonfmu's resources/ (the model script and the packages), as package-relative
    name -> bytes, the Python sources with their imports made relative."""
    items = {i.filename[len("resources/"):]: src.read(i) for i in src.infolist()
             if i.filename.startswith("resources/") and not i.is_dir()
             and i.filename != "resources/slavemodule.txt"}
    own = {name.split("/")[0] for name in items if "/" in name}
    own |= {name[:-3] for name in items if "/" not in name and name.endswith(".py")}
    for name, data in items.items():
        if name.endswith(".py"):
            items[name] = relative_imports(data.decode("utf-8"), name.count("/"), own,
                                           name).encode("utf-8")
    items["__init__.py"] = b'"""The Python code of one FMU build (see fmu_bootstrap.py)."""\n'
    return items


def _modules(files: dict) -> list:
    """Every module of the package, dotted, for the bootstrap to import at once (later
    imports then never need the extraction folder, which a host may delete)."""
    out = []
    for name in sorted(files):
        path = Path(name)
        if path.suffix == ".py" and path.name not in ("__init__.py", "__main__.py"):
            out.append(".".join(path.with_suffix("").parts))
        elif path.suffix == ".so":  # an extension module: plant/_dynamics_kernel.cpython-...so
            out.append(".".join(path.parent.parts + (path.name.split(".")[0],)))
    return out


def _post_process(fmu: Path, spec: FmuSpec, native: Native) -> None:
    """Package the Python code as resources/afcafl/, put in the native code, add the
    bootstrap, the descriptor and the record of this Python."""
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        description = src.read("modelDescription.xml")
        guid = ET.fromstring(description).get("guid")
        files = _python_files(src)
        digest = hashlib.sha256()
        for name in sorted(files):
            digest.update(name.encode() + b"\0" + files[name] + b"\0")
        for item in src.infolist():
            if not item.filename.startswith(("binaries/", "resources/")):
                dst.writestr(item, src.read(item))
        for name, data in sorted(files.items()):
            dst.writestr(f"resources/{PACKAGE}/{name}", data)
        dst.write(native.loader, f"binaries/{PLATFORM}/{spec.model}.so")
        dst.write(native.layer, f"binaries/{PLATFORM}/{native.layer.name}")
        dst.write(native.guard, f"binaries/{PLATFORM}/{native.guard.name}")
        dst.write(HERE / "bootstrap.py", "resources/fmu_bootstrap.py")
        dst.writestr("resources/python.txt", "".join(f"{k}={v}\n" for k, v in (
            ("executable", sys.executable), ("version", python_version()),
            ("library", python_library()), ("layer", native.layer.name))))
        dst.writestr("resources/afcafl_fmu.json", json.dumps(
            {"model": spec.model, "package": PACKAGE, "module": spec.script.stem,
             "class": spec.model, "guid": guid, "digest": digest.hexdigest(),
             "modules": _modules(files), "python_version": sys.version.split()[0]}, indent=2))
        # last: the page reports the binaries and files the zip holds now
        dst.writestr(documentation.PAGE, documentation.page(description, dst.namelist()))
    tmp.replace(fmu)


def build_fmu(spec: FmuSpec, out_dir: Path, native: Native) -> Path:
    """One FMU: pythonfmu packages it, then the native layer goes in."""
    from pythonfmu import FmuBuilder  # only to build: importing this module stays light
    with tempfile.TemporaryDirectory(prefix="afcafl_stage_") as staging:
        files = _stage(spec, Path(staging))
        fmu = Path(FmuBuilder.build_FMU(spec.script, dest=Path(out_dir) / f"{spec.model}.fmu",
                                        project_files=files))
    _post_process(fmu, spec, native)
    return fmu


def build(out_dir: Path = BUILD_DIR, only: Tuple[str, ...] = (),
          with_standalone: bool = True) -> list:
    """Build every FMU (or those named in ``only``): the Python FMUs in ``out_dir``, the
    standalone C FMUs of the same models in ``out_dir / STANDALONE_SUBDIR`` and their FMI 3.0
    versions in ``out_dir / "fmi3"`` (fmus/fmi3_build.py). Their
    cross-check material is the conformance code's (``python -m
    harness.conformance.crosscheck``, run by `make fmus`)."""
    out_dir.mkdir(parents=True, exist_ok=True)

    def python_fmus() -> list:
        native = compile_native(out_dir / "native")
        return [build_fmu(spec, out_dir, native) for spec in FMUS
                if not only or spec.model in only]

    # the flavours side by side (the standalone ones compile two platforms at a time): they
    # share no objects, and one version alone leaves a core idle between its models and on
    # its odd platform
    jobs = [python_fmus]
    if with_standalone:
        jobs += [lambda: standalone.build(out_dir / STANDALONE_SUBDIR, only),
                 lambda: fmi3_build.build(out_dir / fmi3_build.FMI3_SUBDIR, only)]
    built = []
    with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
        try:
            for flavour in [pool.submit(job) for job in jobs]:
                built += flavour.result()
        except standalone.BuildError as e:  # fmi3_build's too
            raise BuildError(str(e)) from None
    return built


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=BUILD_DIR, help="output folder")
    parser.add_argument("--only", nargs="*", default=(), help="model identifiers to build")
    parser.add_argument("--no-standalone", action="store_true",
                        help="only the Python FMUs, not the standalone C ones (FMI 2.0 "
                             "and 3.0)")
    args = parser.parse_args(argv)
    try:
        for fmu in build(args.out, tuple(args.only), not args.no_standalone):
            print(f"built {fmu}")
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
