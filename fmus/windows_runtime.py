"""What the Windows binaries link in place of the C runtime Zig builds for them.

Zig's ``x86_64-windows-gnu`` target builds mingw-w64's whole C runtime from source on its
first link (about 160 CPU seconds on an empty cache: most of a fresh ``make fmus``). The
binaries need little of it: their C functions are the Universal C Runtime's (Windows 10 and
later) and KERNEL32's, which a DLL reaches through import libraries alone. So a Windows
binary is linked ``-nostdlib`` against
- import libraries of those DLLs, made here by Zig's ``dlltool`` from the ``.def`` files the
  ``ziglang`` package ships (its mingw-w64 tree): the DLLs the binaries import are the ones
  mingw-w64's runtime imports for them;
- the few mingw-w64 sources of what the objects call beyond the DLLs (the UCRT's
  ``snprintf`` family is inline in Microsoft's headers, a wrapper in mingw-w64's runtime;
  winpthreads' mutexes, as the FMI layer locks its list of FMU states), from the same tree;
- Zig's compiler_rt (the stack probe ``___chkstk_ms`` of frames over a page, and ``sin``,
  ``cos``, ``exp``, ``floor``, ... exactly as a default Zig link takes them);
- the project's entry point (fmus/native/platform/): a DLL's, which has nothing to set up,
  or a console program's (the test hosts), which asks the UCRT for its arguments.
All of it is made once for a Zig cache, in a folder beside Zig's own (``runtime_folder``):
about 14 CPU seconds, compiler_rt's build the most of them.
The objects are compiled with the UCRT's stdio and ``strtod`` (not mingw-w64's own) and with
the compiler's classification builtins (windows_ucrt.h), as mingw-w64's <math.h> would call
its runtime's ``__isnan`` and ``__fpclassify``.

Where these files lie in the ``ziglang`` package is a version detail of the package (its
``lib/libc/mingw`` tree, pinned in constraints.txt): a missing one fails the build with one
line naming it.
"""
from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

ROOT = Path(__file__).resolve().parent.parent
PLATFORM_SOURCES = ROOT / "fmus" / "native" / "platform"
#: force-included in every Windows compile (the classification macros as builtins)
UCRT_HEADER = PLATFORM_SOURCES / "windows_ucrt.h"
#: the entry point of each kind of binary
ENTRY_POINTS = {"dll": PLATFORM_SOURCES / "windows_dll_entry.c",
                "exe": PLATFORM_SOURCES / "windows_exe_entry.c"}
TARGET = "x86_64-windows-gnu"
#: the compile flags of every Windows object: the UCRT's printf family and strtod, which
#: _GNU_SOURCE would otherwise swap for mingw-w64's own (in the runtime not linked)
COMPILE_FLAGS = ("-D__USE_MINGW_ANSI_STDIO=0", "-include", str(UCRT_HEADER))
LINK_FLAGS = ("-nostdlib",)
#: a console program's entry point named (the linker would look for the Unicode GUI one's)
EXE_LINK_FLAGS = ("-Wl,--subsystem,console", "-Wl,--entry,mainCRTStartup")

#: the DLLs' .def files under the ziglang package's lib/libc/mingw (".def.in": through the
#: C preprocessor, as mingw-w64's build does): KERNEL32 and the UCRT's API sets
DEF_FILES = ("lib-common/kernel32.def.in", "lib-common/api-ms-win-crt-*.def",
             "lib-common/api-ms-win-crt-*.def.in")
#: mingw-w64's sources the objects need beyond the DLLs, with their compile flags
RUNTIME_SOURCES: Tuple[Tuple[str, Tuple[str, ...]], ...] = (
    ("stdio/ucrt_snprintf.c", ()),
    ("stdio/ucrt_vsnprintf.c", ()),
    ("stdio/ucrt_sprintf.c", ()),
    ("stdio/ucrt_printf.c", ()),
    ("stdio/ucrt_fprintf.c", ()),
    ("stdio/ucrt_vfprintf.c", ()),
    ("stdio/ucrt___local_stdio_printf_options.c", ()),
    ("stdio/ucrt_scanf.c", ()),
    ("stdio/ucrt_sscanf.c", ()),
    ("stdio/ucrt_fscanf.c", ()),
    ("stdio/ucrt___local_stdio_scanf_options.c", ()),
    ("winpthreads/mutex.c", ("-DIN_WINPTHREAD", "-Iwinpthreads")),
    ("winpthreads/misc.c", ("-DIN_WINPTHREAD", "-Iwinpthreads")),
)


class WindowsRuntimeError(RuntimeError):
    """The Windows runtime cannot be made (a file missing from the ziglang package, a
    failed tool)."""


def zig() -> List[str]:
    """Zig's executable in the ziglang package (what ``python -m ziglang`` runs, without a
    Python start for each of the few dozen small steps)."""
    exe = zig_lib().parent / "zig"
    if not exe.is_file():
        raise _missing(exe)
    return [str(exe)]


def zig_lib() -> Path:
    import importlib.util
    spec = importlib.util.find_spec("ziglang")
    if spec is None or spec.origin is None:
        raise WindowsRuntimeError("no ziglang package (make venv installs it)")
    return Path(spec.origin).parent / "lib"


def mingw() -> Path:
    return zig_lib() / "libc" / "mingw"


def _missing(path: Path) -> WindowsRuntimeError:
    return WindowsRuntimeError(f"the ziglang package has no {path} (where it keeps mingw-w64's "
                         f"files is a version detail: fmus/windows_runtime.py names them)")


def def_files() -> List[Path]:
    found = []
    for pattern in DEF_FILES:
        matches = sorted(mingw().glob(pattern))
        if not matches:
            raise _missing(mingw() / pattern)
        found += matches
    return found


def _tool(cmd: List[str], what: str) -> None:
    try:
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    except subprocess.CalledProcessError as e:
        raise WindowsRuntimeError(f"{what} failed:\n{' '.join(cmd)}\n{e.stderr}") from None


def _lib_name(definition: Path) -> str:
    return definition.name.removesuffix(".in").removesuffix(".def")


def import_library(definition: Path, out_dir: Path) -> Path:
    """The import library of one .def file (a .def.in through the C preprocessor first,
    with the x86_64 definitions of mingw-w64's def-include/)."""
    name = _lib_name(definition)
    plain = definition
    if definition.suffix == ".in":
        plain = out_dir / f"{name}.def"
        _tool([*zig(), "cc", "-E", "-P", "-w", "-undef", "-D__x86_64__", "-x", "c",
               f"-I{mingw() / 'def-include'}", str(definition), "-o", str(plain)],
              f"preprocessing {definition.name}")
    lib = out_dir / f"{name}.lib"
    _tool([*zig(), "dlltool", "-d", str(plain), "-l", str(lib), "-m", "i386:x86-64"],
          f"the import library of {definition.name}")
    return lib


def runtime_object(source: str, flags: Tuple[str, ...], out_dir: Path) -> Path:
    path = mingw() / source
    if not path.is_file():
        raise _missing(path)
    obj = out_dir / (path.stem + ".o")
    flags = tuple(f"-I{mingw() / f[2:]}" if f.startswith("-I") else f for f in flags)
    _tool([*zig(), "cc", "-target", TARGET, "-O2", "-w", "-D__USE_MINGW_ANSI_STDIO=0",
           *flags, "-c", str(path), "-o", str(obj)], f"compiling mingw-w64's {source}")
    return obj


def global_cache() -> str:
    """Zig's global cache folder (``zig env``)."""
    text = subprocess.run([*zig(), "env"], check=True, capture_output=True, text=True).stdout
    m = re.search(r'global_cache_dir"?\s*[=:]\s*"([^"]+)"', text)
    if not m:
        raise WindowsRuntimeError("zig env names no global cache folder")
    return m.group(1)


def compiler_rt(out_dir: Path) -> Path:
    """Zig's compiler_rt for the target, as an object; its build is cached in Zig's global
    cache (a few CPU seconds the first time)."""
    source = zig_lib() / "compiler_rt.zig"
    if not source.is_file():
        raise _missing(source)
    obj = out_dir / "compiler_rt.o"
    _tool([*zig(), "build-obj", "-target", TARGET, "-OReleaseFast", "-fno-compiler-rt",
           "-fstrip", "--cache-dir", global_cache(), str(source), f"-femit-bin={obj}"],
          "building Zig's compiler_rt")
    return obj


def entry_object(kind: str, out_dir: Path) -> Path:
    obj = out_dir / f"{kind}_entry.o"
    _tool([*zig(), "cc", "-target", TARGET, "-O2", "-Wall", "-Wextra", *COMPILE_FLAGS,
           "-c", str(ENTRY_POINTS[kind]), "-o", str(obj)], f"compiling the {kind} entry point")
    return obj


_LOCK = threading.Lock()
_MADE: Dict[str, Path] = {}   # this process's runtime folder
CACHE_NAME = "afcafl-windows-runtime"   # under Zig's global cache, beside what Zig caches


def _key() -> str:
    """A digest of what the runtime is made of: Zig (its version: compiler_rt), this module
    (the flags), mingw-w64's files and the entry points."""
    h = hashlib.sha256()
    h.update(subprocess.run([*zig(), "version"], check=True, capture_output=True,
                            text=True).stdout.encode())
    files = [Path(__file__), *ENTRY_POINTS.values(), UCRT_HEADER, *def_files(),
             *sorted((mingw() / "def-include").glob("*")),
             *(mingw() / source for source, _ in RUNTIME_SOURCES)]
    for path in files:
        if not path.is_file():
            raise _missing(path)
        h.update(str(path).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:20]


def _make(folder: Path) -> None:
    # two at a time: compiler_rt, the longest (a few CPU s), beside the small rest
    with ThreadPoolExecutor(max_workers=2) as pool:
        runtime = pool.submit(compiler_rt, folder)
        objects = list(pool.map(lambda item: runtime_object(*item, folder), RUNTIME_SOURCES))
        # an archive: a binary takes the members it calls, not every wrapper
        _tool([*zig(), "ar", "rcs", str(folder / PARTS), *map(str, objects)],
              "archiving mingw-w64's parts")
        for obj in objects:
            obj.unlink()
        list(pool.map(lambda definition: import_library(definition, folder), def_files()))
        list(pool.map(lambda kind: entry_object(kind, folder), ENTRY_POINTS))
        runtime.result()
    (folder / "complete").write_text("")


def runtime_folder() -> Path:
    """The folder of the made runtime: made once for a Zig cache (as Zig's own libraries;
    compiler_rt's build, a few CPU seconds, is the most of it), reused by every process."""
    with _LOCK:
        if "folder" not in _MADE:
            final = Path(global_cache()) / CACHE_NAME / _key()
            if not (final / "complete").is_file():
                final.parent.mkdir(parents=True, exist_ok=True)
                scratch = Path(tempfile.mkdtemp(prefix=f"{final.name}-", dir=final.parent))
                try:
                    _make(scratch)
                    try:
                        scratch.rename(final)
                    except OSError:  # another process made it first: the same files
                        pass
                finally:
                    shutil.rmtree(scratch, ignore_errors=True)
            _MADE["folder"] = final
        return _MADE["folder"]


PARTS = "afcafl_mingw_parts.lib"


def link_inputs(kind: str) -> List[str]:
    """What a Windows link of ``kind`` ("dll" or "exe") adds after the objects."""
    folder = runtime_folder()
    libs = [folder / f"{kind}_entry.o", folder / PARTS, folder / "compiler_rt.o",
            *(folder / f"{_lib_name(d)}.lib" for d in def_files())]
    return [*LINK_FLAGS, *EXE_LINK_FLAGS * (kind == "exe"), *map(str, libs)]


def build_program(source: Path, flags: Sequence[str], exe: Path) -> None:
    """A console program of one C file (the test hosts): compiled with the Windows objects'
    flags, then linked with ``link_inputs("exe")`` (apart: -nostdlib on a compile would
    take the C library's headers away); subprocess.CalledProcessError if either fails."""
    obj = exe.with_suffix(".o")
    zig_cc = [*zig(), "cc", "-target", TARGET]
    try:
        subprocess.run([*zig_cc, *flags, *COMPILE_FLAGS, "-c", str(source), "-o", str(obj)],
                       check=True, capture_output=True, text=True)
        subprocess.run([*zig_cc, str(obj), "-o", str(exe), *link_inputs("exe")],
                       check=True, capture_output=True, text=True)
    finally:
        obj.unlink(missing_ok=True)
