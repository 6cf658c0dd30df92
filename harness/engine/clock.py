"""The clock of a fixed-step co-simulation: communication points counted in integers."""
from typing import NamedTuple


class Clock(NamedTuple):
    """Communication point number ``step`` of a fixed step ``h_s`` (s). (A NamedTuple: one
    is made at every communication point, and a tuple is the cheapest immutable record.)"""

    step: int
    h_s: float

    @property
    def t(self) -> float:
        return self.step * self.h_s
