"""Arm3DOF-v0 with ``plants``: a seeded arm per reset (the Monte Carlo's distribution), and train-rl --plants."""

from __future__ import annotations

import copy
import json
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import arm3dof  # noqa: F401  (registers Arm3DOF-v0)
from arm3dof.envs import Arm3DOFEnv, Arm3DOFVectorEnv, FeedbackLinearizationWrapper
from arm3dof.model import ThesisModel
from arm3dof.model.disturbance import BandLimitedWhiteNoise, Disturbance, PayloadPulse
from arm3dof.model.plant_distribution import PlantDistribution
from arm3dof.robust import draw_plants

ENV_ID = "Arm3DOF-v0"
SPREADS = {"mass_spread": 0.3, "friction_spread": 0.5}
#: the robustness study's setting: the thesis step, pulse and noise, 10 s
STUDY = {"plants": SPREADS, "disturbance": "both", "episode_seconds": 10.0}


def _factors(env: gym.Env, seed: int, resets: int) -> np.ndarray:
    rows = [env.reset(seed=seed)[1]["plant"]]
    rows += [env.reset()[1]["plant"] for _ in range(resets - 1)]
    return np.array(rows)


def test_same_seed_same_plants_and_every_reset_a_new_one():
    a = _factors(gym.make(ENV_ID, **STUDY), seed=4, resets=6)
    b = _factors(gym.make(ENV_ID, **STUDY), seed=4, resets=6)
    assert np.array_equal(a, b)
    assert len({row.tobytes() for row in a}) == 6  # every reset draws a new arm
    assert not np.array_equal(a, _factors(gym.make(ENV_ID, **STUDY), seed=5, resets=6))
    assert np.all((a[:, :4] >= 0.7) & (a[:, :4] <= 1.3)) and np.all((a[:, 4:] >= 0.5) & (a[:, 4:] <= 1.5))


@pytest.mark.parametrize("seed", [0, 2022])
def test_a_reset_is_the_monte_carlos_plant(seed):
    """Reset with seed s: the factors, parameters and disturbance table of draw_plants(1, s)."""
    env = gym.make(ENV_ID, **STUDY)
    _, info = env.reset(seed=seed)
    sample = draw_plants(1, seed, **SPREADS)
    base = env.unwrapped
    assert np.array_equal(info["plant"], sample.draws[0])
    assert base.plant.params == sample.plants[0].params and base.model.params == ThesisModel().params
    assert np.array_equal(base._dist, sample.tables[0])


def test_the_drawn_arm_is_the_one_stepped():
    """A randomized episode equals a nominal environment built with the drawn arm and pulse."""
    env = gym.make(ENV_ID, plants=PlantDistribution(0.2, 0.4), disturbance="payload", episode_seconds=6.0)
    _, info = env.reset(seed=8)
    factor = info["plant"][3]
    pulse = Disturbance(payload=PayloadPulse(amplitude=(8.0 * factor,) * 3))
    fixed = gym.make(ENV_ID, model=env.unwrapped.plant, disturbance=pulse, episode_seconds=6.0)
    fixed.reset(seed=8)
    actions = np.random.default_rng(3).uniform(-1, 1, (600, 3))
    for a in actions:
        x, rx, *_, ix = env.step(a)
        y, ry, *_, iy = fixed.step(a)
        assert np.array_equal(x, y) and rx == ry and np.array_equal(ix["disturbance"], iy["disturbance"])
    assert abs(factor - 1) > 0.01  # the pulse really was rescaled (8 N m x factor at 5.2 s)


def test_feedback_linearization_keeps_the_nominal_model_and_steps_the_drawn_arm():
    kwargs = {"plants": SPREADS, "disturbance": "noise", "episode_seconds": 1.0}
    chi = gym.make(ENV_ID, action="chi", **kwargs)
    wrapped = FeedbackLinearizationWrapper(gym.make(ENV_ID, **kwargs))
    chi.reset(seed=1)
    wrapped.reset(seed=1)
    assert chi.unwrapped.nominal_model is chi.unwrapped.model and wrapped.nominal_model is wrapped.unwrapped.model
    for _ in range(2):  # the second episode has another arm: the wrapper must follow it
        for a in np.random.default_rng(0).uniform(-1, 1, (100, 3)):
            x, rx, *_ = chi.step(a)
            y, ry, *_ = wrapped.step(a)
            assert np.array_equal(x, y) and rx == ry
        chi.reset()
        wrapped.reset()
    # with the arm mismatched, chi = 0 does not hold it at rest (nominal FL, drawn plant)
    obs, *_ = chi.step(np.zeros(3))
    assert np.any(obs[:6] != 0.0)


class _Strict(warnings.catch_warnings):
    def __enter__(self):
        super().__enter__()
        warnings.simplefilter("error")


@pytest.mark.parametrize("kwargs", [STUDY, {**STUDY, "reference": "random", "action": "chi"}])
def test_check_env_passes_with_plants(kwargs):
    from stable_baselines3.common.env_checker import check_env

    with _Strict():
        gym_check_env(gym.make(ENV_ID, **kwargs).unwrapped, skip_render_check=True)
        check_env(gym.make(ENV_ID, **kwargs), warn=True)


def test_pickle_and_copy_keep_the_distribution_and_the_generator():
    env = Arm3DOFEnv(**STUDY)
    env.reset(seed=3)
    for other in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        assert other.plants == env.plants
        assert np.array_equal(other.reset()[1]["plant"], copy.deepcopy(env).reset()[1]["plant"])


@pytest.mark.parametrize(
    ("plants", "error", "match"),
    [
        ({"mass_spread": 1.0}, ValueError, r"mass_spread must be in \[0, 1\), got 1.0"),
        ({"friction_spread": -0.1}, ValueError, r"friction_spread must be in \[0, 1\)"),
        ({"mass_spread": float("nan")}, ValueError, "mass_spread"),
        ({"mass_spread": True}, ValueError, "mass_spread must be a number"),
        ({"mass_spread": "x"}, ValueError, "mass_spread must be a number"),
        ({"mass": 0.3}, ValueError, r"unknown plant distribution key\(s\) \['mass'\]"),
        ("wide", TypeError, "plants must be a PlantDistribution"),
        (0.3, TypeError, "plants must be a PlantDistribution"),
    ],
)
def test_bad_distributions_are_refused_at_construction(plants, error, match):
    with pytest.raises(error, match=match):
        gym.make(ENV_ID, plants=plants)


def test_no_plants_changes_nothing():
    """Without plants the reset info and the episode are as before (the nominal arm each time)."""
    env = gym.make(ENV_ID, disturbance="noise", episode_seconds=1.0)
    _, info = env.reset(seed=0)
    assert set(info) == {"time", "ee_position"} and env.unwrapped.plant is env.unwrapped.model


@pytest.mark.parametrize("parallel", [False, True])
def test_native_vector_env_draws_the_same_plants_as_single_envs(parallel):
    kwargs = {"plants": SPREADS, "disturbance": "noise", "reference": "random", "episode_seconds": 0.2}
    n = 3
    native = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", parallel=parallel, **kwargs)
    sync = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", **kwargs)
    assert isinstance(native.unwrapped, Arm3DOFVectorEnv)
    obs_n, info_n = native.reset(seed=30)
    obs_s, info_s = sync.reset(seed=30)
    assert np.array_equal(obs_n, obs_s) and np.array_equal(info_n["plant"], info_s["plant"])
    assert len({row.tobytes() for row in info_n["plant"]}) == n
    rng = np.random.default_rng(0)
    for _ in range(45):  # two autoresets each: a new arm per sub-environment and episode
        a = rng.uniform(-1, 1, (n, 3))
        on, rn, tn, un, _ = native.step(a)
        os_, rs, ts, us, _ = sync.step(a)
        assert np.array_equal(on, os_) and np.array_equal(rn, rs) and np.array_equal(tn | un, ts | us)
    rows = [env.plant.params for env in native.unwrapped.envs]
    assert rows == [env.unwrapped.plant.params for env in sync.unwrapped.envs]
    assert rows != [env.plant.params for env in Arm3DOFVectorEnv(n, **kwargs).envs]  # not the first arms any more


# -- train-rl --plants ----------------------------------------------------------------------


def test_train_rl_plants_end_to_end(tmp_path, capsys):
    from arm3dof.agents.policy import load_policy
    from arm3dof.commands.train_rl import argv_from_config, build_parser, main

    out = tmp_path / "ppo"
    argv = ["--plants", "--mass-spread", "0.2", "--timesteps", "256", "--n-envs", "2", "--eval-episodes", "0"]
    argv += ["--config", str(tmp_path / "ppo.yml"), "--quiet", "--out", str(out)]
    (tmp_path / "ppo.yml").write_text(
        "Arm3DOF-v0:\n  policy: 'MlpPolicy'\n  n_steps: 64\n  batch_size: 64\n  n_epochs: 1\n"
        '  policy_kwargs: "dict(net_arch=[8])"\n'
    )
    assert main(argv) == 0
    config = json.loads((out / "config.json").read_text())
    env_kwargs = config["env_kwargs"]
    # the distribution is plain data in config.json, with the study's disturbance and 10 s episodes
    assert env_kwargs["plants"] == {"mass_spread": 0.2, "friction_spread": 0.5}
    assert env_kwargs["disturbance"] == "both" and env_kwargs["episode_seconds"] == 10.0
    assert config["max_episode_steps"] == 1000
    policy = load_policy(out)  # evaluated on the nominal arm, as every policy
    assert policy.control_period == 0.01
    # and a retrain from config.json asks for the same distribution
    rebuilt = build_parser().parse_args(
        argv_from_config({**config, "hyperparams_file": "arm3dof/agents/hyperparams/ppo.yml"}, out)
    )
    assert rebuilt.plants and rebuilt.mass_spread == 0.2 and rebuilt.friction_spread == 0.5


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_train_rl_plants_native_vec_env_trains_the_same_agent_as_dummy(tmp_path, algo):
    """--plants --vec-env native: each row steps its own drawn arm, so the agent is DummyVecEnv's bit for bit.

    The shipped randomized runs trained with ``--vec-env native``; ``argv_from_config`` (``report
    --retrain``) rebuilds them without it. 0.4 s episodes (noise only: the pulse needs 5.5 s) make
    the tiny runs cross several resets, each drawing a new arm per sub-environment.
    """
    from arm3dof.commands.train_rl import main

    (tmp_path / "tiny.yml").write_text(
        "Arm3DOF-v0:\n  policy: 'MlpPolicy'\n  normalize: \"{'norm_obs': True, 'norm_reward': False}\"\n"
        + ("  n_steps: 64\n  batch_size: 64\n  n_epochs: 1\n" if algo == "ppo" else "  learning_starts: 50\n")
        + '  policy_kwargs: "dict(net_arch=[8])"\n'
    )
    argv = ["--algo", algo, "--plants", "--disturbance", "noise", "--episode-seconds", "0.4", "--action", "fl"]
    argv += ["--timesteps", "256", "--n-envs", "2", "--eval-episodes", "0", "--seed", "5", "--quiet"]
    argv += ["--config", str(tmp_path / "tiny.yml")]

    def run(name: str, *extra: str) -> tuple[dict, str]:
        assert main([*argv, *extra, "--out", str(tmp_path / name)]) == 0
        record = json.loads((tmp_path / name / "training.json").read_text())
        return record, (tmp_path / name / "training_curve.csv").read_text()

    (dummy, dummy_curve), (native, native_curve) = run("dummy"), run("native", "--vec-env", "native")
    assert native["parameters_sha256"] == dummy["parameters_sha256"]
    assert native["normalization_sha256"] == dummy["normalization_sha256"]
    assert len(dummy_curve.split()) > 5 and native_curve == dummy_curve  # several episodes, several arms
    # and the arms were drawn: the same seed on the nominal arm trains another agent
    nominal = ["--disturbance", "noise", "--episode-seconds", "0.4", "--action", "fl", "--algo", algo]
    nominal += ["--timesteps", "256", "--n-envs", "2", "--eval-episodes", "0", "--seed", "5", "--quiet"]
    nominal += ["--config", str(tmp_path / "tiny.yml"), "--vec-env", "native", "--out", str(tmp_path / "nominal")]
    assert main(nominal) == 0
    other = json.loads((tmp_path / "nominal" / "training.json").read_text())
    assert other["parameters_sha256"] != native["parameters_sha256"]


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--plants", "--mass-spread", "1"], r"--mass-spread: must be in \[0, 1\)"),
        (["--plants", "--friction-spread", "-0.5"], r"--friction-spread: must be in \[0, 1\)"),
        (["--plants", "--mass-spread", "nan"], "--mass-spread"),
        (["--mass-spread", "0.2"], "--mass-spread needs --plants"),
        (["--plants", "--episode-seconds", "5"], "payload pulse"),
    ],
)
def test_train_rl_plants_bad_input_exits_2_before_any_work(tmp_path, capsys, argv, match):
    from arm3dof.commands.train_rl import main

    out = tmp_path / "never"
    assert main([*argv, "--timesteps", "64", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("arm3dof train-rl") and "\n" not in err
    assert __import__("re").search(match, err), err
    assert not out.exists()


def test_noise_is_still_the_thesis_noise():
    """The randomized env changes the arm and the pulse, not the noise's statistics."""
    env = Arm3DOFEnv(plants=SPREADS, disturbance="noise", episode_seconds=10.0)
    env.reset(seed=1)
    assert env._dist.std() == pytest.approx(BandLimitedWhiteNoise().std, rel=0.02)


def test_the_packaged_randomized_sac_file_is_sac_yml_with_fewer_gradient_steps():
    """sac_plants.yml is sac.yml with a quarter of the gradient steps per environment step."""
    from arm3dof.agents.config import HYPERPARAMS_DIR, build_algo_kwargs, load_hyperparams
    from arm3dof.commands.train_rl import _config_from_args, build_parser

    plants = load_hyperparams(HYPERPARAMS_DIR / "sac_plants.yml")
    base = load_hyperparams(HYPERPARAMS_DIR / "sac.yml")
    kwargs = build_algo_kwargs("sac", plants)
    assert kwargs["gradient_steps"] / kwargs["train_freq"] == 0.25
    changed = {k for k in set(plants) | set(base) if plants.get(k) != base.get(k)}
    assert changed == {"n_timesteps", "gradient_steps"}
    args = build_parser().parse_args(["--algo", "sac", "--plants", "--config", str(HYPERPARAMS_DIR / "sac_plants.yml")])
    config = _config_from_args(args)
    assert config.hyperparams_file == "arm3dof/agents/hyperparams/sac_plants.yml"
    assert config.env_kwargs["plants"] == {"mass_spread": 0.3, "friction_spread": 0.5}


def test_rl_zoo3_takes_the_distribution_from_its_yaml(tmp_path):
    """plants is plain data: rl-zoo3's env_kwargs in a YAML file reach the environment as a mapping."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("rl_zoo3")
    conf = tmp_path / "ppo.yml"
    conf.write_text(
        "Arm3DOF-v0:\n  n_timesteps: 1000\n  policy: 'MlpPolicy'\n  n_envs: 1\n  n_steps: 500\n  batch_size: 100\n"
        '  n_epochs: 1\n  policy_kwargs: "dict(net_arch=[8])"\n'
        "  env_kwargs:\n    plants: {mass_spread: 0.2, friction_spread: 0.4}\n"
        "    disturbance: both\n    episode_seconds: 10.0\n"
    )
    cmd = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV_ID, "--gym-packages", "arm3dof",
        "--conf-file", str(conf), "-f", str(tmp_path / "logs"), "--seed", "0", "--vec-env", "dummy",
        "--eval-freq", "-1", "--log-interval", "-1",
    ]  # fmt: skip
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "'plants': {'mass_spread': 0.2, 'friction_spread': 0.4}" in proc.stdout
    assert (tmp_path / "logs" / "ppo" / f"{ENV_ID}_1" / f"{ENV_ID}.zip").is_file()
