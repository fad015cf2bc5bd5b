"""Issue 33 class 7: a training run that diverges to NaN or infinity stops at once with one line.

``train-rl`` used to train on into NaN and end in torch's 65-line message about a
distribution's invalid values (or write a policy of NaNs). The guard
(:func:`arm3dof.agents.train._divergence_guard`) checks each rollout's values and the
policy's parameters; every case here ends with :class:`TrainingDiverged` naming the step,
and the command exits 2 with nothing written. The runs are tiny (2 environments x 64 steps
per rollout, a 16-unit network).
"""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from arm3dof.agents.outputs import OUTPUT_FILES
from arm3dof.agents.train import TrainConfig, TrainingDiverged, train

TINY = """
Arm3DOF-v0:
  n_timesteps: 256
  policy: 'MlpPolicy'
  n_envs: 2
  n_steps: 64
  batch_size: 64
  n_epochs: 1
"""


def test_a_config_the_schema_admits_that_diverges_exits_2_with_one_line(tmp_path, capsys):
    # log_std_init 100: the action noise's standard deviation e^100 is infinite in float32,
    # so the first rollout's log-probabilities are -inf (before: torch's message, 65 lines).
    from arm3dof._io import write_result_set
    from arm3dof.commands import train_rl

    config = tmp_path / "wide.yml"
    config.write_text(TINY + '  policy_kwargs: "dict(net_arch=[16], log_std_init=100)"\n')
    out = tmp_path / "run"
    write_result_set(out, {"config.json": b'{"old": true}\n'}, OUTPUT_FILES, command="train-rl")  # an old set
    before = sorted(p.name for p in tmp_path.iterdir())
    argv = ["--config", str(config), "--out", str(out), "--eval-episodes", "0", "--quiet"]
    assert train_rl.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith("arm3dof train-rl: error: training diverged at step 128: the rollout's log_probs"), err
    assert "log_std_init 100" in err and "wide.yml" in err
    assert sorted(p.name for p in out.iterdir()) == ["config.json"]  # the old set, untouched
    assert (out / "config.json").read_bytes() == b'{"old": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no staging folder left


def _config() -> TrainConfig:
    hyper = {"policy": "MlpPolicy", "n_steps": 64, "batch_size": 64, "n_epochs": 1}
    hyper["policy_kwargs"] = "dict(net_arch=[16])"
    return TrainConfig(timesteps=384, n_envs=2, hyperparams=hyper, hyperparams_file="tiny.yml", eval_freq=10**6)


@pytest.mark.parametrize(
    ("layer", "after_update", "message"),
    [
        # the value head: the next rollout's values are NaN (caught at that rollout's end)
        ("value_net", 1, r"at step 256: the rollout's values are not finite"),
        # the action head: the next rollout's first action is NaN (torch's distribution check)
        ("action_net", 1, r"at step 128: the policy's action distribution got a non-finite loc"),
        # the last update: caught when training ends, before anything is written
        ("mlp_extractor.policy_net.0", 3, r"at step 384: the policy's parameter mlp_extractor\.policy_net\.0\.weight"),
    ],
)
def test_a_corrupted_update_stops_training_at_once(monkeypatch, layer, after_update, message):
    import torch
    from stable_baselines3 import PPO

    real = PPO.train
    updates = []

    def corrupting_train(self):
        real(self)
        updates.append(self.num_timesteps)
        if len(updates) == after_update:
            with torch.no_grad():
                self.policy.get_submodule(layer).weight.fill_(float("nan"))

    monkeypatch.setattr(PPO, "train", corrupting_train)
    with pytest.raises(TrainingDiverged, match=message) as info:
        train(_config(), log=lambda *a: None)
    assert "\n" not in str(info.value)
    assert str(info.value).endswith("(the update's scales are SB3's defaults)")
    assert len(updates) == after_update  # stopped before another update
