"""The FMI 3.0 FMUs (fmus/build/fmi3/, fmus/fmi3_build.py) against the FMI 2.0 standalone FMUs.

The references are independent of the FMI 3.0 code: the FMI 2.0 standalone FMUs of the same
models, FMPy's validation and its FMI 3.0 host, the FMI 3.0 standard's XSD files
(tests/data/fmi3/, with their licence), the Var records, the binary's dynamic symbols.
What is held:
- every modelDescription.xml valid against the schema, ``fmpy validate`` clean, and the
  variables the Var records' (arrays with their <Dimension>, Float64 / Int32 / Enumeration
  with its EnumerationType, units, ranges, start values, ModelStructure by value reference);
- sources/buildDescription.xml valid against the schema, naming every .c file shipped;
- the binary exports the fmi3* functions alone (the FMI 2.0 layer underneath is hidden);
- through FMPy, every output of every FMI 3.0 FMU is the FMI 2.0 FMU's bit for bit at every
  step, in every value of every choice parameter (the controller's modes, the disturbance's
  kinds, the trajectory's shapes, the solvers), with inputs that move.
"""
from __future__ import annotations

import math
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu
from lxml import etree

from fmus import fmi3_description as d3
from fmus.disturbance_fmu import KIND
from fmus.fmi3_build import FMI3_DIR
from fmus.standalone import SPECS, STANDALONE_DIR

SCHEMA = Path(__file__).resolve().parent / "data" / "fmi3"
MODELS = [s.model for s in SPECS]
CLASSES = {s.model: s.python_class() for s in SPECS}
STEPS, STEP = 300, 1e-3


def fmi3_fmu(model: str) -> Path:
    return FMI3_DIR / f"{model}.fmu"


@pytest.fixture(scope="module", autouse=True)
def built():
    for model in MODELS:
        for path in (fmi3_fmu(model), STANDALONE_DIR / f"{model}.fmu"):
            if not path.exists():
                pytest.fail(f"{path} is missing: run `make fmus` (make test does it first)")


def _schema(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(SCHEMA / name)))


@pytest.fixture(scope="module")
def schemas():
    return {"md": _schema("fmi3ModelDescription.xsd"),
            "build": _schema("fmi3BuildDescription.xsd")}


def _read(fmu: Path, name: str) -> bytes:
    with zipfile.ZipFile(fmu) as z:
        return z.read(name)


# --- the descriptions ----------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_the_model_description_is_valid_against_the_fmi3_schema(model, schemas):
    doc = etree.fromstring(_read(fmi3_fmu(model), "modelDescription.xml"))
    assert schemas["md"].validate(doc), schemas["md"].error_log


def test_the_schema_refuses_a_broken_description(schemas):
    """The schema check can fail: an FMI 2.0 element in an FMI 3.0 description."""
    doc = etree.fromstring(_read(fmi3_fmu("ThreeLinkArm"), "modelDescription.xml"))
    etree.SubElement(doc.find("ModelVariables"), "ScalarVariable", name="z", valueReference="99")
    assert not schemas["md"].validate(doc)


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_finds_no_problems(model):
    assert validate_fmu(str(fmi3_fmu(model))) == []


@pytest.mark.parametrize("model", MODELS)
def test_the_variables_are_the_var_records(model):
    cls = CLASSES[model]
    md = read_model_description(str(fmi3_fmu(model)))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == model
    assert md.guid == cls.guid_text(d3.FLAVOUR) != cls.guid_text(d3.FMI2_FLAVOUR)
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["time"].causality == "independent" and by_name["time"].valueReference == 0
    assert list(by_name) == ["time"] + [v.name for v in cls.VARIABLES]
    for vr, v in enumerate(cls.VARIABLES, start=1):
        mv = by_name[v.name]
        assert mv.valueReference == vr
        assert mv.causality == v.causality and mv.variability == v.resolved_variability
        dims = [int(d.start) for d in mv.dimensions]
        assert dims == ([v.size] if v.size > 1 else [])
        if v.choices is not None:
            assert mv.type == "Enumeration" and mv.declaredType.name == v.choices.name
            assert [(i.name, int(i.value)) for i in mv.declaredType.items] == \
                [(n, k) for k, (n, _) in enumerate(v.choices.items, start=1)]
        else:
            assert mv.type == {"Real": "Float64", "Integer": "Int32", "String": "String"}[v.type]
        if v.type == "Real" and v.declared_type:
            assert mv.unit == d3.REAL_TYPES[v.declared_type][1]
        if v.choices is None and v.type != "String":
            lo, hi = v.bounds()
            assert (None if mv.min is None else float(mv.min)) == lo
            assert (None if mv.max is None else float(mv.max)) == hi
        if mv.start is not None and v.type == "Real":
            assert [float(x) for x in str(mv.start).split()] == \
                [float(x) for x in v.resolved_starts()]
    outputs = [u.variable.name for u in md.outputs]
    assert outputs == [v.name for v in cls.VARIABLES if v.causality == "output"]
    me = getattr(cls, "MODEL_EXCHANGE", None)  # its states are knowns of the outputs too
    for u in md.outputs:
        want = sorted(set(next(v for v in cls.VARIABLES
                               if v.name == u.variable.name).depends_on)
                      | set(me.states_of_output(u.variable.name) if me else ()))
        assert sorted(d.name for d in u.dependencies) == want


@pytest.mark.parametrize("model", MODELS)
def test_the_build_description_names_every_c_file_shipped(model, schemas):
    fmu = fmi3_fmu(model)
    doc = etree.fromstring(_read(fmu, "sources/buildDescription.xml"))
    assert schemas["build"].validate(doc), schemas["build"].error_log
    named = {f.get("name") for f in doc.iter("SourceFile")}
    with zipfile.ZipFile(fmu) as z:
        shipped = {n[len("sources/"):] for n in z.namelist()
                   if n.startswith("sources/") and n.endswith(".c")}
        assert "sources/fmus/native/fmi3/include/LICENSE.txt" in z.namelist()
    assert named == shipped


@pytest.mark.parametrize("model", MODELS)
def test_the_binary_exports_the_fmi3_functions_alone(model, tmp_path):
    with zipfile.ZipFile(fmi3_fmu(model)) as z:
        z.extract(f"binaries/x86_64-linux/{model}.so", tmp_path)
    out = subprocess.run(["nm", "-D", "--defined-only",
                          str(tmp_path / "binaries/x86_64-linux" / f"{model}.so")],
                         capture_output=True, text=True, check=True).stdout
    names = {line.split()[-1] for line in out.splitlines() if line.strip()}
    assert "fmi3DoStep" in names and "fmi3InstantiateCoSimulation" in names
    assert {n for n in names if not n.startswith("fmi3")} <= {"_init", "_fini"}, names


def test_make_rebuilds_the_fmi3_fmus_when_a_front_end_file_or_header_changes():
    if not shutil.which("make"):
        pytest.skip("no make")
    from fmus import fmi3_build
    database = subprocess.run(["make", "-pn", "fmus"], cwd=fmi3_build.ROOT, capture_output=True,
                              text=True).stdout
    line = next(l for l in database.splitlines() if l.startswith("FMU_SOURCES :="))
    used = set(fmi3_build.FRONT_END_FILES) | {f for f in fmi3_build.header_files()
                                              if f.endswith(".h")}
    assert len(used) == 8 and used <= set(line.split()[2:]), sorted(used)
    fmus = next(l for l in database.splitlines() if l.startswith("FMUS :="))
    assert {f"fmus/build/fmi3/{m}.fmu" for m in MODELS} <= set(fmus.split()[2:])


# --- the same numbers as FMI 2.0 ----------------------------------------------------------

def _cases():
    """(model, choice parameter, value): every value of every choice, one at a time."""
    out = []
    for model, cls in CLASSES.items():
        for v in cls.VARIABLES:
            if v.choices is not None and v.causality == "parameter":
                out += [(model, v.name, k) for k in range(1, len(v.choices.items) + 1)]
    return out


CASES = _cases()


def _inputs(cls, t: float) -> dict:
    """Every Real input: its start values moved by a few per cent along sines of t."""
    out = {}
    for j, v in enumerate(x for x in cls.VARIABLES if x.causality == "input"):
        out[v.name] = [float(s) + 0.05 * (1 + abs(float(s))) * math.sin(7 * (j + 1) * t + k)
                       for k, s in enumerate(v.resolved_starts())]
    return out


class Fmi2Run:
    def __init__(self, model, tmp):
        self.md = read_model_description(str(STANDALONE_DIR / f"{model}.fmu"))
        self.vr = {}
        for mv in self.md.modelVariables:
            self.vr.setdefault(mv.name.split("[")[0], []).append(mv.valueReference)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(
            str(STANDALONE_DIR / f"{model}.fmu"), str(tmp / "fmi2")), modelIdentifier=model,
            instanceName="fmi2")
        self.fmu.instantiate()

    def set_choice(self, name, value):
        self.fmu.setInteger(self.vr[name], [value])

    def start(self):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, values):
        for name, xs in values.items():
            self.fmu.setReal(self.vr[name], xs)

    def get(self, name, integer):
        return (self.fmu.getInteger if integer else self.fmu.getReal)(self.vr[name])

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def free(self):
        self.fmu.freeInstance()


class Fmi3Run:
    def __init__(self, model, tmp):
        self.md = read_model_description(str(fmi3_fmu(model)))
        self.var = {mv.name: mv for mv in self.md.modelVariables}
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=extract(
            str(fmi3_fmu(model)), str(tmp / "fmi3")), modelIdentifier=model,
            instanceName="fmi3")
        self.fmu.instantiate()

    def _n(self, name):
        mv = self.var[name]
        return int(mv.dimensions[0].start) if mv.dimensions else 1

    def set_choice(self, name, value):
        self.fmu.setInt64([self.var[name].valueReference], [value])

    def start(self):
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()

    def set(self, values):
        for name, xs in values.items():
            self.fmu.setFloat64([self.var[name].valueReference], xs)

    def get(self, name, integer):
        get = self.fmu.getInt32 if integer else self.fmu.getFloat64
        return get([self.var[name].valueReference], self._n(name))

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def free(self):
        self.fmu.freeInstance()


#: what a run sets besides the choice: the disturbance's torque and pulses start within the
#: run; the closed loop steps at its default step (at
#: 1 ms its rk4 sub-steps diverge under the moving disturbance inputs)
SETUP = {"Disturbance": {"torque_start": 0.02, "pulse_first": 0.02}}
STEP_OF = {"AfcaflArm": 1e-4}


def _run(flavour, model, choice, value, tmp):
    """The outputs after every step (one float64 row a step), and how the run failed (None:
    it did not): a refused set-up or step must fail alike in both versions."""
    cls = CLASSES[model]
    h = STEP_OF.get(model, STEP)
    outputs = [(v.name, v.type == "Integer") for v in cls.VARIABLES if v.causality == "output"]
    run = flavour(model, tmp)
    rows, failure = [], None
    try:
        run.set_choice(choice, value)
        run.set({name: [x] for name, x in SETUP.get(model, {}).items()})
        run.set(_inputs(cls, 0.0))
        run.start()
        for k in range(STEPS):
            t = k * h
            run.set(_inputs(cls, t))
            run.step(t, h)
            rows.append(np.array([x for name, integer in outputs
                                  for x in run.get(name, integer)], dtype=np.float64))
    except FMICallException as e:
        failure = f"{e} after {len(rows)} steps"
    finally:
        run.free()
    return np.array(rows), failure


@pytest.mark.parametrize("model,choice,value", CASES,
                         ids=[f"{m}-{c}={v}" for m, c, v in CASES])
def test_every_output_is_the_fmi2_fmus_bit_for_bit(model, choice, value, tmp_path):
    (fmi2, failed2), (fmi3, failed3) = (_run(flavour, model, choice, value, tmp_path)
                                        for flavour in (Fmi2Run, Fmi3Run))
    if failed2:  # only a choice the C model refuses at initialization (an adaptive solver)
        assert choice == "solver" and value != 1 and len(fmi2) == 0, failed2
        assert failed3 and len(fmi3) == 0, failed3
        return
    assert failed3 is None, failed3
    assert fmi2.shape == fmi3.shape and fmi2.shape[0] == STEPS
    assert fmi3.tobytes() == fmi2.tobytes()
    # the outputs move (a run that does nothing would compare equal too), but no disturbance
    if (model, choice) == ("Disturbance", "kind") and value == KIND.value("none"):
        assert not fmi2.any()
    else:
        assert np.ptp(fmi2, axis=0).max() > 0
