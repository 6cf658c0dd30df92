"""The documentation site builds in mkdocs' strict mode (a broken link, a page missing from
the nav or any warning fails), its generated pages hold what the code says, and no file
outside tests/ cites a document outside the repository."""
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: quiet mkdocs' notice about its next major version (it is no warning of this build)
ENV = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}


def _build(config: Path, site: Path) -> subprocess.CompletedProcess:
    # not --quiet: it hides the warnings from strict mode's count, and a broken link passes
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "--config-file", str(config), "--site-dir", str(site)],
                          capture_output=True, text=True, env=ENV, timeout=120)


def _copy_project_docs(tmp_path: Path) -> Path:
    """mkdocs.yml, docs/ and the files the hooks read, in a folder of their own."""
    for name in ("mkdocs.yml", "CHANGELOG.md"):
        shutil.copy(ROOT / name, tmp_path / name)
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    return tmp_path / "mkdocs.yml"


@pytest.mark.slow
def test_site_builds_strictly_with_the_generated_pages(tmp_path):
    from harness.cli import parser
    from harness.experiment.schema import CampaignFile

    result = _build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert result.returncode == 0, result.stdout + result.stderr
    cli = (tmp_path / "site" / "cli.html").read_text(encoding="utf-8")
    sub = next(a for a in parser()._actions if hasattr(a, "choices") and
               isinstance(a.choices, dict))
    for name in sub.choices:
        assert f"afcafl {name}" in cli, name
    assert "--initial-passes" in cli and str(ROOT) not in cli
    fmt = (tmp_path / "site" / "file-format.html").read_text(encoding="utf-8")
    for key in CampaignFile.model_fields:
        assert f"<code>{key}</code>" in fmt, key
    assert "<!-- generated:" not in cli + fmt
    from fmus.model_description import model_description
    from fmus.standalone import SPECS
    for spec in SPECS:   # every FMU has its page, listing every variable it declares
        page = (tmp_path / "site" / "fmu" / f"{spec.model}.html").read_text(encoding="utf-8")
        for v in model_description(spec.python_class()).iter("ScalarVariable"):
            assert f"<code>{v.get('name')}</code>" in page, (spec.model, v.get("name"))


@pytest.mark.slow
def test_a_broken_link_fails_the_build(tmp_path):
    config = _copy_project_docs(tmp_path)
    page = tmp_path / "docs" / "getting-started.md"
    page.write_text(page.read_text(encoding="utf-8") + "\n[gone](no-such-page.md)\n",
                    encoding="utf-8")
    result = _build(config, tmp_path / "site")
    assert result.returncode != 0
    assert "no-such-page.md" in result.stdout + result.stderr


@pytest.mark.slow
def test_an_unknown_generated_marker_fails_the_build(tmp_path):
    config = _copy_project_docs(tmp_path)
    page = tmp_path / "docs" / "cli.md"
    page.write_text("# x\n\n<!-- generated: nothing-like-this -->\n", encoding="utf-8")
    result = _build(config, tmp_path / "site")
    assert result.returncode != 0
    assert "nothing-like-this" in result.stdout + result.stderr


def test_no_file_outside_tests_cites_a_document_outside_the_repository():
    cited = re.compile(r"\bSPEC\b(?!S)|/work/")
    sources = [p for pkg in ("plant", "controller", "fmus", "harness")
               for p in (ROOT / pkg).rglob("*")
               if p.suffix in {".py", ".toml", ".c", ".h", ".md"} and "build" not in p.parts]
    files = [*(ROOT / "docs").glob("*.md"), ROOT / "README.md", ROOT / "CHANGELOG.md",
             ROOT / "mkdocs.yml", ROOT / "Makefile", *sources]
    offenders = [f"{p.relative_to(ROOT)}:{i}" for p in files
                 for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
                 if cited.search(line)]
    assert not offenders, offenders


def _hooks():
    import importlib.util
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_benchmark_figures_come_from_bench_json_with_where_and_when(tmp_path):
    from harness.studies import bench

    hooks, path = _hooks(), tmp_path / "results" / "bench.json"
    hooks.ROOT = tmp_path  # the page names the file relative to the checkout
    absent = hooks.bench_figures(path)
    assert "results/bench.json` is not there" in absent and "afcafl bench" in absent
    bench.write_json({"us_per_step_x": 12.345678, "setup_ms": {"python": 3.5},
                      "spread": {"us_per_step_x": [11.0, 14.5]}}, path)
    page = hooks.bench_figures(path)
    machine = json.loads(path.read_text())["machine"]
    assert machine["measured_at"] in page and machine["cpu"] in page
    rows = {cells[0]: cells[1:] for r in page.splitlines() if r.startswith("| `")
            for cells in [[c.strip() for c in r.strip("|").split("|")]]}
    assert rows == {"`us_per_step_x`": ["12.35", "[11, 14.5]"],
                    "`setup_ms.python`": ["3.5", ""]}


def test_campaign_tables_say_how_to_make_them_when_there_is_no_summary(tmp_path):
    hooks = _hooks()
    hooks.ROOT = tmp_path
    for generator in (hooks.campaign_results, hooks.loop_analysis, hooks.conditions_study):
        text = generator(tmp_path / "results" / "paper" / "summary.json")
        assert "is not there" in text and "make run" in text


#: how a figure measured on one machine was typed into a page (what the docs wrote before
#: their figures came from the files the programs write): "(measured: 3e-4 ...)",
#: "Measured (tests/...)", "82 s here", "11 min here", "on this shared machine"
TYPED_MEASUREMENT = re.compile(r"\bmeasured:|\bMeasured \(|\b\d+(\.\d+)? ?(s|min|ms) here\b"
                               r"|\bon this (shared )?machine\b")


def test_no_page_types_a_measurement():
    """A measured figure comes from a file a program writes (a docs/hooks.py marker) or is
    replaced by the bound a test holds; the idioms a typed one came in are not in any page."""
    pages = [*(ROOT / "docs").rglob("*.md"), ROOT / "README.md"]
    offenders = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}" for p in pages
                 for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
                 if TYPED_MEASUREMENT.search(line)]
    assert not offenders, offenders


def test_the_campaign_header_says_how_long_its_runs_took(tmp_path):
    hooks = _hooks()
    hooks.ROOT = tmp_path
    path = tmp_path / "results" / "paper" / "summary.json"
    path.parent.mkdir(parents=True)
    machine = {"measured_at": "2026-01-02T03:04:05+00:00", "cpu": "a CPU", "cores": 2,
               "system": "Linux", "python": "3.11.2"}
    path.write_text(json.dumps({"runs": [], "wall_s": 61.7, "workers": 2,
                                "machine": machine}))
    page = hooks.campaign_results(path)
    assert "0 runs of afcafl ? (62 s of runs on 2 workers)" in page
    assert machine["measured_at"] in page and "a CPU (2 cores)" in page
