"""The uncertain arm as a distribution over its parameters: what one plant draw is, from a given generator.

The robustness studies (:mod:`arm3dof.robust.plants`) and the domain-randomized environment
(``gym.make("Arm3DOF-v0", plants=...)``) draw their plants here, so that both mean the same
arms by the same spreads. It lives with the model, below both, because the environment may
not import :mod:`arm3dof.robust`.

Method
------
1. A plant is its nominal parameters with independent uniform factors:

   ==========================================  ==============================
   link masses m1, m2, m3 (each its own draw)  x U(1 - s_m, 1 + s_m)
   payload pulse amplitude                     x U(1 - s_m, 1 + s_m)
   viscous friction Fv                         x U(1 - s_f, 1 + s_f)
   Coulomb friction Fs (its own draw)          x U(1 - s_f, 1 + s_f)
   ==========================================  ==============================

   with s_m = ``mass_spread`` (0.3) and s_f = ``friction_spread`` (0.5). The payload factor
   scales the 8 N m pulse of the thesis's disturbance (section 5.3): a heavier payload is a
   larger step in the load torque.
2. :meth:`PlantDistribution.draw` takes n plants' factors from the caller's generator in
   one fixed order: the mass factors (n, 3), the payload factors (n,), the friction factors
   (n, 2) (viscous, Coulomb). :func:`arm3dof.robust.plants.draw_plants` is these draws
   followed by the plants' noise, so a seed gives the same plant factors in both, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from arm3dof.model.params import ArmParams

__all__ = [
    "DEFAULT_FRICTION_SPREAD",
    "DEFAULT_MASS_SPREAD",
    "DRAW_COLUMNS",
    "PlantDistribution",
    "check_spread",
]

DEFAULT_MASS_SPREAD = 0.3  #: s_m: masses and pulse amplitude x U(0.7, 1.3)
DEFAULT_FRICTION_SPREAD = 0.5  #: s_f: viscous and Coulomb friction x U(0.5, 1.5)
#: columns of a draw (:meth:`PlantDistribution.draw`): the factors of one plant
DRAW_COLUMNS = ("m1", "m2", "m3", "payload", "viscous", "coulomb")


def check_spread(name: str, value: Any) -> float:
    """``value`` as a float in [0, 1) (a factor range U(1 - s, 1 + s) must stay positive)."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number in [0, 1), got {value!r}")
    try:
        s = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in [0, 1), got {value!r}") from None
    if not (math.isfinite(s) and 0.0 <= s < 1.0):
        raise ValueError(f"{name} must be in [0, 1), got {value!r}")
    return s


@dataclass(frozen=True)
class PlantDistribution:
    """Relative spreads of the plant's parameters (see the module documentation).

    Plain data, so that it can be given as a mapping wherever a configuration is text:
    ``gym.make("Arm3DOF-v0", plants={"mass_spread": 0.3, "friction_spread": 0.5})``, or in
    an rl-zoo3 ``env_kwargs``.
    """

    mass_spread: float = DEFAULT_MASS_SPREAD  #: s_m in [0, 1): masses and payload x U(1 - s_m, 1 + s_m)
    friction_spread: float = DEFAULT_FRICTION_SPREAD  #: s_f in [0, 1): friction x U(1 - s_f, 1 + s_f)

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, check_spread(f.name, getattr(self, f.name)))

    @classmethod
    def coerce(cls, value: PlantDistribution | Mapping[str, Any] | None) -> PlantDistribution | None:
        """``None`` (no randomization), a :class:`PlantDistribution` or a mapping of some of its fields."""
        if value is None or isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            names = [f.name for f in fields(cls)]
            unknown = sorted(str(k) for k in value if k not in names)
            if unknown:
                raise ValueError(f"unknown plant distribution key(s) {unknown}; expected some of {names}")
            return cls(**value)
        raise TypeError(
            f"plants must be a PlantDistribution, a mapping of {[f.name for f in fields(cls)]} or None, got {value!r}"
        )

    def to_dict(self) -> dict[str, float]:
        """Return the spreads as a JSON-able mapping (what :meth:`coerce` reads back)."""
        return asdict(self)

    def draw(self, rng: np.random.Generator, n: int = 1) -> np.ndarray:
        """Draw the factors of ``n`` plants from ``rng``, (n, 6) in :data:`DRAW_COLUMNS` order.

        The uniforms are drawn in the documented order (masses, payload, friction), so the
        same generator state gives the same plants whatever the caller.
        """
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a seeded numpy.random.Generator, got {rng!r}")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"the number of plants must be a positive integer, got {n!r}")
        sm, sf = self.mass_spread, self.friction_spread
        mass = rng.uniform(1.0 - sm, 1.0 + sm, size=(n, 3))
        payload = rng.uniform(1.0 - sm, 1.0 + sm, size=n)
        friction = rng.uniform(1.0 - sf, 1.0 + sf, size=(n, 2))
        return np.column_stack([mass, payload, friction])

    @staticmethod
    def apply(params: ArmParams, factors: np.ndarray) -> ArmParams:
        """``params`` with the masses and friction of one draw's ``factors`` (6,) applied.

        The payload factor (column 3) is not a parameter of the arm: it scales the
        disturbance's pulse, which the caller builds.
        """
        f = np.asarray(factors, dtype=np.float64)
        if f.shape != (len(DRAW_COLUMNS),):
            raise ValueError(f"factors must have shape ({len(DRAW_COLUMNS)},), got {f.shape}")
        return params.replace(
            m1=params.m1 * f[0],
            m2=params.m2 * f[1],
            m3=params.m3 * f[2],
            viscous=params.viscous * f[4],
            coulomb=params.coulomb * f[5],
        )
