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
    flavours ship, so the page says what a tool importing the FMU sees), read by the same
    code as the page inside the FMU (fmus/documentation.py), with its equations in short."""
    from fmus import documentation
    from fmus.build import PLATFORM
    from fmus.model_description import model_description
    from fmus.platforms import FMI3_PLATFORMS, PLATFORM_NAMES

    root = model_description(_model_class(model))
    flavours = [f"standalone C (`fmus/build/standalone/`: {', '.join(PLATFORM_NAMES)})",
                f"FMI 3.0 of the standalone C (`fmus/build/fmi3/`: "
                f"{', '.join(p.name for p in FMI3_PLATFORMS)})"]
    if model in _python_models():
        flavours.insert(0, f"Python (`fmus/build/`: {PLATFORM})")
    start, stop, step = (root.find("DefaultExperiment").get(k)
                         for k in ("startTime", "stopTime", "stepSize"))
    parts = [_cell(root.get("description")), "",
             f"- interfaces: {', '.join(documentation.interfaces(root))}",
             "- FMI versions: 2.0 (the flavours below but the last) and 3.0 (its vectors "
             "are arrays, its choices enumerations; `afcafl run --fmus fmi3` runs it)",
             f"- flavours and platforms: {'; '.join(flavours)}",
             f"- default experiment: {start} to {stop} s, step {step} s",
             f"- version {root.get('version')}, licence {root.get('license')}", "",
             "Each FMU carries this page as `documentation/index.html`, with the platforms "
             "its zip holds.", "",
             "## Equations in short", "",
             *(f"- {_cell(line)}" for line in documentation.EQUATIONS[model]), "",
             "## Variables", "",
             "| variable | causality | variability | type | unit | start | min | max | description |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for v in documentation.variables(root):
        cells = [f"`{v.name}`", v.causality, v.variability, v.type, v.unit, v.start, v.min,
                 v.max, _cell(v.description)]
        parts.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(parts) + "\n"


# --- figures the programs write: never typed into a page --------------------------------

SUMMARY_JSON = ROOT / "results" / "paper" / "summary.json"   # afcafl campaign (make run)
BENCH_JSON = ROOT / "results" / "bench.json"                 # afcafl bench (make bench)


def _absent(path: Path, how: str) -> str:
    return (f'!!! note "Not measured in this checkout"\n    `{path.relative_to(ROOT)}` is not '
            f"there: `{how}` writes it on your machine, then `make docs` puts its figures "
            "here.\n")


def _measured(doc: dict, path: Path, what: str) -> str:
    """Where and when the figures of ``doc`` were measured (its ``machine`` record)."""
    m = doc.get("machine")
    where = (f"on {m['measured_at']}, {m['cpu']} ({m['cores']} cores), {m['system']}, "
             f"Python {m['python']}" if m else "(machine and date not recorded: a file "
             "from before they were)")
    return f"{what} from `{path.relative_to(ROOT)}`, measured {where}."


def _summary(path: Path):
    import json
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else None


def campaign_results(path: Path = SUMMARY_JSON) -> str:
    """Tables 2 and 3 of the campaign beside the paper's, as the report writes them."""
    summary = _summary(path)
    if summary is None:
        return _absent(path, "make run")
    from harness.studies import report

    runs = summary["runs"]
    version = summary.get("versions", {}).get("afcafl", "?")
    took = (f" ({summary['wall_s']:.0f} s of runs on {summary['workers']} workers)"
            if "wall_s" in summary and "workers" in summary else "")
    lines = [_measured(summary, path, f"{len(runs)} runs of afcafl {version}{took}")]
    lines += report._table2(runs) + report._table3(runs)
    return "\n".join(lines).replace("\n## ", "\n### ") + "\n"


def loop_analysis(path: Path = SUMMARY_JSON) -> str:
    """The campaign's loop analysis and each run's prediction beside what it did."""
    summary = _summary(path)
    if summary is None:
        return _absent(path, "make run")
    from harness.studies import report

    lines = [_measured(summary, path, "The loop analysis")]
    lines += report._analysis_section(summary.get("analysis", {}), summary["runs"])[3:]
    return "\n".join(lines) + "\n"


def conditions_study(path: Path = SUMMARY_JSON) -> str:
    """The paper-conditions study's nearest combinations, as the campaign report has them."""
    summary = _summary(path)
    if summary is None:
        return _absent(path, "make run")
    from harness.studies import conditions

    lines = conditions.report_lines(summary.get("conditions"))[2:]
    return "\n".join([_measured(summary, path, "The ranking"), "", *lines]) + "\n"


def _leaves(doc, prefix=""):
    """(dotted name, number) of every number in a bench.json document."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, f"{prefix}{k}.")
    elif isinstance(doc, (int, float)) and not isinstance(doc, bool):
        yield prefix[:-1], doc


def bench_figures(path: Path = BENCH_JSON) -> str:
    """Every figure of bench.json: its median and, where recorded, its spread."""
    doc = _summary(path)
    if doc is None:
        return _absent(path, "afcafl bench")
    spread = doc.get("spread", {})
    rows = ["| figure (unit in the name) | median | [min, max] over the repeats |",
            "| --- | --- | --- |"]
    for key, value in doc.items():
        if key in ("spread", "machine"):
            continue
        for name, x in _leaves({key: value}):
            lo_hi = spread.get(name)
            rows.append(f"| `{name}` | {x:.4g} | "
                        f"{'' if not lo_hi else f'[{lo_hi[0]:.4g}, {lo_hi[1]:.4g}]'} |")
    return "\n".join([_measured(doc, path, "Figures"), "", *rows]) + "\n"


GENERATORS = {"cli": cli_reference, "file-format": file_format_reference,
              "changelog": changelog, "campaign-results": campaign_results,
              "loop-analysis": loop_analysis, "conditions-study": conditions_study,
              "bench-figures": bench_figures}
GENERATORS.update({f"fmu-{m}": (lambda m=m: fmu_page(m)) for m in _standalone_models()})


def on_page_markdown(markdown: str, page, config, files) -> str:
    def generated(match: re.Match) -> str:
        name = match.group(1)
        if name not in GENERATORS:
            raise ValueError(f"{page.file.src_path}: no generator for marker {name!r}; "
                             f"known: {sorted(GENERATORS)}")
        return GENERATORS[name]()

    return MARKER.sub(generated, markdown)
