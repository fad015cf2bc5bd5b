"""RL baseline: train-rl / evaluate commands, hyperparameter files, the policy adapter."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym

import arm3dof  # noqa: F401
from arm3dof.agents import TrackingObservation, load_hyperparams, load_policy, tracking_features
from arm3dof.agents.config import (
    ALGOS,
    HYPERPARAMS_DIR,
    build_algo_kwargs,
    parse_normalize,
    parse_policy_kwargs,
    parse_schedule,
)
from arm3dof.agents.train import DEFAULT_REWARD
from arm3dof.commands import evaluate as evaluate_cmd
from arm3dof.commands import train_rl as train_cmd
from arm3dof.experiments import run_experiment
from arm3dof.metrics import JOINT_KEYS, TORQUE_KEYS, compute_metrics

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "reports" / "rl"

TINY = {
    "ppo": """
Arm3DOF-v0:
  n_timesteps: 256
  policy: 'MlpPolicy'
  n_envs: 2
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_steps: 64
  batch_size: 64
  n_epochs: 2
  learning_rate: lin_3e-4
  policy_kwargs: "dict(net_arch=[16], activation_fn=nn.Tanh)"
""",
    "sac": """
Arm3DOF-v0:
  n_timesteps: 200
  policy: 'MlpPolicy'
  normalize: true
  learning_starts: 100
  batch_size: 32
  train_freq: [1, "step"]
  policy_kwargs: "dict(net_arch=[16])"
""",
    "td3": """
Arm3DOF-v0:
  n_timesteps: 200
  policy: 'MlpPolicy'
  learning_starts: 100
  batch_size: 32
  noise_type: 'normal'
  noise_std: 0.2
  policy_kwargs: "dict(net_arch=[16])"
""",
}


def _tiny_config(tmp_path: Path, algo: str = "ppo") -> Path:
    path = tmp_path / f"{algo}.yml"
    path.write_text(TINY[algo])
    return path


def _train(tmp_path: Path, name: str, *extra: str, algo: str = "ppo") -> Path:
    out = tmp_path / name
    argv = ["--algo", algo, "--config", str(_tiny_config(tmp_path, algo)), "--out", str(out), "--quiet"]
    argv += ["--eval-episodes", "1", "--eval-freq", "128", *extra]
    assert train_cmd.main(argv) == 0
    return out


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory) -> Path:
    return _train(tmp_path_factory.mktemp("rl"), "ppo", "--seed", "3")


def test_short_run_prints_no_nan_and_its_bar_stops_at_the_request(tmp_path, capsys, monkeypatch):
    # PPO collects whole rollouts (2 envs x 64 steps): 200 requested steps run 256, and no
    # 500-step episode finishes, so there is no training return to print yet.
    import sys

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)  # the progress bar is drawn on a terminal only
    argv = ["--config", str(_tiny_config(tmp_path)), "--timesteps", "200", "--out", str(tmp_path / "run")]
    assert train_cmd.main([*argv, "--eval-episodes", "0", "--eval-freq", "128"]) == 0
    captured = capsys.readouterr()
    printed = captured.out.replace(str(tmp_path), "TMP")  # the test's folder name has "nan" in it
    assert "nan" not in printed.lower() and "return         -" in printed, printed
    assert "200/200" in captured.err and "256/200" not in captured.err, captured.err
    assert "done: 256 steps" in captured.out


def test_environment_default_reward_is_the_one_train_rl_uses():
    from dataclasses import asdict

    from arm3dof.envs import RewardWeights

    env = gym.make("Arm3DOF-v0")
    assert env.unwrapped.reward_weights == RewardWeights()
    assert asdict(RewardWeights()) == {**asdict(RewardWeights()), **DEFAULT_REWARD}  # same weights where given
    assert RewardWeights(**DEFAULT_REWARD) == RewardWeights()  # and nothing else differs (termination 10)


# --------------------------------------------------------------------------- config files


def test_shipped_hyperparameter_files_build_for_their_algorithm():
    for algo in ALGOS:
        section = load_hyperparams(HYPERPARAMS_DIR / f"{algo}.yml")
        assert section["policy"] == "MlpPolicy"
        kwargs = build_algo_kwargs(algo, section)
        assert "n_timesteps" not in kwargs and "normalize" not in kwargs


def test_rl_zoo_string_values_are_parsed_without_eval():
    kw = parse_policy_kwargs("dict(net_arch=dict(pi=[64], vf=[32]), log_std_init=-1, activation_fn=nn.ReLU)")
    assert kw == {"net_arch": {"pi": [64], "vf": [32]}, "log_std_init": -1, "activation_fn": "nn.ReLU"}
    assert parse_normalize("{'norm_obs': True, 'norm_reward': False}") == {"norm_obs": True, "norm_reward": False}
    assert parse_normalize(True) == {"norm_obs": True, "norm_reward": False}
    assert parse_normalize(False) is None
    schedule = parse_schedule("lin_1e-3")
    assert schedule(1.0) == pytest.approx(1e-3) and schedule(0.25) == pytest.approx(2.5e-4)
    with pytest.raises(ValueError, match="only dict"):
        parse_policy_kwargs("__import__('os').system('true')")
    with pytest.raises(ValueError, match="unknown activation"):
        parse_policy_kwargs("dict(activation_fn=nn.Linear)")
    with pytest.raises(ValueError, match="positive"):
        parse_schedule("lin_-1")


def test_unknown_hyperparameter_and_missing_section_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="unknown hyperparameter 'learnig_rate' for PPO"):
        build_algo_kwargs("ppo", {"policy": "MlpPolicy", "learnig_rate": 1e-3})
    path = tmp_path / "other.yml"
    path.write_text("Pendulum-v1:\n  policy: MlpPolicy\n")
    with pytest.raises(ValueError, match="has no section 'Arm3DOF-v0'"):
        load_hyperparams(path)
    path.write_text("Arm3DOF-v0:\n  frame_stack: 4\n")
    with pytest.raises(ValueError, match="frame_stack"):
        load_hyperparams(path)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--algo", "dqn"], "invalid choice: 'dqn'"),
        (["--timesteps", "0"], "must be a positive integer"),
        (["--timesteps", "-100"], "must be a positive integer"),
        (["--timesteps", "ten"], "not an integer"),
        (["--reward", "tracking"], "expected NAME=VALUE"),
        (["--reward", "bogus=1"], "unknown reward weight"),
        (["--chi-limit", "50"], "applies to --action fl only"),
        (["--control-period", "0.0015"], "whole number"),
        (["--episode-seconds", "5.005"], "whole number"),
        (["--config", "/nonexistent/ppo.yml"], "does not exist"),
    ],
)
def test_train_bad_input_exits_2_with_one_line(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    # A tiny budget first, so that input the command wrongly accepted costs seconds, not minutes.
    tiny = ["--config", str(_tiny_config(tmp_path)), "--eval-episodes", "0"]
    assert train_cmd.main([*tiny, *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and err.startswith("arm3dof train-rl")
    assert not out.exists()


def test_evaluate_bad_input_exits_2_with_one_line(tmp_path, tiny_policy, capsys):
    cases = [
        (["--policy", str(tmp_path / "missing")], "does not exist"),
        (["--policy", str(tmp_path)], "has no config.json"),
        (["--policy", str(tiny_policy), "--experiment", "spin"], "invalid choice: 'spin'"),
        (["--policy", str(tiny_policy), "--dt", "0.003"], "must divide the policy's control period"),
    ]
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.json").write_text((tiny_policy / "config.json").read_text())
    cases.append((["--policy", str(broken)], "has no policy.npz"))
    for argv, message in cases:
        assert evaluate_cmd.main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, (argv, err)


# --------------------------------------------------------------------------- train + evaluate


def test_tiny_train_writes_every_output(tiny_policy):
    names = {p.name for p in tiny_policy.iterdir()}
    expected = {"policy.npz", "model.zip", "vecnormalize.pkl", "config.json", "training_curve.csv", "evaluations.csv"}
    assert expected | {"training_curve.png", "training.json"} <= names
    config = json.loads((tiny_policy / "config.json").read_text())
    assert config["algo"] == "ppo" and config["seed"] == 3 and config["timesteps"] == 256
    assert config["env_kwargs"]["reward_weights"] == DEFAULT_REWARD
    assert config["hyperparams"]["n_steps"] == 64 and config["normalize"]["norm_obs"] is True
    assert config["command"].startswith("arm3dof train-rl --algo ppo")
    summary = json.loads((tiny_policy / "training.json").read_text())
    assert summary["timesteps"] == 256 and len(summary["parameters_sha256"]) == 64
    header = (tiny_policy / "evaluations.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["timesteps", "step_iae"]
    assert (tiny_policy / "training_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_evaluate_prints_simulate_metrics_for_each_experiment(tiny_policy, capsys, tmp_path):
    out = tmp_path / "eval"
    argv = ["--policy", str(tiny_policy), "--experiment", "step", "sine", "--json", "--out", str(out)]
    assert evaluate_cmd.main(argv) in (0, 1)
    doc = json.loads(capsys.readouterr().out)
    assert list(doc) == ["sine", "step"]  # sorted keys
    for m in doc.values():
        assert set(JOINT_KEYS) <= set(m["joints"][0]) and len(m["joints"]) == 3
        assert set(TORQUE_KEYS) <= set(m["torque"])
        assert {"iae", "chi_start", "saturated_fraction", "run"} <= set(m)
        assert m["run"]["controller"]["kind"] == "rl"
    assert doc["step"]["run"]["seconds"] == 5.0 and doc["sine"]["run"]["seconds"] == 10.0
    assert json.loads((out / "metrics.json").read_text()) == doc
    assert (out / "step_joints.png").is_file()

    # The adapter runs through the same experiment code as the classical controllers.
    result = run_experiment(load_policy(tiny_policy), "step")
    assert compute_metrics(result)["iae"] == doc["step"]["iae"]


def test_same_seed_gives_identical_parameters(tmp_path, tiny_policy):
    again = _train(tmp_path, "again", "--seed", "3")
    other = _train(tmp_path, "other", "--seed", "4")

    def sha(d: Path) -> tuple[str, str]:
        s = json.loads((d / "training.json").read_text())
        return s["parameters_sha256"], s["normalization_sha256"]

    assert sha(again) == sha(tiny_policy)
    assert sha(other)[0] != sha(tiny_policy)[0]
    assert (again / "training_curve.csv").read_text() == (tiny_policy / "training_curve.csv").read_text()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_native_vec_env_trains_the_same_parameters_as_dummy_vec_env(algo, tmp_path):
    # Same observations, rewards and resets for the same seed, so the same agent bit for bit;
    # 0.4 s episodes (40 steps) make the tiny runs cross several automatic resets.
    short = ("--eval-episodes", "0", "--episode-seconds", "0.4")
    dummy = _train(tmp_path, "dummy", *short, algo=algo)
    native = _train(tmp_path, "native", *short, "--vec-env", "native", algo=algo)

    def sha(d: Path) -> tuple[str, str]:
        s = json.loads((d / "training.json").read_text())
        return s["parameters_sha256"], s["normalization_sha256"]

    assert sha(native) == sha(dummy)
    assert len((dummy / "training_curve.csv").read_text().split()) > 3  # several episodes ended
    assert (native / "training_curve.csv").read_text() == (dummy / "training_curve.csv").read_text()


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_off_policy_algorithms_train_and_load(algo, tmp_path):
    out = _train(tmp_path, algo, "--eval-episodes", "0", algo=algo)
    policy = load_policy(out)
    tau = policy(0.0, np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0]), np.zeros(3))
    assert tau.shape == (3,) and np.all(np.abs(tau) <= 40.0)
    assert (out / "vecnormalize.pkl").is_file() == (algo == "sac")


@pytest.mark.parametrize("action", ["torque", "fl"])
def test_policy_through_simulate_matches_the_environment(action, tmp_path, tiny_policy):
    """The adapter rebuilds the agent's input and torque exactly: same trajectory as gym fed the
    environment's own observations."""
    directory = tiny_policy if action == "torque" else _train(tmp_path, "fl", "--action", "fl", "--eval-episodes", "0")
    policy = load_policy(directory)
    config = json.loads((directory / "config.json").read_text())
    for reference in ("step", "sine"):
        kw = {**config["env_kwargs"], "reference": reference}
        env = TrackingObservation(gym.make("Arm3DOF-v0", **kw))
        obs, _ = env.reset(seed=0)
        q = []
        for _ in range(500):
            action_ = policy.act(policy.network.normalize_obs(obs))
            obs, _, terminated, truncated, _ = env.step(action_)
            q.append(env.unwrapped.q)
            if terminated or truncated:
                break
        result = run_experiment(policy, reference, plant=kw["model"], seconds=5.0)
        np.testing.assert_array_equal(np.array(q), result.q[10::10][: len(q)])


def test_tracking_features_are_a_bijection_for_steps():
    obs = np.array([0.1, -0.2, 0.3, 1.0, -2.0, 0.5, 1.5, -0.5, -0.7, 0.0, 0.0, 0.0], np.float32)
    f = tracking_features(obs)
    assert f.dtype == np.float32
    np.testing.assert_allclose(f, [1.4, -0.3, -1.0, -1.0, 2.0, -0.5, 0.1, -0.2, 0.3], rtol=1e-6)
    env = TrackingObservation(gym.make("Arm3DOF-v0"))
    first, _ = env.reset(seed=0)
    assert env.observation_space.contains(first)


# --------------------------------------------------------------------------- shipped baseline


def _shipped_dirs() -> list[Path]:
    return sorted(p.parent for p in SHIPPED.glob("*/model.zip"))


def test_a_baseline_is_shipped_small():
    dirs = _shipped_dirs()
    assert dirs, "no trained policy under reports/rl/"
    total = sum(f.stat().st_size for f in SHIPPED.rglob("*") if f.is_file())
    assert total <= 5 * 2**20


@pytest.mark.parametrize("directory", _shipped_dirs(), ids=lambda p: p.name)
def test_shipped_policy_reproduces_its_committed_metrics(directory, capsys):
    """Exact comparison: the evaluation is our own compiled float64 code, machine-independent
    (tests/test_reproducibility.py checks that against a generic-CPU build)."""
    committed = json.loads((directory / "metrics.json").read_text())
    assert evaluate_cmd.main(["--policy", str(directory), "--experiment", *committed, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc.keys() == committed.keys()
    for name in doc:
        assert doc[name]["run"] == committed[name]["run"]
        for key in ("iae", "ise", "final_error", "saturated_fraction", "chi_start"):
            assert doc[name][key] == committed[name][key], (name, key)
        assert doc[name]["torque"] == committed[name]["torque"], name
    step = doc["step"]
    # The target: the thesis step, deterministic, final error <= 0.05 rad per joint,
    # applied torque within the 40 N m limit.
    assert all(abs(e) <= 0.05 for e in step["final_error"])
    assert all(abs(t) <= step["torque_limit"] for k in ("min", "max") for t in step["torque"][k])
    assert not step["diverged"] and math.isfinite(step["iae"])


# --------------------------------------------------------------------------- compiled policy vs torch


def _torch_actions(directory: Path, q, qd, r, rd) -> np.ndarray:
    """SB3's own deterministic predict on the environment's observation (trusted test files)."""
    from arm3dof.agents.policy import _load_sb3

    config = json.loads((directory / "config.json").read_text())
    model, normalizer = _load_sb3(config["algo"], directory, bool(config["normalize"]))
    qa, va = config["env_bounds"]
    raw = np.concatenate([np.clip(q, -qa, qa), np.clip(qd, -va, va), r, rd], axis=1).astype(np.float32)
    obs = tracking_features(raw) if config["observation"] == "tracking" else raw
    if normalizer is not None:
        obs = normalizer.normalize_obs(obs)
    return model.predict(obs, deterministic=True)[0]


def _random_states(n: int = 2000, seed: int = 0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-2.5, 2.5, (n, 3))
    qd = rng.uniform(-20.0, 20.0, (n, 3))
    r = rng.uniform(-2.0, 2.0, (n, 3))
    rd = rng.uniform(-1.0, 1.0, (n, 3))
    return q, qd, r, rd


def _check_against_torch(directory: Path) -> None:
    policy = load_policy(directory)
    q, qd, r, rd = _random_states()
    ours = policy.act(policy.observe(q, qd, r, rd))
    np.testing.assert_allclose(ours, _torch_actions(directory, q, qd, r, rd), rtol=0, atol=1e-5)
    # The per-sample compiled law (what simulate calls) gives exactly the batch path's torque.
    for i in range(50):
        tau = policy(0.0, q[i], qd[i], r[i], rd[i])
        np.testing.assert_array_equal(tau, policy.torque(ours[i], q[i], qd[i]))
        np.testing.assert_array_equal(policy.last_action, ours[i])


@pytest.mark.parametrize("directory", _shipped_dirs(), ids=lambda p: p.name)
def test_compiled_shipped_policy_matches_torch_predict(directory):
    _check_against_torch(directory)


@pytest.mark.parametrize("algo", ALGOS)
def test_compiled_policy_matches_torch_predict_for_every_algorithm(algo, tmp_path, tiny_policy):
    directory = tiny_policy if algo == "ppo" else _train(tmp_path, algo, "--eval-episodes", "0", algo=algo)
    _check_against_torch(directory)
    # The FL action mode maps the same action through the nominal model.
    if algo == "ppo":
        _check_against_torch(_train(tmp_path, "fl", "--action", "fl", "--eval-episodes", "0"))


def test_evaluation_needs_neither_torch_nor_pickles(tmp_path):
    """evaluate reads policy.npz only: torch is never imported, SB3's pickles are never opened."""
    import subprocess
    import sys

    src = SHIPPED / "ppo_torque"
    d = tmp_path / "policy"
    d.mkdir()
    for name in ("config.json", "policy.npz", "metrics.json"):
        (d / name).write_bytes((src / name).read_bytes())
    code = (
        "import sys, json; from arm3dof.commands import evaluate;"
        f"rc = evaluate.main(['--policy', {str(d)!r}, '--experiment', 'step', '--json']);"
        "assert rc == 0, rc; assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout)["step"]["iae"] == json.loads((src / "metrics.json").read_text())["step"]["iae"]


def test_pickles_load_only_when_trusted(tmp_path, tiny_policy, capsys):
    d = tmp_path / "old"
    d.mkdir()
    for name in ("config.json", "model.zip", "vecnormalize.pkl"):
        (d / name).write_bytes((tiny_policy / name).read_bytes())
    assert evaluate_cmd.main(["--policy", str(d), "--experiment", "step"]) == 2
    err = capsys.readouterr().err
    assert "policy.npz" in err and "--trust-pickle" in err and len(err.strip().splitlines()) == 1
    assert evaluate_cmd.main(["--policy", str(d), "--experiment", "step", "--trust-pickle", "--json"]) == 0
    trusted = json.loads(capsys.readouterr().out)
    assert evaluate_cmd.main(["--policy", str(tiny_policy), "--experiment", "step", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["step"]["iae"] == trusted["step"]["iae"]


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda a: a.pop("layout"), "no 'layout'"),
        (lambda a: a.update(format=np.array("other")), "format"),
        (lambda a: a.update(params=a["params"][:-1]), "params has"),
        (lambda a: a.update(params=np.where(np.arange(a["params"].size) == 3, np.nan, a["params"])), "NaN"),
        (lambda a: a.update(layout=a["layout"] * 1000), "inputs"),
        (lambda a: a.update(obs_mean=np.zeros(4)), "obs_mean"),
        (lambda a: a.update(params=np.array([object()], dtype=object)), "not a readable policy file"),
    ],
)
def test_malformed_policy_files_are_rejected_with_a_clear_error(mutate, message, tmp_path, tiny_policy, capsys):
    from arm3dof.agents.network import PolicyNetwork

    with np.load(tiny_policy / "policy.npz", allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    mutate(arrays)
    d = tmp_path / "bad"
    d.mkdir()
    (d / "config.json").write_bytes((tiny_policy / "config.json").read_bytes())
    np.savez(d / "policy.npz", **arrays)  # object arrays are pickled by savez: load must refuse them
    with pytest.raises(ValueError, match=message):
        PolicyNetwork.load(d / "policy.npz")
    assert evaluate_cmd.main(["--policy", str(d), "--experiment", "step"]) == 2
    assert "policy.npz" in capsys.readouterr().err


# --------------------------------------------------------------------------- report --retrain


def test_retrain_rebuilds_the_command_from_validated_fields(tmp_path):
    """A planted ``command`` is never run: the arguments come from checked fields, --out inside the report."""
    from arm3dof.commands.train_rl import argv_from_config, build_parser

    config = json.loads((SHIPPED / "ppo_torque" / "config.json").read_text())
    config["command"] = "arm3dof train-rl --out /etc/evil; rm -rf /"
    argv = argv_from_config(config, tmp_path / "rl" / "ppo_torque")
    args = build_parser().parse_args(argv)
    assert args.out == str(tmp_path / "rl" / "ppo_torque") and args.algo == "ppo" and args.timesteps == 2_000_000
    assert not any("evil" in a or "rm " in a for a in argv)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("hyperparams_file", "/tmp/evil.yml", "hyperparams_file"),
        ("algo", "a2c; ls", "algo"),
        ("seed", "--out=/etc", "seed"),
        ("observation", ["tracking"], "observation"),
    ],
)
def test_report_retrain_rejects_a_planted_config_before_training(field, value, message, tmp_path, capsys):
    from arm3dof.commands import report as report_cmd

    out = tmp_path / "reports"
    for sub in ("ppo_torque", "ppo_fl_chi300"):
        (out / "rl" / sub).mkdir(parents=True)
        (out / "rl" / sub / "config.json").write_text((SHIPPED / sub / "config.json").read_text())
    config = json.loads((out / "rl" / "ppo_fl_chi300" / "config.json").read_text())
    config[field] = value
    (out / "rl" / "ppo_fl_chi300" / "config.json").write_text(json.dumps(config))
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert report_cmd.main(["--retrain", "--out", str(out), "--only", "index"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before  # nothing trained or written


def test_trusted_pickles_of_the_wrong_kind_exit_2(tmp_path, tiny_policy, capsys):
    """--trust-pickle still validates: a model.zip without SB3's data, a vecnormalize.pkl of another type."""
    import pickle
    import zipfile

    for broken in ("model", "normalizer"):
        d = tmp_path / broken
        d.mkdir()
        for name in ("config.json", "model.zip", "vecnormalize.pkl"):
            (d / name).write_bytes((tiny_policy / name).read_bytes())
        if broken == "model":
            with zipfile.ZipFile(d / "model.zip", "w") as z:
                z.writestr("policy.pth", b"")  # no 'data' entry
        else:
            (d / "vecnormalize.pkl").write_bytes(pickle.dumps([1, 2, 3]))
        assert evaluate_cmd.main(["--policy", str(d), "--experiment", "step", "--trust-pickle"]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and ("model.zip" in err or "vecnormalize.pkl" in err), err


def test_sampled_runs_record_the_synthetic_control_they_apply():
    """chi is recorded where it exists (FL policy: chi_limit * a, held per period) and NaN where it does not."""
    fl = load_policy(SHIPPED / "ppo_fl_chi300")
    res = run_experiment(fl, "step")
    assert np.all(np.isfinite(res.chi)) and np.all(np.abs(res.chi) <= fl.chi_limit)
    np.testing.assert_array_equal(res.chi[0], res.chi[9])  # held over the 10 ms control period
    assert not np.array_equal(res.chi[0], res.chi[10])
    torque = run_experiment(load_policy(SHIPPED / "ppo_torque"), "step")
    assert np.all(np.isnan(torque.chi)) and not torque.diverged
