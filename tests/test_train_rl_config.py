"""Issue 33 class 7: ``train-rl --config`` is validated by one schema before training, like its flags.

Every case exits 2 with one line naming the file before any environment is built or any
step trained; before, each failed later (a torch or SB3 traceback, a MemoryError, a
RecursionError) or trained into NaN.
"""

from __future__ import annotations

import pytest

from arm3dof.agents import config as C

BASE = """Arm3DOF-v0:
  n_timesteps: 1000
  policy: 'MlpPolicy'
  n_envs: 1
"""


def _run(tmp_path, monkeypatch, text: str, *flags: str):
    from arm3dof.commands import train_rl

    path = tmp_path / "ppo.yml"
    path.write_text(text)
    monkeypatch.setattr(train_rl, "check_env", lambda *a, **k: pytest.fail("an environment was built"))
    return train_rl.main(["--algo", "ppo", "--config", str(path), "--out", str(tmp_path / "o"), *flags])


@pytest.mark.parametrize(
    "extra, match",
    [
        ("  policy_kwargs: &a {net_arch: [64]}\n  other: *a\n", "YAML alias"),
        ("  policy_kwargs: " + "[" * 20_000 + "]" * 20_000 + "\n", "nested deeper"),
        ("  policy: 'CnnPolicy'\n", "policy must be one of"),
        ('  policy_kwargs: "dict(net_arch=[60000, 60000])"\n', "net_arch"),
        ('  policy_kwargs: "dict(net_arch=[-5])"\n', "net_arch"),
        ('  policy_kwargs: "dict(net_arch=[0])"\n', "net_arch"),
        ("  normalize: \"{'norm_obs': True, 'clip_obs': -1}\"\n", "clip_obs"),
        ("  normalize: \"{'norm_obs': True, 'epsilon': 0}\"\n", "epsilon"),
        ("  learning_rate: !!float 1e30\n", "learning_rate"),
        ("  ent_coef: .nan\n", "ent_coef"),
        ("  vf_coef: .inf\n", "vf_coef"),
    ],
)
def test_config_values_are_refused_before_training(tmp_path, monkeypatch, capsys, extra, match):
    text = BASE.replace("  policy: 'MlpPolicy'\n", "") if "policy:" in extra else BASE
    assert _run(tmp_path, monkeypatch, text + extra) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err and "ppo.yml" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "flags, match",
    [
        (("--timesteps", "1" + "0" * 30), "at most"),
        (("--threads", "100000"), "--threads must be at most"),
        (("--eval-episodes", "100000000"), "--eval-episodes must be at most"),
    ],
)
def test_flags_have_limits(tmp_path, monkeypatch, capsys, flags, match):
    assert _run(tmp_path, monkeypatch, BASE, *flags) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err


def test_an_oversized_config_is_not_read(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(C, "MAX_CONFIG_BYTES", 100)
    assert _run(tmp_path, monkeypatch, BASE + "#" * 200 + "\n") == 2
    assert "over 100 bytes" in capsys.readouterr().err


def test_the_shipped_files_pass(tmp_path):
    for algo in ("ppo", "sac", "td3"):
        hyper = C.load_hyperparams(C.default_hyperparams_path(algo))
        C.build_algo_kwargs(algo, hyper)


@pytest.mark.parametrize(
    "flags, match",
    [(("--episode-seconds", "1e308"), "--episode-seconds"), (("--reward", "effort=1e308"), "at most 1e+06")],
)
def test_env_flags_that_cannot_be_finite(tmp_path, capsys, flags, match):
    from arm3dof.commands import train_rl

    out = tmp_path / "o"
    assert train_rl.main(["--algo", "ppo", "--timesteps", "100", "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err
    assert not out.exists()
