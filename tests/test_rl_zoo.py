"""rl-zoo3 trains Arm3DOF-v0 with the package's own hyperparameter file (README command)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rl_zoo3")

from arm3dof.agents.config import default_hyperparams_path


def test_rl_zoo3_trains_with_the_package_ppo_file(tmp_path):
    # rl-zoo3 imports --gym-packages (arm3dof registers Arm3DOF-v0 on import) and reads our yml:
    # its normalize and policy_kwargs strings and the lin_3e-4 schedule are rl-zoo3's own syntax.
    conf = default_hyperparams_path("ppo")
    logs = tmp_path / "logs"
    cmd = [
        sys.executable, "-m", "rl_zoo3.train",
        "--algo", "ppo", "--env", "Arm3DOF-v0", "--gym-packages", "arm3dof",
        "--conf-file", str(conf), "-n", "2000", "-f", str(logs),
        "--seed", "0", "--hyperparams", "n_envs:2", "--vec-env", "dummy",
        "--eval-freq", "-1", "--log-interval", "-1",
    ]  # fmt: skip
    root = str(Path(__file__).resolve().parents[1])  # this checkout's arm3dof, installed or not
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = logs / "ppo" / "Arm3DOF-v0_1"
    model = run / "Arm3DOF-v0.zip"
    assert model.is_file() and model.stat().st_size > 1000
    assert (run / "Arm3DOF-v0" / "vecnormalize.pkl").is_file()  # normalize: norm_obs was honoured
    config = (run / "Arm3DOF-v0" / "config.yml").read_text()
    assert "net_arch=[64, 64]" in config and "n_envs" in config
    _check_round_trip(run)
    _check_record_video(logs, env, tmp_path)


def _check_record_video(logs: Path, env: dict, tmp_path: Path) -> None:
    """rl-zoo3's record_video has no --gym-packages: the documented command imports arm3dof first."""
    import importlib.util

    if importlib.util.find_spec("moviepy") is None:
        return  # record_video writes through moviepy
    code = "import arm3dof, runpy; runpy.run_module('rl_zoo3.record_video', run_name='__main__')"
    video = tmp_path / "video"
    cmd = [sys.executable, "-c", code, "--algo", "ppo", "--env", "Arm3DOF-v0", "-f", str(logs), "-n", "50"]
    proc = subprocess.run([*cmd, "-o", str(video)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert [p.suffix for p in video.iterdir()] == [".mp4"]


def _check_round_trip(run: Path) -> None:
    """The run folder comes back into arm3dof evaluate (converted to policy.npz once) and acts as SB3 does."""
    import pickle

    import numpy as np
    from stable_baselines3 import PPO

    from arm3dof.agents.policy import load_policy
    from arm3dof.commands import evaluate as evaluate_cmd

    argv = ["--policy", str(run), "--experiment", "step", "--json"]
    assert evaluate_cmd.main(argv) == 2  # SB3 pickles: not without --trust-pickle
    assert not (run / "policy.npz").exists()
    assert evaluate_cmd.main([*argv, "--trust-pickle"]) == 0
    assert evaluate_cmd.main(argv) == 0  # converted once: policy.npz, no pickle, no flag
    controller = load_policy(run)
    model = PPO.load(run / "Arm3DOF-v0.zip", device="cpu")
    with open(run / "Arm3DOF-v0" / "vecnormalize.pkl", "rb") as fh:
        normalizer = pickle.load(fh)  # our own test run's file
    obs = np.random.default_rng(0).uniform(-1, 1, size=(50, 12)).astype(np.float32)
    expected, _ = model.predict(normalizer.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(controller.act(controller.network.normalize_obs(obs)), expected, atol=1e-5)
