"""The fuzzy evaluator: the C kernel (_kernel.c over controller/native/fuzzy_eval.c), built
by ``pip install`` with the package and shipped inside the FMUs.

``CompiledEvaluator`` packs a FuzzySystem into the kernel's tables (the sampled terms with
numpy.interp's slopes, the rules, each output term's positive support) and evaluates it in
C with the semantics of system.py, walking each upsampled output universe point by point.
The tests hold it to skfuzzy (tests/fuzzy_reference.py) and to the definition written
plainly in numpy (definition.py). About 2 us a call.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .system import FuzzyFileError, FuzzySystem, validate

try:
    from . import _kernel
except ImportError as e:  # a source tree without `pip install -e .`
    raise ImportError(f"controller.fuzzy._kernel is not built ({e}): install the package "
                      "(pip install -e ., which `make` does)") from None


class CompiledEvaluator:
    """``system`` evaluated by the C kernel; immutable, thread-safe, pickles as its system."""

    backend = "compiled"

    def __init__(self, system: FuzzySystem):
        validate(system)
        self.system = system
        ints, reals = _tables(system)
        self._kernel = _kernel.Kernel(ints, reals, system.input_names)
        #: crisp outputs (a tuple of floats, in the order of ``system.outputs``) for inputs x
        self.evaluate = self._kernel.evaluate

    def __call__(self, x: Sequence[float]) -> np.ndarray:
        return np.array(self.evaluate(x))

    def __reduce__(self):
        return (CompiledEvaluator, (self.system,))

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


def _slopes(grid: np.ndarray, mf: np.ndarray) -> np.ndarray:
    """numpy.interp's slope of each cell along the last axis of mf (0 after the last point)."""
    slope = np.zeros_like(mf)
    slope[..., :-1] = (mf[..., 1:] - mf[..., :-1]) / (grid[1:] - grid[:-1])
    return slope


def _tables(system: FuzzySystem) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's integer and real tables (layout in controller/native/fuzzy_eval.h)."""
    ins, outs, rules = system.inputs, system.outputs, system.rules
    ints = [len(ins), len(outs), len(rules)]
    reals: list[np.ndarray] = []
    for var in ins:
        ints += [var.points, len(var.terms)]
    for var in outs:
        ints += [var.points, len(var.terms)]
    for rule in rules:
        ints += [-1 if t is None else var.term_names.index(t)
                 for var, t in zip(ins, rule.antecedent)]
    for rule in rules:
        ints += [-1 if t is None else var.term_names.index(t)
                 for var, t in zip(outs, rule.consequent)]
    used = {(o, t) for rule in rules for o, t in enumerate(rule.consequent) if t is not None}
    for var in ins:
        grid = var.universe
        mf = np.array([t.sample(grid) for t in var.terms])            # (terms, points)
        reals += [grid, _slopes(grid, mf).T.ravel(), mf.T.ravel()]    # [point][term]
    reals.append(np.array([r.weight for r in rules], dtype=float))
    for o, var in enumerate(outs):
        grid = var.universe
        mf = np.array([t.sample(grid) for t in var.terms])            # [term][point]
        for term, m in zip(var.terms, mf):
            positive = np.flatnonzero(m > 0)
            if (o, term.name) not in used or not positive.size:
                ints += [-1, -1, -1]                                  # its cut is always 0
            else:
                ints += [int(positive[0]), unimodal_peak(m, var.name, term.name),
                         int(positive[-1])]
        reals += [grid, mf.ravel(), _slopes(grid, mf).ravel()]
    reals.append(np.array([0.5 * (v.lo + v.hi) for v in outs]))
    return np.array(ints, dtype=np.int64), np.concatenate(reals).astype(float)


def unimodal_peak(m: np.ndarray, output: str, term: str) -> int:
    """Index of the peak of a sampled output term, which must rise then fall (the crossing
    search relies on it: one crossing per edge)."""
    peak = int(np.argmax(m))
    if np.any(np.diff(m[:peak + 1]) < 0) or np.any(np.diff(m[peak:]) > 0):
        raise FuzzyFileError(f"output {output!r} term {term!r}: sampled membership "
                             f"function is not unimodal")
    return peak
