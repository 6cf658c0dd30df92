"""The writer of an FMU's modelDescription.xml (FMI 2.0), from a model class's declarations.

Everything comes from the class (fmus/model.py's ``FmuModel``): its name, version and
texts, its ``VARIABLES`` (fmus/variables.py: value references, units, declared types,
causality / variability / initial, min / max, start values), its log categories and default
experiment. The ModelStructure lists the true dependencies of every output and initial
unknown. The Python FMUs get it through pythonfmu's ``to_xml`` hook; the standalone C FMUs
(fmus/standalone.py) with their own GUID, generationTool and ``<SourceFiles>``.
"""
from __future__ import annotations

import datetime
from typing import Dict, List, Optional, Sequence
from xml.etree.ElementTree import Element, SubElement

from fmus.variables import REAL_TYPES, UNITS, Var

GENERATION_TOOL = "afcafl (pythonfmu model description, native layer fmus/native/fmi2/fmi2_layer.c)"


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def model_description(cls, instance=None, guid: Optional[str] = None,
                      generation_tool: str = GENERATION_TOOL,
                      source_files: Sequence[str] = ()) -> Element:
    """The complete FMI 2.0 modelDescription of an FmuModel class. Another build of the same
    model (the standalone C FMUs, fmus/standalone.py) passes its own ``guid`` and
    ``generation_tool`` and the C ``source_files`` (paths under sources/), listed in
    ``<SourceFiles>`` inside ``<CoSimulation>``; the variables are the same. ``instance`` is
    not read: the declarations hold every start value. A class with a ``MODEL_EXCHANGE``
    (fmus/standalone.py's ModelExchange: its continuous states) gets ``<ModelExchange>``
    beside ``<CoSimulation>`` (one binary serves both), the ``derivative`` attributes and
    ``<Derivatives>``."""
    me = getattr(cls, "MODEL_EXCHANGE", None)
    now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": cls.MODEL_NAME, "guid": guid or cls.guid_text(),
        "description": cls.DESCRIPTION, "author": cls.AUTHOR, "version": cls.VERSION,
        "license": cls.LICENSE, "generationTool": generation_tool,
        "generationDateAndTime": now.replace("+00:00", "Z"),
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    common = {"modelIdentifier": cls.MODEL_NAME, "needsExecutionTool": "false",
              "canBeInstantiatedOnlyOncePerProcess": "false",
              "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
              "canSerializeFMUstate": "true"}
    interfaces = []
    if me is not None:  # the schema's order: ModelExchange before CoSimulation
        # the directional derivatives: central differences of the layer over the model's
        # states and inputs
        interfaces.append(SubElement(root, "ModelExchange", {
            **common, "completedIntegratorStepNotNeeded": "true",
            "providesDirectionalDerivative": "true"}))
    interfaces.append(SubElement(root, "CoSimulation", {
        **common, "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false", "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false", "providesDirectionalDerivative": "false"}))
    for interface in interfaces if source_files else ():
        files = SubElement(interface, "SourceFiles")
        for name in source_files:
            SubElement(files, "File", {"name": name})

    _units_and_types(root, cls)
    cats = SubElement(root, "LogCategories")
    for name, desc in cls.log_categories.items():
        SubElement(cats, "Category", {"name": name, "description": desc})
    start, stop, step = cls.DEFAULT_EXPERIMENT
    SubElement(root, "DefaultExperiment",
               {"startTime": _fmt(float(start)), "stopTime": _fmt(float(stop)),
                "stepSize": _fmt(float(step))})
    index = _model_variables(root, cls, _derivatives(cls, me))
    _model_structure(root, cls, index, me)
    return root


def _derivatives(cls, me) -> Dict[str, str]:
    """Model Exchange: each derivative's scalar name -> its state's."""
    if me is None:
        return {}
    slots, out = cls.slots(), {}
    for state in me.states:
        out.update(zip(slots[me.derivative_of(state)].var.element_names(),
                       slots[state].var.element_names()))
    return out


def _units_and_types(root: Element, cls) -> None:
    """UnitDefinitions and TypeDefinitions of the declared types the variables use."""
    used_types = {v.declared_type for v in cls.VARIABLES if v.type == "Real" and v.declared_type}
    used_units = sorted({REAL_TYPES[t][1] for t in used_types})
    units = SubElement(root, "UnitDefinitions")
    for u in used_units:
        SubElement(SubElement(units, "Unit", {"name": u}), "BaseUnit",
                   {k: str(e) for k, e in UNITS[u].items()})
    types = SubElement(root, "TypeDefinitions")
    for t in sorted(used_types):
        quantity, unit = REAL_TYPES[t]
        SubElement(SubElement(types, "SimpleType", {"name": t}), "Real",
                   {"quantity": quantity, "unit": unit})


def _model_variables(root: Element, cls, derivatives: Dict[str, str]) -> Dict[str, int]:
    """ModelVariables (``derivatives``: derivative scalar -> its state's, declared before
    it); returns scalar name -> its 1-based ScalarVariable index."""
    slots = cls.slots()
    index: Dict[str, int] = {}
    mv = SubElement(root, "ModelVariables")
    for s in slots.values():
        v = s.var
        for k, (name, value) in enumerate(zip(v.element_names(), v.resolved_starts())):
            index[name] = len(index) + 1
            text = v.description if v.choices is None else f"{v.description}: {v.choices.legend()}"
            attrs = {"name": name, "valueReference": str(s.first + k),
                     "description": text if v.size == 1 else f"{text} ({k + 1} of {v.size})",
                     "causality": v.causality, "variability": v.resolved_variability}
            if v.resolved_initial:
                attrs["initial"] = v.resolved_initial
            sv = SubElement(mv, "ScalarVariable", attrs)
            tattrs = {}
            if v.declared_type:
                tattrs["declaredType"] = v.declared_type
            if v.type == "Real" and v.declared_type:
                tattrs["unit"] = REAL_TYPES[v.declared_type][1]
            if name in derivatives:
                tattrs["derivative"] = str(index[derivatives[name]])
            lo, hi = v.bounds()
            if lo is not None:
                tattrs["min"] = _fmt(lo)
            if hi is not None:
                tattrs["max"] = _fmt(hi)
            if v.resolved_initial in ("exact", "approx") or v.causality == "input":
                if value is None:
                    raise ValueError(f"{name} needs a start value")
                tattrs["start"] = _fmt(float(value) if v.type == "Real" else value)
            SubElement(sv, v.type, tattrs)
    return index


def _element_dependencies(slots, v: Var, k: int, names: Sequence[str]) -> List[str]:
    """The scalars that element k of ``v`` depends on, of the variables ``names`` (with
    ``elementwise``, the same element of each vector of v's size)."""
    out = []
    for dep in names:
        ds = slots[dep].var
        elems = ds.element_names()
        out += [elems[k]] if (v.elementwise and ds.size == v.size) else elems
    return out


def _model_structure(root: Element, cls, index: Dict[str, int], me=None) -> None:
    """ModelStructure: Outputs, Derivatives (Model Exchange) and InitialUnknowns with their
    true dependencies."""
    slots = cls.slots()

    def deps(v: Var, k: int, names: Sequence[str]):
        return " ".join(str(i) for i in sorted(index[n] for n in _element_dependencies(
            slots, v, k, names)))

    structure = SubElement(root, "ModelStructure")
    outputs = SubElement(structure, "Outputs")
    derivatives = SubElement(structure, "Derivatives") if me is not None else None
    initial = SubElement(structure, "InitialUnknowns")
    for s in slots.values():
        v = s.var
        if v.causality != "output":
            continue
        knowns = v.depends_on + (me.states_of_output(v.name) if me is not None else ())
        for k, name in enumerate(v.element_names()):
            SubElement(outputs, "Unknown", {"index": str(index[name]),
                                            "dependencies": deps(v, k, knowns)})
    # Model Exchange: the states' derivatives (on states and inputs), in the states' order;
    # they and the states computed at initialization are initial unknowns too
    me_unknowns = set()
    for state in me.states if me is not None else ():
        v = slots[me.derivative_of(state)].var
        for k, name in enumerate(v.element_names()):
            SubElement(derivatives, "Unknown", {"index": str(index[name]),
                                                "dependencies": deps(v, k, v.depends_on)})
        me_unknowns |= {state, me.derivative_of(state)}
    for s in slots.values():
        v = s.var
        if v.causality == "output" and v.resolved_initial in ("approx", "calculated") or \
                v.causality == "calculatedParameter" or \
                (v.name in me_unknowns and v.resolved_initial != "exact"):
            for k, name in enumerate(v.element_names()):
                SubElement(initial, "Unknown", {"index": str(index[name]),
                                                "dependencies": deps(v, k, v.init_depends_on)})
    # InitialUnknowns must be sorted by index
    items = sorted(initial, key=lambda e: int(e.get("index")))
    for e in list(initial):
        initial.remove(e)
    initial.extend(items)
