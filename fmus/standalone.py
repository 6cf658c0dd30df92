"""The standalone C FMUs: the same two models as the Python FMUs, no Python at run time.

``fmus/build/standalone/ThreeLinkArm.fmu`` and ``AfcaflController.fmu`` (and the closed loop
of both in one FMU, ``AfcaflArm.fmu``: fmus/loop_fmu.py) are FMI 2.0 Co-Simulation FMUs
whose binary is the project's one FMI layer (native/fmi2/) plus a C model file
(native/models/<Model>.c, with their shared parts native/models/parts/) over the plain-C
kernels (plant/dynamics_core.h; controller/native/), linked with libc and libm alone.

One set of definitions: the variables (names, value references, causality, variability,
units, start values, min / max, ModelStructure) are the Python models' ``Var`` records.
At build time this module writes from them
  - ``<Model>_variables.h``, the C tables the model file is written against (``header``):
    value-reference constants, scalar names, access masks (with the must-be-finite bit),
    start values, the declared min / max that the layer enforces at every set, and the
    meaning of the Integer choices;
  - the modelDescription.xml, by ``model_description.model_description`` with this build's own GUID
    (``guid_text("standalone")``), its generationTool and ``<SourceFiles>`` inside
    ``<CoSimulation>`` (FMPy's ``build_platform_binary`` reads that list for FMI 2.0).
The FMU carries binaries for linux64, win64 and darwin64 (x86_64; fmus/platforms.py: the
machine's compiler for Linux, Zig's for the other two) and its C sources under ``sources/``
at their repository paths (the generated header at its top), so that any tool can compile
them with ``sources/`` as the include path; the FMI headers come from the importer. The
controller ships the fuzzy system files at ``resources/afcafl/controller/data/`` (the Python
FMU's place: a relative ``fuzzy_diagonal`` / ``fuzzy_full`` path means the same file in both
flavours).

Usage: ``python -m fmus.standalone [--out DIR]`` (``python -m fmus.build`` calls ``build``).
"""
from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import zipfile
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from fmus.platforms import PLATFORMS, Platform, PlatformError, compile_library
from fmus.variables import Var

ROOT = Path(__file__).resolve().parent.parent
HERE = ROOT / "fmus"
NATIVE = HERE / "native"
BUILD_DIR = HERE / "build"
STANDALONE_SUBDIR = "standalone"            # under a build's folder (fmus/build)
STANDALONE_DIR = BUILD_DIR / STANDALONE_SUBDIR
FLAVOUR = "standalone"
GENERATION_TOOL = ("afcafl standalone C build (fmus/standalone.py: model description from "
                   "the Python Var definitions, layer fmus/native/fmi2/, C model files)")
#: the FMI layer (the standalone FMUs' and, with the Python runtime, the Python FMUs')
LAYER = tuple(f"fmus/native/fmi2/{n}" for n in (
    "fmi2_layer.c", "fmi2_layer.h", "file_uri.c", "file_uri.h", "host_text.c", "host_text.h"))
MODELS = "fmus/native/models"               # <Model>.c each, and their shared parts/
PARTS = f"{MODELS}/parts"
#: what every standalone model is built with besides its own files
MODEL_BASE = LAYER + (f"{PARTS}/model_info.c", f"{PARTS}/model_info.h")
FUZZY_DATA = ROOT / "controller" / "data"
RESOURCE_DATA = "afcafl/controller/data"   # under resources/


@dataclass(frozen=True)
class ModelExchange:
    """A standalone model's Model Exchange side, in the same FMU as its Co-Simulation one:
    its continuous states (vector variables, in the order of the C model's state arrays),
    their derivatives (``der(x)`` of the same size, each ``der(x[i])`` declaring
    ``derivative=`` the index of ``x[i]``) and the variables only this build declares (the
    states that are no output, the derivatives, their parameters), appended after the
    Python model's own so that no value reference moves."""

    states: Tuple[str, ...]
    variables: Tuple[Var, ...]
    #: the states each output depends on (besides its inputs, which its Var declares): in
    #: Model Exchange the states are knowns of ModelStructure/Outputs as the inputs are
    output_states: Tuple[Tuple[str, Tuple[str, ...]], ...] = ()

    def states_of_output(self, output: str) -> Tuple[str, ...]:
        return dict(self.output_states).get(output, ())

    def derivative_of(self, state: str) -> str:
        return f"der({state})"


@dataclass(frozen=True)
class StandaloneSpec:
    model: str                  # modelIdentifier, the Python class's name
    module: str                 # the Python module that defines its variables
    kernels: Tuple[str, ...]    # the C files and headers it needs (repository paths)
    data: Tuple[str, ...] = ()  # files of controller/data shipped under resources/
    model_exchange: Optional[ModelExchange] = None  # None: Co-Simulation only

    @property
    def model_file(self) -> str:
        """The C model file (repository path)."""
        return f"{MODELS}/{self.model}.c"

    def python_class(self):
        """The Python model class, with a Model Exchange side's variables appended (a
        subclass of the same name: the FMU's variables and GUID are this build's)."""
        import importlib
        cls = getattr(importlib.import_module(self.module), self.model)
        me = self.model_exchange
        if me is None:
            return cls
        return type(cls.__name__, (cls,), {"VARIABLES": cls.VARIABLES + me.variables,
                                           "MODEL_EXCHANGE": me, "__module__": cls.__module__})

    def files(self) -> List[str]:
        """Every file of sources/ but the generated header, as paths under sources/ (each at
        its repository path: sources/ is the root every #include is written from)."""
        return list(MODEL_BASE + (self.model_file,) + self.kernels)


CONTROLLER_C = tuple(f"controller/native/{n}" for n in (
    "law.c", "law.h", "fuzzy_system.c", "fuzzy_system.h", "fuzzy_eval.c", "fuzzy_eval.h",
    "builtin_systems.c", "builtin_systems.h", "fuzzy_context.c", "fuzzy_context.h",
    "fuzzy_file.c", "fuzzy_fis.c", "fuzzy_fis.h", "fuzzy_json.c", "fuzzy_json.h",
    "fuzzy_model.c", "fuzzy_model.h", "fuzzy_repr.c", "fuzzy_repr.h", "fuzzy_tables.c",
    "fuzzy_tables.h", "fuzzy_validate.c", "fuzzy_validate.h"))
#: the models' shared parts: the plant's parameters and RK4 advance, the controller's
#: parameters, estimator and warnings, the two sources' hooks
PLANT_PART = (f"{PARTS}/plant.c", f"{PARTS}/plant.h", "plant/dynamics_core.h")
CONTROLLER_PART = ((f"{PARTS}/controller.c", f"{PARTS}/controller.h", "plant/dynamics_core.h")
                   + CONTROLLER_C)
SOURCE_PART = (f"{PARTS}/source_model.c", f"{PARTS}/source_model.h")
TRAJECTORY_C = ("controller/native/trajectory.c", "controller/native/trajectory.h")
#: the shipped systems under resources/ (the C reader takes .fis alone)
FUZZY_FILES = ("in_diagonal.fis", "in_full.fis")
#: the arm's continuous states in Model Exchange: q, qd and the lagged motor current i_a
#: (the actuator lag's state; constant 0 without a lag), with their derivatives
ARM_STATES = ("q", "qd", "i_a")
_ARM_INPUTS = ("tau_d", "F_tip")
_ARM_PARAMETERS = ("l", "m", "m_payload", "Kt", "q0", "qd0", "tau_a")


def _arm_state_variables(current_inputs: Tuple[str, ...], qd_is_output: bool) -> Tuple[Var, ...]:
    """The Model Exchange variables of a model with the arm's states: i_a (and qd where it
    is no output), der(q), der(qd), der(i_a). ``current_inputs``: the inputs that drive the
    motors directly (ThreeLinkArm's I; none for the closed loop, whose current is a
    discrete state held between samples)."""
    lag = "the actual motor current of the actuator lag (tau_a > 0: di_a/dt = (I - i_a)/tau_a " \
          "from 0; tau_a = 0: constant 0, unused: the current is the command)"
    out = []
    if not qd_is_output:
        out.append(Var("qd", "local", "joint velocity", declared_type="AngularVelocity",
                       size=3, init_depends_on=("qd0",), elementwise=True))
    out += [
        Var("i_a", "local", lag, declared_type="Current", size=3),
        Var("der(q)", "local", "derivative of the joint angle", declared_type="AngularVelocity",
            size=3, depends_on=("qd",), init_depends_on=("qd0",), elementwise=True),
        Var("der(qd)", "local", "derivative of the joint velocity (the joint acceleration)",
            declared_type="AngularAcceleration", size=3,
            depends_on=("q", "qd", "i_a") + current_inputs + _ARM_INPUTS,
            init_depends_on=current_inputs + _ARM_INPUTS + _ARM_PARAMETERS),
        Var("der(i_a)", "local", "derivative of the actual motor current",
            declared_type="CurrentRate", size=3, depends_on=("i_a",) + current_inputs,
            init_depends_on=current_inputs + ("tau_a",)),
    ]
    return tuple(out)


_TIP_STATES = (("x", ("q",)), ("y", ("q",)))
PLANT_ME = ModelExchange(ARM_STATES, _arm_state_variables(("I",), qd_is_output=True), (
    ("q", ("q",)), ("qd", ("qd",)), ("qdd", ARM_STATES), ("tau", ("i_a",)), *_TIP_STATES,
    ("xd", ("q", "qd")), ("yd", ("q", "qd"))))
#: the closed loop's sampled controller in Model Exchange: it runs at time events every Ts
#: (its output held between them), where Co-Simulation runs it at every communication point
LOOP_ME = ModelExchange(ARM_STATES, _arm_state_variables((), qd_is_output=False) + (
    Var("Ts", "parameter", "sample period of the controller in Model Exchange (time events "
        "at k Ts, the current held between them; Co-Simulation samples at every "
        "communication point)", declared_type="Time", start=1e-4, min=0.0),), (
    # the controller's outputs are computed from the states at each sample (event mode)
    *_TIP_STATES, ("error", ("q",)), ("I", ARM_STATES), ("IN", ("q",)),
    ("Td_est", ARM_STATES), ("q", ("q",))))

SPECS = (
    StandaloneSpec("ThreeLinkArm", "fmus.plant_fmu", PLANT_PART, model_exchange=PLANT_ME),
    StandaloneSpec("AfcaflController", "fmus.controller_fmu", CONTROLLER_PART, FUZZY_FILES),
    # the sources of the master as FMUs (issue 13): standalone C only
    StandaloneSpec("Trajectory", "fmus.trajectory_fmu", SOURCE_PART + TRAJECTORY_C),
    StandaloneSpec("Disturbance", "fmus.disturbance_fmu", SOURCE_PART),
    # the closed loop in one FMU (fmus/loop_fmu.py): both parts, the loop solver, the
    # reference
    StandaloneSpec("AfcaflArm", "fmus.loop_fmu",
                   PLANT_PART + (f"{PARTS}/loop_solver.c", f"{PARTS}/loop_solver.h")
                   + TRAJECTORY_C + CONTROLLER_PART, FUZZY_FILES, model_exchange=LOOP_ME),
)
#: the FMUs' file names in STANDALONE_DIR
(STANDALONE_PLANT_FMU, STANDALONE_CONTROLLER_FMU, STANDALONE_TRAJECTORY_FMU,
 STANDALONE_DISTURBANCE_FMU, STANDALONE_LOOP_FMU) = (f"{s.model}.fmu" for s in SPECS)


class BuildError(RuntimeError):
    pass


# --- the generated C header --------------------------------------------------------------

def header_name(model: str) -> str:
    return f"{model}_variables.h"


def _c_string(text: str) -> str:
    out = []
    for ch in text.encode("utf-8"):
        c = chr(ch)
        if c in '"\\':
            out.append("\\" + c)
        elif 32 <= ch < 127 and c != "?":  # no trigraphs
            out.append(c)
        else:
            out.append(f"\\{ch:03o}")
    return '"' + "".join(out) + '"'


def _c_double(x) -> str:
    if x is None:
        return "NAN"
    x = float(x)
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return f"{x.hex()} /* = {x!r} */"


def _ident(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)


def _rows(items: Sequence[str], indent: str = "    ", numbered: bool = True) -> str:
    """One item a line, each with its index (the value reference) in a comment."""
    return "".join(f"{indent}{item}, /* {i} */\n" if numbered else f"{indent}{item},\n"
                   for i, item in enumerate(items))


def header(cls) -> str:
    """The C tables of an FmuModel class (see the module's docstring)."""
    return "".join(_preamble(cls) + _value_references(cls) + _variable_tables(cls)
                   + _bounds(cls) + _choices(cls) + _log_categories(cls) + _states(cls)
                   + _model_info(cls))


def _preamble(cls) -> List[str]:
    """The guard, the counts and the model's identity."""
    cls.slots()  # (which counts the scalars of each type)
    counts = cls._counts
    guard = f"AFCAFL_{_ident(cls.MODEL_NAME).upper()}_VARIABLES_H"
    out = [f"/* Generated by fmus/standalone.py from the Var definitions of {cls.__module__}"
           f".{cls.__name__}:\n * do not edit (change the Python definition and rebuild). "
           f"Tables of the C model file.\n */\n",
           f"#ifndef {guard}\n#define {guard}\n\n"
           "#include <limits.h>\n#include <math.h>\n#include <stddef.h>\n\n",
           "#if defined(__GNUC__)\n#define AFCAFL_TABLE static const __attribute__((unused))"
           "\n#else\n#define AFCAFL_TABLE static const\n#endif\n\n",
           f"#define MODEL_IDENTIFIER {_c_string(cls.MODEL_NAME)}\n",
           f"#define MODEL_GUID {_c_string(cls.guid_text(FLAVOUR))}\n",
           f"#define N_REALS {counts['real']}\n#define N_INTEGERS {counts['int']}\n",
           f"#define N_STRINGS {counts['str']}\n#define N_BOOLEANS {counts['bool']}\n\n"]
    if counts["bool"] or set(counts) != {"real", "int", "str", "bool"}:
        raise BuildError(f"{cls.MODEL_NAME}: only Real, Integer and String variables are "
                         f"supported by the standalone build")
    return out


def _value_references(cls) -> List[str]:
    """VR_<name> and SIZE_<name> of every variable."""
    out = ["/* value references: VR_<name> is the first of a variable (element i of a "
           "vector is VR_<name> + i - 1), SIZE_<name> its size */\n"]
    for s in cls.slots().values():
        n = _ident(s.var.name)
        out.append(f"#define VR_{n} {s.first} /* {s.var.type} {s.var.causality} */\n"
                   f"#define SIZE_{n} {s.var.size}\n")
    return out


def _variable_tables(cls) -> List[str]:
    """Names, access masks and start values, by value reference, of each type."""
    slots, instance_start, out = cls.slots(), _start_values(cls), []
    kinds = (("real", "Real"), ("int", "Integer"), ("str", "String"))
    for kind, label in kinds:
        vars_ = [s for s in slots.values() if s.kind == kind]
        if not vars_:
            continue
        names = [n for s in vars_ for n in s.var.element_names()]
        masks = [str(s.var.set_mask()) for s in vars_ for _ in range(s.var.size)]
        out.append(f"\n/* {label} variables, by value reference */\n")
        out.append(f"AFCAFL_TABLE char *const {kind}_names[] = {{\n"
                   f"{_rows(_c_string(n) for n in names)}}};\n")
        out.append(f"AFCAFL_TABLE unsigned char {kind}_access[] = {{\n"
                   f"{_rows(masks)}}};\n")
        starts = [instance_start[n] for n in names]
        if kind == "real":
            rows = [_c_double(v) for v in starts]
            out.append(f"AFCAFL_TABLE double real_starts[] = {{\n{_rows(rows)}}};\n")
        elif kind == "int":
            out.append(f"AFCAFL_TABLE int int_starts[] = {{\n"
                       f"{_rows(str(0 if v is None else int(v)) for v in starts)}}};\n")
        else:
            out.append(f"AFCAFL_TABLE char *const str_starts[] = {{\n"
                       f"{_rows(_c_string('' if v is None else str(v)) for v in starts)}}};\n")
    return out


def _bounds(cls) -> List[str]:
    """The declared min and max of every Real and Integer, by value reference (what the
    layer enforces at every set; the model description's attributes)."""
    (rlo, rhi), (ilo, ihi) = cls._bound_tables()
    out = ["\n/* declared bounds by value reference (none: -INFINITY / INFINITY, INT_MIN / "
           "INT_MAX) */\n"]
    for name, table in (("real_min", rlo), ("real_max", rhi)):
        out.append(f"AFCAFL_TABLE double {name}[] = {{\n"
                   f"{_rows(_c_double(x) for x in table)}}};\n")
    for name, table in (("int_min", ilo), ("int_max", ihi)):
        out.append(f"AFCAFL_TABLE int {name}[] = {{\n"
                   f"{_rows(_c_int(int(x)) for x in table)}}};\n")
    return out


def _c_int(x: int) -> str:
    return {-2 ** 31: "INT_MIN", 2 ** 31 - 1: "INT_MAX"}.get(x, str(x))


def _choices(cls) -> List[str]:
    """The meaning of each Integer parameter's values."""
    out = []
    for s in cls.slots().values():
        ch = s.var.choices
        if ch is None:
            continue
        n = _ident(s.var.name)
        out.append(f"\n/* {s.var.name}: the meaning of its values 1..{len(ch.items)} */\n"
                   f"#define CHOICES_{n}_NAME {_c_string(ch.name)}\n"
                   f"#define CHOICES_{n}_COUNT {len(ch.items)}\n"
                   f"#define CHOICES_{n}_LEGEND {_c_string(ch.legend())}\n"
                   f"AFCAFL_TABLE char *const CHOICES_{n}_ITEMS[] = {{\n"
                   f"{_rows(_c_string(i) for i, _ in ch.items)}}};\n")
    return out


def _log_categories(cls) -> List[str]:
    """The model description's log categories, and the end of the header."""
    names = [_c_string(c) for c in cls.log_categories] + ["NULL"]
    return ["\n/* the model description's log categories, NULL-ended */\n"
            f"AFCAFL_TABLE char *const log_categories[] = {{\n{_rows(names, numbered=False)}}};\n"]


def _states(cls) -> List[str]:
    """Model Exchange: the continuous states' and their derivatives' value references, in
    the order of the model's state arrays."""
    me = getattr(cls, "MODEL_EXCHANGE", None)
    if me is None:
        return []
    slots = cls.slots()
    states = [slots[n].first + k for n in me.states for k in range(slots[n].var.size)]
    derivatives = [slots[me.derivative_of(n)].first + k for n in me.states
                   for k in range(slots[n].var.size)]
    return ["\n/* Model Exchange: the continuous states and their derivatives, by state */\n"
            f"#define N_STATES {len(states)}\n"
            f"AFCAFL_TABLE unsigned int state_refs[] = {{\n{_rows(map(str, states))}}};\n"
            f"AFCAFL_TABLE unsigned int derivative_refs[] = {{\n"
            f"{_rows(map(str, derivatives))}}};\n"]


def _model_info(cls) -> List[str]:
    """The tables as the layer reads them: FmiModelInfo's fields (a model writes
    ``static const FmiModelInfo tables = {MODEL_INFO_TABLES};``), and the end of the header."""
    fields = ["modelIdentifier = MODEL_IDENTIFIER",
              "nReals = N_REALS", "realAccess = real_access", "realNames = real_names",
              "realMin = real_min", "realMax = real_max",
              "nInts = N_INTEGERS", "intAccess = int_access", "intNames = int_names",
              "intMin = int_min", "intMax = int_max"]
    if cls._counts["str"]:
        fields += ["nStrings = N_STRINGS", "stringAccess = str_access",
                   "stringNames = str_names"]
    fields.append("logCategories = log_categories")
    if getattr(cls, "MODEL_EXCHANGE", None) is not None:
        fields += ["nStates = N_STATES", "stateRefs = state_refs",
                   "derivativeRefs = derivative_refs"]
    fields += ["realStarts = real_starts", "intStarts = int_starts"]
    lines = "".join(f" \\\n    .{f}," for f in fields)
    return ["\n/* the tables above as the layer reads them (fmi2_layer.h, FmiModelInfo) */\n"
            f"#define MODEL_INFO_TABLES{lines[:-1]}\n", "\n#endif\n"]


def _start_values(cls) -> Dict[str, object]:
    """Scalar name -> the start value a new instance has (the choices' numbers)."""
    out = {}
    for s in cls.slots().values():
        v = s.var
        for name, start in zip(v.element_names(), v.starts()):
            if v.choices is not None and isinstance(start, str):
                start = v.choices.value(start)
            out[name] = start
    return out


# --- model description -------------------------------------------------------------------

def model_description(cls, source_files: Sequence[str]) -> bytes:
    """The Python FMU's model description with this build's GUID, generationTool and
    <SourceFiles>."""
    from fmus.model_description import model_description as describe
    root = describe(cls, guid=cls.guid_text(FLAVOUR), generation_tool=GENERATION_TOOL,
                    source_files=source_files)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# --- build -------------------------------------------------------------------------------

def fmi_headers() -> Path:
    """The FMI 2.0 headers of the importer this build is tested with (FMPy's)."""
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


def compile_binaries(sources: Path, model: str, c_files: Sequence[str], folder: Path,
                     platforms: Sequence[Platform] = PLATFORMS,
                     headers: Optional[Path] = None) -> None:
    """The FMU's shared library for every platform, under ``folder``/binaries/; one that
    cannot be built fails the build (BuildError naming the platform). The platforms compile
    two at a time (the cross compiles are the slow part of ``make fmus``)."""
    def one(p: Platform) -> None:
        compile_library(p, model, sources, c_files, (sources, headers or fmi_headers()),
                        folder / p.library(model))

    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = [pool.submit(one, p) for p in platforms]
        try:
            for f in futures:
                f.result()
        except PlatformError as e:
            raise BuildError(str(e)) from None


def stage(spec: StandaloneSpec, folder: Path) -> List[str]:
    """The FMU's tree in ``folder``: sources/ (the C files, the generated header),
    resources/ (data files) and modelDescription.xml; returns the .c files (under
    sources/)."""
    cls = spec.python_class()
    src = folder / "sources"
    missing = [p for p in spec.files() if not (ROOT / p).exists()]
    if missing:
        raise BuildError(f"{spec.model}: missing C sources {missing}")
    for repo_path in spec.files():
        dest = src / repo_path
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / repo_path, dest)
    (src / header_name(spec.model)).write_text(header(cls))
    c_files = [f for f in spec.files() if f.endswith(".c")]
    (folder / "modelDescription.xml").write_bytes(model_description(cls, c_files))
    resources = folder / "resources"
    resources.mkdir(exist_ok=True)
    for name in spec.data:
        dest = resources / RESOURCE_DATA / name
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(FUZZY_DATA / name, dest)
    return c_files


def _zip(folder: Path, fmu: Path) -> None:
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(folder).as_posix())
    tmp.replace(fmu)


def build_fmu(spec: StandaloneSpec, out_dir: Path = STANDALONE_DIR) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="afcafl_standalone_") as tmp:
        folder = Path(tmp)
        c_files = stage(spec, folder)
        compile_binaries(folder / "sources", spec.model, c_files, folder)
        from fmus import documentation  # documentation/index.html: of what the zip holds
        documentation.write(folder)
        # the generated header in the build too, for reading
        shutil.copy2(folder / "sources" / header_name(spec.model),
                     out_dir / header_name(spec.model))
        fmu = out_dir / f"{spec.model}.fmu"
        _zip(folder, fmu)
    return fmu


def build(out_dir: Path = STANDALONE_DIR, only: Tuple[str, ...] = ()) -> List[Path]:
    return [build_fmu(spec, out_dir) for spec in SPECS if not only or spec.model in only]


def build_command(build_fmus, default_out: Path, description: str, argv=None) -> int:
    """The command line of a builder of standalone FMUs (this module's, fmus/fmi3_build.py's):
    --out, --only, a BuildError as one line and exit 1."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", type=Path, default=default_out, help="output folder")
    parser.add_argument("--only", nargs="*", default=(), help="model identifiers to build")
    args = parser.parse_args(argv)
    try:
        for fmu in build_fmus(args.out, tuple(args.only)):
            print(f"built {fmu}")
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    return build_command(build, STANDALONE_DIR, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    sys.exit(main())
