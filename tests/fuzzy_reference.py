"""The reference engine: a FuzzySystem evaluated by scikit-fuzzy's control API (slow).

The tests hold ``controller.fuzzy.definition.NumpyDefinition`` and
``controller.fuzzy.CompiledEvaluator`` against ``SkfuzzyEvaluator``; ``benchmark`` times them all in one call. skfuzzy (and networkx, which it imports) are imported on first use.
"""
from __future__ import annotations

import statistics
import time
import warnings
from functools import lru_cache, reduce
from typing import Sequence

import numpy as np

from controller.fuzzy import CompiledEvaluator, FuzzySystem, Variable, crisp_inputs, validate
from controller.fuzzy.definition import NumpyDefinition


def skfuzzy_system(system: FuzzySystem, fast_rule_order: bool = True):
    """The equivalent ``skfuzzy.control.ControlSystem``.

    With ``fast_rule_order`` (default) the rule graph is composed once and the rule order is
    cached: stock ``ControlSystem(rules)`` composes the graph rule by rule and re-resolves the
    rule order with networkx on every access of ``.rules``, i.e. several times per
    ``compute()`` (7 s to build and 0.28 s per call for 125 rules). The inference itself is
    skfuzzy's either way; the tests check both give identical outputs.
    """
    import networkx as nx
    from skfuzzy import control as ctrl
    from skfuzzy import membership

    validate(system)

    def terms_of(var: Variable, fuzzy_var):
        universe = fuzzy_var.universe
        for t in var.terms:
            if t.kind == "trimf":
                fuzzy_var[t.name] = membership.trimf(universe, list(t.params))
            elif t.kind == "trapmf":
                fuzzy_var[t.name] = membership.trapmf(universe, list(t.params))
            else:
                sigma, mean = t.params
                fuzzy_var[t.name] = membership.gaussmf(universe, mean, sigma)
        return fuzzy_var

    antecedents = [terms_of(v, ctrl.Antecedent(v.universe, v.name)) for v in system.inputs]
    consequents = [terms_of(v, ctrl.Consequent(v.universe, v.name, defuzzify_method="centroid"))
                   for v in system.outputs]
    rules = []
    for number, rule in enumerate(system.rules, start=1):
        clause = reduce(lambda a, b: a & b, [var[t] for var, t in zip(antecedents, rule.antecedent)
                                             if t is not None])
        then = [var[t] if rule.weight == 1 else var[t] % float(rule.weight)
                for var, t in zip(consequents, rule.consequent) if t is not None]
        rules.append(ctrl.Rule(clause, then, label=f"rule {number}"))
    if not fast_rule_order:
        return ctrl.ControlSystem(rules)
    control = _rule_order_caching_class()()
    control.graph = nx.compose_all([r.graph for r in rules])
    return control


@lru_cache(maxsize=None)
def _rule_order_caching_class():
    # Made on first use: skfuzzy (and networkx) are imported only when the reference is.
    from skfuzzy import control as ctrl
    from skfuzzy.control.controlsystem import RuleOrderGenerator

    class RuleOrderCachingControlSystem(ctrl.ControlSystem):
        """ControlSystem whose rule order is resolved once per graph, not on every access."""

        @property
        def rules(self):
            cached = self.__dict__.get("_rule_order")
            if cached is None or cached[0] is not self.graph:
                cached = (self.graph, tuple(RuleOrderGenerator(self)))
                self.__dict__["_rule_order"] = cached
            return iter(cached[1])

    return RuleOrderCachingControlSystem


class SkfuzzyEvaluator:
    """``system`` evaluated by skfuzzy's ControlSystemSimulation: the reference, slow.

    The simulation is built once with ``cache=False``, so every call computes (skfuzzy's
    result cache would otherwise answer repeated inputs from memory). Outputs skfuzzy leaves
    undefined because no rule activates them are the midpoint of their range.
    """

    def __init__(self, system: FuzzySystem, fast_rule_order: bool = True):
        from skfuzzy import control as ctrl

        validate(system)
        self.system = system
        # skfuzzy knows only the inputs some rule uses, and refuses values for the others
        self._used_inputs = [i for i in range(len(system.inputs))
                             if any(r.antecedent[i] is not None for r in system.rules)]
        self._names_in = system.input_names
        self._names_out = system.output_names
        self._midpoints = tuple(0.5 * (v.lo + v.hi) for v in system.outputs)
        self._simulation = ctrl.ControlSystemSimulation(
            skfuzzy_system(system, fast_rule_order), clip_to_bounds=True, cache=False)

    def __call__(self, x: Sequence[float]) -> np.ndarray:
        values = crisp_inputs(x, len(self._names_in))
        simulation = self._simulation
        for i in self._used_inputs:
            simulation.input[self._names_in[i]] = values[i]
        with warnings.catch_warnings():
            # skfuzzy 0.5.0 calls np.maximum(a, b, out) positionally, deprecated in numpy 2.4
            warnings.filterwarnings("ignore", "Passing more than 2 positional arguments",
                                    DeprecationWarning)
            simulation.compute()
        out = simulation.output
        return np.array([float(out[n]) if n in out else mid
                         for n, mid in zip(self._names_out, self._midpoints)])


# --- benchmark --------------------------------------------------------------------------------

def benchmark(system: FuzzySystem, n: int = 200, repeats: int = 5, n_skfuzzy: int = 50,
              stock_calls: int = 0, seed: int = 0) -> dict:
    """Microseconds per call of our evaluators and of SkfuzzyEvaluator, measured in this call.

    ``n`` random inputs uniform over the input ranges; each of ``repeats`` rounds times our
    evaluators' ``evaluate`` on all of them and skfuzzy on the first ``n_skfuzzy`` (its cache
    is off, so each call computes), interleaved; the medians of the rounds are reported.
    ``stock_calls`` > 0 also times stock skfuzzy (``fast_rule_order=False``: slow to build
    and to run) on that many inputs, once. Returns numpy_us (NumpyDefinition), compiled_us
    (CompiledEvaluator, when built), fast_us (the one the estimators use), skfuzzy_us, ratio
    (skfuzzy_us / fast_us), build times in ms, the largest absolute and relative differences
    of each from skfuzzy, and stock_us, ratio_stock when asked for.
    """
    rng = np.random.default_rng(seed)
    lo = np.array([v.lo for v in system.inputs], dtype=float)
    hi = np.array([v.hi for v in system.inputs], dtype=float)
    inputs = rng.uniform(lo, hi, size=(n, len(lo))).tolist()
    n_skfuzzy = max(1, min(n_skfuzzy, n))

    makers = {"numpy": NumpyDefinition, "compiled": CompiledEvaluator}
    ours, result = {}, {"n": n, "repeats": repeats, "n_skfuzzy": n_skfuzzy}
    for name, make in makers.items():
        start = time.perf_counter()
        ours[name] = make(system)
        result[f"build_{name}_ms"] = (time.perf_counter() - start) * 1e3
    start = time.perf_counter()
    reference = SkfuzzyEvaluator(system)
    result["build_skfuzzy_ms"] = (time.perf_counter() - start) * 1e3

    def per_call(function, xs) -> float:
        begin = time.perf_counter()
        for x in xs:
            function(x)
        return (time.perf_counter() - begin) / len(xs) * 1e6

    times = {name: [] for name in (*ours, "skfuzzy")}
    for _ in range(repeats):
        for name, evaluator in ours.items():
            times[name].append(per_call(evaluator.evaluate, inputs))
        times["skfuzzy"].append(per_call(reference, inputs[:n_skfuzzy]))
    theirs = np.array([reference(x) for x in inputs[:n_skfuzzy]])
    for name, evaluator in ours.items():
        result[f"{name}_us"] = statistics.median(times[name])
        diff = np.abs(np.array([evaluator(x) for x in inputs[:n_skfuzzy]]) - theirs)
        result[f"{name}_max_abs_diff"] = float(diff.max())
        result[f"{name}_max_rel_diff"] = float((diff / np.maximum(np.abs(theirs), 1e-300)).max())
    result["skfuzzy_us"] = statistics.median(times["skfuzzy"])
    best = "compiled"
    result["fast"] = best
    result["fast_us"] = result[f"{best}_us"]
    result["max_abs_diff"] = max(result[f"{k}_max_abs_diff"] for k in ours)
    result["max_rel_diff"] = max(result[f"{k}_max_rel_diff"] for k in ours)
    result["ratio"] = result["skfuzzy_us"] / result["fast_us"]
    if stock_calls > 0:
        stock = SkfuzzyEvaluator(system, fast_rule_order=False)
        result["stock_us"] = per_call(stock, inputs[:stock_calls])
        result["ratio_stock"] = result["stock_us"] / result["fast_us"]
    return result
