"""The fuzzy evaluator compiled: controller/_fuzzy_kernel.c, built with the package.

``CompiledEvaluator`` packs a FuzzySystem into the kernel's tables (the sampled terms with
numpy.interp's slopes, the rules, each output term's positive support) and evaluates it in
C with the semantics of controller/fuzzy.py. It is a second algorithm beside FastEvaluator:
it walks each upsampled output universe point by point where FastEvaluator corrects
precomputed sums; the tests hold both against skfuzzy and against each other. About 2 us a
call against FastEvaluator's 40.

``AVAILABLE`` is False when the extension was not built (a source tree without
``pip install``); ``fastest_evaluator`` then gives FastEvaluator.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .fuzzy import FuzzySystem, validate
from .fuzzy_fast import FastEvaluator, unimodal_peak

try:
    from . import _fuzzy_kernel
except ImportError:  # not built: the numpy evaluator serves
    _fuzzy_kernel = None

AVAILABLE = _fuzzy_kernel is not None


class CompiledEvaluator:
    """``system`` evaluated by the C kernel; immutable, thread-safe, pickles as its system."""

    backend = "compiled"

    def __init__(self, system: FuzzySystem):
        if not AVAILABLE:
            raise RuntimeError("controller._fuzzy_kernel is not built: install the package "
                               "(pip install -e .) or use FastEvaluator")
        validate(system)
        self.system = system
        ints, reals = _tables(system)
        self._kernel = _fuzzy_kernel.Kernel(ints, reals, system.input_names)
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


def fastest_evaluator(system: FuzzySystem):
    """The compiled evaluator when it is built, else FastEvaluator (the same results)."""
    return CompiledEvaluator(system) if AVAILABLE else FastEvaluator(system)


def _slopes(grid: np.ndarray, mf: np.ndarray) -> np.ndarray:
    """numpy.interp's slope of each cell along the last axis of mf (0 after the last point)."""
    slope = np.zeros_like(mf)
    slope[..., :-1] = (mf[..., 1:] - mf[..., :-1]) / (grid[1:] - grid[:-1])
    return slope


def _tables(system: FuzzySystem) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's integer and real tables (layout in controller/_fuzzy_kernel.c)."""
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
