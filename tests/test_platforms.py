"""The standalone FMUs' win64 and darwin64 binaries (fmus/platforms.py).

Every standalone FMU carries linux64, win64 and darwin64 binaries built from its sources/.
- All three are read back with LIEF: format, CPU, exactly the FMI functions exported, imports
  from the platform's C runtime alone (no macOS here: this is what can be checked of the
  dylibs).
- The win64 DLLs run under wine through the project's native host cross-compiled for
  Windows, given the same inputs as the linux64 binaries through the same host built for
  Linux: the outputs after every step are compared (plant, controller and the sources within
  1e-12 of each output's range, AfcaflArm within 1e-10). The C libraries' sin / cos may
  differ in the last bit; that is what the tolerance is for.

The wine tests skip where wine is not installed, except in CI (CI=true), where `.ci/run`
installs it and a missing wine fails them.
"""
from __future__ import annotations

import os
import re
import signal
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmus.build import BUILD_DIR
from fmus.controller_fmu import MODE
from fmus.platforms import PLATFORMS, WIN64, binary_problems, inspect_binary
from fmus.standalone import SPECS, STANDALONE_DIR
from harness.conformance import platforms as hosts

# wine and the cross-built binaries: minutes of setup (make test-quick leaves them out)
pytestmark = pytest.mark.slow

MODELS = [s.model for s in SPECS]
ME_ONLY = {"fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
           "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
           "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
           "fmi2GetNominalsOfContinuousStates"}
CS_ONLY = {"fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep",
           "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
           "fmi2GetBooleanStatus", "fmi2GetStringStatus"}


def fmu_path(model: str) -> Path:
    return STANDALONE_DIR / f"{model}.fmu"


def fmi2_functions() -> set:
    """Every function the FMI 2.0 standard's header declares (FMPy's copy of it)."""
    import fmpy
    text = (Path(fmpy.__file__).parent / "c-code" / "fmi2Functions.h").read_text()
    return set(re.findall(r"FMI2_Export\s+fmi2\w+TYPE\s+(fmi2\w+)\s*;", text))


def expected_exports(model: str) -> set:
    """Every function of both interfaces: the one FMI layer is every FMU's binary (as the
    Reference-FMUs'); an FMU whose description has no <ModelExchange> refuses
    fmi2ModelExchange at fmi2Instantiate (tests/test_model_exchange.py)."""
    return fmi2_functions()


ME_MODELS = {"ThreeLinkArm", "AfcaflArm"}


@pytest.mark.parametrize("model", MODELS)
def test_the_interfaces_each_fmu_declares(model):
    md = read_model_description(str(fmu_path(model)), validate=False)
    assert md.coSimulation is not None
    assert (md.modelExchange is not None) == (model in ME_MODELS), model


def test_the_standard_header_declares_what_we_expect():
    functions = fmi2_functions()
    assert ME_ONLY <= functions and CS_ONLY <= functions
    assert len(functions) == 44  # 25 common, 10 Model Exchange, 9 Co-Simulation


@pytest.mark.parametrize("model", MODELS)
def test_every_platform_is_in_every_fmu(model):
    with zipfile.ZipFile(fmu_path(model)) as z:
        binaries = sorted(n for n in z.namelist() if n.startswith("binaries/"))
    assert binaries == sorted(p.library(model) for p in PLATFORMS)


@pytest.fixture(scope="module")
def extracted(tmp_path_factory):
    """Each standalone FMU extracted once (the hosts and the binary checks read it)."""
    root = tmp_path_factory.mktemp("platforms")
    folders = {}
    for model in MODELS:
        with zipfile.ZipFile(fmu_path(model)) as z:
            z.extractall(root / model)
        folders[model] = root / model
    return folders


@pytest.mark.slow
@pytest.mark.parametrize("platform", PLATFORMS, ids=lambda p: p.name)
@pytest.mark.parametrize("model", MODELS)
def test_binary_format_exports_and_imports(extracted, model, platform):
    facts = inspect_binary(extracted[model] / platform.library(model))
    assert binary_problems(platform, facts, frozenset(expected_exports(model))) == []


def test_the_binary_check_can_fail(extracted):
    """The checks above find a wrong platform, a missing export and a foreign library."""
    linux, win, mac = PLATFORMS
    facts = inspect_binary(extracted["ThreeLinkArm"] / win.library("ThreeLinkArm"))
    assert any("format" in p for p in binary_problems(mac, facts, facts.exports))
    assert any("does not export fmi2Bogus" in p
               for p in binary_problems(win, facts, facts.exports | {"fmi2Bogus"}))
    assert any("exports more" in p
               for p in binary_problems(win, facts, facts.exports - {"fmi2DoStep"}))
    assert any("imports from" in p for p in binary_problems(
        win, facts.__class__(facts.binary_format, facts.cpu, facts.exports,
                             facts.libraries + ("libpython3.11.dll",), facts.imports),
        facts.exports))


#: what mingw-w64's runtime makes a binary import: its DLL startup's atexit table and
#: constructor calls, its pseudo-relocations, its own printf's locale; the Windows binaries
#: are linked without it (fmus/windows_runtime.py), so none of these is theirs
MINGW_RUNTIME_IMPORTS = frozenset({"_initterm", "_initterm_e", "_initialize_onexit_table",
                                   "_register_onexit_function", "_execute_onexit_table",
                                   "VirtualProtect", "VirtualQuery", "localeconv"})


@pytest.mark.parametrize("model", MODELS)
def test_the_win64_dlls_carry_no_mingw_runtime(extracted, model):
    facts = inspect_binary(extracted[model] / WIN64.library(model))
    assert facts.imports & MINGW_RUNTIME_IMPORTS == set()
    assert "pthread_mutex_lock" not in facts.exports


# --- win64 under wine ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def hosts_built(tmp_path_factory):
    if hosts.wine() is None:
        if os.environ.get("CI") == "true":
            pytest.fail("wine is not installed: .ci/run installs Debian's wine64 before the "
                        "tests")
        pytest.skip("wine is not installed (apt-get install wine64)")
    out = tmp_path_factory.mktemp("hosts")
    return hosts.build_host(out), hosts.build_windows_host(out)


def test_the_windows_host_carries_no_mingw_runtime(hosts_built):
    """Linked as the DLLs are: the UCRT and KERNEL32 alone, no mingw-w64 startup."""
    facts = inspect_binary(hosts_built[1])
    assert facts.imports & MINGW_RUNTIME_IMPORTS == set()
    assert all(lib.lower().startswith(WIN64.runtime) for lib in facts.libraries)


def _md(model):
    return read_model_description(str(fmu_path(model)), validate=False)


def _signals(md, n: int, h: float) -> tuple:
    """Every Real input driven by its start value plus a small sine of its own frequency, and
    every Real output read back."""
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    t = h * np.arange(1, n + 1)[:, None]
    start = np.array([float(v.start or 0.0) for v in inputs])
    amplitude = 0.02 * np.maximum(1.0, np.abs(start))
    frequency = 0.5 + 0.37 * np.arange(len(inputs))
    values = start + amplitude * np.sin(2 * np.pi * frequency * t + 0.3)
    return [v.valueReference for v in inputs], [v.valueReference for v in outputs], values


def _relative_difference(win: np.ndarray, linux: np.ndarray) -> float:
    """The largest difference of each output over the whole run, relative to that output's
    range of values (an output that stays near 0 is held to its own scale, not to 1)."""
    assert np.isfinite(linux).all() and np.isfinite(win).all()
    scale = np.maximum(np.abs(linux).max(axis=0), 1e-300)
    return float((np.abs(win - linux) / scale).max())


def _compare(hosts_built, extracted, model, settings=(), steps=1000, h=None, tolerance=1e-12):
    linux_host, windows_host = hosts_built
    md = _md(model)
    h = h or float(md.defaultExperiment.stepSize or 1e-3)
    inputs, outputs, values = _signals(md, steps, h)
    folder = extracted[model]
    linux = hosts.trace(linux_host, folder, model, md.guid, h, inputs, outputs, values,
                        settings(folder, posix=True) if callable(settings) else settings)
    win = hosts.trace(windows_host, folder, model, md.guid, h, inputs, outputs, values,
                      settings(folder, posix=False) if callable(settings) else settings)
    assert np.ptp(linux, axis=0).max() > 0, "the run must move"
    difference = _relative_difference(win, linux)
    assert difference <= tolerance, f"{model}: win64 differs from linux64 by {difference:.3g}"
    return difference


@pytest.mark.slow
def test_plant_on_win64(hosts_built, extracted):
    _compare(hosts_built, extracted, "ThreeLinkArm", h=1e-3)


def _vr(md, name):
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def _fis_uri(folder: Path, name: str, posix: bool) -> str:
    path = folder / "resources" / "afcafl" / "controller" / "data" / name
    return path.as_uri() if posix else "file:///" + hosts.windows_path(path)


@pytest.mark.slow
@pytest.mark.parametrize("mode", [item for item, _ in MODE.items])
@pytest.mark.parametrize("estimator", ["relative", "uri"])
def test_controller_on_win64(hosts_built, extracted, mode, estimator):
    md = _md("AfcaflController")
    mode_vr = _vr(md, "mode")

    def settings(folder, posix):
        out = [f"I{mode_vr}={MODE.value(mode)}"]
        for kind in ("diagonal", "full"):
            name = f"in_{kind}.fis"
            value = (f"afcafl/controller/data/{name}" if estimator == "relative"
                     else _fis_uri(folder, name, posix))
            out.append(f"S{_vr(md, f'fuzzy_{kind}')}={value}")
        return out

    _compare(hosts_built, extracted, "AfcaflController", settings, h=1e-3)


@pytest.mark.slow
def test_trajectory_on_win64(hosts_built, extracted):
    _compare(hosts_built, extracted, "Trajectory")


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["torque", "pulse", "spring", "sine"])
def test_disturbance_on_win64(hosts_built, extracted, kind):
    """Each kind that moves within the run's 0.1 s (the pulses start there)."""
    from fmus.disturbance_fmu import KIND
    md = _md("Disturbance")
    settings = [f"I{_vr(md, 'kind')}={KIND.value(kind)}"]
    if kind in ("torque", "pulse"):
        name = "torque_start" if kind == "torque" else "pulse_first"
        settings.append(f"R{_vr(md, name)}=0.02")
    _compare(hosts_built, extracted, "Disturbance", settings)


@pytest.mark.slow
def test_closed_loop_on_win64_with_the_loop_solved_tightly(hosts_built, extracted):
    """With the algebraic loop solved to 1e-12 (measured: 3.5e-13 apart at most)."""
    md = _md("AfcaflArm")
    _compare(hosts_built, extracted, "AfcaflArm", [f"R{_vr(md, 'loop_tolerance')}=1e-12"],
             steps=2000, tolerance=1e-10)


@pytest.mark.slow
def test_closed_loop_on_win64(hosts_built, extracted):
    """At the default loop tolerance the two platforms' last-bit differences in sin / cos can
    stop the quasi-Newton solve at different iterates, both within its tolerance: the
    currents it solves for (and Td_est = Kt I - IN qdd, made from them) agree to that
    tolerance (measured: 1.8e-9 A of 126 A), every other output within 1e-10."""
    linux_host, windows_host = hosts_built
    md = _md("AfcaflArm")
    h = float(md.defaultExperiment.stepSize)
    inputs, outputs, values = _signals(md, 2000, h)
    folder = extracted["AfcaflArm"]
    linux = hosts.trace(linux_host, folder, "AfcaflArm", md.guid, h, inputs, outputs, values)
    win = hosts.trace(windows_host, folder, "AfcaflArm", md.guid, h, inputs, outputs, values)
    names = {v.valueReference: v.name for v in md.modelVariables}
    start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None
             and v.type == "Real"}
    solved = [i for i, vr in enumerate(outputs) if names[vr].startswith(("I[", "Td_est["))]
    others = [i for i in range(len(outputs)) if i not in solved]
    assert _relative_difference(win[:, others], linux[:, others]) <= 1e-10
    currents = [i for i in solved if names[outputs[i]].startswith("I[")]
    loop = start["loop_tolerance"] * (1 + np.abs(linux[:, currents]).max())
    for i in solved:
        bound = loop * (start["Kt"] if names[outputs[i]].startswith("Td_est") else 1.0)
        assert np.abs(win[:, i] - linux[:, i]).max() <= bound, names[outputs[i]]


@pytest.mark.slow
def test_a_wrong_estimator_path_is_a_clear_error_on_win64(hosts_built, extracted):
    """Bad input stays one clear line under Windows too: the message names the file."""
    md = _md("AfcaflController")
    _, windows_host = hosts_built
    folder = extracted["AfcaflController"]
    p = hosts.run(windows_host, folder, "AfcaflController", md.guid, "run",
                  [f"S{_vr(md, 'fuzzy_diagonal')}=no/such/file.fis"])
    logs = [line for line in p.stdout.splitlines() if line.startswith("log ")]
    assert any("no/such/file.fis" in line and " 3 " in line for line in logs), p.stdout
    assert "enter 3" in p.stdout  # fmi2Error at initialization, the host carries on


def test_a_run_is_read_when_its_program_exits_not_when_what_it_started_does():
    """Wine's services, started by a prefix's first program, keep its standard output open:
    the run must end with the program (here a shell whose child holds the output for 10
    minutes), not time out waiting for the child."""
    p = hosts.run_captured(["sh", "-c", "sleep 600 & echo $!; echo done >&2"],
                           dict(os.environ), timeout=20)
    os.kill(int(p.stdout), signal.SIGTERM)
    assert (p.returncode, p.stderr) == (0, "done\n")


def test_the_comparison_can_fail(hosts_built, extracted):
    """A different input on one side is seen (the comparison is not vacuous)."""
    linux_host, _ = hosts_built
    md = _md("ThreeLinkArm")
    inputs, outputs, values = _signals(md, 200, 1e-3)
    folder = extracted["ThreeLinkArm"]
    a = hosts.trace(linux_host, folder, "ThreeLinkArm", md.guid, 1e-3, inputs, outputs, values)
    values[100:, 0] *= 1 + 1e-9
    b = hosts.trace(linux_host, folder, "ThreeLinkArm", md.guid, 1e-3, inputs, outputs, values)
    assert _relative_difference(b, a) > 1e-12


def test_the_python_fmus_stay_linux_only():
    """The Python flavour needs the build machine's interpreter: it carries linux64 alone."""
    for fmu in sorted(BUILD_DIR.glob("*.fmu")):
        with zipfile.ZipFile(fmu) as z:
            platforms = {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")}
        assert platforms == {"linux64"}, fmu.name


@pytest.mark.slow
@pytest.mark.parametrize("side", ["linux64", "win64"])
def test_an_estimator_path_with_non_ascii_characters(hosts_built, extracted, tmp_path, side):
    """A UTF-8 path with non-ASCII characters names the file on both platforms (Windows: the
    wide-character file API), and gives the numbers of the same file at an ASCII path."""
    import shutil
    from urllib.parse import quote

    md = _md("AfcaflController")
    host = hosts_built[0 if side == "linux64" else 1]
    folder = extracted["AfcaflController"]
    shipped = folder / "resources" / "afcafl" / "controller" / "data" / "in_full.fis"
    odd = tmp_path / "données_π_Ωmega" / "système.fis"
    odd.parent.mkdir()
    shutil.copy(shipped, odd)
    mode = f"I{_vr(md, 'mode')}={MODE.value('afcafl_full')}"

    def named(path: Path) -> str:
        text = str(path) if side == "linux64" else hosts.windows_path(path)
        return f"S{_vr(md, 'fuzzy_full')}=" + quote(text, safe="/:")

    inputs, outputs, values = _signals(md, 200, 1e-3)
    runs = [hosts.trace(host, folder, "AfcaflController", md.guid, 1e-3, inputs, outputs,
                        values, [mode, named(p)]) for p in (odd, shipped)]
    assert np.array_equal(runs[0], runs[1])
    missing = named(odd.with_name("système-absent.fis"))
    p = hosts.run(host, folder, "AfcaflController", md.guid, "run", [mode, missing])
    assert "enter 3" in p.stdout and "absent.fis" in p.stdout, p.stdout
