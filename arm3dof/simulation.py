"""Closed-loop simulation: one runner for a single run, one for a batch.

Both call the compiled closed-loop driver (:func:`arm3dof.model.loop.run_closed_loop`) with
each controller's compiled law (``kernel_law()``): fixed-step RK4 (1 ms default) over
(q, qd, z), a continuous law evaluated inside the right-hand side, a sampled law (an RL
policy, a digital PID, the constrained MPC) every ``control_period`` with its command held,
the torque saturated at the plant's limit, the disturbance and the Coulomb sign held over
each step. A run of the single runner is a batch of one, so the two agree bit for bit.

A controller with no compiled law (any Python callable with ``control_period``, ``reset()``
and ``__call__``) runs through :func:`simulate` too, sampled at its period with the torque
held in between (:func:`arm3dof.model.loop.step_held`).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from arm3dof._io import atomic_write_bytes, atomic_write_text
from arm3dof.limits import MAX_STEPS
from arm3dof.model import loop as L
from arm3dof.model.compiled import as_kernel_array
from arm3dof.model.disturbance import Disturbance, make_disturbance
from arm3dof.model.dynamics import ArmModel, make_model
from arm3dof.model.reference import Reference, make_reference

__all__ = ["BatchResult", "SampledController", "SimulationResult", "check_dt", "simulate", "simulate_batch"]

_RECORDED = ("q", "qd", "reference", "disturbance", "chi", "tau_command", "tau")


@runtime_checkable
class SampledController(Protocol):
    """A controller evaluated every ``control_period`` seconds, torque held in between.

    ``__call__(t, q, qd, r, rd)`` returns the commanded joint torque (3,) [N m]; ``reset()``
    is called before each run. Optionally, ``run_info()`` returns a dict that :func:`simulate`
    adds to the result's ``info`` after the run (``ConstrainedMPC``: ``qp_failures``).
    """

    control_period: float

    def reset(self) -> None:
        """Forget the previous run's memory; called before each run."""
        ...

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray) -> np.ndarray:
        """Return the commanded joint torque (3,) [N m] at one sample."""
        ...


def check_dt(dt: Any, name: str = "dt") -> float:
    """Return ``dt`` as a positive finite float of seconds; ValueError naming ``name`` otherwise."""
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {dt!r}") from None
    if not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"{name} must be a positive finite number of seconds, got {dt!r}")
    return dt


@contextmanager
def _kernel_errors():
    """Turn a compiled kernel's exception (numba re-raises ZeroDivisionError as SystemError) into ValueError."""
    try:
        yield
    except (SystemError, ZeroDivisionError, FloatingPointError, OverflowError) as exc:
        cause = exc.__cause__ or exc.__context__ or exc
        raise ValueError(
            f"the simulation kernel failed ({type(cause).__name__}: {cause}): the plant's parameters or the initial "
            "state are outside the model's range"
        ) from None


def _n_steps(seconds: float, dt: float, runs: int = 1) -> int:
    try:
        seconds = float(seconds)
    except (TypeError, ValueError):
        raise ValueError(f"seconds must be a number, got {seconds!r}") from None
    if not math.isfinite(seconds) or seconds <= 0:
        raise ValueError(f"seconds must be a positive finite number, got {seconds!r}")
    steps = seconds / dt
    if steps * runs > MAX_STEPS:
        per_step = (1 + 3 * len(_RECORDED)) * 8
        raise ValueError(
            f"seconds = {seconds:g} at dt = {dt:g} is {steps:.4g} steps"
            + (f" x {runs} runs" if runs > 1 else "")
            + f" ({steps * runs * per_step / 1e9:.3g} GB of trajectory); at most {MAX_STEPS} are simulated"
        )
    n = int(round(steps))
    if n < 1:
        raise ValueError(f"seconds ({seconds}) must be at least one step of dt ({dt})")
    return n


def _vec3(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _vec3_or_rows(name: str, value, n: int) -> np.ndarray:
    """Check a (3,) vector shared by every run, or one row of 3 per run ((n, 3))."""
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 2:
        if a.shape != (n, 3) or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be 3 finite values or ({n}, 3) of them, got shape {a.shape}")
        return a
    return _vec3(name, value)


def _rng(seed) -> np.random.Generator | None:
    if seed is None or isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.default_rng(seed)


@dataclass
class SimulationResult:
    """One simulated run, sampled at t_k = k dt.

    Arrays of shape (n + 1, 3): ``q`` [rad], ``qd`` [rad/s], ``reference`` [rad],
    ``disturbance`` [N m], ``chi`` (synthetic control) [rad/s^2], ``tau_command`` and
    ``tau`` (applied, after saturation) [N m]. ``diverged`` flags a runaway state, after
    which the arrays hold NaN. A sampled controller (:class:`SampledController`) records
    the synthetic control it applied when it exposes one as a ``chi`` attribute (3,) after
    each call, held over the control period like its torque: the constrained MPC and an RL
    policy acting through feedback linearization do. One that commands torque directly (a
    raw-torque RL policy) has no synthetic control: its ``chi`` is NaN throughout, by
    definition, while ``diverged`` stays False; read ``tau_command`` instead.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    reference: np.ndarray
    disturbance: np.ndarray
    chi: np.ndarray
    tau_command: np.ndarray
    tau: np.ndarray
    torque_limit: float
    diverged: bool = False
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def error(self) -> np.ndarray:
        """Tracking error e = r - q, shape (n + 1, 3)."""
        return self.reference - self.q

    @property
    def dt(self) -> float:
        """Recording step [s]."""
        return float(self.t[1] - self.t[0])

    def columns(self) -> dict[str, np.ndarray]:
        """Return the recording as named columns: ``t`` and ``NAME_j`` for every recorded quantity and joint."""
        cols = {"t": self.t}
        for name in _RECORDED:
            arr = getattr(self, name)
            for j in range(3):
                cols[f"{name}_{j + 1}"] = arr[:, j]
        return cols

    def to_npz(self, path: str | Path) -> None:
        """Write :meth:`columns` to ``path`` as a ``.npz`` file, atomically."""
        buf = io.BytesIO()
        np.savez(buf, **self.columns())  # type: ignore[arg-type]  # numpy's stub: ** may fill allow_pickle
        atomic_write_bytes(path, buf.getvalue())

    def to_csv(self, path: str | Path) -> None:
        """Write :meth:`csv_text` to ``path``, atomically."""
        atomic_write_text(path, self.csv_text())

    def csv_text(self) -> str:
        """Return the trajectory as CSV text (what :meth:`to_csv` writes), every float exact (``repr``)."""
        cols = self.columns()
        names = list(cols)
        data = np.column_stack([cols[n] for n in names])
        lines = [",".join(names)]
        lines += [",".join(repr(float(v)) for v in row) for row in data]
        return "\n".join(lines) + "\n"

    def to_pandas(self):
        """Return :meth:`columns` as a pandas DataFrame indexed by ``t`` (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - optional dependency
            raise ImportError("to_pandas() needs pandas: pip install pandas") from exc
        return pd.DataFrame(self.columns()).set_index("t")


@dataclass
class BatchResult:
    """Running metrics of N simulations (no trajectories unless ``record=True``).

    ``iae``, ``ise``, ``itae`` (N,): trapezoid integrals of sum_j |e_j|, sum_j e_j^2 and
    t sum_j |e_j|; ``tau_min``, ``tau_max`` (N, 3) of the applied torque;
    ``saturated_fraction`` (N,): share of samples with any commanded |tau| above the limit;
    ``peak_excursion`` (N, 3): largest (q - q0) in the direction of the final reference;
    ``last_outside_band`` (N, 3): last sample time with |q - r(T)| > 2 % of |r(T) - q0|;
    ``final_error`` (N, 3); ``diverged`` (N,) bool; ``recordings``: list of
    :class:`SimulationResult` when recorded, and ``recorded`` the one array (N, 7, n + 1, 3)
    whose slices they are (channels in :class:`SimulationResult`'s order: q, qd, reference,
    disturbance, chi, tau_command, tau), for batch post-processing without stacking.
    """

    t: np.ndarray
    iae: np.ndarray
    ise: np.ndarray
    itae: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray
    saturated_fraction: np.ndarray
    peak_excursion: np.ndarray
    last_outside_band: np.ndarray
    final_error: np.ndarray
    diverged: np.ndarray
    recordings: list[SimulationResult] | None = None
    info: list[dict[str, Any]] = field(default_factory=list)  #: per run, what its law reports (cmpc: qp_failures)
    recorded: np.ndarray | None = None  #: (N, 7, n + 1, 3) when recorded: the recordings' arrays, stacked

    @property
    def tau_peak_abs(self) -> np.ndarray:
        """Largest |tau| per joint over the run, (N, 3)."""
        return np.maximum(np.abs(self.tau_min), np.abs(self.tau_max))


def _as_list(value, n: int, name: str) -> list:
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ValueError(f"{name} has {len(value)} entries, expected {n}")
        return list(value)
    return [value] * n


def _disturbance_tables(
    disturbance_tables, disturbance, seeds, times: np.ndarray, N: int
) -> tuple[np.ndarray, np.ndarray]:
    """Build the disturbance torques of :func:`simulate_batch`: the tables, (K, n + 1, 3), and each run's row in them."""
    n = times.size - 1
    if disturbance_tables is not None:
        tables = np.asarray(disturbance_tables, dtype=np.float64)
        if tables.ndim == 2:
            tables = tables[None]
        if tables.shape[1:] != (n + 1, 3) or tables.shape[0] not in (1, N):
            raise ValueError(f"disturbance_tables must have shape (n+1, 3) or (N, n+1, 3), got {tables.shape}")
        if not np.all(np.isfinite(tables)):
            raise ValueError("disturbance_tables must be finite")
        dist_idx = np.zeros(N, dtype=np.int64) if tables.shape[0] == 1 else np.arange(N, dtype=np.int64)
    else:
        dist = make_disturbance(disturbance)
        if dist.is_random:
            if seeds is None:
                raise ValueError(f"disturbance {dist.name!r} is random: pass seeds")
            if isinstance(seeds, (list, tuple, np.ndarray)):
                seed_list = _as_list(list(seeds), N, "seeds")
                uniq = list(dict.fromkeys(seed_list))
                tables = np.stack([dist.table(times, _rng(s)) for s in uniq])
                dist_idx = np.array([uniq.index(s) for s in seed_list], dtype=np.int64)
            else:
                tables = dist.table(times, _rng(seeds))[None]
                dist_idx = np.zeros(N, dtype=np.int64)
        else:
            tables = dist.table(times, None)[None]
            dist_idx = np.zeros(N, dtype=np.int64)
    return tables, dist_idx


def simulate_batch(
    controllers: Sequence | Any,
    *,
    plant: str | ArmModel | Sequence[str | ArmModel] = "thesis",
    reference: str | Reference | None = None,
    disturbance: str | Disturbance | None = None,
    seconds: float = 5.0,
    dt: float = 1e-3,
    q0=(0.0, 0.0, 0.0),
    qd0=(0.0, 0.0, 0.0),
    seeds: Sequence[int | None] | int | np.random.Generator | None = None,
    disturbance_tables: np.ndarray | None = None,
    record: bool = False,
    disturbance_at: str = "torque",
    band: float = L.BAND,
) -> BatchResult:
    """Run N closed-loop simulations together (one per controller/plant/seed).

    Parameters
    ----------
    controllers
        One controller or a sequence of N (``MPCController``, ``PIDController``,
        ``OpenLoop``; each nominal ``model`` None means "the plant's model").
    plant
        Plant model name or :class:`ArmModel`, or a sequence of N of them.
    reference, disturbance
        Shared by all runs (see :func:`make_reference`, :func:`make_disturbance`).
    seeds
        Seeds of the noise disturbance: one per run, or one int shared by all (common
        random numbers: one noise realisation, used by every run).
    disturbance_tables
        Precomputed disturbance torques, shape (n + 1, 3) shared or (N, n + 1, 3); overrides
        ``disturbance``.
    q0, qd0
        Initial joint angles [rad] and rates [rad/s]: (3,) shared by all runs, or (N, 3).
    disturbance_at
        ``"torque"``: the disturbance is a joint torque [N m], added after the torque
        limit (eq. 3.75). ``"chi"``: it is an acceleration [rad/s^2] added to each
        controller's synthetic control, so the plant receives M_nom(q_k) d_k with the
        controller's nominal model at the state at each step's start (held over the
        step, as the Coulomb sign); recordings then hold that torque as ``disturbance``.
    band
        The settling band of ``last_outside_band``, a fraction of |r(T) - q0| (2 % by default).
    """
    band = float(band)
    if not (0.0 < band < 1.0):
        raise ValueError(f"band must be a fraction in (0, 1), got {band!r}")
    if disturbance_at not in ("torque", "chi"):
        raise ValueError(f"unknown disturbance_at {disturbance_at!r}; expected 'torque' or 'chi'")
    dt = check_dt(dt)
    n = _n_steps(seconds, dt)
    if not isinstance(controllers, (list, tuple)):
        controllers = [controllers]
    N = len(controllers)
    if N == 0:
        raise ValueError("controllers must not be empty")
    if isinstance(plant, (str, ArmModel)):
        plants = [make_model(plant)] * N  # one model object (and parameter vector) for all runs
    else:
        plants = [make_model(p) for p in _as_list(plant, N, "plant")]
    ref = make_reference(reference)
    q0a = _vec3_or_rows("q0", q0, N)
    qd0a = _vec3_or_rows("qd0", qd0, N)

    plant_ids = np.array([p.kernel_id for p in plants], dtype=np.int64)
    PP = np.stack([p._P for p in plants])
    nom_ids = np.empty(N, dtype=np.int64)
    NP = np.empty_like(PP)
    # runs that share a law, its shared data and its period run in one call of the driver
    groups: dict[tuple, list[int]] = {}
    bindings = []
    for i, c in enumerate(controllers):
        if not hasattr(c, "kernel_law"):
            raise TypeError(f"controller {c!r} has no compiled law (kernel_law()); use simulate()")
        law, params, shared = c.kernel_law()
        nominal = c.model if c.model is not None else plants[i]
        nom_ids[i] = nominal.kernel_id
        NP[i] = nominal._P
        n_sub = _periods(c, dt) if law.sampled else 1
        bindings.append((law, np.asarray(params, dtype=np.float64), shared))
        key = (id(law), n_sub, tuple(id(a) for a in shared), bindings[-1][1].shape)
        groups.setdefault(key, []).append(i)

    times = np.arange(n + 1) * dt
    tables, dist_idx = _disturbance_tables(disturbance_tables, disturbance, seeds, times, N)

    ref_table = ref.table(dt, n)[None]
    ref_idx = np.zeros(N, dtype=np.int64)
    rec = np.empty((N, 7, n + 1 if record else 0, 3))
    met = np.empty((N, L.MET_SIZE))
    info: list[dict[str, Any]] = [{} for _ in range(N)]
    q0a, qd0a = np.broadcast_to(q0a, (N, 3)), np.broadcast_to(qd0a, (N, 3))
    for (_, n_sub, _, _), rows in groups.items():
        law, _, shared = bindings[rows[0]]
        whole = len(rows) == N
        sel = slice(None) if whole else np.asarray(rows)
        params = np.stack([bindings[i][1] for i in rows])
        rec_g = rec if whole else np.empty((len(rows),) + rec.shape[1:])
        with _kernel_errors():
            met_g, mem = L.run_closed_loop(
                law, plant_ids[sel], PP[sel], nom_ids[sel], NP[sel], params, shared, ref_table, ref_idx[sel],
                tables, dist_idx[sel], q0a[sel], qd0a[sel], dt, n, n_sub=n_sub, dist_chi=disturbance_at == "chi",
                band=band, record=record, rec=rec_g,
            )  # fmt: skip
        met[sel] = met_g
        if not whole:
            rec[sel] = rec_g
        if law.info is not None:
            for j, i in enumerate(rows):
                info[i] = law.info(mem[j])

    recordings = None
    if record:
        # each recording's arrays are its own slices of ``rec`` (no copy; no two results share memory)
        recordings = [
            SimulationResult(
                times.copy(),
                rec[i, 0],  # the arrays of _RECORDED, in its order
                rec[i, 1],
                rec[i, 2],
                rec[i, 3],
                rec[i, 4],
                rec[i, 5],
                rec[i, 6],
                torque_limit=plants[i].params.torque_limit,
                diverged=bool(met[i, L.MET_DIVERGED]),
                info=dict(info[i]),
            )
            for i in range(N)
        ]
    return BatchResult(
        t=times,
        iae=met[:, L.MET_IAE].copy(),
        ise=met[:, L.MET_ISE].copy(),
        itae=met[:, L.MET_ITAE].copy(),
        tau_min=met[:, L.MET_TMIN : L.MET_TMIN + 3].copy(),
        tau_max=met[:, L.MET_TMAX : L.MET_TMAX + 3].copy(),
        saturated_fraction=met[:, L.MET_SAT] / (n + 1),
        peak_excursion=met[:, L.MET_PEAKDEV : L.MET_PEAKDEV + 3].copy(),
        last_outside_band=met[:, L.MET_LASTOUT : L.MET_LASTOUT + 3].copy(),
        final_error=met[:, L.MET_EFINAL : L.MET_EFINAL + 3].copy(),
        diverged=met[:, L.MET_DIVERGED] != 0,
        recordings=recordings,
        info=info,
        recorded=rec if record else None,
    )


def _periods(controller: Any, dt: float) -> int:
    """Return a sampled controller's ``control_period`` as a whole number of steps of ``dt``."""
    period = check_dt(getattr(controller, "control_period", None), "control_period")
    n_sub = int(round(period / dt))
    if n_sub < 1 or abs(n_sub * dt - period) > 1e-9 * period:
        raise ValueError(f"control_period ({period}) must be a whole number of dt ({dt})")
    return n_sub


def simulate(
    controller,
    *,
    plant: str | ArmModel = "thesis",
    reference: str | Reference | None = None,
    disturbance: str | Disturbance | None = None,
    seconds: float = 5.0,
    dt: float = 1e-3,
    q0=(0.0, 0.0, 0.0),
    qd0=(0.0, 0.0, 0.0),
    seed: int | np.random.Generator | None = None,
    compiled: bool = True,
) -> SimulationResult:
    """Run one closed-loop simulation and record it (see :func:`simulate_batch`).

    ``compiled=False`` runs a sampled controller through its Python ``__call__`` even when it has a
    compiled law (``kernel_law()``), to check one against the other.
    """
    if hasattr(controller, "kernel_law") and (compiled or not isinstance(controller, SampledController)):
        recordings = simulate_batch(
            [controller],
            plant=plant,
            reference=reference,
            disturbance=disturbance,
            seconds=seconds,
            dt=dt,
            q0=q0,
            qd0=qd0,
            seeds=seed,
            record=True,
        ).recordings
        assert recordings is not None  # record=True
        return recordings[0]
    if isinstance(controller, SampledController):
        return _simulate_sampled(controller, plant, reference, disturbance, seconds, dt, q0, qd0, seed)
    raise TypeError(f"controller {controller!r} is neither a kernel controller nor a SampledController")


def _simulate_sampled(controller, plant, reference, disturbance, seconds, dt, q0, qd0, seed) -> SimulationResult:
    dt = check_dt(dt)
    n = _n_steps(seconds, dt)
    n_sub = _periods(controller, dt)
    model = make_model(plant)
    P = model._P
    ref = make_reference(reference)
    dist = make_disturbance(disturbance)
    times = np.arange(n + 1) * dt
    if dist.is_random and seed is None:
        raise ValueError(f"disturbance {dist.name!r} is random: pass seed")
    dtab = np.ascontiguousarray(dist.table(times, _rng(seed)))
    rtab = ref.table(dt, n)
    x = np.concatenate([_vec3("q0", q0), _vec3("qd0", qd0)])
    out = {name: np.full((n + 1, 3), np.nan) for name in _RECORDED}
    controller.reset()
    nan3 = np.full(3, np.nan)
    diverged = False
    lim = model.params.torque_limit
    # One controller call per period, then the period's n_sub plant steps in one kernel call
    # (L.run_held_steps: L.step_held step by step, recording q and qd after each step).
    out["q"][0], out["qd"][0] = x[:3], x[3:]  # later rows: the kernel, after each step
    for k0 in range(0, n + 1, n_sub):
        r, rd = rtab[2 * k0, :3], rtab[2 * k0, 3:]
        tau_cmd = np.asarray(controller(k0 * dt, x[:3].copy(), x[3:].copy(), r.copy(), rd.copy()), dtype=np.float64)
        if tau_cmd.shape != (3,) or not np.all(np.isfinite(tau_cmd)):
            raise ValueError(f"controller returned an invalid torque {tau_cmd!r} at t = {k0 * dt}")
        tau = np.clip(tau_cmd, -lim, lim)
        chi = np.asarray(getattr(controller, "chi", nan3), dtype=np.float64)
        chi = chi if chi.shape == (3,) else nan3
        end = min(k0 + n_sub, n + 1)  # rows k0 .. end - 1 are this period's samples
        out["chi"][k0:end], out["tau_command"][k0:end], out["tau"][k0:end] = chi, tau_cmd, tau
        with _kernel_errors():
            done, bad = L.run_held_steps(
                int(model.kernel_id), P, x, as_kernel_array(tau_cmd), dtab, k0, min(n_sub, n - k0),
                float(dt), out["q"], out["qd"],
            )  # fmt: skip
        if bad:  # the state after step k0 + done ran away: that sample and everything after are NaN
            diverged = True
            last = k0 + done
            break
    else:
        last = n
    out["reference"][: last + 1] = rtab[0 : 2 * last + 1 : 2, :3]
    out["disturbance"][: last + 1] = dtab[: last + 1]
    if diverged:
        for name in _RECORDED:
            out[name][last + 1 :] = np.nan
    result = SimulationResult(
        times, out["q"], out["qd"], out["reference"], out["disturbance"], out["chi"], out["tau_command"], out["tau"],
        torque_limit=float(lim), diverged=diverged,
    )  # fmt: skip
    run_info = getattr(controller, "run_info", None)
    if callable(run_info):  # e.g. ConstrainedMPC's qp_failures, so that the metrics carry them
        result.info.update(run_info())
    return result
