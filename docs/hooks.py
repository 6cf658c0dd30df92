"""mkdocs hooks: the pages that are made from the code when the site is built.

A page holds a marker line ``<!-- generated: NAME -->``; the hook replaces it with the text
of GENERATORS[NAME], so that the command line's options, the file format's keys and each
FMU's variables are written once, in the argument parser, the schema and the Var records. An unknown marker fails the build.
"""
from __future__ import annotations

import argparse
import re
from pathlib import Path

MARKER = re.compile(r"^<!-- generated: ([A-Za-z_-]+) -->$", re.M)
ROOT = Path(__file__).resolve().parent.parent


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _option_rows(sub: argparse.ArgumentParser):
    formatter = sub._get_formatter()
    for action in sub._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)) \
                or action.help == argparse.SUPPRESS:
            continue
        names = ", ".join(f"`{n}`" for n in action.option_strings) or f"`{action.dest}`"
        if action.choices is not None:
            value = " \\| ".join(f"`{c}`" for c in action.choices)
        elif action.nargs == 0:
            value = ""
        else:
            value = f"`{action.metavar or action.dest.upper()}`"
        yield f"| {names} | {value} | {_cell(formatter._expand_help(action) if action.help else '')} |"


def cli_reference() -> str:
    """Each subcommand of ``afcafl``: its usage, help and options, from harness.cli.parser()."""
    from harness.cli import parser

    top = parser()
    subs = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    helps = {c.dest: c.help for c in subs._choices_actions}
    parts = [f"`afcafl` {_cell(top.description)}", "",
             "| option | value | |", "| --- | --- | --- |", *_option_rows(top), ""]
    for name, sub in subs.choices.items():
        parts += [f"## afcafl {name}", "", _cell(helps.get(name) or sub.description or ""), "",
                  "```text", sub.format_usage().strip(), "```", ""]
        if sub.description and sub.description != helps.get(name):
            parts += [_cell(sub.description), ""]
        rows = list(_option_rows(sub))
        if rows:
            parts += ["| option | value | |", "| --- | --- | --- |", *rows, ""]
    # defaults that are paths of this checkout, as a user's checkout names them
    return "\n".join(parts).replace(f"{ROOT}/", "").replace(str(ROOT), ".")


def file_format_reference() -> str:
    """Every table and key of the campaign and study files, from their schema."""
    from harness.experiment.schema import reference

    # each table's "TITLE: what it is" line as a heading of the page and its text
    lines = reference().split("\n")
    out = []
    for i, line in enumerate(lines):
        if i + 2 < len(lines) and lines[i + 2].startswith("| key |") and ": " in line:
            title, text = line.split(": ", 1)
            out += [f"### `{title}`", "", text]
        else:
            out.append(line)
    return "\n".join(out)


def changelog() -> str:
    """CHANGELOG.md of the repository, under the page's own title."""
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    return text.split("\n", 1)[1].lstrip()


def _standalone_models() -> list:
    from fmus.standalone import SPECS

    return [spec.model for spec in SPECS]


def _python_models() -> set:
    from fmus.build import FMUS

    return {spec.model for spec in FMUS}


def _model_class(model: str):
    from fmus.standalone import SPECS

    return next(spec for spec in SPECS if spec.model == model).python_class()


def fmu_page(model: str) -> str:
    """One FMU's variables, from the model description its Var records write (the XML both
    flavours ship, so the page says what a tool importing the FMU sees)."""
    from fmus.model_description import model_description

    root = model_description(_model_class(model))
    units = {t.get("name"): t[0].get("unit") for t in root.iter("SimpleType")
             if len(t) and t[0].get("unit")}
    flavours = ["standalone C (`fmus/build/standalone/`: linux64, win64, darwin64)"]
    if model in _python_models():
        flavours.insert(0, "Python (`fmus/build/`: linux64)")
    start, stop, step = (root.find("DefaultExperiment").get(k)
                         for k in ("startTime", "stopTime", "stepSize"))
    parts = [_cell(root.get("description")), "",
             f"- interface: FMI {root.get('fmiVersion')} "
             + ("Co-Simulation and Model Exchange (standalone C)"
                if root.find("ModelExchange") is not None else "Co-Simulation"),
             f"- flavours and platforms: {'; '.join(flavours)}",
             f"- default experiment: {start} to {stop} s, step {step} s",
             f"- version {root.get('version')}, licence {root.get('license')}", "",
             "| variable | causality | variability | type | unit | start | min | max | description |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for v in root.iter("ScalarVariable"):
        t = v[0]
        unit = t.get("unit") or units.get(t.get("declaredType"), "")
        cells = [f"`{v.get('name')}`", v.get("causality"), v.get("variability"), t.tag, unit,
                 t.get("start", ""), t.get("min", ""), t.get("max", ""),
                 _cell(v.get("description", ""))]
        parts.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(parts) + "\n"


GENERATORS = {"cli": cli_reference, "file-format": file_format_reference,
              "changelog": changelog}
GENERATORS.update({f"fmu-{m}": (lambda m=m: fmu_page(m)) for m in _standalone_models()})


def on_page_markdown(markdown: str, page, config, files) -> str:
    def generated(match: re.Match) -> str:
        name = match.group(1)
        if name not in GENERATORS:
            raise ValueError(f"{page.file.src_path}: no generator for marker {name!r}; "
                             f"known: {sorted(GENERATORS)}")
        return GENERATORS[name]()

    return MARKER.sub(generated, markdown)
