"""The FMI 3.0 FMUs' five platforms (fmus/platforms.py's FMI3_PLATFORMS, fmus/fmi3_build.py).

Every FMI 3.0 FMU carries x86_64-linux, x86_64-windows, x86_64-darwin, aarch64-darwin and
aarch64-linux binaries, built with the same flags (-ffp-contract=off) from its sources/.
- All five are read back with LIEF: format, CPU, exactly the fmi3* functions the standard's
  header declares exported, imports from the platform's C runtime alone (what can be checked
  of the darwin ones here).
- x86_64-windows under wine and aarch64-linux under qemu-user, each through the project's
  FMI 3.0 C host (harness/conformance/native/fmu3_host.c) built for that platform, against
  the same host and inputs on x86_64-linux: every output after each of 1,000 steps within
  1e-12 of that output's range (plant, controller, the sources; the closed loop with its
  loop solved to 1e-12, within 1e-10); and the same on the Model Exchange side of
  ThreeLinkArm and AfcaflArm (the host's explicit Euler steps and the time events). The C
  libraries' sin / cos may differ in the last bit; that is what the tolerance is for.

The emulated runs skip where wine or qemu-user is missing, except in CI (CI=true), where
`.ci/run` installs them and a missing one fails them.
"""
from __future__ import annotations

import os
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmus.controller_fmu import MODE
from fmus.disturbance_fmu import KIND
from fmus.fmi3_build import FMI3_DIR, INCLUDE
from fmus.platforms import FMI3_PLATFORMS, binary_problems, inspect_binary
from fmus.standalone import SPECS
from harness.conformance import fmi3_hosts as hosts
from test_platforms import MINGW_RUNTIME_IMPORTS

pytestmark = pytest.mark.slow  # cross-built binaries, wine and qemu: minutes

ROOT = Path(__file__).resolve().parent.parent
MODELS = [s.model for s in SPECS]
EMULATED = [p for p in hosts.RUNNABLE if p != "x86_64-linux"]


def fmu_path(model: str) -> Path:
    return FMI3_DIR / f"{model}.fmu"


def fmi3_functions() -> frozenset:
    """Every function the FMI 3.0 standard's header declares."""
    text = (ROOT / INCLUDE / "fmi3Functions.h").read_text()
    return frozenset(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+)\s*;", text))


def test_the_standard_header_declares_what_we_expect():
    functions = fmi3_functions()
    assert {"fmi3DoStep", "fmi3InstantiateCoSimulation", "fmi3GetFloat64",
            "fmi3SerializeFMUState", "fmi3ActivateModelPartition",
            "fmi3InstantiateModelExchange", "fmi3GetContinuousStateDerivatives",
            "fmi3UpdateDiscreteStates", "fmi3GetAdjointDerivative"} <= functions
    assert len(functions) == 75  # every interface's: an FMU exports them all


def test_five_platforms_named_as_fmi3_names_them():
    assert [p.name for p in FMI3_PLATFORMS] == ["x86_64-linux", "x86_64-windows",
                                                "x86_64-darwin", "aarch64-darwin",
                                                "aarch64-linux"]


@pytest.mark.parametrize("model", MODELS)
def test_every_platform_is_in_every_fmu(model):
    with zipfile.ZipFile(fmu_path(model)) as z:
        binaries = sorted(n for n in z.namelist() if n.startswith("binaries/"))
    assert binaries == sorted(p.library(model) for p in FMI3_PLATFORMS)


@pytest.fixture(scope="module")
def extracted(tmp_path_factory):
    root = tmp_path_factory.mktemp("fmi3_platforms")
    folders = {}
    for model in MODELS:
        with zipfile.ZipFile(fmu_path(model)) as z:
            z.extractall(root / model)
        folders[model] = root / model
    return folders


@pytest.mark.parametrize("platform", FMI3_PLATFORMS, ids=lambda p: p.name)
@pytest.mark.parametrize("model", MODELS)
def test_binary_format_cpu_exports_and_imports(extracted, model, platform):
    facts = inspect_binary(extracted[model] / platform.library(model))
    assert binary_problems(platform, facts, fmi3_functions()) == []


def test_the_darwin_dylibs_have_an_rpath_install_name(extracted):
    import lief
    for p in FMI3_PLATFORMS:
        if p.binary_format == "MACHO":
            b = lief.parse(str(extracted["ThreeLinkArm"] / p.library("ThreeLinkArm")))
            own = [c.name for c in b.commands if isinstance(c, lief.MachO.DylibCommand)
                   and str(c.command).endswith("ID_DYLIB")]
            assert own == ["@rpath/ThreeLinkArm.dylib"], p.name


def test_the_binary_check_can_fail(extracted):
    """A binary of the other CPU, or one that lacks a function, is seen."""
    by_name = {p.name: p for p in FMI3_PLATFORMS}
    arm = inspect_binary(extracted["ThreeLinkArm"] / by_name["aarch64-darwin"].library(
        "ThreeLinkArm"))
    assert any("CPU aarch64, not x86_64" in p
               for p in binary_problems(by_name["x86_64-darwin"], arm, fmi3_functions()))
    assert any("does not export fmi3Bogus" in p for p in binary_problems(
        by_name["aarch64-darwin"], arm, fmi3_functions() | {"fmi3Bogus"}))


@pytest.mark.parametrize("model", MODELS)
def test_the_windows_dlls_carry_no_mingw_runtime(extracted, model):
    windows = next(p for p in FMI3_PLATFORMS if p.name == "x86_64-windows")
    assert inspect_binary(extracted[model] / windows.library(model)).imports \
        & MINGW_RUNTIME_IMPORTS == set()


# --- the same numbers on x86_64-windows (wine) and aarch64-linux (qemu-user) ---------------

@pytest.fixture(scope="module")
def host_exes(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmu3_hosts")
    return {p: hosts.build_host(p, out) for p in hosts.RUNNABLE}


def test_the_windows_host_carries_no_mingw_runtime(host_exes):
    facts = inspect_binary(host_exes["x86_64-windows"])
    assert facts.imports & MINGW_RUNTIME_IMPORTS == set()
    assert all(lib.lower().startswith(("kernel32.dll", "api-ms-win-crt-"))
               for lib in facts.libraries)


def _runner(platform):
    why = hosts.runner_missing(platform)
    if why:
        if os.environ.get("CI") == "true":
            pytest.fail(f"{why}: .ci/run installs it before the tests")
        pytest.skip(why)


def _md(model):
    return read_model_description(str(fmu_path(model)), validate=False)


def _vr(md, name):
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def _size(v) -> int:
    return int(v.dimensions[0].start) if v.dimensions else 1


def _signals(md, n: int, h: float):
    """Every Float64 input at its start values plus a small sine of its own frequency (one
    per element), every Float64 output read back."""
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Float64"]
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Float64"]
    start = np.array([float(x) for v in inputs for x in str(v.start).split()])
    t = h * np.arange(1, n + 1)[:, None]
    amplitude = 0.02 * np.maximum(1.0, np.abs(start))
    frequency = 0.5 + 0.37 * np.arange(len(start))
    values = start + amplitude * np.sin(2 * np.pi * frequency * t + 0.3)
    return ([(v.valueReference, _size(v)) for v in inputs],
            [(v.valueReference, _size(v)) for v in outputs], values)


def _relative_difference(other: np.ndarray, reference: np.ndarray) -> float:
    """The largest difference of each output over the run, relative to its range."""
    assert np.isfinite(reference).all() and np.isfinite(other).all()
    scale = np.maximum(np.abs(reference).max(axis=0), 1e-300)
    return float((np.abs(other - reference) / scale).max())


#: (model, settings by name, tolerance): the plant, the controller in every mode, each
#: moving disturbance kind, the trajectory, the closed loop solved tightly
CASES = ([("ThreeLinkArm", {}, 1e-12)]
         + [("AfcaflController", {"mode": ("E", MODE.value(m))}, 1e-12) for m, _ in MODE.items]
         + [("Disturbance", {"kind": ("E", KIND.value(k)),
                             "torque_start": ("R", 0.02), "pulse_first": ("R", 0.02)}, 1e-12)
            for k in ("torque", "pulse", "spring", "sine")]
         + [("Trajectory", {}, 1e-12),
            ("AfcaflArm", {"loop_tolerance": ("R", 1e-12)}, 1e-10)])


#: the closed loop at its default step (at 1 ms its rk4 sub-steps diverge under the moving
#: disturbance inputs), every other FMU at 1 ms
STEP_OF = {"AfcaflArm": 1e-4}


def compare(host_exes, extracted, platform, model, settings, steps=1000, interface="cs"):
    """(relative difference, bit-identical) of ``platform``'s run against x86_64-linux's."""
    md = _md(model)
    h = STEP_OF.get(model, 1e-3)
    args = [f"{kind}{_vr(md, name)}={value}" for name, (kind, value) in settings.items()]
    inputs, outputs, values = _signals(md, steps, h)
    folder = extracted[model]
    runs = [hosts.trace(host_exes[p], p, folder, model, md.guid, h, inputs, outputs, values,
                        args, interface=interface) for p in ("x86_64-linux", platform)]
    assert np.ptp(runs[0], axis=0).max() > 0, "the run must move"
    return _relative_difference(runs[1], runs[0]), runs[0].tobytes() == runs[1].tobytes()


@pytest.mark.parametrize("platform", EMULATED)
@pytest.mark.parametrize("model,settings,tolerance", CASES,
                         ids=[f"{m}-{'-'.join(f'{k}={v[1]}' for k, v in s.items())}"
                              for m, s, _ in CASES])
def test_the_numbers_of_x86_64_linux(host_exes, extracted, platform, model, settings,
                                     tolerance):
    _runner(platform)
    difference, identical = compare(host_exes, extracted, platform, model, settings)
    print(f"{model} {platform}: {difference:.3g} relative, bit-identical {identical}")
    assert difference <= tolerance, f"{model}: {platform} differs by {difference:.3g}"


#: Model Exchange: the plant with its actuator lag (its current a state too), the closed loop
#: with its controller sampled at time events every step (Ts, its default, is the step)
ME_CASES = [("ThreeLinkArm", {"tau_a": ("R", 0.02)}, 1e-12),
            ("AfcaflArm", {"loop_tolerance": ("R", 1e-12)}, 1e-10)]


@pytest.mark.parametrize("platform", EMULATED)
@pytest.mark.parametrize("model,settings,tolerance", ME_CASES, ids=[m for m, _, _ in ME_CASES])
def test_the_model_exchange_numbers_of_x86_64_linux(host_exes, extracted, platform, model,
                                                    settings, tolerance):
    _runner(platform)
    difference, identical = compare(host_exes, extracted, platform, model, settings,
                                    interface="me")
    print(f"{model} ME {platform}: {difference:.3g} relative, bit-identical {identical}")
    assert difference <= tolerance, f"{model} ME: {platform} differs by {difference:.3g}"


def test_the_model_exchange_run_is_not_the_co_simulation_run(host_exes, extracted):
    """The host's "me" scenario runs Model Exchange: other numbers than the same inputs'
    Co-Simulation (rk4 inside the FMU, not the host's Euler), both moving."""
    md = _md("ThreeLinkArm")
    inputs, outputs, values = _signals(md, 200, 1e-3)
    folder, exe = extracted["ThreeLinkArm"], host_exes["x86_64-linux"]
    cs, me = (hosts.trace(exe, "x86_64-linux", folder, "ThreeLinkArm", md.guid, 1e-3, inputs,
                          outputs, values, interface=i) for i in ("cs", "me"))
    assert np.ptp(me, axis=0).max() > 0 and np.array_equal(me[0], cs[0])
    assert 1e-9 < _relative_difference(me, cs) < 1e-1


def test_the_comparison_can_fail(host_exes, extracted):
    """A different input on one side is seen (the comparison is not vacuous)."""
    md = _md("ThreeLinkArm")
    inputs, outputs, values = _signals(md, 200, 1e-3)
    folder, exe = extracted["ThreeLinkArm"], host_exes["x86_64-linux"]
    a = hosts.trace(exe, "x86_64-linux", folder, "ThreeLinkArm", md.guid, 1e-3, inputs,
                    outputs, values)
    values[100:, 0] *= 1 + 1e-9
    b = hosts.trace(exe, "x86_64-linux", folder, "ThreeLinkArm", md.guid, 1e-3, inputs,
                    outputs, values)
    assert _relative_difference(b, a) > 1e-12
