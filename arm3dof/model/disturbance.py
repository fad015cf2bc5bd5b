"""Joint torque disturbances of the thesis (section 3.6.4, section 5.3).

* :class:`PayloadPulse`: payload variation 8 u(t - 5) - 8 u(t - 5.5) N m on every joint.
* :class:`BandLimitedWhiteNoise`: Simulink's Band-Limited White Noise block, i.e. zero-mean
  Gaussian samples of variance ``power / sample_time`` held for one sample time each.
* :class:`Disturbance`: their sum, tau_d of eq. 3.75.

Every random number comes from a :class:`numpy.random.Generator` that the caller seeds;
MATLAB's stream cannot be replayed, so seed 100 of the thesis gives the same statistics
here, not the same samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["DISTURBANCE_NAMES", "BandLimitedWhiteNoise", "Disturbance", "PayloadPulse", "make_disturbance"]

DISTURBANCE_NAMES = ("none", "payload", "noise", "both")


def _check_finite(name: str, value: float, *, positive: bool = False, non_negative: bool = False) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    if non_negative and value < 0:
        raise ValueError(f"{name} must be non-negative, got {value!r}")
    return value


@dataclass(frozen=True)
class PayloadPulse:
    """A rectangular torque pulse ``amplitude * (u(t - start) - u(t - stop))`` [N m]."""

    amplitude: tuple[float, float, float] = (8.0, 8.0, 8.0)  #: [N m] per joint
    start: float = 5.0  #: [s]
    stop: float = 5.5  #: [s]

    def __post_init__(self) -> None:
        amp = np.broadcast_to(np.asarray(self.amplitude, dtype=np.float64), (3,))
        if not np.all(np.isfinite(amp)):
            raise ValueError(f"amplitude must be finite, got {self.amplitude!r}")
        object.__setattr__(self, "amplitude", tuple(float(a) for a in amp))
        _check_finite("start", self.start)
        _check_finite("stop", self.stop)
        if self.stop < self.start:
            raise ValueError(f"stop ({self.stop}) must not be before start ({self.start})")

    def __call__(self, t) -> np.ndarray:
        """Return the pulse torque [N m] at times ``t``: ``amplitude`` on start <= t < stop, else 0; (..., 3)."""
        t = np.asarray(t, dtype=np.float64)
        on = (t >= self.start) & (t < self.stop)
        return on[..., None] * np.asarray(self.amplitude)


@dataclass(frozen=True)
class BandLimitedWhiteNoise:
    """Simulink's Band-Limited White Noise: N(0, power / sample_time) held per sample."""

    power: float = 2e-6  #: noise power (height of the PSD), [N^2 m^2 s]
    sample_time: float = 1e-3  #: [s] correlation (hold) time

    def __post_init__(self) -> None:
        _check_finite("power", self.power, non_negative=True)
        _check_finite("sample_time", self.sample_time, positive=True)

    @property
    def std(self) -> float:
        """Standard deviation of a sample, sqrt(power / sample_time) [N m]."""
        return math.sqrt(self.power / self.sample_time)

    def samples(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` independent samples per joint, shape (n, 3)."""
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator (seed it explicitly)")
        return rng.normal(0.0, self.std, size=(n, 3))

    def at(self, t, samples: np.ndarray) -> np.ndarray:
        """Zero-order hold of ``samples`` at times ``t``: sample k holds on [k Ts, (k+1) Ts)."""
        t = np.asarray(t, dtype=np.float64)
        k = np.floor(t / self.sample_time + 1e-9).astype(np.int64)
        k = np.clip(k, 0, samples.shape[0] - 1)
        return samples[k]


@dataclass(frozen=True)
class Disturbance:
    """tau_d = payload pulse + vibration noise (either may be absent)."""

    payload: PayloadPulse | None = None
    noise: BandLimitedWhiteNoise | None = None
    name: str = field(default="custom", compare=False)

    def table(self, times: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Tabulate the disturbance torque at ``times`` (held over each integration step), (len, 3)."""
        times = np.asarray(times, dtype=np.float64)
        out = np.zeros((times.shape[0], 3))
        if self.payload is not None:
            out += self.payload(times)
        if self.noise is not None and self.noise.power > 0:
            if rng is None:
                raise ValueError("the noise disturbance needs a seeded numpy.random.Generator")
            n = int(np.floor(times[-1] / self.noise.sample_time + 1e-9)) + 1
            out += self.noise.at(times, self.noise.samples(n, rng))
        return out

    @property
    def is_random(self) -> bool:
        """Whether the disturbance has noise, so that its table needs a seeded generator."""
        return self.noise is not None and self.noise.power > 0


def make_disturbance(kind: str | Disturbance | None) -> Disturbance:
    """``"none"``, ``"payload"``, ``"noise"`` or ``"both"`` with the thesis's settings."""
    if isinstance(kind, Disturbance):
        return kind
    if kind is None:
        kind = "none"
    if kind not in DISTURBANCE_NAMES:
        raise ValueError(f"unknown disturbance {kind!r}; expected one of {list(DISTURBANCE_NAMES)}")
    return Disturbance(
        payload=PayloadPulse() if kind in ("payload", "both") else None,
        noise=BandLimitedWhiteNoise() if kind in ("noise", "both") else None,
        name=kind,
    )
