"""The benchmark's closed loop as one C loop with no FMI (``native/c_direct.c``): the plant
kernel and the plain-C controller the standalone FMUs are made of, coupled as the master's
loose coupling couples the FMUs. Compiled once per process at first use (``cc -O2
-ffp-contract=off``, like the kernels) and driven through ctypes: the baseline of
``us_per_step_c_direct``.
"""
from __future__ import annotations

import ctypes
import functools
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from controller.law import Mode
from controller.trajectory import Circle
from plant.integrate import substeps
from plant.params import PAPER_ARM

from ..experiment.disturbances import TipPulse, steps_of
from ..experiment.runner import DIVERGENCE_BOUND_M, start_parameters
from ..experiment.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]
SOURCE = Path(__file__).resolve().parent / "native" / "c_direct.c"
NATIVE = ROOT / "controller" / "native"
SOURCES = (SOURCE, NATIVE / "law.c", *sorted(NATIVE.glob("fuzzy_*.c")),
           NATIVE / "builtin_systems.c")
INCLUDES = (ROOT / "plant", NATIVE)
COLUMNS = ("time", "x", "y", "q[1]", "q[2]", "q[3]", "I[1]", "I[2]", "I[3]", "IN[1]",
           "IN[2]", "IN[3]")
MAX_SUBSTEP_S = 1e-4   # the plant FMU's default max_substep


class _Scenario(ctypes.Structure):
    _fields_ = [("arm", ctypes.c_double * 9), ("kt", ctypes.c_double),
                ("q0", ctypes.c_double * 3), ("h", ctypes.c_double), ("steps", ctypes.c_long),
                ("substeps", ctypes.c_int), ("mode", ctypes.c_int),
                ("center", ctypes.c_double * 2), ("radius", ctypes.c_double),
                ("speed", ctypes.c_double), ("pulse_first", ctypes.c_long),
                ("pulse_width", ctypes.c_long), ("pulse_period", ctypes.c_long),
                ("pulse_force", ctypes.c_double * 2), ("bound", ctypes.c_double),
                ("record_every", ctypes.c_long)]


class CLoop(NamedTuple):
    points: int            # communication points run (steps + 1 unless it diverged)
    seconds: float         # the loop's wall time (no setup)
    record: np.ndarray     # rows of COLUMNS, every record_every points and the last


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """The compiled loop (once per process, in a scratch folder)."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise RuntimeError("the C-direct benchmark needs a C compiler (cc)")
    scratch = Path(tempfile.mkdtemp(prefix="afcafl_c_direct_"))
    out = scratch / "libafcafl_c_direct.so"
    cmd = [cc, "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-fPIC", "-shared",
           *(f"-I{d}" for d in INCLUDES), *map(str, SOURCES), "-lm", "-o", str(out)]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode:
            raise RuntimeError(f"compiling the C-direct benchmark failed ({' '.join(cmd)}):\n"
                               f"{p.stderr.strip()}")
        lib = ctypes.CDLL(str(out))
    finally:  # loaded, the library stays mapped: every process left a folder in /tmp before
        shutil.rmtree(scratch, ignore_errors=True)
    lib.cd_run.restype = ctypes.c_long
    lib.cd_run.argtypes = [ctypes.POINTER(_Scenario), ctypes.POINTER(ctypes.c_double),
                           ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_long),
                           ctypes.c_char_p, ctypes.c_size_t]
    return lib


def c_scenario(scenario: Scenario) -> _Scenario:
    """The C loop's scenario of a Scenario it can run: the circle, a tip pulse train or no
    disturbance, loose coupling, the FMUs' default parameters (ValueError otherwise)."""
    if scenario.coupling != "loose" or scenario.jacobi:
        raise ValueError("the C loop is the loose (Gauss-Seidel) coupling only")
    if scenario.controller_parameters or scenario.plant_parameters or scenario.noise:
        raise ValueError("the C loop runs the FMUs' default parameters and no noise")
    trajectory, disturbance = scenario.make_trajectory(), scenario.make_disturbance()
    if not isinstance(trajectory, Circle):
        raise ValueError(f"the C loop follows the circle, not {scenario.trajectory!r}")
    if scenario.disturbance not in ("pulse", "none"):
        raise ValueError(f"the C loop has the tip pulse or no disturbance, not "
                         f"{scenario.disturbance!r}")
    h = scenario.step_s
    pulse = disturbance if isinstance(disturbance, TipPulse) else TipPulse(force_n=(0.0, 0.0))
    q0 = start_parameters(scenario)
    if scenario.start != "rest" or set(q0) != {"q0[1]", "q0[2]", "q0[3]"}:
        raise ValueError("the C loop starts at rest")
    arm = PAPER_ARM
    return _Scenario(
        arm=(ctypes.c_double * 9)(*arm.coeffs), kt=arm.kt_nm_per_a,
        q0=(ctypes.c_double * 3)(*(q0[f"q0[{i}]"] for i in (1, 2, 3))), h=h,
        steps=int(round(scenario.t_end_s / h)), substeps=substeps(h, MAX_SUBSTEP_S),
        mode=Mode.from_label(scenario.mode).value,
        center=(ctypes.c_double * 2)(*trajectory.center_m), radius=trajectory.radius_m,
        speed=trajectory.speed_m_s, pulse_first=steps_of(pulse.first_s, h, "pulse start"),
        pulse_width=steps_of(pulse.width_s, h, "pulse width"),
        pulse_period=steps_of(pulse.period_s, h, "pulse period"),
        pulse_force=(ctypes.c_double * 2)(*pulse.force_n), bound=DIVERGENCE_BOUND_M,
        record_every=scenario.record_every)


def run(scenario: Scenario) -> CLoop:
    """One run of the C loop on the scenario (see c_scenario)."""
    sc = c_scenario(scenario)
    rows = sc.steps // sc.record_every + 2
    record = np.zeros((rows, len(COLUMNS)))
    seconds, points = ctypes.c_double(), ctypes.c_long()
    err = ctypes.create_string_buffer(1024)
    n = library().cd_run(ctypes.byref(sc), record.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                         ctypes.byref(seconds), ctypes.byref(points), err, len(err))
    if n < 0:
        raise RuntimeError(err.value.decode(errors="replace"))
    return CLoop(points.value, seconds.value, record[:n].copy())
