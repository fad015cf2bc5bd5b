"""Joint-space reference trajectories r(t) and their rates.

The thesis steps from rest at 0 to (pi/2, -pi/6, -pi/4) (section 5.1) and shows ramp and
sine tracking (Figs. 5.21, 5.20) without giving their amplitudes or rates. We choose:

* ramp: r(t) = THESIS_TARGET * t / 10 s, reaching the step target at 10 s;
* sine: r(t) = (0.5, 0.25, 0.25) rad * sin(2 pi 0.2 Hz t), starting at the rest pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "REFERENCE_NAMES",
    "THESIS_TARGET",
    "CallableReference",
    "RampReference",
    "Reference",
    "SineReference",
    "StepReference",
    "make_reference",
]

#: [rad] the thesis's step target (section 5.1)
THESIS_TARGET = (math.pi / 2, -math.pi / 6, -math.pi / 4)
REFERENCE_NAMES = ("step", "ramp", "sine")


def _vec3(name: str, value) -> tuple[float, float, float]:
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,))
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


class Reference:
    """Base class: ``evaluate(t)`` returns (r, rdot), each of shape (len(t), 3)."""

    name = "custom"

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (r, rdot) at times ``t`` (1-D), each of shape (len(t), 3); subclasses define it."""
        raise NotImplementedError

    def table(self, dt: float, n: int) -> np.ndarray:
        """(r, rdot) at the half steps t = j dt / 2, j = 0..2n, shape (2n + 1, 6)."""
        t = np.arange(2 * n + 1) * (0.5 * dt)
        r, rd = self.evaluate(t)
        out = np.concatenate([r, rd], axis=1)
        if not np.all(np.isfinite(out)):
            raise ValueError("reference produced non-finite values")
        return np.ascontiguousarray(out)


@dataclass(frozen=True)
class StepReference(Reference):
    """A constant target applied at t = 0 (the thesis's step test, section 5.1)."""

    target: tuple[float, float, float] = THESIS_TARGET  #: [rad]
    name = "step"

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", _vec3("target", self.target))

    def evaluate(self, t):
        """Return the target at every time, with zero rate."""
        t = np.asarray(t, dtype=np.float64)
        r = np.broadcast_to(np.asarray(self.target), (t.shape[0], 3)).copy()
        return r, np.zeros_like(r)


@dataclass(frozen=True)
class RampReference(Reference):
    """r(t) = start + slope t."""

    slope: tuple[float, float, float] = (
        THESIS_TARGET[0] / 10.0,
        THESIS_TARGET[1] / 10.0,
        THESIS_TARGET[2] / 10.0,
    )  #: [rad/s]
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: [rad]
    name = "ramp"

    def __post_init__(self) -> None:
        object.__setattr__(self, "slope", _vec3("slope", self.slope))
        object.__setattr__(self, "start", _vec3("start", self.start))

    def evaluate(self, t):
        """Return r = start + slope t and its constant rate ``slope``."""
        t = np.asarray(t, dtype=np.float64)[:, None]
        slope = np.asarray(self.slope)
        return np.asarray(self.start) + slope * t, np.broadcast_to(slope, (t.shape[0], 3)).copy()


@dataclass(frozen=True)
class SineReference(Reference):
    """r(t) = offset + amplitude sin(2 pi frequency t)."""

    amplitude: tuple[float, float, float] = (0.5, 0.25, 0.25)  #: [rad]
    frequency: float = 0.2  #: [Hz]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: [rad]
    name = "sine"

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", _vec3("amplitude", self.amplitude))
        object.__setattr__(self, "offset", _vec3("offset", self.offset))
        if not math.isfinite(self.frequency) or self.frequency < 0:
            raise ValueError(f"frequency must be finite and non-negative, got {self.frequency!r}")

    def evaluate(self, t):
        """Return r = offset + amplitude sin(2 pi f t) and its rate, with ``math``'s sin and cos."""
        t = np.asarray(t, dtype=np.float64)[:, None]
        w = 2.0 * math.pi * self.frequency
        amp = np.asarray(self.amplitude)
        # math.sin/math.cos per sample, not numpy's (vectorised differently on AVX-512 CPUs)
        wt = (w * t).ravel().tolist()
        sin = np.fromiter(map(math.sin, wt), dtype=np.float64, count=len(wt)).reshape(t.shape)
        cos = np.fromiter(map(math.cos, wt), dtype=np.float64, count=len(wt)).reshape(t.shape)
        return np.asarray(self.offset) + amp * sin, amp * w * cos


class CallableReference(Reference):
    """Wraps ``fn(t) -> r`` (shape (3,)) or ``fn(t) -> (r, rdot)``.

    Without a rate, rdot is taken by central differences of step 1e-6 s.
    """

    def __init__(self, fn: Callable[[float], object], name: str = "custom") -> None:
        if not callable(fn):
            raise TypeError(f"reference must be callable, got {fn!r}")
        self.fn = fn
        self.name = name

    def _vec(self, out: Any, value: Any, t: float) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            arr = np.empty(0)
        if arr.size != 3:
            raise ValueError(
                f"reference {self.name!r} must return 3 joint angles [rad] (or a pair (r, rd) of 3 each), "
                f"got {out!r} at t = {t:g}"
            )
        return arr.reshape(3)

    def _one(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        out = self.fn(float(t))
        if isinstance(out, tuple) and len(out) == 2 and all(np.size(v) == 3 for v in out):
            r, rd = (self._vec(out, v, t) for v in out)
            return r, rd
        r = self._vec(out, out, t)
        eps = 1e-6
        rp = self._vec(out, self.fn(float(t) + eps), t)
        rm = self._vec(out, self.fn(float(t) - eps), t)
        return r, (rp - rm) / (2 * eps)

    def evaluate(self, t):
        """Call the function at every time; a rate it does not return is taken by central differences."""
        pairs = [self._one(ti) for ti in np.asarray(t, dtype=np.float64)]
        return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def make_reference(kind: str | Reference | Callable | None, target=None) -> Reference:
    """``"step"`` (optionally to ``target``), ``"ramp"``, ``"sine"``, a Reference or a callable."""
    if isinstance(kind, Reference):
        return kind
    if kind is None or kind == "step":
        return StepReference() if target is None else StepReference(target=target)
    if kind == "ramp":
        return RampReference()
    if kind == "sine":
        return SineReference()
    if callable(kind):
        return CallableReference(kind)
    raise ValueError(f"unknown reference {kind!r}; expected one of {list(REFERENCE_NAMES)} or a callable")
