"""The page every FMU carries as documentation/index.html, and the facts the docs site's
per-FMU pages show: one reader of the model description for both.

Everything on the page is read from what the FMU holds, so that it follows the build: the
variables (causality, variability, type, unit, start, range, description), the interfaces
(the modelDescription's ``<CoSimulation>`` / ``<ModelExchange>`` / ``<ScheduledExecution>``
elements and its FMI version) and the platforms (the ``binaries/<platform>/`` folders the
build put into the zip). The model description is written from the models' ``Var`` records
(fmus/model_description.py); the short equations are the one typed part, in ``EQUATIONS``,
here. Both builds call ``page`` (fmus/build.py for the Python FMUs, fmus/standalone.py for
the standalone C ones); docs/hooks.py renders the same ``variables`` and ``EQUATIONS`` as
the site's pages.

The page is plain HTML5 built with xml.etree (escaped, well formed), its CSS inline and no
asset from the network: a tool shows it offline when the FMU is imported.
"""
from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

ROOT = Path(__file__).resolve().parent.parent
PAGE = "documentation/index.html"
#: the interface elements a modelDescription may hold (FMI 2.0 and 3.0), in this order
INTERFACES = (("ModelExchange", "Model Exchange"), ("CoSimulation", "Co-Simulation"),
              ("ScheduledExecution", "Scheduled Execution"))
#: each model's equations in short (plain text, one a line): what the page says it computes
EQUATIONS: Dict[str, Tuple[str, ...]] = {
    "ThreeLinkArm": (
        "H(q) qdd + h(q, qd) = tau + tau_d + J(q)^T F_tip: relative joint angles q, a "
        "horizontal plane (no gravity), point masses m at the links' distal ends and "
        "m_payload at the tip; tau_d and F_tip (base frame) act on the arm.",
        "tau = Kt i_a, with i_a = I (tau_a = 0) or di_a/dt = (I - i_a) / tau_a from "
        "i_a = 0 (a first-order current lag).",
        "Tip: x = sum l_k cos(q_1 + ... + q_k), y = sum l_k sin(q_1 + ... + q_k), "
        "(xd, yd) = J(q) qd.",
        "The inputs are held over a communication step; inside it the state advances by RK4 "
        "with sub-steps of at most max_substep, or an adaptive solver (solver).",
    ),
    "AfcaflController": (
        "RMAC outer loop on (x, y, phi): xdd_ref = xdd_bar + Kd (xd_bar - xd) + "
        "Kp (x_bar - x), phi held at phi0; qdd_ref = Ja^-1 (xdd_ref - Jdot_a qd).",
        "AFC inner loop: Td* = Kt It - IN qdd (It Kt: the measured torque tau, qdd: the "
        "measured acceleration), Ic = IN qdd_ref / Kt, I = Ic + Td* / Kt; the PD baseline "
        "sends I = Ic.",
        "IN: the fuzzy estimate of the inertia matrix from the joint angles (Mamdani, min "
        "and, max aggregation, centroid), diagonal or full symmetric; or the model's H(q).",
    ),
    "Trajectory": (
        "circle: x_ref = cx + R cos(w t), y_ref = cy + R sin(w t), w = speed / R; line: "
        "line_start to line_end over line_duration with a quintic time law; figure8: a "
        "lemniscate of Gerono; velocities and accelerations are the exact derivatives.",
        "The whole path is checked against the arm's reach (l, phi0) at initialization.",
    ),
    "Disturbance": (
        "torque: tau_d = torque from torque_start; pulse: F_tip = pulse_force for "
        "pulse_width every pulse_period from pulse_first; spring: F_tip = -k (p - anchor) "
        "(its x component only unless spring_horizontal_only = 0); sine: tau_d = "
        "sine_amplitude sin(2 pi sine_frequency t).",
        "Time is counted in whole communication steps of step_s, so that the pulse edges "
        "fall on communication points.",
    ),
    "AfcaflArm": (
        "ThreeLinkArm under AfcaflController tracking the Trajectory's reference, in one "
        "FMU: the plant's and the controller's equations above, the disturbances as inputs.",
        "The AFC loop is algebraic (the current depends on the measured qdd and tau, which "
        "depend on the current): it is solved at every communication point by Broyden's "
        "method to loop_tolerance, then the plant advances over the step with the solved "
        "current.",
    ),
}

STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 72em; color: #222; }
table { border-collapse: collapse; font-size: 90%; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: left; vertical-align: top; }
th { background: #eee; }
code, pre { font-family: monospace; }
pre { background: #f6f6f6; padding: 0.5em; white-space: pre-wrap; }
"""


@dataclass(frozen=True)
class Variable:
    """One variable as the model description declares it ('' where it says nothing). An
    FMI 3.0 array's type carries its dimensions (``Float64[3]``; ``[n]`` when a structural
    parameter gives it); an enumeration's its declared type (``Enumeration Mode``)."""

    name: str
    causality: str
    variability: str
    type: str
    unit: str
    start: str
    min: str
    max: str
    description: str


@dataclass(frozen=True)
class Enumeration:
    """A declared enumeration type and its items (value, name, description)."""

    name: str
    description: str
    items: Tuple[Tuple[str, str, str], ...]


def _children(root: ET.Element, tag: str) -> List[ET.Element]:
    e = root.find(tag)
    return [] if e is None else list(e)


def _dimensions(v: ET.Element, names: Dict[str, str]) -> str:
    """``[3]``, ``[2][n]``: an FMI 3.0 array's Dimension elements ('' for a scalar)."""
    return "".join(f"[{d.get('start') or names.get(d.get('valueReference'), '?')}]"
                   for d in v.findall("Dimension"))


def _start(t: ET.Element) -> str:
    """The start attribute, or FMI 3.0's <Start value=...> children (Strings, Binaries)."""
    starts = [s.get("value", "") for s in t.findall("Start")]
    return t.get("start", "") if not starts else " ".join(starts)


def variables(root: ET.Element) -> List[Variable]:
    """Every variable of a modelDescription, in its order (FMI 2.0 ScalarVariable with its
    type element; FMI 3.0 typed elements with their dimensions), units resolved through
    declared types."""
    units = {}
    for t in _children(root, "TypeDefinitions"):
        e = t[0] if t.tag == "SimpleType" and len(t) else t  # 3.0: <Float64Type unit=...>
        units[t.get("name")] = e.get("unit", "")
    model_variables = _children(root, "ModelVariables")
    names = {v.get("valueReference"): v.get("name") for v in model_variables}
    out = []
    for v in model_variables:
        if v.tag == "ScalarVariable":
            t = v[0]
            kind = t.tag
        else:
            t, kind = v, v.tag + _dimensions(v, names)
        if t.tag == "Enumeration" and t.get("declaredType"):
            kind += f" {t.get('declaredType')}"
        unit = t.get("unit") or units.get(t.get("declaredType"), "") or ""
        out.append(Variable(v.get("name"), v.get("causality", "local"),
                            v.get("variability", ""), kind, unit, _start(t),
                            t.get("min", ""), t.get("max", ""), v.get("description", "")))
    return out


def enumerations(root: ET.Element) -> List[Enumeration]:
    """The enumeration types the model description declares (FMI 2.0 ``<SimpleType>`` with
    an ``<Enumeration>``, FMI 3.0 ``<EnumerationType>``), their items in order."""
    out = []
    for t in _children(root, "TypeDefinitions"):
        e = t.find("Enumeration") if t.tag == "SimpleType" else t
        if e is None or e.tag not in ("Enumeration", "EnumerationType"):
            continue
        out.append(Enumeration(t.get("name"), t.get("description", ""), tuple(
            (i.get("value", ""), i.get("name", ""), i.get("description", ""))
            for i in e.findall("Item"))))
    return out


def interfaces(root: ET.Element) -> List[str]:
    """The interfaces the model description offers, e.g. 'FMI 2.0 Co-Simulation'."""
    version = root.get("fmiVersion", "?")
    return [f"FMI {version} {label}" for tag, label in INTERFACES if root.find(tag) is not None]


def platforms(names: Iterable[str]) -> List[str]:
    """The platforms the FMU has binaries for: the binaries/<platform>/ folders holding a
    file, from the zip's file names."""
    found = {n.split("/")[1] for n in names
             if n.startswith("binaries/") and n.count("/") >= 2 and not n.endswith("/")}
    return sorted(found)


def flavour(names: Iterable[str]) -> str:
    """What runs inside: Python (resources/afcafl/ holds the model's code) or C."""
    names = list(names)
    if any(n.startswith("resources/afcafl/") and n.endswith(".py") for n in names):
        return "Python model behind the project's native FMI layer (needs a Python runtime)"
    if any(n.startswith("sources/") for n in names):
        return "standalone C (libc and libm only), its C sources under sources/"
    return "standalone C"


def _el(parent: ET.Element, tag: str, text: Optional[str] = None, **attrs) -> ET.Element:
    e = ET.SubElement(parent, tag, {k.rstrip("_"): v for k, v in attrs.items()})
    if text is not None:
        e.text = text
    return e


def _table(parent: ET.Element, header: Sequence[str], rows: Iterable[Sequence[str]],
           id_: str) -> None:
    table = _el(parent, "table", id_=id_)
    tr = _el(_el(table, "thead"), "tr")
    for h in header:
        _el(tr, "th", h)
    body = _el(table, "tbody")
    for row in rows:
        tr = _el(body, "tr")
        for cell in row:
            _el(tr, "td", cell)


def page(model_description: bytes, names: Sequence[str],
         licence_text: Optional[str] = None) -> str:
    """documentation/index.html of an FMU from its modelDescription.xml and the names of the
    files in its zip (the page's own name is left out of what it reports)."""
    root = ET.fromstring(model_description)
    model = root.get("modelName")
    if licence_text is None:
        licence_text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    html = ET.Element("html", {"lang": "en"})
    head = _el(html, "head")
    _el(head, "meta", charset="utf-8")
    _el(head, "title", f"{model}: FMU documentation")
    _el(head, "style", STYLE)
    body = _el(html, "body")
    _el(body, "h1", model)
    _el(body, "p", root.get("description", ""))

    _el(body, "h2", "This FMU")
    facts = _el(body, "ul", id_="facts")
    names = [n for n in names if n != PAGE]
    for label, value in (
            ("interfaces", ", ".join(interfaces(root)) or "none declared"),
            ("platforms", ", ".join(platforms(names)) or "no binaries"),
            ("implementation", flavour(names)),
            ("version", root.get("version", "")),
            ("GUID", root.get("guid", "")) if root.get("instantiationToken") is None
            else ("instantiation token", root.get("instantiationToken")),  # FMI 3.0's GUID
            ("generated by", root.get("generationTool", "")),
            ("generated on", root.get("generationDateAndTime", ""))):
        li = _el(facts, "li")
        _el(li, "b", f"{label}: ")
        li[-1].tail = value
    experiment = root.find("DefaultExperiment")
    if experiment is not None:
        li = _el(facts, "li")
        _el(li, "b", "default experiment: ")
        li[-1].tail = ", ".join(f"{k} {experiment.get(k)} s" for k in
                                ("startTime", "stopTime", "stepSize") if experiment.get(k))

    _el(body, "h2", "Equations in short")
    eqs = _el(body, "ul", id_="equations")
    for line in EQUATIONS.get(model, ("(not described)",)):
        _el(eqs, "li", line)

    _el(body, "h2", "Variables")
    _el(body, "p", "Every variable of modelDescription.xml, in its order (an FMI 3.0 array's "
                   "type with its dimensions, an enumeration's with its declared type).")
    _table(body, ("name", "causality", "variability", "type", "unit", "start", "min", "max",
                  "description"),
           ((v.name, v.causality, v.variability, v.type, v.unit, v.start, v.min, v.max,
             v.description) for v in variables(root)), "variables")
    enums = enumerations(root)
    if enums:
        _el(body, "h2", "Enumerations")
        for enum in enums:
            _el(body, "h3", enum.name)
            if enum.description:
                _el(body, "p", enum.description)
            _table(body, ("value", "item", "description"), enum.items, f"enumeration-{enum.name}")

    _el(body, "h2", "Licence")
    _el(body, "p", f"{root.get('license', '')}: the project's LICENSE file.")
    _el(body, "pre", licence_text)
    ET.indent(html)
    return "<!DOCTYPE html>\n" + ET.tostring(html, encoding="unicode", method="html") + "\n"


def write(folder: Path) -> Path:
    """The page of the FMU staged in ``folder`` (its modelDescription.xml and files): the
    standalone build's call, before the folder is zipped."""
    names = [p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()]
    out = folder / PAGE
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page((folder / "modelDescription.xml").read_bytes(), names),
                   encoding="utf-8")
    return out


# --- the README's table of the FMUs: from the built FMUs -------------------------------------

#: each FMU in a few words (the README's table)
SUMMARIES = {
    "ThreeLinkArm": "the plant: the rigid three-link arm, motor currents in, joint and tip "
                    "states out",
    "AfcaflController": "RMAC-PD and AFC with the fuzzy (or model) IN estimator, four modes",
    "Trajectory": "the reference path (circle, line, figure eight)",
    "Disturbance": "the paper's disturbances (torque, tip pulses, tip spring) and a sine",
    "AfcaflArm": "the closed loop in one FMU, the algebraic loop solved inside",
}
#: what the test suite runs each platform's binaries in (tests/test_platforms.py for win64
#: and darwin64, tests/test_fmi3_platforms.py for the FMI 3.0 ones but x86_64-linux; the
#: rest of the suite on linux64 and x86_64-linux)
TESTED = {"linux64": "the project's C host, FMPy{libcosim}",
          "win64": "under wine through the C host built for win64, against linux64",
          "darwin64": "format, CPU and exports only (no macOS here)",
          "x86_64-linux": "the project's FMI 3.0 C host, FMPy",
          "x86_64-windows": "under wine through the FMI 3.0 C host, against x86_64-linux",
          "aarch64-linux": "under qemu-user through the FMI 3.0 C host, against x86_64-linux",
          "x86_64-darwin": "format, CPU and exports only",
          "aarch64-darwin": "format, CPU and exports only"}
#: the FMUs libcosim runs in the tests (the pair: tests/test_flavours.py; the standalone
#: loop's SSP archive: tests/test_ssp.py)
IN_LIBCOSIM = {"ThreeLinkArm", "AfcaflController", "Trajectory", "Disturbance"}
README_TABLE = ("<!-- fmu-table: python -m fmus.documentation --readme writes it -->",
                "<!-- /fmu-table -->")


def _summary_of(fmu: Path) -> Tuple[str, List[str], List[str]]:
    """(description, interfaces, platforms) of a built FMU."""
    import zipfile
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        return root.get("description", ""), interfaces(root), platforms(z.namelist())


def readme_table(build_dir: Path) -> str:
    """The README's table: each FMU of ``build_dir`` (the Python flavour), its standalone/
    and fmi3/ subfolders, its interfaces, platforms and what the tests run them in."""
    rows = ["| FMU | what it is | flavour | interfaces | platforms: tested with |",
            "| --- | --- | --- | --- | --- |"]
    for flavour, folder in (("Python", build_dir), ("standalone C", build_dir / "standalone"),
                            ("standalone C", build_dir / "fmi3")):
        for fmu in sorted(folder.glob("*.fmu"), key=lambda p: _ORDER.get(p.stem, 99)):
            _, ifaces, plats = _summary_of(fmu)
            tested = "; ".join(
                f"{p}: " + TESTED.get(p, "built only").format(
                    libcosim=", libcosim" if fmu.stem in IN_LIBCOSIM else "")
                for p in sorted(plats, key=lambda p: list(TESTED).index(p) if p in TESTED
                                else len(TESTED)))
            rows.append(f"| `{fmu.stem}` | {SUMMARIES.get(fmu.stem, '')} | {flavour} | "
                        f"{', '.join(i.split(' ', 2)[2] for i in ifaces) or '-'} "
                        f"({_fmi_versions(ifaces)}) | {tested} |")
    return "\n".join(rows)


_ORDER = {m: i for i, m in enumerate(EQUATIONS)}


def _fmi_versions(ifaces: Sequence[str]) -> str:
    return "/".join(sorted({" ".join(i.split()[:2]) for i in ifaces})) or "FMI ?"


def write_readme_table(readme: Path, build_dir: Path) -> bool:
    """Put the table between README_TABLE's markers; True if the README changed."""
    text = readme.read_text(encoding="utf-8")
    begin, end = README_TABLE
    if begin not in text or end not in text:
        raise ValueError(f"{readme}: no {begin} ... {end} markers")
    head, rest = text.split(begin, 1)
    new = f"{head}{begin}\n{readme_table(build_dir)}\n{end}{rest.split(end, 1)[1]}"
    readme.write_text(new, encoding="utf-8")
    return new != text


def main(argv=None) -> int:
    import argparse
    parser = argparse.ArgumentParser(description="The FMUs' documentation: the README's table "
                                     "of the built FMUs (the pages are written by the builds)")
    parser.add_argument("--readme", action="store_true", help="rewrite README.md's table")
    parser.add_argument("--build-dir", type=Path, default=ROOT / "fmus" / "build")
    args = parser.parse_args(argv)
    if not list(args.build_dir.glob("*.fmu")):
        print(f"error: no FMUs in {args.build_dir}: run make fmus first", file=sys.stderr)
        return 1
    if args.readme:
        changed = write_readme_table(ROOT / "README.md", args.build_dir)
        print("README.md: table " + ("updated" if changed else "unchanged"))
    else:
        print(readme_table(args.build_dir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
