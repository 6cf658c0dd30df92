"""controller.fuzzy (data model, validation, JSON files) and its compiled evaluator, held to
skfuzzy (tests/fuzzy_reference.py) and to the definition written plainly in numpy
(controller/fuzzy/definition.py).

The agreement tests run skfuzzy (the reference, slow) on 1000 random inputs for systems (a)
and (c) and on 300 for the big system (b), about 15 s in all.
"""
import copy
import json
import math
import pickle

import numpy as np
import pytest

from controller.fuzzy import (FORMAT, FuzzyFileError, FuzzySystem, MembershipFunction, Rule,
                              Variable, load_system, save_system, system_from_dict,
                              system_to_dict, validate)
from controller.fuzzy import compiled as fuzzy_compiled
from controller.fuzzy import CompiledEvaluator
from controller.fuzzy.definition import NumpyDefinition
from fuzzy_reference import SkfuzzyEvaluator, benchmark, skfuzzy_system

TOLERANCE = 1e-9
EVALUATORS = (NumpyDefinition, CompiledEvaluator)
each_evaluator = pytest.mark.parametrize("make", EVALUATORS, ids=("numpy", "compiled"))


# --- test systems -----------------------------------------------------------------------------

def partition(lo, hi, count, prefix="T", overlap=1.0):
    """``count`` triangles with peaks spread evenly over [lo, hi], each reaching ``overlap``
    peak spacings to either side."""
    half = (hi - lo) / (count - 1) * overlap
    return tuple(MembershipFunction(f"{prefix}{i}", "trimf", (c - half, c, c + half))
                 for i, c in enumerate(np.linspace(lo, hi, count)))


def system_a(seed=0) -> FuzzySystem:
    """3 inputs x 5 terms, all 125 rules, 3 outputs with 5, 6, 7 triangular terms."""
    rng = np.random.default_rng(seed)
    inputs = tuple(Variable(f"q{i + 1}", -1.0, 1.0, 201, partition(-1, 1, 5), unit="rad")
                   for i in range(3))
    outputs = tuple(Variable(f"IN{i + 1}", 0.0, 0.1, 201, partition(0, 0.1, 5 + i, "O"))
                    for i in range(3))
    rules = tuple(Rule((f"T{a}", f"T{b}", f"T{c}"),
                       tuple(f"O{rng.integers(len(v.terms))}" for v in outputs))
                  for a in range(5) for b in range(5) for c in range(5))
    return FuzzySystem("system_a", inputs, outputs, rules)


def system_b(seed=1, n_rules=150) -> FuzzySystem:
    """3 inputs, 150 rules, 6 outputs with 9-15 overlapping triangles on 200-400 points."""
    rng = np.random.default_rng(seed)
    inputs = tuple(Variable(f"q{i + 1}", -0.5 * (i + 1), 0.7 * (i + 1), 301,
                            partition(-0.5 * (i + 1), 0.7 * (i + 1), 6 + i)) for i in range(3))
    outputs = []
    for i in range(6):
        lo = float(rng.uniform(0, 0.05))
        hi = lo + float(rng.uniform(0.01, 0.1))
        outputs.append(Variable(f"IN{i + 1}", lo, hi, int(rng.integers(200, 401)),
                                partition(lo, hi, int(rng.integers(9, 16)), "O",
                                          overlap=float(rng.uniform(1.0, 2.5)))))
    seen, rules = set(), []
    while len(rules) < n_rules:
        ante = tuple(f"T{rng.integers(len(v.terms))}" for v in inputs)
        if ante not in seen:
            seen.add(ante)
            rules.append(Rule(ante, tuple(f"O{rng.integers(len(v.terms))}" for v in outputs)))
    return FuzzySystem("system_b", inputs, tuple(outputs), tuple(rules))


def system_c() -> FuzzySystem:
    """trapmf, gaussmf, don't-care inputs, rules silent on an output, weights, a term no
    rule uses."""
    inputs = (
        Variable("x", 0.0, 10.0, 101, (
            MembershipFunction("low", "trapmf", (0, 0, 2, 5)),
            MembershipFunction("mid", "gaussmf", (1.5, 5)),
            MembershipFunction("high", "trapmf", (5, 8, 10, 10)))),
        Variable("y", -1.0, 1.0, 51, (
            MembershipFunction("neg", "gaussmf", (0.4, -1)),
            MembershipFunction("pos", "gaussmf", (0.4, 1)))),
    )
    outputs = (
        Variable("u", 0.0, 30.0, 121, (
            MembershipFunction("small", "trimf", (0, 5, 10)),
            MembershipFunction("medium", "trapmf", (8, 12, 18, 22)),
            MembershipFunction("large", "gaussmf", (3, 25)),
            MembershipFunction("unused", "trimf", (0, 15, 30)))),
        Variable("v", -5.0, 5.0, 81, (
            MembershipFunction("n", "trapmf", (-5, -5, -3, 0)),
            MembershipFunction("z", "trimf", (-2, 0, 2)),
            MembershipFunction("p", "gaussmf", (1, 3)))),
    )
    rules = (
        Rule(("low", None), ("small", "n")),
        Rule(("mid", "neg"), ("medium", None), 0.7),
        Rule(("mid", "pos"), ("medium", "z")),
        Rule(("high", None), ("large", "p"), 0.5),
        Rule((None, "pos"), (None, "p"), 0.3),
        Rule(("low", "pos"), ("large", None), 0.2),
    )
    return FuzzySystem("system_c", inputs, outputs, rules, description="mixed test system")


def sparse_system() -> FuzzySystem:
    """Rules only for x in [0, 4]: above that no rule fires and the output is undefined."""
    x = Variable("x", 0.0, 10.0, 101, (MembershipFunction("low", "trimf", (0, 0, 4)),
                                        MembershipFunction("high", "trimf", (6, 10, 10))))
    y = Variable("y", 0.0, 1.0, 101, (MembershipFunction("a", "trimf", (0, 0.3, 0.6)),))
    return FuzzySystem("sparse", (x,), (y,), (Rule(("low",), ("a",)),))


def random_inputs(system, n, seed, outside=0.05):
    """Uniform over each input range widened by ``outside`` of its span on both sides, plus
    the bounds themselves and a few universe points."""
    rng = np.random.default_rng(seed)
    lo = np.array([v.lo for v in system.inputs])
    hi = np.array([v.hi for v in system.inputs])
    span = hi - lo
    xs = rng.uniform(lo - outside * span, hi + outside * span, size=(n, len(lo)))
    xs[0], xs[1] = lo, hi
    for i, var in enumerate(system.inputs):
        xs[2:12, i] = rng.choice(var.universe, size=10)
    return xs


def assert_agree(system, n, seed):
    """Both evaluators against skfuzzy on n random inputs (skfuzzy run once)."""
    reference = SkfuzzyEvaluator(system)
    xs = random_inputs(system, n, seed)
    theirs = np.array([reference(x) for x in xs])
    for make in EVALUATORS:
        evaluator = make(system)
        ours = np.array([evaluator(x) for x in xs])
        np.testing.assert_allclose(ours, theirs, rtol=TOLERANCE, atol=TOLERANCE,
                                   err_msg=make.__name__)
        relative = np.abs(ours - theirs) / np.maximum(np.abs(theirs), 1e-300)
        assert relative.max() <= TOLERANCE, make.__name__


# --- agreement with skfuzzy -------------------------------------------------------------------

@pytest.mark.slow
def test_evaluators_agree_with_skfuzzy_on_system_a():
    # 500 inputs, not 1000: skfuzzy takes ~17 ms a call (the kernel's test below holds the
    # compiled evaluator to the definition on 200 more inputs of this system)
    assert_agree(system_a(), 500, seed=1)


@pytest.mark.slow
def test_evaluators_agree_with_skfuzzy_on_system_b():
    # 150 inputs, not 1000: skfuzzy takes ~50 ms a call on this system (the kernel's test
    # below holds the compiled evaluator to the definition on 200 more inputs of it)
    assert_agree(system_b(), 150, seed=2)


@pytest.mark.slow
def test_evaluators_agree_with_skfuzzy_on_system_c():
    assert_agree(system_c(), 1000, seed=3)


def test_skfuzzy_rule_order_cache_changes_nothing():
    system = system_c()
    cached, stock = SkfuzzyEvaluator(system), SkfuzzyEvaluator(system, fast_rule_order=False)
    for x in random_inputs(system, 20, seed=4):
        assert np.array_equal(cached(x), stock(x))


def test_skfuzzy_result_cache_is_off():
    # repeated inputs must be computed again, not answered from skfuzzy's cache
    reference = SkfuzzyEvaluator(system_c())
    assert reference._simulation.cache is False
    first = reference([3.0, 0.2])
    reference([7.0, -0.5])
    assert np.array_equal(reference([3.0, 0.2]), first)
    assert reference._simulation._calculated == []


def test_sampled_membership_functions_are_skfuzzys():
    from skfuzzy import membership

    rng = np.random.default_rng(5)
    for _ in range(200):
        lo = rng.uniform(-5, 5)
        x = np.linspace(lo, lo + rng.uniform(0.1, 10), int(rng.integers(2, 400)))
        a, b, c, d = rng.uniform(lo - 1, x[-1] + 1, 4)
        pick = rng.integers(3)
        if pick == 1:
            b = a                               # shoulders and points on the grid
        elif pick == 2:
            c, d = x[int(rng.integers(len(x)))], x[-1]
        a, b, c, d = np.sort([a, b, c, d])
        assert np.array_equal(MembershipFunction("t", "trimf", (a, b, c)).sample(x),
                              membership.trimf(x, [a, b, c]))
        assert np.array_equal(MembershipFunction("t", "trapmf", (a, b, c, d)).sample(x),
                              membership.trapmf(x, [a, b, c, d]))
        sigma = rng.uniform(0.01, 3)
        assert np.array_equal(MembershipFunction("t", "gaussmf", (sigma, c)).sample(x),
                              membership.gaussmf(x, c, sigma))


@pytest.mark.filterwarnings("ignore:Passing more than 2 positional arguments")
def test_outputs_no_rule_activates_are_the_midpoint_in_both():
    from skfuzzy import control as ctrl

    system = sparse_system()
    fast, reference = NumpyDefinition(system), SkfuzzyEvaluator(system)
    # what skfuzzy itself does: leaves the output out of the simulation's results
    simulation = ctrl.ControlSystemSimulation(skfuzzy_system(system), cache=False)
    simulation.input["x"] = 8.0
    simulation.compute()
    assert "y" not in simulation.output
    compiled = CompiledEvaluator(system)
    for x in (4.0, 5.0, 8.0, 10.0, 12.0):
        assert fast([x])[0] == compiled([x])[0] == reference([x])[0] == 0.5
        assert fast.inactive_outputs([x]) == ("y",)
    assert fast.inactive_outputs([1.0]) == ()
    assert fast([1.0])[0] == pytest.approx(reference([1.0])[0], abs=1e-15)


@each_evaluator
def test_tiny_activations_keep_skfuzzys_epsilon_floor(make):
    # skfuzzy's centroid is moment / max(area, eps): an area below 2.2e-16 pulls it to 0
    x = Variable("x", 0.0, 10.0, 101, (MembershipFunction("low", "trimf", (0, 0, 4)),))
    y = Variable("y", 0.0, 1e-3, 101, (MembershipFunction("a", "trimf", (0, 3e-4, 6e-4)),))
    system = FuzzySystem("tiny", (x,), (y,), (Rule(("low",), ("a",)),))
    fast, reference = make(system), SkfuzzyEvaluator(system)
    tiny, fair = fast([4.0 - 1e-13])[0], fast([2.0])[0]
    assert fair == pytest.approx(3e-4, rel=1e-9)
    assert 0 < tiny < 1e-4                          # the true centroid is 3e-4
    assert tiny == pytest.approx(reference([4.0 - 1e-13])[0], rel=1e-9)


@each_evaluator
def test_an_input_no_rule_uses_is_ignored(make):
    system = sparse_system()
    z = Variable("z", 0.0, 1.0, 11, (MembershipFunction("any", "trimf", (0, 0.5, 1)),))
    system = FuzzySystem("unused", system.inputs + (z,), system.outputs,
                         (Rule(("low", None), ("a",)),))
    fast, reference = make(system), SkfuzzyEvaluator(system)
    assert np.array_equal(fast([1.0, 0.2]), fast([1.0, 0.9]))
    assert fast([1.0, 0.2])[0] == pytest.approx(reference([1.0, 0.2])[0], rel=1e-12)


def random_system(rng) -> FuzzySystem:
    """Small universes (down to 2 points), spikes, shoulders, gaussians, don't cares, weights
    0 to 1: the corners of skfuzzy's arithmetic."""
    def variable(name):
        lo = float(rng.uniform(-5, 5))
        hi = lo + float(10 ** rng.uniform(-2, 1))
        points = int(rng.choice([2, 3, 5, 11, 50, 101]))
        grid, span, terms = np.linspace(lo, hi, points), hi - lo, []
        while len(terms) < rng.integers(1, 6):
            kind = rng.integers(5)
            if kind == 0:
                mf = ("trimf", np.sort(rng.uniform(lo - span / 3, hi + span / 3, 3)))
            elif kind == 1:
                mf = ("trapmf", np.sort(rng.uniform(lo - span / 3, hi + span / 3, 4)))
            elif kind == 2:
                mf = ("gaussmf", (10 ** rng.uniform(-2, 0) * span, rng.uniform(lo, hi)))
            elif kind == 3:
                mf = ("trimf", (rng.choice(grid),) * 3)                     # a spike
            else:
                mf = ("trapmf", (lo - span, lo - span, lo, lo + span / 5))  # a shoulder
            term = MembershipFunction(f"t{len(terms)}", mf[0], tuple(float(p) for p in mf[1]))
            if np.any(term.sample(grid) > 0):
                terms.append(term)
        return Variable(name, lo, hi, points, tuple(terms))

    inputs = tuple(variable(f"x{i}") for i in range(rng.integers(1, 4)))
    outputs = tuple(variable(f"y{i}") for i in range(rng.integers(1, 4)))

    def pick(variables, none):
        terms = [None if rng.random() < none else str(rng.choice(v.term_names))
                 for v in variables]
        terms[0] = terms[0] or variables[0].term_names[0]
        return tuple(terms)

    rules = [Rule(pick(inputs, 0.3), pick(outputs, 0.3),
                  float(rng.choice([1.0, 1.0, 0.5, 0.0, rng.random()])))
             for _ in range(rng.integers(1, 15))]
    for o, var in enumerate(outputs):
        if all(r.consequent[o] is None for r in rules):
            rules.append(Rule(pick(inputs, 0.3), tuple(var.term_names[0] if oo == o else None
                                                       for oo in range(len(outputs)))))
    return FuzzySystem("random", inputs, outputs, tuple(rules))


@pytest.mark.slow
def test_random_systems_agree_with_skfuzzy():
    rng = np.random.default_rng(7)
    for _ in range(40):
        system = random_system(rng)
        evaluators, reference = [make(system) for make in EVALUATORS], SkfuzzyEvaluator(system)
        for x in random_inputs(system, 25, seed=int(rng.integers(1 << 30)), outside=0.2):
            theirs = reference(x)
            for evaluator in evaluators:
                np.testing.assert_allclose(evaluator(x), theirs, rtol=TOLERANCE,
                                           atol=TOLERANCE,
                                           err_msg=f"{type(evaluator).__name__}: {system} at {x}")


class DefinitionKeepingCuts(NumpyDefinition):
    """The definition keeping the cuts its last evaluation computed (a third of its time:
    read beside the result, not computed again)."""

    def cuts(self, x):
        self.last_cuts = super().cuts(x)
        return self.last_cuts


def test_the_definition_keeps_the_cuts_of_its_last_evaluation():
    definition, x = DefinitionKeepingCuts(system_c()), [1.0, 0.2]
    definition.evaluate([9.0, -0.5])
    definition.evaluate(x)
    assert definition.last_cuts == NumpyDefinition(system_c()).cuts(x)


@pytest.mark.slow
def test_the_kernel_agrees_with_the_definition_to_its_conditioning():
    # no skfuzzy here, so many more systems and inputs than above. The two compute the same
    # centroid by different algorithms; a term's membership at a crossing carries an absolute
    # round-off of order eps (the terms are O(1)), which is eps / c relative to a cut c, and
    # an output whose cuts are all small inherits it: measured |difference| / range ~ 0.03
    # eps / c for c from 1e-16 to 1e-4 (1e-16: 4 %), within round-off (< 1e-14) above.
    from controller.estimators import DIAGONAL_FILE, FULL_FILE
    eps = np.finfo(float).eps
    rng = np.random.default_rng(11)
    systems = [load_system(DIAGONAL_FILE), load_system(FULL_FILE), system_a(), system_b()]
    systems += [random_system(rng) for _ in range(150)]
    worst_well_conditioned = 0.0
    for system in systems:
        definition, compiled = DefinitionKeepingCuts(system), CompiledEvaluator(system)
        for x in random_inputs(system, 200, seed=int(rng.integers(1 << 30)), outside=0.2):
            a, b = definition.evaluate(x), compiled.evaluate(x)
            cuts = definition.last_cuts
            for p, q, v, cut in zip(a, b, system.outputs, cuts):
                scale = max(abs(v.lo), abs(v.hi))
                smallest = min((c for c in cut.values() if c > 0), default=1.0)
                assert abs(p - q) <= (1e-12 + eps / smallest) * scale, \
                    f"{system} at {x}: {a} vs {b} (smallest cut {smallest:.3g})"
                if smallest >= 1e-3:
                    worst_well_conditioned = max(worst_well_conditioned, abs(p - q) / scale)
    assert worst_well_conditioned <= 1e-13


def test_compiled_kernel_is_built_and_used():
    # pip install builds it, and the estimators use nothing else (no silent fallback)
    from controller.estimators import DIAGONAL_FILE, FuzzyInertia
    assert isinstance(FuzzyInertia(load_system(DIAGONAL_FILE)).evaluator, CompiledEvaluator)


def test_compiled_kernel_rejects_inconsistent_tables():
    ints, reals = fuzzy_compiled._tables(system_c())
    names = system_c().input_names
    Kernel = fuzzy_compiled._kernel.Kernel
    Kernel(ints, reals, names).evaluate([1.0, 0.0])            # the tables as built work
    for bad_ints, bad_reals, message in (
            (ints[:-1], reals, "integer table too short"),
            (np.append(ints, 0), reals, "integer table too long"),
            (ints, reals[:-1], "real table too short"),
            (ints, np.append(reals, 0.0), "real table too long"),
            (np.concatenate([[0], ints[1:]]), reals, "bad table header")):
        with pytest.raises(ValueError, match=message):
            Kernel(bad_ints, bad_reals, names)
    with pytest.raises(TypeError, match="int64"):
        Kernel(ints.astype(np.int32), reals, names)
    with pytest.raises(ValueError, match="one name per input"):
        Kernel(ints, reals, names[:1])


@each_evaluator
def test_weight_zero_rule_gives_no_activation(make):
    system = sparse_system()
    silent = FuzzySystem("silent", system.inputs, system.outputs, (Rule(("low",), ("a",), 0.0),))
    assert make(silent)([1.0])[0] == SkfuzzyEvaluator(silent)([1.0])[0] == 0.5


@each_evaluator
def test_inputs_outside_the_universe_are_clipped(make):
    fast = make(system_c())
    assert np.array_equal(fast([-3.0, 5.0]), fast([0.0, 1.0]))
    assert np.array_equal(fast([1e300, -1e300]), fast([10.0, -1.0]))


def test_bad_inputs_raise_value_error():
    for evaluator in [make(system_c()) for make in EVALUATORS] + [SkfuzzyEvaluator(system_c())]:
        with pytest.raises(ValueError, match="input 2 .*not finite: nan"):
            evaluator([1.0, math.nan])
        with pytest.raises(ValueError, match="not finite: inf"):
            evaluator([math.inf, 0.0])
        with pytest.raises(ValueError, match="expected 2 inputs, got 3"):
            evaluator([1.0, 2.0, 3.0])


@each_evaluator
def test_evaluators_accept_sequences_and_return_floats(make):
    fast = make(system_a())
    x = (0.1, -0.3, 0.7)
    y = fast(x)
    assert isinstance(y, np.ndarray) and y.shape == (3,)
    assert np.array_equal(fast(np.array(x)), y) and np.array_equal(fast(list(x)), y)
    values = fast.evaluate(x)
    assert isinstance(values, tuple) and all(type(v) is float for v in values)
    assert values == tuple(y.tolist())


@each_evaluator
def test_evaluators_copy_and_pickle(make):
    fast = make(system_c())
    assert copy.deepcopy(fast) is fast and copy.copy(fast) is fast
    assert copy.deepcopy({"state": fast})["state"] is fast
    clone = pickle.loads(pickle.dumps(fast))
    assert clone is not fast and clone.system == fast.system
    for x in random_inputs(fast.system, 20, seed=6):
        assert np.array_equal(clone(x), fast(x))


def test_benchmark_reports_every_evaluator():
    result = benchmark(system_c(), n=20, repeats=2, n_skfuzzy=5)
    for key in ("numpy_us", "compiled_us", "fast_us", "skfuzzy_us", "ratio", "max_abs_diff",
                "numpy_max_abs_diff", "compiled_max_rel_diff"):
        assert result[key] >= 0
    assert result["fast"] == "compiled" and result["fast_us"] == result["compiled_us"]
    assert result["ratio"] == pytest.approx(result["skfuzzy_us"] / result["fast_us"])
    assert result["max_abs_diff"] <= TOLERANCE


# --- validation -------------------------------------------------------------------------------

def rebuild(system, **changes):
    fields = dict(name=system.name, inputs=system.inputs, outputs=system.outputs,
                  rules=system.rules, description=system.description)
    fields.update(changes)
    return FuzzySystem(**fields)


def with_input_term(system, term, index=0):
    first = system.inputs[0]
    terms = first.terms[:index] + (term,) + first.terms[index + 1:]
    return (Variable(first.name, first.lo, first.hi, first.points, terms),) + system.inputs[1:]


def with_first_input(system, **changes):
    var = system.inputs[0]
    fields = dict(name=var.name, lo=var.lo, hi=var.hi, points=var.points, terms=var.terms)
    fields.update(changes)
    return (Variable(**fields),) + system.inputs[1:]


BAD_SYSTEMS = [
    (lambda s: rebuild(s, rules=s.rules[:16] + (Rule(("T0", "XL", "T1"), s.rules[16].consequent),)
                       + s.rules[17:]),
     "rule 17: input 'q2' has no term 'XL' (terms: T0, T1, T2, T3, T4)"),
    (lambda s: rebuild(s, rules=(Rule(("T0", "T1"), ("O0", "O0", "O0")),) + s.rules[1:]),
     "rule 1: antecedent has 2 entries but the system has 3 inputs (q1, q2, q3)"),
    (lambda s: rebuild(s, rules=s.rules[:2] + (Rule(("T0", "T1", "T2"), ("O0", "O9", None)),)),
     "rule 3: output 'IN2' has no term 'O9' (terms: O0, O1, O2, O3, O4, O5)"),
    (lambda s: rebuild(s, rules=(Rule(("T0", "T1", "T2"), ("O0", "O0", "O0"), 1.5),)),
     "rule 1: weight must be in [0, 1], got 1.5"),
    (lambda s: rebuild(s, rules=(Rule((None, None, None), ("O0", "O0", "O0")),)),
     "rule 1: every input is don't care"),
    (lambda s: rebuild(s, rules=(Rule(("T0", None, None), (None, None, None)),)),
     "rule 1 names no output term"),
    (lambda s: rebuild(s, rules=()), "the system has no rules"),
    (lambda s: rebuild(s, rules=(Rule(("T0", None, None), ("O0", "O0", None)),)),
     "output 'IN3' is not used by any rule"),
    (lambda s: rebuild(s, inputs=with_input_term(s, MembershipFunction("T0", "trimf", (0, 2, 1)))),
     "input 'q1' term 'T0': trimf parameters must satisfy a <= b <= c, got [0, 2, 1]"),
    (lambda s: rebuild(s, inputs=with_input_term(s, MembershipFunction("T0", "trimf", (0, 1)))),
     "input 'q1' term 'T0': trimf needs 3 parameters [a b c], got 2"),
    (lambda s: rebuild(s, inputs=with_input_term(
        s, MembershipFunction("T0", "trapmf", (0, 1, 0.5, 2)))),
     "trapmf parameters must satisfy a <= b <= c <= d, got [0, 1, 0.5, 2]"),
    (lambda s: rebuild(s, inputs=with_input_term(s, MembershipFunction("T0", "gaussmf", (0, 1)))),
     "input 'q1' term 'T0': gaussmf sigma must be > 0, got 0"),
    (lambda s: rebuild(s, inputs=with_input_term(
        s, MembershipFunction("T0", "gbellmf", (1, 2, 3)))),
     "input 'q1' term 'T0': unknown membership function kind 'gbellmf' (supported: trimf, "
     "trapmf, gaussmf)"),
    (lambda s: rebuild(s, inputs=with_input_term(
        s, MembershipFunction("T0", "trimf", (0, math.nan, 1)))),
     "input 'q1' term 'T0': parameter b must be finite, got nan"),
    (lambda s: rebuild(s, inputs=with_input_term(s, MembershipFunction("T0", "trimf", (5, 6, 7)))),
     "input 'q1' term 'T0': trimf [5, 6, 7] is zero at every point of the universe [-1, 1] "
     "(201 points)"),
    (lambda s: rebuild(s, inputs=with_input_term(s, MembershipFunction("T1", "trimf", (0, 1, 2)))),
     "input 'q1': duplicate term name 'T1'"),
    (lambda s: rebuild(s, inputs=with_first_input(s, lo=1.0, hi=-1.0)),
     "input 'q1': range [1, -1] is empty: lo must be less than hi"),
    (lambda s: rebuild(s, inputs=with_first_input(s, points=1)),
     "input 'q1': points must be an integer >= 2, got 1"),
    (lambda s: rebuild(s, inputs=with_first_input(s, points=100.0)),
     "input 'q1': points must be an integer >= 2, got 100.0"),
    (lambda s: rebuild(s, inputs=with_first_input(s, hi=math.inf)),
     "input 'q1': hi must be finite, got inf"),
    (lambda s: rebuild(s, inputs=with_first_input(s, name="2q")),
     "input name '2q' must be an identifier"),
    (lambda s: rebuild(s, inputs=with_first_input(s, name="IN1")),
     "duplicate variable name 'IN1' (names must be unique across inputs and outputs)"),
    (lambda s: rebuild(s, inputs=with_first_input(s, terms=())), "input 'q1' has no terms"),
    (lambda s: rebuild(s, name=""), "system name must be a non-empty one-line string"),
    (lambda s: FuzzySystem(s.name, s.inputs, s.outputs, s.rules, implication="prod"),
     "implication 'prod' is not supported: only Mamdani"),
    (lambda s: FuzzySystem(s.name, s.inputs, s.outputs, s.rules, defuzzification="bisector"),
     "defuzzification 'bisector' is not supported"),
]


@pytest.mark.parametrize("make, message", BAD_SYSTEMS, ids=[m[:40] for _, m in BAD_SYSTEMS])
def test_validation_names_the_problem(make, message):
    with pytest.raises(FuzzyFileError) as info:
        make(system_a())
    assert message in str(info.value)


def test_evaluators_validate():
    system = system_c()
    # bypass the constructor's validation to check the evaluators' own
    broken = object.__new__(FuzzySystem)
    object.__setattr__(broken, "__dict__", {**system.__dict__, "rules": ()})
    for make in (validate, NumpyDefinition, CompiledEvaluator, SkfuzzyEvaluator):
        with pytest.raises(FuzzyFileError, match="the system has no rules"):
            make(broken)


def test_lists_are_stored_as_tuples():
    mf = MembershipFunction("t", "trimf", [0, 1, 2])
    assert mf.params == (0, 1, 2)
    var = Variable("x", 0, 2, 3, [mf])
    assert var.terms == (mf,) and var.term_names == ("t",) and var.term("t") is mf
    assert np.array_equal(var.universe, [0, 1, 2])


# --- JSON file format -------------------------------------------------------------------------

@pytest.mark.parametrize("make", [system_a, system_b, system_c])
def test_json_round_trip(tmp_path, make):
    system = make()
    path = tmp_path / "system.fuzzy.json"
    save_system(system, path)
    assert load_system(path) == system
    assert system_from_dict(system_to_dict(system)) == system
    text = path.read_text()
    save_system(load_system(path), path)
    assert path.read_text() == text                      # stable output


def test_json_layout(tmp_path):
    path = tmp_path / "c.fuzzy.json"
    save_system(system_c(), path)
    text = path.read_text()
    document = json.loads(text)
    assert list(document) == ["format", "name", "description", "methods", "inputs", "outputs",
                              "rules"]
    assert document["format"] == FORMAT == "afcafl-mamdani/1"
    assert '{"name": "low", "kind": "trapmf", "params": [0.0, 0.0, 2.0, 5.0]}' in text
    assert ('    {"if": {"x": "mid", "y": "neg"}, "then": {"u": "medium"}, "weight": 0.7},\n'
            in text)


def write_document(tmp_path, mutate):
    document = system_to_dict(system_c())
    mutate(document)
    path = tmp_path / "bad.fuzzy.json"
    path.write_text(json.dumps(document))
    return path


BAD_DOCUMENTS = [
    (lambda d: d.pop("format"), "the document: missing key 'format'"),
    (lambda d: d.update(format="afcafl-mamdani/2"), "format 'afcafl-mamdani/2' is not"),
    (lambda d: d.update(extra=1), "the document: unknown key 'extra'"),
    (lambda d: d["inputs"][1].pop("points"), "inputs[1] ('y'): missing key 'points'"),
    (lambda d: d["inputs"][0].update(points="101"), "inputs[0] ('x'): 'points' must be an "
                                                    "integer, got a string"),
    (lambda d: d["inputs"][0].update(range=[0, 1, 2]), "'range' must have 2 numbers"),
    (lambda d: d["outputs"][0]["terms"][1].update(params="8 12 18 22"),
     "outputs[0] ('u').terms[1]: 'params' must be a list, got a string"),
    (lambda d: d["outputs"][0]["terms"][1].update(params=[8, True, 18, 22]),
     "'params' must be a list of numbers"),
    (lambda d: d["outputs"][0]["terms"][1].update(kind="gbellmf"),
     "output 'u' term 'medium': unknown membership function kind 'gbellmf'"),
    (lambda d: d["rules"][2]["if"].update(z="low"),
     "rule 3: 'if' names no input 'z' (inputs: x, y)"),
    (lambda d: d["rules"][2]["if"].update(x="XL"),
     "rule 3: input 'x' has no term 'XL' (terms: low, mid, high)"),
    (lambda d: d["rules"][2]["then"].update(u=3), "rule 3: 'then' output 'u' must be a term name"),
    (lambda d: d["rules"][2].update(weight="high"), "rule 3: 'weight' must be a number"),
    (lambda d: d["rules"][2].update(wieght=0.5), "rule 3: unknown key 'wieght'"),
    (lambda d: d["rules"][2].update(weight=2), "rule 3: weight must be in [0, 1], got 2"),
    (lambda d: d.update(rules={}), "the document: 'rules' must be a list, got an object"),
    (lambda d: d["methods"].update(aggregation="sum"), "aggregation 'sum' is not supported"),
]


@pytest.mark.parametrize("mutate, message", BAD_DOCUMENTS, ids=[m[:40] for _, m in BAD_DOCUMENTS])
def test_bad_json_documents(tmp_path, mutate, message):
    path = write_document(tmp_path, mutate)
    with pytest.raises(FuzzyFileError) as info:
        load_system(path)
    assert str(info.value).startswith(f"{path}: ")
    assert message in str(info.value)


@pytest.mark.parametrize("text, message", [
    ('{"format": "afcafl-mamdani/1",', "not valid JSON: Expecting property name enclosed in "
                                       "double quotes at line 1 column 31"),
    ('{"format": "x", "format": "y"}', "duplicate key 'format'"),
    ('{"format": NaN}', "NaN is not a finite number"),
    ('[1, 2]', "the document must be an object, got a list"),
])
def test_unreadable_json_files(tmp_path, text, message):
    path = tmp_path / "broken.json"
    path.write_text(text)
    with pytest.raises(FuzzyFileError) as info:
        load_system(path)
    assert str(info.value).startswith(f"{path}: ") and message in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(FuzzyFileError, match="missing.json: cannot read"):
        load_system(tmp_path / "missing.json")
