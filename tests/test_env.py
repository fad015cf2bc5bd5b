"""Arm3DOF-v0: API conformance, determinism, action handling, physics, vector envs."""

from __future__ import annotations

import copy
import math
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import arm3dof
from arm3dof.envs import Arm3DOFEnv, Arm3DOFVectorEnv, FeedbackLinearizationWrapper, RewardWeights, SampledPolicy

ENV_ID = "Arm3DOF-v0"
TERMS = ("reward_tracking", "reward_tracking_abs", "reward_velocity", "reward_effort", "reward_termination")
# The one warning we allow: this test machine is headless, so render_mode="human" (which
# check_env exercises through the spec) cannot open a window and says so. The message is
# colourised by gymnasium.logger, hence the leading ".*".


class _Strict:
    """Turn every warning into an error, except the justified allow-list."""

    def __enter__(self):
        self._cm = warnings.catch_warnings()
        self._cm.__enter__()
        warnings.simplefilter("error")
        return self

    def __exit__(self, *exc):
        return self._cm.__exit__(*exc)


def _actions(n: int, seed: int, scale: float = 1.0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-scale, scale, (n, 3)).astype(np.float32)


def _same(a, b) -> bool:
    """Bit-identical transitions: arrays by bytes and dtype, floats by value, dicts by key."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


# -- registration -------------------------------------------------------------------


def test_registered_by_string_entry_points():
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "arm3dof.envs.arm:Arm3DOFEnv"
    assert spec.vector_entry_point == "arm3dof.envs.vector:Arm3DOFVectorEnv"
    assert spec.max_episode_steps is None  # the environment truncates itself after episode_seconds
    env = gym.make(ENV_ID)
    assert isinstance(env.unwrapped, Arm3DOFEnv)
    assert not isinstance(env, gym.wrappers.TimeLimit)


def test_spec_carries_the_episode_length_and_the_reward_threshold():
    from arm3dof.envs import REWARD_THRESHOLD

    assert gym.spec(ENV_ID).reward_threshold == REWARD_THRESHOLD
    for seconds, steps in ((5.0, 500), (10.0, 1000)):
        env = gym.make(ENV_ID, episode_seconds=seconds)
        assert env.spec.max_episode_steps == steps and env.spec.reward_threshold == REWARD_THRESHOLD
        timed = gym.wrappers.TimeAwareObservation(env)  # raised with max_episode_steps=None
        obs, _ = timed.reset(seed=0)
        assert obs.shape == (13,) and obs[-1] == 0
    assert gym.make(ENV_ID, max_episode_steps=30).spec.max_episode_steps == 30  # TimeLimit's wins
    assert Arm3DOFEnv().spec is None  # not made by gym.make: no spec, as any Gymnasium env


def test_reward_threshold_is_the_thesis_mpc_return():
    """The registered threshold is the thesis MPC law's return on the default episode, rounded down."""
    from arm3dof.envs import REWARD_THRESHOLD

    env = gym.make(ENV_ID, action="chi")
    obs, _ = env.reset(seed=0)
    omega0, xi = 7.5, 0.74  # the thesis's MPC (Tables 5.6-5.8)
    total, done = 0.0, False
    while not done:
        q, qd, r, rd = (obs[i : i + 3].astype(float) for i in (0, 3, 6, 9))
        chi = omega0**2 * (r - q) + 2 * xi * omega0 * (rd - qd)
        assert np.all(np.abs(chi) <= env.unwrapped.chi_limit)  # the law is applied unclipped
        obs, reward, terminated, truncated, _ = env.step(chi / env.unwrapped.chi_limit)
        total += reward
        done = terminated or truncated
    assert not terminated
    assert math.floor(total) == REWARD_THRESHOLD, total


def test_dt_is_the_control_step():
    env = gym.make(ENV_ID, control_period=0.02, integration_dt=2e-3).unwrapped
    assert (env.dt, env.integration_dt, env.n_sub) == (0.02, 2e-3, 10)
    assert env.metadata["render_fps"] == round(1 / env.dt)  # one frame per control step
    with pytest.raises(TypeError, match="dt"):
        Arm3DOFEnv(dt=1e-3)  # the old name of integration_dt is refused, not reinterpreted


def test_bare_id_needs_the_import_in_a_fresh_process():
    """Gymnasium 1.x loads no entry points: a fresh process knows only "arm3dof:Arm3DOF-v0"."""
    code = (
        "import gymnasium as gym\n"
        "try:\n"
        "    gym.make('Arm3DOF-v0')\n"
        "except gym.error.NameNotFound:\n"
        "    print('NameNotFound')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["NameNotFound"]


@pytest.mark.parametrize(
    ("kwargs", "steps"),
    [
        ({}, 500),
        ({"episode_seconds": 10.0}, 1000),
        ({"episode_seconds": 2.0, "control_period": 0.02}, 100),
        ({"episode_seconds": 10.0, "max_episode_steps": 30}, 30),
    ],
)
def test_episode_length_follows_episode_seconds(kwargs, steps):
    env = gym.make(ENV_ID, **kwargs)
    env.reset(seed=0)
    ends = [env.step(np.zeros(3, np.float32))[3] for _ in range(steps)]
    assert ends[-1] and not any(ends[:-1])


@pytest.mark.parametrize("seconds", [5.0, 5.2])
def test_payload_pulse_outside_the_episode_is_an_error(seconds):
    with pytest.raises(ValueError, match=rf"5 <= t < 5.5 s.*episode_seconds={seconds:g} s"):
        gym.make(ENV_ID, disturbance="both", episode_seconds=seconds)
    with pytest.raises(ValueError, match="payload pulse"):
        gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", disturbance="payload")
    env = gym.make(ENV_ID, disturbance="payload", episode_seconds=5.5)  # the pulse ends with the episode
    assert env.unwrapped.max_episode_steps == 550


def test_make_with_module_prefix_needs_no_import():
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'arm3dof' not in sys.modules\n"
        "env = gym.make('arm3dof:Arm3DOF-v0')\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, obs.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["Arm3DOFEnv", "(12,)"]


def test_class_docstring_has_gymnasium_sections():
    doc = Arm3DOFEnv.__doc__
    sections = [
        "Description",
        "Action Space",
        "Observation Space",
        "Rewards",
        "Starting State",
        "Episode End",
        "Arguments",
        "Version History",
    ]
    positions = [doc.index(f"## {s}") for s in sections]
    assert positions == sorted(positions)


# -- checkers -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"reference": "random", "disturbance": "both", "episode_seconds": 10.0},
        {"model": "rigid_body", "reference": "sine", "action": "chi", "nominal_model": "thesis"},
    ],
)
def test_gymnasium_check_env(kwargs):
    env = gym.make(ENV_ID, **kwargs)
    with _Strict():
        # The render modes are exercised once (the figure is slow), for the defaults.
        gym_check_env(env.unwrapped, skip_render_check=bool(kwargs))


@pytest.mark.parametrize("wrap", [False, True])
def test_sb3_check_env(wrap):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(ENV_ID, reference="random", disturbance="both", episode_seconds=10.0)
    if wrap:
        env = FeedbackLinearizationWrapper(env, nominal_model="rigid_body")
    with _Strict():
        check_env(env, warn=True)


def test_spaces():
    env = gym.make(ENV_ID).unwrapped
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    space = env.observation_space
    assert space.dtype == np.float32 and space.shape == (12,)
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    assert np.isclose(space.high[0], 2 * np.pi) and space.high[3] == 50.0
    ramp = gym.make(ENV_ID, reference="ramp", episode_seconds=30.0, max_episode_steps=3000).unwrapped
    assert ramp.observation_space.high[6] >= 3 * np.pi / 2  # the ramp reaches 1.5 pi at 30 s


# -- determinism, copies ----------------------------------------------------------------


def _rollout(env, seed: int, actions: np.ndarray):
    steps = [env.reset(seed=seed)]
    for a in actions:
        steps.append(env.step(a))
    return steps


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_seeded_rollouts_are_bit_identical(seed):
    kwargs = {"disturbance": "noise", "reference": "random"}
    actions = _actions(500, seed + 100)
    first = _rollout(gym.make(ENV_ID, **kwargs), seed, actions)
    second = _rollout(gym.make(ENV_ID, **kwargs), seed, actions)
    assert len(first) == 501
    assert all(_same(a, b) for a, b in zip(first, second))
    other = _rollout(gym.make(ENV_ID, **kwargs), seed + 10, actions)
    assert not np.array_equal(first[0][0], other[0][0])  # another target and start
    assert not np.array_equal(first[100][4]["disturbance"], other[100][4]["disturbance"])  # another noise


def test_reset_without_seed_continues_the_generator():
    env = gym.make(ENV_ID, reference="random")
    a = [env.reset(seed=5)[0]] + [env.reset()[0] for _ in range(3)]
    b = [env.reset(seed=5)[0]] + [env.reset()[0] for _ in range(3)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[1], a[2])


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_pickle_and_deepcopy_round_trip(how):
    env = gym.make(ENV_ID, disturbance="noise", reference="random", render_mode="rgb_array")
    env.reset(seed=11)
    env.render()  # a live figure must not get in the way
    for a in _actions(20, 0):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    for a in _actions(100, 1):
        assert _same(env.step(a), clone.step(a))
    assert clone.render().shape == (400, 400, 3)


# -- actions ------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["torque", "chi"])
def test_out_of_range_actions_are_clipped_exactly(mode):
    env_a = gym.make(ENV_ID, action=mode)
    env_b = gym.make(ENV_ID, action=mode)
    env_a.reset(seed=0)
    env_b.reset(seed=0)
    for big, limit in [([101.0, -101.0, 0.25], [1.0, -1.0, 0.25]), ([1e30, 3.0, -7.5], [1.0, 1.0, -1.0])]:
        assert _same(env_a.step(np.array(big)), env_b.step(np.array(limit)))
    tau = env_b.step(np.array([1.0, -1.0, 1.0]))[4]["tau"]
    if mode == "torque":
        assert tau.tolist() == [40.0, -40.0, 40.0]


@pytest.mark.parametrize("bad", [np.zeros(2), np.zeros(4), np.zeros((1, 3)), np.float64(0.0), [[0.0, 0.0, 0.0]]])
def test_wrong_shape_raises_and_keeps_state(bad):
    env = gym.make(ENV_ID)
    ref = gym.make(ENV_ID)
    env.reset(seed=0)
    ref.reset(seed=0)
    env.step(np.full(3, 0.3))
    ref.step(np.full(3, 0.3))
    with pytest.raises(ValueError, match=r"action must have shape \(3,\)"):
        env.step(bad)
    assert _same(env.step(np.full(3, -0.2)), ref.step(np.full(3, -0.2)))


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("mode", ["torque", "chi"])
def test_non_finite_action_raises_and_keeps_state(value, mode):
    env = gym.make(ENV_ID, action=mode, disturbance="noise")
    ref = gym.make(ENV_ID, action=mode, disturbance="noise")
    env.reset(seed=3)
    ref.reset(seed=3)
    env.step(np.full(3, 0.3))
    ref.step(np.full(3, 0.3))
    before = env.unwrapped.q, env.unwrapped.qd, env.unwrapped.time
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([0.1, value, 0.2], dtype=np.float32))
    after = env.unwrapped.q, env.unwrapped.qd, env.unwrapped.time
    assert _same(before, after)
    assert _same(env.step(np.full(3, -0.2)), ref.step(np.full(3, -0.2)))


def test_lists_and_integer_arrays_are_accepted():
    env_a = gym.make(ENV_ID)
    env_b = gym.make(ENV_ID)
    env_a.reset(seed=0)
    env_b.reset(seed=0)
    assert _same(env_a.step([1, 0, -1]), env_b.step(np.array([1.0, 0.0, -1.0])))
    assert _same(env_a.step(np.array([1, 0, 0])), env_b.step(np.array([1.0, 0.0, 0.0], np.float32)))


def test_returned_data_not_aliased_between_steps():
    env = gym.make(ENV_ID)
    obs0, info0 = env.reset(seed=0)
    obs1, _, _, _, info1 = env.step(np.full(3, 0.5))
    keep = obs1.copy(), copy.deepcopy(info1)
    obs2, _, _, _, info2 = env.step(np.full(3, -0.5))
    assert _same((obs1, info1), keep)
    for x, y in [
        (obs0, obs1),
        (obs1, obs2),
        (info1["tau"], info2["tau"]),
        (info0["ee_position"], info1["ee_position"]),
    ]:
        assert not np.shares_memory(x, y)
    assert not np.shares_memory(obs1, info1["tau"])


# -- reward, termination ----------------------------------------------------------------


def test_reward_is_the_sum_of_its_terms():
    weights = {"tracking": 1.5, "tracking_abs": 0.3, "velocity": 0.02, "effort": 0.05}
    env = gym.make(ENV_ID, reference="sine", disturbance="noise", reward_weights=weights)
    env.reset(seed=0)
    seen = set()
    for a in _actions(300, 2):
        _, reward, *_, info = env.step(a)
        assert isinstance(reward, float)
        assert reward == sum(info[k] for k in TERMS)
        seen.update(k for k in TERMS if info[k] != 0.0)
    assert seen == set(TERMS) - {"reward_termination"}


def test_reward_formula():
    env = gym.make(ENV_ID, reward_weights=RewardWeights(tracking=2.0, tracking_abs=0.5, velocity=0.1, effort=0.3))
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.array([0.5, -0.25, 0.1]))
    base = env.unwrapped
    q, qd = base.q, base.qd
    e, ed = obs[6:9].astype(np.float64) - q, -qd  # step reference: rate 0
    u = info["tau"] / 40.0
    assert info["reward_tracking"] == pytest.approx(-2.0 * np.sum(e**2), rel=1e-7)
    assert info["reward_tracking_abs"] == pytest.approx(-0.5 * np.sum(np.abs(e)), rel=1e-7)
    assert info["reward_velocity"] == pytest.approx(-0.1 * np.sum(ed**2), rel=1e-12)
    assert info["reward_effort"] == pytest.approx(-0.3 * np.sum(u**2), rel=1e-12)
    assert np.allclose(u, [0.5, -0.25, 0.1])


def test_runaway_terminates_with_penalty_and_bounded_observation():
    env = gym.make(ENV_ID)  # full torque on the base joint spins it past 2 pi within a second
    env.reset(seed=0)
    k, terminated = 0, False
    while not terminated and k < 500:
        k += 1
        obs, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0, 0.0]))
    assert terminated and not truncated and info["runaway"]
    assert 20 < k < 200
    assert obs in env.observation_space
    assert np.isfinite(reward) and reward == sum(info[t] for t in TERMS)
    assert info["reward_termination"] == -10.0 * (500 - k + 1)


def test_non_finite_state_terminates_with_finite_observation():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    env.unwrapped._st[4] = np.nan  # as if the integration had blown up
    obs, reward, terminated, _, info = env.step(np.zeros(3))
    assert terminated and info["runaway"]
    assert obs in env.observation_space and np.isfinite(reward)


def test_truncates_at_the_end_of_its_episode_without_time_limit():
    env = Arm3DOFEnv(episode_seconds=0.05)
    env.reset(seed=0)
    flags = [env.step(np.zeros(3))[3] for _ in range(5)]
    assert flags == [False, False, False, False, True]
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(3))


# -- physics through the environment ------------------------------------------------------


@pytest.mark.parametrize("how", ["wrapper", "action"])
@pytest.mark.parametrize("q0", [(0.0, 0.0, 0.0), (0.4, -0.7, 1.1)])
def test_chi_zero_from_rest_stays_exactly_at_rest(how, q0):
    if how == "wrapper":
        env = FeedbackLinearizationWrapper(gym.make(ENV_ID, model="thesis"))
    else:
        env = gym.make(ENV_ID, model="thesis", action="chi")
    obs0, _ = env.reset(seed=0, options={"q0": q0})
    for _ in range(500):
        obs, _, terminated, truncated, info = env.step(np.zeros(3))
        assert np.array_equal(obs, obs0) and not terminated
    assert truncated
    assert np.array_equal(env.unwrapped.q, q0) and not np.any(env.unwrapped.qd)
    assert info["tau"][0] == 0.0 and np.all(info["tau"][1:] != 0.0)  # holding links 2 and 3 against gravity


def test_model_mismatch_in_the_wrapper_lets_the_arm_move():
    env = FeedbackLinearizationWrapper(gym.make(ENV_ID, model="thesis"), nominal_model="rigid_body")
    obs0, _ = env.reset(seed=0)
    for _ in range(50):
        obs, *_ = env.step(np.zeros(3))
    assert np.max(np.abs(obs[:3] - obs0[:3])) > 1e-5


def test_wrapper_equals_the_chi_action_mode():
    plant, nominal = "thesis", arm3dof.ThesisModel(arm3dof.ArmParams(m3=0.6))
    wrapped = FeedbackLinearizationWrapper(gym.make(ENV_ID, model=plant, disturbance="noise"), nominal, chi_limit=80.0)
    native = gym.make(ENV_ID, model=plant, disturbance="noise", action="chi", nominal_model=nominal, chi_limit=80.0)
    assert _same(wrapped.reset(seed=4), native.reset(seed=4))
    for a in _actions(200, 5, scale=1.2):
        assert _same(wrapped.step(a), native.step(a))


def test_fl_wrapper_tracks_like_the_thesis_mpc_law():
    # chi = alpha e - beta qd with the thesis's MPC gains (Table 5.2) through the wrapper:
    # the sampled loop settles on the step target, as the continuous one does.
    env = FeedbackLinearizationWrapper(gym.make(ENV_ID), chi_limit=100.0)
    obs, _ = env.reset(seed=0)
    for _ in range(300):
        chi = 56.25 * (obs[6:9] - obs[:3]) - 11.1 * obs[3:6]
        obs, *_ = env.step(chi / 100.0)
    assert np.max(np.abs(obs[6:9] - obs[:3])) < 1e-3


class _OpenLoopSequence:
    """A SampledController replaying a torque sequence (for the cross-check with simulate)."""

    control_period = 0.01

    def __init__(self, torques):
        self.torques = torques
        self.k = 0

    def reset(self):
        self.k = 0

    def __call__(self, t, q, qd, r, rd):
        tau = self.torques[min(self.k, len(self.torques) - 1)]
        self.k += 1
        return tau


@pytest.mark.parametrize("model", ["thesis", "rigid_body"])
def test_environment_equals_simulate_with_a_sampled_controller(model):
    actions = np.random.default_rng(1).uniform(-1.2, 1.2, (100, 3))
    result = arm3dof.simulate(
        _OpenLoopSequence(np.clip(actions, -1, 1) * 40.0), plant=model, disturbance="noise", seconds=1.0, seed=7
    )
    env = gym.make(ENV_ID, model=model, disturbance="noise", episode_seconds=1.0, max_episode_steps=100)
    env.reset(seed=7)
    for k, a in enumerate(actions, start=1):
        _, _, _, truncated, info = env.step(a)
        assert np.array_equal(env.unwrapped.q, result.q[10 * k]) and np.array_equal(env.unwrapped.qd, result.qd[10 * k])
        assert np.array_equal(info["tau"], result.tau[10 * k - 10])
        assert np.allclose(
            info["disturbance"], result.disturbance[10 * k - 10 : 10 * k].mean(axis=0), rtol=0, atol=1e-15
        )
        assert info["time"] == result.t[10 * k]
    assert truncated


def _pd_policy(obs):
    return np.tanh(0.8 * (obs[6:9] - obs[:3]) - 0.1 * obs[3:6])


@pytest.mark.parametrize("wrap", [False, True])
def test_sampled_policy_in_simulate_reproduces_the_rollout(wrap):
    kwargs = {"model": "thesis", "disturbance": "noise", "episode_seconds": 1.0, "max_episode_steps": 100}
    env = gym.make(ENV_ID, **kwargs)
    if wrap:
        env = FeedbackLinearizationWrapper(env, nominal_model="rigid_body", chi_limit=60.0)
    obs, _ = env.reset(seed=5)
    qs = []
    for _ in range(100):
        obs, *_ = env.step(_pd_policy(obs))
        qs.append(env.unwrapped.q)
    result = arm3dof.simulate(SampledPolicy(_pd_policy, env), plant="thesis", disturbance="noise", seconds=1.0, seed=5)
    assert np.array_equal(np.array(qs), result.q[10::10])


def test_info_end_effector_and_payload():
    env = gym.make(ENV_ID, disturbance="payload", episode_seconds=6.0, max_episode_steps=600)
    _, info = env.reset(seed=0)
    assert np.allclose(info["ee_position"], [1.0, 0.0, 0.15])
    pulse = []
    for a in _actions(600, 3, scale=0.3):
        _, _, _, _, info = env.step(a)
        assert np.allclose(info["ee_position"], arm3dof.fk(env.unwrapped.q)[:3, 3], rtol=0, atol=1e-12)
        pulse.append(info["disturbance"][0])
    pulse = np.array(pulse)  # step k covers [k/100 - 0.01, k/100): the pulse is on for steps 501..550
    assert np.all(pulse[500:550] == 8.0) and not np.any(pulse[:500]) and not np.any(pulse[550:])


def test_random_reference_and_reset_options():
    env = gym.make(ENV_ID, reference="random")
    low, high = np.array(arm3dof.envs.arm.RANDOM_LOW), np.array(arm3dof.envs.arm.RANDOM_HIGH)
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        assert np.all((obs[:3] >= low) & (obs[:3] <= high)) and np.all((obs[6:9] >= low) & (obs[6:9] <= high))
        assert not np.any(obs[3:6]) and not np.any(obs[9:])
    obs, _ = env.reset(seed=0, options={"q0": [0.1, 0.2, 0.3], "target": [0.5, 0.5, 0.5]})
    assert np.allclose(obs[:3], [0.1, 0.2, 0.3]) and np.allclose(obs[6:9], 0.5)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"start": [0, 0, 0]})
    with pytest.raises(ValueError, match=r"options\['q0'\]"):
        env.reset(options={"q0": [10.0, 0, 0]})
    with pytest.raises(ValueError, match="needs a step or random reference"):
        gym.make(ENV_ID, reference="sine").reset(options={"target": [0, 0, 0]})


def test_moving_references_in_the_observation():
    env = gym.make(ENV_ID, reference="sine")
    env.reset(seed=0)
    for _ in range(25):
        obs, *_ = env.step(np.zeros(3))
    t = 0.25
    w = 2 * np.pi * 0.2
    assert np.allclose(obs[6:9], np.array([0.5, 0.25, 0.25]) * np.sin(w * t), atol=1e-6)
    assert np.allclose(obs[9:], np.array([0.5, 0.25, 0.25]) * w * np.cos(w * t), atol=1e-6)
    custom = gym.make(ENV_ID, reference=lambda t: (0.1 * t, 0.0, -0.1 * t))
    custom.reset(seed=0)
    obs, *_ = custom.step(np.zeros(3))
    assert np.allclose(obs[6:], [0.001, 0, -0.001, 0.1, 0, -0.1], atol=1e-6)


# -- arguments ------------------------------------------------------------------------------


def test_unknown_keyword_rejected():
    with pytest.raises(TypeError, match="unexpected keyword argument 'torque_lim'"):
        gym.make(ENV_ID, torque_lim=30.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"model": "puma"}, "unknown model"),
        ({"reference": "zigzag"}, "unknown reference"),
        ({"disturbance": "wind"}, "unknown disturbance"),
        ({"integration_dt": 0.0}, "integration_dt must be a positive"),
        ({"control_period": 0.0015}, r"control_period \(0.0015\) must be a whole number"),
        ({"episode_seconds": -1.0}, "episode_seconds must be a positive"),
        ({"episode_seconds": 0.015}, "episode_seconds"),
        ({"torque_limit": 0.0}, "torque_limit must be a positive"),
        ({"reward_weights": {"trackng": 1.0}}, "unknown reward weight"),
        ({"reward_weights": {"effort": -1.0}}, "reward weight 'effort'"),
        ({"render_mode": "ascii"}, "unknown render_mode"),
        ({"action": "force"}, "unknown action"),
        ({"chi_limit": float("nan")}, "chi_limit"),
        ({"nominal_model": "puma", "action": "chi"}, "unknown model"),
    ],
)
def test_bad_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Arm3DOFEnv(**kwargs)


def test_torque_limit_and_timing_arguments():
    env = gym.make(
        ENV_ID, torque_limit=20.0, integration_dt=2e-3, control_period=2e-2, episode_seconds=1.0, max_episode_steps=50
    )
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, -1.0, 0.5]))
    assert info["tau"].tolist() == [20.0, -20.0, 10.0] and info["time"] == 0.02
    assert env.unwrapped.model.params.torque_limit == 20.0 and env.unwrapped.n_sub == 10


def test_wrapper_rejects_other_environments():
    with pytest.raises(TypeError, match="Arm3DOFEnv"):
        FeedbackLinearizationWrapper(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="already takes 'chi'"):
        FeedbackLinearizationWrapper(gym.make(ENV_ID, action="chi"))


# -- rendering ------------------------------------------------------------------------------


def test_rgb_array_rendering():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (400, 400, 3) and first.dtype == np.uint8
    for _ in range(30):
        env.step(np.array([1.0, 1.0, 0.0]))
    second = env.render()
    assert second.shape == first.shape and not np.array_equal(first, second)
    env.close()
    env.close()  # closing twice is allowed


def _renderer(**kwargs):
    from arm3dof.envs._render import ArmRenderer

    return ArmRenderer("rgb_array", arm3dof.make_model("thesis").params, 100.0, **kwargs)


def test_blitted_frames_equal_whole_figure_draws_and_keep_their_shape():
    # Blitting restores the background before every frame: a frame must hold no trace of the
    # earlier ones, i.e. be the very bits of drawing the whole figure for that pose alone.
    rng = np.random.default_rng(3)
    poses = [(rng.uniform(-np.pi, np.pi, 3), rng.uniform(-np.pi, np.pi, 3), 0.01 * k) for k in range(6)]
    blitted, whole = _renderer(), _renderer(blit=False)
    frames = [blitted.render(*p) for p in poses]
    assert all(f.shape == (400, 400, 3) and f.dtype == np.uint8 for f in frames)
    for f, p in zip(frames, poses):
        assert np.array_equal(f, whole.render(*p))
    assert not np.array_equal(frames[0], frames[-1])
    assert np.array_equal(frames[-1], _renderer().render(*poses[-1]))


def test_render_labels_lie_inside_the_frame_and_ticks_are_few():
    r = _renderer()
    r.render(np.zeros(3), np.ones(3), 0.0)
    fig = r._fig
    renderer = fig.canvas.get_renderer()
    (ax,) = fig.axes
    for axis, lim in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim()), (ax.zaxis, ax.get_zlim())):
        box = axis.label.get_window_extent(renderer)
        assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1 and fig.bbox.y0 <= box.y0 and box.y1 <= fig.bbox.y1
        shown = [v for v in axis.get_majorticklocs() if lim[0] <= v <= lim[1]]
        assert 2 <= len(shown) <= 5  # the 400 px frame holds five labels per axis without overlap
    title = r._title.get_window_extent(renderer)
    assert fig.bbox.y0 <= title.y0 and title.y1 <= fig.bbox.y1


def test_render_without_mode_warns():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert env.unwrapped.render() is None


def test_human_rendering_without_a_display_falls_back_quietly(monkeypatch, caplog):
    import logging

    import matplotlib

    monkeypatch.setattr(matplotlib, "get_backend", lambda: "agg")  # as on a headless machine
    env = gym.make(ENV_ID, render_mode="human")
    with warnings.catch_warnings(), caplog.at_level(logging.INFO, logger="arm3dof.envs"):
        warnings.simplefilter("error")  # issue 18: check_env with warnings as errors must pass headless
        env.reset(seed=0)  # human mode renders on reset and step
        env.step(np.zeros(3))
        assert env.render() is None
    notes = [r for r in caplog.records if "needs an interactive matplotlib backend" in r.getMessage()]
    assert len(notes) == 1  # logged once, at INFO
    env.close()


def test_check_env_passes_headless_for_human_render_with_warnings_as_errors(monkeypatch):
    import matplotlib
    from gymnasium.utils.env_checker import check_env

    monkeypatch.setattr(matplotlib, "get_backend", lambda: "agg")
    env = gym.make(ENV_ID, render_mode="human")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("action", [np.array([1 + 1j, 0, 0]), [1 + 1j, 0, 0], ["a", "b", "c"]])
def test_complex_or_text_actions_are_rejected(action):
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be real numbers"):
        env.step(action)
    venv = Arm3DOFVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="actions must be real numbers"):
        venv.step(np.stack([np.asarray(action)] * 2))


def test_vector_reset_checks_every_seed_before_resetting_any():
    venv = Arm3DOFVectorEnv(4)
    obs0, _ = venv.reset(seed=[1, 2, 3, 4])
    with pytest.raises(ValueError, match=r"seed\[3\] must be None or a non-negative integer, got -1"):
        venv.reset(seed=[10, 11, 12, -1])
    assert np.array_equal(np.stack([e._observe() for e in venv.envs]), obs0)  # no sub-environment was reset


def test_rendering_without_matplotlib_raises_a_clear_error(monkeypatch):
    for name in ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, name, None)
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(gym.error.DependencyNotInstalled, match="needs matplotlib"):
        env.render()


# -- vector environments ------------------------------------------------------------------


@pytest.mark.parametrize("parallel", [False, True])
def test_native_vector_env_equals_sync_vector_env(parallel):
    kwargs = {"disturbance": "noise", "reference": "random", "episode_seconds": 0.2, "max_episode_steps": 20}
    n = 4
    native = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", parallel=parallel, **kwargs)
    sync = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", **kwargs)
    assert isinstance(native.unwrapped, Arm3DOFVectorEnv)
    assert native.observation_space == sync.observation_space and native.action_space == sync.action_space
    obs_n, _ = native.reset(seed=21)
    obs_s, _ = sync.reset(seed=21)
    assert np.array_equal(obs_n, obs_s)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(65):  # three episodes and autoresets
        a = rng.uniform(-1.1, 1.1, (n, 3)).astype(np.float32)
        on, rn, tn, un, infn = native.step(a)
        os_, rs, ts, us, infs = sync.step(a)
        assert np.array_equal(on, os_) and np.array_equal(rn, rs) and np.array_equal(tn, ts) and np.array_equal(un, us)
        for key in ("tau", "disturbance", "ee_position", "time", *TERMS):
            if "_" + key not in infs:  # every sub-environment restarted at this step
                assert not np.any(infn["_" + key])
                continue
            mask = infs["_" + key]
            assert np.array_equal(infn["_" + key], mask)
            assert np.array_equal(infn[key][mask], infs[key][mask])
        ends += int(np.sum(un))
    assert ends == 3 * n


def test_native_vector_env_rejects_non_finite_actions():
    env = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    before = env.unwrapped._st.copy()
    bad = np.zeros((3, 3))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"shape \(3, 3\)"):
        env.step(np.zeros((2, 3)))
    assert np.array_equal(env.unwrapped._st, before)


def test_sb3_vec_envs(tmp_path):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    kwargs = {"disturbance": "noise", "reference": "random"}
    actions = _actions(30, 9).reshape(15, 2, 3)
    results = []
    for cls in (DummyVecEnv, SubprocVecEnv):
        # Subprocess workers start from a fresh interpreter: the "arm3dof:" prefix imports
        # the package (and so registers the environment) there.
        venv = make_vec_env(f"arm3dof:{ENV_ID}", n_envs=2, seed=3, vec_env_cls=cls, env_kwargs=kwargs)
        steps = [(venv.reset(), np.zeros(2, np.float32))]
        # DummyVecEnv keeps rewards in a float32 buffer, SubprocVecEnv returns them as they are.
        steps += [(obs, rew.astype(np.float32)) for obs, rew, *_ in (venv.step(a) for a in actions)]
        venv.close()
        results.append(steps)
    for (obs_a, rew_a), (obs_b, rew_b) in zip(*results):
        assert np.array_equal(obs_a, obs_b) and np.array_equal(rew_a, rew_b)
    fl = make_vec_env(ENV_ID, n_envs=2, seed=3, wrapper_class=FeedbackLinearizationWrapper)
    fl.reset()
    obs, *_ = fl.step(np.zeros((2, 3)))
    assert np.array_equal(obs[:, :6], np.zeros((2, 6)))  # chi = 0 at rest: still at rest
    fl.close()
