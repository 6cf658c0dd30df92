"""Scenarios: one closed-loop run of the arm, as data (and read from TOML campaign files).

A scenario names a disturbance, a controller mode, the coupling, the step and the FMU
parameters. Parameters are written once here, with the FMU's variable names (``Kp``,
``m_payload``, ``q0[1]`` ...), and go to the FMUs as they are.
"""
from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Mapping, Optional

from controller.law import Mode
from controller.trajectory import TRAJECTORIES
from fmus import disturbance_fmu, trajectory_fmu

from ..engine.errors import BadInput
from . import disturbances
from .flavours import DEFAULT_FLAVOUR, RUN_FLAVOURS

PAPER_CAMPAIGN = Path(__file__).resolve().parent / "scenarios" / "paper.toml"
START_CONDITIONS = ("rest", "on_path")
#: where the reference and the disturbance come from: the master's Python sources
#: (sources.py) or the standalone source FMUs (Trajectory.fmu, Disturbance.fmu)
SOURCES = ("python", "fmu")
DEFAULT_SETTLE_S = 0.1   # the settled error is the max over t >= this, unless settle_s is set


class ScenarioError(BadInput):
    pass


@dataclass(frozen=True)
class Scenario:
    disturbance: str = "none"                  # a kind of harness.disturbances.KINDS
    disturbance_params: Mapping[str, object] = field(default_factory=dict)
    mode: str = "afcafl"                       # a controller mode label (controller/modes.py)
    coupling: str = "strong"                   # strong | loose
    jacobi: bool = False                       # loose coupling in Jacobi order
    step_s: float = 1e-4
    t_end_s: float = math.pi
    trajectory: str = "circle"
    trajectory_params: Mapping[str, object] = field(default_factory=dict)
    plant_parameters: Mapping[str, object] = field(default_factory=dict)
    controller_parameters: Mapping[str, object] = field(default_factory=dict)
    record_every: int = 10
    noise: Mapping[str, float] = field(default_factory=dict)  # signal (q, qd, qdd, tau) -> sigma
    noise_seed: int = 0
    start: str = "rest"                        # rest | on_path (q0, qd0 on the reference at t=0)
    settle_s: Optional[float] = None           # settled error over t >= settle_s (None: 0.1 s)
    sources: str = "python"                    # python | fmu (the reference and disturbance)
    controller_name: str = ""                  # the controller entry's name in a campaign
    disturbance_name: str = ""                 # the disturbance entry's name in a campaign
    fmus: str = DEFAULT_FLAVOUR                # which FMUs run it: python | standalone | fmi3

    def __post_init__(self):
        try:
            Mode.from_label(self.mode)
        except ValueError as e:
            raise ScenarioError(str(e)) from None
        if self.fmus not in RUN_FLAVOURS:
            raise ScenarioError(f"fmus = {self.fmus!r} must be one of "
                                f"{', '.join(map(repr, RUN_FLAVOURS))} (which FMUs run it)")
        solver = self.plant_parameters.get("solver", "rk4")
        if self.fmus != DEFAULT_FLAVOUR and solver not in ("rk4", 1):  # (1: rk4's number)
            raise ScenarioError(f"plant_parameters.solver = {solver!r} needs fmus = 'python': "
                                f"the {self.fmus} plant FMU integrates with rk4 only")
        if self.coupling not in ("strong", "loose"):
            raise ScenarioError(f"coupling must be 'strong' or 'loose', got {self.coupling!r}")
        if self.trajectory not in TRAJECTORIES:
            raise ScenarioError(f"unknown trajectory {self.trajectory!r}; choose one of "
                                f"{sorted(TRAJECTORIES)}")
        if not (isinstance(self.step_s, (int, float)) and 0 < self.step_s <= 0.1):
            raise ScenarioError(f"step_s = {self.step_s!r} must be in (0, 0.1] s")
        if not (self.t_end_s > 0 and math.isfinite(self.t_end_s)):
            raise ScenarioError(f"t_end_s = {self.t_end_s!r} must be positive")
        if self.start not in START_CONDITIONS:
            raise ScenarioError(f"start = {self.start!r} must be one of "
                                f"{', '.join(repr(c) for c in START_CONDITIONS)}")
        if self.sources not in SOURCES:
            raise ScenarioError(f"sources = {self.sources!r} must be one of "
                                f"{', '.join(repr(c) for c in SOURCES)}")
        if self.start == "on_path":
            given = sorted(k for k in self.plant_parameters if k.startswith(("q0[", "qd0[")))
            if given:
                raise ScenarioError(f"start = 'on_path' sets q0 and qd0 from the reference; "
                                    f"remove {', '.join(given)} from plant_parameters or use "
                                    "start = 'rest'")
        if "tau_a" in self.plant_parameters:  # the actuator lag's time constant (s)
            tau_a = self.plant_parameters["tau_a"]
            if not (isinstance(tau_a, (int, float)) and not isinstance(tau_a, bool)
                    and math.isfinite(tau_a) and tau_a >= 0):
                raise ScenarioError(f"plant_parameters.tau_a = {tau_a!r} must be a finite "
                                    "number >= 0 s (the actuator lag's time constant; 0 = "
                                    "an ideal current source)")
        if self.settle_s is not None and not (
                isinstance(self.settle_s, (int, float)) and not isinstance(self.settle_s, bool)
                and 0 <= self.settle_s < self.t_end_s):
            raise ScenarioError(f"settle_s = {self.settle_s!r} must be in [0, t_end_s) = "
                                f"[0, {self.t_end_s:g}) s: the settled error is the max over "
                                "t >= settle_s within the run")
        if not (isinstance(self.record_every, int) and self.record_every >= 1):
            raise ScenarioError(f"record_every = {self.record_every!r} must be an integer >= 1")
        unknown = set(self.noise) - {"q", "qd", "qdd", "tau"}
        if unknown:
            raise ScenarioError(f"noise on unknown signals {sorted(unknown)}; the measured "
                                "signals are q, qd, qdd, tau")
        if any(not (isinstance(v, (int, float)) and v >= 0) for v in self.noise.values()):
            raise ScenarioError(f"noise sigmas must be numbers >= 0, got {dict(self.noise)}")
        if self.coupling == "strong" and {"qdd", "tau"} & set(self.noise):
            raise ScenarioError("noise on qdd or tau needs loose coupling: with strong coupling "
                                "those signals are inside the solved algebraic loop")
        try:
            # (times counted in steps on the step's grid: checked now, not in the run)
            d = self.make_disturbance()
            getattr(d, "check_step", lambda h: None)(self.step_s)
            self.make_trajectory()
            if self.sources == "fmu":  # the source FMUs take every field of these
                trajectory_fmu.fmu_parameters(self.trajectory, dict(self.trajectory_params))
                disturbance_fmu.fmu_parameters(self.disturbance, dict(self.disturbance_params))
        except (ValueError, TypeError) as e:
            raise ScenarioError(str(e)) from None

    @property
    def settle_time_s(self) -> float:
        """The start of the settled part of the run (s): settle_s, or DEFAULT_SETTLE_S."""
        return DEFAULT_SETTLE_S if self.settle_s is None else float(self.settle_s)

    @property
    def scenario(self) -> str:
        """The disturbance entry (summary.json's "scenario"): its name, else its kind."""
        return self.disturbance_name or self.disturbance

    @property
    def controller(self) -> str:
        """The controller entry (summary.json's "controller"): its name, else the mode."""
        return self.controller_name or self.mode

    @property
    def run_id(self) -> str:
        """scenario-controller-coupling, and the flavour unless it is the default one."""
        flavour = "" if self.fmus == DEFAULT_FLAVOUR else f"-{self.fmus}"
        return f"{self.scenario}-{self.controller}-{self.coupling}{flavour}"

    def make_disturbance(self):
        return disturbances.make(self.disturbance, **dict(self.disturbance_params))

    def make_trajectory(self):
        params = {k: tuple(v) if isinstance(v, list) else v
                  for k, v in dict(self.trajectory_params).items()}
        try:
            return TRAJECTORIES[self.trajectory](**params)
        except TypeError as e:
            raise ScenarioError(f"trajectory {self.trajectory!r}: {e}") from None

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: dict(v) if isinstance(v, Mapping) else v for k, v in d.items()}

    def undisturbed(self) -> "Scenario":
        """The same run with no disturbance: the baseline of the disturbance error."""
        return replace(self, disturbance="none", disturbance_params={})

    def baseline_key(self) -> str:
        """Equal for two scenarios whose undisturbed runs are the same run (same controller,
        coupling, step, start, parameters, noise ...); names and recording do not count."""
        d = self.undisturbed().to_dict()
        for k in ("controller_name", "disturbance_name", "record_every", "settle_s"):
            d.pop(k)
        return json.dumps(d, sort_keys=True, default=str)

    def with_(self, **changes) -> "Scenario":
        return replace(self, **changes)


SCENARIO_KEYS = {f for f in Scenario.__dataclass_fields__}


def _scenario_fields(table: Mapping, where: str) -> dict:
    unknown = set(table) - SCENARIO_KEYS - {"kind", "name"}
    if unknown:
        raise ScenarioError(f"{where}: unknown keys {sorted(unknown)}; scenario keys are "
                            f"{sorted(SCENARIO_KEYS)}")
    return dict(table)


def read_toml(path: Path, what: str, error=None) -> dict:
    """A TOML file as a dict; ``error`` (default ScenarioError) names the file if it cannot
    be read or parsed."""
    try:
        return tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise (error or ScenarioError)(f"cannot read {what} {path}: {e}") from None
