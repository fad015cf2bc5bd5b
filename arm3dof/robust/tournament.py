"""Many designs, several references, both injection points: spec v1 and v2 per plant, in one pass.

Method
------
1. **Runs.** For every design, every reference of :func:`arm3dof.robust.references.reference_set`
   and every injection point (``"torque"``, ``"chi"``), the design runs on the first
   ``n_r`` plants of one drawn :class:`~arm3dof.robust.plants.PlantSample` (the same plants
   and disturbance tables for every design: common random numbers). Per (plant, reference,
   point) three closed loops run through :func:`arm3dof.simulate_batch`: spec v1's 10 s
   disturbed step to the reference's target (not recorded: the driver's own metrics), spec
   v2's 5 s tracking step (noise only) and its 10 s rejection run (at rest at the target,
   pulse + noise), both recorded (:mod:`arm3dof.robust.spec_v2`).
2. **Batching.** Designs that share a compiled law (its shared arrays, its control period,
   its parameter shape and the kind of its nominal model) run in the same chunks, each run
   with its own parameter row and nominal model (:func:`arm3dof.robust.evaluate.kernel_chunks`),
   so that e.g. the MPC and PID designs, which are one law, fill the driver's lanes together.
   A run's result does not depend on the chunk it is in.
3. **Targets other than the thesis step.** Spec v1's overshoot and spec v2's tracking
   overshoot and settling band are percentages of a joint's step. A random target can have a
   joint step of a few hundredths of a radian, which would turn millimetres of coupling
   motion or the payload pulse into an overshoot of hundreds of percent. So a joint whose
   target step is below :data:`STEP_FLOOR` (pi/6 rad, the thesis step's smallest joint
   step, that of joint 2) is judged against that floor instead: overshoot = excess /
   STEP_FLOOR, settling band = 2 % of STEP_FLOOR. On the thesis step and its x1.1 scaling no
   joint is below the floor, so there the figures are exactly spec v1's and spec v2's
   (:func:`tracking_metrics` is step_info's arithmetic, vectorised; the tests compare it with
   :func:`arm3dof.robust.spec_v2.tracking_metrics` bit for bit).
4. **Outcome.** Per (design, reference, point), arrays over the plants: spec v1's verdict,
   IAE, peak applied |tau| and commanded saturation share; spec v2's verdicts, and the
   worst joint's recovery time and peak deflection with the other criteria's verdict
   (so that the pass rate against another recovery limit or deflection bound is a
   re-threshold, :func:`spec_v2_pass`, with no new simulation).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from arm3dof.distributed import LocalExecutor
from arm3dof.model.reference import StepReference
from arm3dof.robust.evaluate import _models, _with_nominal, bound_controllers, gather, kernel_chunks, shared_plants
from arm3dof.robust.plants import DT, SECONDS, SPEC_V1, PlantSample
from arm3dof.robust.references import ReferenceCase
from arm3dof.robust.spec_v2 import SPEC_V2, rejection_metrics, step_info_arrays, worst_joint
from arm3dof.simulation import simulate_batch

__all__ = [
    "POINTS",
    "STEP_FLOOR",
    "Outcome",
    "evaluate_designs",
    "run_tournament_chunk",
    "spec_v2_pass",
    "tracking_metrics",
]

#: [rad] the smallest joint step judged in percent of itself: the thesis step's joint 2 (pi/6)
STEP_FLOOR = math.pi / 6
#: the injection points, in report order
POINTS = ("torque", "chi")
#: runs per chunk: a continuous law (its recordings take 1.7 MB per run and experiment); a sampled one
CHUNK, CHUNK_SAMPLED = 50, 128


def _norm(target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(|target|, floored): the per-joint step and which joints are judged against :data:`STEP_FLOOR`."""
    step = np.abs(np.asarray(target, dtype=np.float64))
    return step, step < STEP_FLOOR


def tracking_metrics(q: np.ndarray, target: Sequence[float] | np.ndarray, dt: float = DT, band: float = 0.02) -> dict:
    """Overshoot [%], settling time [s] and final error [rad] per joint, (m, 3), of steps ``q`` (m, n + 1, 3).

    python-control's ``step_info`` arithmetic about each joint's own final value yf = q(T),
    written over whole arrays (its overshoot |100 (max(sign(yf) y) - |yf|) / yf| when
    positive, else 0; its settling time the sample after the last with |y / yf - 1| >= band),
    except for a joint whose target step is below :data:`STEP_FLOOR`, where the excess and
    the band are taken against the floor: overshoot 100 excess / STEP_FLOOR, outside the
    band when |y - yf| >= band STEP_FLOOR. NaN where step_info gives none (a non-finite
    response, yf = 0, never settled).
    """
    target = np.asarray(target, dtype=np.float64)
    _, floored = _norm(target)
    return step_info_arrays(q, target, floored, STEP_FLOOR, dt, band)


def _recorded_q(
    ctrls, plants, tables, q0, seconds: float, at: str, target: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Record the runs towards ``target``: angles (m, n + 1, 3) and divergence (m,).

    Only the angles are stacked: the verdicts read nothing else of the recordings.
    """
    b = simulate_batch(
        list(ctrls),
        plant=list(plants),
        reference=StepReference(tuple(target)),
        seconds=seconds,
        dt=DT,
        q0=q0,
        disturbance_tables=tables,
        record=True,
        disturbance_at=at,
    )
    assert b.recorded is not None  # record=True
    return b.recorded[:, 0], np.asarray(b.diverged, dtype=bool)


def _v1(raw: dict[str, np.ndarray], target: np.ndarray) -> dict[str, np.ndarray]:
    """Spec v1 of one reference from the driver's metrics (overshoot against the floored step)."""
    step, floored = _norm(target)
    denom = np.where(floored, STEP_FLOOR, step)
    overshoot = np.maximum(0.0, (raw["peak_excursion"] - step) / denom * 100.0)
    final = raw["final_error"]
    sat, div = raw["saturated"], raw["diverged"].astype(bool)
    meets = (
        np.all(np.abs(final) <= SPEC_V1["final_error_max"], axis=1)
        & np.all(overshoot <= SPEC_V1["overshoot_max"], axis=1)
        & (sat == 0)
        & ~div
    )
    return {"meets": meets, "iae": raw["iae"], "peak_torque": raw["tau_peak"].max(axis=1), "saturated": sat}


def run_tournament_chunk(shared: dict[str, np.ndarray], chunk: dict[str, Any]) -> dict[str, np.ndarray]:
    """Run spec v1 and both spec v2 experiments of the chunk's runs (a task function).

    The runs are the law, parameter rows and nominal models of
    :func:`arm3dof.robust.evaluate.kernel_chunks`, on plants ``chunk["plant"]`` of ``shared``,
    towards ``chunk["target"]``, with the tables at ``chunk["disturbance_at"]``.
    """
    idx = np.asarray(chunk["plant"], dtype=np.int64)
    plants = _models(np.asarray(shared["params"])[idx])
    tables = np.asarray(shared["tables"])[idx]
    at = chunk["disturbance_at"]
    target = np.asarray(chunk["target"], dtype=np.float64)
    ctrls = bound_controllers(chunk)
    b = simulate_batch(
        ctrls,
        plant=plants,
        reference=StepReference(tuple(target)),
        seconds=SECONDS,
        dt=DT,
        q0=np.zeros(3),
        disturbance_tables=tables,
        disturbance_at=at,
    )
    v1 = _v1(
        {
            "iae": b.iae,
            "peak_excursion": b.peak_excursion,
            "final_error": b.final_error,
            "tau_peak": b.tau_peak_abs,
            "saturated": b.saturated_fraction,
            "diverged": b.diverged,
        },
        target,
    )
    tr, rj = SPEC_V2["tracking"], SPEC_V2["rejection"]
    n_track = round(tr["seconds"] / DT)
    q_track, div_track = _recorded_q(ctrls, plants, tables[:, : n_track + 1], np.zeros(3), tr["seconds"], at, target)
    q_hold, div_hold = _recorded_q(ctrls, plants, tables, target, rj["seconds"], at, target)
    trk = tracking_metrics(q_track, target, band=tr["band"])
    rej = rejection_metrics(q_hold, onset=rj["onset"], band=rj["recovery_band"])
    rej["final_error"] = target - q_hold[:, -1, :]
    ok = ~(div_track | div_hold)
    with np.errstate(invalid="ignore"):
        tracking = (
            np.all(trk["overshoot"] <= tr["overshoot_max"], axis=1)
            & np.all(trk["settling_time"] <= tr["settling_max"], axis=1)
            & np.all(np.abs(trk["tracking_error"]) <= tr["final_error_max"], axis=1)
            & ok
        )
        rest = np.all(np.abs(rej["final_error"]) <= rj["final_error_max"], axis=1) & ok
    return {
        "v1": v1["meets"],
        "iae": v1["iae"],
        "peak_torque": v1["peak_torque"],
        "saturated": v1["saturated"],
        "tracking": tracking,
        "rejection_rest": rest,
        "deflection": worst_joint(rej["peak_deflection"]),
        "recovery": worst_joint(rej["recovery_time"]),
    }


def spec_v2_pass(
    o: dict[str, np.ndarray], recovery_max: float | None = None, deflection_max: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Return the (tracking, rejection) verdicts (N,) of one :class:`Outcome` entry.

    The recovery limit [s] and deflection bound [rad] are given (None:
    :data:`~arm3dof.robust.spec_v2.SPEC_V2`'s).
    """
    rj = SPEC_V2["rejection"]
    r = rj["recovery_max"] if recovery_max is None else recovery_max
    d = rj["peak_deflection_max"] if deflection_max is None else deflection_max
    rejection = o["rejection_rest"] & (o["recovery"] <= r) & (o["deflection"] <= d)
    return o["tracking"], rejection


@dataclass
class Outcome:
    """Hold the per-plant arrays of one design.

    ``runs[(reference name, point)]`` maps to the keys of :func:`run_tournament_chunk`, plus
    ``"v2"`` (both parts) and ``"rejection"``.
    """

    name: str
    runs: dict[tuple[str, str], dict[str, np.ndarray]]


def _law_key(c: Any) -> tuple:
    law, params, shared = c.kernel_law()
    period = getattr(c, "control_period", None) if law.sampled else None
    return (id(law), tuple(id(a) for a in shared), period, np.asarray(params).shape, c.model.name)


def evaluate_designs(
    designs: dict[str, Any],
    sample: PlantSample,
    references: Sequence[ReferenceCase],
    counts: Sequence[int],
    *,
    points: Sequence[str] = POINTS,
    executor: Any = None,
) -> dict[str, Outcome]:
    """Every design on every reference and injection point (see the module documentation).

    Parameters
    ----------
    designs
        Name -> a controller with a compiled law (``kernel_law()``; a nominal model of None
        means the thesis's default).
    sample
        The plants (:func:`arm3dof.robust.draw_plants`).
    references, counts
        The references and, for each, how many of the sample's first plants run it.
    points
        The injection points.
    executor
        An executor of :mod:`arm3dof.distributed` (None: this process).
    """
    if len(counts) != len(references):
        raise ValueError(f"need one plant count per reference, got {len(counts)} for {len(references)}")
    n = len(sample.plants)
    for ref, k in zip(references, counts):
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= n:
            raise ValueError(f"plants for reference {ref.name!r} must be in 1..{n}, got {k!r}")
    ctrls = {}
    for name, c in designs.items():
        if not hasattr(c, "kernel_law"):
            raise TypeError(f"design {name!r} has no compiled law (kernel_law())")
        ctrls[name] = _with_nominal(c)
    groups: dict[tuple, list[str]] = {}
    for name, c in ctrls.items():
        groups.setdefault(_law_key(c), []).append(name)
    ex = LocalExecutor() if executor is None else executor
    handle = ex.put(shared_plants(sample))
    runs: dict[str, dict] = {name: {} for name in ctrls}
    for names in groups.values():
        first = ctrls[names[0]]
        law, _, shared = first.kernel_law()
        period = getattr(first, "control_period", None) if law.sampled else None
        params = np.stack([np.asarray(ctrls[k].kernel_law()[1], dtype=np.float64) for k in names])
        nominal = np.stack([ctrls[k].model.params.to_array() for k in names])
        size = CHUNK_SAMPLED if law.sampled else CHUNK
        for ref, k in zip(references, counts):
            for at in points:
                chunks = kernel_chunks(law, params, nominal, int(k), size, shared=tuple(shared), period=period)
                for ch in chunks:
                    ch.update(nominal_kind=first.model.name, target=ref.target, disturbance_at=at)
                out = gather(ex.map(run_tournament_chunk, handle, chunks))
                for i, name in enumerate(names):
                    part = {key: v[i * int(k) : (i + 1) * int(k)] for key, v in out.items()}
                    tracking, rejection = spec_v2_pass(part)
                    part["rejection"] = rejection
                    part["v2"] = tracking & rejection
                    runs[name][(ref.name, at)] = part
    return {name: Outcome(name, runs[name]) for name in designs}
