"""Every package the project's code imports is declared in pyproject.toml: what a module
imports when it is loaded is a run-time dependency (a `pip install` without extras has it),
what a function imports where it is used is a run-time dependency or an extra's."""
import ast
import importlib.metadata
import re
import sys
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python 3.11 and later

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("plant", "controller", "harness", "fmus")
#: the tests' own modules that a command finds only in a checkout (bench's fuzzy reference)
CHECKOUT_ONLY = {"fuzzy_reference"}


def _name(requirement: str) -> str:
    return re.match(r"[A-Za-z0-9_.\-]+", requirement).group(0).lower().replace("_", "-")


def _imports():
    """{top-level module: (imported at module level?, files)} of the project's packages."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and not node.level:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    root = name.split(".")[0]
                    if root in sys.stdlib_module_names or root in PACKAGES:
                        continue
                    at_load, files = found.get(root, (False, set()))
                    found[root] = (at_load or node.col_offset == 0,
                                   files | {str(path.relative_to(ROOT))})
    return found


@pytest.mark.slow
def test_every_imported_package_is_declared():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime = {_name(r) for r in project["dependencies"]}
    extras = {_name(r) for reqs in project["optional-dependencies"].values() for r in reqs}
    distributions = importlib.metadata.packages_distributions()
    imports = _imports()
    assert {"numpy", "fmpy"} <= set(imports)  # the scan sees the project's imports
    undeclared = []
    for module, (at_load, files) in sorted(imports.items()):
        if module in CHECKOUT_ONLY:
            continue
        names = {d.lower().replace("_", "-") for d in distributions.get(module, [module])}
        allowed = runtime if at_load else runtime | extras
        if not names & allowed:
            where = "run-time dependencies" if at_load else "dependencies or extras"
            undeclared.append(f"{module} ({', '.join(sorted(files))}) is not in the {where}")
    assert undeclared == []
