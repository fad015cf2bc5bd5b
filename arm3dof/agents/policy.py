"""A trained policy as a :class:`~arm3dof.simulation.SampledController`, evaluated without torch.

:class:`PolicyController` turns the simulator's sample (t, q, qd, r, rd) into exactly the
observation ``Arm3DOF-v0`` would have given the agent (clipped to the environment's
bounds, float32), applies the same feature wrapper and observation normalisation as in
training, takes the deterministic action and maps it to torque as the environment does:
``tau = torque_limit * clip(a, -1, 1)``, or through feedback linearization (eq. 4.2)
``tau = M_nom(q) chi + h_nom(q, qd)`` with ``chi = chi_limit * clip(a, -1, 1)``. Run by
:func:`arm3dof.simulate` (torque held over ``control_period``, RK4 of ``dt`` underneath),
a policy gives the same trajectory as stepping the environment with it.

The network runs in compiled float64 code (:mod:`arm3dof.agents.network`,
:func:`arm3dof.agents._kernels.policy_torque`), so an evaluation gives the same bits on
every x86-64 CPU and needs neither torch nor stable-baselines3.

A policy directory (what ``arm3dof train-rl --out DIR`` writes) holds

* ``policy.npz``: the deterministic actor and the observation statistics, plain arrays
  read with ``allow_pickle=False`` (what evaluation loads);
* ``config.json``: the full training configuration (algorithm, hyperparameters, the
  environment's keyword arguments, the observation features, seeds);
* ``model.zip`` and ``vecnormalize.pkl``: SB3's own files (pickles, for resuming training
  in SB3). They are read only by :func:`load_policy` with ``trust_pickle=True``
  (``arm3dof evaluate --trust-pickle``), for a directory of your own without
  ``policy.npz``: unpickling a file can run arbitrary code.
"""

from __future__ import annotations

import math
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof._io import read_json
from arm3dof.agents.config import algorithm_class
from arm3dof.agents.network import POLICY_FILE, PolicyNetwork, network_from_sb3
from arm3dof.agents.wrappers import OBSERVATIONS, tracking_features
from arm3dof.limits import MAX_CONTROL_PERIOD

__all__ = [
    "CONFIG_FILE",
    "MODEL_FILE",
    "NORMALIZE_FILE",
    "POLICY_FILE",
    "PolicyController",
    "export_policy",
    "load_policy",
    "read_policy_config",
]

MODEL_FILE = "model.zip"
NORMALIZE_FILE = "vecnormalize.pkl"
CONFIG_FILE = "config.json"
_CONFIG_TYPES: dict[str, type | tuple[type, ...]] = {
    "algo": str,
    "env_kwargs": dict,
    "observation": str,
    "normalize": (dict, type(None), bool),
}


def read_policy_config(directory: str | Path, *, trust_pickle: bool = False) -> dict[str, Any]:
    """``config.json`` of a policy directory, validated; ValueError naming what is missing or wrong.

    Without ``trust_pickle`` the directory must hold ``policy.npz``; with it, ``model.zip``
    (and ``vecnormalize.pkl`` when trained with normalisation) will do.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise ValueError(f"policy directory {str(directory)!r} does not exist")
    path = directory / CONFIG_FILE
    if not path.is_file():
        raise ValueError(f"policy directory {str(directory)!r} has no {CONFIG_FILE}")

    config = read_json(path)
    if not isinstance(config, dict):
        raise ValueError(f"{str(path)!r} is not a train-rl config (a JSON object)")
    missing = [k for k in ("algo", "env_kwargs", "observation", "normalize", "env_bounds") if k not in config]
    if missing:
        raise ValueError(f"{str(path)!r} is not a train-rl config (missing {missing})")
    for key, types in _CONFIG_TYPES.items():
        if not isinstance(config[key], types):
            raise ValueError(f"{str(path)!r}: {key!r} has the wrong type ({type(config[key]).__name__})")
    if config["observation"] not in OBSERVATIONS:
        raise ValueError(f"{str(path)!r}: unknown observation {config['observation']!r}")
    _check_env_kwargs(path, config["env_kwargs"])
    bounds = config["env_bounds"]
    if (
        not isinstance(bounds, list)
        or len(bounds) != 2
        or not all(isinstance(b, (int, float)) and not isinstance(b, bool) and 0 < b < 1e6 for b in bounds)
    ):
        raise ValueError(f"{str(path)!r}: env_bounds must be two positive numbers, got {bounds!r}")
    if (directory / POLICY_FILE).is_file():
        return config
    if not trust_pickle:
        raise ValueError(
            f"policy directory {str(directory)!r} has no {POLICY_FILE}"
            + (" (its SB3 pickles load only with --trust-pickle)" if (directory / MODEL_FILE).is_file() else "")
        )
    if not (directory / MODEL_FILE).is_file():
        raise ValueError(f"policy directory {str(directory)!r} has neither {POLICY_FILE} nor {MODEL_FILE}")
    if config["normalize"] and not (directory / NORMALIZE_FILE).is_file():
        raise ValueError(f"policy directory {str(directory)!r} has no {NORMALIZE_FILE} (trained with normalisation)")
    return config


#: env_kwargs of a policy's config.json: key -> (lowest, highest) of a positive number [SI units]
_ENV_NUMBERS = {
    "control_period": (0.0, MAX_CONTROL_PERIOD),
    "dt": (0.0, MAX_CONTROL_PERIOD),
    "episode_seconds": (0.0, 1e6),
    "torque_limit": (0.0, 1e6),
    "chi_limit": (0.0, 1e6),
}


def _check_env_kwargs(path: Path, env_kwargs: dict[str, Any]) -> None:
    """Check ``config.json``'s ``env_kwargs`` against the environment's types and ranges.

    Numbers must be JSON numbers (not ``true``, not text), finite and positive within the
    ranges of :data:`_ENV_NUMBERS` (a negative ``torque_limit`` would invert the policy's
    torques); ``action``, ``model`` and ``nominal_model`` must be known names. Errors name
    the file and the key.
    """
    # lazy: not at train-rl and evaluate's start-up: --help and argument errors stay light
    from arm3dof.model.dynamics import MODEL_NAMES

    for key, (lowest, highest) in _ENV_NUMBERS.items():
        value = env_kwargs.get(key)
        if value is None and key in ("torque_limit", "chi_limit", "dt", "episode_seconds"):
            continue
        if value is None and key == "control_period":
            continue
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        if not ok or not isinstance(value, (int, float)) or not lowest < value <= highest:  # (isinstance: narrows)
            raise ValueError(
                f"{str(path)!r}: env_kwargs.{key} must be a number in ({lowest:g}, {highest:g}], got {value!r}"
            )
    allowed = {"action": ("torque", "chi"), "model": MODEL_NAMES, "nominal_model": MODEL_NAMES}
    for key, names in allowed.items():
        value = env_kwargs.get(key)
        if value is not None and (not isinstance(value, str) or value not in names):
            raise ValueError(f"{str(path)!r}: env_kwargs.{key} must be one of {list(names)}, got {value!r}")


class PolicyController:
    """A trained agent run as a sampled controller (``control_period``, ``reset``, ``__call__``).

    Parameters
    ----------
    network
        The deterministic actor and its observation normalisation (:class:`PolicyNetwork`).
    env_kwargs
        The environment's keyword arguments in training (``action``, ``torque_limit``,
        ``chi_limit``, ``nominal_model``, ``model``, ``control_period``).
    observation
        ``"tracking"`` (:class:`~arm3dof.agents.wrappers.TrackingObservation`) or ``"raw"``.
    env_bounds
        ``(angle_bound, velocity_bound)`` of the training environment's observation, which
        clips a runaway state before the agent sees it.
    """

    def __init__(
        self,
        network: PolicyNetwork,
        *,
        env_kwargs: Mapping[str, Any] | None = None,
        observation: str = "tracking",
        env_bounds: tuple[float, float] = (2 * np.pi, 50.0),
        name: str = "rl",
    ) -> None:
        # lazy: not at train-rl and evaluate's start-up: --help and argument errors stay light
        from arm3dof.agents import _kernels as PK
        from arm3dof.model.dynamics import make_model

        env_kwargs = dict(env_kwargs or {})
        if not isinstance(network, PolicyNetwork):
            raise TypeError(f"network must be a PolicyNetwork, got {type(network).__name__}")
        if observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {observation!r}; expected one of {list(OBSERVATIONS)}")
        n_obs = 9 if observation == "tracking" else 12
        if network.n_inputs != n_obs or network.n_outputs != 3:
            raise ValueError(
                f"the network maps {network.n_inputs} inputs to {network.n_outputs} outputs; "
                f"observation {observation!r} needs {n_obs} -> 3"
            )
        self.network = network
        self.observation = observation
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
        cfg = np.zeros(PK.CFG_SIZE)
        cfg[PK.CFG_ANGLE] = self.angle_bound
        cfg[PK.CFG_VEL] = self.velocity_bound
        cfg[PK.CFG_TRACKING] = 1.0 if observation == "tracking" else 0.0
        cfg[PK.CFG_NORM] = 1.0 if network.normalize else 0.0
        cfg[PK.CFG_EPS] = network.epsilon
        cfg[PK.CFG_CLIP] = network.clip_obs
        cfg[PK.CFG_MODE] = PK.MODE_TORQUE if self.action == "torque" else PK.MODE_CHI
        cfg[PK.CFG_TAU] = self.torque_limit
        cfg[PK.CFG_CHI] = self.chi_limit
        self.kernel_config = cfg
        unit = np.ones(n_obs)
        # network.normalize (obs_mean set), spelled out so that the types narrow; obs_var is then set too
        self._mean = network.obs_mean if network.obs_mean is not None else np.zeros(n_obs)
        self._var = network.obs_var if network.obs_mean is not None and network.obs_var is not None else unit
        width = int(max(network.layout[:, 0].max(), network.layout[:, 1].max()))
        self._scratch = (np.empty(12), np.empty(width), np.empty(width))
        self.last_action = np.zeros(3)
        self.chi = np.full(3, np.nan)
        self._shared = (self.kernel_config, self.network.layout, self.network.params, self._mean, self._var)

    @classmethod
    def load(cls, directory: str | Path, *, trust_pickle: bool = False) -> PolicyController:
        """Load what ``arm3dof train-rl --out DIR`` wrote (see the module docstring)."""
        return load_policy(directory, trust_pickle=trust_pickle)

    def kernel_arguments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]:
        """``(cfg, layout, params, mean, var, nominal id, nominal parameters)`` of :func:`policy_torque`."""
        nom = self.nominal_model
        return (
            self.kernel_config,
            self.network.layout,
            self.network.params,
            self._mean,
            self._var,
            nom.kernel_id,
            nom._P,
        )

    @property
    def model(self):
        """The nominal model of the feedback linearization (the closed-loop driver's nominal model)."""
        return self.nominal_model

    def kernel_law(self) -> tuple:
        """``(POLICY_LAW, (), (cfg, layout, params, mean, var))`` for the compiled closed-loop driver."""
        # lazy: not at train-rl and evaluate's start-up: --help and argument errors stay light
        from arm3dof.agents._kernels import POLICY_LAW

        shared = self._shared
        return POLICY_LAW, np.empty(0), shared

    def reset(self) -> None:
        """Nothing to reset: the policies are feed-forward (no recurrent state)."""
        self.last_action = np.zeros(3)

    def observe(self, q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray) -> np.ndarray:
        """Form the agent's normalised input (float64) at a sample or a batch, as :func:`policy_torque` forms it."""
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
        return self.network.normalize_obs(obs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Return the policy's action in [-1, 1]^3 for normalised observations, (n_in,) or (n, n_in)."""
        return np.clip(self.network(obs), -1.0, 1.0)

    def torque(self, action: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Commanded torque [N m] of an action, as ``Arm3DOF-v0`` computes it (the compiled law's last step)."""
        # lazy: not at train-rl and evaluate's start-up: --help and argument errors stay light
        from arm3dof.agents._kernels import _action_torque

        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        f64 = np.float64
        q = np.ascontiguousarray(q, dtype=f64)
        qd = np.ascontiguousarray(qd, dtype=f64)
        nom = self.nominal_model
        tau = _action_torque(self.kernel_config, nom.kernel_id, nom._P, q, qd, a[0], a[1], a[2])
        return np.array(tau, dtype=np.float64)

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray) -> np.ndarray:
        """Return the torque [N m] the policy commands at one sample (the compiled law's code, from Python)."""
        # lazy: not at train-rl and evaluate's start-up: --help and argument errors stay light
        from arm3dof.agents._kernels import policy_torque

        f64 = np.float64
        action = np.empty(3)
        tau = policy_torque(
            *self.kernel_arguments(),
            np.ascontiguousarray(q, dtype=f64),
            np.ascontiguousarray(qd, dtype=f64),
            np.ascontiguousarray(r, dtype=f64),
            np.ascontiguousarray(rd, dtype=f64),
            *self._scratch,
            action,
        )
        self.last_action = action
        # The synthetic control applied (FL actions); a raw-torque policy has none (NaN).
        self.chi = action * self.chi_limit if self.action == "chi" else np.full(3, np.nan)
        return np.array(tau, dtype=np.float64)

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
            "deterministic": True,
        }


def _load_sb3(algo: str, directory: Path, normalize: bool):
    """SB3's model and VecNormalize from their pickles: runs pickle, trusted files only."""
    from stable_baselines3.common.vec_env import VecNormalize

    cls = algorithm_class(algo)
    # Schedules are pickled closures; a constant replaces them (they only matter in training).
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    try:
        model = cls.load(directory / MODEL_FILE, device="cpu", custom_objects=custom)
    except Exception as exc:  # any failure of SB3's loader on a malformed model.zip
        msg = f"{str(directory / MODEL_FILE)!r} is not an SB3 {algo} model ({type(exc).__name__}: {exc})"
        raise ValueError(msg) from None
    normalizer = None
    if normalize:
        with open(directory / NORMALIZE_FILE, "rb") as fh:
            normalizer = pickle.load(fh)  # only behind trust_pickle: trusted files
        if not isinstance(normalizer, VecNormalize):
            raise ValueError(
                f"{str(directory / NORMALIZE_FILE)!r} holds a {type(normalizer).__name__}, not a VecNormalize"
            )
        normalizer.training = False
        normalizer.norm_reward = False
    return model, normalizer


def export_policy(directory: str | Path) -> Path:
    """Write ``policy.npz`` of a policy directory from its SB3 pickles (trusted files only)."""
    directory = Path(directory)
    config = read_policy_config(directory, trust_pickle=True)
    model, normalizer = _load_sb3(config["algo"], directory, bool(config["normalize"]))
    network_from_sb3(model, normalizer).save(directory / POLICY_FILE)
    return directory / POLICY_FILE


def load_policy(directory: str | Path, *, trust_pickle: bool = False) -> PolicyController:
    """Load a :class:`PolicyController` from a policy directory (``train-rl --out DIR``).

    Reads ``policy.npz`` (no code can run). With ``trust_pickle=True`` a directory without
    it is read from SB3's pickles instead: only for files you trust.
    """
    directory = Path(directory)
    config = read_policy_config(directory, trust_pickle=trust_pickle)
    if (directory / POLICY_FILE).is_file():
        network = PolicyNetwork.load(directory / POLICY_FILE)
    else:
        network = network_from_sb3(*_load_sb3(config["algo"], directory, bool(config["normalize"])))
    if not isinstance(config["env_kwargs"], dict):
        raise ValueError(f"{str(directory / CONFIG_FILE)!r}: env_kwargs must be an object")
    return PolicyController(
        network,
        env_kwargs=config["env_kwargs"],
        observation=config["observation"],
        env_bounds=tuple(config["env_bounds"]),
        name=str(config.get("name", directory.name)),
    )


def policy_from_options(policy: str | Path | None = None, trust_pickle: bool = False) -> PolicyController:
    """Build the ``rl`` entry of the controller registry (:mod:`arm3dof.control.registry`).

    ``policy`` is the folder ``arm3dof train-rl`` wrote; ``trust_pickle`` reads a folder without
    ``policy.npz`` from its SB3 pickles.
    """
    if policy is None:
        raise ValueError("--controller rl needs --policy DIR")
    return load_policy(policy, trust_pickle=trust_pickle)
