"""The variable declarations of the project's FMUs, as plain data.

A model declares its variables as ``Var`` records (an Integer parameter's meaning as
``Choices``). From that tuple alone follow, here: the value references (``layout``: each type
numbered from 0 in declaration order, a vector taking consecutive ones), the access mask of
each variable (the bits of the native layer, ``FMI_*`` in native/fmi2_layer.h) and the declared
bounds the layer enforces at every set (``bound_tables``). Units and declared types are the
names the model description writes (fmus/model_description.py); the runtime is
fmus/model.py.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Iterable, Optional, Tuple

import numpy as np

# Settable masks (bits of the native layer's access masks, FMI_SET_* in native/fmi2_layer.h):
# instantiated, initialization, stepping.
SET_INSTANTIATED, SET_INIT, SET_STEP = 1, 2, 4
# two more bits (FMI_IS_INPUT, FMI_NO_FEEDTHROUGH): an input, and a value that does not
# depend on the inputs while stepping (so reading it needs no refresh after an input change)
IS_INPUT, NO_FEEDTHROUGH = 8, 16
# and FMI_FINITE: the layer refuses a set of NaN or an infinity
FINITE = 32
#: no declared bound (the layer's tables have one for every variable)
REAL_UNBOUNDED = (-math.inf, math.inf)
INT_UNBOUNDED = (-2 ** 31, 2 ** 31 - 1)

#: Units as exponents of the SI base units (FMI 2.0 BaseUnit attributes).
UNITS: Dict[str, Dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m2": {"m": 2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "A": {"A": 1},
    "A/s": {"A": 1, "s": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "N/m": {"kg": 1, "s": -2},
}

#: Declared Real types: name -> (quantity, unit).
REAL_TYPES: Dict[str, Tuple[str, str]] = {
    "Time": ("Time", "s"),
    "Length": ("Length", "m"),
    "Area": ("Area", "m2"),
    "Velocity": ("Velocity", "m/s"),
    "Acceleration": ("Acceleration", "m/s2"),
    "Angle": ("Angle", "rad"),
    "AngularVelocity": ("AngularVelocity", "rad/s"),
    "AngularAcceleration": ("AngularAcceleration", "rad/s2"),
    "Mass": ("Mass", "kg"),
    "Inertia": ("MomentOfInertia", "kg.m2"),
    "Current": ("ElectricCurrent", "A"),
    "CurrentRate": ("ElectricCurrentRate", "A/s"),
    "Force": ("Force", "N"),
    "Torque": ("Torque", "N.m"),
    "TorqueConstant": ("TorqueConstant", "N.m/A"),
    "Gain": ("Gain", "1"),
    "StiffnessGain": ("ProportionalGain", "1/s2"),
    "DampingGain": ("DerivativeGain", "1/s"),
    "Frequency": ("Frequency", "1/s"),
    "Stiffness": ("TranslationalSpringConstant", "N/m"),
}

#: the buffer of each variable type (each type has value references of its own)
KINDS = {"Real": "real", "Integer": "int", "String": "str", "Boolean": "bool"}


@dataclass(frozen=True)
class Choices:
    """The meaning of an Integer parameter's values 1..n: items are (name, description).

    Integers rather than FMI Enumerations because several importers (libcosim among them)
    ignore Enumeration variables; the values and their meaning go into the description."""

    name: str
    items: Tuple[Tuple[str, str], ...]
    description: str = ""

    def value(self, item: str) -> int:
        return [n for n, _ in self.items].index(item) + 1

    def item(self, value: int) -> str:
        return self.items[value - 1][0]

    def legend(self) -> str:
        return ", ".join(f"{i} = {n}" for i, (n, _) in enumerate(self.items, start=1))


@dataclass(frozen=True)
class Var:
    """One variable or a vector of them (``size`` > 1 gives ``name[1]`` .. ``name[size]``).

    ``depends_on`` (outputs): the inputs it depends on directly while stepping;
    ``init_depends_on``: the inputs and exact parameters it depends on in initialization.
    With ``elementwise`` a vector output depends on the same element of each vector named.
    """

    name: str
    causality: str
    description: str
    type: str = "Real"           # Real, Integer, String, Boolean
    declared_type: Optional[str] = None
    start: object = None
    size: int = 1
    variability: Optional[str] = None
    initial: Optional[str] = None
    min: Optional[float] = None
    max: Optional[float] = None
    depends_on: Tuple[str, ...] = ()
    init_depends_on: Tuple[str, ...] = ()
    elementwise: bool = False
    choices: Optional["Choices"] = None  # Integer parameters: what each value means
    #: Reals: a set of NaN or an infinity is refused; by default every Real parameter and
    #: input must be finite (False declares one that may not be)
    finite: Optional[bool] = None

    @property
    def resolved_variability(self) -> str:
        if self.variability:
            return self.variability
        if self.causality in ("parameter", "calculatedParameter"):
            return "fixed"
        return "continuous" if self.type == "Real" else "discrete"

    @property
    def resolved_initial(self) -> Optional[str]:
        if self.initial:
            return self.initial
        if self.causality == "parameter":
            return "exact"
        if self.causality in ("output", "calculatedParameter", "local"):
            return "calculated"
        return None  # inputs: no initial attribute, a start value

    def element_names(self):
        if self.size == 1:
            return [self.name]
        if self.name.startswith("der(") and self.name.endswith(")"):  # der(x[1]) .. der(x[n])
            return [f"der({self.name[4:-1]}[{i}])" for i in range(1, self.size + 1)]
        return [f"{self.name}[{i}]" for i in range(1, self.size + 1)]

    def starts(self):
        s = self.start
        if self.size == 1:
            return [s]
        if isinstance(s, (tuple, list, np.ndarray)):
            if len(s) != self.size:
                raise ValueError(f"{self.name}: {self.size} start values needed, got {s!r}")
            return list(s)
        return [s] * self.size

    def resolved_starts(self):
        """``starts()`` with an Integer's choice names as their values (what the buffers and
        the model description hold)."""
        if self.choices is None:
            return self.starts()
        return [self.choices.value(x) if isinstance(x, str) else x for x in self.starts()]

    @property
    def buffer(self) -> str:
        return KINDS[self.type]

    @property
    def must_be_finite(self) -> bool:
        if self.finite is not None:
            return self.finite and self.type == "Real"
        return self.type == "Real" and self.causality in ("parameter", "input")

    def bounds(self) -> Tuple[Optional[float], Optional[float]]:
        """The declared (min, max), None where there is none: the model description's
        attributes, and what the layer enforces at every set (an Integer with choices:
        1..n)."""
        return (1, len(self.choices.items)) if self.choices else (self.min, self.max)

    def set_mask(self) -> int:
        """When the variable may be set, plus the IS_INPUT / NO_FEEDTHROUGH / FINITE facts."""
        finite = FINITE if self.must_be_finite else 0
        if self.causality == "input":
            return SET_INSTANTIATED | SET_INIT | SET_STEP | IS_INPUT | NO_FEEDTHROUGH | finite
        if self.causality == "parameter":
            mask = SET_INSTANTIATED | SET_INIT | NO_FEEDTHROUGH | finite
            return mask | SET_STEP if self.resolved_variability == "tunable" else mask
        if self.causality == "output" and not self.depends_on:
            return NO_FEEDTHROUGH  # the ModelStructure says: no input reaches it directly
        return 0


@dataclass
class Slot:
    """Where a (vector) variable lives: its buffer and value references."""

    var: Var
    kind: str         # real / int / str / bool
    first: int        # first value reference of the (vector) variable
    indices: slice    # into the buffer (real / int kinds)


def _check_starts_in_bounds(v: Var) -> None:
    """A start value outside the declared range could never be set back (a definition
    error)."""
    lo, hi = v.bounds()
    for name, x in zip(v.element_names(), v.resolved_starts()):
        if not isinstance(x, (int, float)) or isinstance(x, bool):
            continue
        if (lo is not None and x < lo) or (hi is not None and x > hi) or \
                (v.must_be_finite and not math.isfinite(x)):
            raise ValueError(f"{name}: start value {x!r} is outside its declared range "
                             f"[{lo}, {hi}]{' (finite)' if v.must_be_finite else ''}")


def layout(variables: Iterable[Var]) -> Tuple[Dict[str, Slot], Dict[str, int]]:
    """The slot of every variable by name, in declaration order, and the number of scalars
    of each buffer kind; ValueError for a definition error (a name declared twice, a start
    value outside its declared range)."""
    counts = dict.fromkeys(KINDS.values(), 0)
    slots: Dict[str, Slot] = {}
    for v in variables:
        if v.name in slots:
            raise ValueError(f"variable {v.name} declared twice")
        _check_starts_in_bounds(v)
        first = counts[v.buffer]
        counts[v.buffer] += v.size
        slots[v.name] = Slot(v, v.buffer, first, slice(first, first + v.size))
    return slots, counts


def bound_tables(slots: Dict[str, Slot], counts: Dict[str, int]):
    """(min, max) arrays by value reference of the Reals and of the Integers (the
    unbounded ends: REAL_UNBOUNDED, INT_UNBOUNDED)."""
    tables = {"real": (np.full(counts["real"], REAL_UNBOUNDED[0]),
                       np.full(counts["real"], REAL_UNBOUNDED[1])),
              "int": (np.full(counts["int"], INT_UNBOUNDED[0], dtype=np.int32),
                      np.full(counts["int"], INT_UNBOUNDED[1], dtype=np.int32))}
    for s in slots.values():
        if s.kind in tables:
            for table, bound in zip(tables[s.kind], s.var.bounds()):
                if bound is not None:
                    table[s.indices] = bound
    return tables["real"], tables["int"]
