"""A co-simulation master for FMI 2.0 and 3.0 Co-Simulation FMUs (fmpy underneath; an FMI
3.0 array's elements named as FMI 2.0 names them, ``q[2]``: harness/engine/fmu.py).

Declarative: components (FMU, instance name, parameters), connections
("instance.output" -> "instance.input") and sources (small objects that compute inputs from
the clock and from outputs: references, disturbances). A fixed communication step, counted
in integers; output recording every ``record_every`` steps, independent of the step.

Coupling at each communication point:
  loose   one pass in ``order`` (Gauss-Seidel: each FMU's inputs are set from the outputs as
          they are at that moment, so an output of an FMU later in the order still reflects
          its inputs of the previous step) or, with ``jacobi``, every input from the outputs
          read at the start of the point;
  strong  the algebraic loops through direct-feedthrough connections (the FMUs'
          ModelStructure) are torn and solved with Newton / Broyden on the tear variables,
          using set/get without stepping; non-convergence is an error naming the residual
          and the time.
Initialization (t = 0, in initialization mode) applies every source first, then the same
coupling pass, so a loop is solved (strong) or initialised with the t = 0 measurement.

Two stepping loops run the communication points after initialization, with the same doubles:
the C loop (harness/engine/cloop.c, the default: the plan below as value references, the
FMUs' own fmi2* or fmi3* functions, the sources that have a native form evaluated in C, the
monitor between chunks of points) and the Python loop (the reference; the fallback when a
source or the monitor has no native form, the extension is not built, or the timing hook is
asked for). RunResult.loop says which ran.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from operator import add, mul, sub
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import networkx as nx
import numpy as np

from . import fmu as _fmu
from .clock import Clock
from .fmu import FmuError, Instance, InstancePool, open_instance

try:  # LoopSolver's iterations in C (harness/engine/_fmi_calls.c); Python when not built
    from ._fmi_calls import broyden as _broyden
except ImportError:
    _broyden = None


@dataclass(frozen=True)
class Component:
    name: str
    fmu: str
    parameters: Mapping[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    source: str  # "instance.output"
    target: str  # "instance.input"


@dataclass(frozen=True)
class Coupling:
    kind: str = "strong"                 # "strong" or "loose"
    order: Tuple[str, ...] = ()          # instances and sources, loose evaluation order
    jacobi: bool = False
    # instances coupled as sources are (FMUs that stand for a Source: a reference, a load):
    # in loose coupling, at initialization and in a Jacobi pass, each has its inputs set and
    # then its outputs passed on before the other connections, as a Source's values are
    source_instances: Tuple[str, ...] = ()
    # loose coupling: passes at initialization (libcosim makes one per FMU there, which
    # iterates a loop through direct feedthrough towards its solution at t = 0)
    initial_passes: int = 1
    tolerance: float = 1e-10             # on the loop residual, relative to 1 + |tear|
    max_iterations: int = 20

    def __post_init__(self):
        if self.kind not in ("strong", "loose"):
            raise ValueError(f"coupling must be 'strong' or 'loose', got {self.kind!r}")
        if not (isinstance(self.initial_passes, int) and self.initial_passes >= 1):
            raise ValueError(f"initial_passes must be an integer >= 1, got {self.initial_passes!r}")
        if not (self.tolerance > 0 and self.max_iterations >= 1):
            raise ValueError("coupling tolerance must be > 0 and max_iterations >= 1")


class Source:
    """Writes ``targets`` ("instance.input") from the clock and the ``reads`` outputs.

    Subclasses implement ``values(clock, read) -> sequence`` (one value per target);
    ``read`` is a list of floats in the order of ``reads``."""

    name = "source"
    targets: Tuple[str, ...] = ()
    reads: Tuple[str, ...] = ()

    def values(self, clock: Clock, read: List[float]):
        raise NotImplementedError


class LoopNotConverged(RuntimeError):
    pass


class Diverged(RuntimeError):
    """The run ended early; ``t`` (s) and the reason are in the message."""

    def __init__(self, t: float, reason: str):
        super().__init__(f"diverged at t = {t:.6g} s: {reason}")
        self.t, self.reason = t, reason


def _split(name: str) -> Tuple[str, str]:
    inst, _, var = name.partition(".")
    if not var:
        raise ValueError(f"{name!r} must be 'instance.variable'")
    return inst, var


@dataclass
class RunResult:
    """Recorded values as an fmpy-style structured array ('time' then the names)."""

    data: np.ndarray
    diverged: bool = False
    diverged_at_s: Optional[float] = None
    reason: str = ""
    steps: int = 0
    loop_iterations: int = 0
    residual_evaluations: int = 0
    wall_s: float = 0.0                  # initialization and stepping
    init_s: float = 0.0                  # initialization alone (up to the first step)
    loop: str = "python"                 # which stepping loop ran it: "c" or "python"
    why_python: str = ""                 # why not the C loop, when it was asked for


class LoopSolver:
    """Quasi-Newton on residual(u) = 0 for a loop solved at every communication point.

    The inverse Jacobian comes from finite differences the first time (or after a failure)
    and is then kept across calls with Broyden's "good" update (Sherman-Morrison): a loop's
    coefficients drift slowly from one point to the next, so one or two updates per call
    suffice. Converged when |r| <= tolerance * (1 + |u|); ``residual(u)`` is evaluated last
    at the returned u (the FMUs' inputs are left at the solution).

    ``residual`` takes u as a list of floats and returns a sequence of floats. The loops
    here are small (three currents), so the arithmetic is plain floats (numpy's per-call
    cost would be most of a solve): in C (``_fmi_calls.broyden``, the same operations in
    the same order, so the same doubles) when it is built, else in Python; ``compiled=False``
    chooses the Python iterations."""

    def __init__(self, tolerance: float = 1e-10, max_iterations: int = 20,
                 compiled: bool = True):
        self.tolerance, self.max_iterations = tolerance, max_iterations
        self.jinv: Optional[List[List[float]]] = None
        self.iterations = 0
        self._broyden = _broyden if compiled else None

    def solve(self, residual: Callable, u0, where="") -> List[float]:
        """The solution near u0; ``where`` (a string, or a function giving one: it is only
        needed for the error) says where the loop is."""
        tol = self.tolerance
        u = [float(x) for x in u0]
        r = _floats(residual(u))
        if self._broyden is not None:
            it = 0
            while True:
                code, it, u, r, self.jinv = self._broyden(residual, u, r, self.jinv, tol,
                                                          self.max_iterations, it)
                if code == 0:
                    self.iterations += it
                    return u
                if code == 2 or not self._start(residual, u, r):  # 1: jinv needed first
                    break
        else:
            solved, u, r = self._iterate(residual, u, r)
            if solved:
                return u
        raise self.failure(r, where)

    def failure(self, r: Sequence[float], where="") -> LoopNotConverged:
        """The error of a solve that stopped at residual r (the inverse Jacobian dropped)."""
        self.jinv = None
        size = max(map(abs, r), default=0.0)
        where = where() if callable(where) else where
        return LoopNotConverged(
            f"algebraic loop not solved{' ' + where if where else ''} after "
            f"{self.max_iterations} iterations: residual {size:.3e} "
            f"(tolerance {self.tolerance:g})")

    def _iterate(self, residual: Callable, u: List[float], r: List[float]):
        """The iterations in Python: (converged, u, r) where they stopped."""
        tol = self.tolerance
        for it in range(self.max_iterations + 1):
            size = max(map(abs, r), default=0.0)
            finite = math.isfinite(sum(r))
            if finite and size <= tol * (1.0 + max(map(abs, u), default=0.0)):
                self.iterations += it
                return True, u, r
            if it == self.max_iterations or not finite:
                break
            if self.jinv is None and not self._start(residual, u, r):
                break
            jinv = self.jinv
            du = [-sum(map(mul, row, r)) for row in jinv]
            u_new = list(map(add, u, du))
            r_new = _floats(residual(u_new))
            dr = list(map(sub, r_new, r))
            jdr = [sum(map(mul, row, dr)) for row in jinv]
            denom = sum(map(mul, du, jdr))
            if denom != 0.0 and math.isfinite(denom):
                du_j = [sum(map(mul, du, column)) for column in zip(*jinv)]
                for i, (d, j) in enumerate(zip(du, jdr)):
                    c = (d - j) / denom
                    jinv[i] = [x + c * y for x, y in zip(jinv[i], du_j)]
            else:
                self.jinv = None
            u, r = u_new, r_new
        return False, u, r

    def _start(self, residual, u, r) -> bool:
        """The inverse Jacobian by forward differences; False if it is singular."""
        eps = 1e-7 * (1.0 + max(map(abs, u), default=0.0))
        columns = []
        for k in range(len(u)):
            shifted = list(u)
            shifted[k] += eps
            columns.append([(a - b) / eps for a, b in zip(_floats(residual(shifted)), r)])
        self.jinv = _inverse(columns)
        return self.jinv is not None


def _inverse(columns: List[List[float]]) -> Optional[List[List[float]]]:
    """The inverse of the matrix with these columns as lists of rows; None if singular
    (the C loop calls it too: numpy's inverse, the same doubles in both loops)."""
    try:
        return np.linalg.inv(np.array(columns).T).tolist()
    except np.linalg.LinAlgError:
        return None


def _floats(values) -> List[float]:
    return values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]


#: the stepping loops: "c" (harness/engine/cloop.c, when the plan allows it: every source has
#: a native form, the monitor a guard, the extension is built; else the Python loop) and
#: "python" (the reference, Master.run's own loop)
LOOPS = ("c", "python")
C_CHUNK = 2048  # points per call of the C loop: the monitor and progress run between calls
_DONE, _FMI, _LOOP, _NONFINITE, _GUARD = range(5)  # cloop.c's codes


class Master:
    """Couples FMU instances; see the module docstring for the semantics."""

    def __init__(self, components: Sequence[Component], connections: Sequence[Connection],
                 sources: Sequence[Source] = (), coupling: Coupling = Coupling(),
                 logging_on: bool = False, echo=None, pool: Optional[InstancePool] = None,
                 loop: str = "c"):
        if loop not in LOOPS:
            raise ValueError(f"loop must be one of {', '.join(LOOPS)}, got {loop!r}")
        self.loop = loop
        self.components = {c.name: c for c in components}
        if len(self.components) != len(components):
            raise ValueError("instance names must be unique")
        self.connections = list(connections)
        self.sources = list(sources)
        self.coupling = coupling
        self.pool = pool
        self.instances: Dict[str, Instance] = {}
        for c in components:
            self.instances[c.name] = (pool.acquire(c.fmu, c.name, logging_on, echo) if pool
                                      else open_instance(c.fmu, c.name, logging_on, echo))
        self._check_connections()
        self.residual_evaluations = 0
        self._solver = LoopSolver(coupling.tolerance, coupling.max_iterations)
        self._tear_history: List[List[float]] = []
        self._plan()

    # --- setup -------------------------------------------------------------------------------

    def _variable(self, name: str, causality: str):
        inst, var = _split(name)
        if inst not in self.instances:
            raise ValueError(f"{name}: no instance {inst!r} (have {list(self.instances)})")
        v = self.instances[inst].fmu.variable(var)
        if v.causality != causality:
            raise ValueError(f"{name} is a {v.causality}, expected an {causality}")
        return v

    def _check_connections(self):
        seen = {}
        for c in self.connections:
            self._variable(c.source, "output")
            self._variable(c.target, "input")
            if c.target in seen:
                raise ValueError(f"{c.target} is connected twice ({seen[c.target]} and {c.source})")
            seen[c.target] = c.source
        for s in self.sources:
            for t in s.targets:
                self._variable(t, "input")
                if t in seen:
                    raise ValueError(f"{t} is written by source {s.name} and by {seen[t]}")
                seen[t] = s.name
            for r in s.reads:
                self._variable(r, "output")

    def _graph(self) -> nx.DiGraph:
        """Variables as nodes; connections and direct feedthrough as edges."""
        g = nx.DiGraph()
        for c in self.connections:
            g.add_edge(c.source, c.target, connection=c)
        for name, inst in self.instances.items():
            for out, inputs in inst.fmu.direct_dependencies().items():
                for i in inputs:
                    g.add_edge(f"{name}.{i}", f"{name}.{out}")
        return g

    def _tear(self, g: nx.DiGraph) -> List[Connection]:
        """Connections to cut so that no algebraic loop remains (g loses them): all the loop
        connections into the instance with the fewest of them, until no cycle is left."""
        # in the order of the connections as given, not of the components' sets: a set's
        # order changes with PYTHONHASHSEED, and so did the tears' order and the solver's
        # round-off (1e-9 relative over 0.5 s)
        order = {c: i for i, c in enumerate(self.connections)}
        tears = []
        while True:
            loops = [c for c in nx.strongly_connected_components(g) if len(c) > 1]
            if not loops:
                return tears
            into: Dict[str, List[Connection]] = {}
            for _, v, d in g.subgraph(min(loops, key=min)).edges(data=True):
                if "connection" in d:
                    into.setdefault(_split(v)[0], []).append(d["connection"])
            for c in sorted(into[min(into, key=lambda k: (len(into[k]), k))], key=order.get):
                tears.append(c)
                g.remove_edge(c.source, c.target)

    def _plan(self):
        """Tear the algebraic loops and fix the order in which connections are set."""
        self.tears: List[Connection] = []
        if self.coupling.kind == "strong":
            g = self._graph()
            self.tears = self._tear(g)
            topo = {n: i for i, n in enumerate(nx.topological_sort(g))}
            plain = sorted((c for c in self.connections if c not in set(self.tears)),
                           key=lambda c: topo[c.target])
            reach = set()
            for c in self.tears:
                reach |= nx.descendants(g, c.target) | {c.target}
            self._inside = [c for c in plain if c.source in reach]   # depend on the tears
            self._outside = [c for c in plain if c.source not in reach]
            self._outside_stages = self._stages(g, self._outside)
        self._read_tear_sources = self._list_reader([c.source for c in self.tears])
        self._read_tears = self._list_reader([c.target for c in self.tears])
        self._write_tears = self._writer([c.target for c in self.tears])
        unknown = set(self.coupling.source_instances) - set(self.instances)
        if unknown:
            raise ValueError(f"coupling source_instances names unknown {sorted(unknown)}; "
                             f"have {list(self.instances)}")
        # a source instance applied: its inputs set, then its outputs passed on
        self._apply_source_instances = [
            (self._transfer([c for c in self.connections if _split(c.target)[0] == n]),
             self._transfer([c for c in self.connections if _split(c.source)[0] == n]))
            for n in self.coupling.source_instances]
        by_source = set(self.coupling.source_instances)
        plain = [c for c in self.connections
                 if _split(c.source)[0] not in by_source and _split(c.target)[0] not in by_source]
        # loose: connections grouped by target instance, sources by name
        self._by_target: Dict[str, List[Connection]] = {}
        for c in self.connections:
            self._by_target.setdefault(_split(c.target)[0], []).append(c)
        names = list(self.instances) + [s.name for s in self.sources]
        order = list(self.coupling.order) or names
        unknown = set(order) - set(names)
        if unknown:
            raise ValueError(f"coupling order names unknown {sorted(unknown)}; have {names}")
        self.order = order + [n for n in names if n not in order]
        self._written: Dict[int, tuple] = {}  # what each source wrote last (this run)
        appliers = {s.name: self._applier(s) for s in self.sources}
        self._apply_sources = list(appliers.values())
        # the coupling passes, planned once: lists of functions to call at every point
        self._loose_pass = [self._transfer(self._by_target.get(n, [])) if n in self.instances
                            else appliers[n] for n in self.order]
        self._jacobi_connections = plain
        self._jacobi = (self._list_reader([c.source for c in plain]),
                        self._writer([c.target for c in plain]))
        if self.coupling.kind == "strong":
            stages = [self._transfer(stage) for stage in self._outside_stages]
            if len(stages) == 1:
                self._transfer_outside = stages[0]
            else:
                def transfer_outside(clock=None):
                    for stage in stages:
                        stage()
                self._transfer_outside = transfer_outside
            self._transfer_inside = self._transfer(self._inside)

    @staticmethod
    def _stages(g: nx.DiGraph, conns: Sequence[Connection]) -> List[List[Connection]]:
        """Connections in topological order cut into stages that can each be read at once and
        then written: a connection whose source an earlier target of its stage reaches
        (through direct feedthrough: a chain such as plant.x -> load.x, load.F -> plant.F)
        starts a new stage. One stage when there is no such chain."""
        stages: List[List[Connection]] = []
        reached: set = set()
        for c in conns:
            if not stages or c.source in reached:
                stages.append([])
                reached = set()
            stages[-1].append(c)
            reached |= nx.descendants(g, c.target) | {c.target}
        return stages or [[]]

    # --- port helpers ------------------------------------------------------------------------

    def _ports_by_instance(self, names: Sequence[str], write: bool = False):
        groups: Dict[str, List[str]] = {}
        for n in names:
            inst, var = _split(n)
            groups.setdefault(inst, []).append(var)
        return [(self.instances[i].port(vs, write), [names.index(f"{i}.{v}") for v in vs])
                for i, vs in groups.items()]

    def _list_reader(self, names: Sequence[str]):
        """A function returning the current values of the named outputs as a new list of
        floats (plain floats are cheaper than an array in the master's per-step work)."""
        names = list(names)
        if not names:
            return lambda: []
        groups = self._ports_by_instance(names)
        ports = [port for port, _ in groups]
        where = [i for _, idx in groups for i in idx]  # of each value read, in names
        if where != list(range(len(names))):  # instances interleaved: read, then reorder
            order = [where.index(i) for i in range(len(names))]

            def read_reordered():
                values = [v for port in ports for v in port.get_list()]
                return [values[i] for i in order]
            return read_reordered
        if len(ports) == 1:
            return ports[0].get_list
        if len(ports) == 2:
            first, second = ports[0].get_list, ports[1].get_list
            return lambda: first() + second()
        return lambda: [v for port in ports for v in port.get_list()]

    def _writer(self, names: Sequence[str]):
        names = list(names)
        if not names:
            return lambda values: None
        groups = self._ports_by_instance(names, write=True)
        if len(groups) == 1 and groups[0][1] == list(range(len(names))):
            return groups[0][0].set

        def write(values):
            values = np.asarray(values, dtype=float)
            for port, idx in groups:
                port.set(values[idx])
        return write

    def _transfer(self, conns: Sequence[Connection]):
        """A function that reads the sources and sets the targets of these connections
        (it takes the clock, unused, like the source appliers of the same pass)."""
        if not conns:
            return lambda clock=None: None
        sources = self._ports_by_instance([c.source for c in conns])
        targets = self._ports_by_instance([c.target for c in conns], write=True)
        if len(sources) == 1 and len(targets) == 1:  # one FMU to one: buffer to buffer
            return targets[0][0].transferer(sources[0][0])
        read = self._list_reader([c.source for c in conns])
        write = self._writer([c.target for c in conns])
        return lambda clock=None: write(read())

    # --- coupling passes ---------------------------------------------------------------------

    def _applier(self, source: Source):
        """A function that writes the source's values at a point, unless they are the values
        it wrote last (a disturbance is zero most of the time: no FMI call then)."""
        read, write = self._list_reader(source.reads), self._writer(source.targets)
        written, key = self._written, id(source)

        def apply(clock):
            values = source.values(clock, read())  # [] when it reads nothing
            if not isinstance(values, tuple):  # (an array, a list) for the comparison
                values = tuple(values)
            if values != written.get(key):  # nan != nan: a non-finite value always goes
                write(values)
                written[key] = values
        return apply

    def _loose(self, clock: Clock):
        if self.coupling.jacobi:  # every input from the outputs at the start of the point
            read, write = self._jacobi
            values = read()
            for apply in self._apply_sources:
                apply(clock)
            for into, out_of in self._apply_source_instances:
                into()
                out_of()
            write(values)
            return
        for step in self._loose_pass:
            step(clock)

    def _strong(self, clock: Clock):
        for apply in self._apply_sources:
            apply(clock)
        self._transfer_outside()
        if not self.tears:
            self._transfer_inside()
            return
        write, transfer, read = self._write_tears, self._transfer_inside, self._read_tear_sources

        def residual(u):
            write(u)
            transfer()
            self.residual_evaluations += 1
            return list(map(sub, read(), u))

        # start from the solutions of the last two points, extrapolated linearly
        last = self._tear_history
        guess = (self._read_tears() if len(last) < 2
                 else [2.0 * a - b for a, b in zip(last[-1], last[-2])])
        last.append(self._solver.solve(residual, guess, lambda: self._where(clock.t)))
        del last[:-2]

    def _where(self, t: float) -> str:
        return f"at t = {t:.6g} s on {[c.target for c in self.tears]}"

    def _couple(self, clock: Clock, initial: bool = False):
        if self.coupling.kind == "strong":
            self._strong(clock)
        else:
            if initial:
                for apply in self._apply_sources:
                    apply(clock)
                for into, out_of in self._apply_source_instances:
                    into()
                    out_of()
                for _ in range(self.coupling.initial_passes - 1):
                    self._loose(clock)
            self._loose(clock)

    # --- running -----------------------------------------------------------------------------

    def initialize(self, h_s: float, stop_s: Optional[float] = None):
        self._written.clear()
        for name, inst in self.instances.items():
            inst.setup(0.0, stop_s)
            params = dict(self.components[name].parameters)
            if params:
                inst.set(params)
            inst.enter_initialization()
        self._couple(Clock(0, h_s), initial=True)
        for inst in self.instances.values():
            inst.exit_initialization()

    def _timed(self, parts: Dict[str, float], name: str, fn):
        """fn, adding its wall time (s) to parts[name] at every call (the timing hook)."""
        parts.setdefault(name, 0.0)
        clock = _time.perf_counter

        def timed(*args):
            t0 = clock()
            result = fn(*args)
            parts[name] += clock() - t0
            return result
        return timed

    def _timed_loop(self, steppers, couple, monitor, parts):
        """The run's per-point callables with the timing hook around each part: the
        steppers, each pass of a Gauss-Seidel coupling (or the whole coupling), the monitor."""
        steppers = [self._timed(parts, f"doStep {name}", step)
                    for name, step in zip(self.instances, steppers)]
        if self.coupling.kind == "loose" and not self.coupling.jacobi:
            passes = [self._timed(parts, f"pass: {name}'s inputs set from what feeds them"
                                  if name in self.instances else f"pass: the {name} source",
                                  step) for name, step in zip(self.order, self._loose_pass)]

            def couple(clock):
                for step in passes:
                    step(clock)
        else:
            couple = self._timed(parts, f"coupling ({self.coupling.kind})", couple)
        if monitor is not None:
            monitor = _TimedMonitor(monitor, self._timed(parts, "monitor (read and update)",
                                                         monitor.update))
        return steppers, couple, monitor

    def run(self, h_s: float, t_end_s: float, record: Sequence[str] = (), record_every: int = 1,
            monitor=None, progress: Optional[Callable[[int, int], None]] = None,
            timing: Optional[Dict[str, float]] = None, loop: Optional[str] = None) -> RunResult:
        """Initialize and run to t_end_s with step h_s; record the named variables every
        ``record_every`` steps (and at the end).

        ``timing`` (optional, for benchmarks): a dict that gets the wall time (s) spent in
        each part of the loop (doStep of each instance, each coupling pass, the monitor);
        without it the loop has no timers at all. It times the Python loop.

        ``monitor`` (optional) has ``reads`` (variable names) and ``update(clock, values)``
        (values: a list of floats, in the order of ``reads``),
        called at every communication point; a string it returns ends the run as diverged.
        For the C loop it also has ``guard`` (see ``_c_plan``) and may have
        ``update_block(first_step, rows)``.
        Non-finite recorded values, any FMU error and an unsolvable loop after t = 0 also end
        the run as diverged, with the time and the reason (run never raises for those); a
        failure to initialize (bad parameters, no solution at t = 0) raises FmuError or
        LoopNotConverged.

        ``loop``: "c" or "python" for this run (the Master's ``loop`` otherwise); "c" runs
        the C loop when the plan allows it (RunResult.loop says which ran, why_python why
        not). Both give the same doubles.
        """
        if not (h_s > 0 and math.isfinite(h_s)):
            raise ValueError(f"communication step must be > 0, got {h_s!r}")
        if record_every < 1:
            raise ValueError(f"record_every must be >= 1, got {record_every}")
        loop = self.loop if loop is None else loop
        if loop not in LOOPS:
            raise ValueError(f"loop must be one of {', '.join(LOOPS)}, got {loop!r}")
        n = int(round(t_end_s / h_s))
        self._solver = LoopSolver(self.coupling.tolerance, self.coupling.max_iterations)
        record = list(record)
        t0 = _time.perf_counter()
        self.initialize(h_s, n * h_s)  # a failure here is a configuration error: it raises
        init_s = _time.perf_counter() - t0
        plan, why_python = None, ""
        if loop == "c":
            plan, why_python = ((None, "the timing hook times the Python loop")
                                if timing is not None
                                else self._c_plan(h_s, n, record, record_every, monitor))
        if plan is not None:
            data, k, diverged, reason, at = self._run_c(plan, h_s, n, record, record_every,
                                                        monitor, progress)
        else:
            data, k, diverged, reason, at = self._run_python(h_s, n, record, record_every,
                                                             monitor, progress, timing)
        return RunResult(data, diverged, at, reason, k, self._solver.iterations,
                         self.residual_evaluations, _time.perf_counter() - t0, init_s,
                         "c" if plan is not None else "python", why_python)

    @staticmethod
    def _structured(record: Sequence[str]) -> np.dtype:
        return np.dtype([("time", np.float64)] + [(r, np.float64) for r in record])

    def _run_python(self, h_s, n, record, record_every, monitor, progress, timing):
        """The stepping loop in Python (the reference): (data, k, diverged, reason, at)."""
        reader = self._list_reader(record)
        watch = self._list_reader(monitor.reads) if monitor is not None else None
        rows = []
        diverged, reason, at = False, "", None
        k = 0
        couple = self._strong if self.coupling.kind == "strong" else self._loose
        try:
            steppers = [inst.stepper() for inst in self.instances.values()]
            if timing is not None:
                steppers, couple, monitor = self._timed_loop(steppers, couple, monitor, timing)
            for k in range(n + 1):
                clock = Clock(k, h_s)
                if k > 0:
                    t = (k - 1) * h_s
                    for step in steppers:
                        step(t, h_s)
                    couple(clock)
                last = k == n
                if k % record_every == 0 or last:
                    values = reader()
                    rows.append((clock.t, *values))
                    # one sum for all (it overflows only if a value is huge: then look at each)
                    if not math.isfinite(sum(values)) and not all(map(math.isfinite, values)):
                        raise Diverged(clock.t, self._non_finite(record, values))
                if watch is not None:
                    why = monitor.update(clock, watch())
                    if why:
                        if not (k % record_every == 0 or last):
                            rows.append((clock.t, *reader()))
                        raise Diverged(clock.t, why)
                if progress is not None:
                    progress(k, n)
        except Diverged as e:
            diverged, reason, at = True, e.reason, e.t
        except (FmuError, LoopNotConverged) as e:
            diverged, reason, at = True, str(e), k * h_s
        dtype = self._structured(record)
        data = np.array(rows, dtype=dtype) if rows else np.zeros(0, dtype=dtype)
        return data, k, diverged, reason, at

    @staticmethod
    def _non_finite(record: Sequence[str], values: Sequence[float]) -> str:
        return "non-finite " + ", ".join(r for r, v in zip(record, values)
                                         if not math.isfinite(v))

    # --- the C loop (harness/engine/cloop.c) -------------------------------------------------

    def _c_ports(self, names: Sequence[str]) -> List[tuple]:
        """(instance number, value references, positions in names) per instance, in the
        order the Python readers and writers group them (_ports_by_instance); an FMI 3.0
        instance's with the places of the names among its arrays' values and their count
        (Instance3.c_port)."""
        index = {name: i for i, name in enumerate(self.instances)}
        groups: Dict[str, Tuple[List[str], List[int]]] = {}
        for pos, name in enumerate(names):
            inst, var = _split(name)
            vars_, where = groups.setdefault(inst, ([], []))
            vars_.append(var)
            where.append(pos)
        ports = []
        for inst, (vars_, where) in groups.items():
            vrs, *places = self.instances[inst].c_port(vars_)
            ports.append((index[inst], vrs, where, *places))
        return ports

    def _c_plan(self, h_s: float, n: int, record: Sequence[str], record_every: int,
                monitor) -> Tuple[Optional[dict], str]:
        """The plan of cloop.c's loop_plan for this run, or (None, why the Python loop runs).
        Transfers are (get ports, set ports, width): the gets fill the values, the sets take
        them, as _transfer's read then write."""
        calls = _fmu._fmi_calls
        if calls is None or not hasattr(calls, "loop_plan"):
            return None, "harness.engine._fmi_calls is not built"
        specs = []
        for source in self.sources:
            native = getattr(source, "native", None)
            spec = native(h_s) if native is not None else None
            if spec is None:
                return None, f"the {source.name} source has no native form"
            specs.append(spec)
        guard = getattr(monitor, "guard", None) if monitor is not None else None
        if monitor is not None and guard is None:
            return None, "the monitor has no guard"
        transfers: List[tuple] = []

        def add(gets: Sequence[str] = (), sets: Sequence[str] = ()) -> int:
            transfers.append((self._c_ports(gets), self._c_ports(sets), max(len(gets), len(sets))))
            return len(transfers) - 1

        def connections(conns: Sequence[Connection]) -> int:
            return add([c.source for c in conns], [c.target for c in conns])

        sources = [(spec, add(s.reads) if s.reads else -1, add(sets=s.targets),
                    self._written.get(id(s))) for s, spec in zip(self.sources, specs)]
        source_number = {s.name: i for i, s in enumerate(self.sources)}
        passes = [(0, connections(self._by_target.get(name, []))) if name in self.instances
                  else (1, source_number[name]) for name in self.order]
        into = [connections([c for c in self.connections if _split(c.target)[0] == name])
                for name in self.coupling.source_instances]
        out_of = [connections([c for c in self.connections if _split(c.source)[0] == name])
                  for name in self.coupling.source_instances]
        strong = self.coupling.kind == "strong"
        tears = None
        if strong and self.tears:
            tears = (add(sets=[c.target for c in self.tears]),
                     add([c.source for c in self.tears]), add([c.target for c in self.tears]))
        plan = {
            "instances": [inst.c_functions() for inst in self.instances.values()],
            "transfers": transfers, "sources": sources, "passes": passes,
            "coupling": 2 if strong else int(self.coupling.jacobi),
            "jacobi": connections(self._jacobi_connections) if self.coupling.jacobi else -1,
            "source_instances_into": into, "source_instances_out_of": out_of,
            "outside": ([connections(stage) for stage in self._outside_stages]
                        if strong else []),
            "inside": connections(self._inside) if strong else -1,
            "tears": tears, "tolerance": float(self.coupling.tolerance),
            "max_iterations": int(self.coupling.max_iterations), "invert": _inverse,
            "jinv": self._solver.jinv, "history": list(self._tear_history),
            "record": add(record), "record_every": int(record_every), "last_point": int(n),
            "h": float(h_s), "watch": add(monitor.reads) if monitor is not None else -1,
            "guard": guard,
        }
        return plan, ""

    def _run_c(self, plan: dict, h_s, n, record, record_every, monitor, progress):
        """The stepping loop in C, in chunks of C_CHUNK points with the monitor and progress
        between them: (data, k, diverged, reason, at), what _run_python gives."""
        calls = _fmu._fmi_calls
        loop = calls.loop_plan(plan)
        names = list(self.instances)
        width = 1 + len(record)
        rows = np.empty((n // record_every + 3, width))  # each recording point, the last, one
        watch = (np.empty((min(C_CHUNK, n + 1), len(monitor.reads)))
                 if monitor is not None else None)
        row, k = 0, 0
        diverged, reason, at = False, "", None
        try:
            while k <= n:
                code, stop, row, detail = calls.loop_run(loop, k, min(n + 1, k + C_CHUNK), rows,
                                                         row, watch)
                watched = stop + 1 if code == _GUARD else stop  # the monitor's points
                if monitor is not None and watched > k:
                    hit = _watch(monitor, k, h_s, watch[:watched - k])
                    if hit is not None:
                        point, why = hit
                        if code != _GUARD or point != stop:  # the guard stops at every end
                            raise RuntimeError(f"the C loop's guard missed the monitor's "
                                               f"end of the run at t = {point * h_s:.6g} s")
                        if not (point % record_every == 0 or point == n):
                            row += 1  # the row the guard wrote at its point
                        k = point
                        raise Diverged(point * h_s, why)
                if progress is not None and watched > k:
                    progress(watched - 1, n)
                if code == _DONE:
                    k = stop
                    continue
                if code == _GUARD:  # a false alarm: the monitor let the run go on
                    k = stop + 1
                    continue
                k = stop
                if code == _FMI:
                    number, function, status = detail
                    self.instances[names[number]]._fail(function, status)  # raises FmuError
                if code == _LOOP:
                    raise self._solver.failure(detail, self._where(stop * h_s))
                raise Diverged(stop * h_s, self._non_finite(record, rows[row - 1, 1:].tolist()))
            k = n
        except Diverged as e:
            diverged, reason, at = True, e.reason, e.t
        except (FmuError, LoopNotConverged) as e:
            diverged, reason, at = True, str(e), k * h_s
        finally:
            self._c_state(calls.loop_state(loop))
        data = np.ascontiguousarray(rows[:row]).view(self._structured(record)).reshape(-1)
        return data, k, diverged, reason, at

    def _c_state(self, state):
        """What the C loop leaves for the Master: the solver's counts and inverse Jacobian,
        the tear solutions, what each source wrote last."""
        iterations, evaluations, jinv, history, lasts = state
        self._solver.iterations += iterations
        self.residual_evaluations += evaluations
        if self.tears and self.coupling.kind == "strong":
            self._solver.jinv = jinv
            self._tear_history[:] = history
        for source, last in zip(self.sources, lasts):
            if last is not None:
                self._written[id(source)] = last

    def free(self):
        """Free the instances, or give them back to the pool they came from."""
        for inst in self.instances.values():
            if self.pool is not None:
                self.pool.release(inst)
            else:
                inst.free()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()


class _TimedMonitor:
    """A run's monitor with its update timed (Master.run's timing hook)."""

    def __init__(self, monitor, update):
        self.reads, self.update = monitor.reads, update


def _watch(monitor, first_step: int, h_s: float, rows: np.ndarray):
    """The monitor at points first_step, first_step + 1, ... (rows: their watched values):
    (point, reason) of the first that ends the run, or None. ``update_block`` when the
    monitor has it (the same arithmetic at once), else ``update`` point by point."""
    block = getattr(monitor, "update_block", None)
    if block is not None:
        return block(first_step, rows)
    for j, values in enumerate(rows.tolist()):
        why = monitor.update(Clock(first_step + j, h_s), values)
        if why:
            return first_step + j, why
    return None
