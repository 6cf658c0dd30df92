"""The controller modes as data: the one table the law, the controller FMU's ``mode``
parameter, the loop analysis, the report, the CLI help and the tests read.

Adding a mode is one entry here plus its law (``controller/law.py`` dispatches on the
entry's ``estimator`` and ``compensates``; a law that is neither needs a branch there).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Dict, Tuple


@dataclass(frozen=True)
class ModeSpec:
    value: int           # the FMU parameter ``mode`` (1..n, the order of MODES)
    label: str           # in scenario files, the CLI, summary.json
    description: str
    estimator: str       # the IN it uses: "diagonal" / "full" (fuzzy systems), "model" (H(q))
    compensates: bool    # AFC on (Ia = Ic + Td*/Kt); off for the PD baseline (Ia = Ic)
    prediction: str      # the analysis' rule: "pd" (sampled PD loop gain H^-1 IN) or "afc"
                         # (spectral radius of I - H^-1 IN when sampled, stable when solved)
    title: str           # in tables and plot legends
    colors: Tuple[Tuple[str, str], ...]  # coupling -> matplotlib colour

    def color(self, coupling: str) -> str:
        return dict(self.colors).get(coupling, self.colors[0][1])


MODES: Tuple[ModeSpec, ...] = (
    ModeSpec(1, "pd", "RMAC-PD baseline: Ia = IN qdd_ref / Kt, diagonal fuzzy IN, AFC off",
             "diagonal", False, "pd", "PD baseline", (("loose", "C1"), ("strong", "C5"))),
    ModeSpec(2, "afcafl", "AFCAFL as in the paper: AFC with the diagonal fuzzy IN",
             "diagonal", True, "afc", "AFCAFL diagonal IN", (("strong", "C0"), ("loose", "C3"))),
    ModeSpec(3, "afcafl_full", "AFCAFL with the full symmetric fuzzy IN (stable when sampled)",
             "full", True, "afc", "AFCAFL full IN", (("loose", "C2"), ("strong", "C8"))),
    ModeSpec(4, "afc_model", "AFC with the model IN = H(q) (perfect estimator, needs the masses)",
             "model", True, "afc", "AFC model IN", (("loose", "C4"), ("strong", "C9"))),
)
assert [m.value for m in MODES] == list(range(1, len(MODES) + 1))
BY_LABEL: Dict[str, ModeSpec] = {m.label: m for m in MODES}

#: the modes as an IntEnum (Mode.PD == 1 ...), its members named after the labels
Mode = IntEnum("Mode", [(m.label.upper(), m.value) for m in MODES], module=__name__)
Mode.spec = property(lambda self: MODES[self.value - 1])
Mode.label = property(lambda self: self.spec.label)
Mode.description = property(lambda self: self.spec.description)


def _from_label(cls, label: str) -> "Mode":
    if label not in BY_LABEL:
        raise ValueError(f"unknown controller {label!r}; choose one of {list(BY_LABEL)}")
    return cls(BY_LABEL[label].value)


Mode.from_label = classmethod(_from_label)


def legend() -> str:
    """'pd, afcafl, ...' for help texts."""
    return ", ".join(m.label for m in MODES)
