"""The thesis's experiments (chapter 5), so that every command runs them the same way.

=========  ====================================================  =========
name       reference                                             horizon
=========  ====================================================  =========
``step``   (0, 0, 0) -> (pi/2, -pi/6, -pi/4) at t = 0 (sec. 5.1)  5 s
``ramp``   r(t) = (pi/2, -pi/6, -pi/4) t / 10 s (Fig. 5.21)      10 s
``sine``   r(t) = (0.5, 0.25, 0.25) rad sin(2 pi 0.2 Hz t)        10 s
           (Fig. 5.20)
``custom`` (0, 0, 0) -> ``target`` at t = 0                       5 s
=========  ====================================================  =========

The thesis gives no amplitudes or rates for its ramp and sine tests; ours (see
:mod:`arm3dof.model.reference`) stay inside the workspace and the torque limit with the MPC
law at omega0 = 7.5 rad/s. Ramp and sine run 10 s, as the thesis's Figs. 5.21 and 5.20.
Any experiment may carry the thesis's disturbances (section 6.1: ``"payload"`` 8 u(t - 5) -
8 u(t - 5.5), ``"noise"`` band-limited white noise, or ``"both"``); a disturbed run lasts
at least 10 s by default so that the response to the pulse is seen. ``disturbance_at``
says where it enters (:data:`DISTURBANCE_POINTS`):

* ``"torque"`` (default): on the joints, tau_d of eq. 3.75, in N m, after the torque
  limit; feedback linearization does not cancel it, so the pulse drives
  qdd = chi + M^-1 tau_d.
* ``"chi"``: on the synthetic control, before the feedback linearization, in rad/s^2:
  the plant receives M_nom(q) (chi + d) + h_nom, so that under exact linearization
  qdd = chi + d. This is the injection point that reproduces the thesis's section 6.1
  figures (see ``reports/thesis``). The compiled kernel takes disturbances as joint-torque
  tables only, so a ``"chi"`` run solves for the equivalent torque table by a fixed point:
  tau_d,k = M_nom(q_k) d_k along the run's own trajectory (start from q = q0, rerun with
  the table from the recorded q until it moves less than :data:`CHI_FIXED_POINT_TOL`;
  M depends on q only and changes little, so a few runs suffice). The controller keeps
  running continuously inside the kernel, and M_nom(q_k) is held over each step as the
  Coulomb sign is. The equivalent torque is added after the torque limit, as a
  ``"torque"`` disturbance is (the two differ from the diagram only while the controller
  saturates). A controller without feedback linearization (a raw-torque policy) receives
  the same M_nom(q) d. A kernel controller (MPC, PID) needs no fixed point: the compiled
  loop forms M_nom(q_k) d_k itself at each step's start (``simulate_batch(...,
  disturbance_at="chi")``), which is the fixed point's limit; the fixed point serves the
  controllers sampled in Python (RL policies, cmpc).

:func:`run_experiment` runs one controller, of any kind (the classical controllers of
:mod:`arm3dof.control` in the compiled kernel, an RL policy or any
:class:`~arm3dof.simulation.SampledController` sampled with the torque held), and
:func:`experiment_kwargs` gives the same settings to :func:`arm3dof.simulate_batch`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arm3dof.model.disturbance import DISTURBANCE_NAMES, Disturbance, make_disturbance
from arm3dof.model.dynamics import ArmModel, make_model
from arm3dof.model.reference import THESIS_TARGET, Reference, StepReference, make_reference
from arm3dof.simulation import SimulationResult, simulate, simulate_batch

__all__ = [
    "DISTURBANCE_POINTS",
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

#: where a disturbance enters: the joint torques (eq. 3.75) or the synthetic control chi
DISTURBANCE_POINTS = ("torque", "chi")


def check_disturbance_at(disturbance_at: str) -> str:
    if disturbance_at not in DISTURBANCE_POINTS:
        raise ValueError(f"unknown disturbance_at {disturbance_at!r}; expected one of {list(DISTURBANCE_POINTS)}")
    return disturbance_at


#: fixed-point iterations of the ``"chi"`` injection stop when the torque table moves less than this [N m]
CHI_FIXED_POINT_TOL = 1e-10
CHI_FIXED_POINT_MAX_ITER = 30


@dataclass(frozen=True)
class _TableDisturbance(Disturbance):
    """A precomputed disturbance torque table (n + 1, 3), held over each step."""

    values: np.ndarray | None = field(default=None, compare=False)

    def table(self, times: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        return np.array(self.values, dtype=np.float64)

    @property
    def is_random(self) -> bool:
        return False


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
    "ramp": Experiment("ramp", 10.0, "ramp r(t) = (pi/2, -pi/6, -pi/4) t / 10 s (thesis Fig. 5.21)"),
    "sine": Experiment("sine", 10.0, "sine r(t) = (0.5, 0.25, 0.25) sin(2 pi 0.2 t) rad (thesis Fig. 5.20)"),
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
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def make_experiment_reference(experiment: str | Reference = "step", target=None) -> Reference:
    """Return the reference of ``experiment``; ``target`` is required by ``"custom"``.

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
    """Return ``reference``, ``disturbance`` and ``seconds`` of an experiment for :func:`arm3dof.simulate_batch`.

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
    disturbance_at: str = "torque",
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
    disturbance_at
        ``"torque"`` (joint torques, eq. 3.75) or ``"chi"`` (the synthetic control, before
        the feedback linearization; see the module docstring). With ``"chi"`` the
        recorded ``disturbance`` is the acceleration table [rad/s^2].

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
    check_disturbance_at(disturbance_at)
    kw = experiment_kwargs(experiment, disturbance=disturbance, seconds=seconds, target=target)
    model = make_model(plant)
    dist = kw["disturbance"]
    at_chi = disturbance_at == "chi" and (dist.payload is not None or dist.is_random)

    def run(d):
        return simulate(
            controller,
            plant=model,
            reference=kw["reference"],
            disturbance=d,
            seconds=kw["seconds"],
            dt=dt,
            q0=q0,
            seed=seed if d.is_random else None,
        )

    if at_chi:  # the acceleration table d_k [rad/s^2], drawn once
        n = int(round(kw["seconds"] / dt))
        accel = dist.table(np.arange(n + 1) * dt, np.random.default_rng(seed) if dist.is_random else None)
    if at_chi and hasattr(controller, "kernel_law"):
        # the compiled loop injects at chi itself: tau_d,k = M_nom(q_k) d_k, in one run

        recordings = simulate_batch(
            [controller],
            plant=model,
            reference=kw["reference"],
            disturbance_tables=accel,
            seconds=kw["seconds"],
            dt=dt,
            q0=q0,
            record=True,
            disturbance_at="chi",
        ).recordings
        assert recordings is not None  # record=True
        result = recordings[0]
        result.disturbance[:] = accel
        result.info.update(chi_fixed_point_iterations=0, chi_fixed_point_change=0.0)
    elif at_chi:
        nominal = getattr(controller, "model", None)
        nominal = model if nominal is None else make_model(nominal)
        q_traj = np.broadcast_to(np.asarray(q0, dtype=np.float64), (n + 1, 3))
        torque = np.einsum("kij,kj->ki", nominal.inertia(q_traj), accel)
        iterations = 0
        for _ in range(CHI_FIXED_POINT_MAX_ITER):
            iterations += 1
            result = run(_TableDisturbance(name=dist.name, values=torque))
            q_traj = np.where(np.isfinite(result.q), result.q, q_traj)
            new = np.einsum("kij,kj->ki", nominal.inertia(q_traj), accel)
            change = float(np.max(np.abs(new - torque)))
            torque = new
            if change < CHI_FIXED_POINT_TOL or result.diverged:
                break
        result = run(_TableDisturbance(name=dist.name, values=torque))
        result.disturbance[:] = accel
        result.info.update(chi_fixed_point_iterations=iterations, chi_fixed_point_change=change)
    else:
        result = run(dist)
    result.info.update(
        disturbance_at=disturbance_at,
        experiment=experiment if isinstance(experiment, str) else getattr(experiment, "name", "custom"),
        plant=model.name,
        disturbance=dist.name,
        seconds=kw["seconds"],
        dt=float(dt),
        seed=seed if dist.is_random else None,
        target=list(kw["reference"].target) if isinstance(kw["reference"], StepReference) else None,
    )
    return result
