"""The thesis's experiments (chapter 5), so that every command runs them the same way.

=========  ====================================================  =========
name       reference                                             horizon
=========  ====================================================  =========
``step``   (0, 0, 0) -> (pi/2, -pi/6, -pi/4) at t = 0 (sec. 5.1)  5 s
``ramp``   r(t) = (pi/2, -pi/6, -pi/4) t / 10 s (Fig. 5.20)      10 s
``sine``   r(t) = (0.5, 0.25, 0.25) rad sin(2 pi 0.2 Hz t)        10 s
           (Fig. 5.21)
``custom`` (0, 0, 0) -> ``target`` at t = 0                       5 s
=========  ====================================================  =========

The thesis gives no amplitudes or rates for its ramp and sine tests; ours (see
:mod:`arm3dof.model.reference`) stay inside the workspace and the torque limit with the MPC
law at omega0 = 7.5 rad/s. Ramp and sine run 10 s, as the thesis's Figs. 5.20 and 5.21.
Any experiment may carry the thesis's disturbances (section 5.3: ``"payload"`` 8 N m on
5 <= t < 5.5 s, ``"noise"`` band-limited white noise, or ``"both"``); a disturbed run lasts
at least 10 s by default so that the response to the pulse is seen.

:func:`run_experiment` runs one controller, of any kind (the classical controllers of
:mod:`arm3dof.control` in the compiled kernel, an RL policy or any
:class:`~arm3dof.simulation.SampledController` sampled with the torque held), and
:func:`experiment_kwargs` gives the same settings to :func:`arm3dof.simulate_batch`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from arm3dof.model.disturbance import DISTURBANCE_NAMES, Disturbance, make_disturbance
from arm3dof.model.dynamics import ArmModel, make_model
from arm3dof.model.reference import THESIS_TARGET, Reference, StepReference, make_reference
from arm3dof.simulation import SimulationResult, simulate

__all__ = [
    "DISTURBED_SECONDS",
    "EXPERIMENTS",
    "Experiment",
    "default_seconds",
    "experiment_kwargs",
    "make_experiment_reference",
    "run_experiment",
]

#: [s] default horizon of a run with a disturbance (the payload pulse ends at 5.5 s)
DISTURBED_SECONDS = 10.0


@dataclass(frozen=True)
class Experiment:
    """One of the thesis's test signals."""

    name: str
    seconds: float  #: [s] default horizon without disturbance
    description: str
    needs_target: bool = False


#: The experiments, by name.
EXPERIMENTS: dict[str, Experiment] = {
    "step": Experiment("step", 5.0, "step from rest at 0 to (pi/2, -pi/6, -pi/4) rad (thesis section 5.1)"),
    "ramp": Experiment("ramp", 10.0, "ramp r(t) = (pi/2, -pi/6, -pi/4) t / 10 s (thesis Fig. 5.20)"),
    "sine": Experiment("sine", 10.0, "sine r(t) = (0.5, 0.25, 0.25) sin(2 pi 0.2 t) rad (thesis Fig. 5.21)"),
    "custom": Experiment("custom", 5.0, "step from rest at 0 to a given target", needs_target=True),
}


def _experiment(experiment: str) -> Experiment:
    try:
        return EXPERIMENTS[experiment]
    except (KeyError, TypeError):
        raise ValueError(f"unknown experiment {experiment!r}; expected one of {list(EXPERIMENTS)}") from None


def _target(target) -> tuple[float, float, float]:
    arr = np.asarray(target, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"target must be three joint angles [rad], got {np.asarray(target).tolist()!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"target must be finite, got {arr.tolist()}")
    return tuple(float(v) for v in arr)  # type: ignore[return-value]


def make_experiment_reference(experiment: str | Reference = "step", target=None) -> Reference:
    """The reference of ``experiment``; ``target`` is required by ``"custom"``.

    ``"step"`` steps to ``target`` when one is given (then it is the same as ``"custom"``);
    ``"ramp"`` and ``"sine"`` take no target. A :class:`Reference` passes through.
    """
    if isinstance(experiment, Reference):
        if target is not None:
            raise ValueError("target cannot be combined with a Reference object")
        return experiment
    exp = _experiment(experiment)
    if exp.name in ("step", "custom"):
        if target is None:
            if exp.needs_target:
                raise ValueError("the custom experiment needs a target (three joint angles [rad])")
            return StepReference(THESIS_TARGET)
        return StepReference(_target(target))
    if target is not None:
        raise ValueError(f"the {exp.name} experiment takes no target, got {target!r}")
    return make_reference(exp.name)


def _disturbance_name(disturbance: str | Disturbance | None) -> str:
    if isinstance(disturbance, Disturbance):
        return disturbance.name
    if disturbance is None:
        return "none"
    if disturbance not in DISTURBANCE_NAMES:
        raise ValueError(f"unknown disturbance {disturbance!r}; expected one of {list(DISTURBANCE_NAMES)}")
    return disturbance


def default_seconds(experiment: str | Reference = "step", disturbance: str | Disturbance | None = "none") -> float:
    """Default horizon [s]: the experiment's (5 s step, 10 s ramp and sine), >= 10 s when disturbed."""
    base = EXPERIMENTS["step"].seconds if isinstance(experiment, Reference) else _experiment(experiment).seconds
    dist = make_disturbance(disturbance)
    disturbed = dist.payload is not None or dist.is_random
    return max(base, DISTURBED_SECONDS) if disturbed else base


def experiment_kwargs(
    experiment: str | Reference = "step",
    *,
    disturbance: str | Disturbance | None = "none",
    seconds: float | None = None,
    target=None,
) -> dict[str, Any]:
    """``reference``, ``disturbance`` and ``seconds`` for :func:`arm3dof.simulate_batch`.

    >>> kw = experiment_kwargs("step", disturbance="payload")
    >>> kw["seconds"], kw["disturbance"].name
    (10.0, 'payload')
    """
    _disturbance_name(disturbance)
    reference = make_experiment_reference(experiment, target)
    dist = make_disturbance(disturbance)
    if seconds is None:
        seconds = default_seconds(experiment, dist)
    else:
        seconds = float(seconds)
        if not math.isfinite(seconds) or seconds <= 0:
            raise ValueError(f"seconds must be a positive finite number, got {seconds!r}")
    return {"reference": reference, "disturbance": dist, "seconds": seconds}


def run_experiment(
    controller,
    experiment: str | Reference = "step",
    *,
    plant: str | ArmModel = "thesis",
    disturbance: str | Disturbance | None = "none",
    seconds: float | None = None,
    dt: float = 1e-3,
    seed: int | None = 0,
    target=None,
    q0=(0.0, 0.0, 0.0),
) -> SimulationResult:
    """Run one of the thesis's experiments with ``controller`` and record it.

    Parameters
    ----------
    controller
        A kernel controller (:class:`~arm3dof.control.MPCController`,
        :class:`~arm3dof.control.PIDController`, :class:`~arm3dof.control.OpenLoop`) or a
        :class:`~arm3dof.simulation.SampledController` (e.g. an RL policy).
    experiment
        ``"step"``, ``"ramp"``, ``"sine"``, ``"custom"`` (see :data:`EXPERIMENTS`) or a
        :class:`~arm3dof.model.reference.Reference`.
    plant
        The simulated arm: ``"thesis"``, ``"rigid_body"`` or an :class:`ArmModel`. A
        controller whose ``model`` is None linearizes with this same model.
    disturbance
        ``"none"``, ``"payload"``, ``"noise"`` or ``"both"`` (section 5.3).
    seconds
        Horizon [s]; None: :func:`default_seconds`.
    dt
        Integration step [s] (fixed-step RK4).
    seed
        Seed of the noise disturbance (ignored without noise); one seed, one realisation.
    target
        Step target [rad] of ``"custom"`` (or of ``"step"``).
    q0
        Initial joint angles [rad] (default rest at zero, as the thesis); a tiny offset is
        how the reports measure a figure's sensitivity.

    Returns
    -------
    SimulationResult
        With ``info`` holding the experiment's settings.

    Examples
    --------
    >>> from arm3dof.control import MPCController
    >>> res = run_experiment(MPCController(omega0=7.5, xi=0.74), "step")
    >>> float(res.t[-1]), [round(float(v), 4) for v in res.tau[0]]
    (5.0, [22.3378, -8.4406, 2.1466])
    """
    kw = experiment_kwargs(experiment, disturbance=disturbance, seconds=seconds, target=target)
    model = make_model(plant)
    dist = kw["disturbance"]
    result = simulate(
        controller,
        plant=model,
        reference=kw["reference"],
        disturbance=dist,
        seconds=kw["seconds"],
        dt=dt,
        q0=q0,
        seed=seed if dist.is_random else None,
    )
    result.info.update(
        experiment=experiment if isinstance(experiment, str) else getattr(experiment, "name", "custom"),
        plant=model.name,
        disturbance=dist.name,
        seconds=kw["seconds"],
        dt=float(dt),
        seed=seed if dist.is_random else None,
        target=list(kw["reference"].target) if isinstance(kw["reference"], StepReference) else None,
    )
    return result
