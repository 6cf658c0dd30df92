"""The standalone C FMUs (fmus/build/standalone/, fmus/standalone.py) against the Python FMUs.

The references are independent of the C code: the Python FMUs (the Python definitions of
the plant and the controller behind the Python layer), FMPy's validation and its own build
of the shipped sources, readelf. What is held:
- the model description: valid, the same variables / value references / units / start
  values / ModelStructure as the Python FMU's, its own GUID, every .c file in <SourceFiles>;
- the binary: NEEDED only libc / libm (/ ld-linux), only fmi2* exported, no .py in the FMU;
- the plant bit for bit (every output, every step) over the paper's path (the inputs of a
  closed loop of the Python pair, with and without the actuator lag, with disturbances) and
  at random states, parameters, inputs and step sizes;
- the controller to 1e-12 relative (measured: the same doubles) in all four modes over the
  paper's path and at random inputs, with Td_filter and IN_sample_period off and on;
- parameter errors, non-finite inputs, the near-singular Jacobian: the Python FMU's messages
  word for word; a bad .fis file: fmi2Error naming file, line and field; solver dop853;
- FMU state get / set and serialize / deserialize continue bit for bit; a state of the
  other FMU (or of the Python build) is refused;
- fmpy.build.build_platform_binary on the unzipped FMU without binaries/ rebuilds a binary
  that gives the shipped one's results;
- 8 runs in 4 threads give the sequential results bit for bit.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from fmus.platforms import PLATFORMS
from fmus.standalone import SPECS
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from controller.trajectory import Circle
from fmus.build import (BUILD_DIR, CONTROLLER_FMU, PLANT_FMU, STANDALONE_CONTROLLER_FMU,
                        STANDALONE_DIR, STANDALONE_PLANT_FMU)
from harness.engine.fmu import FmuError, Instance
from plant.kinematics import start_configuration

PY_PLANT, PY_CONTROLLER = BUILD_DIR / PLANT_FMU, BUILD_DIR / CONTROLLER_FMU
SA_PLANT, SA_CONTROLLER = STANDALONE_DIR / STANDALONE_PLANT_FMU, \
    STANDALONE_DIR / STANDALONE_CONTROLLER_FMU
PAIRS = {"ThreeLinkArm": (PY_PLANT, SA_PLANT), "AfcaflController": (PY_CONTROLLER, SA_CONTROLLER)}
PLANT_IN = [f"I[{i}]" for i in (1, 2, 3)] + [f"tau_d[{i}]" for i in (1, 2, 3)] + \
    ["F_tip[1]", "F_tip[2]"]
PLANT_OUT = [f"{s}[{i}]" for s in ("q", "qd", "qdd", "tau") for i in (1, 2, 3)] + \
    ["x", "y", "xd", "yd"]
CTRL_IN = [f"{s}[{i}]" for s in ("q", "qd", "qdd", "tau") for i in (1, 2, 3)] + \
    ["x_ref", "y_ref", "xd_ref", "yd_ref", "xdd_ref", "ydd_ref"]
CTRL_OUT = [f"{s}[{i}]" for s in ("I", "IN", "Td_est") for i in (1, 2, 3)]
MODES = (1, 2, 3, 4)
SETTINGS = ({}, {"Td_filter": 1e-3, "IN_sample_period": 1e-2})
REL = 1e-12
SHIPPED_DATA = Path(__file__).resolve().parent.parent / "controller" / "data"


@pytest.fixture(scope="module", autouse=True)
def built():
    for path in (PY_PLANT, PY_CONTROLLER, SA_PLANT, SA_CONTROLLER):
        if not path.exists():
            pytest.fail(f"{path} is missing: run `make fmus` (make test does it first)")


def ulps(a, b) -> int:
    """The largest distance in units in the last place between two float arrays (0 when
    they are the same doubles, NaNs included)."""
    a, b = np.asarray(a, dtype=np.float64).ravel(), np.asarray(b, dtype=np.float64).ravel()
    both_nan = np.isnan(a) & np.isnan(b)
    ia, ib = a.view(np.int64).astype(object), b.view(np.int64).astype(object)
    diffs = [0 if n else abs(x - y) for x, y, n in zip(ia, ib, both_nan)]
    return max(diffs, default=0)


def max_rel(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    ok = ~np.isnan(a)
    a, b = a[ok], b[ok]
    scale = np.maximum(np.abs(a), np.abs(b))
    diff = np.abs(a - b)
    rel = np.where(diff == 0, 0.0, diff / np.where(scale == 0, 1.0, scale))
    return float(rel.max(initial=0.0))


# --- the paper's path: a closed loop of the Python pair, recorded --------------------------

def paper_path(step: float = 1e-3, stop: float = math.pi, tau_a: float = 0.0,
               disturbed: bool = False):
    """The inputs each FMU got along the paper's circle in a loose (Gauss-Seidel) loop of the
    two Python FMUs (controller mode afcafl_full, which is stable sampled): (plant inputs,
    controller inputs), one row per communication point."""
    circle = Circle()
    n = int(round(stop / step))
    plant_rows, ctrl_rows = [], []
    with Instance(PY_PLANT, "plant") as plant, Instance(PY_CONTROLLER, "ctrl") as ctrl:
        plant.initialize({"tau_a": tau_a})
        ctrl.initialize({"mode": 3})
        for k in range(n):
            t = k * step
            y = plant.get_real(PLANT_OUT)
            u = list(y[:12]) + list(circle.at(t))
            ctrl.set_real(CTRL_IN, u)
            current = ctrl.get_real(CTRL_OUT[:3])
            tau_d = [100.0 * (t > 0.5), 0.0, -20.0 * (t > 1.5)] if disturbed else [0.0] * 3
            f_tip = [100.0 if 1.0 <= t < 1.01 else 0.0, -400.0 * (y[13] - 0.2)] if disturbed \
                else [0.0, 0.0]
            p = list(current) + tau_d + f_tip
            plant.set_real(PLANT_IN, p)
            plant_rows.append(p)
            ctrl_rows.append(u)
            ctrl.do_step(t, step)
            plant.do_step(t, step)
    return np.array(plant_rows), np.array(ctrl_rows)


@pytest.fixture(scope="module")
def path_inputs():
    return paper_path()


def run_plant(fmu, params, rows, steps):
    """Every plant output before the first and after every step, for rows of inputs."""
    out = []
    with Instance(fmu, "plant") as p:
        p.initialize(params)
        t = 0.0
        for u, h in zip(rows, steps):
            p.set_real(PLANT_IN, u)
            out.append(p.get_real(PLANT_OUT))
            p.do_step(t, h)
            t += h
            out.append(p.get_real(PLANT_OUT))
    return np.array(out)


def run_controller(fmu, params, rows, step):
    out = []
    with Instance(fmu, "ctrl") as c:
        c.initialize(params)
        for k, u in enumerate(rows):
            c.set_real(CTRL_IN, u)
            out.append(c.get_real(CTRL_OUT))
            c.do_step(k * step, step)
    return np.array(out)


# --- model description, binary, archive --------------------------------------------------

@pytest.mark.parametrize("model", list(PAIRS))
def test_fmpy_validate_finds_no_problems(model):
    assert validate_fmu(str(PAIRS[model][1])) == []


def _variables(md):
    return [(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial,
             v.declaredType.name if v.declaredType else None, v.unit, v.start, v.min, v.max,
             v.description) for v in md.modelVariables]


def _structure(md):
    return [[(u.variable.name, sorted(d.name for d in (u.dependencies or [])))
             for u in unknowns] for unknowns in (md.outputs, md.initialUnknowns)]


@pytest.mark.parametrize("model", list(PAIRS))
def test_the_variables_are_the_python_fmus(model):
    py, sa = (read_model_description(str(p)) for p in PAIRS[model])
    # the Python FMU's variables, then those of the standalone's Model Exchange side alone
    # (tests/test_model_exchange.py), whose value references follow
    me = next(spec for spec in SPECS if spec.model == model).model_exchange
    me_names = [n for v in (me.variables if me else ()) for n in v.element_names()]
    me_states = {f"{x}[{i}]" for x in (me.states if me else ()) for i in (1, 2, 3)}
    n = len(_variables(py))
    assert _variables(sa)[:n] == _variables(py)
    assert [v[0] for v in _variables(sa)[n:]] == me_names
    assert len(_variables(sa)) > 20
    outputs, initial = _structure(sa)
    # in Model Exchange an output also lists the states it depends on (knowns there)
    outputs = [(name, [d for d in deps if d not in me_states]) for name, deps in outputs]
    assert [outputs, [u for u in initial if u[0] not in me_names]] == _structure(py)
    me_types = {v.declared_type for v in me.variables} if me else set()
    py_types = {t.name for t in py.typeDefinitions}
    assert [(t.name, t.quantity, t.unit) for t in sa.typeDefinitions
            if t.name in py_types or t.name not in me_types] == \
        [(t.name, t.quantity, t.unit) for t in py.typeDefinitions]
    me_units = {t.unit for t in sa.typeDefinitions if t.name not in py_types}
    assert [u.name for u in sa.unitDefinitions if u.name not in me_units] == \
        [u.name for u in py.unitDefinitions]
    assert sa.coSimulation.modelIdentifier == py.coSimulation.modelIdentifier == model
    assert sa.modelName == py.modelName
    assert sa.guid != py.guid
    assert "standalone" in sa.generationTool and "standalone" not in py.generationTool
    assert (sa.defaultExperiment.startTime, sa.defaultExperiment.stopTime,
            sa.defaultExperiment.stepSize) == (py.defaultExperiment.startTime,
                                               py.defaultExperiment.stopTime,
                                               py.defaultExperiment.stepSize)


@pytest.mark.parametrize("model", list(PAIRS))
def test_source_files_list_every_c_file_and_no_python_is_shipped(model):
    fmu = PAIRS[model][1]
    md = read_model_description(str(fmu))
    files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles  # what FMPy compiles
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
        xml = z.read("modelDescription.xml").decode()
    shipped_c = sorted(n[len("sources/"):] for n in names
                       if n.startswith("sources/") and n.endswith(".c"))
    model_file = next(s.model_file for s in SPECS if s.model == model)
    assert sorted(files) == shipped_c and model_file in files
    assert "fmus/native/fmi2/fmi2_layer.c" in files
    import xml.etree.ElementTree as ET
    root = ET.fromstring(xml)
    for interface in ("CoSimulation", "ModelExchange"):  # the same list in each it declares
        element = root.find(interface)
        if element is not None:
            assert [f.get("name") for f in element.find("SourceFiles")] == files, interface
    assert root.find("CoSimulation") is not None
    assert f"sources/{model}_variables.h" in names
    assert not [n for n in names if n.endswith((".py", ".pyc"))]
    # one binary per platform (tests/test_platforms.py checks each of them)
    assert sorted(n for n in names if n.startswith("binaries/")) == sorted(
        p.library(model) for p in PLATFORMS)
    if model == "AfcaflController":
        shipped = sorted(n for n in names if n.startswith("resources/afcafl/controller/data/"))
        assert shipped == [f"resources/afcafl/controller/data/{f}"
                           for f in ("in_diagonal.fis", "in_full.fis")]


def test_make_rebuilds_the_fmus_when_any_native_file_they_use_changes():
    """Every C file and header of a build (the standalone models', the Python FMUs' layer
    and loader) is a prerequisite of the FMUs in the Makefile (its FMU_SOURCES wildcards)."""
    if not shutil.which("make"):
        pytest.skip("no make")
    from fmus import build
    root = Path(build.__file__).resolve().parent.parent
    database = subprocess.run(["make", "-pn", "fmus"], cwd=root, capture_output=True,
                              text=True).stdout
    line = next(l for l in database.splitlines() if l.startswith("FMU_SOURCES :="))
    listed = set(line.split()[2:])
    used = {f for spec in SPECS for f in spec.files()} | set(build.LAYER_SOURCES) | set(
        build.LOADER_SOURCES)
    assert len(used) > 40 and used <= listed, sorted(used - listed)


def _binary(fmu, tmp_path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp_path)
    return next((tmp_path / "binaries" / "linux64").glob("*.so"))


@pytest.mark.parametrize("model", list(PAIRS))
def test_the_binary_needs_only_libc_and_libm(model, tmp_path):
    readelf = shutil.which("readelf")
    if not readelf:
        pytest.skip("no readelf")
    so = _binary(PAIRS[model][1], tmp_path)
    dynamic = subprocess.run([readelf, "-d", str(so)], capture_output=True, text=True,
                             check=True).stdout
    needed = {line.split("[")[1].split("]")[0] for line in dynamic.splitlines()
              if "(NEEDED)" in line}
    assert needed and needed <= {"libc.so.6", "libm.so.6", "ld-linux-x86-64.so.2"}, needed
    symbols = subprocess.run([readelf, "--dyn-syms", "-W", str(so)], capture_output=True,
                             text=True, check=True).stdout
    exported = {line.split()[-1] for line in symbols.splitlines()
                if " GLOBAL " in line and " DEFAULT " in line and " UND " not in line}
    assert "fmi2DoStep" in exported and "fmi2SerializeFMUstate" in exported
    assert all(s.startswith("fmi2") for s in exported), sorted(exported)


# --- the plant bit for bit ---------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("tau_a, disturbed", [(0.0, False), (0.0, True), (6e-4, True)])
def test_plant_bit_for_bit_over_the_paper_path(tau_a, disturbed, path_inputs):
    rows = path_inputs[0] if (tau_a, disturbed) == (0.0, False) else \
        paper_path(tau_a=tau_a, disturbed=disturbed)[0]
    steps = [1e-3] * len(rows)
    params = {"tau_a": tau_a, "max_substep": 2.5e-4}  # 4 RK4 sub-steps a step
    py, sa = (run_plant(f, params, rows, steps) for f in (PY_PLANT, SA_PLANT))
    assert len(rows) == 3142 and np.isfinite(py).all()
    assert ulps(py, sa) == 0


def test_plant_bit_for_bit_at_random_states_parameters_and_steps():
    rng = np.random.default_rng(12)
    for case in range(24):
        params = {f"l[{i}]": rng.uniform(0.12, 0.35) for i in (1, 2, 3)}
        params.update({f"m[{i}]": rng.uniform(0.05, 0.6) for i in (1, 2, 3)})
        params.update({f"q0[{i}]": rng.uniform(-math.pi, math.pi) for i in (1, 2, 3)})
        params.update({f"qd0[{i}]": rng.normal(scale=2.0) for i in (1, 2, 3)})
        params.update({"m_payload": rng.uniform(0, 0.05), "Kt": rng.uniform(0.1, 0.5),
                       "max_substep": rng.uniform(2e-5, 2e-4),
                       "tau_a": 0.0 if case % 2 else rng.uniform(1e-4, 5e-3)})
        n = 15
        rows = np.c_[rng.normal(size=(n, 3)), rng.normal(scale=0.2, size=(n, 3)),
                     rng.normal(scale=5.0, size=(n, 2))]
        steps = rng.uniform(5e-5, 2e-3, size=n)
        py, sa = (run_plant(f, params, rows, steps) for f in (PY_PLANT, SA_PLANT))
        assert np.isfinite(py).all()
        assert ulps(py, sa) == 0, (case, params)


# --- the controller to 1e-12 -------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES)
def test_controller_over_the_paper_path_in_every_mode(mode, path_inputs):
    rows = path_inputs[1]
    for extra in SETTINGS:
        params = {"mode": mode, **extra}
        py, sa = (run_controller(f, params, rows, 1e-3) for f in (PY_CONTROLLER, SA_CONTROLLER))
        assert np.isfinite(py).all() and np.abs(py).max() > 0
        assert max_rel(py, sa) <= REL, (mode, extra)


@pytest.mark.parametrize("mode", MODES)
def test_controller_at_random_inputs_in_every_mode(mode):
    rng = np.random.default_rng(mode)
    q0 = start_configuration()
    n = 120
    rows = np.c_[q0 + rng.normal(scale=0.6, size=(n, 3)), rng.normal(size=(n, 3)),
                 rng.normal(scale=10, size=(n, 3)), rng.normal(scale=0.1, size=(n, 3)),
                 [tuple(Circle().at(t)) for t in rng.uniform(0, 3, size=n)]]
    for extra in SETTINGS:
        params = {"mode": mode, "Kp": rng.uniform(100, 1000), "Kd": rng.uniform(50, 700),
                  "IN_scale": rng.uniform(0.5, 1.5), **extra}
        py, sa = (run_controller(f, params, rows, 2e-3) for f in (PY_CONTROLLER, SA_CONTROLLER))
        assert np.isfinite(py).all()
        assert max_rel(py, sa) <= REL, (mode, extra)


def test_estimator_files_relative_to_the_resources_and_absolute():
    rows = paper_path(stop=0.05)[1]
    for mode, name, value in ((2, "fuzzy_diagonal", "afcafl/controller/data/in_diagonal.fis"),
                              (3, "fuzzy_full", "afcafl/controller/data/in_full.fis"),
                              (3, "fuzzy_full", str(SHIPPED_DATA / "in_full.fis"))):
        params = {"mode": mode, name: value}
        py, sa = (run_controller(f, params, rows, 1e-3) for f in (PY_CONTROLLER, SA_CONTROLLER))
        assert max_rel(py, sa) <= REL, params
        built_in = run_controller(SA_CONTROLLER, {"mode": mode}, rows, 1e-3)
        assert max_rel(built_in, sa) < 1e-6  # the shipped file is the built-in system


# --- messages: the Python FMU's, word for word ------------------------------------------

def _init_errors(fmu, params):
    """The refusal of setting params and initializing: at the set (the FMI layer: out of the
    declared range) or at initialization (the model's checks)."""
    with Instance(fmu, "x") as inst:
        inst.setup()
        with pytest.raises(FmuError) as e:
            inst.set(params)
            inst.enter_initialization()
        status = e.value.status
        errors = [m.text for m in inst.errors()]
        # the instance is still usable: a doStep now is refused, not a crash
        with pytest.raises(FmuError):
            inst.do_step(0.0, 1e-3)
    return status, errors


@pytest.mark.parametrize("params", [
    {"m[1]": -1.0}, {"l[2]": 0.0}, {"Kt": math.nan}, {"m_payload": -0.5},
    {"tau_a": -1e-3}, {"q0[1]": math.inf}, {"qd0[3]": math.nan}, {"solver": 7},
    {"max_substep": 0.0}, {"rtol": -1.0}, {"atol": math.inf}, {"max_evaluations": 0},
])
def test_plant_parameter_errors_are_the_python_fmus(params):
    py, sa = (_init_errors(f, params) for f in (PY_PLANT, SA_PLANT))
    assert sa[0] == 3 and len(sa[1]) == 1 and sa == py


@pytest.mark.parametrize("solver", [2, 3])
def test_adaptive_solvers_need_the_python_fmu(solver):
    status, errors = _init_errors(SA_PLANT, {"solver": solver})
    name = ("dop853", "lsoda")[solver - 2]
    assert status == 3 and errors == [
        f"enter_initialization: solver = {solver} ({name}) needs the Python FMU of ThreeLinkArm "
        "(fmus/build/ThreeLinkArm.fmu, with scipy); this standalone C build integrates with "
        "rk4 only"]


@pytest.mark.parametrize("params", [
    {"mode": 0}, {"mode": 9}, {"Kp": 0.0}, {"Kd": -3.0}, {"Kt": 0.0}, {"IN_scale": 0.0},
    {"Td_filter": -1.0}, {"IN_sample_period": math.nan}, {"jacobian_damping": 0.0},
    {"phi0": math.inf}, {"l[3]": -0.2}, {"mode": 4, "m[2]": -1.0},
    {"mode": 4, "m_payload": -1.0},
    {"mode": 2, "fuzzy_diagonal": str(SHIPPED_DATA / "in_full.fis")},
    {"mode": 3, "fuzzy_full": str(SHIPPED_DATA / "in_diagonal.fis")},
    {"mode": 2, "fuzzy_diagonal": "/nonexistent/in.fis"},
])
def test_controller_parameter_errors_are_the_python_fmus(params):
    py, sa = (_init_errors(f, params) for f in (PY_CONTROLLER, SA_CONTROLLER))
    assert sa[0] == 3 and len(sa[1]) == 1 and sa == py


def _broken_files(tmp_path):
    fis = (SHIPPED_DATA / "in_diagonal.fis").read_text().splitlines()
    k = next(i for i, line in enumerate(fis) if line.startswith("Range="))
    fis[k] = "Range=[0 one]"
    bad_fis = tmp_path / "bad range.fis"
    bad_fis.write_text("\n".join(fis) + "\n")
    return [(bad_fis, k + 1)]


def test_a_bad_estimator_file_is_fmi2Error_naming_file_line_and_field(tmp_path):
    """The C reader's one line: "PATH: line N: FIELD: WHAT", the Python reader's."""
    for path, line in _broken_files(tmp_path):
        params = {"mode": 2, "fuzzy_diagonal": str(path)}
        py, sa = (_init_errors(f, params) for f in (PY_CONTROLLER, SA_CONTROLLER))
        assert sa[0] == py[0] == 3 and len(sa[1]) == len(py[1]) == 1
        (message,), (python,) = sa[1], py[1]
        assert message.startswith(f"enter_initialization: {path}: line ")
        assert "\n" not in message
        assert f"{path}: line {line}: Range must be numbers" in message, message
        assert message == python


def test_a_fuzzy_json_is_fmi2Error_saying_how_to_convert_it():
    """The C reader takes .fis alone: the shipped .fuzzy.json, which the Python FMU runs
    with, is refused in one line that names the file and the conversion."""
    path = SHIPPED_DATA / "in_diagonal.fuzzy.json"
    params = {"mode": 2, "fuzzy_diagonal": str(path)}
    status, (message,) = _init_errors(SA_CONTROLLER, params)
    assert status == 3 and "\n" not in message
    assert message.startswith(f"enter_initialization: {path}: not a .fis file: the C reader "
                              "takes fuzzy systems in the MATLAB .fis form only; convert it "
                              "with controller.fuzzy.save_system("), message
    rows = paper_path(stop=0.01)[1]
    assert np.isfinite(run_controller(PY_CONTROLLER, params, rows, 1e-3)).all()


def test_non_finite_inputs_are_refused_as_by_the_python_fmus():
    """Refused at the set by the one FMI layer (before: NaN outputs and a discarded step,
    compared here flavour against flavour): the same line, and the run goes on bit for bit."""
    def plant_case(fmu):
        with Instance(fmu, "p") as p:
            p.initialize({})
            p.do_step(0.0, 1e-3)
            before = p.get_real(PLANT_OUT)
            with pytest.raises(FmuError) as e:
                p.set_real(["I[2]", "F_tip[1]"], [math.nan, -math.inf])
            outputs = p.get_real(PLANT_OUT)
            p.do_step(1e-3, 1e-3)
            return before, outputs, e.value.status, [str(m) for m in p.messages], \
                p.get_real(PLANT_OUT)

    py, sa = plant_case(PY_PLANT), plant_case(SA_PLANT)
    assert ulps(sa[0], sa[1]) == 0 and ulps(py[4], sa[4]) == 0
    assert sa[2] == 3 and sa[3] == py[3] == ["[error] fmi2SetReal: I[2] = nan is not finite"]

    def ctrl_case(fmu, name):
        with Instance(fmu, "c") as c:
            c.initialize({"mode": 3})
            with pytest.raises(FmuError) as e:
                c.set_real([name], [math.inf])
            outputs = c.get_real(CTRL_OUT)
            c.do_step(0.0, 1e-3)
            return outputs, e.value.status, [str(m) for m in c.messages]

    for name in ("qdd[2]", "q[1]", "y_ref"):
        py, sa = ctrl_case(PY_CONTROLLER, name), ctrl_case(SA_CONTROLLER, name)
        assert ulps(py[0], sa[0]) == 0 and np.isfinite(sa[0]).all()
        assert sa[1] == 3 and sa[2] == py[2] == [
            f"[error] fmi2SetReal: {name} = inf is not finite"], name


def test_the_near_singular_jacobian_warning_is_the_python_fmus():
    def case(fmu):
        with Instance(fmu, "c") as c:
            c.initialize({"mode": 2})
            c.set_real(["q[1]", "q[2]", "q[3]"], [0.3, 0.0, 0.1234567891])
            singular = c.get_real(CTRL_OUT)
            c.do_step(0.0, 1e-3)
            c.set_real(["q[2]"], [1.2])
            regular = c.get_real(CTRL_OUT)
            return singular, regular, [(m.status, m.text) for m in c.messages]

    py, sa = case(PY_CONTROLLER), case(SA_CONTROLLER)
    assert max_rel(py[0], sa[0]) <= REL and max_rel(py[1], sa[1]) <= REL
    assert sa[2] == py[2] and any("near-singular" in t for _, t in sa[2])


# --- FMU states --------------------------------------------------------------------------

def _steps(inst, names_in, names_out, rows, t0, h):
    out = []
    for k, u in enumerate(rows):
        inst.set_real(names_in, u)
        out.append(inst.get_real(names_out))
        inst.do_step(t0 + k * h, h)
    out.append(inst.get_real(names_out))
    return np.array(out)


@pytest.mark.parametrize("model", list(PAIRS))
def test_fmu_state_round_trips_continue_bit_for_bit(model, path_inputs):
    fmu = PAIRS[model][1]
    plant = model == "ThreeLinkArm"
    names_in, names_out = (PLANT_IN, PLANT_OUT) if plant else (CTRL_IN, CTRL_OUT)
    params = {"tau_a": 1e-3} if plant else {"mode": 3, "Td_filter": 2e-3,
                                            "IN_sample_period": 5e-3}
    rows = path_inputs[0 if plant else 1]
    h = 1e-3
    with Instance(fmu, "a") as a:
        a.initialize(params)
        _steps(a, names_in, names_out, rows[:13], 0.0, h)
        state = a.get_state()
        data = a.serialize_state(state)
        first = _steps(a, names_in, names_out, rows[13:40], 13 * h, h)
        a.set_state(state)
        again = _steps(a, names_in, names_out, rows[13:40], 13 * h, h)
        a.free_state(state)
    with Instance(fmu, "b") as b:
        b.initialize(params)
        restored = b.deserialize_state(data)
        b.set_state(restored)
        resumed = _steps(b, names_in, names_out, rows[13:40], 13 * h, h)
    assert np.isfinite(first).all()
    assert ulps(first, again) == 0 and ulps(first, resumed) == 0
    # and what the Python FMU gives over the same 40 steps
    with Instance(PAIRS[model][0], "py") as p:
        p.initialize(params)
        _steps(p, names_in, names_out, rows[:13], 0.0, h)
        reference = _steps(p, names_in, names_out, rows[13:40], 13 * h, h)
    assert max_rel(reference, first) <= (0.0 if plant else REL)


def test_a_state_of_another_fmu_is_refused():
    with Instance(SA_PLANT, "p") as p, Instance(SA_CONTROLLER, "c") as c, \
            Instance(PY_CONTROLLER, "py") as py:
        for inst in (p, c, py):
            inst.initialize({})
        plant_state = p.get_state()
        plant_bytes = p.serialize_state(plant_state)
        python_bytes = py.serialize_state(py.get_state())
        with pytest.raises(FmuError) as e:
            c.set_state(plant_state)
        assert e.value.status >= 3
        for data in (plant_bytes, python_bytes, b"\0" * 64, plant_bytes[:-8]):
            with pytest.raises(FmuError) as e:
                c.deserialize_state(data)
            assert e.value.status >= 3 and c.errors()
        # still alive and well
        c.do_step(0.0, 1e-3)
        assert np.isfinite(c.get_real(CTRL_OUT)).all()


# --- rebuilt from sources/ by FMPy -------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("model", list(PAIRS))
def test_fmpy_rebuilds_a_binary_with_the_same_results(model, tmp_path):
    if not shutil.which("cmake"):
        pytest.skip("build_platform_binary needs cmake")
    from fmpy.build import build_platform_binary
    fmu = PAIRS[model][1]
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "cmake").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "cmake")
    rebuilt = unzipped / "binaries" / "linux64" / f"{model}.so"
    assert rebuilt.exists()
    runs = [_simulate(str(path), model, seed=3) for path in (fmu, unzipped)]
    assert len(runs[0]) > 50
    for name in runs[0].dtype.names:
        assert ulps(runs[0][name], runs[1][name]) == 0, name


# --- threads -----------------------------------------------------------------------------

def _simulate(fmu, model, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 0.1 + 1e-9, 1e-3)
    if model == "ThreeLinkArm":
        names, outputs = PLANT_IN, PLANT_OUT
        values = np.c_[np.sin(30 * t[:, None] + rng.uniform(0, 3, size=3)),
                       rng.normal(scale=0.05, size=(len(t), 3)), np.zeros((len(t), 2))]
        start = {"tau_a": 5e-4 * (seed % 2)}
    else:
        names, outputs = CTRL_IN, CTRL_OUT
        q0 = start_configuration()
        values = np.c_[q0 + 0.01 * np.sin(5 * t[:, None] + rng.uniform(0, 3, size=3)),
                       0.05 * np.cos(5 * t[:, None]) * np.ones((1, 3)),
                       rng.normal(scale=0.5, size=(len(t), 3)),
                       rng.normal(scale=0.01, size=(len(t), 3)),
                       [tuple(Circle().at(x)) for x in t]]
        start = {"mode": 1 + seed % 4, "Td_filter": 1e-3 * (seed % 2)}
    signals = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in names])
    signals["time"] = t
    for k, n in enumerate(names):
        signals[n] = values[:, k]
    return simulate_fmu(fmu, stop_time=0.1, step_size=1e-3, output_interval=1e-3,
                        input=signals, output=outputs, start_values=start)


@pytest.mark.slow
@pytest.mark.parametrize("model", list(PAIRS))
def test_eight_runs_in_four_threads_are_the_sequential_runs(model, tmp_path):
    # FMPy's instantiation changes the working directory to the binary's folder and back, not
    # thread-safe: threads can leave the process in another run's extraction folder, deleted
    # after that run (every later test of the worker then fails in os.getcwd). One extraction
    # that outlives the threads, and the working directory restored after them.
    cwd = os.getcwd()
    fmu = str(tmp_path / model)
    with zipfile.ZipFile(PAIRS[model][1]) as z:
        z.extractall(fmu)
    seeds = list(range(8))
    try:
        sequential = [_simulate(fmu, model, s) for s in seeds]
        with ThreadPoolExecutor(4) as pool:
            threaded = list(pool.map(lambda s: _simulate(fmu, model, s), seeds))
    finally:
        os.chdir(cwd)
    assert len({r[r.dtype.names[1]][-1] for r in sequential}) > 1  # the runs differ
    for a, b in zip(sequential, threaded):
        for name in a.dtype.names:
            assert ulps(a[name], b[name]) == 0, name


@pytest.mark.parametrize("model", list(PAIRS))
def test_reset_gives_a_new_instance(model, path_inputs):
    fmu = PAIRS[model][1]
    plant = model == "ThreeLinkArm"
    names_in, names_out = (PLANT_IN, PLANT_OUT) if plant else (CTRL_IN, CTRL_OUT)
    params = {"tau_a": 1e-3} if plant else {"mode": 3, "Td_filter": 2e-3}
    rows = path_inputs[0 if plant else 1][:20]
    with Instance(fmu, "a") as a:
        a.initialize(params)
        first = _steps(a, names_in, names_out, rows, 0.0, 1e-3)
        a.reset()
        a.initialize(params)
        again = _steps(a, names_in, names_out, rows, 0.0, 1e-3)
    assert np.isfinite(first).all() and ulps(first, again) == 0
