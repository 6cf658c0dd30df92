"""The standalone FMUs' binaries on other platforms, run where this machine can run them.

- win64: the native C host (native/fmu_host.c) cross-compiled for Windows with Zig, running
  the FMUs' win64 DLLs under wine (Debian's wine64; ``.ci/run`` installs it). Paths given to
  the Windows side are drive paths (``Z:/...``, wine's view of the Linux root).
- linux64: the same host built by the machine's compiler, the reference.

``trace`` drives one FMU through the host's "trace" scenario (inputs read from stdin, every
output printed exactly after each step) and returns the outputs as an array, so that two
platforms' runs of the same inputs can be compared number for number.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path, PurePosixPath
from typing import Dict, Optional, Sequence

import numpy as np

from fmus import windows_runtime

from .common import HOST_SOURCE, build_host, host_env

ROOT = Path(__file__).resolve().parents[2]
#: wine's configuration, made once (its first start takes ~5 s) and reused
WINE_PREFIX = ROOT / ".venv" / "wine"
#: how long wine's server (and with it wine's own services, started by a prefix's first
#: program) stays up after its last program: a program then starts in 0.07 s instead of the
#: 0.7 s of starting them again
WINE_PERSIST_S = 60


class HostRunError(RuntimeError):
    """The host did not run the scenario to its end (its output says where it stopped)."""


def wine() -> Optional[str]:
    """The wine launcher, or None where it is not installed."""
    return shutil.which("wine") or shutil.which("wine64")


def wine_env() -> Dict[str, str]:
    env = host_env()
    WINE_PREFIX.mkdir(parents=True, exist_ok=True)
    env.update(WINEPREFIX=str(WINE_PREFIX), WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    return env


def _keep_wine_up(env: Dict[str, str]) -> None:
    """Start the prefix's wine server persistent, unless one runs already (then this exits at
    once and changes nothing); a machine without a separate server program skips it."""
    server = shutil.which("wineserver") or shutil.which("wineserver64")
    if server:
        subprocess.run([server, f"-p{WINE_PERSIST_S}"], env=env, stdin=subprocess.DEVNULL,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)


def run_captured(cmd: Sequence[str], env: Dict[str, str], stdin: str = "",
                 timeout: float = 300) -> subprocess.CompletedProcess:
    """``subprocess.run(cmd, input=stdin, capture_output=True, text=True)`` with the output
    read from files instead of pipes. A Windows program's first start under wine leaves wine's
    services running, and they inherit its standard output: a pipe's reader would wait for them
    to exit (2.7 s a run, wine's server shutting them down and the next run starting them
    again), where the program has long finished."""
    if cmd[0] == wine():
        _keep_wine_up(env)
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        p = subprocess.run(cmd, input=stdin.encode(), stdout=out, stderr=err, timeout=timeout,
                           env=env)
        text = []
        for f in (out, err):
            f.seek(0)
            text.append(f.read().decode(errors="replace"))
    return subprocess.CompletedProcess(p.args, p.returncode, *text)


def windows_path(path: Path) -> str:
    """How a Windows program under wine names a Linux path (drive Z: is the root)."""
    return "Z:" + PurePosixPath(path.resolve()).as_posix()


def build_windows_host(out_dir: Path) -> Path:
    """The native host as a win64 program (Zig's C compiler, as the FMUs' DLLs are built)."""
    import fmpy

    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / "fmu_host.exe"
    headers = Path(fmpy.__file__).parent / "c-code"
    # linked as the DLLs are (fmus/windows_runtime.py: the UCRT's import libraries and an
    # entry point of the project's), so that no program of the project builds mingw-w64's
    # runtime from source
    windows_runtime.build_program(HOST_SOURCE, ["-O1", "-Wall", f"-I{headers}"], exe)
    return exe


def host_command(exe: Path, folder: Path, model: str, guid: str, scenario: str,
                 settings: Sequence[str] = (), vr: int = 0) -> list:
    if exe.suffix == ".exe":
        return [wine(), str(exe), windows_path(folder), model, guid, str(vr), scenario,
                *settings]
    return [str(exe), str(folder), model, guid, str(vr), scenario, *settings]


def run(exe: Path, folder: Path, model: str, guid: str, scenario: str,
        settings: Sequence[str] = (), stdin: str = "", vr: int = 0,
        timeout: float = 300) -> subprocess.CompletedProcess:
    env = wine_env() if exe.suffix == ".exe" else host_env()
    return run_captured(host_command(exe, folder, model, guid, scenario, settings, vr), env,
                        stdin, timeout)


def trace_input(h: float, inputs: Sequence[int], outputs: Sequence[int],
                values: np.ndarray) -> str:
    """The "trace" scenario's standard input: ``values`` has one row of input values a step."""
    rows = [f"{h!r} {len(values)} {len(inputs)} {len(outputs)}",
            " ".join(str(v) for v in inputs), " ".join(str(v) for v in outputs)]
    rows += [" ".join(repr(float(x)) for x in row) for row in values]
    return "\n".join(rows) + "\n"


def trace(exe: Path, folder: Path, model: str, guid: str, h: float, inputs: Sequence[int],
          outputs: Sequence[int], values: np.ndarray, settings: Sequence[str] = ()) -> np.ndarray:
    """The outputs after initialization and after each step (len(values) + 1 rows)."""
    p = run(exe, folder, model, guid, "trace", settings,
            trace_input(h, inputs, outputs, values))
    rows = [line.split()[2:] for line in p.stdout.splitlines() if line.startswith("row ")]
    if p.returncode != 0 or len(rows) != len(values) + 1:
        tail = " | ".join(p.stdout.splitlines()[-6:])
        raise HostRunError(f"{model} ({exe.name}): exit {p.returncode}, {len(rows)} rows of "
                           f"{len(values) + 1}: {tail} {p.stderr[-300:]}")
    return np.array(rows, dtype=float)


__all__ = ["HostRunError", "WINE_PREFIX", "build_host", "build_windows_host", "run",
           "run_captured", "trace",
           "trace_input", "wine", "wine_env", "windows_path"]
