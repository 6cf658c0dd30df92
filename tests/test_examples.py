"""The shell and Python examples of README.md and docs/*.md run, so that an example that
stops working fails the suite.

Every fenced block whose info string is a shell (``sh``, ``bash``, ``shell``) or Python
(``python``, ``py``) is an example; it runs as written (bash -e, or this interpreter) in a
folder of its own that sees the checkout (its top-level entries linked in, ``results/``
not: what an example writes stays in the test's folder). A block that cannot run in a test
carries its reason on the line before it, visible in the page's source::

    <!-- example not run: the whole paper campaign (minutes) -->

and is reported as skipped with that reason (``pytest -rs``); any other directive there
fails. Our own collector rather than a plugin: pytest-examples checks Python only and
formats the code, phmdoctest Python sessions only, and neither runs shell blocks, which are
most of the examples here.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LANGUAGES = {"sh": "shell", "bash": "shell", "shell": "shell", "python": "python",
             "py": "python"}
FENCE = re.compile(r"^```(\S*)[^\n]*$")
DIRECTIVE = re.compile(r"^<!--\s*example\b(.*?)-->\s*$")
NOT_RUN = re.compile(r"^\s*not run:\s*(\S.*?)\s*$")
#: one example at most this long (the slowest, a short scenario, runs in a few seconds)
TIMEOUT_S = 300
#: what the folder of a run does not link in from the checkout (it writes its own results)
NOT_LINKED = {"results", "site", ".git"}


@dataclass(frozen=True)
class Example:
    page: str          # repository path
    line: int          # of the opening fence
    language: str      # shell | python
    code: str
    not_run: Optional[str] = None  # the reason it is not run

    @property
    def id(self) -> str:
        return f"{self.page}:{self.line}"


def examples(path: Path, root: Path = ROOT) -> List[Example]:
    """The examples of one Markdown page; ValueError for a malformed directive or an
    unclosed fence."""
    lines = path.read_text(encoding="utf-8").splitlines()
    page = path.relative_to(root).as_posix()
    out, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, info = i, m.group(1).lower()
        end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"), None)
        if end is None:
            raise ValueError(f"{page}:{start + 1}: the fence is never closed")
        i = end + 1
        if info not in LANGUAGES:
            continue
        reason = None
        d = DIRECTIVE.match(lines[start - 1].strip()) if start else None
        if d:
            r = NOT_RUN.match(d.group(1))
            if not r:
                raise ValueError(f"{page}:{start}: write '<!-- example not run: REASON -->', "
                                 f"not {lines[start - 1].strip()!r}")
            reason = r.group(1)
        out.append(Example(page, start + 1, LANGUAGES[info],
                           "\n".join(lines[start + 1:end]) + "\n", reason))
    return out


def run(example: Example, folder: Path, root: Path = ROOT) -> subprocess.CompletedProcess:
    """Run an example in ``folder``, which sees the checkout's top-level entries."""
    for entry in root.iterdir():
        if entry.name not in NOT_LINKED and not (folder / entry.name).exists():
            (folder / entry.name).symlink_to(entry)
    cmd = (["bash", "-e", "-o", "pipefail", "-c", example.code] if example.language == "shell"
           else [sys.executable, "-c", example.code])
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run(cmd, cwd=folder, capture_output=True, text=True, env=env,
                          timeout=TIMEOUT_S)


ALL = [e for page in PAGES for e in examples(page)]


def test_the_pages_have_examples():
    assert {e.page for e in ALL} >= {"README.md", "docs/getting-started.md"}
    assert sum(e.not_run is None for e in ALL) >= 5


@pytest.mark.slow
@pytest.mark.parametrize("example", [
    pytest.param(e, id=e.id, marks=[pytest.mark.skip(reason=e.not_run)] if e.not_run else [])
    for e in ALL])
def test_example_runs(example, tmp_path):
    result = run(example, tmp_path)
    assert result.returncode == 0, (
        f"{example.id} failed ({result.returncode}):\n{example.code}\n--- stdout\n"
        f"{result.stdout[-3000:]}\n--- stderr\n{result.stderr[-3000:]}")


# --- the collector and the runner themselves ----------------------------------------------

def _page(tmp_path: Path, text: str) -> Path:
    (tmp_path / "docs").mkdir(exist_ok=True)
    page = tmp_path / "docs" / "page.md"
    page.write_text(text, encoding="utf-8")
    return page


def test_a_failing_example_fails(tmp_path):
    page = _page(tmp_path, "x\n\n```sh\ntrue\nfalse\necho never\n```\n\n"
                           "```python\nraise SystemExit(3)\n```\n")
    shell, python = examples(page, tmp_path)
    (tmp_path / "run").mkdir()
    assert run(shell, tmp_path / "run", tmp_path).returncode != 0
    assert "never" not in run(shell, tmp_path / "run", tmp_path).stdout
    assert run(python, tmp_path / "run", tmp_path).returncode == 3


def test_blocks_that_are_no_examples_and_the_not_run_directive(tmp_path):
    page = _page(tmp_path, "```text\nls\n```\n\n```mermaid\ngraph\n```\n\n"
                           "<!-- example not run: it takes an hour -->\n```sh\nsleep 3600\n```\n"
                           "```bash\necho ok\n```\n")
    got = examples(page, tmp_path)
    assert [(e.line, e.not_run) for e in got] == [(10, "it takes an hour"), (13, None)]
    (tmp_path / "run").mkdir()
    assert run(got[1], tmp_path / "run", tmp_path).stdout == "ok\n"


def test_a_malformed_directive_or_fence_is_refused(tmp_path):
    page = _page(tmp_path, "<!-- example skip -->\n```sh\ntrue\n```\n")
    with pytest.raises(ValueError, match="example not run: REASON"):
        examples(page, tmp_path)
    page = _page(tmp_path, "```sh\ntrue\n")
    with pytest.raises(ValueError, match="never closed"):
        examples(page, tmp_path)
