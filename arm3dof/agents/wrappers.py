"""Observation features of the RL agents, shared by training and by the policy adapter.

``Arm3DOF-v0`` observes (q, qd, r, rd). A policy trained on step targets only ever sees
rd = 0; fed a ramp or a sine it would read inputs it never learnt from (with observation
normalisation, rd's variance is zero in training and any rd becomes a clipped +-10).
:class:`TrackingObservation` therefore gives the agent the tracking errors instead:

=====  ===================================  ===================
index  feature                              unit
=====  ===================================  ===================
0-2    e = r - q (joint angle error)        rad
3-5    ed = rd - qd (joint rate error)      rad/s
6-8    q (joint angles, for gravity)        rad
=====  ===================================  ===================

For a step reference (rd = 0) this is a one-to-one map of the environment's observation
(qd = -ed, r = e + q), so nothing is lost; for a moving reference ``ed`` is the rate
error a PD-like law acts on, which a step-trained policy has seen during its transients.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["OBSERVATIONS", "TrackingObservation", "tracking_features"]

#: the ``--observation`` choices of ``train-rl``
OBSERVATIONS = ("tracking", "raw")


def tracking_features(obs: np.ndarray) -> np.ndarray:
    """(q, qd, r, rd) -> (r - q, rd - qd, q) along the last axis, in float32 arithmetic."""
    obs = np.asarray(obs, dtype=np.float32)
    q, qd, r, rd = obs[..., 0:3], obs[..., 3:6], obs[..., 6:9], obs[..., 9:12]
    return np.concatenate([r - q, rd - qd, q], axis=-1).astype(np.float32, copy=False)


class TrackingObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Observe (r - q, rd - qd, q) instead of (q, qd, r, rd) (see the module docstring).

    The bounds are those the environment's own bounds imply: |e| <= Q_r + Q,
    |ed| <= 2 V, |q| <= Q.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        if not isinstance(space, spaces.Box) or space.shape != (12,):
            raise TypeError(f"TrackingObservation needs the (12,) Box of Arm3DOF-v0, got {space!r}")
        high = np.asarray(space.high, dtype=np.float32)
        e_hi = high[0:3] + high[6:9]
        ed_hi = high[3:6] + high[9:12]
        hi = np.concatenate([e_hi, ed_hi, high[0:3]]).astype(np.float32)
        self.observation_space = spaces.Box(-hi, hi, dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """Return the tracking features (r - q, rd - qd, q) of a raw observation."""
        return tracking_features(observation)
