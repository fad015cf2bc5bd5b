"""A plain Stable-Baselines3 model.zip comes back into ``evaluate`` and ``robustness`` (converted once).

rl-zoo3's log folders are tested in tests/test_rl_zoo.py, on the run it trains there.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym

import arm3dof  # noqa: F401  (registers Arm3DOF-v0)
from arm3dof.agents.foreign import CONVERTED_SUFFIX, resolve_policy
from arm3dof.agents.policy import load_policy
from arm3dof.commands import evaluate as evaluate_cmd
from arm3dof.commands import robustness as robustness_cmd


def _train(algo: str, path):
    from stable_baselines3 import PPO, SAC, TD3

    env = gym.make("Arm3DOF-v0")
    kw = {"policy_kwargs": {"net_arch": [16]}, "seed": 0, "device": "cpu"}
    if algo == "ppo":
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, **kw)
    else:
        model = {"sac": SAC, "td3": TD3}[algo]("MlpPolicy", env, learning_starts=32, buffer_size=500, **kw)
    model.learn(96)
    model.save(path)
    return model


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_sb3_zip_is_converted_once_and_acts_as_sb3(tmp_path, capsys, rng, algo):
    zip_path = tmp_path / f"{algo}_arm.zip"
    model = _train(algo, tmp_path / f"{algo}_arm")
    converted = tmp_path / f"{algo}_arm{CONVERTED_SUFFIX}"

    assert evaluate_cmd.main(["--policy", str(zip_path), "--experiment", "step"]) == 2
    err = capsys.readouterr().err
    assert "--trust-pickle" in err and "a Stable-Baselines3 model" in err and len(err.strip().splitlines()) == 1
    assert not converted.exists()  # nothing unpickled, nothing written

    assert evaluate_cmd.main(["--policy", str(zip_path), "--experiment", "step", "--trust-pickle"]) == 0
    assert "converted a Stable-Baselines3 model" in capsys.readouterr().err
    assert sorted(p.name for p in converted.iterdir()) == ["config.json", "policy.npz"]

    # Next time: read from policy.npz, no pickle, no flag, no second conversion.
    assert resolve_policy(zip_path) == (converted, None)
    assert evaluate_cmd.main(["--policy", str(zip_path), "--experiment", "step"]) == 0
    assert "converted" not in capsys.readouterr().err

    controller = load_policy(converted)
    obs = rng.uniform(-1, 1, size=(50, 12)).astype(np.float32)  # raw observations (q, qd, r, rd)
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(controller.act(controller.network.normalize_obs(obs)), expected, atol=1e-5)


def test_robustness_takes_an_sb3_zip(tmp_path, capsys):
    zip_path = tmp_path / "ppo_arm.zip"
    _train("ppo", tmp_path / "ppo_arm")
    argv = ["--controller", "rl", "--policy", str(zip_path), "--plants", "2"]
    assert robustness_cmd.main(argv) == 2
    assert "--trust-pickle" in capsys.readouterr().err
    assert robustness_cmd.main([*argv, "--trust-pickle"]) in (0, 1)
    out = capsys.readouterr().out
    assert "rl meets spec v1" in out


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        ("junk.zip", b"not a zip", "is not a Stable-Baselines3 model.zip"),
        ("policy.txt", b"x", "neither a policy directory"),
    ],
)
def test_bad_sources_are_named(tmp_path, name, content, match):
    (tmp_path / name).write_bytes(content)
    with pytest.raises(ValueError, match=match):
        resolve_policy(tmp_path / name, trust_pickle=True)
