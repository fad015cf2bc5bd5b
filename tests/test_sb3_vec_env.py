"""Arm3DOFSB3VecEnv: SB3's VecEnv over the native vector env, checked against DummyVecEnv."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

import arm3dof  # noqa: F401  (registers Arm3DOF-v0)
from arm3dof.agents import TrackingObservation
from arm3dof.agents.config import ENV_ID
from arm3dof.agents.sb3_vec_env import Arm3DOFSB3VecEnv

N_ENVS = 3
STEPS = 20  # episodes of 20 steps: 50 steps cross two automatic resets


def _pair(observation: str, seed: int = 7, **env_kwargs):
    kwargs = {"max_episode_steps": STEPS, **env_kwargs}
    dummy = make_vec_env(
        ENV_ID,
        n_envs=N_ENVS,
        seed=seed,
        env_kwargs=kwargs,
        wrapper_class=TrackingObservation if observation == "tracking" else None,
        vec_env_cls=DummyVecEnv,
    )
    native = Arm3DOFSB3VecEnv(N_ENVS, kwargs, observation=observation)
    native.seed(seed)
    return dummy, native


@pytest.mark.parametrize("observation", ["tracking", "raw"])
def test_same_trajectories_as_dummy_vec_env(observation):
    dummy, native = _pair(observation, reference="random", disturbance="noise")
    assert isinstance(native, VecEnv)
    assert native.observation_space == dummy.observation_space
    assert native.action_space == dummy.action_space
    o_d, o_n = dummy.reset(), native.reset()
    np.testing.assert_array_equal(o_n, o_d)
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(2 * STEPS + 10):
        a = rng.uniform(-1.0, 1.0, size=(N_ENVS, 3)).astype(np.float32)
        o_d, r_d, d_d, i_d = dummy.step(a)
        o_n, r_n, d_n, i_n = native.step(a)
        assert o_n.shape == (N_ENVS, native.observation_space.shape[0]) and o_n.dtype == np.float32
        np.testing.assert_array_equal(o_n, o_d)
        np.testing.assert_array_equal(r_n, r_d)
        assert r_n.dtype == r_d.dtype
        np.testing.assert_array_equal(d_n, d_d)
        for a_info, b_info in zip(i_n, i_d):
            assert a_info["TimeLimit.truncated"] == b_info["TimeLimit.truncated"]
            assert ("terminal_observation" in a_info) == ("terminal_observation" in b_info)
            if "terminal_observation" in b_info:
                resets += 1
                np.testing.assert_array_equal(a_info["terminal_observation"], b_info["terminal_observation"])
                assert a_info["episode"]["r"] == b_info["episode"]["r"]
                assert a_info["episode"]["l"] == b_info["episode"]["l"] == STEPS
            for key in ("reward_tracking_abs", "reward_effort", "tau", "time"):
                np.testing.assert_array_equal(a_info[key], b_info[key])
    assert resets == 2 * N_ENVS  # every sub-environment was reset automatically twice
    dummy.close()
    native.close()


def test_attributes_methods_and_bad_input():
    env = Arm3DOFSB3VecEnv(2, {"max_episode_steps": 5})
    assert env.venv.max_episode_steps == 5
    assert env.get_attr("render_mode") == [None, None]
    env.set_attr("spec_note", "x", indices=[1])
    assert env.get_attr("spec_note", indices=1) == ["x"]
    assert env.env_is_wrapped(TrackingObservation) == [False, False]
    assert len(env.env_method("_observe")) == 2
    assert env.seed(3) == [3, 4]
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="observation must be one of"):
        Arm3DOFSB3VecEnv(1, observation="pixels")
    env.close()
