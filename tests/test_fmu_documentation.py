"""documentation/index.html in every built FMU, both flavours and the FMI 3.0 ones
(fmus/documentation.py): well formed, every variable of the FMU's modelDescription.xml on it
with its attributes (an FMI 3.0 array with its dimensions, an enumeration with its items),
the interfaces the model description declares and the platforms the zip holds; the FMUs
stay valid for FMPy; the README's table of the FMUs is the one the built FMUs give."""
from __future__ import annotations

import zipfile
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from fmus import documentation
from fmus.build import BUILD_DIR, FMUS, STANDALONE_DIR
from fmus.fmi3_build import FMI3_DIR
from fmus.model_description import model_description
from fmus import fmi3_description as d3
from fmus.controller_fmu import AfcaflController
from fmus.plant_fmu import ThreeLinkArm
from fmus.standalone import SPECS

ROOT = Path(__file__).resolve().parent.parent
BUILT = ([BUILD_DIR / f"{s.model}.fmu" for s in FMUS]
         + [STANDALONE_DIR / f"{s.model}.fmu" for s in SPECS]
         + [FMI3_DIR / f"{s.model}.fmu" for s in SPECS])
VOID = {"meta", "br", "hr", "img", "link", "input", "col", "wbr"}


class Page(HTMLParser):
    """The page's tables (id -> rows of cell texts), its lists (id -> item texts), and any
    tag that does not nest (well-formedness)."""

    def __init__(self, html: str):
        super().__init__(convert_charrefs=True)
        self.stack, self.errors = [], []
        self.tables, self.lists = {}, {}
        self._table = self._list = self._cell = None
        self.feed(html)
        self.close()
        if self.stack:
            self.errors.append(f"never closed: {self.stack}")

    def handle_starttag(self, tag, attrs):
        if tag not in VOID:
            self.stack.append(tag)
        attrs = dict(attrs)
        if tag == "table":
            self._table = self.tables.setdefault(attrs.get("id"), [])
        elif tag == "ul":
            self._list = self.lists.setdefault(attrs.get("id"), [])
        elif tag == "tr" and self._table is not None:
            self._table.append([])
        elif tag in ("td", "li"):
            self._cell = []

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:] or 'nothing'}")
        else:
            self.stack.pop()
        if tag == "td" and self._table is not None:
            self._table[-1].append("".join(self._cell).strip())
        elif tag == "li" and self._list is not None:
            self._list.append(" ".join("".join(self._cell).split()))
        elif tag == "table":
            self._table = None
        elif tag == "ul":
            self._list = None
        if tag in ("td", "li"):
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _read(fmu: Path):
    with zipfile.ZipFile(fmu) as z:
        return (ET.fromstring(z.read("modelDescription.xml")),
                z.read(documentation.PAGE).decode("utf-8"), z.namelist())


def _expected_rows(root: ET.Element):
    """Each variable as the page must show it, straight from the XML: FMI 2.0's
    ScalarVariables, or FMI 3.0's typed elements with their dimensions as ``[3]``."""
    units = {t.get("name"): t[0].get("unit", "") for t in root.iter("SimpleType")}
    units.update((t.get("name"), t.get("unit", "")) for t in root.iter("Float64Type"))
    rows = []
    for v in root.find("ModelVariables"):
        t = v[0] if v.tag == "ScalarVariable" else v
        kind = t.tag + "".join(f"[{d.get('start')}]" for d in v.iter("Dimension"))
        if t.tag == "Enumeration":
            kind += f" {t.get('declaredType')}"
        rows.append([v.get("name"), v.get("causality", "local"), v.get("variability", ""),
                     kind, t.get("unit") or units.get(t.get("declaredType"), ""),
                     t.get("start", " ".join(x.get("value") for x in t.iter("Start"))),
                     t.get("min", ""), t.get("max", ""), v.get("description", "")])
    return rows


def _facts(page: Page) -> dict:
    return dict(item.split(": ", 1) for item in page.lists["facts"])


@pytest.mark.parametrize("fmu", BUILT, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_every_fmu_carries_its_page(fmu):
    assert fmu.exists(), f"{fmu} is not built (make fmus)"
    root, html, names = _read(fmu)
    page = Page(html)
    assert not page.errors, page.errors
    assert html.startswith("<!DOCTYPE html>") and "http" not in html.split("<body>")[0]
    # every variable, in the model description's order, with its attributes
    rows = page.tables["variables"][1:]  # the header row has no <td>
    assert rows == _expected_rows(root)
    assert [r[0] for r in rows] == [v.get("name") for v in root.find("ModelVariables")]
    # every enumeration type with its items, in order
    for enum in root.iter("EnumerationType"):
        assert page.tables[f"enumeration-{enum.get('name')}"][1:] == [
            [i.get("value"), i.get("name"), i.get("description", "")] for i in enum.iter("Item")]
    facts = _facts(page)
    assert facts["interfaces"] == ", ".join(
        f"FMI {root.get('fmiVersion')} {label}" for tag, label in documentation.INTERFACES
        if root.find(tag) is not None)
    assert facts["platforms"].split(", ") == sorted(
        {n.split("/")[1] for n in names if n.startswith("binaries/") and not n.endswith("/")})
    assert facts["version"] == root.get("version")
    assert page.lists["equations"] == list(documentation.EQUATIONS[root.get("modelName")])
    assert root.get("license") in html and "Permission is hereby granted" in html


@pytest.mark.parametrize("fmu", BUILT, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_fmpy_still_validates_the_fmu(fmu):
    assert validate_fmu(str(fmu)) == []


def test_the_standalone_flavour_carries_three_platforms_and_the_python_one_linux64():
    root, html, _ = _read(STANDALONE_DIR / "AfcaflArm.fmu")
    assert _facts(Page(html))["platforms"] == "darwin64, linux64, win64"
    root, html, _ = _read(BUILD_DIR / "ThreeLinkArm.fmu")
    facts = _facts(Page(html))
    assert facts["platforms"] == "linux64" and facts["implementation"].startswith("Python")


def test_the_check_sees_a_variable_missing_from_the_page():
    root = model_description(ThreeLinkArm)
    html = documentation.page(ET.tostring(root), ["binaries/linux64/ThreeLinkArm.so"])
    rows = Page(html).tables["variables"][1:]
    assert rows == _expected_rows(root)
    mv = root.find("ModelVariables")
    extra = ET.SubElement(mv, "ScalarVariable", {"name": "not_on_the_page",
                                                 "causality": "local"})
    ET.SubElement(extra, "Real")
    assert rows != _expected_rows(root)
    # and a unit comes through the declared type: I[1] is a Current, in A
    assert rows[0][:5] == ["I[1]", "input", "continuous", "Real", "A"]


def test_the_check_sees_an_fmi3_array_or_enumeration_item_missing_from_the_page():
    root = d3.model_description(AfcaflController, "test")
    page = Page(documentation.page(ET.tostring(root), ["binaries/x86_64-linux/m.so"]))
    rows = page.tables["variables"][1:]
    assert rows == _expected_rows(root)
    assert any(r[3] == "Float64[3]" for r in rows)
    enum = next(root.iter("EnumerationType"))
    items = page.tables[f"enumeration-{enum.get('name')}"][1:]
    assert [i[1] for i in items] == [i.get("name") for i in enum.iter("Item")]
    next(root.iter("Dimension")).set("start", "4")  # the page said 3
    assert rows != _expected_rows(root)


def test_interfaces_and_variables_follow_the_model_description():
    """Model Exchange beside Co-Simulation, and an FMI 3.0 description, need no change
    here: the page reads both from the XML."""
    root = model_description(ThreeLinkArm)
    ET.SubElement(root, "ModelExchange", {"modelIdentifier": "ThreeLinkArm"})
    assert documentation.interfaces(root) == ["FMI 2.0 Model Exchange", "FMI 2.0 Co-Simulation"]
    fmi3 = ET.fromstring(
        '<fmiModelDescription fmiVersion="3.0" modelName="M"><CoSimulation/><UnitDefinitions/>'
        '<TypeDefinitions><Float64Type name="Angle" unit="rad"/>'
        '<EnumerationType name="Mode"><Item name="a" value="1"/><Item name="b" value="2" '
        'description="the second"/></EnumerationType></TypeDefinitions>'
        '<ModelVariables><Float64 name="q" valueReference="1" causality="output" '
        'declaredType="Angle"><Dimension valueReference="2"/></Float64>'
        '<Int32 name="n" valueReference="2" causality="structuralParameter" start="3" min="1"/>'
        '<Float64 name="l" valueReference="3" causality="parameter" start="1 2"><Dimension '
        'start="2"/></Float64><Enumeration name="mode" valueReference="4" declaredType="Mode" '
        'causality="parameter" start="2"/><String name="file" valueReference="5" '
        'causality="parameter"><Start value="a.fis"/></String></ModelVariables>'
        '</fmiModelDescription>')
    assert documentation.interfaces(fmi3) == ["FMI 3.0 Co-Simulation"]
    got = [(v.name, v.type, v.unit, v.start, v.min) for v in documentation.variables(fmi3)]
    assert got == [("q", "Float64[n]", "rad", "", ""), ("n", "Int32", "", "3", "1"),
                   ("l", "Float64[2]", "", "1 2", ""), ("mode", "Enumeration Mode", "", "2", ""),
                   ("file", "String", "", "a.fis", "")]
    assert documentation.enumerations(fmi3) == [documentation.Enumeration(
        "Mode", "", (("1", "a", ""), ("2", "b", "the second")))]
    assert documentation.platforms(["binaries/x86_64-linux/m.so", "binaries/", "sources/a.c",
                                    "binaries/win64/"]) == ["x86_64-linux"]


def test_the_readme_table_is_the_built_fmus():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    begin, end = documentation.README_TABLE
    table = text.split(begin, 1)[1].split(end, 1)[0].strip()
    assert table == documentation.readme_table(BUILD_DIR), (
        "README.md's FMU table is not what the built FMUs give: "
        "python -m fmus.documentation --readme")
    rows = table.splitlines()[2:]
    # the FMI 2.0 ones (python, standalone) and the FMI 3.0 ones (standalone)
    assert len(rows) == len(FMUS) + 2 * len(SPECS)
    assert all("linux64: " in r or "x86_64-linux: " in r for r in rows)
    assert sum("win64: under wine" in r for r in rows) == len(SPECS)
    assert sum("aarch64-linux: under qemu-user" in r for r in rows) == len(SPECS)
    assert len(text.splitlines()) <= 120  # the README stays short (the site has the rest)
