"""Where a feedback-linearizing controller fails as the plant's viscous friction falls.

Feedback linearization cancels the *nominal* viscous torque Fv qd. On a plant with the
factor f of it, the surplus (1 - f) Fv qd is a torque the controller does not see, and
it reaches the joints through M^-1: near the target the closed loop is, to first order,

    qdd = -Kp e - (Kd - (1 - f) Fv M^-1) qd (+ Ki int e),

so the damping that matters is the *matrix* Kd - (1 - f) Fv M^-1, not joint by joint.
Joints 2 and 3 are coupled (m23 = 0.0754 > m33 = 0.0417 kg m^2 at the target), so the
gain that removes damping is the largest eigenvalue of the 2x2 block of M^-1, not 1/m33.

1. :func:`linear_runaway_factor`: the factor f at which the linearised loop at the
   target (9 states: int e, e, qd; M^-1 of the nominal model there) first has an
   eigenvalue with a positive real part (bisection on the spectral abscissa).
2. :func:`sweep`: the compiled batch runner over a grid of f (nominal masses and
   Coulomb friction), with and without the 8 N m payload pulse at the joints, 10 s, and
   the robustness spec's verdict per run, split into its reasons (divergence, saturation,
   final error, overshoot), so that one sees where each controller fails and why.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from arm3dof.control.laws import LIN_KD, LIN_KI, LIN_KP
from arm3dof.model import ArmParams, ThesisModel
from arm3dof.model.disturbance import PayloadPulse
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.simulation import simulate_batch

__all__ = ["FACTORS", "block_gain", "linear_runaway_factor", "sweep"]

#: viscous factors of the sweep (the Monte Carlo draws U(0.5, 1.5))
FACTORS = np.round(np.arange(0.50, 1.5001, 0.025), 3)


def block_gain(q=THESIS_TARGET) -> dict[str, float]:
    """M^-1 at ``q``: 1/m33, 1/m11 and the largest real eigenvalue of its joint-2/3 block [1/(kg m^2)]."""
    M = ThesisModel().inertia(np.asarray(q, dtype=np.float64))
    Minv = np.linalg.inv(M)
    eig = np.linalg.eigvals(Minv[1:, 1:])
    return {
        "m11": float(M[0, 0]),
        "m23": float(M[1, 2]),
        "m33": float(M[2, 2]),
        "inv_m33": float(1.0 / M[2, 2]),
        "inv_m11": float(Minv[0, 0]),
        "block_eig_max": float(np.max(eig.real)),
    }


def _abscissa(controller, factor: float) -> float:
    kp, ki, kd = (np.asarray(v, dtype=np.float64) for v in _gains(controller))
    Minv = np.linalg.inv(ThesisModel().inertia(np.asarray(THESIS_TARGET)))
    fv = ArmParams().viscous
    # The viscous torque the feedback linearization cancels is its nominal model's (a design's
    # friction fraction scales it); the plant's is factor * fv: the surplus acts through M^-1.
    fv_nominal = controller.model.params.viscous if getattr(controller, "model", None) is not None else fv
    Z, I = np.zeros((3, 3)), np.eye(3)
    D = np.diag(kd) - (fv_nominal - factor * fv) * Minv
    # states (z, e, qd), e = r - q: z' = e, e' = -qd, qd' = Kp e + Ki z - D qd
    A = np.block([[Z, I, Z], [Z, Z, -I], [np.diag(ki), np.diag(kp), -D]])
    if not np.any(ki):  # no integral action: drop the decoupled integrator states (eigenvalue 0)
        A = A[3:, 3:]
    return float(np.max(np.linalg.eigvals(A).real))


def _gains(controller):
    _, v, _ = controller.kernel_law()
    return v[LIN_KP : LIN_KP + 3], v[LIN_KI : LIN_KI + 3], v[LIN_KD : LIN_KD + 3]


def linear_runaway_factor(controller) -> float:
    """Largest viscous factor at which the loop linearised at the target is unstable (bisection)."""
    lo, hi = 0.0, 1.0  # unstable at 0 for these gains, stable at 1 (nominal)
    if _abscissa(controller, lo) <= 0.0:
        return float("nan")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _abscissa(controller, mid) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


def sweep(controllers: dict[str, Any], spec: dict[str, float], factors=FACTORS) -> dict[str, Any]:
    """Every controller on plants with viscous friction x ``factors``, with and without the pulse."""
    base = ArmParams()
    plants = [ThesisModel(base.replace(viscous=base.viscous * f)) for f in factors]
    seconds, dt = 10.0, 1e-3
    t = np.arange(round(seconds / dt) + 1) * dt
    pulse = PayloadPulse()(t)
    step = np.abs(np.asarray(THESIS_TARGET))
    nominal = ThesisModel()
    out: dict[str, Any] = {"factors": [float(f) for f in factors]}
    for name, ctrl in controllers.items():
        # a design's own nominal model (e.g. a friction fraction) is kept; None means the thesis default
        c = ctrl if ctrl.model is not None else dataclasses.replace(ctrl, model=nominal)
        entry: dict[str, Any] = {"linear_runaway_factor": linear_runaway_factor(c)}
        for case, table in (("no_pulse", np.zeros_like(pulse)), ("pulse", pulse)):
            b = simulate_batch([c] * len(plants), plant=plants, seconds=seconds, disturbance_tables=table)
            overshoot = np.maximum(0.0, (b.peak_excursion - step) / step * 100.0)
            reasons = {
                "diverged": b.diverged,
                "saturated": b.saturated_fraction > 0,
                "final_error": ~np.all(np.abs(b.final_error) <= spec["final_error_max"], axis=1),
                "overshoot": ~np.all(overshoot <= spec["overshoot_max"], axis=1),
            }
            fails = np.zeros(len(plants), dtype=bool)
            for v in reasons.values():
                fails |= v
            entry[case] = {
                "fails": fails.tolist(),
                "reasons": {k: v.tolist() for k, v in reasons.items()},
                "saturated_fraction": b.saturated_fraction.tolist(),
                "max_overshoot": overshoot.max(axis=1).tolist(),
                "largest_failing_factor": float(np.max(factors[fails])) if fails.any() else float("nan"),
                "smallest_passing_factor": float(np.min(factors[~fails])) if (~fails).any() else float("nan"),
            }
        out[name] = entry
    return out
