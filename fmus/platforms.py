"""The platforms the standalone FMUs carry binaries for, and how each is compiled and checked.

Every standalone FMU holds ``binaries/linux64`` (the machine's C compiler), ``binaries/win64``
and ``binaries/darwin64`` (x86_64, cross-compiled on Linux with Zig's C compiler from the
``ziglang`` package, pinned in the project's files; the Windows DLLs against the Universal C
Runtime's import libraries, fmus/windows_runtime.py, not a mingw-w64 runtime Zig would
build from source first). The same sources and flags for all three;
no fused multiply-adds anywhere (``-ffp-contract=off``), so the physics gives the same doubles
wherever the C library's ``sin`` / ``cos`` do. The FMI 3.0 FMUs (fmus/fmi3_build.py) carry
five (``FMI3_PLATFORMS``): the same three under FMI 3.0's names, aarch64-darwin and
aarch64-linux.

``inspect_binary`` reads a built binary back (with LIEF, which parses ELF, PE and Mach-O) to
check what a tool on that platform needs: the right format and CPU, the FMI functions exported
and nothing else, and imports from the platform's C runtime alone.
"""
from __future__ import annotations

import atexit
import dataclasses
import hashlib
import re
import shutil
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, FrozenSet, List, Optional, Sequence, Tuple

from fmus import windows_runtime

#: flags of every platform's build (the physics bit for bit with Python needs no FMA); each
#: .c file is compiled with them (but -shared, the link's) into an object, the objects linked
COMMON_FLAGS = ("-O2", "-ffp-contract=off", "-shared", "-fvisibility=hidden", "-Wall",
                "-Wextra", "-Werror=implicit-function-declaration")
LINK_ONLY = ("-shared",)


class PlatformError(RuntimeError):
    """A platform's binary cannot be built (no compiler, a failed compile)."""


@dataclass(frozen=True)
class Platform:
    name: str                     # the FMI 2.0 folder under binaries/
    extension: str                # of the shared library
    zig_target: str               # "" for the machine's own compiler (cc)
    flags: Tuple[str, ...]        # after COMMON_FLAGS
    link: Tuple[str, ...]         # after the sources
    binary_format: str            # LIEF's name: ELF, PE, MACHO
    #: the only libraries the binary may import (name prefixes, lower case)
    runtime: Tuple[str, ...]
    cpu: str = "x86_64"           # as inspect_binary names it
    #: linked against fmus/windows_runtime.py's import libraries and entry point, not the
    #: C runtime Zig would build from source for the target
    minimal_runtime: bool = False

    def library(self, model: str) -> str:
        return f"binaries/{self.name}/{model}{self.extension}"

    def compiler(self) -> List[str]:
        if not self.zig_target:
            return ["cc"]
        return [sys.executable, "-m", "ziglang", "cc", "-target", self.zig_target]


#: the link of a Zig target whose C library is all a binary needs (darwin's libSystem,
#: aarch64 glibc): -nostdlib and the library named leave out compiler_rt, which Zig would
#: otherwise build for the target on its first link (~10 CPU s each, from an empty cache);
#: the binaries are byte for byte the same without it, and a builtin one of them ever needs
#: fails its link as an undefined symbol
NO_COMPILER_RT = ("-nostdlib",)

PLATFORMS: Tuple[Platform, ...] = (
    Platform("linux64", ".so", "", ("-fPIC",),
             ("-Wl,--no-undefined", "-Wl,--as-needed", "-lm"), "ELF",
             ("libm.so", "libc.so")),
    # the Universal C Runtime (Windows 10 and later, and wine) and KERNEL32 alone, through
    # import libraries (fmus/windows_runtime.py: no mingw-w64 runtime built from source)
    Platform("win64", ".dll", windows_runtime.TARGET, windows_runtime.COMPILE_FLAGS, (), "PE",
             ("kernel32.dll", "api-ms-win-crt-"), minimal_runtime=True),
    # macOS 11 at least; an @rpath install name, as dlopen by full path expects nothing else;
    # libSystem named, without the compiler_rt Zig would build first (NO_COMPILER_RT)
    Platform("darwin64", ".dylib", "x86_64-macos.11.0", ("-fPIC",),
             ("-Wl,-install_name,@rpath/{model}.dylib", *NO_COMPILER_RT, "-lSystem"), "MACHO",
             ("/usr/lib/libsystem.b.dylib",)),
)
PLATFORM_NAMES = tuple(p.name for p in PLATFORMS)
#: the FMI 3.0 FMUs' platforms (fmus/fmi3_build.py), named as FMI 3.0 names its folders: the
#: three above, and aarch64 (Apple silicon from macOS 11; Linux from glibc 2.28), all of them
#: with the same flags (no FMA contraction, which aarch64 would otherwise do)
LINUX64, WIN64, DARWIN64 = PLATFORMS
FMI3_PLATFORMS: Tuple[Platform, ...] = (
    dataclasses.replace(LINUX64, name="x86_64-linux"),
    dataclasses.replace(WIN64, name="x86_64-windows"),
    dataclasses.replace(DARWIN64, name="x86_64-darwin"),
    dataclasses.replace(DARWIN64, name="aarch64-darwin", zig_target="aarch64-macos.11.0",
                        cpu="aarch64"),
    dataclasses.replace(LINUX64, name="aarch64-linux", zig_target="aarch64-linux-gnu.2.28",
                        cpu="aarch64", link=LINUX64.link + (*NO_COMPILER_RT, "-lc")),
)


def platform(name: str) -> Platform:
    for p in PLATFORMS:
        if p.name == name:
            return p
    raise KeyError(f"no platform {name!r}; the standalone FMUs are built for "
                   f"{', '.join(PLATFORM_NAMES)}")


def compile_library(p: Platform, model: str, sources: Path, c_files: Sequence[str],
                    includes: Sequence[Path], out: Path) -> None:
    """Compile the .c files under ``sources`` into ``out``, the shared library of ``model``
    for platform ``p``; PlatformError with the compiler's words when it cannot. Each .c file
    becomes an object, reused from an earlier library of this process when that compiled the
    same file with the same command and headers (the layer, the parts and the controller's
    kernels are the same in every model), then the objects are linked."""
    out.parent.mkdir(parents=True, exist_ok=True)
    # into a scratch folder: the Windows linker writes an import library and debug symbols
    # beside the DLL, which do not belong in the FMU
    scratch = Path(tempfile.mkdtemp(prefix=f"afcafl_{p.name}_"))
    built = scratch / out.name
    try:
        objects = [_object(p, model, sources, f, includes) for f in c_files]
        _run(p, model, out.name, [*p.compiler(), *COMMON_FLAGS, *p.flags, *map(str, objects),
                                  "-o", str(built), *(a.format(model=model) for a in p.link),
                                  *_runtime(p, "dll")])
        shutil.move(str(built), out)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _runtime(p: Platform, kind: str) -> List[str]:
    """What the link of ``p`` adds after the objects (fmus/windows_runtime.py's libraries)."""
    if not p.minimal_runtime:
        return []
    try:
        return windows_runtime.link_inputs(kind)
    except windows_runtime.WindowsRuntimeError as e:
        raise PlatformError(f"{p.name}: {e}") from None


def _run(p: Platform, model: str, what: str, cmd: List[str]) -> None:
    try:
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    except FileNotFoundError:
        raise PlatformError(f"{p.name}: no C compiler {cmd[0]!r}: the {p.name} binary of "
                            f"{model} cannot be built") from None
    except subprocess.CalledProcessError as e:
        hint = (" (is the ziglang package installed? make venv installs it)"
                if p.zig_target and "No module named ziglang" in e.stderr else "")
        raise PlatformError(f"{p.name}: compiling {what} failed{hint}:\n"
                            f"{' '.join(cmd)}\n{e.stderr}") from None


@dataclass(frozen=True)
class _Object:
    """A compiled object and what it was made of: its command's flags and include folders
    (this library's sources folder written ``<sources>``) and every file the compiler read
    (the source and its headers, from its depfile), each with the SHA-256 of its bytes; a
    path under the library's sources folder is kept relative to it (each library stages its
    own)."""

    path: Path
    flags: Tuple[str, ...]
    include_dirs: Tuple[str, ...]
    inputs: Tuple[Tuple[str, str], ...]

    def serves(self, sources: Path, flags: Sequence[str], include_dirs: Sequence[str]) -> bool:
        """This object is what compiling its source under ``sources`` with ``flags`` and
        ``include_dirs`` would give: the same bytes in every file it read, and a command
        that differs from its own only in what none of them can see: a macro defined (-D)
        that no file it read names, an include folder it read nothing from, an include
        folder added that holds no file of the name of one it read. (The FMI 3.0 build
        compiles the FMI 2.0 FMUs' files with the layer's prefix macro and its own FMI
        headers: the controller's and the plant's files, which read neither, are reused.)"""
        if not all(_digest(_input_path(sources, name)) == digest
                   for name, digest in self.inputs):
            return False
        if [f for f in flags if not f.startswith("-D")] != \
                [f for f in self.flags if not f.startswith("-D")]:
            return False
        macros = {f[2:].partition("=")[0] for f in set(flags) ^ set(self.flags)
                  if f.startswith("-D")}
        dropped = [d for d in self.include_dirs if d not in include_dirs]
        added = [d for d in include_dirs if d not in self.include_dirs]
        if [d for d in self.include_dirs if d in include_dirs] != \
                [d for d in include_dirs if d in self.include_dirs]:
            return False  # the folders both have, searched in another order
        read = [_input_path(sources, name) for name, _ in self.inputs]
        if any(str(path).startswith(_folder(sources, d)) for path in read for d in dropped):
            return False
        names = {path.name for path in read}
        if any(f.name in names for d in added
               for f in Path(_folder(sources, d)).rglob("*") if f.is_file()):
            return False
        return not macros or not any(_names_any(path, frozenset(macros)) for path in read)


def _input_path(sources: Path, name: str) -> Path:
    return sources / name  # an absolute name (a header outside the sources) stays as it is


def _folder(sources: Path, include_dir: str) -> str:
    """An include folder as written in an _Object, as a path prefix under ``sources``."""
    return include_dir.replace("<sources>", str(sources)).rstrip("/") + "/"


#: this process's objects, by compiler, source file and its digest
_OBJECTS: Dict[tuple, List[_Object]] = {}
#: the compiles under way, by the same key: a thread wanting one waits for it first, as it
#: may serve (the three flavours build on threads of their own)
_PENDING: Dict[tuple, threading.Event] = {}
_LOCK = threading.Lock()                  # the platforms compile on two threads
_OBJECT_DIR: List[Path] = []


#: what _file_fact computed of a file, by what and by its path and what stat says of it (the
#: same headers are checked for every library of a build: each read once)
_SEEN: Dict[tuple, object] = {}


def _stat_key(path: Path) -> Optional[tuple]:
    try:
        st = path.stat()
    except OSError:
        return None
    return (str(path), st.st_ino, st.st_size, st.st_mtime_ns)


def _file_fact(path: Path, fact: tuple, compute: Callable[[bytes], object],
               unreadable: object) -> object:
    """``compute`` of the file's bytes, once per path and stat in this process (``fact``
    names what is computed); ``unreadable`` where the file cannot be read."""
    key = _stat_key(path)
    if key is None:
        return unreadable
    if (fact, key) not in _SEEN:
        try:
            _SEEN[fact, key] = compute(path.read_bytes())
        except OSError:
            return unreadable
    return _SEEN[fact, key]


def _digest(path: Path) -> Optional[str]:
    return _file_fact(path, ("sha256",), lambda data: hashlib.sha256(data).hexdigest(), None)


def _names_any(path: Path, names: FrozenSet[str]) -> bool:
    """Whether the file's text holds any of ``names`` as a word (True when unreadable)."""
    pattern = rb"\b(?:" + "|".join(map(re.escape, sorted(names))).encode() + rb")\b"
    return _file_fact(path, ("names", names),
                      lambda data: re.search(pattern, data) is not None, True)


def _object_dir() -> Path:
    with _LOCK:
        if not _OBJECT_DIR:
            _OBJECT_DIR.append(Path(tempfile.mkdtemp(prefix="afcafl_objects_")))
            atexit.register(shutil.rmtree, _OBJECT_DIR[0], True)
        return _OBJECT_DIR[0]


def _object(p: Platform, model: str, sources: Path, c_file: str,
            includes: Sequence[Path]) -> Path:
    """The object of ``sources / c_file`` for ``p``: an earlier one that serves (the same
    source and headers, a command that differs in nothing they see), else compiled (with its
    depfile, which lists the headers)."""
    flags = tuple([f for f in COMMON_FLAGS if f not in LINK_ONLY] + list(p.flags))
    # the command with this library's sources folder taken out: the same in every library
    include_dirs = tuple(str(i).replace(str(sources), "<sources>") for i in includes)
    key = (tuple(p.compiler()), c_file, _digest(sources / c_file))
    while True:
        with _LOCK:
            candidates, pending = list(_OBJECTS.get(key, ())), _PENDING.get(key)
        for obj in candidates:  # outside the lock: the other threads' checks go on
            if obj.serves(sources, flags, include_dirs):
                return obj.path
        if pending is not None:
            pending.wait()
            continue
        with _LOCK:
            if key not in _PENDING and len(_OBJECTS.get(key, ())) == len(candidates):
                _PENDING[key] = done = threading.Event()
                break
    try:
        name = hashlib.sha256(repr((key, flags, include_dirs)).encode()).hexdigest()[:16]
        folder = Path(tempfile.mkdtemp(prefix=f"{p.name}-{name}-", dir=_object_dir()))
        obj, deps = folder / (Path(c_file).stem + ".o"), folder / "deps.d"
        _run(p, model, c_file, [*p.compiler(), *flags, *(f"-I{i}" for i in includes), "-c",
                                str(sources / c_file), "-o", str(obj), "-MD", "-MF", str(deps)])
        inputs = []
        for path in _depfile_inputs(deps.read_text()):
            path = Path.cwd() / path  # Zig's compiler writes its own headers' paths relative
            name = path.relative_to(sources).as_posix() if path.is_relative_to(sources) \
                else str(path)
            inputs.append((name, _digest(_input_path(sources, name))))
        with _LOCK:
            _OBJECTS.setdefault(key, []).append(_Object(obj, flags, include_dirs, tuple(inputs)))
        return obj
    finally:
        with _LOCK:
            del _PENDING[key]
        done.set()


def _depfile_inputs(text: str) -> List[str]:
    """The prerequisites of a compiler's make-style depfile (``obj: src hdr ...``, lines
    continued by a backslash, a space in a path escaped by one)."""
    body = text.replace("\\\n", " ").partition(": ")[2]
    return [re.sub(r"\\(.)", r"\1", w) for w in re.findall(r"(?:\\.|[^\s\\])+", body)]


@dataclass(frozen=True)
class BinaryFacts:
    """What a built binary says of itself."""

    binary_format: str            # ELF, PE, MACHO
    cpu: str                      # x86_64 or aarch64
    exports: FrozenSet[str]       # function names, without Mach-O's leading underscore
    libraries: Tuple[str, ...]    # the libraries it imports from, as written in it
    imports: FrozenSet[str]       # the functions it imports (all of them)


def inspect_binary(path: Path) -> BinaryFacts:
    import lief  # a test and check dependency only: the build does not need it

    b = lief.parse(str(path))
    if b is None:
        raise ValueError(f"{path}: not an ELF, PE or Mach-O binary")
    fmt = b.format.__name__ if hasattr(b.format, "__name__") else str(b.format).split(".")[-1]
    if isinstance(b, lief.PE.Binary):
        cpu = {"AMD64": "x86_64"}.get(str(b.header.machine).split(".")[-1], "?")
        libraries = tuple(i.name for i in b.imports)
        imports = frozenset(e.name for i in b.imports for e in i.entries if e.name)
        exports = frozenset(e.name for e in b.exported_functions)
    elif isinstance(b, lief.MachO.Binary):
        cpu = {"X86_64": "x86_64", "ARM64": "aarch64"}.get(
            str(b.header.cpu_type).split(".")[-1], "?")
        libraries = tuple(lib.name for lib in b.libraries)
        imports = frozenset(s.name.removeprefix("_") for s in b.imported_symbols)
        exports = frozenset(s.name.removeprefix("_") for s in b.exported_symbols)
        # the install name is the binary's own ID_DYLIB, listed with the libraries
        own = [c.name for c in b.commands if isinstance(c, lief.MachO.DylibCommand)
               and str(c.command).endswith("ID_DYLIB")]
        libraries = tuple(lib for lib in libraries if lib not in own)
    else:
        cpu = {"X86_64": "x86_64", "AARCH64": "aarch64"}.get(
            str(b.header.machine_type).split(".")[-1], "?")
        libraries = tuple(b.libraries)
        imports = frozenset(s.name for s in b.imported_functions)
        exports = frozenset(s.name for s in b.exported_functions)
    return BinaryFacts(fmt, cpu, exports, libraries, imports)


def binary_problems(p: Platform, facts: BinaryFacts, expected_exports: FrozenSet[str]) -> List[str]:
    """What is wrong with a binary built for ``p`` (empty: nothing): format, CPU, the exported
    functions (exactly ``expected_exports``, compiler-made symbols aside) and the imports."""
    problems = []
    if facts.binary_format != p.binary_format:
        problems.append(f"format {facts.binary_format}, not {p.binary_format}")
    if facts.cpu != p.cpu:
        problems.append(f"CPU {facts.cpu}, not {p.cpu}")
    made_by_linker = {"__dso_handle", "_mh_dylib_header", "_init", "_fini"}
    extra = sorted(facts.exports - expected_exports - made_by_linker)
    missing = sorted(expected_exports - facts.exports)
    if missing:
        problems.append(f"does not export {', '.join(missing)}")
    if extra:
        problems.append(f"exports more than the FMI functions: {', '.join(extra[:8])}")
    foreign = [lib for lib in facts.libraries
               if not any(lib.lower().startswith(r) for r in p.runtime)]
    if foreign:
        problems.append(f"imports from {', '.join(foreign)} (only {', '.join(p.runtime)} "
                        f"may be needed)")
    return problems
