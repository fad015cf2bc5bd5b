"""The cost of PID gains for the GA, nominal or over sampled plants: one batch per generation.

Fitness and cost
----------------
pygad *maximises*; the GA is given ``fitness = -cost`` (negative IAE by default), and
everything reported (``fitness``, ``history``) is the **cost**, the number MATLAB's ``ga``
minimised. The cost of a candidate is

* its objective (IAE, ISE or ITAE of the run, trapezoid rule as the kernel's metrics), or
* ``DIVERGED_FACTOR * C0`` when the simulation diverged or returned a non-finite value
  (explicit and finite, never NaN), where ``C0`` is the objective of an arm that does not
  move at all (q = q0 over the horizon; 14.4 for the thesis's IAE over 5 s), or
* with constraints (torque limit, overshoot and settling-time bounds, evaluated in the
  kernel): ``J + penalty_weight * C0 * v`` ("penalize") or ``REJECTED_FACTOR * C0 + C0 * v``
  ("reject"), with ``v`` the normalised violation (see :meth:`PIDObjective.violation`).
  A rejected candidate always ranks below every feasible one; its violation still orders
  the rejected among themselves, so the search is led back toward feasibility.

:class:`PIDObjective` maps a population's genes (N, 9) to their costs (N,) with one call of
:func:`arm3dof.simulate_batch`; a random disturbance uses one noise realisation for every
run (common random numbers, see :mod:`arm3dof.tuning.pid._ga`).

Robust cost
-----------
:class:`RobustPIDObjective` scores a design by its outcome over N sampled plants, with
common random numbers:

1. **Plants, once.** ``config.plants`` plants are drawn from ``config.plant_seed``
   (:func:`arm3dof.robust.plants.draw_plants`: masses, payload and friction factors and one
   noise realisation each). Every candidate of every generation runs on these same plants
   and the same noise (common random numbers), so the cost is a deterministic function of
   the genes: pygad's reuse of an elite's stored fitness is exact, and two candidates differ
   only by their design, never by the luck of their draw.
2. **Runs.** A generation's C candidates x N plants runs go to the executor
   (:mod:`arm3dof.distributed`, local or Ray) as chunks of consecutive runs, each a pure
   function of its controller vectors, nominal-model parameters and plant indices, through
   :func:`arm3dof.simulate_batch` (disturbed 10 s step, spec v1's experiment).
3. **Per plant**, the cost is ``c_p = min(IAE_p, C0) + C0 * fail_p``: ``C0`` = 28.8 rad s is
   the IAE of an arm that does not move for 10 s, and ``fail_p`` is 1 when the plant misses
   spec v1 (a diverged or non-finite run counts as IAE ``C0`` and a failure).
4. **Over the plants** (``config.robust_objective``):

   * ``mean`` (default): the mean of ``c_p``, i.e. the mean of min(IAE, C0) plus C0/N per
     failing plant.
     One failing plant costs as much as about 48 plants' worth of IAE at the nominal 0.6,
     so a candidate that fails fewer plants almost always ranks first, while among equals the
     mean IAE still orders them smoothly: the GA gets a gradient from both terms. This is the
     objective of the Monte Carlo GA literature (mean error plus a spec penalty).
   * ``cvar``: the mean of the worst 10 % of ``c_p`` (conditional value at risk), which
     trades typical performance for the tail; the nominal IAE it reaches is worse.
   * ``pass``: ``n_fail + mean(min(IAE_p, C0)) / C0``, the number of failing plants first
     and the mean IAE (scaled into [0, 1)) to break ties: a pure lexicographic order, whose
     landscape is flat between failure counts.

The design variables (genes after the nine gains) are the fraction ``f`` of the nominal
viscous friction that the linearization cancels (its nominal model is the thesis's with
Fv scaled by ``f``; Coulomb friction stays nominal: 0.04 N m, it switches sign and adds no
damping to cancel) and the integrator clamp (:class:`~arm3dof.control.PIDController`'s
``integrator_limit``, evaluated in the kernel).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from arm3dof.control import PIDController
from arm3dof.distributed import LocalExecutor
from arm3dof.model import ThesisModel
from arm3dof.model.disturbance import make_disturbance
from arm3dof.model.dynamics import make_model
from arm3dof.model.reference import THESIS_TARGET, make_reference
from arm3dof.robust.evaluate import DEFAULT_CHUNK, gather, kernel_chunks, outcomes, run_kernel_chunk, shared_plants
from arm3dof.robust.plants import SECONDS, draw_plants
from arm3dof.simulation import BatchResult, simulate_batch
from arm3dof.tuning.pid._config import DIVERGED_FACTOR, REJECTED_FACTOR, TunePIDConfig

__all__ = [
    "CVAR_SHARE",
    "Q0",
    "PIDObjective",
    "RobustPIDObjective",
    "candidate_controller",
    "genes_to_design",
    "genes_to_gains",
    "nominal_with_friction",
]


#: [rad] initial joint angles of every run (the thesis's rest pose)
Q0 = np.zeros(3)


def genes_to_gains(genes) -> dict[str, tuple[float, float, float]]:
    """``{"kp", "ki", "kd"}`` of one gene vector (Kp1..3, Ki1..3, Kd1..3, then any design genes)."""
    g = [float(v) for v in np.asarray(genes, dtype=np.float64).reshape(-1)[:9]]
    return {"kp": (g[0], g[1], g[2]), "ki": (g[3], g[4], g[5]), "kd": (g[6], g[7], g[8])}


def genes_to_design(config: TunePIDConfig, genes) -> dict[str, float]:
    """The design variables of one gene vector: ``friction_fraction`` (1 without its gene) and
    ``integrator_limit`` [rad s] (inf without its gene)."""
    g = np.asarray(genes, dtype=np.float64).reshape(-1)
    design = {"friction_fraction": 1.0, "integrator_limit": math.inf}
    for k, name in enumerate(config.design_genes):
        design[name] = float(g[9 + k])
    return design


def nominal_with_friction(model, fraction: float):
    """``model`` with its viscous friction scaled by ``fraction`` (what the linearization cancels);
    Coulomb friction, 0.04 N m and sign-switching, is left as it is."""
    return type(model)(model.params.replace(viscous=model.params.viscous * fraction))


def candidate_controller(config: TunePIDConfig, genes, nominal=None) -> PIDController:
    """The PID controller of one gene vector; ``nominal`` is the linearizing model before the friction
    fraction (None: the plant's own, unless a friction gene needs the configuration's model)."""
    design = genes_to_design(config, genes)
    if "friction_fraction" in config.design_genes:
        nominal = nominal_with_friction(nominal if nominal is not None else make_model(config.model),
                                        design["friction_fraction"])  # fmt: skip
    return PIDController(**genes_to_gains(genes), model=nominal, integrator_limit=design["integrator_limit"])


class PIDObjective:
    """The batch cost function of a configuration: genes (N, 9) -> cost (N,).

    Counts the simulations it runs in :attr:`simulations`.
    """

    def __init__(self, config: TunePIDConfig) -> None:
        self.config = config
        self.model = make_model(config.model)
        self.reference = make_reference(config.reference)
        self.disturbance = make_disturbance(config.disturbance)
        self.seeds = config.noise_seed if self.disturbance.is_random else None
        assert config.horizon is not None  # set in TunePIDConfig.__post_init__
        n = int(round(config.horizon / config.dt))
        table = self.reference.table(config.dt, n)
        r = table[::2, :3]  # r at the samples t_k = k dt
        self.t = np.arange(n + 1) * config.dt
        self.step = r[-1] - Q0
        self.baseline = self._integral(r - Q0)
        if not (math.isfinite(self.baseline) and self.baseline > 0):
            self.baseline = 1.0
        self.simulations = 0

    def _integral(self, e: np.ndarray) -> float:
        obj = self.config.objective
        if obj == "iae":
            y = np.abs(e).sum(axis=1)
        elif obj == "ise":
            y = (e * e).sum(axis=1)
        else:
            y = self.t * np.abs(e).sum(axis=1)
        return float(np.sum(0.5 * self.config.dt * (y[1:] + y[:-1])))

    def simulate(self, genes: np.ndarray) -> BatchResult:
        """One batch simulation of the candidates ``genes`` (N, 9)."""
        genes = np.asarray(genes, dtype=np.float64).reshape(-1, self.config.n_genes)
        controllers = [candidate_controller(self.config, g) for g in genes]
        self.simulations += len(controllers)
        assert self.config.horizon is not None  # set in TunePIDConfig.__post_init__
        return simulate_batch(
            controllers,
            plant=self.model,
            reference=self.reference,
            disturbance=self.disturbance,
            seconds=self.config.horizon,
            dt=self.config.dt,
            q0=Q0,
            seeds=self.seeds,
        )

    def violation(self, res: BatchResult) -> np.ndarray:
        """Normalised constraint violation per run (0 when feasible).

        torque: (max_j |tau_j| - limit) / limit, plus the share of samples at which the
        commanded torque exceeded the plant's saturation; overshoot: sum over joints of the
        excess over the bound in percentage points / 100, from the kernel's peak excursion;
        settling: sum over joints of (t_s - bound) / bound, with t_s one step after the last
        sample outside the 2 % band (the kernel's estimate of ``stepinfo``'s settling time).
        """
        cfg = self.config
        v = np.zeros(res.iae.shape[0])
        if cfg.torque_limit is not None:
            peak = res.tau_peak_abs.max(axis=1)
            v += np.maximum(0.0, peak - cfg.torque_limit) / cfg.torque_limit + res.saturated_fraction
        moving = np.abs(self.step) > 0
        if cfg.max_overshoot is not None and moving.any():
            size = np.abs(self.step[moving])
            overshoot = 100.0 * np.maximum(0.0, res.peak_excursion[:, moving] - size) / size
            v += np.maximum(0.0, overshoot - cfg.max_overshoot).sum(axis=1) / 100.0
        if cfg.max_settling is not None and moving.any():
            settle = res.last_outside_band[:, moving] + cfg.dt
            v += np.maximum(0.0, settle - cfg.max_settling).sum(axis=1) / cfg.max_settling
        return v

    def objective_values(self, res: BatchResult) -> np.ndarray:
        return np.asarray(getattr(res, self.config.objective), dtype=np.float64)

    def costs(self, res: BatchResult) -> np.ndarray:
        """Cost of each run of ``res`` (finite; see the module documentation)."""
        cfg = self.config
        c0 = self.baseline
        j = self.objective_values(res)
        cost = j.copy()
        if cfg.has_constraints:
            v = self.violation(res)
            bad = v > 0
            if cfg.constraint == "reject":
                cost[bad] = REJECTED_FACTOR * c0 + c0 * v[bad]
            else:
                cost = cost + cfg.penalty_weight * c0 * v
        broken = res.diverged | ~np.isfinite(cost)
        cost[broken] = DIVERGED_FACTOR * c0
        return cost

    def __call__(self, genes: np.ndarray) -> np.ndarray:
        return self.costs(self.simulate(genes))


#: share of the worst plants averaged by the ``cvar`` objective
CVAR_SHARE = 0.10


class RobustPIDObjective:
    """genes (C, n_genes) -> cost (C,) over the configuration's plants (see the module documentation).

    Parameters
    ----------
    config
        A configuration with ``plants`` set.
    executor
        Where the chunks run (:mod:`arm3dof.distributed`; default local). Left open.
    chunk_size
        Runs per chunk; the costs do not depend on it.
    """

    def __init__(self, config: TunePIDConfig, executor: Any = None, chunk_size: int = DEFAULT_CHUNK) -> None:
        if config.plants is None:  # not config.robust
            raise ValueError("RobustPIDObjective needs a configuration with plants set")
        self.config = config
        self.model = ThesisModel()  # the nominal model before the friction fraction
        sample = draw_plants(config.plants, config.plant_seed, config.mass_spread, config.friction_spread)
        self.draws = sample.draws
        self.executor = LocalExecutor() if executor is None else executor
        self.shared = self.executor.put(shared_plants(sample))
        self.chunk_size = int(chunk_size)
        self.baseline = float(np.abs(np.asarray(THESIS_TARGET)).sum() * SECONDS)  # C0, trapezoid of a constant
        self.simulations = 0

    def plant_outcomes(self, genes: np.ndarray) -> dict[str, np.ndarray]:
        """Per-run outcomes (:func:`arm3dof.robust.evaluate.outcomes`), each reshaped to (C, N)."""
        genes = np.asarray(genes, dtype=np.float64).reshape(-1, self.config.n_genes)
        return self.outcomes_of([candidate_controller(self.config, g, nominal=self.model) for g in genes])

    def outcomes_of(self, ctrls: list) -> dict[str, np.ndarray]:
        """:meth:`plant_outcomes` of controllers of one compiled law given as such (the Table 5.1 gains; a batch
        of constrained-MPC designs of one horizon and control period)."""
        law, _, shared = ctrls[0].kernel_law()
        param_rows = np.stack([c.kernel_law()[1] for c in ctrls])
        nominal_rows = np.stack([c.model.params.to_array() for c in ctrls])
        n = self.config.plants
        assert n is not None  # checked in __init__
        period = getattr(ctrls[0], "control_period", None) if law.sampled else None  # one period for the batch
        chunks = kernel_chunks(law, param_rows, nominal_rows, n, self.chunk_size, shared=tuple(shared), period=period)
        raw = gather(self.executor.map(run_kernel_chunk, self.shared, chunks))
        self.simulations += len(ctrls) * n
        return {k: v.reshape(len(ctrls), n, *v.shape[1:]) for k, v in outcomes(raw).items()}

    def plant_costs(self, o: dict[str, np.ndarray]) -> np.ndarray:
        """``c_p`` (C, N) of :meth:`plant_outcomes`."""
        c0 = self.baseline
        iae = np.where(np.isfinite(o["iae"]) & ~o["diverged"], np.minimum(o["iae"], c0), c0)
        return iae + c0 * ~o["meets_spec"]

    def costs_from(self, o: dict[str, np.ndarray]) -> np.ndarray:
        c = self.plant_costs(o)
        kind = self.config.robust_objective
        if kind == "mean":
            return c.mean(axis=1)
        if kind == "cvar":
            k = max(1, math.ceil(CVAR_SHARE * c.shape[1]))
            return np.sort(c, axis=1)[:, -k:].mean(axis=1)
        iae = np.where(np.isfinite(o["iae"]) & ~o["diverged"], np.minimum(o["iae"], self.baseline), self.baseline)
        return (~o["meets_spec"]).sum(axis=1) + iae.mean(axis=1) / (self.baseline * (1.0 + 1e-12))

    def __call__(self, genes: np.ndarray) -> np.ndarray:
        return self.costs_from(self.plant_outcomes(genes))

    def summary(self, genes: np.ndarray) -> dict[str, Any]:
        """The tuning plants' outcome of one design (for ``result.json``'s ``robust``)."""
        return self._summary({k: v[0] for k, v in self.plant_outcomes(np.asarray(genes)[None]).items()})

    def controller_summary(self, controller: Any) -> dict[str, Any]:
        """:meth:`summary` of one kernel controller, plus ``cost``: its objective on these plants.

        The report's baseline: the Table 5.1 gains scored on the same plants with the same
        objective as the tuned design, so that the two costs compare.
        """
        o = self.outcomes_of([controller])
        return {**self._summary({k: v[0] for k, v in o.items()}), "cost": float(self.costs_from(o)[0])}

    def _summary(self, o: dict[str, np.ndarray]) -> dict[str, Any]:
        c = self.plant_costs({k: v[None] for k, v in o.items()})[0]
        k = max(1, math.ceil(CVAR_SHARE * c.size))
        cfg = self.config
        return {
            "plants": cfg.plants,
            "plant_seed": cfg.plant_seed,
            "mass_spread": cfg.mass_spread,
            "friction_spread": cfg.friction_spread,
            "objective": cfg.robust_objective,
            "penalty_per_failing_plant": self.baseline,
            "tuning_pass_rate": float(np.mean(o["meets_spec"])),
            "tuning_mean_iae": float(np.mean(o["iae"][np.isfinite(o["iae"])])),
            "tuning_mean_cost": float(c.mean()),
            "tuning_cvar_cost": float(np.sort(c)[-k:].mean()),
        }

    def simulate(self, genes: np.ndarray) -> BatchResult:
        """The nominal experiment of the candidates (thesis plant, step, no disturbance, 10 s), for the report."""
        genes = np.asarray(genes, dtype=np.float64).reshape(-1, self.config.n_genes)
        ctrls = [candidate_controller(self.config, g, nominal=self.model) for g in genes]
        self.simulations += len(ctrls)
        assert self.config.horizon is not None  # set in TunePIDConfig.__post_init__
        return simulate_batch(ctrls, plant=self.model, seconds=self.config.horizon, dt=self.config.dt)

    def violation(self, res: BatchResult) -> np.ndarray:
        """No constraints beyond spec v1 (which is part of the cost): zeros."""
        return np.zeros(res.iae.shape[0])
