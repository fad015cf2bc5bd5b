"""The controller registry: every controller the commands, the reports and :func:`make_controller` know.

A controller is registered once, by name, with a factory, a one-line description and the
options the factory takes (keyword names; a command offers each as ``--name-with-dashes``).
``arm3dof simulate --controller``, ``arm3dof robustness --controller`` and their ``--help`` read
the registry, so a controller registered by a user's module (with a compiled law, see
:class:`arm3dof.model.loop.CompiledLaw`) is run by every command that can run it::

    from arm3dof.control import register_controller

    register_controller("pdg", lambda: MyPDWithGravity(), "PD with gravity compensation")

A factory's options default to None, which stands for "not given": the factory applies its
own default.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from arm3dof.control.base import _three, load_pid_design, pid_from_design
from arm3dof.control.laws import THESIS_PID_GAINS, MPCController, OpenLoop, PIDController
from arm3dof.model.dynamics import make_model

__all__ = [
    "ControllerSpec",
    "controller_names",
    "controller_spec",
    "make_controller",
    "register_controller",
]


@dataclass(frozen=True)
class ControllerSpec:
    """One registered controller: its name, factory, description and the factory's options.

    ``factory`` is a callable or, as Gymnasium's entry points, a ``"module:function"`` string imported
    on first use (so that registering a controller of a higher layer imports nothing here).
    """

    name: str
    factory: Callable[..., Any] | str
    description: str
    options: tuple[str, ...] = ()

    def build(self, **options: Any) -> Any:
        """Build the controller of ``options`` (None values left out: the factory's defaults)."""
        factory = self.factory
        if isinstance(factory, str):
            module, _, attr = factory.partition(":")
            factory = getattr(importlib.import_module(module), attr)
        return factory(**{k: v for k, v in options.items() if v is not None})


_REGISTRY: dict[str, ControllerSpec] = {}


def register_controller(
    name: str, factory: Callable[..., Any] | str, description: str, options: Sequence[str] = ()
) -> ControllerSpec:
    """Register ``factory`` under ``name`` (replacing an earlier registration of that name)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"a controller name must be an identifier, got {name!r}")
    spec = ControllerSpec(name, factory, str(description), tuple(options))
    _REGISTRY[name] = spec
    return spec


def controller_names() -> tuple[str, ...]:
    """Return the registered names, in registration order."""
    return tuple(_REGISTRY)


def controller_spec(name: str) -> ControllerSpec:
    """Return the registered controller ``name``; ValueError naming the known ones otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; expected one of {list(_REGISTRY)}") from None


def make_controller(kind: str = "mpc", **options: Any) -> Any:
    """Build a controller by its registered name, with its factory, from ``options``.

    Built in: ``"mpc"`` (feedback linearization + the MPC law at ``omega0``, ``xi``), ``"pid"``
    (feedback linearization + PID, gains ``kp``, ``ki``, ``kd`` defaulting to thesis Table 5.1,
    or a tune-pid result ``gains``), ``"none"`` (open loop, constant ``torque`` [N m]),
    ``"cmpc"`` (the constrained MPC) and ``"rl"`` (a trained ``policy`` folder). ``model`` is the
    nominal model of the feedback linearization (name or model; None: the plant's).
    """
    spec = controller_spec(kind)
    unknown = sorted(set(options) - set(spec.options))
    if unknown:
        raise ValueError(f"controller {kind!r} takes no option {', '.join(unknown)} (it takes {list(spec.options)})")
    return spec.build(**options)


def _nominal(model):
    return None if model is None else make_model(model)


def _mpc(omega0: float = 7.5, xi: float = 0.74, model=None) -> MPCController:
    return MPCController(omega0=omega0, xi=xi, model=_nominal(model))


def _pid(kp=None, ki=None, kd=None, integrator_limit=None, gains=None, model=None) -> PIDController:
    if gains is not None:
        given = [f"--{k}" for k, v in (("kp", kp), ("ki", ki), ("kd", kd)) if v is not None]
        if given:
            raise ValueError(f"--gains cannot be combined with {', '.join(given)}")
        # a robust result (tune-pid --plants) also carries its clamp and friction fraction
        design = load_pid_design(gains)
        if integrator_limit is not None:
            design["integrator_limit"] = integrator_limit
        return pid_from_design(design, model=model)
    return PIDController(
        kp=THESIS_PID_GAINS["kp"] if kp is None else _three("kp", kp),
        ki=THESIS_PID_GAINS["ki"] if ki is None else _three("ki", ki),
        kd=THESIS_PID_GAINS["kd"] if kd is None else _three("kd", kd),
        model=_nominal(model),
        integrator_limit=math.inf if integrator_limit is None else integrator_limit,
    )


def _open_loop(torque=(0.0, 0.0, 0.0)) -> OpenLoop:
    return OpenLoop(torque=_three("torque", torque))


def _cmpc(mpc_horizon=None, control_period=None, model=None, qp_solver=None):
    # lazy: imports scipy.sparse and osqp, needed by a constrained-MPC run only
    from arm3dof.control.cmpc import DEFAULT_HORIZON, ConstrainedMPC

    kw = {} if qp_solver is None else {"qp_solver": qp_solver}
    return ConstrainedMPC(
        DEFAULT_HORIZON if mpc_horizon is None else mpc_horizon,
        0.01 if control_period is None else control_period,
        model="thesis" if model is None else model,
        **kw,
    )


register_controller("mpc", _mpc, "feedback linearization + the thesis's analytic MPC law", ("omega0", "xi", "model"))
register_controller(
    "pid",
    _pid,
    "feedback linearization + PID (thesis Table 5.1 gains)",
    ("kp", "ki", "kd", "integrator_limit", "gains", "model"),
)
register_controller("none", _open_loop, "open loop: a constant torque", ("torque",))
register_controller(
    "cmpc", _cmpc, "constrained MPC: one QP per control period, torque limit as a constraint",
    ("mpc_horizon", "control_period", "model", "qp_solver"),
)  # fmt: skip
register_controller(
    "rl", "arm3dof.agents.policy:policy_from_options", "a trained RL policy (policy.npz, evaluated without torch)",
    ("policy", "trust_pickle"),
)  # fmt: skip
