"""The robust cost every tuner scores its candidates by: their outcome over N sampled plants.

:class:`RobustObjective` maps a batch of candidates to their costs over the same sampled
plants with common random numbers. ``tune-pid --plants`` (PID gains) and ``tune-mpc --plants``
(the analytic MPC law; the constrained MPC) subclass it with their genes -> controllers map
(:meth:`RobustObjective.controllers`), so that every tuner is scored by the same plants,
the same noise, the same penalties and the same objectives:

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

A candidate that commands more than the torque limit at any sample on a plant (spec v1's
torque clause) fails that plant, like one that misses the final-error or overshoot bound:
the limit holds on every tuning plant, and each plant it is broken on costs ``C0``.

The friction fraction every feedback-linearizing design may tune is :func:`nominal_with_friction`:
the nominal model's viscous friction scaled (Coulomb friction stays nominal: 0.04 N m, it
switches sign and adds no damping to cancel).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from arm3dof.distributed import LocalExecutor
from arm3dof.model import ThesisModel
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.robust.evaluate import DEFAULT_CHUNK, gather, kernel_chunks, outcomes, run_kernel_chunk, shared_plants
from arm3dof.robust.plants import SECONDS, draw_plants

__all__ = ["CVAR_SHARE", "RobustObjective", "nominal_with_friction"]


def nominal_with_friction(model, fraction: float):
    """Return ``model`` with its viscous friction scaled by ``fraction`` (what the linearization cancels).

    Coulomb friction, 0.04 N m and sign-switching, is left as it is.
    """
    return type(model)(model.params.replace(viscous=model.params.viscous * fraction))


#: share of the worst plants averaged by the ``cvar`` objective
CVAR_SHARE = 0.10


class RobustObjective:
    """genes (C, n_genes) -> cost (C,) over the configuration's plants (see the module documentation).

    Subclasses give :meth:`controllers`, the candidates' controllers (one compiled law, and for a
    sampled law one control period, per batch).

    Parameters
    ----------
    config
        A tuner's configuration: ``plants``, ``plant_seed``, ``mass_spread``, ``friction_spread``,
        ``robust_objective`` and ``n_genes``.
    executor
        Where the chunks run (:mod:`arm3dof.distributed`; default local). Left open.
    chunk_size
        Runs per chunk; the costs do not depend on it.
    """

    def __init__(self, config: Any, executor: Any = None, chunk_size: int = DEFAULT_CHUNK) -> None:
        self.config = config
        self.model = ThesisModel()  # the nominal model before the friction fraction
        sample = draw_plants(config.plants, config.plant_seed, config.mass_spread, config.friction_spread)
        self.draws = sample.draws
        self.executor = LocalExecutor() if executor is None else executor
        self.shared = self.executor.put(shared_plants(sample))
        self.chunk_size = int(chunk_size)
        self.baseline = float(np.abs(np.asarray(THESIS_TARGET)).sum() * SECONDS)  # C0, trapezoid of a constant
        self.simulations = 0

    def controllers(self, genes: np.ndarray) -> list:
        """Return the controllers of the candidates ``genes`` (C, n_genes), of one compiled law."""
        raise NotImplementedError

    def plant_outcomes(self, genes: np.ndarray) -> dict[str, np.ndarray]:
        """Per-run outcomes (:func:`arm3dof.robust.evaluate.outcomes`), each reshaped to (C, N)."""
        return self.outcomes_of(self.controllers(genes))

    def outcomes_of(self, ctrls: list) -> dict[str, np.ndarray]:
        """Return :meth:`plant_outcomes` of controllers of one compiled law given as such.

        For example the Table 5.1 gains, or a batch of constrained-MPC designs of one horizon
        and control period.
        """
        law, _, shared = ctrls[0].kernel_law()
        param_rows = np.stack([c.kernel_law()[1] for c in ctrls])
        nominal_rows = np.stack([c.model.params.to_array() for c in ctrls])
        n = self.config.plants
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
        """Return the tuning plants' outcome of one design (for ``result.json``'s ``robust``)."""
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
