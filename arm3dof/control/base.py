"""The controller interface shared by the classical controllers and RL policies.

Two kinds of controller run through the same experiment code
(:func:`arm3dof.simulate`, :func:`arm3dof.experiments.run_experiment`):

* a :class:`KernelController` (``MPCController``, ``PIDController``, ``OpenLoop``,
  ``SampledLaw``, an RL policy, the constrained MPC): a nominal ``model`` and a
  :meth:`kernel_law` that gives its compiled law (:class:`arm3dof.model.loop.CompiledLaw`),
  run by the compiled closed-loop driver, inside the integrator's right-hand side (a
  continuous law, as the thesis's Simulink diagrams) or every ``control_period`` (a sampled law);
* a :class:`~arm3dof.simulation.SampledController` with no compiled law (any Python law):
  ``control_period``, ``reset()`` and ``__call__(t, q, qd, r, rd) -> tau``, sampled every
  ``control_period`` with the torque held in between.

:func:`arm3dof.control.make_controller` builds them by their registered names
(:mod:`arm3dof.control.registry`), and :func:`describe_controller` gives a JSON-ready
description of any of them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Protocol, TypeAlias, runtime_checkable

import numpy as np

from arm3dof._io import read_json
from arm3dof.control.laws import (
    LIN_DERR,
    LIN_KD,
    LIN_KI,
    LIN_KP,
    LIN_ZMAX,
    OPEN_LOOP_LAW,
    SAMPLED_LINEAR_LAW,
    MPCController,
    OpenLoop,
    PIDController,
    PIDGains,
)
from arm3dof.model.dynamics import ArmModel, make_model
from arm3dof.model.loop import CompiledLaw
from arm3dof.simulation import SampledController

__all__ = [
    "Controller",
    "KernelController",
    "SampledController",
    "SampledLaw",
    "check_controller",
    "describe_controller",
    "load_pid_design",
    "load_pid_gains",
    "pid_from_design",
]


@runtime_checkable
class KernelController(Protocol):
    """A controller the compiled closed-loop driver runs.

    ``model`` is the nominal model of the feedback linearization (None: the plant's own);
    :meth:`kernel_law` returns ``(law, params, shared)``: the
    :class:`~arm3dof.model.loop.CompiledLaw`, its parameter vector and its shared data (a tuple
    of arrays, empty for most laws). A sampled law's controller also has ``control_period``.
    """

    @property
    def model(self) -> ArmModel | None:
        """Return the nominal model of the feedback linearization (None: the plant's own)."""
        ...

    def kernel_law(self) -> tuple[CompiledLaw, np.ndarray, tuple]:
        """Return ``(law, params, shared)``: the compiled law, its parameter vector and its shared arrays."""
        ...


#: Anything :func:`arm3dof.simulate` runs.
Controller: TypeAlias = KernelController | SampledController


def check_controller(controller: object) -> Controller:
    """Return ``controller`` if it can be simulated, else raise a TypeError naming it."""
    if isinstance(controller, KernelController) or isinstance(controller, SampledController):
        return controller
    raise TypeError(
        f"{controller!r} is not a controller: it needs kernel_law() and model (compiled) or "
        "control_period, reset() and __call__(t, q, qd, r, rd) (sampled)"
    )


def _three(name: str, value) -> tuple[float, float, float]:
    """Three floats, one per joint, from three values or one value for all (a number or a 1-list)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {value!r}") from None
    if arr.ndim == 0 or arr.shape == (1,):
        arr = np.repeat(arr, 3)
    if arr.shape != (3,):
        raise ValueError(f"{name} takes three values (one per joint), got {np.asarray(value).tolist()!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def load_pid_gains(path: str | Path) -> PIDGains:
    """PID gains from a ``tune-pid`` result file: ``{"gains": {"kp": [3], "ki": [3], "kd": [3]}, ...}``.

    A bare ``{"kp": ..., "ki": ..., "kd": ...}`` document is accepted too. Raises ValueError
    naming the file when it cannot be read or lacks a gain.
    """
    path = Path(path)
    try:
        path.stat()
    except OSError as exc:
        raise ValueError(f"cannot read gains file {str(path)!r}: {exc.strerror or exc}") from None
    try:
        doc = read_json(path)  # size-limited; deep nesting is a ValueError, not a RecursionError
    except ValueError as exc:
        raise ValueError(f"gains file: {exc}") from None
    gains = doc.get("gains", doc) if isinstance(doc, dict) else None
    if not isinstance(gains, dict):
        raise ValueError(f"gains file {str(path)!r} has no 'gains' object")
    out: dict[str, tuple[float, float, float]] = {}
    for key in ("kp", "ki", "kd"):
        if key not in gains:
            raise ValueError(f"gains file {str(path)!r} lacks gains.{key}")
        out[key] = _file_three(path, f"gains.{key}", gains[key])
    return PIDGains(kp=out["kp"], ki=out["ki"], kd=out["kd"])


def _file_three(path: Path, key: str, value: Any) -> tuple[float, float, float]:
    """Three finite JSON numbers (or one, for every joint) from a file: strings, booleans and null refused."""
    values = value if isinstance(value, list) else [value]
    if len(values) not in (1, 3) or not all(_json_number(v) for v in values):
        raise ValueError(
            f"gains file {str(path)!r}: {key} takes three values (one per joint), finite JSON numbers, got {value!r}"
        )
    v = values * 3 if len(values) == 1 else values
    return (float(v[0]), float(v[1]), float(v[2]))


def _json_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _design_value(path: Path, doc: dict, key: str, default: float, lo: float, hi: float) -> float:
    design = doc.get("design")
    if design is None:
        return default
    if not isinstance(design, dict):
        raise ValueError(f"gains file {str(path)!r}: 'design' must be an object")
    value = design.get(key, None)
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (lo <= value <= hi) or value != value:
        raise ValueError(f"gains file {str(path)!r}: design.{key} must be a number in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def load_pid_design(path: str | Path) -> dict[str, Any]:
    """PID gains and design variables from a ``tune-pid`` result, nominal or robust.

    Returns ``{"kp", "ki", "kd", "integrator_limit", "friction_fraction"}``: the gains as
    :func:`load_pid_gains`, and from the optional ``design`` object of a robust result
    (``tune-pid --plants``) the integrator clamp [rad s] (``null`` or absent: none, inf) and
    the fraction of the nominal viscous friction the feedback linearization cancels (absent: 1).
    """
    path = Path(path)
    out: dict[str, Any] = dict(load_pid_gains(path))

    doc = read_json(path)
    doc = doc if isinstance(doc, dict) else {}
    out["integrator_limit"] = _design_value(path, doc, "integrator_limit", math.inf, 1e-12, math.inf)
    # the tuner's gene lies in [0, 1] (TunePIDConfig.friction_bounds)
    out["friction_fraction"] = _design_value(path, doc, "friction_fraction", 1.0, 0.0, 1.0)
    return out


def pid_from_design(design: dict[str, Any], model: str | ArmModel | None = None) -> PIDController:
    """Build the :class:`PIDController` of a design (:func:`load_pid_design`).

    ``model`` is the nominal model before the friction fraction (None: the thesis's default
    when the fraction is not 1, else the plant's own); its viscous coefficient is scaled by
    ``friction_fraction`` (Coulomb friction is left as it is).
    """
    fraction = float(design.get("friction_fraction", 1.0))
    nominal = None if model is None else make_model(model)
    if fraction != 1.0:
        base = nominal if nominal is not None else make_model("thesis")
        nominal = type(base)(base.params.replace(viscous=base.params.viscous * fraction))
    return PIDController(
        kp=_three("kp", design["kp"]),
        ki=_three("ki", design["ki"]),
        kd=_three("kd", design["kd"]),
        model=nominal,
        integrator_limit=float(design.get("integrator_limit", math.inf)),
    )


def describe_controller(controller: object) -> dict[str, Any]:
    """Describe a controller as JSON-ready data (its kind and parameters)."""
    model = getattr(controller, "model", None)
    nominal = None if model is None else getattr(model, "name", type(model).__name__)
    if isinstance(controller, MPCController):
        p = controller.parameters
        if p is None:  # one omega0 per joint
            joints = controller.joint_parameters
            return {
                "kind": "mpc",
                "model": nominal,
                **{key: [getattr(j, key) for j in joints] for key in ("omega0", "c", "p", "w", "alpha", "beta")},
                "xi": controller.xi,
            }
        return {
            "kind": "mpc",
            "model": nominal,
            "omega0": p.omega0,
            "xi": p.xi,
            "c": p.c,
            "p": p.p,
            "w": p.w,
            "alpha": p.alpha,
            "beta": p.beta,
        }
    if isinstance(controller, PIDController):
        return {
            "kind": "pid",
            "model": nominal,
            "kp": list(controller.kp),
            "ki": list(controller.ki),
            "kd": list(controller.kd),
            "integrator_limit": controller.integrator_limit,
        }
    if isinstance(controller, OpenLoop):
        return {"kind": "none", "torque": list(controller.torque)}
    describe = getattr(controller, "describe", None)
    if callable(describe):  # a sampled controller that describes itself (ConstrainedMPC, an RL policy)
        return describe()
    out: dict[str, Any] = {"kind": type(controller).__name__}
    period = getattr(controller, "control_period", None)
    if period is not None:
        out["control_period"] = float(period)
    return out


class SampledLaw:
    """A classical controller run digitally: evaluated every ``control_period``, torque held.

    Turns a :class:`KernelController` into a :class:`~arm3dof.simulation.SampledController`,
    so that the thesis's laws can be compared with an RL policy at the policy's own
    sampling rate. The law is the continuous one's (same parameters): chi = kp e + ki z +
    kd (derr rd - qd), tau = M_nom(q) chi + h_nom(q, qd), with the integral z of e = r - q
    advanced by the rectangle rule between samples and clamped as the kernel clamps it.

    Parameters
    ----------
    controller
        ``MPCController``, ``PIDController`` or ``OpenLoop``.
    control_period
        [s] sampling period, a whole number of the simulation's dt.
    model
        Nominal model for the feedback linearization when ``controller.model`` is None
        (a sampled controller does not see the plant); default ``"thesis"``.
    """

    def __init__(self, controller: KernelController, control_period: float, model: str | ArmModel = "thesis"):
        if not isinstance(controller, KernelController):
            raise TypeError(f"controller must be a kernel controller (MPC, PID, open loop), got {controller!r}")
        period = float(control_period)
        if not math.isfinite(period) or period <= 0:
            raise ValueError(f"control_period must be a positive number of seconds, got {control_period!r}")
        self.controller = controller
        self.control_period = period
        self.model = make_model(controller.model if controller.model is not None else model)
        law, v, _ = controller.kernel_law()
        self._open_loop = law is OPEN_LOOP_LAW
        v = np.asarray(v, dtype=np.float64)
        if self._open_loop:
            self._u0 = v.copy()
        else:
            self._kp = v[LIN_KP : LIN_KP + 3].copy()
            self._ki = v[LIN_KI : LIN_KI + 3].copy()
            self._kd = v[LIN_KD : LIN_KD + 3].copy()
            self._derr = float(v[LIN_DERR])
            self._zmax = float(v[LIN_ZMAX])
            self._vector = np.append(v, period)
        self.reset()

    def kernel_law(self) -> tuple:
        """Return the compiled law: :data:`~arm3dof.control.laws.SAMPLED_LINEAR_LAW` with this period.

        An open loop's constant torque is the same held or not, so it is
        :data:`~arm3dof.control.laws.OPEN_LOOP_LAW`.
        """
        if self._open_loop:
            return OPEN_LOOP_LAW, self._u0.copy(), ()
        return SAMPLED_LINEAR_LAW, self._vector.copy(), ()

    def reset(self) -> None:
        """Start a run: zero integral, no previous error, zero synthetic control."""
        self._z = np.zeros(3)
        self._last_e: np.ndarray | None = None
        self.chi = np.zeros(3)  #: the latest synthetic control [rad/s^2]

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray) -> np.ndarray:
        """Return the torque [N m] of one sample, as the compiled sampled law computes it.

        The integral advances by the rectangle rule from the previous sample's error and is
        clamped as the continuous law clamps it; chi is turned into torque by the feedback
        linearization with the nominal model (eq. 4.2).
        """
        if self._open_loop:
            return self._u0.copy()
        e = np.asarray(r, dtype=np.float64) - np.asarray(q, dtype=np.float64)
        if self._last_e is not None:
            dz = self._last_e * self.control_period
            blocked = ((self._z >= self._zmax) & (self._last_e > 0)) | ((self._z <= -self._zmax) & (self._last_e < 0))
            self._z = self._z + np.where(blocked, 0.0, dz)
        self._last_e = e
        self.chi = self._kp * e + self._ki * self._z + self._kd * (self._derr * np.asarray(rd) - np.asarray(qd))
        # Same Coulomb sign convention as the kernel: sign(qd) at the sample.
        return self.model.inverse_dynamics(q, qd, self.chi)

    def __repr__(self) -> str:
        return f"SampledLaw({self.controller!r}, control_period={self.control_period!r})"
