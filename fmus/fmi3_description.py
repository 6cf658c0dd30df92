"""The FMI 3.0 face of a model, from the same ``Var`` records as the FMI 2.0 one.

From a model class (fmus/model.py's ``FmuModel``) this module writes
  - the FMI 3.0 ``modelDescription.xml`` (``model_description``): a vector variable is one
    array variable with a ``<Dimension>`` (``q``, not ``q[1]`` .. ``q[3]``), Reals are
    ``Float64``, Integers ``Int32``, an Integer with ``Choices`` an ``Enumeration`` of its own
    ``<EnumerationType>``; units, declared types, ranges and start values as in FMI 2.0;
    ``<ModelStructure>`` with ``<Output>`` and ``<InitialUnknown>`` by value reference; a
    model with a Model Exchange side (fmus/standalone.py's ``ModelExchange``, the FMI 2.0
    FMU's) gets ``<ModelExchange>`` beside ``<CoSimulation>`` (one binary serves both), the
    derivatives' ``derivative`` attributes, ``<ContinuousStateDerivative>`` in the states'
    order and the states among the knowns of the outputs, as in FMI 2.0;
  - ``buildDescription.xml`` (``build_description``: FMI 3.0's list of the C sources);
  - the C table of the FMI 3.0 front end (``c_table``, fmus/native/fmi3/fmi3_layer.h): each
    FMI 3.0 value reference as the FMI 2.0 layer's type and element value references, and
    the ModelStructure's dependencies (``structure``, the lists the description writes) that
    fmi3GetVariableDependencies answers.

FMI 3.0 value references: 0 is ``time`` (the independent variable FMI 3.0 asks for), then
one per ``Var`` in declaration order from 1, whatever its type (FMI 3.0 numbers all types
in one space). An FMI 3.0 array's elements are, in order, the FMI 2.0 layer's consecutive
element value references of the same variable (fmus/variables.py's ``layout``).
"""
from __future__ import annotations

import datetime
import re
from dataclasses import dataclass
from typing import Dict, List, Sequence, Tuple
from xml.etree.ElementTree import Element, SubElement

from fmus.model_description import _fmt
from fmus.variables import REAL_TYPES, UNITS, Var

TIME_VR = 0
#: the FMI 2.0 layer's fmi2* functions carry this prefix in an FMI 3.0 binary (FMI 2.0's
#: FMI2_FUNCTION_PREFIX): hidden beside the exported fmi3* functions
FMI2_PREFIX = "afcafl_fmi2_"
FLAVOUR = "fmi3"     # the instantiationToken's flavour (FmuModel.guid_text)
FMI2_FLAVOUR = "standalone"  # the GUID the shared C model was generated with
TIME_TYPE = "Time"


@dataclass(frozen=True)
class Fmi3Variable:
    """One FMI 3.0 variable: its value reference and where its values are in FMI 2.0."""

    vr: int
    var: Var
    fmi2_first: int  # the FMI 2.0 layer's value reference of its first element

    @property
    def element(self) -> str:
        """The FMI 3.0 element name of its type."""
        if self.var.choices is not None:
            return "Enumeration"
        return {"Real": "Float64", "Integer": "Int32", "String": "String",
                "Boolean": "Boolean"}[self.var.type]


def fmi3_words(text: str) -> str:
    """A description written for FMI 2.0 (the shared Var records) with FMI 3.0's names of
    the statuses and functions it mentions: fmi2Warning -> fmi3Warning."""
    return re.sub(r"\bfmi2(?=[A-Z])", "fmi3", text) if text else text


def variables(cls) -> List[Fmi3Variable]:
    """The model's variables with their FMI 3.0 value references (time aside)."""
    return [Fmi3Variable(vr, s.var, s.first)
            for vr, s in enumerate(cls.slots().values(), start=TIME_VR + 1)]


def model_description(cls, generation_tool: str) -> Element:
    """The complete FMI 3.0 modelDescription of an FmuModel class (Co-Simulation; and Model
    Exchange for a class with a ``MODEL_EXCHANGE``)."""
    me = getattr(cls, "MODEL_EXCHANGE", None)
    now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    root = Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": cls.MODEL_NAME,
        "instantiationToken": cls.guid_text(FLAVOUR),
        "description": fmi3_words(cls.DESCRIPTION),
        "author": cls.AUTHOR, "version": cls.VERSION, "license": cls.LICENSE,
        "generationTool": generation_tool, "generationDateAndTime": now.replace("+00:00", "Z"),
        "variableNamingConvention": "structured"})
    common = {"modelIdentifier": cls.MODEL_NAME, "needsExecutionTool": "false",
              "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
              "canSerializeFMUState": "true", "providesPerElementDependencies": "false"}
    if me is not None:  # the schema's order: ModelExchange before CoSimulation
        # the derivatives: the FMI 2.0 layer's central differences over the states and inputs
        SubElement(root, "ModelExchange", {
            **common, "providesDirectionalDerivatives": "true",
            "providesAdjointDerivatives": "true", "needsCompletedIntegratorStep": "false",
            "providesEvaluateDiscreteStates": "false"})
    SubElement(root, "CoSimulation", {
        **common, "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false", "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false", "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false"})
    _units_and_types(root, cls)
    cats = SubElement(root, "LogCategories")
    for name, desc in cls.log_categories.items():
        SubElement(cats, "Category", {"name": name,
                                      "description": fmi3_words(desc)})
    start, stop, step = cls.DEFAULT_EXPERIMENT
    SubElement(root, "DefaultExperiment",
               {"startTime": _fmt(float(start)), "stopTime": _fmt(float(stop)),
                "stepSize": _fmt(float(step))})
    vars_ = variables(cls)
    _model_variables(root, vars_, _derivatives(vars_, me))
    _model_structure(root, cls)
    return root


def _derivatives(vars_: Sequence[Fmi3Variable], me) -> Dict[str, int]:
    """Model Exchange: each derivative's name -> its state's value reference."""
    vr_of = {f.var.name: f.vr for f in vars_}
    return {me.derivative_of(state): vr_of[state] for state in me.states} if me else {}


def _units_and_types(root: Element, cls) -> None:
    """UnitDefinitions and TypeDefinitions: the Float64 types the variables (and time) use,
    and an EnumerationType for every Choices."""
    used_types = {v.declared_type for v in cls.VARIABLES if v.type == "Real" and v.declared_type}
    used_types.add(TIME_TYPE)
    units = SubElement(root, "UnitDefinitions")
    for u in sorted({REAL_TYPES[t][1] for t in used_types}):
        SubElement(SubElement(units, "Unit", {"name": u}), "BaseUnit",
                   {k: str(e) for k, e in UNITS[u].items()})
    types = SubElement(root, "TypeDefinitions")
    for t in sorted(used_types):
        quantity, unit = REAL_TYPES[t]
        SubElement(types, "Float64Type", {"name": t, "quantity": quantity, "unit": unit})
    enums = {}
    for v in cls.VARIABLES:
        if v.choices is not None:
            if enums.setdefault(v.choices.name, v.choices) != v.choices:
                raise ValueError(f"{cls.MODEL_NAME}: two different Choices named "
                                 f"{v.choices.name}")
    for name, ch in sorted(enums.items()):
        attrs = {"name": name}
        if ch.description:
            attrs["description"] = fmi3_words(ch.description)
        et = SubElement(types, "EnumerationType", attrs)
        for value, (item, text) in enumerate(ch.items, start=1):
            SubElement(et, "Item", {"name": item, "value": str(value),
                                    "description": fmi3_words(text)})


def _model_variables(root: Element, vars_: Sequence[Fmi3Variable],
                     derivatives: Dict[str, int]) -> None:
    mv = SubElement(root, "ModelVariables")
    SubElement(mv, "Float64", {"name": "time", "valueReference": str(TIME_VR),
                               "description": "simulation time", "causality": "independent",
                               "variability": "continuous", "declaredType": TIME_TYPE})
    for f in vars_:
        v = f.var
        attrs = {"name": v.name, "valueReference": str(f.vr),
                 "description": fmi3_words(v.description),
                 "causality": v.causality, "variability": v.resolved_variability}
        if v.choices is not None:
            attrs["declaredType"] = v.choices.name
        elif v.declared_type:
            attrs["declaredType"] = v.declared_type
            attrs["unit"] = REAL_TYPES[v.declared_type][1]
        if v.resolved_initial:
            attrs["initial"] = v.resolved_initial
        if v.name in derivatives:
            attrs["derivative"] = str(derivatives[v.name])
        if v.choices is None:
            lo, hi = v.bounds()
            if lo is not None:
                attrs["min"] = _fmt(float(lo) if v.type == "Real" else lo)
            if hi is not None:
                attrs["max"] = _fmt(float(hi) if v.type == "Real" else hi)
        starts = None
        if v.resolved_initial in ("exact", "approx") or v.causality == "input":
            starts = v.resolved_starts()
            if any(x is None for x in starts):
                raise ValueError(f"{v.name} needs a start value")
        if starts is not None and v.type != "String":
            attrs["start"] = " ".join(_fmt(float(x) if v.type == "Real" else int(x))
                                      for x in starts)
        el = SubElement(mv, f.element, attrs)
        if starts is not None and v.type == "String":
            for x in starts:
                SubElement(el, "Start", {"value": str(x)})
        if v.size > 1:
            SubElement(el, "Dimension", {"start": str(v.size)})


@dataclass(frozen=True)
class Structure:
    """The ModelStructure as value references, each unknown's knowns by value reference (FMI
    3.0 names an array by its one value reference): what modelDescription.xml writes and the
    front end's fmi3GetVariableDependencies answers (the same lists, from here)."""

    outputs: Tuple[Tuple[int, Tuple[int, ...]], ...]
    derivatives: Tuple[Tuple[int, Tuple[int, ...]], ...]  # <ContinuousStateDerivative>
    initial: Tuple[Tuple[int, Tuple[int, ...]], ...]      # <InitialUnknown>

    @property
    def runtime(self) -> Tuple[Tuple[int, Tuple[int, ...]], ...]:
        """The unknowns after initialization: the outputs and the state derivatives."""
        return self.outputs + self.derivatives


def structure(cls) -> Structure:
    """Outputs, ContinuousStateDerivatives (Model Exchange) and InitialUnknowns with their
    dependencies. In Model Exchange the states are knowns of the outputs as the inputs are;
    the states and derivatives computed at initialization are initial unknowns (as in FMI
    2.0)."""
    vars_ = variables(cls)
    me = getattr(cls, "MODEL_EXCHANGE", None)
    by_name = {f.var.name: f for f in vars_}

    def deps(names: Sequence[str]) -> Tuple[int, ...]:
        return tuple(sorted({by_name[n].vr for n in names}))

    outputs = tuple((f.vr, deps(f.var.depends_on + (me.states_of_output(f.var.name)
                                                    if me else ())))
                    for f in vars_ if f.var.causality == "output")
    derivatives, me_unknowns = [], set()
    for state in me.states if me is not None else ():
        f = by_name[me.derivative_of(state)]
        derivatives.append((f.vr, deps(f.var.depends_on)))
        me_unknowns |= {state, f.var.name}
    initial = tuple((f.vr, deps(f.var.init_depends_on)) for f in vars_
                    if f.var.causality == "output" and f.var.resolved_initial in
                    ("approx", "calculated") or f.var.causality == "calculatedParameter"
                    or (f.var.name in me_unknowns and f.var.resolved_initial != "exact"))
    return Structure(outputs, tuple(derivatives), initial)


def _model_structure(root: Element, cls) -> None:
    s = structure(cls)
    element = SubElement(root, "ModelStructure")
    for tag, unknowns in (("Output", s.outputs), ("ContinuousStateDerivative", s.derivatives),
                          ("InitialUnknown", s.initial)):
        for vr, on in unknowns:
            SubElement(element, tag, {"valueReference": str(vr),
                                      "dependencies": " ".join(map(str, on))})


def build_description(model: str, source_files: Sequence[str]) -> Element:
    """buildDescription.xml: the C files (paths under sources/), compiled with sources/ as
    the include path and the FMI 2.0 layer's functions prefixed (the importer's FMI headers,
    FMI 2.0's among them, beside)."""
    root = Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = SubElement(root, "BuildConfiguration", {"modelIdentifier": model})
    files = SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in source_files:
        SubElement(files, "SourceFile", {"name": name})
    SubElement(files, "PreprocessorDefinition",
               {"name": "FMI2_FUNCTION_PREFIX", "value": FMI2_PREFIX})
    SubElement(files, "IncludeDirectory", {"name": "."})
    SubElement(files, "IncludeDirectory", {"name": "fmus/native/fmi3/include"})
    return root


def table_name(model: str) -> str:
    return f"{model}_fmi3_variables.c"


#: Fmi3Variable types of the C table (fmi3_layer.h, FMI3_*)
C_TYPES = {"Float64": "FMI3_FLOAT64", "Int32": "FMI3_INT32", "Enumeration": "FMI3_ENUMERATION",
           "String": "FMI3_STRING", "Boolean": "FMI3_BOOLEAN"}


def _c_dependencies(name: str, unknowns) -> str:
    """A table of Fmi3Dependencies (fmi3_layer.h) and its knowns' value references (C has
    no empty array: an unused zero row where there are none)."""
    knowns = [vr for _, on in unknowns for vr in on] or [0]
    rows, at = [], 0
    for vr, on in unknowns:
        rows.append(f"    {{{vr}, {len(on)}, {name}_knowns + {at}}},\n")
        at += len(on)
    body = "".join(rows) or "    {0, 0, 0},\n"
    return (f"static const unsigned {name}_knowns[] = {{{', '.join(map(str, knowns))}}};\n"
            f"static const Fmi3Dependencies {name}[] = {{\n{body}}};\n")


def c_table(cls) -> str:
    """The C source of the model's Fmi3Model (fmi3_layer.h): the tokens, every FMI 3.0
    value reference's type, FMI 2.0 first element and size, by value reference, and the
    ModelStructure's dependencies (``structure``: the modelDescription's lists)."""
    from fmus.standalone import _c_string  # one C string writer for the generated files
    rows = ["    {FMI3_TIME, 0, 1, \"time\"}, /* 0 */\n"]
    for f in variables(cls):
        rows.append(f"    {{{C_TYPES[f.element]}, {f.fmi2_first}, {f.var.size}, "
                    f"{_c_string(f.var.name)}}}, /* {f.vr} */\n")
    s = structure(cls)
    return (f"/* Generated by fmus/fmi3_description.py from the Var definitions of "
            f"{cls.__module__}.{cls.__name__}:\n * do not edit. The FMI 3.0 value references "
            f"of the model, as the FMI 2.0 layer's, and its ModelStructure. */\n"
            '#include "fmus/native/fmi3/fmi3_layer.h"\n\n'
            f"static const Fmi3Variable variables[] = {{\n{''.join(rows)}}};\n\n"
            f"{_c_dependencies('runtime', s.runtime)}\n{_c_dependencies('initial', s.initial)}\n"
            "const Fmi3Model fmi3_model = {\n"
            f"    .instantiationToken = {_c_string(cls.guid_text(FLAVOUR))},\n"
            f"    .fmi2Guid = {_c_string(cls.guid_text(FMI2_FLAVOUR))},\n"
            f"    .variables = variables,\n"
            f"    .nVariables = sizeof variables / sizeof variables[0],\n"
            f"    .nContinuousStates = {n_states(cls)},\n"
            f"    .runtime = runtime,\n    .nRuntime = {len(s.runtime)},\n"
            f"    .initial = initial,\n    .nInitial = {len(s.initial)},\n}};\n")


def n_states(cls) -> int:
    """Model Exchange: the number of continuous states (the elements of the states, in
    the order of <ContinuousStateDerivative>); 0 for Co-Simulation only."""
    me = getattr(cls, "MODEL_EXCHANGE", None)
    slots = cls.slots()
    return sum(slots[state].var.size for state in me.states) if me is not None else 0

