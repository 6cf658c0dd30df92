"""Loop analysis that predicts what each run does, in closed form with numpy.

- The RMAC-PD loop sampled with step h: per eigen-direction of the loop gain
  L = H^-1 IN the task error is a double integrator with gain lambda (an eigenvalue of L),
  driven by a PD law held over each step (zero-order hold). ``pd_step_limit`` finds the
  largest stable step by bisection on the stability of the discretised closed loop. lambda = 1
  is RMAC with exact linearisation (AFC working): the limit is about 2/Kd.
- The AFC loop sampled with a one-step delay multiplies the torque error by I - H^-1 IN per
  step: it converges iff the spectral radius is below 1 (``afc_spectral_radius``). Solving
  the loop at each communication point (strong coupling) removes that factor.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from controller.afc import Sym3
from controller.modes import BY_LABEL
from controller.rmac import DEFAULT_GAINS
from controller.design import path_configurations, region_configurations
from controller.trajectory import Circle
from plant.dynamics import mass_matrix, sym3_to_array
from plant.kinematics import augmented_jacobian
from plant.params import PAPER_ARM, ArmParameters

from ..experiment.runner import DIVERGENCE_BOUND_M


def pd_closed_loop(gain: float, kp: float, kd: float, h_s: float) -> np.ndarray:
    """The sampled PD loop of e'' = gain * u, u = -(kp e + kd e') held over each step: the
    state (e, e') advances by Phi - Gamma [kp, kd] per step, with the zero-order hold of the
    double integrator in closed form, Phi = [[1, h], [0, 1]] and Gamma = gain [h^2/2, h]
    (tests/test_analysis.py holds it to python-control's c2d and feedback)."""
    phi = np.array([[1.0, h_s], [0.0, 1.0]])
    gamma = gain * np.array([[0.5 * h_s * h_s], [h_s]])
    return phi - gamma @ np.array([[kp, kd]])


def _characteristic(gain: float, kp: float, kd: float, h_s: float):
    """(trace, determinant, discriminant trace^2/4 - det) of pd_closed_loop, expanded
    (z^2 - trace z + det); with a = gain h (kd + kp h/2) / 2 the trace is 2 - 2a and the
    discriminant a^2 - gain kp h^2: no difference of two numbers near 1 where the poles
    nearly coincide."""
    gh = gain * h_s
    a = 0.5 * gh * (kd + 0.5 * kp * h_s)
    return 2.0 - 2.0 * a, 1.0 - gh * (kd - 0.5 * kp * h_s), a * a - gh * kp * h_s


def pd_poles(gain: float, kp: float, kd: float, h_s: float) -> np.ndarray:
    """The two poles of the sampled PD loop, roots of its characteristic polynomial (the
    larger in magnitude first, the other from the product of the roots: no cancellation)."""
    trace, det, disc = _characteristic(gain, kp, kd, h_s)
    if disc < 0:
        root = complex(0.5 * trace, math.sqrt(-disc))
        return np.array([root, root.conjugate()])
    big = 0.5 * trace + math.copysign(math.sqrt(disc), trace)
    return np.array([big, det / big if big else 0.0])


def pd_spectral_radius(gain: float, kp: float, kd: float, h_s: float) -> float:
    """max |pole| of the sampled PD loop: sqrt(det) for a complex pair, else the larger
    real root's |trace|/2 + sqrt(discriminant)."""
    trace, det, disc = _characteristic(gain, kp, kd, h_s)
    return math.sqrt(det) if disc < 0 else 0.5 * abs(trace) + math.sqrt(disc)


def pd_stable(gain: float, kp: float, kd: float, h_s: float) -> bool:
    """Both poles inside the unit circle, by Jury's conditions on z^2 - trace z + det in
    closed form: 1 - trace + det = gain kp h^2 > 0, 1 + trace + det = 4 - 2 gain kd h > 0
    and |det| < 1 (no root near |z| = 1 computed, whose rounding moved the limit found)."""
    gh = gain * h_s
    return gh * kp * h_s > 0 and 4.0 - 2.0 * gh * kd > 0 \
        and abs(gh * (kd - 0.5 * kp * h_s) - 1.0) < 1.0


@lru_cache(maxsize=256)
def pd_step_limit(gain: float, kp: float = DEFAULT_GAINS.kp, kd: float = DEFAULT_GAINS.kd,
                  upper_s: float = 0.05) -> float:
    """Largest communication step (s) for which the sampled PD loop is stable."""
    lo, hi = 0.0, upper_s
    if pd_stable(gain, kp, kd, hi):
        return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if mid > 0 and pd_stable(gain, kp, kd, mid):
            lo = mid
        else:
            hi = mid
    return lo


def loop_matrices(estimator: Callable[[Sequence[float]], Sym3], qs: np.ndarray,
                  arm: ArmParameters = PAPER_ARM) -> np.ndarray:
    """H^-1 IN at each configuration, stacked (N, 3, 3): one batched solve."""
    h = np.array([mass_matrix(q, arm) for q in qs]).reshape(-1, 3, 3)
    inertia = np.array([sym3_to_array(estimator(tuple(q))) for q in qs]).reshape(-1, 3, 3)
    return np.linalg.solve(h, inertia)


def spectral_radii(loop: np.ndarray) -> np.ndarray:
    """rho(I - L) of each stacked L = H^-1 IN: one batched eigenvalue call."""
    return np.abs(np.linalg.eigvals(np.eye(3) - loop)).max(axis=-1)


def afc_spectral_radius(estimator: Callable[[Sequence[float]], Sym3], qs: np.ndarray,
                        arm: ArmParameters = PAPER_ARM) -> np.ndarray:
    """rho(I - H^-1 IN) at each configuration (the per-step factor of the sampled AFC loop)."""
    return spectral_radii(loop_matrices(estimator, qs, arm))


def loop_gains(estimator, qs: np.ndarray, arm: ArmParameters = PAPER_ARM) -> np.ndarray:
    """Eigenvalues of H^-1 IN at each configuration (the PD loop's gain per direction)."""
    return np.linalg.eigvals(loop_matrices(estimator, qs, arm)).real


def static_torque_error_m(estimator, torque_nm: Sequence[float], kp: float,
                          q: Sequence[float], arm: ArmParameters = PAPER_ARM) -> float:
    """Tip error (m) at which the PD law balances a constant joint torque: the law commands
    IN qdd_ref, so qdd_ref = -IN^-1 tau_d and the task error is Ja IN^-1 tau_d / Kp."""
    inertia = sym3_to_array(estimator(tuple(q)))
    task = augmented_jacobian(q, arm) @ np.linalg.solve(inertia, np.asarray(torque_nm)) / kp
    return float(np.hypot(task[0], task[1]))


@dataclass
class Prediction:
    verdict: str      # "stable" or "unstable" (or "diverges" when a load overwhelms the law)
    why: str


@dataclass
class LoopAnalysis:
    """What the analysis of one campaign found, per IN estimator."""

    kp: float
    kd: float
    rho_path: Dict[str, List[float]]      # estimator -> [min, max] of rho along the path
    rho_region: Dict[str, List[float]]    # estimator -> [min, max] over the region
    pd_gain_max: float                    # max eigenvalue of H^-1 IN_diag along the path
    pd_limit_s: float                     # sampled PD stability limit for that gain
    exact_limit_s: float                  # RMAC with exact linearisation (gain 1)
    #: estimator -> rho at each point of the path (the spectral-radius figure draws it)
    rho_along_path: Dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def predict(self, mode: str, coupling: str, step_s: float,
                static_error_m: Optional[float] = None,
                bound_m: float = DIVERGENCE_BOUND_M) -> Prediction:
        """What a run of this controller mode (a label), coupling and step does, by the mode's
        rule (controller/modes.py); ``static_error_m`` is the error a constant torque needs
        under the PD law (None: no constant torque)."""
        spec = BY_LABEL[mode]
        if spec.prediction == "pd":
            if step_s >= self.pd_limit_s:
                return Prediction("unstable", f"sampled PD loop: step {step_s * 1e3:g} ms >= "
                                  f"{self.pd_limit_s * 1e3:.3g} ms (loop gain up to "
                                  f"{self.pd_gain_max:.3g})")
            if static_error_m is not None and static_error_m > bound_m:
                return Prediction("diverges", f"stable loop, but the constant torque needs a "
                                  f"{static_error_m:.3g} m error (> {bound_m:g} m)")
            return Prediction("stable", f"step {step_s * 1e3:g} ms < {self.pd_limit_s * 1e3:.3g} ms")
        if step_s >= self.exact_limit_s:
            return Prediction("unstable", f"step >= {self.exact_limit_s * 1e3:.3g} ms even with "
                              "exact linearisation")
        if coupling == "strong":
            return Prediction("stable", "loop solved at every point: qdd = qdd_ref whatever IN; "
                              f"step < {self.exact_limit_s * 1e3:.3g} ms")
        rho = self.rho_path[spec.estimator][1]
        if rho >= 1:
            return Prediction("unstable", f"sampled AFC loop: rho(I - H^-1 IN) up to {rho:.3g} > 1")
        return Prediction("stable", f"sampled AFC loop: rho(I - H^-1 IN) <= {rho:.3g} < 1")


def analyse(estimators: Dict[str, Callable], kp: float = DEFAULT_GAINS.kp,
            kd: float = DEFAULT_GAINS.kd,
            trajectory=Circle(), arm: ArmParameters = PAPER_ARM) -> LoopAnalysis:
    """estimators: "diagonal", "full", "model" (and optionally more) -> callables of q."""
    path = path_configurations(trajectory, arm=arm)
    region = region_configurations(trajectory, arm=arm)
    loops = {name: loop_matrices(est, path, arm) for name, est in estimators.items()}
    rho_path, rho_region, along = {}, {}, {}
    for name, est in estimators.items():
        along[name] = r = spectral_radii(loops[name])
        rho_path[name] = [float(r.min()), float(r.max())]
        r = afc_spectral_radius(est, region, arm)
        rho_region[name] = [float(r.min()), float(r.max())]
    gain_max = float(np.linalg.eigvals(loops["diagonal"]).real.max())  # as loop_gains
    return LoopAnalysis(kp, kd, rho_path, rho_region, gain_max,
                        pd_step_limit(round(gain_max, 12), kp, kd), pd_step_limit(1.0, kp, kd),
                        along)
