"""A controller over sampled plants: per-plant outcomes and their summary, on a local or Ray backend.

Method
------
1. Draw the plants (:func:`arm3dof.robust.plants.draw_plants`: parameters and disturbance
   tables from one seed).
2. Split the (controller, plant) runs into chunks of consecutive runs. A chunk is plain
   data: the controller's compiled law (:class:`~arm3dof.model.loop.CompiledLaw`), its parameter
   rows and shared arrays (an RL policy's network), the parameters of its nominal model and the
   plant indices; for a Python controller with no compiled law, its constructor settings. Every
   chunk reads the one shared plant set (parameters and tables).
3. Each chunk runs through the same compiled closed-loop driver, :func:`arm3dof.simulate_batch`
   (RK4 at 1 ms; a continuous law inside the right-hand side, a sampled law every control
   period), or :func:`arm3dof.simulate` plant by plant for a Python controller. A run's result
   does not depend on the batch it is in, so chunking, the backend (:mod:`arm3dof.distributed`)
   and the number of workers leave every bit unchanged.
4. The chunks' arrays, gathered in submission order, give per plant: IAE, overshoot and
   settling time (worst joint), peak |tau|, the share of samples with commanded torque
   beyond the limit, divergence, |e(10 s)|, and whether spec v1 holds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from dataclasses import dataclass as _dc
from typing import Any

import numpy as np

from arm3dof.distributed import LocalExecutor, RayExecutor, make_executor
from arm3dof.experiments import check_disturbance_at
from arm3dof.model import ArmParams, ThesisModel, make_model
from arm3dof.model.disturbance import Disturbance
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.robust.plants import (
    DEFAULT_FRICTION_SPREAD,
    DEFAULT_MASS_SPREAD,
    DT,
    SECONDS,
    SPEC_TEXT,
    SPEC_V1,
    PlantSample,
    draw_plants,
    meets_spec_v1,
    overshoot_percent,
    plant_from_row,
)
from arm3dof.simulation import simulate, simulate_batch

__all__ = [
    "DEFAULT_CHUNK",
    "METRIC_KEYS",
    "Bound",
    "PlantEvaluation",
    "bound_controllers",
    "controller_chunks",
    "evaluate_over_plants",
    "gather",
    "kernel_chunks",
    "outcomes",
    "run_kernel_chunk",
    "run_sampled_chunk",
    "shared_plants",
    "summarize",
]

#: runs per chunk (a chunk's disturbance tables take 240 kB per run)
DEFAULT_CHUNK = 200
#: the summarised per-plant metrics, in the order of the ``--json`` document
METRIC_KEYS = ("iae", "overshoot", "settling_time", "peak_torque")
_TARGET = np.asarray(THESIS_TARGET, dtype=np.float64)
_STEP = np.abs(_TARGET)


def shared_plants(sample: PlantSample, q0: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Collect what every chunk reads: the plants' parameter rows and disturbance tables.

    Those are the rows (n, 11), the tables (n, 10001, 3) and, given, initial angles ``q0``
    (n, 3) (a perturbation; the step is still measured from 0).
    """
    shared = {"params": sample.params, "tables": np.ascontiguousarray(sample.tables)}
    if q0 is not None:
        shared["q0"] = np.ascontiguousarray(q0, dtype=np.float64)
    return shared


def _initial(shared: dict[str, np.ndarray], idx: np.ndarray) -> np.ndarray:
    return np.asarray(shared["q0"])[idx] if "q0" in shared else np.zeros((idx.size, 3))


class Bound:
    """A compiled law bound to one parameter vector and a nominal model.

    Rebuilt inside a task from plain data, it is what :func:`arm3dof.simulate_batch` needs of
    a controller.
    """

    __slots__ = ("_law", "_params", "_shared", "control_period", "model")

    def __init__(self, law: Any, params: np.ndarray, shared: tuple, model: Any, control_period: float | None) -> None:
        self._law, self._params, self._shared = law, params, shared
        self.model = model
        self.control_period = control_period

    def kernel_law(self) -> tuple:
        """Return ``(law, params, shared)`` as bound."""
        return self._law, self._params, self._shared


def _models(rows: np.ndarray, kind: str = "thesis") -> list:
    """Build the models of parameter rows: the plants (thesis model) or a controller's nominal ``kind``."""
    cache: dict[bytes, Any] = {}
    out = []
    for row in rows:
        key = row.tobytes()
        if key not in cache:
            cache[key] = make_model(kind, ArmParams.from_array(np.asarray(row, dtype=np.float64)))
        out.append(cache[key])
    return out


def bound_controllers(chunk: dict[str, Any]) -> list[Bound]:
    """Rebuild the chunk's controllers: its law with each run's parameter row and nominal model."""
    nominals = _models(np.asarray(chunk["nominal"]), chunk.get("nominal_kind", "thesis"))
    law, shared, period = chunk["law"], tuple(chunk.get("shared", ())), chunk.get("period")
    return [Bound(law, np.array(p, dtype=np.float64), shared, m, period) for p, m in zip(chunk["params"], nominals)]


def run_kernel_chunk(shared: dict[str, np.ndarray], chunk: dict[str, Any]) -> dict[str, np.ndarray]:
    """Run one chunk of a compiled law on its plants (a task function); return raw per-run arrays.

    The law ``chunk["law"]`` with parameter rows ``chunk["params"]`` (m, n) and nominal models
    ``chunk["nominal"]`` (m, 11) runs on plants ``chunk["plant"]`` (m,) of ``shared``: the 10 s
    step with the plants' disturbance (``saturated``: the share of the 1 ms samples commanding
    beyond the limit).
    """
    idx = np.asarray(chunk["plant"], dtype=np.int64)
    plants = _models(np.asarray(shared["params"])[idx])
    b = simulate_batch(
        bound_controllers(chunk),
        plant=plants,
        seconds=SECONDS,
        dt=DT,
        q0=_initial(shared, idx),
        disturbance_tables=np.asarray(shared["tables"])[idx],
        disturbance_at=chunk.get("disturbance_at", "torque"),
    )
    return {
        "iae": b.iae,
        "peak_excursion": b.peak_excursion,
        "last_outside_band": b.last_outside_band,
        "final_error": b.final_error,
        "tau_peak": b.tau_peak_abs,
        "saturated": b.saturated_fraction,
        "diverged": b.diverged,
    }


def _tabulated(values: np.ndarray):
    @_dc(frozen=True, eq=False)
    class Tabulated(Disturbance):
        """A precomputed disturbance table (the plant's own pulse and noise)."""

        values: np.ndarray | None = None

        def table(self, times, rng):
            return self.values

    return Tabulated(name="plant", values=values)


def run_sampled_chunk(shared: dict[str, np.ndarray], chunk: dict[str, Any]) -> dict[str, np.ndarray]:
    """Run one chunk of a sampled Python controller plant by plant (a task function).

    ``chunk["cmpc"]`` holds ``ConstrainedMPC`` keyword arguments; the metrics are computed from
    the recordings as the kernel computes them.
    """
    # lazy: imports scipy.sparse and osqp, needed by a constrained-MPC run only
    from arm3dof.control import ConstrainedMPC

    idx = np.asarray(chunk["plant"], dtype=np.int64)
    rows = np.asarray(shared["params"])[idx]
    tables = np.asarray(shared["tables"])[idx]
    keys = ("iae", "peak_excursion", "last_outside_band", "final_error", "tau_peak", "saturated", "diverged")
    out: dict[str, list] = {k: [] for k in keys}
    for row, table in zip(rows, tables):
        plant = plant_from_row(row)
        ctrl = ConstrainedMPC(**chunk["cmpc"])
        r = simulate(ctrl, plant=plant, disturbance=_tabulated(np.array(table)), seconds=SECONDS, dt=DT)
        e = r.reference - r.q
        y = np.abs(e).sum(axis=1)
        out["iae"].append(float(np.sum(0.5 * DT * (y[1:] + y[:-1]))))
        direction = np.sign(_TARGET)
        out["peak_excursion"].append(np.nanmax(direction * r.q, axis=0))
        outside = np.abs(r.q - _TARGET) > 0.02 * _STEP
        last = np.array([r.t[np.nonzero(outside[:, j])[0][-1]] if outside[:, j].any() else 0.0 for j in range(3)])
        out["last_outside_band"].append(last)
        out["final_error"].append(_TARGET - r.q[-1])
        out["tau_peak"].append(np.nanmax(np.abs(r.tau), axis=0))
        over = np.any(np.abs(r.tau_command) > r.torque_limit, axis=1)
        out["saturated"].append(float(np.mean(over)))
        out["diverged"].append(bool(r.diverged))
    return {k: np.asarray(v) for k, v in out.items()}


def kernel_chunks(
    law: Any,
    param_rows: np.ndarray,
    nominal_rows: np.ndarray,
    n_plants: int,
    chunk_size: int = DEFAULT_CHUNK,
    *,
    shared: tuple = (),
    period: float | None = None,
) -> list[dict[str, Any]]:
    """Split the runs (candidate c, plant p) into chunks of ``chunk_size``, c-major (run c n_plants + p).

    Candidate c is ``law`` with parameters ``param_rows[c]`` and nominal model ``nominal_rows[c]``.
    """
    nominal_rows = np.atleast_2d(np.asarray(nominal_rows, dtype=np.float64))
    C = nominal_rows.shape[0]
    param_rows = np.asarray(param_rows, dtype=np.float64).reshape(C, -1)
    run_c = np.repeat(np.arange(C), n_plants)
    run_p = np.tile(np.arange(n_plants), C)
    return [
        {
            "law": law,
            "shared": shared,
            "period": period,
            "params": param_rows[run_c[s : s + chunk_size]],
            "nominal": nominal_rows[run_c[s : s + chunk_size]],
            "plant": run_p[s : s + chunk_size],
        }
        for s in range(0, C * n_plants, chunk_size)
    ]


def gather(results: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Concatenate the chunks' arrays in submission order."""
    return {k: np.concatenate([np.asarray(r[k]) for r in results]) for k in results[0]}


def outcomes(raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-run outcomes of gathered raw arrays: the metrics of the summary and spec v1."""
    overshoot = overshoot_percent(raw["peak_excursion"], _TARGET)
    return {
        "iae": raw["iae"],
        "overshoot": overshoot.max(axis=1),
        "settling_time": (raw["last_outside_band"] + DT).max(axis=1),
        "peak_torque": raw["tau_peak"].max(axis=1),
        "final_error": raw["final_error"],
        "saturated_fraction": raw["saturated"],
        "diverged": raw["diverged"].astype(bool),
        "meets_spec": meets_spec_v1(raw["final_error"], overshoot, raw["saturated"], raw["diverged"]),
    }


def _stats(x: np.ndarray) -> dict[str, float]:
    finite = np.asarray(x, dtype=np.float64)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return {"p5": math.nan, "median": math.nan, "p95": math.nan, "max": math.nan}
    return {
        "p5": float(np.percentile(finite, 5)),
        "median": float(np.median(finite)),
        "p95": float(np.percentile(finite, 95)),
        "max": float(finite.max()),
    }


def summarize(per_plant: dict[str, np.ndarray], n_plants: int, seed: int) -> dict[str, Any]:
    """Build the ``arm3dof robustness --json`` document (percentiles over the finite values)."""
    doc: dict[str, Any] = {
        "n_plants": int(n_plants),
        "seed": int(seed),
        "spec": {**SPEC_V1, "text": SPEC_TEXT},
        "pass_rate": float(np.mean(per_plant["meets_spec"])),
    }
    for key in METRIC_KEYS:
        doc[key] = _stats(per_plant[key])
    doc["saturated_plants"] = int(np.sum(np.asarray(per_plant["saturated_fraction"]) > 0))
    doc["diverged_plants"] = int(np.sum(per_plant["diverged"]))
    return doc


@dataclass
class PlantEvaluation:
    """Outcome of :func:`evaluate_over_plants`: per-plant arrays (N,) and their summary."""

    n_plants: int
    seed: int
    mass_spread: float
    friction_spread: float
    iae: np.ndarray  #: [rad s] trapezoid integral of sum_j |e_j| over 10 s
    overshoot: np.ndarray  #: [%] worst joint
    settling_time: np.ndarray  #: [s] worst joint, 2 % band, one step after the last sample outside
    peak_torque: np.ndarray  #: [N m] largest applied |tau|
    final_error: np.ndarray  #: (N, 3) [rad] e(10 s)
    saturated_fraction: np.ndarray  #: share of the 1 ms samples commanding beyond the limit
    diverged: np.ndarray  #: bool
    meets_spec: np.ndarray  #: bool, spec v1
    draws: np.ndarray  #: (N, 6) the plants' factors (:data:`arm3dof.robust.plants.DRAW_COLUMNS`)
    backend: dict[str, Any] = field(default_factory=dict)
    disturbance_at: str = "torque"  #: where the tables entered ("torque" or "chi")

    def summary(self) -> dict[str, Any]:
        """Return the ``--json`` document.

        Its keys: n_plants, seed, spec, disturbance_at, pass_rate, iae, overshoot, settling_time,
        peak_torque ({p5, median, p95, max} each), saturated_plants, diverged_plants.
        """
        return {**summarize(self.__dict__, self.n_plants, self.seed), "disturbance_at": self.disturbance_at}


def _with_nominal(controller: Any) -> Any:
    """Give a classical controller without a nominal model the thesis's (a sampled law or policy has its own)."""
    if controller.model is not None or not dataclasses.is_dataclass(controller):
        return controller
    return dataclasses.replace(controller, model=ThesisModel())  # type: ignore[type-var]  # typeshed: is_dataclass(Any) may be a class


def controller_chunks(controller: Any, n_plants: int, chunk_size: int = DEFAULT_CHUNK) -> tuple[Any, list]:
    """Return the task function and chunks that run ``controller`` on plants 0..n_plants-1."""
    if hasattr(controller, "kernel_law"):
        c = _with_nominal(controller)
        law, params, shared = c.kernel_law()
        period = getattr(c, "control_period", None) if law.sampled else None
        chunks = kernel_chunks(
            law, np.asarray(params)[None], c.model.params.to_array()[None], n_plants, chunk_size,
            shared=tuple(shared), period=period,
        )  # fmt: skip
        for chunk in chunks:
            chunk["nominal_kind"] = c.model.name
        return run_kernel_chunk, chunks
    blocks = [np.arange(s, min(s + chunk_size, n_plants)) for s in range(0, n_plants, chunk_size)]
    describe = getattr(controller, "describe", None)
    if callable(describe) and describe().get("kind") == "cmpc":
        d = describe()
        kw = {
            "horizon": d["horizon"],
            "control_period": d["control_period"],
            "model": d["model"],
            "torque_limit": d["torque_limit"],
            "position_weight": d["position_weight"],
            "velocity_weight": d["velocity_weight"],
            "move_weight": d["move_weight"],
            "observer_gain": d["observer_gain"],
            "q_min": d["q_min"],
            "q_max": d["q_max"],
            "qp_solver": d.get("qp_solver", "osqp"),
        }
        return run_sampled_chunk, [{"cmpc": kw, "plant": b} for b in blocks]
    raise TypeError(f"cannot evaluate {controller!r} over plants: a kernel controller, an RL policy or cmpc")


def evaluate_over_plants(
    controller: Any,
    n_plants: int = 1000,
    seed: int = 2022,
    mass_spread: float = DEFAULT_MASS_SPREAD,
    friction_spread: float = DEFAULT_FRICTION_SPREAD,
    *,
    backend: str = "local",
    ray_address: str | None = None,
    executor: LocalExecutor | RayExecutor | None = None,
    chunk_size: int = DEFAULT_CHUNK,
    disturbance_at: str = "torque",
    sample: PlantSample | None = None,
    q0: np.ndarray | None = None,
) -> PlantEvaluation:
    """Run ``controller`` on ``n_plants`` plants drawn from ``seed`` (disturbance on, 10 s step).

    Parameters
    ----------
    controller
        A kernel controller (``MPCController``, ``PIDController``; a nominal model of None
        means the thesis's default), an RL policy (``PolicyController``) or ``ConstrainedMPC``.
    n_plants, seed, mass_spread, friction_spread
        The plant distribution (:func:`arm3dof.robust.plants.draw_plants`).
    backend, ray_address
        ``"local"`` or ``"ray"`` (a cluster at ``"HOST:PORT"``, else a Ray instance started
        here and stopped afterwards); ignored when ``executor`` is given.
    executor
        An executor of :mod:`arm3dof.distributed` to reuse (left open).
    chunk_size
        Runs per task; the result does not depend on it.
    disturbance_at
        Where the plants' tables enter: ``"torque"`` (the joint torques) or ``"chi"`` (the
        synthetic control; :func:`arm3dof.simulate_batch`). The constrained MPC runs at the
        torque only.
    sample
        The plants, already drawn (``draw_plants(n_plants, seed, ...)``); None: drawn here.
    q0
        (n_plants, 3) initial angles [rad], a perturbation of the rest at 0 (the step and its
        metrics are still measured from 0); None: rest at 0.

    Returns
    -------
    PlantEvaluation
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")

    check_disturbance_at(disturbance_at)
    fn, chunks = controller_chunks(controller, n_plants, int(chunk_size))
    if disturbance_at != "torque" and fn is run_sampled_chunk:
        raise ValueError(f"disturbance_at {disturbance_at!r} is not supported for cmpc over plants; use 'torque'")
    for c in chunks:
        c["disturbance_at"] = disturbance_at
    if q0 is not None:
        q0 = np.asarray(q0, dtype=np.float64)
        if q0.shape != (n_plants, 3) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be finite with shape ({n_plants}, 3), got shape {q0.shape}")
        if fn is run_sampled_chunk:
            raise ValueError("q0 is not supported for cmpc over plants")
    if sample is None:
        sample = draw_plants(n_plants, seed, mass_spread, friction_spread)
    elif len(sample.plants) != n_plants:
        raise ValueError(f"sample holds {len(sample.plants)} plants, not n_plants = {n_plants}")
    own = executor is None
    ex = make_executor(backend, address=ray_address) if executor is None else executor  # own
    try:
        raw = gather(ex.map(fn, ex.put(shared_plants(sample, q0)), chunks))
        info = ex.describe()
    finally:
        if own:
            ex.close()
    o = outcomes(raw)
    return PlantEvaluation(
        n_plants=int(n_plants),
        seed=int(seed),
        mass_spread=float(mass_spread),
        friction_spread=float(friction_spread),
        draws=sample.draws,
        backend=info,
        disturbance_at=disturbance_at,
        **o,
    )
