"""``Arm3DOF-v0``: the thesis's 3-DOF articulated arm as a Gymnasium environment."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from arm3dof.envs import _kernels as E
from arm3dof.envs._render import ArmRenderer
from arm3dof.limits import MAX_CONTROL_PERIOD, MAX_REFERENCE, MAX_REFERENCE_RATE, MAX_REWARD_WEIGHT, check_steps
from arm3dof.model.disturbance import DISTURBANCE_NAMES, Disturbance, make_disturbance
from arm3dof.model.dynamics import ArmModel, make_model
from arm3dof.model.plant_distribution import PlantDistribution
from arm3dof.model.reference import REFERENCE_NAMES, Reference, StepReference, make_reference

if TYPE_CHECKING:
    from arm3dof.envs._render import ArmRenderer

__all__ = [
    "ANGLE_MARGIN",
    "RANDOM_HIGH",
    "RANDOM_LOW",
    "VELOCITY_LIMIT",
    "Arm3DOFEnv",
    "RewardWeights",
]

ANGLE_MARGIN = math.pi  #: [rad] how far past the largest reference angle a joint may go before it is a runaway
VELOCITY_LIMIT = 50.0  #: [rad/s] joint rate treated as a runaway (40 N m against 2.66 N m s/rad gives ~15)
#: [rad] box of the ``reference="random"`` targets and starts (every joint-space target is reachable)
RANDOM_LOW = (-math.pi, -math.pi / 2, -3 * math.pi / 4)
RANDOM_HIGH = (math.pi, math.pi / 2, 3 * math.pi / 4)
CHI_LIMIT = 100.0  #: [rad/s^2] default bound of the synthetic control (thesis chi(0) is at most 94)

_F64 = np.dtype(np.float64)
_SHAPE3 = (3,)
# (terminated, truncated) by the kernel's return code.
_TERMINATED = (False, True, False, True)
_TRUNCATED = (False, False, True, True)
_OPTION_KEYS = ("q0", "qd0", "target")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms of :class:`Arm3DOFEnv` (all non-negative).

    The defaults are ``arm3dof train-rl``'s (:data:`arm3dof.agents.train.DEFAULT_REWARD`):
    the per-step IAE of eq. 4.31 and a small effort term, so that an agent trained on
    ``gym.make("Arm3DOF-v0")`` directly (Stable-Baselines3, rl-zoo3) optimises the same
    objective. The squared error (``tracking``) gives almost no gradient near the target:
    with it PPO left ~0.07 rad final errors after 1M steps, against ~0.002 rad
    (reports/rl/README.md).
    """

    tracking: float = 0.0  #: [1/rad^2] on sum_i (r_i - q_i)^2 (ISE-like)
    tracking_abs: float = 1.0  #: [1/rad] on sum_i |r_i - q_i| (IAE-like, eq. 4.31)
    velocity: float = 0.0  #: [s^2/rad^2] on sum_i (rd_i - qd_i)^2
    effort: float = 0.01  #: on sum_i (tau_i / torque_limit)^2, applied torque
    termination: float = 10.0  #: per control step left in the episode, on a runaway

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"reward weight {f.name!r} must be a real number, got {value!r}")
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"reward weight {f.name!r} must be finite and non-negative, got {value!r}")
            if value > MAX_REWARD_WEIGHT:  # with the errors within the observation bounds, the reward stays finite
                raise ValueError(f"reward weight {f.name!r} must be at most {MAX_REWARD_WEIGHT:g}, got {value!r}")
            object.__setattr__(self, f.name, float(value))

    @classmethod
    def coerce(cls, value: RewardWeights | Mapping[str, float] | None) -> RewardWeights:
        """``None`` (defaults), a :class:`RewardWeights` or a mapping of some of its fields."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            names = {f.name for f in fields(cls)}
            unknown = sorted(set(value) - names)
            if unknown:
                raise ValueError(f"unknown reward weight(s) {unknown}; expected some of {sorted(names)}")
            return cls(**value)
        raise TypeError(f"reward_weights must be a RewardWeights, a mapping or None, got {value!r}")


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def _multiple(name: str, value: float, unit_name: str, unit: float) -> int:
    n = int(round(value / unit))
    if n < 1 or abs(n * unit - value) > 1e-9 * value:
        raise ValueError(f"{name} ({value}) must be a whole number (>= 1) of {unit_name} ({unit})")
    return n


def _f32_ceil(value: float) -> float:
    """Return the smallest float32 >= ``value``, as a float (bounds that survive the float32 cast)."""
    v = np.float32(value)
    if float(v) < value:
        v = np.nextafter(v, np.float32(np.inf))
    return float(v)


def _real_array(value: Any, name: str) -> np.ndarray:
    """``value`` as float64; complex numbers (whose imaginary part a cast would drop) and text refused."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiub":
        raise ValueError(f"{name} must be real numbers, got {value!r}")
    return arr.astype(np.float64, copy=False)


class Arm3DOFEnv(gym.Env):
    """The thesis's 3-DOF arm as a Gymnasium environment: make the joint angles follow a reference.

    ## Description

    The 3-DOF articulated arm of *Model Predictive Control of 3-DOF Articulated Robotic
    Manipulator* (2022): a revolute base (joint 1, vertical axis), a shoulder (joint 2) and
    an elbow (joint 3), links of 0.5 m and 0.5 kg, with viscous and Coulomb friction
    (eq. 3.74), optional joint torque disturbances (payload pulse, vibration noise; section
    3.6.4) and the 40 N m actuator limit (eq. 4.12). The task is to make the joint angles
    follow a reference, by default the thesis's step from rest at 0 to
    (pi/2, -pi/6, -pi/4) rad.

    The plant is the model core's (``model="thesis"``: the appendix code's equations,
    ``"rigid_body"``: a consistent Euler-Lagrange model), integrated by fixed-step RK4 of
    ``integration_dt`` (1 ms) with the torque held over each control period of
    ``control_period`` (10 ms, also ``dt``, as in Gymnasium's MuJoCo environments), exactly as :func:`arm3dof.simulate` runs a sampled controller: the same
    seed and the same torques give the same trajectory bit for bit.

    ## Action Space

    `Box(-1, 1, (3,), float32)`, normalised (what Gymnasium's and Stable-Baselines3's
    checkers ask for). With ``action="torque"`` (default) the joint torque is
    `tau = torque_limit * clip(a, -1, 1)`; with ``action="chi"`` the action is the
    synthetic control `chi = chi_limit * clip(a, -1, 1)` (joint accelerations) and the
    torque is `tau = M_nom(q) chi + h_nom(q, qd)` (feedback linearization, eq. 4.2) with
    the nominal model ``nominal_model`` evaluated at the start of the control period. In
    both modes the plant saturates the torque at ``torque_limit``. Out-of-range actions are
    clipped (an action of 1 + 100 gives exactly the step of 1); an action of the wrong
    shape, NaN or infinite raises `ValueError` and leaves the state unchanged.

    | Num | Action (torque mode) | Min | Max | Unit (after scaling) |
    |-----|----------------------|-----|-----|----------------------|
    | 0   | base torque tau1     | -1  | 1   | torque_limit N m     |
    | 1   | shoulder torque tau2 | -1  | 1   | torque_limit N m     |
    | 2   | elbow torque tau3    | -1  | 1   | torque_limit N m     |

    ## Observation Space

    `Box(low, high, (12,), float32)` with finite bounds. `Q` = pi + max(pi, largest
    |reference angle| of the episode's reference), 2 pi for the default step and for
    random references; `V` = max(50, largest |reference rate|) rad/s. The reference rate is
    0 for step and random references. A runaway state is reported clipped to the bounds.

    | Num | Observation                | Min | Max | Unit  |
    |-----|----------------------------|-----|-----|-------|
    | 0-2 | joint angles q1, q2, q3    | -Q  | Q   | rad   |
    | 3-5 | joint rates qd1, qd2, qd3  | -V  | V   | rad/s |
    | 6-8 | reference angles r1..r3    | -Q  | Q   | rad   |
    | 9-11| reference rates rd1..rd3   | -V  | V   | rad/s |

    ## Rewards

    After each control step, with e = r - q and ed = rd - qd at its end and the applied
    torque tau over it:

    `reward = -w_tracking sum e_i^2 - w_tracking_abs sum |e_i| - w_velocity sum ed_i^2
    - w_effort sum (tau_i / torque_limit)^2 - w_termination n_left [runaway]`

    where `n_left` counts the control steps from this one to the end of the episode
    (so that running away never pays better than staying). The defaults are
    `RewardWeights(tracking=0, tracking_abs=1, velocity=0, effort=0.01,
    termination=10)`, the reward `arm3dof train-rl` trains with: an IAE-like per-step
    error (eq. 4.31) and a small effort term. `info` holds each term (`reward_tracking`, `reward_tracking_abs`,
    `reward_velocity`, `reward_effort`, `reward_termination`, in that order; their sum
    is the reward exactly) and `tau` (applied torque, N m), `disturbance` (disturbance
    torque averaged over the control period, N m), `ee_position` (end-effector x, y, z,
    m, eq. 3.31), `time` (s) and `runaway` (bool).

    ## Starting State

    At rest at q = 0 (the thesis's start), unless ``reference="random"``: then a target
    and a start are drawn uniformly from the joint box `RANDOM_LOW`..`RANDOM_HIGH`
    ((-pi, -pi/2, -3pi/4)..(pi, pi/2, 3pi/4) rad; the model has no joint limits, so every
    joint-space target is reachable), the start at rest. ``reset(options=...)`` takes
    `q0`, `qd0` and (for step and random references) `target` to override them. The
    random draws come from `self.np_random` in this order: target, start, the plant's
    factors (with ``plants``), then the vibration noise of the whole episode (when the
    disturbance has noise).

    With ``plants`` (domain randomization) every reset draws a new arm from
    `arm3dof.model.plant_distribution.PlantDistribution`: link masses and the payload
    pulse amplitude x U(1 - s_m, 1 + s_m), viscous and Coulomb friction x U(1 - s_f,
    1 + s_f), each its own draw, the factors in `info["plant"]` (m1, m2, m3, payload,
    viscous, Coulomb) and the arm in `env.unwrapped.plant`. `model` stays the nominal arm
    (what chi actions linearize with). With a step reference, the thesis's `"both"`
    disturbance and `episode_seconds=10`, a reset with seed s gives exactly plant 0 of
    `arm3dof.robust.draw_plants(1, s, s_m, s_f)` (factors and disturbance table), the
    Monte Carlo's plants.

    ## Episode End

    * Termination: the state is not finite, a joint angle leaves [-Q, Q] or a joint rate
      leaves [-V, V] (`info["runaway"]`).
    * Truncation: after ``episode_seconds`` (5 s: 500 steps of 10 ms;
      `gym.make("Arm3DOF-v0", episode_seconds=10)` truncates after 1000). The
      environment truncates by itself at the end of its episode (its reference and
      disturbance tables end there): `Arm3DOF-v0` is registered without
      `max_episode_steps`, so `gym.make` adds no `TimeLimit` unless it is given one
      (`max_episode_steps=N` can only shorten the episode), and the spec the
      environment is given carries its own length, `env.spec.max_episode_steps` =
      `episode_seconds / control_period` (what `TimeAwareObservation` reads). The native
      vector environment relies on the same truncation.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import arm3dof
    >>> env = gym.make("Arm3DOF-v0", model="thesis", reference="step", disturbance="none")
    >>> env.unwrapped.control_period, env.unwrapped.torque_limit
    (0.01, 40.0)

    ```

    Keyword-only (unknown ones raise `TypeError`, bad values `ValueError`):

    * `model`: plant, `"thesis"` (default), `"rigid_body"` or an `arm3dof.model.ArmModel`.
    * `reference`: `"step"` (default, to `THESIS_TARGET`), `"random"`, `"ramp"`,
      `"sine"` (see `arm3dof.model.reference`), a `Reference` or a callable `r(t)`.
    * `disturbance`: `"none"` (default), `"payload"` (8 N m on 5 <= t < 5.5 s),
      `"noise"`, `"both"`, or a `Disturbance`. A payload pulse must lie inside the
      episode: one that ends after ``episode_seconds`` (e.g. `"both"` with the default
      5 s) raises `ValueError` naming both times; it is not moved, since its timing is
      the experiment's (thesis section 5.3). Use `episode_seconds=10` as the thesis does.
    * `disturbance_at`: `"torque"` (default: joint torques, eq. 3.75) or `"chi"` (an
      acceleration added to the synthetic control before the feedback linearization, the
      point that reproduces the thesis's section 6.1): the plant then receives
      M_nom(q) d, with `nominal_model`'s M at the state of each control instant, held over
      the action's integration steps; `info["disturbance"]` is that torque.
    * `integration_dt`: RK4 step (1e-3 s); `control_period`: hold time of an action, the
      control step (1e-2 s, a whole number of `integration_dt`; the attribute `dt` is this,
      as in Gymnasium's MuJoCo environments); `episode_seconds`: episode length (5.0 s).
    * `torque_limit`: actuator limit in N m (default: the model's, 40).
    * `reward_weights`: a `RewardWeights` or a mapping of some of its fields.
    * `plants`: `None` (default, the nominal arm every episode), a `PlantDistribution` or
      a mapping of some of its fields, e.g. `{"mass_spread": 0.3, "friction_spread": 0.5}`
      (the robustness study's spreads; plain data, so that rl-zoo3's `env_kwargs` can
      carry it): a new arm per reset (see Starting State). Give the payload pulse room
      with `disturbance="both", episode_seconds=10`, as `arm3dof train-rl --plants` does.
    * `action`: `"torque"` (default) or `"chi"`; `nominal_model` (chi mode: the model of
      the feedback linearization, default the plant's, may differ for model mismatch);
      `chi_limit` (chi mode: rad/s^2, default 100).
    * `render_mode`: `None`, `"rgb_array"` (400x400x3 uint8 image of the arm in 3-D with
      the reference pose dashed) or `"human"` (a matplotlib window).

    In a fresh interpreter that has not imported `arm3dof` (e.g. the workers of
    Stable-Baselines3's `SubprocVecEnv`) use the id `"arm3dof:Arm3DOF-v0"`, which imports
    the package, and so registers the environment, first.

    See also `arm3dof.envs.FeedbackLinearizationWrapper` (chi actions on any stack of
    wrappers), `arm3dof.envs.Arm3DOFVectorEnv` (the batched native vector env) and
    `arm3dof.envs.SampledPolicy` (a policy run through `arm3dof.simulate`, using the
    methods `observation(q, qd, r, rd)` and `command_torque(action, q, qd)`).

    ## Version History

    * v0: initial version. Before the first release (0.1.0) its default reward changed
      from `tracking=1, velocity=0.01` to `tracking_abs=1` (train-rl's, which trains well);
      the shipped policies were trained with explicit weights (their `config.json`).
      In 0.2.0 `dt` became the control step (`control_period`, 10 ms), as `dt` is in
      Gymnasium's MuJoCo environments; the 1 ms RK4 step, the former `dt` argument and
      attribute, is `integration_dt`. The spec gained `reward_threshold` and the
      episode's `max_episode_steps`; dynamics and reward are unchanged. `plants` (a new
      arm per reset) was added in 0.2.0 too; without it every episode is as before.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}  # noqa: RUF012 (gym.Env's)
    _spec: EnvSpec | None = None  # see the spec property
    observation_space: spaces.Box
    action_space: spaces.Box

    def __init__(
        self,
        *,
        model: str | ArmModel = "thesis",
        reference: str | Reference | Callable[[float], Any] = "step",
        disturbance: str | Disturbance = "none",
        disturbance_at: Literal["torque", "chi"] = "torque",
        integration_dt: float = 1e-3,
        control_period: float = 1e-2,
        episode_seconds: float = 5.0,
        torque_limit: float | None = None,
        reward_weights: RewardWeights | Mapping[str, float] | None = None,
        action: Literal["torque", "chi"] = "torque",
        nominal_model: str | ArmModel | None = None,
        chi_limit: float = CHI_LIMIT,
        plants: PlantDistribution | Mapping[str, float] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"unknown render_mode {render_mode!r}; expected None or one of {self.metadata['render_modes']}"
            )
        if action not in ("torque", "chi"):
            raise ValueError(f"unknown action {action!r}; expected 'torque' or 'chi'")
        self.render_mode = render_mode
        self.integration_dt = _positive("integration_dt", integration_dt)
        self.control_period = _positive("control_period", control_period)
        self.episode_seconds = _positive("episode_seconds", episode_seconds)
        if self.control_period > MAX_CONTROL_PERIOD:
            raise ValueError(f"control_period must be at most {MAX_CONTROL_PERIOD:g} s, got {control_period!r}")
        check_steps(
            self.episode_seconds, self.integration_dt, seconds_name="episode_seconds"
        )  # before the tables below
        self.n_sub = _multiple("control_period", self.control_period, "integration_dt", self.integration_dt)
        self.max_episode_steps = _multiple(
            "episode_seconds", self.episode_seconds, "control_period", self.control_period
        )
        plant = make_model(model)
        if torque_limit is not None:
            plant = type(plant)(plant.params.replace(torque_limit=_positive("torque_limit", torque_limit)))
        self.model = plant
        self.plants = PlantDistribution.coerce(plants)
        self.plant = plant  #: the arm of the current episode (``model`` unless ``plants`` draws one)
        self.torque_limit = plant.params.torque_limit
        self.reward_weights = RewardWeights.coerce(reward_weights)
        self.action_mode = action
        self.nominal_model = plant if nominal_model is None else make_model(nominal_model)
        self.chi_limit = _positive("chi_limit", chi_limit)
        if isinstance(disturbance, str) and disturbance not in DISTURBANCE_NAMES:
            raise ValueError(f"unknown disturbance {disturbance!r}; expected one of {list(DISTURBANCE_NAMES)}")
        self.disturbance = make_disturbance(disturbance)
        if disturbance_at not in ("torque", "chi"):
            raise ValueError(f"unknown disturbance_at {disturbance_at!r}; expected 'torque' or 'chi'")
        self.disturbance_at = disturbance_at
        pulse = self.disturbance.payload
        if pulse is not None and (pulse.start < 0 or pulse.stop > self.episode_seconds * (1 + 1e-12)):
            raise ValueError(
                f"disturbance {self.disturbance.name!r}: the payload pulse acts on {pulse.start:g} <= t < {pulse.stop:g} s, "
                f"outside the episode of episode_seconds={self.episode_seconds:g} s; give episode_seconds >= "
                f"{pulse.stop:g} (the thesis uses 10) or a disturbance without the pulse ('noise')"
            )

        n, n_phys = self.max_episode_steps, self.max_episode_steps * self.n_sub
        self._times = (np.arange(n + 1) * self.n_sub) * self.integration_dt  # control instants, as simulate's k dt
        self._random_reference = isinstance(reference, str) and reference == "random"
        if self._random_reference:
            self.reference: Reference | None = None
            self._ref_template = None
            r_max, rd_max = max(abs(v) for v in RANDOM_LOW + RANDOM_HIGH), 0.0
        else:
            if isinstance(reference, str) and reference not in REFERENCE_NAMES:
                raise ValueError(
                    f"unknown reference {reference!r}; expected one of {[*REFERENCE_NAMES, 'random']} or a callable"
                )
            self.reference = make_reference(reference)
            r, rd = self.reference.evaluate(self._times)
            table = np.ascontiguousarray(np.concatenate([r, rd], axis=1), dtype=np.float64)
            if table.shape != (n + 1, 6) or not np.all(np.isfinite(table)):
                raise ValueError(
                    f"reference {reference!r} must give finite (r, rdot) of 3 joints at every control instant"
                )
            self._ref_template = table
            r_max, rd_max = float(np.max(np.abs(r))), float(np.max(np.abs(rd)))
            if r_max > MAX_REFERENCE or rd_max > MAX_REFERENCE_RATE:  # the float32 observation must stay finite
                raise ValueError(
                    f"reference {reference!r} reaches {r_max:.4g} rad and {rd_max:.4g} rad/s; at most "
                    f"{MAX_REFERENCE:g} rad and {MAX_REFERENCE_RATE:g} rad/s"
                )
        self._step_like = self._random_reference or isinstance(self.reference, StepReference)
        self.reference_bound = _f32_ceil(max(math.pi, r_max))
        self.angle_bound = _f32_ceil(self.reference_bound + ANGLE_MARGIN)
        self.velocity_bound = _f32_ceil(max(VELOCITY_LIMIT, rd_max))
        q_hi = np.full(3, self.angle_bound, np.float32)
        qd_hi = np.full(3, self.velocity_bound, np.float32)
        high = np.concatenate([q_hi, qd_hi, q_hi, qd_hi])
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.control_period}

        self._cfg = self._make_cfg(self.action_mode, self.nominal_model, self.chi_limit)
        self._st = np.zeros(E.ST_SIZE)
        self._ref = np.zeros((n + 1, 6)) if self._ref_template is None else self._ref_template.copy()
        self._dist_times = np.arange(n_phys + 1) * self.integration_dt  # as simulate's, so that the noise matches it
        self._dist = np.zeros((n_phys + 1, 3))
        if not self.disturbance.is_random:
            self._dist[:] = self.disturbance.table(self._dist_times, None)
        self._accel = self._dist.copy() if disturbance_at == "chi" else None  # [rad/s^2] at chi
        self._renderer: ArmRenderer | None = None

    @property
    def dt(self) -> float:
        """[s] the control step (``control_period``), as ``dt`` in Gymnasium's MuJoCo environments."""
        return self.control_period

    @property
    def spec(self) -> EnvSpec | None:
        """The spec ``gym.make`` gave this environment, with ``max_episode_steps`` its own episode length.

        The registry's spec has none (the length follows ``episode_seconds``, and a registered
        value would add a ``TimeLimit`` that cuts longer episodes); wrappers that read it, such
        as ``TimeAwareObservation``, get ``episode_seconds / control_period``.
        """
        return self._spec

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        if value is not None and value.max_episode_steps is None:
            value = dataclasses.replace(value, max_episode_steps=self.max_episode_steps)
        self._spec = value

    # -- Gymnasium API -------------------------------------------------------------------

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` for one control period; return observation, reward, terminated, truncated, info.

        See the class documentation for the action, the reward and its terms (``info``), and
        when an episode ends.
        """
        a = action if type(action) is np.ndarray else _real_array(action, "action")
        if a.shape != _SHAPE3:
            raise ValueError(f"action must have shape (3,), got shape {a.shape}: {action!r}")
        if a.dtype.kind not in "fiu":
            raise ValueError(f"action must be real numbers, got dtype {a.dtype}: {action!r}")
        if a.dtype is not _F64 or not a.flags.c_contiguous:
            # float64, C-contiguous: one compiled signature (float32 -> float64 is exact).
            a = np.ascontiguousarray(a, dtype=np.float64)
        obs = np.empty(E.OBS_SIZE, np.float32)
        out = np.empty(E.OUT_SIZE)
        if self._accel is not None:  # disturbance at chi: the torque M_nom(q_k) d over this action's steps
            j0 = int(self._st[E.S_K]) * self.n_sub
            window = slice(j0, min(j0 + self.n_sub, self._accel.shape[0]))
            acc = self._accel[window]
            M = self.nominal_model.inertia(self._st[0:3])
            # M d row by row, in a fixed order (a BLAS product rounds differently on other CPUs)
            self._dist[window] = acc[:, 0:1] * M[:, 0] + acc[:, 1:2] * M[:, 1] + acc[:, 2:3] * M[:, 2]
        code = E.env_step(self._cfg, self._st, a, self._ref, self._dist, obs, out)
        if code < 0:
            raise self._step_error(code, action)
        reward, tracking, tracking_abs, velocity, effort, termination = out[:6].tolist()
        info = {
            "reward_tracking": tracking,
            "reward_tracking_abs": tracking_abs,
            "reward_velocity": velocity,
            "reward_effort": effort,
            "reward_termination": termination,
            "tau": out[6:9],
            "disturbance": out[9:12],
            "ee_position": out[12:15],
            "time": float(out[15]),
            "runaway": code & 1 == 1,
        }
        if self.render_mode == "human":
            self.render()
        return obs, reward, _TERMINATED[code], _TRUNCATED[code], info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode (``seed`` seeds ``np_random``; ``options``: see Starting State); return (obs, info)."""
        super().reset(seed=seed)
        self._start_episode(self.np_random, options)
        if self.render_mode == "human":
            self.render()
        return self._observe(), self._reset_info()

    def render(self) -> np.ndarray | None:
        """Draw the arm and the target: an RGB frame (``"rgb_array"``), a window (``"human"``) or None."""
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'You can specify the render_mode at initialization, e.g. gym.make("Arm3DOF-v0", render_mode="rgb_array")'
            )
            return None
        if self._renderer is None:
            self._renderer = ArmRenderer(self.render_mode, self.model.params, self.metadata["render_fps"])
        k = min(int(self._st[E.S_K]), self.max_episode_steps)
        return self._renderer.render(self._st[:3].copy(), self._ref[k, :3].copy(), float(self._times[k]))

    def close(self) -> None:
        """Close the renderer's figure, if one was opened."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- State --------------------------------------------------------------------------

    @property
    def q(self) -> np.ndarray:
        """Joint angles [rad] (a copy)."""
        return self._st[0:3].copy()

    @property
    def qd(self) -> np.ndarray:
        """Joint rates [rad/s] (a copy)."""
        return self._st[3:6].copy()

    @property
    def time(self) -> float:
        """Time since the start of the episode [s]."""
        return float(self._times[min(int(self._st[E.S_K]), self.max_episode_steps)])

    def observation(self, q: Any, qd: Any, r: Any, rd: Any) -> np.ndarray:
        """Return the observation ``step`` gives at joint state (q, qd) with reference (r, rd).

        For running a policy outside the environment (e.g. through :func:`arm3dof.simulate`
        with :class:`arm3dof.envs.SampledPolicy`): float32, clipped to the bounds.
        """
        x = np.concatenate([np.asarray(v, dtype=np.float64).reshape(3) for v in (q, qd, r, rd)])
        x = np.nan_to_num(x, nan=0.0)
        high = self.observation_space.high.astype(np.float64)
        return np.clip(x, -high, high).astype(np.float32)

    def command_torque(self, action: Any, q: Any, qd: Any) -> np.ndarray:
        """Return the torque [N m] that ``action`` commands at joint state (q, qd), before saturation.

        The same compiled code as ``step`` (torque mode: ``torque_limit * clip(a, -1, 1)``;
        chi mode: feedback linearization with the nominal model).
        """
        return self._command_torque(self._cfg, action, q, qd)

    def _command_torque(self, cfg: np.ndarray, action: Any, q: Any, qd: Any) -> np.ndarray:
        a = _real_array(action, "action")
        if a.shape != _SHAPE3:
            raise ValueError(f"action must have shape (3,), got shape {a.shape}: {action!r}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        x = np.concatenate([np.asarray(q, dtype=np.float64).reshape(3), np.asarray(qd, dtype=np.float64).reshape(3)])
        tau = np.empty(3)
        E.command_torque(cfg, x, a, tau)
        return tau

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # figures are neither picklable nor worth copying
        return state

    # -- Helpers --------------------------------------------------------------------------

    def _make_cfg(self, action_mode: str, nominal_model: ArmModel, chi_limit: float) -> np.ndarray:
        w = self.reward_weights
        cfg = np.zeros(E.CFG_SIZE)
        cfg[E.C_MODEL] = self.model.kernel_id
        cfg[E.C_NOM_MODEL] = nominal_model.kernel_id
        cfg[E.C_ACTION_MODE] = E.ACTION_CHI if action_mode == "chi" else E.ACTION_TORQUE
        cfg[E.C_NSUB] = self.n_sub
        cfg[E.C_DT] = self.integration_dt
        cfg[E.C_TAU_LIM] = self.torque_limit
        cfg[E.C_CHI_LIM] = chi_limit
        cfg[E.C_W_TRACK] = w.tracking
        cfg[E.C_W_ABS] = w.tracking_abs
        cfg[E.C_W_VEL] = w.velocity
        cfg[E.C_W_EFFORT] = w.effort
        cfg[E.C_W_TERM] = w.termination
        cfg[E.C_QLIM] = self.angle_bound
        cfg[E.C_QDLIM] = self.velocity_bound
        cfg[E.C_NSTEPS] = cfg[E.C_TRUNC] = self.max_episode_steps
        cfg[E.C_P : E.C_NP] = self.model._P
        cfg[E.C_NP : E.CFG_SIZE] = nominal_model._P
        return cfg

    def _vec3_option(self, options: Mapping[str, Any], name: str, bound: float) -> np.ndarray | None:
        if name not in options:
            return None
        try:
            raw = np.asarray(options[name])
            # booleans and text are refused, as in step(): True is not 1 rad
            value = raw.astype(np.float64) if raw.dtype.kind in "fiu" else np.full(1, np.nan)
        except (TypeError, ValueError):
            value = np.full(1, np.nan)
        if value.shape != _SHAPE3 or not np.all(np.isfinite(value)) or np.any(np.abs(value) > bound):
            raise ValueError(f"options[{name!r}] must be 3 finite values within +-{bound:.4g}, got {options[name]!r}")
        return value

    def _start_episode(self, rng: np.random.Generator, options: Mapping[str, Any] | None) -> None:
        """Fill the state and the episode's tables in place (the vector env shares them)."""
        options = {} if options is None else options
        if not isinstance(options, Mapping):
            raise TypeError(f"options must be a dict or None, got {options!r}")
        unknown = sorted(set(options) - set(_OPTION_KEYS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; expected some of {list(_OPTION_KEYS)}")
        q0 = self._vec3_option(options, "q0", self.reference_bound)
        qd0 = self._vec3_option(options, "qd0", self.velocity_bound)
        target = self._vec3_option(options, "target", self.reference_bound)
        if target is not None and not self._step_like:
            raise ValueError("options['target'] needs a step or random reference")
        if self._random_reference:
            drawn_target = rng.uniform(RANDOM_LOW, RANDOM_HIGH)
            drawn_start = rng.uniform(RANDOM_LOW, RANDOM_HIGH)
            target = drawn_target if target is None else target
            q0 = drawn_start if q0 is None else q0
        if target is not None:
            self._ref[:, :3] = target
            self._ref[:, 3:] = 0.0
        elif self._ref_template is not None:
            self._ref[:] = self._ref_template
        disturbance = self.disturbance
        if self.plants is not None:
            factors = self.plants.draw(rng)[0]
            self.plant = type(self.model)(PlantDistribution.apply(self.model.params, factors))
            self._cfg[E.C_P : E.C_NP] = self.plant._P  # in place: the vector env steps this row
            self._plant_factors = factors
            if disturbance.payload is not None:
                pulse = disturbance.payload
                amplitude = tuple(factors[3] * a for a in pulse.amplitude)
                disturbance = dataclasses.replace(disturbance, payload=dataclasses.replace(pulse, amplitude=amplitude))
        if disturbance is not self.disturbance or disturbance.is_random:
            self._dist[:] = disturbance.table(self._dist_times, rng)
            accel = getattr(self, "_accel", None)
            if accel is not None:
                accel[:] = self._dist
        st = self._st
        st[:] = 0.0
        if q0 is not None:
            st[0:3] = q0
        if qd0 is not None:
            st[3:6] = qd0

    def _observe(self) -> np.ndarray:
        k = min(int(self._st[E.S_K]), self.max_episode_steps)
        return np.concatenate([self._st[:6], self._ref[k]]).astype(np.float32)

    def _reset_info(self) -> dict[str, Any]:
        st = self._st
        info = {"time": 0.0, "ee_position": np.array(E.end_effector(self._cfg[E.C_P : E.C_NP], st[0], st[1], st[2]))}
        if self.plants is not None:
            info["plant"] = self._plant_factors.copy()
        return info

    def _step_error(self, code: int, action: Any) -> Exception:
        if code == E.ERR_NONFINITE:
            return ValueError(f"action must be finite, got {action!r} (the state is unchanged)")
        return RuntimeError(
            f"the episode ended at t = {self.episode_seconds} s (episode_seconds); call reset() before stepping again"
        )
