"""The Mamdani semantics of system.py written plainly in numpy: the definition the tests hold
the compiled evaluator to, beside skfuzzy itself. A few hundred microseconds a call (the
kernel: about 2); not shipped in the FMUs (fmus/build.py NOT_SHIPPED).

Clip each input to its universe and interpolate its memberships; a rule fires min(AND) times
its weight; a term's cut is the max over its rules; each output universe is upsampled at the
crossings of its cut terms, aggregated by max(min(cut, term)) and defuzzified by the
trapezoid centroid with the area floored at machine epsilon; an output no rule reaches reads
the midpoint of its range.
"""
from __future__ import annotations

from typing import Dict, List, Sequence

import numpy as np

from .system import FuzzySystem, crisp_inputs, validate


def _crossings(grid: np.ndarray, mf: np.ndarray, cut: float) -> np.ndarray:
    """Where the sampled term, linear between samples, crosses the level ``cut``."""
    d = mf - cut
    i = np.flatnonzero(d[:-1] * d[1:] < 0)
    slope = (mf[i + 1] - mf[i]) / (grid[i + 1] - grid[i])  # numpy.interp's, cell by cell
    return grid[i] + (cut - mf[i]) / slope


class NumpyDefinition:
    """``system`` evaluated by the definition (see the module)."""

    def __init__(self, system: FuzzySystem):
        validate(system)
        self.system = system
        # each variable's universe and its terms sampled on it, once (the same arrays every
        # evaluation would make again: a system is immutable)
        self._inputs = [(v, v.universe, [(t.name, t.sample(v.universe)) for t in v.terms])
                        for v in system.inputs]
        self._outputs = [(v, v.universe, [(t.name, t.sample(v.universe)) for t in v.terms])
                         for v in system.outputs]

    def cuts(self, x: Sequence[float]) -> List[Dict[str, float]]:
        """Per output, each term's cut at x (terms no rule reaches are left out)."""
        x = crisp_inputs(x, len(self.system.inputs))
        degrees = [{name: float(np.interp(min(max(xi, v.lo), v.hi), universe, mf))
                    for name, mf in terms}
                   for (v, universe, terms), xi in zip(self._inputs, x)]
        cuts: List[Dict[str, float]] = [{} for _ in self.system.outputs]
        for rule in self.system.rules:
            fire = min(d[t] for d, t in zip(degrees, rule.antecedent) if t is not None)
            for o, term in enumerate(rule.consequent):
                if term is not None:
                    cuts[o][term] = max(cuts[o].get(term, 0.0), fire * rule.weight)
        return cuts

    def evaluate(self, x: Sequence[float]) -> tuple:
        out = []
        for (var, grid, sampled), cut in zip(self._outputs, self.cuts(x)):
            terms = [(mf, cut[name]) for name, mf in sampled if cut.get(name, 0) > 0]
            if not terms:
                out.append(0.5 * (var.lo + var.hi))
                continue
            u = np.unique(np.concatenate([grid] + [_crossings(grid, m, c) for m, c in terms]))
            agg = np.max([np.minimum(c, np.interp(u, grid, m)) for m, c in terms], axis=0)
            h = np.diff(u)
            area = np.sum(h * (agg[:-1] + agg[1:])) / 2
            moment = np.sum(h * (agg[:-1] * (2 * u[:-1] + u[1:])
                                 + agg[1:] * (u[:-1] + 2 * u[1:]))) / 6
            out.append(float(moment / max(area, np.finfo(float).eps)))
        return tuple(out)

    def inactive_outputs(self, x: Sequence[float]) -> tuple:
        """The outputs no rule reaches at x (they read the midpoint of their range)."""
        return tuple(v.name for v, cut in zip(self.system.outputs, self.cuts(x))
                     if not any(c > 0 for c in cut.values()))

    def __call__(self, x: Sequence[float]) -> np.ndarray:
        return np.array(self.evaluate(x))

    def __reduce__(self):
        return (NumpyDefinition, (self.system,))

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self
