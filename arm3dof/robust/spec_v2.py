"""Specification v2: step tracking and disturbance rejection judged apart, at either injection point.

Spec v1 (:data:`arm3dof.robust.plants.SPEC_V1`) judges one disturbed 10 s step: its
overshoot mixes the step response with the pulse response and is normalised by the step
(joint 2's is only 0.52 rad), and any commanded torque beyond the limit fails it. Spec v2
runs two experiments per plant instead, on the plant's own disturbance table
(:func:`~arm3dof.robust.plants.draw_plants`: pulse x payload factor + its noise):

Method
------
1. **Tracking.** The step from rest at 0 to (pi/2, -pi/6, -pi/4), 5 s, with the first 5 s
   of the table: the plant's noise only (the pulse starts at 5 s), so at the torque this is
   exactly the first half of the spec v1 run. Per joint: the overshoot [%] and the
   settling time (2 % band), both python-control's
   :func:`control.step_info` of the joint's response about its own final value q(5 s)
   (MATLAB's ``stepinfo(y, t)``), and the error left at 5 s against the target.
2. **Rejection.** At rest at the target and holding it (r constant), 10 s, with the whole
   table: pulse (5-5.5 s) and noise. Per joint, from the pulse onset t_on = 5 s on: the
   peak deflection max |q_j - q_j(t_on)| in rad, the recovery time (from t_on to the last
   sample farther than the recovery band from q_j(t_on), plus one step; 0 when it never
   leaves the band), and |e_j(10 s)| against the target (static accuracy, judged apart).
3. **Injection point** (``disturbance_at``, as :func:`arm3dof.experiments.run_experiment`):
   ``"torque"`` adds the table to the joint torques (N m); ``"chi"`` adds it to the
   synthetic control (rad/s^2): the compiled loops give the plant tau_d,k = M_nom(q_k) d_k,
   with M_nom the controller's nominal model at the state at the step's start (the
   thesis's default when a controller has none; a raw-torque policy's is the thesis's).
4. **Verdict** (:data:`SPEC_V2`): tracking passes with overshoot <= 20 %, settling <=
   1.5 s and |e(5 s)| <= 0.05 rad on every joint; rejection passes with peak deflection
   <= 0.2 rad, recovery <= 1 s (band 0.02 rad) and |e(10 s)| <= 0.05 rad on every joint;
   a diverged run fails. The
   torque limit is enforced by the plant, not judged: both shares (commanded beyond the
   limit, applied at the limit; :mod:`arm3dof.metrics`) are reported for every controller
   alike. The thresholds are this project's choice (the thesis states none): about twice
   the nominal designs' settling time, and a deflection and recovery that the nominal
   designs meet with margin when the pulse enters at chi (at the joint torques an 8 N m
   pulse throws the nominal wrist about 3 rad under MPC: see the robustness report).

Every figure comes from the compiled loops' recorded angles and torques through
elementwise arithmetic, comparisons, maxima and counts (no reduction whose summation order
could depend on the CPU), so it is the same bit for bit on every machine of this kind.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from arm3dof.distributed import make_executor
from arm3dof.experiments import check_disturbance_at
from arm3dof.metrics import AT_LIMIT_RTOL
from arm3dof.model.disturbance import PayloadPulse
from arm3dof.model.reference import THESIS_TARGET, StepReference
from arm3dof.robust.evaluate import _models, _stats, _with_nominal, bound_controllers, gather, shared_plants
from arm3dof.robust.plants import (
    DEFAULT_FRICTION_SPREAD,
    DEFAULT_MASS_SPREAD,
    DT,
    SECONDS,
    PlantSample,
    draw_plants,
)
from arm3dof.simulation import simulate_batch

__all__ = [
    "SPEC_V2",
    "SPEC_V2_TEXT",
    "SpecV2Result",
    "evaluate_spec_v2",
    "rejection_metrics",
    "run_spec_v2_chunk",
    "spec_v2_chunks",
    "step_info_arrays",
    "tracking_metrics",
    "verdicts",
    "worst_joint",
]

#: Specification v2: tracking and rejection, judged apart (module documentation)
SPEC_V2: dict[str, Any] = {
    "name": "v2",
    "tracking": {"seconds": 5.0, "band": 0.02, "overshoot_max": 20.0, "settling_max": 1.5, "final_error_max": 0.05},
    "rejection": {
        "seconds": SECONDS,
        "onset": PayloadPulse().start,
        "recovery_band": 0.02,
        "peak_deflection_max": 0.2,
        "recovery_max": 1.0,
        "final_error_max": 0.05,
    },
}
SPEC_V2_TEXT = (
    "tracking (5 s step, noise only): overshoot <= 20 % and settling (2 % band) <= 1.5 s on every joint; "
    "rejection (at rest at the target, pulse 5-5.5 s + noise, 10 s): peak deflection <= 0.2 rad, recovery into "
    "0.02 rad <= 1 s after the onset and |e(10 s)| <= 0.05 rad on every joint; no divergence; the torque limit is "
    "enforced by the plant and reported, not judged"
)
_TARGET = np.asarray(THESIS_TARGET, dtype=np.float64)
#: the per-joint metrics that :meth:`SpecV2Result.summary` summarises (worst joint per plant)
WORST_JOINT_KEYS = (
    "overshoot",
    "settling_time",
    "tracking_error",
    "peak_deflection",
    "recovery_time",
    "final_error",
)
#: runs per recorded batch of a kernel controller (a 10 s recording takes 1.7 MB per run)
CHUNK = 50
#: runs per recorded batch of a sampled law (a policy: eight of its 16-run chunks)
CHUNK_HELD = 128


@dataclass
class _Recorded:
    q: np.ndarray  #: (m, n + 1, 3) [rad]
    tau_command: np.ndarray  #: (m, n + 1, 3) [N m]
    tau: np.ndarray  #: (m, n + 1, 3) [N m] applied (saturated)
    diverged: np.ndarray  #: (m,) bool


def _run_kernel(ctrls, plants, tables, q0, seconds, disturbance_at) -> _Recorded:
    b = simulate_batch(
        list(ctrls),
        plant=list(plants),
        reference=StepReference(tuple(_TARGET)),
        seconds=seconds,
        dt=DT,
        q0=q0,
        disturbance_tables=tables,
        record=True,
        disturbance_at=disturbance_at,
    )
    rec = b.recorded
    assert rec is not None  # record=True
    return _Recorded(rec[:, 0], rec[:, 5], rec[:, 6], np.asarray(b.diverged, dtype=bool))


def _any_joint(b: np.ndarray) -> np.ndarray:
    """Compute ``b.any(axis=2)`` for (m, n, 3) by hand: numpy's reduction over a last axis of 3 is slow."""
    return b[..., 0] | b[..., 1] | b[..., 2]


def _limit_shares(r: _Recorded, limits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lim = limits[:, None, None]
    over = _any_joint(np.abs(r.tau_command) > lim)
    at = _any_joint(np.abs(r.tau) >= lim * (1 - AT_LIMIT_RTOL))
    n = r.q.shape[1]
    return np.count_nonzero(over, axis=1) / n, np.count_nonzero(at, axis=1) / n


def worst_joint(values: np.ndarray) -> np.ndarray:
    """Return the worst joint's |value| per plant, (N,), of (N, 3).

    A NaN joint (never settled, diverged) makes it +inf, so that it counts as failed, not dropped.
    """
    v = np.abs(np.asarray(values, dtype=np.float64))
    return np.where(np.isnan(v).any(axis=1), np.inf, np.max(np.nan_to_num(v, nan=0.0, posinf=np.inf), axis=1))


def step_info_arrays(
    q: np.ndarray, target: np.ndarray, floored: np.ndarray, floor: float, dt: float = DT, band: float = 0.02
) -> dict[str, np.ndarray]:
    """python-control's ``step_info`` overshoot and settling time of every run and joint at once, (m, 3).

    Its arithmetic about each joint's own final value yf = q(T), over whole arrays: the
    overshoot |100 (max(sign(yf) y) - |yf|) / yf| when positive, else 0; the settling time
    the sample after the last with |y / yf - 1| >= band. A joint ``floored`` (3,) bool has its
    excess and band taken against ``floor`` [rad] instead: overshoot 100 excess / floor,
    outside the band when |y - yf| >= band floor. NaN where step_info gives none (a
    non-finite response, yf = 0, never settled). Also the error left at T against ``target``.
    """
    n1 = q.shape[1]
    t = np.arange(n1) * dt
    yf = q[:, -1, :]  # (m, 3)
    valid = np.all(np.isfinite(q), axis=1) & (yf != 0.0)
    safe = np.where(valid, yf, 1.0)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        rel = np.abs(q / safe[:, None, :] - 1.0) >= band
        if floored.any():
            absolute = np.abs(q - safe[:, None, :]) >= band * floor
            outside = np.where(floored[None, None, :], absolute, rel)
        else:
            outside = rel
        any_out = outside.any(axis=1)
        last = n1 - 1 - np.argmax(outside[:, ::-1, :], axis=1)
        settled = np.where(any_out, last + 1, 0)
        settling = np.where(settled < n1, t[np.minimum(settled, n1 - 1)], np.nan)
        sgn = np.sign(safe)
        y_os = (sgn[:, None, :] * q).max(axis=1)
        dy = np.abs(y_os) - np.abs(safe)
        denom = np.where(floored[None, :], floor, safe)
        overshoot = np.where(dy > 0, np.abs(100.0 * dy / denom), 0.0)
    return {
        "overshoot": np.where(valid, overshoot, np.nan),
        "settling_time": np.where(valid, settling, np.nan),
        "tracking_error": target - q[:, -1, :],
    }


def tracking_metrics(q: np.ndarray, dt: float = DT, band: float = 0.02) -> dict[str, np.ndarray]:
    """Overshoot [%], settling time [s] and final error [rad] per joint, (m, 3), of steps ``q`` (m, n + 1, 3) from 0.

    Overshoot and settling time are :func:`control.step_info`'s of each joint's response
    with its own final value q(T) (MATLAB's ``stepinfo(y, t)``, as the thesis calls it),
    computed over whole arrays (:func:`step_info_arrays`; the tests compare it with
    step_info itself); the error left at T, against the target, is returned apart. NaN where
    step_info has none (a response that never settles) or the run diverged.
    """
    return step_info_arrays(q, _TARGET, np.zeros(3, dtype=bool), 1.0, dt, band)


def rejection_metrics(
    q: np.ndarray, dt: float = DT, onset: float = SPEC_V2["rejection"]["onset"], band: float = 0.02
) -> dict[str, np.ndarray]:
    """Measure the rejection metrics per joint, (m, 3), of holding runs ``q`` (m, n + 1, 3).

    Peak deflection [rad] and recovery time [s] from the position at the pulse onset, and the
    final error against the target [rad].
    """
    k_on = round(onset / dt)
    dev = np.abs(q[:, k_on:, :] - q[:, k_on : k_on + 1, :])
    with np.errstate(invalid="ignore"):
        peak = np.where(np.isnan(dev).any(axis=1), np.inf, np.nanmax(dev, axis=1))
        outside = ~(dev <= band)  # NaN (diverged) counts as outside
    m1 = dev.shape[1]
    last = m1 - 1 - np.argmax(outside[:, ::-1, :], axis=1)
    recovery = np.where(outside.any(axis=1), (last + 1) * dt, 0.0)
    return {
        "peak_deflection": peak,
        "recovery_time": np.minimum(recovery, (m1 - 1) * dt),
        "final_error": _TARGET - q[:, -1, :],
    }


@dataclass
class SpecV2Result:
    """Per-plant outcome of :func:`evaluate_spec_v2` at one injection point (arrays (N,) or (N, 3))."""

    disturbance_at: str
    n_plants: int
    seed: int
    overshoot: np.ndarray  #: (N, 3) [%] tracking, of the response's own final value
    settling_time: np.ndarray  #: (N, 3) [s] tracking, 2 % band about the final value (NaN: never)
    tracking_error: np.ndarray  #: (N, 3) [rad] tracking, e(5 s)
    peak_deflection: np.ndarray  #: (N, 3) [rad] rejection, from q(t_on)
    recovery_time: np.ndarray  #: (N, 3) [s] rejection, into the band about q(t_on)
    final_error: np.ndarray  #: (N, 3) [rad] rejection, e(10 s)
    saturated_fraction: np.ndarray  #: (N,) share of samples commanding beyond the limit (both runs)
    time_at_limit_fraction: np.ndarray  #: (N,) share of samples applying the limit (both runs)
    diverged: np.ndarray  #: (N,) bool, either run
    meets_tracking: np.ndarray  #: (N,) bool
    meets_rejection: np.ndarray  #: (N,) bool

    @property
    def meets_spec(self) -> np.ndarray:
        """(N,) bool: both parts of spec v2."""
        return self.meets_tracking & self.meets_rejection

    def summary(self) -> dict[str, Any]:
        """Return the ``--spec v2 --json`` document.

        Pass rates (both, tracking, rejection), the worst joint's {p5, median, p95, max} of each
        metric, and the plants saturating, at the limit and diverged.
        """
        doc: dict[str, Any] = {
            "n_plants": int(self.n_plants),
            "seed": int(self.seed),
            "disturbance_at": self.disturbance_at,
            "spec": {**SPEC_V2, "text": SPEC_V2_TEXT},
            "pass_rate": float(np.mean(self.meets_spec)),
            "tracking_pass_rate": float(np.mean(self.meets_tracking)),
            "rejection_pass_rate": float(np.mean(self.meets_rejection)),
        }
        for key in WORST_JOINT_KEYS:
            worst = worst_joint(getattr(self, key))
            doc[key] = _stats(worst)
            doc[key]["unsettled_plants" if key == "settling_time" else "non_finite_plants"] = int(
                np.sum(~np.isfinite(worst))
            )
        doc["saturated_plants"] = int(np.sum(self.saturated_fraction > 0))
        doc["at_limit_plants"] = int(np.sum(self.time_at_limit_fraction > 0))
        doc["time_at_limit_fraction"] = _stats(self.time_at_limit_fraction)
        doc["diverged_plants"] = int(np.sum(self.diverged))
        return doc


def run_spec_v2_chunk(shared: dict[str, np.ndarray], chunk: dict[str, Any]) -> dict[str, np.ndarray]:
    """Run both spec v2 experiments for one chunk of plants (a task function).

    The plants are ``chunk["plant"]`` of ``shared``
    (:func:`arm3dof.robust.evaluate.shared_plants`), the compiled law ``chunk["law"]`` with its one
    parameter row and nominal model (:func:`arm3dof.robust.evaluate.kernel_chunks`' layout), at
    ``chunk["disturbance_at"]``.
    """
    idx = np.asarray(chunk["plant"], dtype=np.int64)
    plants = _models(np.asarray(shared["params"])[idx])
    tables = np.asarray(shared["tables"])[idx]
    at = chunk["disturbance_at"]
    who, run = bound_controllers(chunk) * idx.size, _run_kernel
    tr = SPEC_V2["tracking"]
    rj = SPEC_V2["rejection"]
    n_track = round(tr["seconds"] / DT)
    track = run(who, plants, tables[:, : n_track + 1], np.zeros(3), tr["seconds"], at)
    hold = run(who, plants, tables, _TARGET, rj["seconds"], at)
    limits = np.array([p.params.torque_limit for p in plants])
    sat_t, at_t = _limit_shares(track, limits)
    sat_h, at_h = _limit_shares(hold, limits)
    n_t, n_h = track.q.shape[1], hold.q.shape[1]
    return {
        **tracking_metrics(track.q, band=tr["band"]),
        **rejection_metrics(hold.q, onset=rj["onset"], band=rj["recovery_band"]),
        "saturated_fraction": (sat_t * n_t + sat_h * n_h) / (n_t + n_h),
        "time_at_limit_fraction": (at_t * n_t + at_h * n_h) / (n_t + n_h),
        "diverged": track.diverged | hold.diverged,
    }


def spec_v2_chunks(controller, n_plants: int, disturbance_at: str, chunk_size: int | None = None) -> list[dict]:
    """Return the chunks of :func:`run_spec_v2_chunk` that run ``controller`` on plants 0..n_plants-1.

    ``chunk_size`` None: :data:`CHUNK` for a continuous law, :data:`CHUNK_HELD` for a sampled one.
    """
    if not hasattr(controller, "kernel_law"):
        raise TypeError(f"spec v2 runs controllers with a compiled law (kernel_law()), not {controller!r}")
    c = _with_nominal(controller)
    law, params, shared = c.kernel_law()
    if chunk_size is None:
        chunk_size = CHUNK_HELD if law.sampled else CHUNK
    what = {
        "law": law,
        "params": np.asarray(params, dtype=np.float64)[None],
        "shared": tuple(shared),
        "period": getattr(c, "control_period", None) if law.sampled else None,
        "nominal": c.model.params.to_array()[None],
        "nominal_kind": c.model.name,
    }
    blocks = [np.arange(s, min(s + chunk_size, n_plants)) for s in range(0, n_plants, chunk_size)]
    return [{**what, "plant": b, "disturbance_at": disturbance_at} for b in blocks]


def verdicts(per_plant: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(meets_tracking, meets_rejection), bool (N,), of per-plant metrics (:data:`SPEC_V2`; NaN fails)."""
    tr = SPEC_V2["tracking"]
    rj = SPEC_V2["rejection"]
    ok = ~np.asarray(per_plant["diverged"], dtype=bool)
    with np.errstate(invalid="ignore"):
        tracking = (
            np.all(per_plant["overshoot"] <= tr["overshoot_max"], axis=1)
            & np.all(per_plant["settling_time"] <= tr["settling_max"], axis=1)
            & np.all(np.abs(per_plant["tracking_error"]) <= tr["final_error_max"], axis=1)
        )
        rejection = (
            np.all(per_plant["peak_deflection"] <= rj["peak_deflection_max"], axis=1)
            & np.all(per_plant["recovery_time"] <= rj["recovery_max"], axis=1)
            & np.all(np.abs(per_plant["final_error"]) <= rj["final_error_max"], axis=1)
        )
    return tracking & ok, rejection & ok


def evaluate_spec_v2(
    controller,
    n_plants: int = 1000,
    seed: int = 2022,
    mass_spread: float = DEFAULT_MASS_SPREAD,
    friction_spread: float = DEFAULT_FRICTION_SPREAD,
    *,
    disturbance_at: str = "torque",
    sample: PlantSample | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    executor=None,
    chunk_size: int | None = None,
) -> SpecV2Result:
    """Spec v2 for ``controller`` on ``n_plants`` plants drawn from ``seed`` (see the module documentation).

    Parameters
    ----------
    controller
        A kernel controller (``MPCController``, ``PIDController``; a nominal model of None
        means the thesis's default), a ``SampledLaw`` or a compiled RL policy
        (``PolicyController``).
    n_plants, seed, mass_spread, friction_spread
        The plant distribution (:func:`arm3dof.robust.draw_plants`); ignored when
        ``sample`` (plants already drawn) is given.
    disturbance_at
        ``"torque"`` or ``"chi"``.
    backend, ray_address, executor, chunk_size
        As :func:`arm3dof.robust.evaluate_over_plants` (``chunk_size`` None: a default per
        controller kind); the result does not depend on them.
    """
    check_disturbance_at(disturbance_at)
    if chunk_size is not None and (
        isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1
    ):
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    if sample is None:
        sample = draw_plants(n_plants, seed, mass_spread, friction_spread)
    chunks = spec_v2_chunks(controller, len(sample.plants), disturbance_at, chunk_size)
    own = executor is None
    ex = make_executor(backend, address=ray_address) if own else executor
    try:
        out = gather(ex.map(run_spec_v2_chunk, ex.put(shared_plants(sample)), chunks))
    finally:
        if own:
            ex.close()
    out["diverged"] = out["diverged"].astype(bool)
    tracking, rejection = verdicts(out)
    return SpecV2Result(
        disturbance_at=disturbance_at,
        n_plants=len(sample.plants),
        seed=int(seed),
        meets_tracking=tracking,
        meets_rejection=rejection,
        **out,
    )
