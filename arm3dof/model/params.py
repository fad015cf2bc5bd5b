"""Physical parameters of the arm (thesis Table 3.2 and Appendix B)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from arm3dof.model._kernels import kernel_params

#: Order of the fields in the flat parameter vector the compiled kernels take.
PARAM_FIELDS: tuple[str, ...] = (
    "d1",
    "a2",
    "a3",
    "m1",
    "m2",
    "m3",
    "r1",
    "g",
    "viscous",
    "coulomb",
    "torque_limit",
)

_POSITIVE = ("d1", "a2", "a3", "m1", "m2", "m3", "r1", "torque_limit")
_NON_NEGATIVE = ("g", "viscous", "coulomb")
#: Physical ranges (SI units): beyond them the kernels' products and divisions (1/a3,
#: m a^2, the inverse of M) overflow or divide by zero.
RANGES: dict[str, tuple[float, float]] = {
    **{name: (1e-4, 1e3) for name in ("d1", "a2", "a3", "r1")},  # [m]
    **{name: (1e-6, 1e6) for name in ("m1", "m2", "m3")},  # [kg]
    "g": (0.0, 1e3),  # [m/s^2]
    "viscous": (0.0, 1e6),  # [N m s/rad]
    "coulomb": (0.0, 1e6),  # [N m]
    "torque_limit": (1e-6, 1e9),  # [N m]
}


@dataclass(frozen=True)
class ArmParams:
    """Parameters of the 3-DOF articulated arm, SI units.

    Defaults are the thesis's (Table 3.2, Appendix B ``fcn1``/``fcn2``, eq. 4.12).

    Friction on each joint is ``F(qd) = viscous * qd + coulomb * sgn(qd)`` (eq. 3.74).
    Every field must lie within its physical range (:data:`RANGES`), or ValueError names it.
    """

    d1: float = 0.15  #: [m] height of the shoulder above the base (DH d1)
    a2: float = 0.5  #: [m] length of link 2 (upper arm, DH a2)
    a3: float = 0.5  #: [m] length of link 3 (forearm, DH a3)
    m1: float = 0.5  #: [kg] mass of link 1 (base column)
    m2: float = 0.5  #: [kg] mass of link 2
    m3: float = 0.5  #: [kg] mass of link 3
    r1: float = 0.075  #: [m] radius of link 1 (enters as m1 r1^2 in M11)
    g: float = 9.81  #: [m/s^2] gravitational acceleration
    viscous: float = 2.66  #: [N m s/rad] viscous friction coefficient Fv
    coulomb: float = 0.04  #: [N m] Coulomb friction torque Fs
    torque_limit: float = 40.0  #: [N m] actuator saturation |tau_i| (eq. 4.12)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise TypeError(f"ArmParams.{f.name} must be a real number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"ArmParams.{f.name} must be finite, got {value!r}")
            if f.name in _POSITIVE and value <= 0:
                raise ValueError(f"ArmParams.{f.name} must be positive, got {value!r}")
            if f.name in _NON_NEGATIVE and value < 0:
                raise ValueError(f"ArmParams.{f.name} must be non-negative, got {value!r}")
            low, high = RANGES[f.name]
            if not low <= value <= high:
                raise ValueError(f"ArmParams.{f.name} must be within [{low:g}, {high:g}] (SI units), got {value!r}")
            object.__setattr__(self, f.name, value)

    def to_array(self) -> np.ndarray:
        """Return the parameters as a float64 vector in :data:`PARAM_FIELDS` order."""
        return np.array([getattr(self, name) for name in PARAM_FIELDS], dtype=np.float64)

    def replace(self, **changes: float) -> ArmParams:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def kernel_array(self) -> np.ndarray:
        """Return the vector the compiled kernels take: :meth:`to_array` plus derived coefficients."""
        return kernel_params(self.to_array())

    @classmethod
    def from_array(cls, values: np.ndarray) -> ArmParams:
        """Build parameters from a vector in :data:`PARAM_FIELDS` order (the inverse of :meth:`to_array`)."""
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (len(PARAM_FIELDS),):
            raise ValueError(f"expected {len(PARAM_FIELDS)} parameters, got shape {values.shape}")
        return cls(**{name: float(v) for name, v in zip(PARAM_FIELDS, values)})
