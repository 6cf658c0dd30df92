"""A small SSP 1.0 reader for the master (knows nothing of the arm): a .ssp archive's
SystemStructure.ssd as components, connections and parameter values.

What it reads: the top-level ``ssd:System``'s FMU components (``source`` inside the
archive), its connections (no LinearTransformation, no sub-systems, no system connectors:
an error names them), the DefaultExperiment, and parameter sets: each component's
``ssd:ParameterBindings`` (``ssv:ParameterSet`` files of the archive, the FMU's variable
names after the binding's ``prefix`` is taken off; applied in order, later ones winning, as
SSP 1.0 says). Another set can be chosen by name (``parameter_set``): the ``.ssv`` files
whose ``ssv:ParameterSet`` has that name, each for the component it is named after
(``<component>.ssv``), replace the bindings of those components.

Everything is checked before any FMU is instantiated, each failure an ``SspError`` of one
line naming the archive, the element and what is wrong: the archive opens and each FMU in
it passes fmpy's validation; component names are unique; each declared connector is a
variable of its FMU with that kind and type; each connection joins an output to an input of
the same type (one connection into each input); units are resolved through the SSD's
``<ssd:Units>`` (a connector's unit must be defined there, and be of its FMU variable's
dimension): a connection between units of the same dimension converts by SSP 1.0's factor
and offset (through SI: the value in the start FMU's unit to the end FMU's; a connector
declared in another unit of the same quantity converts on both sides and changes nothing),
one between different dimensions is refused. A conversion that changes values is applied
by a ``UnitConversion`` source of the master (loose coupling). Unlike SSP 1.0, which ignores a
name that matches no variable, a parameter set naming a variable its FMU does not have (or
one that cannot be set before initialization), of another type, not finite or out of the
FMU's min and max is refused.
"""
from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Dict, List, Optional, Tuple
from xml.etree import ElementTree as ET

from .errors import BadInput
from .fmu import load
from .variables import check_value
from .master import Component, Connection, Source

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
SSD = "SystemStructure.ssd"


class SspError(BadInput):
    pass


@dataclass
class SspSystem:
    """What the archive describes, its FMUs extracted to ``folder``."""

    path: Path
    name: str
    components: List[Component]                 # with the chosen parameters
    connections: List[Connection]
    start_s: float = 0.0
    stop_s: Optional[float] = None
    parameter_set: str = ""                     # the names of the sets applied ('': none)
    parameter_sets: Tuple[str, ...] = ()        # every set in the archive, by name
    # connections between units that differ in value: (connection, gain, offset), the
    # value at the target = gain * the source's + offset (not in ``connections``)
    conversions: List[Tuple[Connection, float, float]] = field(default_factory=list)
    step_s: Optional[float] = None              # the System's fixed step (vendor annotation)

    def sources(self) -> List["UnitConversion"]:
        """The master's sources that apply the conversions: one per target instance."""
        by_target: Dict[str, list] = {}
        for c, gain, offset in self.conversions:
            by_target.setdefault(c.target.partition(".")[0], []).append((c, gain, offset))
        return [UnitConversion(target, convs) for target, convs in by_target.items()]


class UnitConversion(Source):
    """SSP 1.0's unit conversion on connections into one instance: each target gets
    gain * its source's value + offset (in loose coupling, where the connection would be
    applied: ``order_with`` puts it just before its instance)."""

    def __init__(self, instance: str, conversions):
        self.instance = instance
        self.name = f"units->{instance}"
        self.reads = tuple(c.source for c, _, _ in conversions)
        self.targets = tuple(c.target for c, _, _ in conversions)
        self.gains = tuple(g for _, g, _ in conversions)
        self.offsets = tuple(o for _, _, o in conversions)

    def values(self, clock, read):
        return [g * v + o for g, v, o in zip(self.gains, read, self.offsets)]


def order_with(order, sources) -> Tuple[str, ...]:
    """The loose evaluation order with each conversion source just before its instance."""
    out = []
    for name in order:
        out += [s.name for s in sources if s.instance == name] + [name]
    return tuple(out)


def _ssv(text: bytes, where: str) -> Tuple[str, Dict[str, object]]:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise SspError(f"{where}: not XML: {e}") from None
    if root.tag != f"{{{NS['ssv']}}}ParameterSet":
        raise SspError(f"{where}: not an ssv:ParameterSet (root {root.tag})")
    values: Dict[str, object] = {}
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        typed = list(p)
        if not name or not typed:
            raise SspError(f"{where}: a parameter without a name or a value")
        if name in values:
            raise SspError(f"{where}: parameter {name!r} twice")
        t = typed[0]
        kind = t.tag.rpartition("}")[2]
        raw = t.get("value")
        try:
            if kind == "Real":
                values[name] = float(raw)
            elif kind in ("Integer", "Enumeration"):
                values[name] = int(raw)
            elif kind == "Boolean":
                if raw not in ("true", "false", "1", "0"):
                    raise ValueError("a Boolean is true, false, 1 or 0")
                values[name] = raw in ("true", "1")
            elif kind == "String":
                values[name] = raw or ""
            else:
                raise ValueError(f"type {kind}")
        except (TypeError, ValueError) as e:
            raise SspError(f"{where}: parameter {name}: bad value {raw!r} ({e})") from None
    return root.get("name") or PurePosixPath(where).stem, values


_VALID: Dict[str, List[str]] = {}   # FMU content hash -> fmpy's validation problems


def _validation(dest: Path) -> List[str]:
    """fmpy's validation of an FMU file (once per content: it takes about 0.5 s)."""
    import hashlib

    from fmpy.validation import validate_fmu
    digest = hashlib.sha256(dest.read_bytes()).hexdigest()
    if digest not in _VALID:
        try:
            _VALID[digest] = list(validate_fmu(str(dest)))
        except Exception as e:  # (a file that is no zip, an unreadable description)
            _VALID[digest] = [f"{type(e).__name__}: {e}"]
    return _VALID[digest]


@dataclass(frozen=True)
class Unit:
    """An SSP 1.0 / FMI unit: SI exponents, and value in SI = factor * value + offset."""

    exponents: Tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0


_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _ssd_units(root, where: str) -> Dict[str, Unit]:
    units = {}
    for u in root.findall("ssd:Units/ssc:Unit", NS):
        name, base = u.get("name"), u.find("ssc:BaseUnit", NS)
        if not name or base is None:
            raise SspError(f"{where}: <ssd:Units>: a unit without a name or a BaseUnit")
        try:
            units[name] = Unit(tuple(int(base.get(k, 0)) for k in _BASE),
                               float(base.get("factor", 1.0)), float(base.get("offset", 0.0)))
        except ValueError as e:
            raise SspError(f"{where}: <ssd:Units> unit {name!r}: {e}") from None
        if not (math.isfinite(units[name].factor) and units[name].factor != 0
                and math.isfinite(units[name].offset)):
            raise SspError(f"{where}: <ssd:Units> unit {name!r}: factor must be finite and "
                           "non-zero, offset finite")
    return units


def _fmu_units(md) -> Dict[str, Unit]:
    return {u.name: Unit(tuple(int(getattr(u.baseUnit, k, 0) or 0) for k in _BASE),
                         float(getattr(u.baseUnit, "factor", 1.0) or 1.0),
                         float(getattr(u.baseUnit, "offset", 0.0) or 0.0))
            for u in md.unitDefinitions if u.baseUnit is not None}


def _unit_of(v) -> Optional[str]:
    return v.unit or (v.declaredType.unit if v.declaredType is not None else None)


def _conversion(a: Unit, b: Unit) -> Optional[Tuple[float, float]]:
    """(gain, offset) taking a value in unit a to unit b (SSP 1.0: through SI), or None
    when the dimensions differ."""
    if a.exponents != b.exponents:
        return None
    return a.factor / b.factor, (a.offset - b.offset) / b.factor


def _same_value(conv: Tuple[float, float]) -> bool:
    return abs(conv[0] - 1.0) <= 1e-12 and abs(conv[1]) <= 1e-12


@dataclass
class _Element:
    name: str
    fmu: Path
    variables: Dict[str, object]
    units: Dict[str, Unit]
    connectors: Dict[str, Tuple[str, str, Optional[str]]]  # name -> (kind, type, unit)


def _describe_unit(name: str, units: Dict[str, Unit]) -> str:
    u = units.get(name)
    if u is None:
        return repr(name)
    dims = ".".join(f"{k}{'' if e == 1 else e}" for k, e in zip(_BASE, u.exponents) if e) or "1"
    return f"{name!r} ({dims})"


def _connector_units(where: str, e: _Element, ssd_units: Dict[str, Unit]) -> None:
    """Each declared connector a variable of the FMU of that kind, type and unit."""
    for name, (kind, typ, unit) in e.connectors.items():
        at = f"{where}: component {e.name!r} connector {name!r}"
        v = e.variables.get(name)
        if v is None:
            raise SspError(f"{at}: {e.fmu.name} has no variable {name!r}")
        if kind in ("input", "output") and v.causality != kind:
            raise SspError(f"{at}: declared {kind}, the FMU's {name} is a {v.causality}")
        if typ and typ != v.type:
            raise SspError(f"{at}: declared ssc:{typ}, the FMU's {name} is a {v.type}")
        if unit is None:
            continue
        if unit not in ssd_units:
            raise SspError(f"{at}: unit {unit!r} is not defined in the SSD's <ssd:Units>")
        mine = _unit_of(v)
        if mine is None or mine == unit:
            continue
        theirs = ssd_units.get(mine) or e.units.get(mine)
        conv = _conversion(ssd_units[unit], theirs) if theirs is not None else None
        if conv is None:
            raise SspError(f"{at}: unit {_describe_unit(unit, ssd_units)} but the FMU's {name} "
                           f"is in {_describe_unit(mine, {**e.units, **ssd_units})}: not the "
                           "same dimension, no conversion")


def _connection(where: str, c, elements: Dict[str, _Element], ssd_units: Dict[str, Unit],
                driven: Dict[str, str]) -> Tuple[Connection, Optional[Tuple[float, float]]]:
    """The connection, and its (gain, offset) when its units differ in value (else None)."""
    a, x, b, y = (c.get(k) for k in ("startElement", "startConnector", "endElement",
                                      "endConnector"))
    at = f"{where}: connection {a}.{x} -> {b}.{y}"
    if c.find("ssd:LinearTransformation", NS) is not None or list(c):
        raise SspError(f"{at}: transformations are not read")
    if a is None or b is None:
        raise SspError(f"{where}: a connection to the system's own connectors ({x} -> {y}) "
                       "is not read")
    ends = []
    for elem, conn, want in ((a, x, "output"), (b, y, "input")):
        e = elements.get(elem)
        if e is None:
            raise SspError(f"{at}: no component {elem!r}; the components are "
                           f"{', '.join(elements)}")
        if e.connectors and conn not in e.connectors:
            raise SspError(f"{at}: component {elem!r} declares no connector {conn!r}")
        v = e.variables.get(conn)
        if v is None:
            raise SspError(f"{at}: {e.fmu.name} ({elem}) has no variable {conn!r}")
        if v.causality != want:
            raise SspError(f"{at}: {elem}.{conn} is a{'n' * (v.causality[0] in 'aeiou')} "
                           f"{v.causality}; a connection goes from an output to an input")
        declared = e.connectors.get(conn, (None, None, None))[2]
        # the value is in the FMU's unit; a declared connector's converts both ways
        ends.append((v, _unit_of(v) or declared, {**ssd_units, **e.units}))
    (va, ua, units_a), (vb, ub, units_b) = ends
    if va.type != vb.type:
        raise SspError(f"{at}: a {va.type} into a{'n' * (vb.type[0] in 'AEIOU')} {vb.type}")
    target = f"{b}.{y}"
    if target in driven:
        raise SspError(f"{at}: {target} is already driven by {driven[target]}")
    driven[target] = f"{a}.{x}"
    if ua and ub and ua != ub:
        ta, tb = units_a.get(ua), units_b.get(ub)
        conv = _conversion(ta, tb) if ta is not None and tb is not None else None
        if conv is None:
            raise SspError(f"{at}: from {_describe_unit(ua, units_a)} to "
                           f"{_describe_unit(ub, units_b)}: not the same dimension, no "
                           "conversion")
        if not _same_value(conv):
            return Connection(f"{a}.{x}", target), conv
    return Connection(f"{a}.{x}", target), None


#: where a vendor annotation of the System gives a fixed-step master's step (SSP 1.0 has no
#: field for it): OMSimulator's and libcosim's, each its tool's form
STEP_ANNOTATIONS = {
    "org.openmodelica": ("{*}Annotations/{*}SimulationInformation/{*}FixedStepMaster",
                         "{*}SimulationInformation/{*}FixedStepMaster"),  # (its older form)
    "org.open-simulation-platform": ("{*}SimulationInformation/{*}FixedStepMaster",)}


def _annotated_step(system, where: str) -> Optional[float]:
    """The fixed step a vendor annotation of the System gives (the first one), or None."""
    for a in system.findall("ssd:Annotations/ssc:Annotation", NS):
        kind = a.get("type")
        for path in STEP_ANNOTATIONS.get(kind, ()):
            master = a.find(path)
            if master is None or master.get("stepSize") is None:
                continue
            step = _float(master.get("stepSize"), "stepSize", f"{where}, its {kind} annotation")
            if not step > 0:
                raise SspError(f"{where}, its {kind} annotation: stepSize = {step:g} must be "
                               "positive")
            return step
    return None


def _ssv_kind(text: bytes) -> Dict[str, str]:
    """Each parameter's ssv type element (Real, Integer ...) by name."""
    root = ET.fromstring(text)
    return {p.get("name"): list(p)[0].tag.rpartition("}")[2]
            for p in root.findall("ssv:Parameters/ssv:Parameter", NS) if list(p)}


_SSV_TYPES = {"Real": ("Real",), "Integer": ("Integer", "Enumeration"),
              "Enumeration": ("Enumeration", "Integer"), "Boolean": ("Boolean",),
              "String": ("String",)}


def _float(value, what: str, where: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SspError(f"{where}: {what} = {value!r} is not a number") from None
    if not math.isfinite(v):
        raise SspError(f"{where}: {what} = {value!r} is not finite")
    return v


def read_ssp(path, folder, parameter_set: Optional[str] = None) -> SspSystem:
    """The system of the archive at ``path``, its FMUs extracted under ``folder`` and
    checked (module docstring); with ``parameter_set`` the named set instead of the ones
    the system binds."""
    path = Path(path)
    try:
        z = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as e:
        raise SspError(f"cannot read SSP {path}: {e}") from None
    with z:
        names = set(z.namelist())
        if SSD not in names:
            raise SspError(f"{path}: no {SSD} in the archive")
        try:
            root = ET.fromstring(z.read(SSD))
        except ET.ParseError as e:
            raise SspError(f"{path}: {SSD} is not XML: {e}") from None
        system = root.find("ssd:System", NS)
        if system is None:
            raise SspError(f"{path}: {SSD} has no ssd:System")
        ssd_units = _ssd_units(root, f"{path}")
        files: Dict[str, Tuple[str, Dict[str, object]]] = {}   # path -> (set name, values)
        kinds: Dict[str, Dict[str, str]] = {}
        for n in sorted(names):
            if n.endswith(".ssv"):
                files[n] = _ssv(z.read(n), f"{path}:{n}")
                kinds[n] = _ssv_kind(z.read(n))
        sets = sorted({set_name for set_name, _ in files.values()})
        if parameter_set is not None and parameter_set not in sets:
            raise SspError(f"{path}: no parameter set {parameter_set!r}; it has "
                           f"{', '.join(sets) or 'none'}")
        nested = system.find("ssd:Elements/ssd:System", NS)
        if nested is not None:
            raise SspError(f"{path}: sub-system {nested.get('name')!r}: only a flat system "
                           "of FMU components is read")
        sources: Dict[str, str] = {}
        elements: Dict[str, _Element] = {}
        applied: Dict[str, List[Tuple[str, str, str]]] = {}  # component -> (file, set, prefix)
        folder = Path(folder)
        for c in system.findall("ssd:Elements/ssd:Component", NS):
            name, source = c.get("name"), c.get("source")
            if not name:
                raise SspError(f"{path}: a component without a name (source {source!r})")
            if name in sources:
                raise SspError(f"{path}: component {name!r} twice: component names must be "
                               "unique")
            if c.get("type", "application/x-fmu-sharedlibrary") != \
                    "application/x-fmu-sharedlibrary":
                raise SspError(f"{path}: component {name!r}: type {c.get('type')!r} is not an "
                               "FMU (application/x-fmu-sharedlibrary)")
            if source not in names:
                raise SspError(f"{path}: component {name!r}: {source!r} is not in the archive")
            dest = folder / source
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_bytes(z.read(source))
            problems = _validation(dest)
            if problems:
                first = " ".join(str(problems[0]).split())
                raise SspError(f"{path}: component {name!r} ({source}) is not a valid FMU: "
                               f"{first}" + (f" (and {len(problems) - 1} more)"
                                             if len(problems) > 1 else ""))
            fmu = load(dest)
            connectors = {}
            for k in c.findall("ssd:Connectors/ssd:Connector", NS):
                typed = [t.tag.rpartition("}")[2] for t in k]
                unit = next((t.get("unit") for t in k if t.get("unit")), None)
                connectors[k.get("name")] = (k.get("kind"), typed[0] if typed else None, unit)
            elements[name] = _Element(name, dest, fmu.variables,
                                      _fmu_units(fmu.model_description), connectors)
            _connector_units(f"{path}", elements[name], ssd_units)
            sources[name] = str(dest)
            applied[name] = []
            for b in c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
                src = b.get("source")
                if src not in files:
                    raise SspError(f"{path}: component {name!r}: ParameterBinding source "
                                   f"{src!r} is no .ssv file of the archive (inline values "
                                   "are not read)")
                applied[name].append((src, files[src][0], b.get("prefix", "")))
        if not sources:
            raise SspError(f"{path}: the system has no components")
        if parameter_set is not None:
            for n, (set_name, _) in files.items():
                comp = PurePosixPath(n).stem
                if set_name == parameter_set and comp in sources:
                    applied[comp] = [(n, set_name, "")]
    values: Dict[str, Dict[str, object]] = {n: {} for n in sources}
    chosen = []
    for comp, bindings in applied.items():
        fmu = load(sources[comp])
        for file, set_name, prefix in bindings:
            chosen.append(set_name)
            for full, v in files[file][1].items():
                where = f"{path}: parameter set {set_name!r} ({file}), component {comp!r}"
                if prefix and not full.startswith(prefix):
                    continue  # SSP 1.0: another element's
                var = full[len(prefix):]
                try:
                    variable = fmu.variable(var)
                except KeyError:
                    settable = [n for n, x in fmu.variables.items() if x.causality == "parameter"]
                    import difflib
                    close = difflib.get_close_matches(var, settable, n=1)
                    raise SspError(f"{where}: {fmu.path.name} has no variable {var!r}"
                                   + (f"; did you mean {close[0]!r}?" if close else "")) \
                        from None
                kind = kinds[file].get(full)
                if kind and variable.type not in _SSV_TYPES.get(kind, ()):
                    raise SspError(f"{where}: parameter {var!r} is an ssv:{kind}, the FMU's "
                                   f"{var} is a {variable.type}")
                problem = check_value(variable, v, lambda f: (Path(fmu.unzipdir) / "resources"
                                                              / f).is_file())
                if problem:
                    raise SspError(f"{where}: parameter {var} = {v!r}: {fmu.path.name}'s {var} "
                                   f"{problem}")
                values[comp][var] = v
    components = [Component(n, s, values[n]) for n, s in sources.items()]
    connections, conversions, driven = [], [], {}
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        connection, conv = _connection(f"{path}", c, elements, ssd_units, driven)
        if conv is None:
            connections.append(connection)
        else:
            conversions.append((connection, *conv))
    exp = root.find("ssd:DefaultExperiment", NS)
    start = _float(exp.get("startTime", 0.0), "startTime", f"{path}: DefaultExperiment") \
        if exp is not None else 0.0
    stop = exp.get("stopTime") if exp is not None else None
    stop = _float(stop, "stopTime", f"{path}: DefaultExperiment") if stop is not None else None
    if stop is not None and stop <= start:
        raise SspError(f"{path}: DefaultExperiment stopTime = {stop:g} is not after startTime "
                       f"= {start:g}")
    return SspSystem(path, system.get("name", ""), components, connections, start, stop,
                     ", ".join(dict.fromkeys(chosen)), tuple(sets), conversions,
                     step_s=_annotated_step(system, f"{path}: ssd:System"))
