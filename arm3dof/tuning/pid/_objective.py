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
:class:`RobustPIDObjective` scores a design by its outcome over N sampled plants with common
random numbers: :class:`arm3dof.tuning._robust.RobustObjective` (the plants, the per-plant
cost and the ``mean``, ``cvar`` and ``pass`` objectives), whose candidates here are PID
controllers.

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
from arm3dof.model.disturbance import make_disturbance
from arm3dof.model.dynamics import make_model
from arm3dof.model.reference import make_reference
from arm3dof.robust.evaluate import DEFAULT_CHUNK
from arm3dof.simulation import BatchResult, simulate_batch
from arm3dof.tuning._robust import CVAR_SHARE, RobustObjective, nominal_with_friction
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
    """Return the design variables of one gene vector.

    ``friction_fraction`` (1 without its gene) and ``integrator_limit`` [rad s] (inf without
    its gene).
    """
    g = np.asarray(genes, dtype=np.float64).reshape(-1)
    design = {"friction_fraction": 1.0, "integrator_limit": math.inf}
    for k, name in enumerate(config.design_genes):
        design[name] = float(g[9 + k])
    return design


def candidate_controller(config: TunePIDConfig, genes, nominal=None) -> PIDController:
    """Build the PID controller of one gene vector.

    ``nominal`` is the linearizing model before the friction fraction (None: the plant's own,
    unless a friction gene needs the configuration's model).
    """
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


class RobustPIDObjective(RobustObjective):
    """Map genes (C, n_genes) to the cost (C,) of PID designs over the configuration's plants.

    The cost is :class:`~arm3dof.tuning._robust.RobustObjective`'s.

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
        super().__init__(config, executor=executor, chunk_size=chunk_size)

    def controllers(self, genes: np.ndarray) -> list:
        """Return the PID controllers of the candidates ``genes`` (C, n_genes)."""
        genes = np.asarray(genes, dtype=np.float64).reshape(-1, self.config.n_genes)
        return [candidate_controller(self.config, g, nominal=self.model) for g in genes]

    def simulate(self, genes: np.ndarray) -> BatchResult:
        """Run the nominal experiment of the candidates (thesis plant, step, no disturbance, 10 s), for the report."""
        ctrls = self.controllers(genes)
        self.simulations += len(ctrls)
        assert self.config.horizon is not None  # set in TunePIDConfig.__post_init__
        return simulate_batch(ctrls, plant=self.model, seconds=self.config.horizon, dt=self.config.dt)

    def violation(self, res: BatchResult) -> np.ndarray:
        """No constraints beyond spec v1 (which is part of the cost): zeros."""
        return np.zeros(res.iae.shape[0])
