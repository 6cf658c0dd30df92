"""``afcafl check``: the conformance suite for the built FMUs.

- fmpy's validation, and our own completeness checks of the model description;
- the FMI call sequence: wrong-state calls, bad steps, fixed parameters after
  initialization, each an fmi2Error with a logged message (debug logging off);
- FMU state: save at 1 s, run to 2 s, restore, run to 2 s again, bit for bit; the same
  from a serialized state in a fresh instance; fmi2Reset; two instances side by side;
- the cross-check material compared with fmpy's cross-check comparison;
- a second, independent importer: a native C host (harness/native/fmu_host.c, compiled
  here; no LD_PRELOAD, no environment), run many times for a clean teardown, with an
  interpreter that lacks numpy for the failure path; and libcosim (FMI Library, via
  libcosimpy from PyPI) when it is installed;
- the FMU Compliance Checker (modelica-tools/FMUComplianceChecker) when one is at hand (its
  path in AFCAFL_FMUCHECK, or fmuCheck.linux64 on PATH; the project does not build it):
  Co-Simulation, and ``-k me`` on every FMU of the folder with Model Exchange (the standalone
  ThreeLinkArm and AfcaflArm).

The same suite runs on either flavour (the folder of a flavour's two FMUs); the checks of the
Python runtime (an interpreter without numpy, of another version, gone) only on the Python
FMUs.
"""
from __future__ import annotations

import math
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Callable, Dict, List

import numpy as np
from fmpy.validation import validate_fmu

from controller.law import Mode

from . import crosscheck, hosts
from .common import Check, build_host, extract, is_python_fmu, point_python_at, run_host
from ..engine.fmu import FmuError, Instance, load
from fmus.build import BUILD_DIR as FMU_DIR
from fmus.build import CONTROLLER_FMU, PLANT_FMU



# --- drive profiles --------------------------------------------------------------------------

def _plant_profile(t: float) -> Dict[str, float]:
    u = crosscheck.plant_inputs(t)
    return dict(zip(crosscheck.PLANT_INPUTS, (*u.current, *u.tau_d, *u.f_tip)))


def _controller_profile(t: float) -> Dict[str, float]:
    return dict(zip(crosscheck.CONTROLLER_INPUTS, crosscheck.controller_inputs(t)))


#: model -> (input profile, outputs to compare, parameters that give it internal state)
DRIVES: Dict[str, tuple] = {
    "ThreeLinkArm": (_plant_profile, crosscheck.PLANT_OUTPUTS, {}),
    "AfcaflController": (_controller_profile, crosscheck.CONTROLLER_OUTPUTS,
                         {"mode": Mode.AFCAFL_FULL.value, "Td_filter": 0.005,
                          "IN_sample_period": 0.01}),
}
H = 1e-3


class _Driver:
    """Steps one instance through its profile and records its outputs."""

    def __init__(self, inst: Instance, model: str, shift_s: float = 0.0):
        self.inst, self.shift = inst, shift_s
        self.profile, outputs, _ = DRIVES[model]
        names = list(self.profile(0.0))
        self.inputs = inst.port(names)
        self.outputs = inst.port(outputs)
        self.k = 0

    def run_to(self, t_end: float) -> np.ndarray:
        rows = []
        n = int(round(t_end / H))
        while self.k < n:
            t = self.k * H
            self.inputs.set(list(self.profile(t + self.shift).values()))
            self.inst.do_step(t, H)
            self.k += 1
            rows.append(self.outputs.get().copy())
        return np.array(rows)


def _new(path: Path, model: str, name: str) -> Instance:
    inst = Instance(path, name)
    inst.initialize(dict(DRIVES[model][2]))
    return inst


# --- checks ----------------------------------------------------------------------------------

def validation(path: Path) -> List[Check]:
    model = path.stem
    problems = validate_fmu(str(path))
    out = [Check(model, "fmpy validate", not problems, "; ".join(problems) or "no problems")]
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    issues = []
    cs = root.find("CoSimulation")
    for flag in ("canGetAndSetFMUstate", "canSerializeFMUstate",
                 "canHandleVariableCommunicationStepSize"):
        if cs.get(flag) != "true":
            issues.append(f"{flag} is not true")
    de = root.find("DefaultExperiment")
    if de is None or (float(de.get("startTime")), float(de.get("stopTime")),
                      float(de.get("stepSize"))) != (0.0, math.pi, 1e-4):
        issues.append("DefaultExperiment is not 0 to pi s, step 1e-4")
    units = {u.get("name") for u in root.iter("Unit")}
    types = {t.get("name"): t.find("Real") for t in root.iter("SimpleType")}
    variables = list(root.find("ModelVariables"))
    for sv in variables:
        name = sv.get("name")
        for attr in ("description", "causality", "variability"):
            if not sv.get(attr):
                issues.append(f"{name} has no {attr}")
        if sv.get("causality") in ("parameter", "output") and not sv.get("initial"):
            issues.append(f"{name} has no explicit initial")
        real = sv.find("Real")
        if real is not None:
            dt, unit = real.get("declaredType"), real.get("unit")
            if dt not in types or unit not in units or types[dt].get("unit") != unit:
                issues.append(f"{name}: declared type {dt!r} / unit {unit!r} not defined")
    outputs = [i + 1 for i, sv in enumerate(variables) if sv.get("causality") == "output"]
    listed = [int(u.get("index")) for u in root.find("ModelStructure/Outputs")]
    if listed != outputs:
        issues.append("ModelStructure/Outputs does not list every output in order")
    for u in root.find("ModelStructure/Outputs"):
        if u.get("dependencies") is None:
            issues.append(f"output {u.get('index')} has no dependencies attribute")
    initial = [int(u.get("index")) for u in root.find("ModelStructure/InitialUnknowns")]
    # Model Exchange adds the derivatives and the states computed at initialization
    derivatives = [i + 1 for i, sv in enumerate(variables)
                   if sv.find("Real") is not None and sv.find("Real").get("derivative")]
    states = [int(variables[i - 1].find("Real").get("derivative")) for i in derivatives]
    computed = [i for i in states if variables[i - 1].get("initial") != "exact"]
    if sorted(initial) != sorted(set(outputs + derivatives + computed)):
        issues.append("InitialUnknowns do not list the outputs" +
                      (", the derivatives and the states computed" if derivatives else ""))
    if root.find("ModelExchange") is not None:
        listed = [int(u.get("index")) for u in root.find("ModelStructure/Derivatives")]
        if listed != derivatives:
            issues.append("ModelStructure/Derivatives does not list every derivative in order")
    out.append(Check(model, "model description complete", not issues,
                     "; ".join(issues) or f"{len(variables)} variables with units, "
                     "descriptions, causality/variability/initial, dependencies"))
    return out


def call_sequence(path: Path) -> List[Check]:
    model = path.stem
    first_param = next(n for n, v in load(path).variables.items()
                       if v.causality == "parameter" and v.type == "Real")
    results = []

    def expect_error(label, thunk, inst):
        mark = len(inst.messages)
        try:
            thunk()
            results.append((label, False, "returned OK"))
        except FmuError as e:
            logged = [m.text for m in inst.messages[mark:] if m.status >= 3]
            results.append((label, e.status == 3 and bool(logged),
                            f"status {e.status}, logged: {logged[0][:90] if logged else 'nothing'}"))

    with Instance(path, "sequence") as inst:  # debug logging off
        expect_error("doStep before initialization", lambda: inst.do_step(0.0, H), inst)
        expect_error("exit initialization before entering",
                     inst.exit_initialization, inst)
        inst.initialize()
        expect_error(f"set fixed parameter {first_param} after initialization",
                     lambda: inst.set({first_param: 1.0}), inst)
        expect_error("negative step", lambda: inst.do_step(0.0, -H), inst)
        expect_error("zero step", lambda: inst.do_step(0.0, 0.0), inst)
        expect_error("wrong communication point", lambda: inst.do_step(5.0, H), inst)
        expect_error("enter initialization twice", inst.enter_initialization, inst)
        inst.do_step(0.0, H)  # still usable after refused calls
        results.append(("usable after refused calls", True, ""))
    return [Check(model, f"call sequence: {label}", ok, detail) for label, ok, detail in results]


def state(path: Path) -> List[Check]:
    model = path.stem
    out = []
    with _new(path, model, "a") as a:
        d = _Driver(a, model)
        d.run_to(1.0)
        saved = a.get_state()
        first = d.run_to(2.0)
        a.set_state(saved)
        d.k = int(round(1.0 / H))
        again = d.run_to(2.0)
        out.append(Check(model, "get/set FMU state: replay 1 s -> 2 s bit for bit",
                         np.array_equal(first, again), f"{first.size} values"))
        data = a.serialize_state(saved)
        a.free_state(saved)
    with Instance(path, "b") as b:  # fresh, just instantiated
        restored = b.deserialize_state(data)
        b.set_state(restored)
        d = _Driver(b, model)
        d.k = int(round(1.0 / H))
        fresh = d.run_to(2.0)
        out.append(Check(model, "serialized state restored in a fresh instance, bit for bit",
                         np.array_equal(first, fresh), f"{len(data)} bytes"))
    with _new(path, model, "c") as c, _new(path, model, "ref") as ref:
        _Driver(c, model).run_to(0.3)
        c.reset()
        c.initialize(dict(DRIVES[model][2]))
        after_reset = _Driver(c, model).run_to(0.5)
        baseline = _Driver(ref, model).run_to(0.5)
        out.append(Check(model, "fmi2Reset returns to the just-instantiated state",
                         np.array_equal(after_reset, baseline)))
    with _new(path, model, "alone") as alone:
        solo = _Driver(alone, model).run_to(0.5)
    with _new(path, model, "x") as x, _new(path, model, "y") as y:
        dx, dy = _Driver(x, model), _Driver(y, model, shift_s=0.37)
        rows = []
        for k in range(1, 501):
            rows.append(dx.run_to(k * H)[-1])
            dy.run_to(k * H)
        out.append(Check(model, "two instances in one process do not interfere",
                         np.array_equal(np.array(rows), solo)))
    return out


def cross_check(fmu_dir: Path) -> List[Check]:
    out = []
    for folder in crosscheck.write_material(fmu_dir):
        r = crosscheck.compare(folder)
        out.append(Check(r["model"], "cross-check reference (fmpy simulate_fmu, validate_result)",
                         r["outliers"] == 0, f"{r['samples']} samples, outliers {r['outliers']:g}, "
                         f"max deviation {r['max_abs_deviation']:.2e}"))
    return out


def nativerun_host(path: Path, work: Path, runs: int = 10) -> List[Check]:
    model = path.stem
    loaded = load(path)
    guid = loaded.model_description.guid
    vr = loaded.variable(crosscheck.MODELS[model][1][0]).valueReference
    exe = build_host(work)
    folder = extract(path, work)
    out = []
    codes = []
    for _ in range(runs):
        p, v = run_host(exe, folder, model, guid, vr, "run")
        codes.append((p.returncode, v.get("end") is not None, p.stderr.strip()))
    clean = all(rc == 0 and end and not err for rc, end, err in codes)
    out.append(Check(model, f"native C host: load without LD_PRELOAD, run, exit, {runs} times",
                     clean, "all clean" if clean else f"exit codes {[c[0] for c in codes]}; "
                     f"stderr {[c[2][:80] for c in codes if c[2]][:2]}"))
    p, v = run_host(exe, folder, model, guid, vr, "errors")
    wrong = {k: v.get(k) for k in ("doStep_before_init", "exit_before_enter", "negative_step",
                                   "zero_step", "wrong_time", "enter_again")}
    logged = sum(1 for line in p.stdout.splitlines() if line.startswith("log ") and " 3 " in line)
    ok = p.returncode == 0 and all(s == "3" for s in wrong.values()) and logged >= len(wrong)
    out.append(Check(model, "native C host: wrong calls get fmi2Error and a logged message",
                     ok, f"statuses {wrong}, {logged} error messages"))
    p, v = run_host(exe, folder, model, guid, vr, "state")
    ok = p.returncode == 0 and v.get("replay_identical") == "1" and v.get("reset") == "0" \
        and v.get("set_input") == "0"
    out.append(Check(model, "native C host: serialize/deserialize state, reset", ok,
                     f"replay identical {v.get('replay_identical')}, reset {v.get('reset')}"))
    out.append(hosts.native_threads(path, exe, folder, vr))
    if is_python_fmu(path):
        out.append(hosts.recorded_python_gone(path, exe, folder))
    if model == "AfcaflController":
        out.append(hosts.native_fis(path, exe, folder))
    return out


def missing_module(path: Path, work: Path) -> Check:
    """The FMU pointed at an interpreter without numpy fails instantiation, saying so."""
    model = path.stem
    bare = work / "bare-python"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(bare)], check=True,
                   capture_output=True)
    python = bare / "bin" / "python"
    folder = extract(path, work / "bare")
    point_python_at(folder, python)
    loaded = load(path)
    p, v = run_host(build_host(work), folder, model, loaded.model_description.guid, 0, "run")
    text = "\n".join(l for l in p.stdout.splitlines() if l.startswith("log "))
    ok = v.get("instantiate") == "null" and "numpy" in text and str(python) in text \
        and p.returncode == 4 and not p.stderr.strip()
    return Check(model, "an interpreter without numpy: instantiation fails naming the module",
                 ok, text.split("|")[0][:160] if text else f"exit {p.returncode}")


def libcosim(fmu_dir: Path) -> Check:
    """The pair coupled by libcosim (FMI Library) for 20 ms at 0.1 ms steps in mode afc_model:
    the tip stays at the circle's start."""
    import math
    from ..engine import libcosim as cosim
    name = "libcosim (FMI Library) imports and couples the FMUs (mode afc_model)"
    if not cosim.available():
        return Check("both", name, True, "libcosimpy is not installed", skipped=True)
    try:
        r = cosim.pair(str(Path(fmu_dir) / PLANT_FMU), str(Path(fmu_dir) / CONTROLLER_FMU),
                       1e-4, 200, {"mode": 4})
    except cosim.LibcosimError as e:
        return Check("both", name, False, str(e)[-300:])
    x, y = r["final"] if r["ok"] else (math.nan, math.nan)
    good = r["ok"] and math.isfinite(x) and abs(x - 0.6) < 0.01
    return Check("both", name, good, f"tip after 20 ms at 0.1 ms steps: ({x:.6f}, {y:.6f}) m")


def run_checks(fmu_dir: Path = FMU_DIR, native_runs: int = 10,
               report: Callable[[Check], None] = lambda c: None,
               memory_runs: int = hosts.MEMORY_RUNS) -> List[Check]:
    fmu_dir = Path(fmu_dir)
    paths = [fmu_dir / PLANT_FMU, fmu_dir / CONTROLLER_FMU]
    for p in paths:
        if not p.exists():
            raise FileNotFoundError(f"{p} is missing: run `make fmus`")
    checks: List[Check] = []

    def add(items):
        for c in (items if isinstance(items, list) else [items]):
            checks.append(c)
            report(c)

    with tempfile.TemporaryDirectory(prefix="afcafl_check_") as tmp:
        work = Path(tmp)
        for p in paths:
            add(validation(p))
            add(call_sequence(p))
            add(state(p))
        add(cross_check(fmu_dir))
        for p in paths:
            add(nativerun_host(p, work / p.stem, native_runs))
        python = is_python_fmu(paths[0])
        if python:
            add(missing_module(paths[0], work / "missing"))
        add(libcosim(fmu_dir))
        add(hosts.threaded_first_instantiation(*paths))
        add(hosts.repeated_extraction(*paths, memory_runs))
        add(hosts.fresh_venv(*paths))
        for p in paths:
            if python:
                add(hosts.foreign_python(p, work / p.stem))
            add(hosts.compliance_checker(p, work / p.stem))
        for p in sorted(fmu_dir.glob("*.fmu")):
            if has_model_exchange(p):
                add(hosts.compliance_checker(p, work / f"{p.stem}-me", interface="me"))
    return checks


def has_model_exchange(path: Path) -> bool:
    """The FMU's model description declares <ModelExchange>."""
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return root.find("ModelExchange") is not None
