"""fmus/build/AfcaflArm.ssp: the whole closed loop as an SSP 1.0 archive (issue 13).

``SystemStructure.ssd`` has the components ``plant``, ``controller``, ``reference`` and
``disturbance`` (the standalone C FMUs, inside the archive under ``resources/``), every
connection of the master's scenario with source FMUs (``runner.arm_connections`` and
``source_connections``), a connector with its unit for every input and output, the units,
a DefaultExperiment, and one parameter set (``resources/parameters/<name>/<component>.ssv``,
each file a component's values under the set's name, the FMU's variable names) per
disturbance of the paper's campaign (paper.toml) and controller mode (controller/modes.py):
``<disturbance>-<mode>``, with every parameter the master would give the FMUs for that run
(``runner.arm_components`` / ``source_components``: the plant's start q0, the gains, the
trajectory and the disturbance), and the communication step in the System's vendor
annotations (OMSimulator's and libcosim's: ``step_annotations``). Each component binds its
file of ``DEFAULT_SET`` (component bindings: libcosim reads no system bindings and no ``prefix``),
the full fuzzy IN with no disturbance: stable with loose coupling at 0.1 ms (docs/paper.md, the
algebraic loop), unlike the FMUs' own default mode (afcafl, the diagonal IN).

The XML is written with xml.etree. ``python -m harness.studies.ssp [--out FILE]`` (run by
`make fmus`).
"""
from __future__ import annotations

import argparse
import datetime
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Dict, List, Sequence, Tuple
from xml.etree import ElementTree as ET

from fmpy import read_model_description

from controller.modes import MODES
from fmus.build import BUILD_DIR
from fmus.standalone import STANDALONE_SUBDIR

from ..engine.ssp import NS, SSD
from ..experiment.runner import (arm_components, arm_connections, source_components,
                                 source_connections)
from ..experiment.scenario import PAPER_CAMPAIGN
from .campaign import load_campaign

SSP_FILE = BUILD_DIR / "AfcaflArm.ssp"
SYSTEM = "AfcaflArm"
DEFAULT_SET = "none-afcafl_full"
STEP_S = 1e-4                # the campaign's step: the communication step the SSD carries
#: the vendor annotations that carry the communication step (SSP 1.0 has no field for it):
#: OMSimulator's (its command line refuses an SSD without one) and libcosim's
VENDOR_NS = {"oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/"
                    "oms.xsd",
             "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
GENERATION_TOOL = "afcafl harness/studies/ssp.py"
PARAMETERS_DIR = "resources/parameters"
ALL_NS = {**NS, **VENDOR_NS}
for prefix, uri in ALL_NS.items():
    ET.register_namespace(prefix, uri)


def _q(prefix: str, tag: str) -> str:
    return f"{{{ALL_NS[prefix]}}}{tag}"


def step_annotations(system, step_s: float) -> None:
    """The System's annotations that give a fixed-step master its step: OMSimulator's
    (``org.openmodelica``: oms:Annotations / oms:SimulationInformation / oms:FixedStepMaster,
    the form OMSimulator writes; "oms-ma" is its fixed-step master) and libcosim's
    (``org.open-simulation-platform``: osp:SimulationInformation / osp:FixedStepMaster)."""
    step = repr(float(step_s))
    annotations = ET.SubElement(system, _q("ssd", "Annotations"))
    oms = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": "org.openmodelica"})
    info = ET.SubElement(ET.SubElement(oms, _q("oms", "Annotations")),
                         _q("oms", "SimulationInformation"))
    ET.SubElement(info, _q("oms", "FixedStepMaster"), {"description": "oms-ma",
                                                        "stepSize": step})
    osp = ET.SubElement(annotations, _q("ssc", "Annotation"),
                        {"type": "org.open-simulation-platform"})
    ET.SubElement(ET.SubElement(osp, _q("osp", "SimulationInformation")),
                  _q("osp", "FixedStepMaster"), {"description": "FixedStepAlgorithm",
                                                 "stepSize": step})


def parameter_sets(campaign: Path = PAPER_CAMPAIGN) -> Dict[str, Tuple[dict, object]]:
    """name -> (hierarchical name -> value, the scenario): one per disturbance of the
    campaign and mode, with the campaign's defaults (step, gains, start)."""
    _, scenarios = load_campaign(campaign)
    out: Dict[str, Tuple[dict, object]] = {}
    for s in scenarios:
        for mode in MODES:
            run = s.with_(mode=mode.label, sources="fmu", fmus="standalone", step_s=STEP_S,
                          controller_name="")
            name = f"{run.scenario}-{mode.label}"
            if name in out:
                continue
            values = {}
            for c in arm_components(run) + source_components(run):
                values.update({f"{c.name}.{k}": v for k, v in c.parameters.items()})
            out[name] = (values, run)
    if DEFAULT_SET not in out:
        raise ValueError(f"{campaign}: no parameter set {DEFAULT_SET!r} (a 'none' disturbance)")
    return out


def _components(standalone_dir: Path) -> List[Tuple[str, Path]]:
    run = next(iter(parameter_sets().values()))[1]
    comps = arm_components(run) + source_components(run)
    return [(c.name, standalone_dir / Path(c.fmu).name) for c in comps]


def _ssv(name: str, values: dict, types: Dict[str, str], description: str) -> bytes:
    root = ET.Element(_q("ssv", "ParameterSet"), {
        "version": "1.0", "name": name, "description": description,
        "generationTool": GENERATION_TOOL})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for full, v in values.items():
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": full})
        kind = types[full]
        if kind == "Real":
            ET.SubElement(p, _q("ssv", "Real"), {"value": repr(float(v))})
        elif kind == "Integer":
            ET.SubElement(p, _q("ssv", "Integer"), {"value": str(int(v))})
        else:
            ET.SubElement(p, _q("ssv", "String"), {"value": str(v)})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def set_file(set_name: str, component: str) -> str:
    """Where a parameter set's values for one component are in the archive."""
    return f"{PARAMETERS_DIR}/{set_name}/{component}.ssv"


def ssd(components: Sequence[Tuple[str, Path]], stop_s: float,
        default: str = DEFAULT_SET, step_s: float = STEP_S) -> Tuple[bytes, Dict[str, str]]:
    """The SystemStructure.ssd and each hierarchical name's type."""
    descriptions = {name: read_model_description(str(fmu)) for name, fmu in components}
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {
        "version": "1.0", "name": SYSTEM,
        "description": "Active force control with a fuzzy-logic inertia estimator for a "
                       "three-link planar arm: plant, controller, reference trajectory and "
                       "disturbance (afcafl, issue 13)",
        "generationTool": GENERATION_TOOL,
        "generationDateAndTime": datetime.datetime.now(datetime.timezone.utc).strftime(
            "%Y-%m-%dT%H:%M:%SZ")})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": SYSTEM})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    types: Dict[str, str] = {}
    units = {}
    for name, fmu in components:
        md = descriptions[name]
        for u in md.unitDefinitions:
            units[u.name] = u
        comp = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": name, "type": "application/x-fmu-sharedlibrary",
            "source": f"resources/{fmu.name}"})
        connectors = ET.SubElement(comp, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            types[f"{name}.{v.name}"] = v.type
            if v.causality not in ("input", "output"):
                continue
            c = ET.SubElement(connectors, _q("ssd", "Connector"),
                              {"name": v.name, "kind": v.causality})
            attrs = {"unit": v.unit or (v.declaredType.unit if v.declaredType else None)}
            ET.SubElement(c, _q("ssc", v.type), {k: a for k, a in attrs.items() if a}
                          if v.type == "Real" else {})
        # the default set's file of this component (libcosim reads component bindings
        # alone, and no prefix: the names in it are the FMU's)
        bindings = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
        ET.SubElement(bindings, _q("ssd", "ParameterBinding"), {
            "type": "application/x-ssp-parameter-set",
            "source": set_file(default, name)})
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for c in arm_connections() + source_connections():
        (a, _, x), (b, _, y) = c.source.partition("."), c.target.partition(".")
        ET.SubElement(connections, _q("ssd", "Connection"), {
            "startElement": a, "startConnector": x, "endElement": b, "endConnector": y})
    step_annotations(system, step_s)
    unit_list = ET.SubElement(root, _q("ssd", "Units"))
    for name in sorted(units):
        u = units[name]
        unit = ET.SubElement(unit_list, _q("ssc", "Unit"), {"name": name})
        base = {k: str(getattr(u.baseUnit, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd",
                                                          "rad")
                if u.baseUnit is not None and getattr(u.baseUnit, k, 0)}
        ET.SubElement(unit, _q("ssc", "BaseUnit"), base)
    ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                  {"startTime": "0.0", "stopTime": repr(float(stop_s))})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True), types


def build(out: Path = SSP_FILE, fmu_dir: Path = BUILD_DIR, default: str = DEFAULT_SET) -> Path:
    """The archive; ``default`` names the set the components bind (the one libcosim and
    any SSP 1.0 tool applies)."""
    standalone = Path(fmu_dir) / STANDALONE_SUBDIR
    comps = _components(standalone)
    missing = [str(f) for _, f in comps if not f.exists()]
    if missing:
        raise FileNotFoundError(f"missing FMUs {missing}: run `make fmus`")
    sets = parameter_sets()
    if default not in sets:
        raise ValueError(f"no parameter set {default!r}; the sets are {', '.join(sets)}")
    stop = sets[default][1].t_end_s
    text, types = ssd(comps, stop, default, sets[default][1].step_s)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(SSD, text)
        for _, fmu in comps:
            z.write(fmu, f"resources/{fmu.name}")
        for name, (values, run) in sets.items():
            for comp, _ in comps:
                mine = {k.partition(".")[2]: v for k, v in values.items()
                        if k.partition(".")[0] == comp}
                z.writestr(set_file(name, comp), _ssv(
                    name, mine, {k.partition(".")[2]: t for k, t in types.items()
                                 if k.partition(".")[0] == comp},
                    f"{comp} in: disturbance {run.scenario}, controller mode {run.mode}, "
                    f"step {run.step_s:g} s, start {run.start}"))
    tmp.replace(out)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=SSP_FILE, help="the .ssp to write")
    parser.add_argument("--default", default=DEFAULT_SET,
                        help=f"the parameter set the components bind (default {DEFAULT_SET})")
    args = parser.parse_args(argv)
    try:
        print(f"built {build(args.out, default=args.default)}")
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
