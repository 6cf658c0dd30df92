"""The source FMUs (fmus/build/standalone/Trajectory.fmu, Disturbance.fmu) against the
master's Python sources (harness/experiment/sources.py): the same values bit for bit, driven
directly and inside the master (a scenario with sources = "fmu"), and their errors before
the first step."""
from __future__ import annotations

import dataclasses
import random
import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from controller.trajectory import TRAJECTORIES
from fmus import disturbance_fmu, trajectory_fmu
from fmus.standalone import (STANDALONE_DIR, STANDALONE_DISTURBANCE_FMU,
                             STANDALONE_TRAJECTORY_FMU)
from harness.engine.clock import Clock
from harness.experiment import disturbances
from harness.experiment.disturbances import Tip
from harness.experiment.runner import run_scenario
from harness.experiment.scenario import Scenario

TRAJ = STANDALONE_DIR / STANDALONE_TRAJECTORY_FMU
DIST = STANDALONE_DIR / STANDALONE_DISTURBANCE_FMU


class Driven:
    """One instance of a standalone FMU through FMPy, its messages collected."""

    def __init__(self, path, tmp_path):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.messages = []

        def logger(env, name, status, category, message):
            self.messages.append(message.decode())
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path), str(tmp_path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName="t")
        self.fmu.instantiate(loggingOn=False, callbacks=None)
        self.fmu.fmi2CallbackLogger = logger

    def set(self, values):
        for name, v in values.items():
            if self.types[name] == "Integer":
                self.fmu.setInteger([self.vr[name]], [int(v)])
            else:
                self.fmu.setReal([self.vr[name]], [float(v)])

    def get(self, names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def start(self, values, t0=0.0):
        self.fmu.setupExperiment(startTime=t0)
        self.set(values)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()


def _messages(path, tmp_path, values, stepping=None):
    """Run to initialization (and a step); the error text of the FMU's log."""
    from fmpy import simulate_fmu
    lines = []
    with pytest.raises(Exception):
        simulate_fmu(str(path), stop_time=1e-3, output_interval=stepping or 1e-4,
                     start_values=values,
                     logger=lambda *a: lines.append(a[-1].decode() if isinstance(a[-1], bytes)
                                                    else str(a[-1])))
    return lines


# --- the declarations: one place of each fact ------------------------------------------

def test_kinds_and_defaults_are_the_disturbance_classes():
    kinds = [n for n, _ in disturbance_fmu.KIND.items]
    assert kinds == list(disturbances.KINDS)
    defaults = {v.name: v.start for v in disturbance_fmu.Disturbance.VARIABLES}
    for kind, names in disturbance_fmu.PARAMETERS.items():
        cls = disturbances.KINDS[kind]
        fields = {f.name: f.default for f in dataclasses.fields(cls)
                  if f.name not in ("name", "description")}
        assert set(fields) == set(names), kind
        for field, value in fields.items():
            start = defaults[names[field]]
            if isinstance(value, tuple) and not isinstance(start, tuple):
                start = (start,) * len(value)
            assert start == value or (isinstance(value, bool) and start == int(value)), field


def test_trajectory_defaults_are_the_classes():
    assert [n for n, _ in trajectory_fmu.SHAPE.items] == list(TRAJECTORIES)
    defaults = {v.name: v.start for v in trajectory_fmu.Trajectory.VARIABLES}
    for shape, names in trajectory_fmu.PARAMETERS.items():
        obj = TRAJECTORIES[shape]()
        for field, name in names.items():
            assert defaults[name] == getattr(obj, field), (shape, field)


# --- the FMUs alone against the Python objects -------------------------------------------

@pytest.mark.parametrize("shape,params", [
    ("circle", {}), ("circle", {"center_m": [0.45, 0.25], "radius_m": 0.07, "speed_m_s": -0.3}),
    ("line", {}), ("line", {"start_m": [0.5, 0.1], "end_m": [0.4, 0.3], "duration_s": 0.05}),
    ("figure8", {}), ("figure8", {"half_width_m": 0.05, "period_s": 0.08})])
def test_trajectory_fmu_gives_the_reference_source(tmp_path, shape, params):
    traj = TRAJECTORIES[shape](**{k: tuple(v) if isinstance(v, list) else v
                                  for k, v in params.items()})
    d = Driven(TRAJ, tmp_path)
    d.start(trajectory_fmu.fmu_parameters(shape, params))
    h = 1e-4
    for k in range(0, 1001):
        if k:
            d.fmu.doStep((k - 1) * h, h)   # the master's communication points
        assert tuple(d.get(trajectory_fmu.OUTPUTS)) == tuple(traj.at(Clock(k, h).t)), k
    d.fmu.terminate()
    d.fmu.freeInstance()


CASES = [("none", {}), ("torque", {}), ("torque", {"start_s": 0.013}),
         ("pulse", {"first_s": 0.002, "width_s": 0.0015, "period_s": 0.005}),
         ("pulse", {"force_n": [-30.0, 55.5], "first_s": 0.0, "width_s": 0.0002,
                    "period_s": 0.0007}),
         ("spring", {}), ("spring", {"horizontal_only": False, "stiffness_n_m": 123.4}),
         ("sine", {"frequency_hz": 37.0, "amplitude_nm": [1.0, -2.5, 0.3]})]


@pytest.mark.parametrize("kind,params", CASES)
def test_disturbance_fmu_gives_the_disturbance_source(tmp_path, kind, params):
    dist = disturbances.make(kind, **params)
    h = 1e-4
    d = Driven(DIST, tmp_path)
    d.start(disturbance_fmu.fmu_parameters(kind, params))
    rng = random.Random(3)
    names = [f"tau_d[{i}]" for i in (1, 2, 3)] + ["F_tip[1]", "F_tip[2]"]
    for k in range(0, 400):
        if k:
            d.fmu.doStep((k - 1) * h, h)
        x, y = rng.uniform(-0.7, 0.7), rng.uniform(-0.7, 0.7)
        d.set({"x": x, "y": y})
        load = dist.plant_inputs(Clock(k, h), Tip(x, y, 0.0, 0.0))
        assert tuple(d.get(names)) == (*load.tau_d, *load.f_tip), k
    d.fmu.terminate()
    d.fmu.freeInstance()


# --- in the master --------------------------------------------------------------------------

RUN = [("none", {}), ("torque", {}),
       ("pulse", {"first_s": 0.004, "width_s": 0.002, "period_s": 0.006}),
       ("spring", {}), ("sine", {"frequency_hz": 25.0})]


@pytest.mark.slow
@pytest.mark.parametrize("kind,params", RUN)
@pytest.mark.parametrize("coupling,jacobi,mode", [("loose", False, "afcafl_full"),
                                                  ("loose", True, "afcafl_full"),
                                                  ("strong", False, "afcafl")])
def test_master_with_source_fmus_is_bit_for_bit(kind, params, coupling, jacobi, mode):
    s = Scenario(disturbance=kind, disturbance_params=params, mode=mode, coupling=coupling,
                 jacobi=jacobi, t_end_s=0.02, record_every=1)
    python, summary_p = run_scenario(s)
    fmu, summary_f = run_scenario(s.with_(sources="fmu"))
    assert not python.diverged and not fmu.diverged
    assert python.data.dtype == fmu.data.dtype and len(python.data) == 201
    for name in python.data.dtype.names:
        assert np.array_equal(python.data[name], fmu.data[name]), name
    assert summary_p.max_error_mm == summary_f.max_error_mm


def test_bad_sources_value_is_a_scenario_error():
    from harness.experiment.scenario import ScenarioError
    with pytest.raises(ScenarioError, match="sources = 'c' must be one of 'python', 'fmu'"):
        Scenario(sources="c")


# --- errors before the first step -----------------------------------------------------------

def test_kind_out_of_range_is_refused_at_the_set(tmp_path):
    """Its declared range is that of the choices (the model description's min and max, the
    legend in its description): the FMI layer refuses the set."""
    lines = _messages(DIST, tmp_path, {"kind": 6})
    assert any("fmi2SetInteger: kind = 6 is above its maximum 5" in line for line in lines), \
        lines


@pytest.mark.parametrize("values,what", [
    ({"kind": 3, "pulse_period": 0.0}, "pulse_period = 0.0 must be positive"),
    ({"kind": 3, "pulse_width": -0.001}, "pulse_width = -0.001 must be at least 0")])
def test_bad_disturbance_times(tmp_path, values, what):
    lines = _messages(DIST, tmp_path, values)
    assert any(f"exit_initialization: {what}" in line or f"enter_initialization: {what}" in line
               for line in lines), lines


@pytest.mark.parametrize("values,what", [
    ({"radius": 0.4}, "circle: the trajectory leaves the workspace: at t = 0 s the tip (0.9, 0.2)"),
    ({"shape": 2, "line_end[1]": 0.75}, "line: the trajectory leaves the workspace"),
    ({"shape": 4}, "fmi2SetInteger: shape = 4 is above its maximum 3"),  # at the set
    ({"radius": 0.0}, "circle needs radius > 0")])
def test_trajectory_errors(tmp_path, values, what):
    lines = _messages(TRAJ, tmp_path, values)
    assert any(what in line for line in lines), lines


@pytest.mark.parametrize("path", [TRAJ, DIST], ids=lambda p: p.stem)
def test_fmpy_validates_the_source_fmus(path):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(path)) == []


def test_disturbance_state_round_trip(tmp_path):
    """FMU state: the outputs' time is part of it (a pulse restored before its edge fires
    again)."""
    d = Driven(DIST, tmp_path)
    h = 1e-4
    d.start(disturbance_fmu.fmu_parameters("pulse", {"first_s": 0.001, "width_s": 0.0005,
                                                      "period_s": 0.002}))
    names = ["F_tip[1]"]
    for k in range(1, 9):
        d.fmu.doStep((k - 1) * h, h)
    state = d.fmu.getFMUstate()
    seen = []
    for k in range(9, 20):
        d.fmu.doStep((k - 1) * h, h)
        seen.append(d.get(names)[0])
    d.fmu.setFMUstate(state)
    again = []
    for k in range(9, 20):
        d.fmu.doStep((k - 1) * h, h)
        again.append(d.get(names)[0])
    assert seen == again and seen[:2] == [0.0, 100.0] and seen[6] == 0.0
    d.fmu.freeFMUstate(state)
    d.fmu.terminate()
    d.fmu.freeInstance()
