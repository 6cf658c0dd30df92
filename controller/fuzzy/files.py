"""Fuzzy system files by their suffix: ``.fis`` (MATLAB, fis.py), anything else JSON
(system.py). The one place that knows both, so that neither format imports the other."""
from __future__ import annotations

from pathlib import Path

from .fis import read_fis, write_fis
from .system import FuzzySystem, read_json, write_json


def save_system(system: FuzzySystem, path) -> None:
    """Write ``system`` to ``path``: JSON, or MATLAB .fis when the name ends in '.fis'."""
    (write_fis if Path(path).suffix.lower() == ".fis" else write_json)(system, Path(path))


def load_system(path) -> FuzzySystem:
    """Read a system from a JSON file (or a MATLAB .fis file, by its suffix).

    Every problem raises FuzzyFileError whose message starts with the path."""
    return (read_fis if Path(path).suffix.lower() == ".fis" else read_json)(Path(path))
