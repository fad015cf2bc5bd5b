"""A trained stable-baselines3 policy as a :class:`~arm3dof.simulation.SampledController`.

:class:`PolicyController` turns the simulator's sample (t, q, qd, r, rd) into exactly the
observation ``Arm3DOF-v0`` would have given the agent (clipped to the environment's
bounds, float32), applies the same feature wrapper and observation normalisation as in
training, takes the deterministic action and maps it to torque as the environment does:
``tau = torque_limit * clip(a, -1, 1)``, or through feedback linearization (eq. 4.2)
``tau = M_nom(q) chi + h_nom(q, qd)`` with ``chi = chi_limit * clip(a, -1, 1)``. Run by
:func:`arm3dof.simulate` (torque held over ``control_period``, RK4 of ``dt`` underneath),
a policy gives the same trajectory as stepping the environment with it.

A policy directory (what ``arm3dof train-rl --out DIR`` writes) holds

* ``model.zip``: the SB3 model;
* ``vecnormalize.pkl``: SB3's ``VecNormalize`` statistics (absent without normalisation);
* ``config.json``: the full training configuration (algorithm, hyperparameters, the
  environment's keyword arguments, the observation features, seeds).
"""

from __future__ import annotations

import json
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof.agents.wrappers import OBSERVATIONS, tracking_features

__all__ = [
    "CONFIG_FILE",
    "MODEL_FILE",
    "NORMALIZE_FILE",
    "PolicyController",
    "load_policy",
    "read_policy_config",
]

MODEL_FILE = "model.zip"
NORMALIZE_FILE = "vecnormalize.pkl"
CONFIG_FILE = "config.json"


def read_policy_config(directory: str | Path) -> dict[str, Any]:
    """``config.json`` of a policy directory; ValueError naming what is missing or wrong."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ValueError(f"policy directory {str(directory)!r} does not exist")
    path = directory / CONFIG_FILE
    if not path.is_file():
        raise ValueError(f"policy directory {str(directory)!r} has no {CONFIG_FILE}")
    try:
        config = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {str(path)!r}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{str(path)!r} is not valid JSON: {exc.msg} (line {exc.lineno})") from None
    missing = [k for k in ("algo", "env_kwargs", "observation", "normalize", "env_bounds") if k not in config]
    if not isinstance(config, dict) or missing:
        raise ValueError(f"{str(path)!r} is not a train-rl config (missing {missing})")
    if not (directory / MODEL_FILE).is_file():
        raise ValueError(f"policy directory {str(directory)!r} has no {MODEL_FILE}")
    if config["normalize"] and not (directory / NORMALIZE_FILE).is_file():
        raise ValueError(f"policy directory {str(directory)!r} has no {NORMALIZE_FILE} (trained with normalisation)")
    return config


class PolicyController:
    """A trained agent run as a sampled controller (``control_period``, ``reset``, ``__call__``).

    Parameters
    ----------
    model
        A stable-baselines3 model (``predict(obs, deterministic=True)``).
    normalizer
        The training ``VecNormalize`` (only its ``normalize_obs`` is used) or None.
    env_kwargs
        The environment's keyword arguments in training (``action``, ``torque_limit``,
        ``chi_limit``, ``nominal_model``, ``model``, ``control_period``).
    observation
        ``"tracking"`` (:class:`~arm3dof.agents.wrappers.TrackingObservation`) or ``"raw"``.
    env_bounds
        ``(angle_bound, velocity_bound)`` of the training environment's observation, which
        clips a runaway state before the agent sees it.
    deterministic
        Take the policy's mean action (default) rather than a sample.
    """

    def __init__(
        self,
        model: Any,
        *,
        normalizer: Any = None,
        env_kwargs: Mapping[str, Any] | None = None,
        observation: str = "tracking",
        env_bounds: tuple[float, float] = (2 * np.pi, 50.0),
        deterministic: bool = True,
        name: str = "rl",
    ) -> None:
        from arm3dof.model.dynamics import make_model

        env_kwargs = dict(env_kwargs or {})
        if observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {observation!r}; expected one of {list(OBSERVATIONS)}")
        self.model = model
        self.normalizer = normalizer
        self.observation = observation
        self.deterministic = bool(deterministic)
        self.name = name
        self.control_period = float(env_kwargs.get("control_period", 1e-2))
        self.action = env_kwargs.get("action", "torque")
        if self.action not in ("torque", "chi"):
            raise ValueError(f"unknown action {self.action!r}; expected 'torque' or 'chi'")
        plant = make_model(env_kwargs.get("model", "thesis"))
        limit = env_kwargs.get("torque_limit")
        self.torque_limit = float(plant.params.torque_limit if limit is None else limit)
        self.chi_limit = float(env_kwargs.get("chi_limit", 100.0))
        nominal = env_kwargs.get("nominal_model")
        self.nominal_model = plant if nominal is None else make_model(nominal)
        self.angle_bound, self.velocity_bound = (float(b) for b in env_bounds)
        self.last_action = np.zeros(3, dtype=np.float32)

    @classmethod
    def load(cls, directory: str | Path, *, deterministic: bool = True) -> PolicyController:
        """Load what ``arm3dof train-rl --out DIR`` wrote (see the module docstring)."""
        return load_policy(directory, deterministic=deterministic)

    def reset(self) -> None:
        """Nothing to reset: the policies are feed-forward (no recurrent state)."""
        self.last_action = np.zeros(3, dtype=np.float32)

    def observe(self, q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray) -> np.ndarray:
        """The agent's (normalised) input at a sample, as the environment and wrappers build it."""
        qa, va = self.angle_bound, self.velocity_bound
        raw = np.concatenate(
            [
                np.nan_to_num(np.clip(q, -qa, qa), nan=0.0),
                np.nan_to_num(np.clip(qd, -va, va), nan=0.0),
                r,
                rd,
            ],
            axis=-1,  # single samples (3,) or batches (N, 3) alike
        ).astype(np.float32)
        obs = tracking_features(raw) if self.observation == "tracking" else raw
        if self.normalizer is not None:
            obs = self.normalizer.normalize_obs(obs)
        return obs

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The policy's action in [-1, 1]^3 (float32) for one normalised observation."""
        action, _ = self.model.predict(obs, deterministic=self.deterministic)
        return np.asarray(action, dtype=np.float32).reshape(3)

    def torque(self, action: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Commanded torque [N m] of an action, as ``Arm3DOF-v0`` computes it."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        if self.action == "torque":
            return a * self.torque_limit
        from arm3dof.model import _kernels as K

        chi = a * self.chi_limit
        nom = self.nominal_model
        m11, m22, m23, m32, m33, h1, h2, h3 = K.model_terms(
            nom.kernel_id,
            float(q[1]),
            float(q[2]),
            float(qd[0]),
            float(qd[1]),
            float(qd[2]),
            K.sgn(float(qd[0])),
            K.sgn(float(qd[1])),
            K.sgn(float(qd[2])),
            nom._P,
        )
        return np.array(
            [m11 * chi[0] + h1, m22 * chi[1] + m23 * chi[2] + h2, m32 * chi[1] + m33 * chi[2] + h3],
            dtype=np.float64,
        )

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray) -> np.ndarray:
        action = self.act(self.observe(q, qd, r, rd))
        self.last_action = action
        return self.torque(action, q, qd)

    def describe(self) -> dict[str, Any]:
        """JSON-ready description (the ``run.controller`` entry of the metrics document)."""
        return {
            "kind": "rl",
            "name": self.name,
            "action": self.action,
            "observation": self.observation,
            "control_period": self.control_period,
            "torque_limit": self.torque_limit,
            "chi_limit": self.chi_limit if self.action == "chi" else None,
            "nominal_model": self.nominal_model.name if self.action == "chi" else None,
            "deterministic": self.deterministic,
        }


def _load_model(algo: str, path: Path):
    from arm3dof.agents.config import algorithm_class

    cls = algorithm_class(algo)
    # Schedules are pickled closures; a constant replaces them (they only matter in training).
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    return cls.load(path, device="cpu", custom_objects=custom)


def load_policy(directory: str | Path, *, deterministic: bool = True) -> PolicyController:
    """A :class:`PolicyController` from a policy directory (``train-rl --out DIR``)."""
    directory = Path(directory)
    config = read_policy_config(directory)
    model = _load_model(config["algo"], directory / MODEL_FILE)
    normalizer = None
    if config["normalize"]:
        with open(directory / NORMALIZE_FILE, "rb") as fh:
            normalizer = pickle.load(fh)
        normalizer.training = False
        normalizer.norm_reward = False
    return PolicyController(
        model,
        normalizer=normalizer,
        env_kwargs=config["env_kwargs"],
        observation=config["observation"],
        env_bounds=tuple(config["env_bounds"]),
        deterministic=deterministic,
        name=config.get("name", directory.name),
    )
