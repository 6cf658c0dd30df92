"""Every FMU takes any step a master gives (issue 23, item 6): a small master of its own
drives each one (both flavours) with

- ``nominal``: a fixed step of 1 ms, the points at k h (our master's Clock);
- ``fine``: a fixed step of 0.1 ms, the points at k h;
- ``summed``: 0.1 ms steps summed in floating point to 0.5 s, the last one 3.9e-14 s (what
  OMSimulator does with the SSP's step: its time is 0.49999999999996125 s before that step);
- ``varying``: a step that changes at every point and divides nothing.

No run errors. Where the outputs are a function of the time and the inputs they agree with
the nominal run at the common points (or with an independent evaluation at the given time);
the closed loop inside AfcaflArm agrees with the fine run under ``summed`` (the same grid)
and tracks the circle under the others.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, defaultCallbacks, fmi2CallbackFunctions,
                        fmi2CallbackLoggerTYPE, fmi2True)

from controller.trajectory import Circle
from fmus.standalone import STANDALONE_DIR

T_END = 0.5
BUILD = STANDALONE_DIR.parent
#: the steps of ``varying``, in turn: none divides another or 0.5 s
VARYING = (1e-3, 3.7e-4, 1.3e-4, 7.1e-4, 2.3e-3, 5.3e-5)


def schedule(kind: str):
    """The (t, h) of each doStep; the points are the t's and the last t + h."""
    if kind in ("nominal", "fine"):
        h = 1e-3 if kind == "nominal" else 1e-4
        n = round(T_END / h)
        return [(k * h, h) for k in range(n)]
    steps, t, i = [], 0.0, 0
    while t < T_END:
        h = 1e-4 if kind == "summed" else VARYING[i % len(VARYING)]
        h = min(h, T_END - t)
        steps.append((t, h))
        t += h
        i += 1
    return steps


def test_the_summed_schedule_ends_on_a_tiny_step():
    steps = schedule("summed")
    assert len(steps) == 5001 and 0 < steps[-1][1] < 1e-13
    assert steps[-1][0] == 0.49999999999996125  # OMSimulator's time before its last step


class Driven:
    """One FMU instance stepped by this module's master, its log kept."""

    def __init__(self, path, tmp_path, parameters):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.log = []
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path), str(tmp_path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName="any")

        def logger(env, name, status, category, message):
            self.log.append((status, message.decode()))
        self._callbacks = fmi2CallbackFunctions()  # kept: the FMU calls back into it
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory
        self.fmu.instantiate(loggingOn=True, callbacks=self._callbacks)
        self.fmu.setupExperiment(startTime=0.0)
        self.set(parameters)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, values):
        for name, v in values.items():
            if self.types[name] == "Integer":
                self.fmu.setInteger([self.vr[name]], [int(v)])
            else:
                self.fmu.setReal([self.vr[name]], [float(v)])

    def get(self, names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def step(self, t, h) -> int:
        """doStep's status (FMPy raises above fmi2Warning)."""
        return self.fmu.fmi2DoStep(self.fmu.component, t, h, fmi2True)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def run(path, tmp_path, kind, outputs, parameters=None, inputs=lambda t, last: {}):
    """The points' times and outputs of a run (inputs(t, last outputs) set at each point),
    and the statuses doStep returned."""
    d = Driven(path, tmp_path / kind, parameters or {})
    times, rows, statuses = [], [], []
    last = None
    steps = schedule(kind)
    for i, (t, h) in enumerate(steps + [(steps[-1][0] + steps[-1][1], None)]):
        d.set(inputs(t, last))
        last = d.get(outputs)
        times.append(t)
        rows.append(last)
        if h is not None:
            statuses.append(d.step(t, h))
    d.close()
    return np.array(times), np.array(rows), statuses, d.log


def on_grid(times, rows, h=1e-3):
    """The rows at the points k h (k = 0 .. T_END / h) of a run: the last point within 1e-6
    steps of each (after the summed run's tiny last step, the end)."""
    want = np.arange(round(T_END / h) + 1) * h
    idx = np.searchsorted(times, want + h * 1e-6, side="right") - 1
    assert np.allclose(times[idx], want, rtol=0, atol=1e-12)
    return rows[idx]


FLAVOURS = {"python": BUILD, "standalone": STANDALONE_DIR}
KINDS = ("nominal", "summed", "fine", "varying")

# --- the plant: constant currents, its state a function of the time -----------------------

PLANT_OUT = [f"{v}[{i}]" for v in ("q", "qd") for i in (1, 2, 3)]


@pytest.mark.slow
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_the_plant_takes_any_step(tmp_path, flavour):
    path = FLAVOURS[flavour] / "ThreeLinkArm.fmu"
    currents = lambda t, last: {"I[1]": 0.02, "I[2]": -0.01, "I[3]": 0.005}  # noqa: E731
    runs = {k: run(path, tmp_path, k, PLANT_OUT, inputs=currents) for k in KINDS}
    nominal = on_grid(*runs["nominal"][:2])
    assert np.ptp(nominal[:, 0]) > 0.04  # it moves
    for kind, (times, rows, statuses, log) in runs.items():
        assert all(s == 0 for s in statuses), (kind, log)
        assert np.all(np.isfinite(rows)), kind
        # RK4 sub-steps of at most max_substep = 0.1 ms whatever the step: the same motion
        tol = 1e-11 if kind in ("summed", "fine") else 1e-8
        got = on_grid(times, rows) if kind != "varying" else None
        if got is not None:
            assert np.allclose(got, nominal, rtol=0, atol=tol), kind
        else:  # no common point but 0 and the end
            assert np.allclose(rows[-1], nominal[-1], rtol=0, atol=tol), kind


# --- the controller: inputs that are functions of the time, IN sampled every 2 ms ---------

CTL_OUT = [f"{v}[{i}]" for v in ("I", "IN", "Td_est") for i in (1, 2, 3)]
CIRCLE = Circle()


def controller_inputs(t, last):
    q = (-0.098 + 0.05 * math.sin(3 * t), 0.836 - 0.04 * math.cos(2 * t), -0.359 + 0.03 * t)
    qd = (0.15 * math.cos(3 * t), 0.08 * math.sin(2 * t), 0.03)
    qdd = (-0.45 * math.sin(3 * t), 0.16 * math.cos(2 * t), 0.0)
    tau = (0.01 * math.cos(t), -0.02, 0.005 * math.sin(5 * t))
    ref = CIRCLE.at(t)
    values = {f"{n}[{i + 1}]": v[i] for n, v in (("q", q), ("qd", qd), ("qdd", qdd),
                                                  ("tau", tau)) for i in range(3)}
    values.update(dict(zip(("x_ref", "y_ref", "xd_ref", "yd_ref", "xdd_ref", "ydd_ref"), ref)))
    return values


@pytest.mark.slow
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_the_controller_takes_any_step_and_samples_in_at_its_own_rate(tmp_path, flavour):
    """With IN sampled every 2 ms (inside the controller: at the first point at or after each
    sample time) and no filter, its outputs at the points k ms are the same whatever the
    step that led there."""
    path = FLAVOURS[flavour] / "AfcaflController.fmu"
    params = {"IN_sample_period": 2e-3, "mode": 3}
    runs = {k: run(path, tmp_path, k, CTL_OUT, params, controller_inputs) for k in KINDS}
    nominal = on_grid(*runs["nominal"][:2])
    for kind, (times, rows, statuses, log) in runs.items():
        assert all(s == 0 for s in statuses), (kind, log)
        assert np.all(np.isfinite(rows)), kind
        if kind in ("summed", "fine"):
            assert np.allclose(on_grid(times, rows), nominal, rtol=1e-9, atol=1e-12), kind
    # the held IN changes only at a sample: at most one change per 2 ms in the fine run
    times, rows = runs["fine"][:2]
    changes = times[1:][np.any(np.diff(rows[:, 3:6], axis=0) != 0, axis=1)]
    assert len(changes) > 100 and np.all(np.diff(changes) > 2e-3 - 1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_the_controller_with_its_filter_takes_any_step(tmp_path, flavour):
    path = FLAVOURS[flavour] / "AfcaflController.fmu"
    for kind in KINDS:
        _, rows, statuses, log = run(path, tmp_path, kind, CTL_OUT,
                                     {"Td_filter": 5e-3, "IN_sample_period": 1e-3},
                                     controller_inputs)
        assert all(s == 0 for s in statuses) and np.all(np.isfinite(rows)), (kind, log)


# --- the sources: functions of the time ---------------------------------------------------

TRAJ_OUT = ["x_ref", "y_ref", "xd_ref", "yd_ref", "xdd_ref", "ydd_ref"]


@pytest.mark.parametrize("kind", KINDS)
def test_the_trajectory_is_evaluated_at_the_given_time(tmp_path, kind):
    times, rows, statuses, log = run(STANDALONE_DIR / "Trajectory.fmu", tmp_path, kind,
                                     TRAJ_OUT)
    assert all(s == 0 for s in statuses), log
    want = np.array([CIRCLE.at(t) for t in times])
    assert np.allclose(rows, want, rtol=0, atol=1e-12)


DIST_OUT = ["tau_d[1]", "tau_d[2]", "tau_d[3]", "F_tip[1]", "F_tip[2]"]
#: pulses of 10.1 ms every 50 ms from 0.4033 s (edges on the grid of no schedule), a torque
#: from 0.2505 s, a sine
PULSE = {"kind": 3, "pulse_first": 0.4033, "pulse_width": 0.0101, "pulse_period": 0.05,
         "pulse_force[1]": 100.0, "pulse_force[2]": -20.0}
TORQUE = {"kind": 2, "torque_start": 0.2505}
SINE = {"kind": 5, "sine_frequency": 7.0}


def pulse_on(t):
    """Independently of the FMU: one of the pulses [0.4033 + 0.05 n, 0.4134 + 0.05 n) holds
    t, an edge within 1e-9 s of t counting as reached."""
    return any(0.4033 + 0.05 * n - 1e-9 <= t < 0.4134 + 0.05 * n - 1e-9 for n in range(3))


@pytest.mark.parametrize("kind", KINDS)
def test_the_disturbance_is_evaluated_at_the_given_time(tmp_path, kind):
    path = STANDALONE_DIR / "Disturbance.fmu"
    times, rows, statuses, log = run(path, tmp_path / "p", kind, DIST_OUT, PULSE)
    assert all(s == 0 for s in statuses), log
    on = np.array([pulse_on(t) for t in times])
    assert on.any() and np.all(rows[on, 3:] == (100.0, -20.0)) and np.all(rows[~on] == 0.0)
    times, rows, statuses, log = run(path, tmp_path / "t", kind, DIST_OUT, TORQUE)
    assert all(s == 0 for s in statuses), log
    on = times >= 0.2505 - 1e-9
    assert np.all(rows[on, :3] == 100.0) and np.all(rows[~on] == 0.0)
    times, rows, statuses, log = run(path, tmp_path / "s", kind, DIST_OUT, SINE)
    assert all(s == 0 for s in statuses), log
    # (the summed time is the point's k h to 4e-14 s: 2e-12 in the sine)
    assert np.allclose(rows[:, 0], np.sin(2 * np.pi * 7.0 * times), rtol=0, atol=1e-11)


@pytest.mark.slow
def test_the_disturbance_at_summed_steps_is_the_fine_run(tmp_path):
    """Under OMSimulator's summed time the points are those of the fine run (k 0.1 ms, to
    4e-14 s): the same values there, bit for bit, for each kind (the pulse's edges on the
    grid, as the paper's)."""
    path = STANDALONE_DIR / "Disturbance.fmu"
    paper = PULSE | {"pulse_first": 0.4, "pulse_width": 0.01}
    for name, params in (("pulse", paper), ("torque", TORQUE), ("sine", SINE)):
        fine = on_grid(*run(path, tmp_path / name, "fine", DIST_OUT, params)[:2], h=1e-4)
        summed = on_grid(*run(path, tmp_path / (name + "s"), "summed", DIST_OUT, params)[:2],
                         h=1e-4)
        assert np.array_equal(summed, fine), name
        # [0.4, 0.41), [0.45, 0.46), 0.5
        assert name != "pulse" or np.sum(fine[:, 3] != 0) == 100 + 100 + 1


def test_a_pulse_between_two_points_is_a_warning(tmp_path):
    """Steps of 20 ms, pulses of 10.1 ms: the first lies wholly between the points 0.4 s and
    0.42 s and is not seen, and that doStep says so (fmi2Warning, one line); the second holds
    the point 0.46 s and is seen (held over the 20 ms step from it); the run goes on."""
    d = Driven(STANDALONE_DIR / "Disturbance.fmu", tmp_path, PULSE)
    seen, statuses = [], []
    for k in range(25):
        seen.append(d.get(["F_tip[1]"])[0])
        statuses.append(d.step(k * 0.02, 0.02))
    assert statuses == [0] * 20 + [1] + [0] * 4, d.log
    assert seen == [0.0] * 23 + [100.0, 0.0]
    warnings = [m for s, m in d.log if s == 1]
    assert warnings == ["doStep: the pulse from 0.4033 s to 0.4134 s lies between the "
                        "communication points 0.4 s and 0.42 s: a step of 0.02 s does not "
                        "see it (a step of at most pulse_width does)"], d.log
    d.close()


# --- the closed loop in one FMU -----------------------------------------------------------

ARM_OUT = ["error", "I[1]", "I[2]", "I[3]", "q[1]", "q[2]", "q[3]"]


@pytest.mark.slow
def test_afcaflarm_takes_any_step(tmp_path):
    path = STANDALONE_DIR / "AfcaflArm.fmu"
    runs = {k: run(path, tmp_path, k, ARM_OUT) for k in KINDS}
    nominal = on_grid(*runs["nominal"][:2])
    for kind, (times, rows, statuses, log) in runs.items():
        assert all(s == 0 for s in statuses), (kind, log)
        assert np.all(np.isfinite(rows)), kind
        # it tracks the circle from rest on its start point: within 5 mm after 0.1 s
        assert np.max(np.abs(rows[times > 0.1, 0])) < 5e-3, kind
    fine = on_grid(*runs["fine"][:2], h=1e-4)
    assert np.allclose(on_grid(*runs["summed"][:2], h=1e-4), fine, rtol=1e-9, atol=1e-12)
