"""The fast evaluator: a FuzzySystem computed with numpy exactly as skfuzzy computes it.

Same discretised membership functions, the same upsampling of each output universe at the
points where a cut term crosses its cut, the same operators and trapezoid centroid (the
semantics are in controller/fuzzy.py's docstring); everything input-independent is
precomputed. Agrees with ``fuzzy_reference.SkfuzzyEvaluator`` to round-off.
"""
from __future__ import annotations

import bisect
import math
from typing import Sequence

import numpy as np

from controller.fuzzy.compiled import unimodal_peak
from controller.fuzzy.system import FuzzySystem, Variable, validate

_TWO_EPS = 2 * np.finfo(float).eps         # twice skfuzzy's floor on the centroid's area


class FastEvaluator:
    """``system`` evaluated with numpy, the same way as skfuzzy (see the module docstring).

    Everything that does not depend on the inputs is precomputed: the sampled input terms with
    numpy.interp's slopes, the rule table (one min over inputs, one max per output term), and
    for the outputs the trapezoid weights of the grid and, for every position a binary search
    on a term's rising or falling edge can end at, the constants of the cell the crossing then
    lies in. A call computes the cuts, the aggregate on the grid and its trapezoid sums, finds
    all crossing points with one ``searchsorted`` and adds what inserting each of them changes
    in the sums. About 55 small numpy operations, 40-70 us a call; results agree with
    SkfuzzyEvaluator to about 1e-14.

    The evaluator is immutable and thread-safe: copies and deep copies are the object itself,
    and it pickles as its system (rebuilt on load, a few ms). It never raises on finite inputs.
    """

    backend = "numpy"

    def __init__(self, system: FuzzySystem):
        validate(system)
        self.system = system
        self._names_in = system.input_names
        self._build_inputs(system.inputs)
        self._build_rules(system)
        self._build_outputs(system.outputs)

    def __reduce__(self):
        return (FastEvaluator, (self.system,))

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self

    # --- per call ---

    def __call__(self, x: Sequence[float]) -> np.ndarray:
        """Crisp outputs (in the order of ``system.outputs``) for crisp inputs ``x``."""
        return self._outputs(self._cuts(x))

    def evaluate(self, x: Sequence[float]) -> tuple[float, ...]:
        """Same as calling the evaluator, as a tuple of floats."""
        return tuple(self._outputs(self._cuts(x)).tolist())

    def inactive_outputs(self, x: Sequence[float]) -> tuple[str, ...]:
        """Outputs that no rule activates at ``x`` (they take the midpoint of their range)."""
        cuts = self._cuts(x)
        return tuple(var.name for var, terms in zip(self.system.outputs, self._terms_of_output)
                     if not np.any(cuts[terms] > 0))

    def _cuts(self, x) -> np.ndarray:
        """Cut of every output term used by a rule, and a last one that is always 0."""
        values = x.tolist() if isinstance(x, np.ndarray) else x
        if len(values) != len(self._inputs):
            raise ValueError(f"expected {len(self._inputs)} inputs, got {len(values)}")
        rows, offsets = self._const_rows[:], self._const_offsets[:]
        for i, (value, (grid, lo, hi, row0)) in enumerate(zip(values, self._inputs)):
            v = float(value)
            if not math.isfinite(v):
                raise ValueError(f"input {i + 1} ({self._names_in[i]}) is not finite: {v!r}")
            v = lo if v < lo else hi if v > hi else v       # skfuzzy's clip_to_bounds
            j = bisect.bisect_right(grid, v) - 1            # numpy.interp's interval
            rows[i] = row0 + j
            offsets[i] = v - grid[j]
        # numpy.interp, slope * (x - x_j) + y_j, for all terms of all inputs at once
        table = self._in_table.take(rows, axis=0)
        w = self._input_width
        mu = table[:, :w] * np.array(offsets)[:, None]
        mu += table[:, w:]
        firing = np.minimum.reduce(mu.take(self._rule_slots), axis=0)
        if self._pair_weights is not None:
            firing *= self._pair_weights
        return np.maximum.reduceat(firing, self._term_starts)

    def _outputs(self, cuts: np.ndarray) -> np.ndarray:
        """Centroid of every output, from trapezoid sums kept as 2 x area and 6 x moment."""
        clipped = cuts.take(self._slot_term)
        np.minimum(clipped, self._slot_value, out=clipped)
        aggregate = np.maximum.reduce(clipped, axis=0)
        sums = self._grid_weights @ aggregate
        area2, moment6 = sums[: self._n_out], sums[self._n_out:]
        active = cuts.nonzero()[0]
        if active.size:
            d_area2, d_moment6 = self._crossing_corrections(cuts, active, aggregate)
            area2 = area2 + d_area2
            moment6 = moment6 + d_moment6
        out = self._midpoints.copy()
        # skfuzzy divides the moment by max(area, machine epsilon)
        np.divide(moment6, 3.0 * np.maximum(area2, _TWO_EPS), out=out, where=area2 > 0)
        return out

    def _crossing_corrections(self, cuts, active, aggregate):
        """Changes of 2 x area and 6 x moment from inserting every cut's crossing points."""
        cut = cuts.take(active)[:, None]
        # one search finds, for the rising and the falling edge of every cut term, the
        # position whose precomputed row describes the crossing's cell (or a spare zero cell)
        pos = self._edge_keys.searchsorted(self._edge_key_base.take(active, axis=0)
                                           + cut * self._edge_sign)
        at = self._at_float.take(pos, axis=1)     # x0, x1, x1 - x0, x0 + x1, m0, m1 - m0, ...
        ids = self._at_int.take(pos, axis=1)      # cell, cell + 1, output, slot terms
        w = self._slot_width
        # skfuzzy's crossing, x0 + (cut - m0) * (x1 - x0) / (m1 - m0)
        u = at[0] + (cut - at[4]) * at[2] / at[5]
        du = u - at[0]                            # from the rounded u, as numpy.interp does
        # slot terms at u by numpy.interp: on the cell, or the next point's sample when u is
        # there (skfuzzy's union1d then keeps the grid point, and tiny cuts notice the ulp)
        inside = at[6:6 + w] * du + at[6 + w:6 + 2 * w]
        f = np.maximum.reduce(np.minimum(cuts.take(ids[3:]),
                                         np.where(du < at[2], inside, at[6 + 2 * w:])), axis=0)
        cell = ids[0]
        y0, y1 = aggregate.take(cell, mode="clip"), aggregate.take(ids[1], mode="clip")
        width, ends = at[2], at[3]
        ordered = np.sort(cell, axis=None)
        if (ordered[1:] == ordered[:-1]).any():
            # several crossings in one cell: the left neighbour of each is the previous one
            cell, u, f, y0, y1 = (a.ravel() for a in (cell, u, f, y0, y1))
            x0, x1 = at[0].ravel(), at[1].ravel()
            order = np.argsort(cell + 1j * u)
            previous = np.empty_like(order)
            previous[order[1:]] = order[:-1]
            previous[order[0]] = order[0]
            same = cell.take(previous) == cell
            same[order[0]] = False
            x0 = np.where(same, u.take(previous), x0)
            y0 = np.where(same, f.take(previous), y0)
            width, du, ends = x1 - x0, u - x0, x0 + x1
        # inserting (u, f) between (x0, y0) and (x1, y1) adds a triangle to the area
        d_area2 = width * (f - y0) + du * (y0 - y1)
        d_moment6 = d_area2 * (ends + u)
        owner = ids[2].ravel()
        size = self._n_out + 1
        return (np.bincount(owner, d_area2.ravel(), size)[: self._n_out],
                np.bincount(owner, d_moment6.ravel(), size)[: self._n_out])

    # --- construction ---

    def _build_inputs(self, inputs: tuple[Variable, ...]) -> None:
        width = max(len(v.terms) for v in inputs)
        tables, self._inputs = [], []
        row = 0
        for var in inputs:
            grid = var.universe
            mf = np.array([t.sample(grid) for t in var.terms]).T          # (points, terms)
            slope = np.zeros_like(mf)
            slope[:-1] = (mf[1:] - mf[:-1]) / (grid[1:] - grid[:-1])[:, None]
            pad = ((0, 0), (0, width - mf.shape[1]))
            tables.append(np.hstack([np.pad(slope, pad), np.pad(mf, pad)]))
            self._inputs.append((grid.tolist(), float(grid[0]), float(grid[-1]), row))
            row += len(grid)
        # two constant rows: +inf (a don't-care input never lowers the min) and 0
        tables.append(np.zeros((2, 2 * width)))
        tables[-1][0, width:] = np.inf
        self._in_table = np.vstack(tables)                # per universe point: slopes, values
        self._const_rows = [0] * len(inputs) + [row, row + 1]
        self._const_offsets = [0.0] * (len(inputs) + 2)
        self._inf_slot = len(inputs) * width
        self._zero_slot = (len(inputs) + 1) * width
        self._input_width = width

    def _build_rules(self, system: FuzzySystem) -> None:
        """Rule firing per (rule, output term) pair, sorted by term, for one min and one max."""
        index: dict[tuple[int, str], int] = {}
        for o, var in enumerate(system.outputs):
            used = {r.consequent[o] for r in system.rules}
            for t in var.terms:
                if t.name in used:
                    index[(o, t.name)] = len(index)
        self._term_index = index
        self._terms_of_output = [np.array([k for (oo, _), k in index.items() if oo == o])
                                 for o in range(len(system.outputs))]
        pairs = sorted((index[(o, t)], r) for r, rule in enumerate(system.rules)
                       for o, t in enumerate(rule.consequent) if t is not None)
        slots = np.full((len(system.inputs), len(pairs) + 1), self._inf_slot, dtype=np.intp)
        weights = np.ones(len(pairs) + 1)
        for p, (_, r) in enumerate(pairs):
            rule = system.rules[r]
            for i, (var, term) in enumerate(zip(system.inputs, rule.antecedent)):
                if term is not None:
                    slots[i, p] = i * self._input_width + var.term_names.index(term)
            weights[p] = rule.weight
        slots[0, -1] = self._zero_slot       # the always-zero cut of the padding term
        self._rule_slots = slots
        self._pair_weights = None if np.all(weights == 1) else weights
        starts = [0] * (len(index) + 1)
        for p in range(len(pairs) - 1, -1, -1):
            starts[pairs[p][0]] = p
        starts[-1] = len(pairs)
        self._term_starts = np.array(starts, dtype=np.intp)

    def _build_outputs(self, outputs: tuple[Variable, ...]) -> None:
        """All output universes as one grid; per grid point, the terms nonzero in the cell to
        its right ("slots", padded with the zero-cut term) with their values and slopes, and
        the trapezoid weights. One more point, always zero, stands for every spare cell."""
        n_terms = len(self._term_index)
        grids = [v.universe for v in outputs]
        n_grid = sum(len(g) for g in grids)
        size = n_grid + 1                         # and a zero point, where spare cells clip to
        curves = {k: outputs[o].term(t).sample(grids[o]) for (o, t), k in self._term_index.items()}
        slots: list[list[int]] = [[] for _ in range(n_grid)]
        x0, x1 = np.zeros(n_grid), np.zeros(n_grid)
        owner = np.zeros(n_grid, dtype=np.intp)
        weights = np.zeros((2 * len(outputs), size))
        first_cell = np.cumsum([0] + [len(g) for g in grids[:-1]]).tolist()
        for o, (g, at) in enumerate(zip(grids, first_cell)):
            n = len(g)
            x0[at:at + n], x1[at:at + n], owner[at:at + n] = g, np.append(g[1:], g[-1]), o
            weights[o, at:at + n], weights[len(outputs) + o, at:at + n] = _trapezoid_weights(g)
            for (oo, _), k in self._term_index.items():
                if oo == o:
                    m = curves[k]
                    for j in np.flatnonzero((m > 0) | np.append(m[1:] > 0, False)):
                        slots[at + j].append(k)
        width = max(len(s) for s in slots)
        term = np.full((size, width), n_terms, dtype=np.intp)      # padding: the zero cut
        value, slope = np.zeros((size, width)), np.zeros((size, width))
        for j, ks in enumerate(slots):
            o = owner[j]
            i = j - first_cell[o]
            for s, k in enumerate(ks):
                m = curves[k]
                term[j, s], value[j, s] = k, m[i]
                if i + 1 < len(m):
                    slope[j, s] = (m[i + 1] - m[i]) / (x1[j] - x0[j])
        self._slot_width = width
        self._slot_term = np.ascontiguousarray(term.T)        # (slots, points) for the grid
        self._slot_value = np.ascontiguousarray(value.T)
        self._grid_weights = weights
        self._n_out = len(outputs)
        self._midpoints = np.array([0.5 * (v.lo + v.hi) for v in outputs])
        right = np.zeros((n_grid, width))      # the slot terms' samples at the next point
        for j, ks in enumerate(slots):
            i = j - first_cell[owner[j]]
            for s, k in enumerate(ks):
                if i + 1 < len(curves[k]):
                    right[j, s] = curves[k][i + 1]
        cells = _Cells(np.column_stack([x0, x1, x1 - x0, x0 + x1]), slope[:n_grid],
                       value[:n_grid], right, term[:n_grid], owner, n_grid, n_terms)
        self._build_edges(outputs, curves, first_cell, cells)

    def _build_edges(self, outputs, curves, first_cell, cells) -> None:
        """Search keys of every term's rising edge (2k, m) and falling edge (2k + 1, -m), each
        closed by a +inf sentinel, in one sorted array; and for every search position the row
        describing the crossing found there, or a spare cell where there is none."""
        keys, rows_float, rows_int = [], [], []
        for (o, t), k in self._term_index.items():
            m = curves[k]
            n, peak = len(m), unimodal_peak(m, outputs[o].name, t)
            positive = np.flatnonzero(m > 0)
            first, last = int(positive[0]), int(positive[-1])
            # cuts are > 0, so only the positive samples need searching. Rising: position r
            # counts samples below the cut, the crossing is in cell first + r - 1. Falling:
            # r counts samples above the cut, the crossing is in cell peak + r - 1 (skfuzzy
            # counts those >= cut; they differ only when the crossing is a grid point,
            # which changes nothing).
            for edge, keys_here, cell_of in (
                    (0, 2 * k + 1j * m[first:peak + 1], lambda r: first + r - 1),
                    (1, 2 * k + 1 - 1j * m[peak:last + 1], lambda r: peak + r - 1)):
                keys.append(np.append(keys_here, complex(2 * k + edge, np.inf)))  # not 1j*inf: nan
                lo, hi = (0, peak - 1) if edge == 0 else (peak, n - 2)
                for r in range(len(keys_here) + 1):
                    j = cell_of(r)
                    if lo <= j <= hi:
                        # no cut can land between equal samples; 1 keeps the row finite
                        rise = (m[j + 1] - m[j]) or 1.0
                        floats, ints = cells.row(first_cell[o] + j, m[j], rise)
                    else:
                        floats, ints = cells.spare()
                    rows_float.append(floats)
                    rows_int.append(ints)
        self._edge_keys = np.concatenate(keys)
        self._edge_key_base = 2.0 * np.arange(len(curves))[:, None] + np.array([0.0, 1.0])
        self._edge_sign = np.array([1j, -1j])
        self._at_float = np.array(rows_float).T.copy()         # (fields, positions)
        self._at_int = np.array(rows_int, dtype=np.intp).T.copy()


class _Cells:
    """Rows of constants for a crossing in a grid cell, and spare cells for no crossing."""

    def __init__(self, grid, slope, value, right, term, owner, n_grid, n_terms):
        self.grid, self.slope, self.value, self.right = grid, slope, value, right
        self.term, self.owner = term, owner
        self.next_spare, self.n_out, self.pad_term = n_grid, int(owner.max()) + 1, n_terms
        self.width = slope.shape[1]

    def row(self, cell: int, m0: float, rise: float):
        floats = np.concatenate([self.grid[cell], [m0, rise], self.slope[cell], self.value[cell],
                                 self.right[cell]])
        ints = np.concatenate([[cell, cell + 1, self.owner[cell]], self.term[cell]])
        return floats, ints

    def spare(self):
        # x0 = 0, x1 = 1, m0 = 0, m1 - m0 = 1 keep the arithmetic finite; all values are zero
        cell, self.next_spare = self.next_spare, self.next_spare + 1
        floats = np.concatenate([[0.0, 1.0, 1.0, 1.0, 0.0, 1.0], np.zeros(3 * self.width)])
        ints = np.concatenate([[cell, cell + 1, self.n_out], np.full(self.width, self.pad_term)])
        return floats, ints


def _trapezoid_weights(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weights w2, w6 with sum(w2 * y) = 2 x area and sum(w6 * y) = 6 x moment of the
    piecewise-linear y(x) (skfuzzy's centroid, segment by segment)."""
    h = np.diff(x)
    w2, w6 = np.zeros(len(x)), np.zeros(len(x))
    w2[:-1] += h
    w2[1:] += h
    w6[:-1] += h * (2 * x[:-1] + x[1:])
    w6[1:] += h * (x[:-1] + 2 * x[1:])
    return w2, w6
