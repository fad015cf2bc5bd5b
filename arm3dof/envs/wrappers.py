"""Wrappers of :class:`~arm3dof.envs.arm.Arm3DOFEnv`."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from arm3dof.envs import _kernels as E
from arm3dof.envs.arm import CHI_LIMIT, Arm3DOFEnv, _positive
from arm3dof.model.dynamics import ArmModel, make_model

__all__ = ["FeedbackLinearizationWrapper", "SampledPolicy"]


class FeedbackLinearizationWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Actions become the synthetic control chi (joint accelerations) of feedback linearization.

    The action a in `Box(-1, 1, (3,))` gives `chi = chi_limit * clip(a, -1, 1)` [rad/s^2]
    and the torque held over the control period is (eq. 4.2)

        tau = M_nom(q) chi + h_nom(q, qd),

    with the nominal model ``nominal_model`` (default: the plant's own model, which
    leaves three double integrators qdd_i = chi_i as long as the torque stays below the
    limit; a different model or parameters give model mismatch), evaluated at the state
    at the start of the control period, then saturated at the plant's limit.

    It is the environment's own ``action="chi"`` mode, switched on for the duration of
    each ``step`` of this wrapper: the torque is computed in the same compiled step as the
    physics (no float32 or rescaling round trip), so with the plant's model and chi = 0
    the arm at rest stays exactly at rest. Any wrappers between this one and the
    environment see the chi action unchanged. The base environment must use
    ``action="torque"``.

    Parameters
    ----------
    env
        An environment whose ``unwrapped`` is an :class:`Arm3DOFEnv`.
    nominal_model
        ``"thesis"``, ``"rigid_body"``, an :class:`arm3dof.model.ArmModel` or ``None``
        (the plant's model).
    chi_limit
        [rad/s^2] chi of a full-scale action (100: the thesis's chi(0) is at most 94).

    Examples
    --------
    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import arm3dof
    >>> from arm3dof.envs import FeedbackLinearizationWrapper
    >>> env = FeedbackLinearizationWrapper(gym.make("Arm3DOF-v0"))
    >>> obs, _ = env.reset(seed=0)
    >>> obs2, *_ = env.step(np.zeros(3))
    >>> bool(np.array_equal(obs[:6], obs2[:6]))  # gravity and friction cancel exactly
    True
    """

    def __init__(self, env: gym.Env, nominal_model: str | ArmModel | None = None, chi_limit: float = CHI_LIMIT):
        gym.utils.RecordConstructorArgs.__init__(self, nominal_model=nominal_model, chi_limit=chi_limit)
        gym.Wrapper.__init__(self, env)
        base = env.unwrapped
        if not isinstance(base, Arm3DOFEnv):
            raise TypeError(f"FeedbackLinearizationWrapper needs an Arm3DOFEnv underneath, got {type(base).__name__}")
        if base.action_mode != "torque":
            raise ValueError(
                f"the environment already takes {base.action_mode!r} actions; wrap one with action='torque'"
            )
        self.nominal_model = base.model if nominal_model is None else make_model(nominal_model)
        self.chi_limit = _positive("chi_limit", chi_limit)
        self._cfg = base._make_cfg("chi", self.nominal_model, self.chi_limit)

    def _base(self) -> Arm3DOFEnv:
        base = self.env.unwrapped
        assert isinstance(base, Arm3DOFEnv)  # checked in __init__
        return base

    def command_torque(self, action: Any, q: Any, qd: Any) -> np.ndarray:
        """Return the torque [N m] that the chi ``action`` commands at (q, qd), before saturation."""
        return self._base()._command_torque(self._cfg, action, q, qd)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the environment with ``action`` read as chi (the episode's plant, this wrapper's nominal model)."""
        base = self._base()
        saved = base._cfg
        self._cfg[E.C_P : E.C_NP] = saved[E.C_P : E.C_NP]  # the episode's plant (a new one per reset under plants)
        base._cfg = self._cfg
        try:
            return self.env.step(action)
        finally:
            base._cfg = saved


class SampledPolicy:
    """A policy of ``Arm3DOF-v0`` as an :class:`arm3dof.simulation.SampledController`.

    So that a trained agent runs through :func:`arm3dof.simulate` (and so through the same
    experiments and metrics as the thesis's controllers): every ``control_period`` the
    state and reference become the observation the environment would return
    (:meth:`Arm3DOFEnv.observation`), ``policy(obs)`` gives the action, and the action the
    torque the environment would command (``command_torque`` of the environment or of a
    :class:`FeedbackLinearizationWrapper` around it). With the same plant, reference,
    disturbance and seed, the simulated run is the environment's rollout bit for bit.

    Parameters
    ----------
    policy
        ``obs (12,) float32 -> action (3,)``, e.g. ``lambda o: model.predict(o, deterministic=True)[0]``.
    env
        The environment the policy was trained on (any stack of wrappers); only its
        configuration is used, never its state.
    """

    def __init__(self, policy: Any, env: gym.Env) -> None:
        if not callable(policy):
            raise TypeError(f"policy must be callable (obs -> action), got {policy!r}")
        base = env.unwrapped
        if not isinstance(base, Arm3DOFEnv):
            raise TypeError(f"SampledPolicy needs an Arm3DOFEnv underneath, got {type(base).__name__}")
        self.policy = policy
        self.env = base
        self.control_period = base.control_period
        self._command = base.command_torque
        layer = env
        while isinstance(layer, gym.Wrapper):
            if isinstance(layer, FeedbackLinearizationWrapper):
                self._command = layer.command_torque
                break
            layer = layer.env

    def reset(self) -> None:
        """Nothing to reset: the policy is a function of the observation."""

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray) -> np.ndarray:
        """Return the torque [N m] the policy commands at one sample, from the environment's observation."""
        action = self.policy(self.env.observation(q, qd, r, rd))
        return self._command(action, q, qd)
