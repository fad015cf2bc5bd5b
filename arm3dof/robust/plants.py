"""The uncertain plant: a seeded distribution of thesis-model arms, and the specification they must meet.

Method
------
1. **Distribution.** Plant i is the thesis model (:class:`~arm3dof.model.ThesisModel`)
   with its parameters scaled by independent uniform factors:

   =========================================  =====================================
   link masses m1, m2, m3 (each its own draw)  x U(1 - s_m, 1 + s_m), s_m = ``mass_spread`` (0.3)
   payload pulse amplitude (8 N m, 5-5.5 s)    x U(1 - s_m, 1 + s_m)
   viscous friction Fv (2.66 N m s/rad)        x U(1 - s_f, 1 + s_f), s_f = ``friction_spread`` (0.5)
   Coulomb friction Fs (0.04 N m)              x U(1 - s_f, 1 + s_f), its own draw
   =========================================  =====================================

   and its own realisation of the vibration noise (band-limited white noise, power 2e-6,
   held per 1 ms). The disturbance is always on: pulse x payload factor + noise.
2. **Draw order.** One ``numpy.random.default_rng(seed)`` draws, in this order, the mass
   factors (n, 3), the payload factors (n,), the friction factors (n, 2) (viscous,
   Coulomb) (:meth:`arm3dof.model.plant_distribution.PlantDistribution.draw`, which the
   domain-randomized environment uses too), then plant by plant its noise samples. The
   same seed gives the same plants, bit for bit, so the committed reports can be checked.
3. **Specification v1** (:data:`SPEC_V1`), on the 10 s step (0, 0, 0) -> (pi/2, -pi/6, -pi/4)
   with the disturbance: |e(10 s)| <= 0.05 rad on every joint, overshoot <= 100 % on every
   joint, no commanded torque beyond the 40 N m limit at any sample, no divergence. It stays
   as it is so that numbers stay comparable; later specifications get other names.

The controllers' nominal model (what their feedback linearization cancels) is not drawn:
it stays the thesis's default unless a design says otherwise.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from arm3dof.limits import MAX_PLANTS
from arm3dof.model import ArmParams, ThesisModel
from arm3dof.model.disturbance import BandLimitedWhiteNoise, PayloadPulse
from arm3dof.model.plant_distribution import (
    DEFAULT_FRICTION_SPREAD,
    DEFAULT_MASS_SPREAD,
    DRAW_COLUMNS,
    PlantDistribution,
    check_spread,
)

__all__ = [
    "DEFAULT_FRICTION_SPREAD",
    "DEFAULT_MASS_SPREAD",
    "DRAW_COLUMNS",
    "SECONDS",
    "SPEC",
    "SPEC_TEXT",
    "SPEC_V1",
    "PlantDistribution",
    "PlantSample",
    "check_spread",
    "draw_plants",
    "meets_spec_v1",
    "overshoot_percent",
    "plant_from_row",
]

SECONDS = 10.0  #: [s] horizon of every run (spec v1 reads e at 10 s)
DT = 1e-3  #: [s] RK4 step and disturbance sample
#: Specification v1: what a plant's 10 s disturbed step response must meet
SPEC_V1: dict[str, Any] = {"name": "v1", "final_error_max": 0.05, "overshoot_max": 100.0, "torque_limit": 40.0}
SPEC = {"final_error_max": SPEC_V1["final_error_max"], "overshoot_max": SPEC_V1["overshoot_max"]}
SPEC_TEXT = (
    "|e(10 s)| <= 0.05 rad on every joint (the RL baseline's acceptance bound), overshoot <= 100 % on every joint "
    "(the nominal disturbance case reaches 68 % from the pulse), no commanded torque beyond 40 N m, no divergence"
)


def _check_count(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"the number of plants must be a positive integer, got {n!r}")
    if n > MAX_PLANTS:
        raise ValueError(f"the number of plants must be at most {MAX_PLANTS} (their noise tables), got {n!r}")
    return int(n)


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


class PlantSample(NamedTuple):
    """``n`` drawn plants: unpacks as ``plants, tables, draws`` (what the report has always used)."""

    plants: list[ThesisModel]  #: the plant models
    tables: np.ndarray  #: (n, 10001, 3) disturbance torque [N m] at t_k = k dt, held per step
    draws: np.ndarray  #: (n, 6) the factors, columns :data:`DRAW_COLUMNS`

    @property
    def params(self) -> np.ndarray:
        """(n, 11) the plants' parameters in :data:`arm3dof.model.params.PARAM_FIELDS` order."""
        return np.stack([p.params.to_array() for p in self.plants])


def draw_plants(
    n: int,
    seed: int,
    mass_spread: float = DEFAULT_MASS_SPREAD,
    friction_spread: float = DEFAULT_FRICTION_SPREAD,
) -> PlantSample:
    """Draw ``n`` plants and their disturbance tables from ``seed`` (see the module documentation).

    Parameters
    ----------
    n
        Number of plants, >= 1.
    seed
        Seed of the one generator that draws everything.
    mass_spread, friction_spread
        s_m and s_f in [0, 1).

    Returns
    -------
    PlantSample
        ``(plants, tables, draws)``.
    """
    n = _check_count(n)
    seed = _check_seed(seed)
    rng = np.random.default_rng(seed)
    base = ArmParams()
    draws = PlantDistribution(mass_spread, friction_spread).draw(rng, n)
    plants = [ThesisModel(PlantDistribution.apply(base, row)) for row in draws]
    t = np.arange(round(SECONDS / DT) + 1) * DT
    noise = BandLimitedWhiteNoise()
    n_samples = int(np.floor(t[-1] / noise.sample_time + 1e-9)) + 1
    pulse = PayloadPulse()(t)  # (n_t, 3) of 8 N m
    tables = np.empty((n, t.size, 3))
    for i in range(n):
        tables[i] = draws[i, 3] * pulse + noise.at(t, noise.samples(n_samples, rng))
    return PlantSample(plants, tables, draws)


def plant_from_row(row: np.ndarray) -> ThesisModel:
    """Build the thesis-model plant of one row of :attr:`PlantSample.params`."""
    return ThesisModel(ArmParams.from_array(np.asarray(row, dtype=np.float64)))


def overshoot_percent(peak_excursion: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Per-joint overshoot [%] from the largest excursion along the step, (N, 3)."""
    step = np.abs(np.asarray(step, dtype=np.float64))
    return np.maximum(0.0, (peak_excursion - step) / step * 100.0)


def meets_spec_v1(
    final_error: np.ndarray, overshoot: np.ndarray, saturated: np.ndarray, diverged: np.ndarray
) -> np.ndarray:
    """Boolean (N,): spec v1 met, from |e(T)| (N, 3), overshoot % (N, 3), saturation share and divergence (N,)."""
    return (
        np.all(np.abs(final_error) <= SPEC_V1["final_error_max"], axis=1)
        & np.all(overshoot <= SPEC_V1["overshoot_max"], axis=1)
        & (np.asarray(saturated) == 0)
        & ~np.asarray(diverged, dtype=bool)
    )
