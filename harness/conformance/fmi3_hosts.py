"""The FMI 3.0 FMUs' binaries on other platforms, through the project's FMI 3.0 C host.

native/fmu3_host.c is built for each platform it can run on here, with the compiler that
builds the FMUs' binaries for it (fmus/platforms.py's FMI3_PLATFORMS):
- x86_64-linux: the machine's compiler, the reference;
- x86_64-windows: Zig, run under wine (platforms.py: wine's prefix and drive paths);
- aarch64-linux: Zig, run under qemu-user (Debian's qemu-user-static) with the aarch64 C
  library (Debian's libc6-arm64-cross) as its root: a dynamically linked host, as a static
  one cannot dlopen.
``trace`` runs the host's "trace" scenario (inputs from stdin, every output printed exactly
after each step) and returns the outputs, one row a step; ``interface="me"`` the same on
the FMU's Model Exchange side (the host's explicit Euler steps and its time events).
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Optional, Sequence, Tuple

import numpy as np

from fmus import windows_runtime
from fmus.platforms import FMI3_PLATFORMS, NO_COMPILER_RT

from .common import host_env
from .platforms import HostRunError, run_captured, wine, wine_env, windows_path

ROOT = Path(__file__).resolve().parents[2]
HOST3_SOURCE = Path(__file__).resolve().parent / "native" / "fmu3_host.c"
HEADERS = ROOT / "fmus" / "native" / "fmi3" / "include"
AARCH64_ROOT = Path("/usr/aarch64-linux-gnu")
#: the platforms a host runs on here (the darwin binaries are checked, not run)
RUNNABLE = ("x86_64-linux", "x86_64-windows", "aarch64-linux")
#: the aarch64 host's Zig target, the FMUs' (the Windows host links through
#: fmus/windows_runtime.py)
AARCH64_TARGET = next(p.zig_target for p in FMI3_PLATFORMS if p.name == "aarch64-linux")


def qemu() -> Optional[str]:
    """The aarch64 user-mode emulator, or None where it (or the aarch64 C library) is not
    installed."""
    exe = shutil.which("qemu-aarch64-static")
    return exe if exe and (AARCH64_ROOT / "lib").is_dir() else None


def runner_missing(platform: str) -> Optional[str]:
    """Why a host of this platform cannot run here (None: it can)."""
    if platform == "x86_64-windows" and wine() is None:
        return "wine is not installed"
    if platform == "aarch64-linux" and qemu() is None:
        return "qemu-aarch64-static or /usr/aarch64-linux-gnu (libc6-arm64-cross) is missing"
    return None


def build_host(platform: str, out_dir: Path) -> Path:
    """fmu3_host.c for ``platform`` (one of RUNNABLE)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / (f"fmu3_host-{platform}" + (".exe" if "windows" in platform else ""))
    # no contraction into FMA (as the FMUs' binaries): the Model Exchange run's Euler steps
    # are the host's arithmetic
    options = ["-O1", "-ffp-contract=off", "-Wall", f"-I{HEADERS}",
               f'-DFMI3_PLATFORM="{platform}"']
    if platform == "x86_64-windows":  # linked as the DLLs are, mingw-w64's runtime unbuilt
        windows_runtime.build_program(HOST3_SOURCE, options, exe)
        return exe
    flags = [*options, str(HOST3_SOURCE), "-o", str(exe)]
    if platform == "x86_64-linux":
        cmd = ["cc", *flags, "-ldl"]
    else:
        # without compiler_rt, as the FMUs' aarch64 binaries (fmus/platforms.py)
        cmd = [sys.executable, "-m", "ziglang", "cc", "-target", AARCH64_TARGET, *flags,
               "-ldl", *NO_COMPILER_RT, "-lc"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


#: the host's scenario of each interface
SCENARIOS = {"cs": "trace", "me": "me"}


def _command(exe: Path, platform: str, folder: Path, model: str, token: str,
             settings: Sequence[str], scenario: str = "trace") -> Tuple[list, dict]:
    env = host_env()
    if platform == "x86_64-windows":
        return [wine(), str(exe), windows_path(folder), model, token, scenario, *settings], \
            wine_env()
    args = [str(exe), str(folder), model, token, scenario, *settings]
    if platform == "aarch64-linux":
        args = [qemu(), "-L", str(AARCH64_ROOT), *args]
    return args, env


def trace_input(h: float, inputs: Sequence[Tuple[int, int]], outputs: Sequence[Tuple[int, int]],
                values: np.ndarray) -> str:
    """The "trace" scenario's standard input: (value reference, count) pairs, ``values``
    one row of all the inputs' values a step."""
    rows = [f"{h!r} {len(values)} {len(inputs)} {len(outputs)}",
            " ".join(f"{vr}:{n}" for vr, n in inputs),
            " ".join(f"{vr}:{n}" for vr, n in outputs)]
    rows += [" ".join(repr(float(x)) for x in row) for row in values]
    return "\n".join(rows) + "\n"


def trace(exe: Path, platform: str, folder: Path, model: str, token: str, h: float,
          inputs: Sequence[Tuple[int, int]], outputs: Sequence[Tuple[int, int]],
          values: np.ndarray, settings: Sequence[str] = (), timeout: float = 600,
          interface: str = "cs") -> np.ndarray:
    """The outputs after initialization and after each step (len(values) + 1 rows), in
    Co-Simulation (``interface="cs"``) or Model Exchange (``"me"``)."""
    cmd, env = _command(exe, platform, folder, model, token, settings, SCENARIOS[interface])
    p = run_captured(cmd, env, trace_input(h, inputs, outputs, values), timeout)
    rows = [line.split()[2:] for line in p.stdout.splitlines() if line.startswith("row ")]
    if p.returncode != 0 or len(rows) != len(values) + 1:
        tail = " | ".join(p.stdout.splitlines()[-6:])
        raise HostRunError(f"{model} ({platform}): exit {p.returncode}, {len(rows)} rows of "
                           f"{len(values) + 1}: {tail} {p.stderr[-300:]}")
    return np.array(rows, dtype=float)
