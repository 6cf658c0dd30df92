"""What the conformance checks share: their result (Check) and the native C host
(native/fmu_host.c): built, given an extracted FMU, run in a clean environment."""
from __future__ import annotations

import os
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Dict

import fmpy

HOST_SOURCE = Path(__file__).resolve().parent / "native" / "fmu_host.c"


@dataclass
class Check:
    fmu: str
    name: str
    passed: bool
    detail: str = ""
    skipped: bool = False

    def line(self) -> str:
        mark = "skip" if self.skipped else "pass" if self.passed else "FAIL"
        return f"[{mark}] {self.fmu}: {self.name}" + (f": {self.detail}" if self.detail else "")


def is_python_fmu(path: Path) -> bool:
    """A Python FMU (it records its interpreter in resources/python.txt); else a standalone
    one (plain C: the checks of the interpreter do not apply)."""
    with zipfile.ZipFile(path) as z:
        return "resources/python.txt" in z.namelist()


def build_host(out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / "fmu_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["cc", "-O1", "-Wall", f"-I{headers}", str(HOST_SOURCE), "-o", str(exe),
                    "-ldl", "-lpthread"], check=True, capture_output=True, text=True)
    return exe


def extract(path: Path, into: Path) -> Path:
    folder = into / path.stem
    with zipfile.ZipFile(path) as z:
        z.extractall(folder)
    return folder


def host_env() -> Dict[str, str]:
    """The environment of a native host: this one without what points a process at this
    Python (PYTHON*, VIRTUAL_ENV) or puts libraries into it (LD_PRELOAD)."""
    return {k: v for k, v in os.environ.items()
            if not k.startswith(("PYTHON", "LD_PRELOAD", "VIRTUAL_ENV"))}


def run_host(exe: Path, folder: Path, model: str, guid: str, vr: int, scenario: str, *settings):
    """Run the native host; ``settings`` as its "S<vr>=text" / "I<vr>=number" arguments."""
    p = subprocess.run([str(exe), str(folder), model, guid, str(vr), scenario, *settings],
                       capture_output=True, text=True, timeout=300, env=host_env())
    values = {}
    for line in p.stdout.splitlines():
        key, _, rest = line.partition(" ")
        values.setdefault(key, rest)
    return p, values


def point_python_at(folder: Path, python: Path) -> None:
    """Make an extracted FMU record another interpreter (resources/python.txt)."""
    record = folder / "resources" / "python.txt"
    lines = [f"executable={python}" if line.startswith("executable=") else line
             for line in record.read_text().splitlines()]
    record.write_text("\n".join(lines) + "\n")
