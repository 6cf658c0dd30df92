"""Disturbance: the paper's disturbances as an FMU (standalone C only: fmus/native/
models/Disturbance.c, the C twin of harness/experiment/disturbances.py, bit for bit).

This module is the one definition of its variables (the model description and the C tables
are written from them, fmus/standalone.py) and of how a scenario's disturbance parameters map
onto them (``fmu_parameters``). The defaults are those of the disturbance classes
(tests/test_source_fmus.py holds the two together: this layer may not import the harness).
The Python class is a declaration only: the model runs as the standalone C FMU.

Any step a master gives (a variable step, 1e-14 s, one that divides nothing): the outputs
at a communication point are the load at its time, which the master holds over its step.
The time after a doStep from t by h is k h, k = round((t + h) / h), when t + h is within 1e-6
steps of k h (the master's Clock: a fixed-step run gives the Python source's doubles), else
t + h. An edge (the torque's start, a pulse's start and end) is reached at a point within
1e-9 max(1, |t|) s of it: a pulse acts from the first point at or after its start to the
first at or after its end (the pulse itself when the step divides its edges, otherwise its
edges move to the next points); a pulse wholly between two points is not seen, and that
doStep is fmi2Warning with one line saying so (a step of at most pulse_width sees every
pulse). The sine is sampled at the points and held.
"""
from __future__ import annotations

from fmus.model import FmuModel, ParameterError
from fmus.variables import Choices, Var

VERSION = "0.1.0"
KIND = Choices("DisturbanceKind", (
    ("none", "no disturbance"),
    ("torque", "constant joint torque `torque` from `torque_start`"),
    ("pulse", "tip force `pulse_force` for `pulse_width` every `pulse_period` from "
              "`pulse_first`"),
    ("spring", "zero-rest-length tip spring to `spring_anchor`, stiffness "
               "`spring_stiffness`; horizontal component only unless "
               "spring_horizontal_only = 0"),
    ("sine", "joint torque sine_amplitude * sin(2 pi sine_frequency t)"),
), "disturbance")
OUTPUTS = ("tau_d", "F_tip")
#: a scenario's disturbance_params (the disturbance classes' fields) -> the FMU's parameters
PARAMETERS = {
    "none": {},
    "torque": {"torque_nm": "torque", "start_s": "torque_start"},
    "pulse": {"force_n": "pulse_force", "first_s": "pulse_first", "width_s": "pulse_width",
              "period_s": "pulse_period"},
    "spring": {"stiffness_n_m": "spring_stiffness", "anchor_m": "spring_anchor",
               "horizontal_only": "spring_horizontal_only"},
    "sine": {"amplitude_nm": "sine_amplitude", "frequency_hz": "sine_frequency"},
}
ALL_PARAMETERS = ("kind",) + tuple(n for m in PARAMETERS.values() for n in m.values())


def fmu_parameters(kind: str, params: dict) -> dict:
    """The FMU's parameter values (scalar names) for ``disturbances.make(kind, **params)``."""
    if kind not in PARAMETERS:
        raise ValueError(f"unknown disturbance {kind!r}; choose one of {sorted(PARAMETERS)}")
    names = PARAMETERS[kind]
    unknown = sorted(set(params) - set(names))
    if unknown:
        raise ValueError(f"disturbance {kind!r}: unknown parameters {unknown}")
    out = {"kind": KIND.value(kind)}
    for field, value in params.items():
        name = names[field]
        if isinstance(value, bool):
            out[name] = int(value)
        elif isinstance(value, (list, tuple)):
            out.update({f"{name}[{i}]": float(v) for i, v in enumerate(value, start=1)})
        else:
            out[name] = float(value)
    return out


class Disturbance(FmuModel):
    MODEL_NAME = "Disturbance"
    VERSION = VERSION
    DESCRIPTION = ("Disturbances of the three-link arm (harness/experiment/disturbances.py): "
                   "joint torques and the tip force at the communication point's time, from "
                   "the tip position; kind selects one. Any communication step: the edges "
                   "(torque start, pulse start and end) act at the first point at or after "
                   "them; a pulse wholly between two points is not seen (doStep: fmi2Warning).")
    VARIABLES = (
        Var("x", "input", "tip position x (the spring's)", declared_type="Length", start=0.0),
        Var("y", "input", "tip position y (the spring's)", declared_type="Length", start=0.0),
        Var("tau_d", "output", "disturbance torque on the joint", declared_type="Torque",
            size=3, init_depends_on=ALL_PARAMETERS),
        Var("F_tip", "output", "external force on the tip, base frame x and y",
            declared_type="Force", size=2, depends_on=("x", "y"),
            init_depends_on=("x", "y") + ALL_PARAMETERS),
        Var("kind", "parameter", "disturbance", type="Integer", choices=KIND, start="none"),
        Var("torque", "parameter", "torque: joint torque", declared_type="Torque", size=3,
            start=100.0),
        Var("torque_start", "parameter", "torque: start time",
            declared_type="Time", start=0.0),
        Var("pulse_force", "parameter", "pulse: tip force, x and y", declared_type="Force",
            size=2, start=(100.0, 0.0)),
        Var("pulse_first", "parameter", "pulse: start of the first pulse",
            declared_type="Time", start=0.40),
        Var("pulse_width", "parameter", "pulse: width of each pulse", declared_type="Time",
            start=0.01),
        Var("pulse_period", "parameter", "pulse: period", declared_type="Time", start=0.5),
        Var("spring_stiffness", "parameter", "spring: stiffness", declared_type="Stiffness",
            start=400.0),
        Var("spring_anchor", "parameter", "spring: anchor point, x and y",
            declared_type="Length", size=2, start=(0.6, 0.1)),
        Var("sine_amplitude", "parameter", "sine: amplitude on each joint",
            declared_type="Torque", size=3, start=1.0),
        Var("sine_frequency", "parameter", "sine: frequency", declared_type="Frequency",
            start=2.0),
        Var("spring_horizontal_only", "parameter", "spring: 1 = only the horizontal "
            "component (the paper), 0 = the full line of action", type="Integer", start=1,
            min=0, max=1),
    )

    def initialize(self):
        raise ParameterError("Disturbance runs as the standalone C FMU "
                             "(fmus/build/standalone/Disturbance.fmu) only")

    def step(self, t, h):
        self.initialize()
