"""Hyperparameter files in rl-zoo3's layout, read once at the command-line edge.

A file ``hyperparams/<algo>.yml`` maps an environment id to the keyword arguments of the
stable-baselines3 algorithm, plus the few keys rl-zoo3 itself consumes::

    Arm3DOF-v0:
      n_timesteps: !!float 1e5        # default --timesteps
      policy: 'MlpPolicy'
      n_envs: 1                       # default --n-envs
      normalize: "{'norm_obs': True, 'norm_reward': False}"   # VecNormalize (or true/false)
      learning_rate: lin_1e-3         # a number, or lin_<x> for a linear schedule to 0
      policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU)"
      noise_type: 'normal'            # TD3/SAC action noise (rl-zoo3 keys)
      noise_std: 0.1

rl-zoo3 evaluates the string values with ``eval``; here they are parsed by :mod:`ast`
into literals (plus ``dict(...)`` calls and ``nn.<Activation>`` names), so a file that
works with rl-zoo3 works here and nothing in it can run code. Unknown keys are rejected
against the algorithm's constructor before any training starts.
"""

from __future__ import annotations

import ast
import inspect
import math
import os
import stat
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof.agents.network import MAX_LAYERS, MAX_WIDTH
from arm3dof.limits import MAX_CONFIG_BYTES, MAX_TIMESTEPS

__all__ = [
    "ALGOS",
    "DEFAULT_ALGO",
    "ENV_ID",
    "HYPERPARAMS_DIR",
    "algorithm_class",
    "build_algo_kwargs",
    "default_hyperparams_path",
    "load_hyperparams",
    "parse_normalize",
    "parse_policy_kwargs",
    "parse_schedule",
]

#: environment the hyperparameter files are written for
ENV_ID = "Arm3DOF-v0"
#: algorithms ``train-rl --algo`` accepts
ALGOS = ("ppo", "sac", "td3")
#: the default: see reports/rl/README.md for the comparison that chose it
DEFAULT_ALGO = "ppo"
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"

#: keys rl-zoo3 consumes itself (not passed to the algorithm)
_ZOO_KEYS = ("n_timesteps", "policy", "n_envs", "normalize", "noise_type", "noise_std")
#: rl-zoo3 keys this project does not implement (rejected with a clear message)
_UNSUPPORTED_ZOO_KEYS = (
    "env_wrapper",
    "vec_env_wrapper",
    "frame_stack",
    "callback",
    "normalize_kwargs",
    "policy_delay_steps",
)
_ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid", "Softplus")
_NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")


def default_hyperparams_path(algo: str) -> Path:
    """Return the shipped hyperparameter file of ``algo`` (``hyperparams/<algo>.yml``)."""
    return HYPERPARAMS_DIR / f"{algo}.yml"


def algorithm_class(algo: str):
    """Return the stable-baselines3 class of ``algo`` ("sac", "ppo", "td3")."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; expected one of {', '.join(ALGOS)}")
    import stable_baselines3 as sb3

    return {"sac": sb3.SAC, "ppo": sb3.PPO, "td3": sb3.TD3}[algo]


def load_hyperparams(path: str | Path, env_id: str = ENV_ID) -> dict[str, Any]:
    """Read the section ``env_id`` of an rl-zoo3 style YAML file, as plain data.

    Raises
    ------
    ValueError
        If the file is missing, is not YAML, or has no mapping under ``env_id``.
    """
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"hyperparameter file {str(path)!r} does not exist")
    try:
        text = _read_config(path)
        _check_yaml_shape(yaml, text, path)
        doc = yaml.safe_load(text)
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"hyperparameter file {str(path)!r} is not valid YAML: {first}") from None
    if not isinstance(doc, dict) or env_id not in doc:
        keys = list(doc) if isinstance(doc, dict) else []
        raise ValueError(f"hyperparameter file {str(path)!r} has no section {env_id!r} (found {keys})")
    section = doc[env_id]
    if not isinstance(section, dict):
        raise ValueError(f"section {env_id!r} of {str(path)!r} must be a mapping, got {type(section).__name__}")
    for key in section:
        if not isinstance(key, str):
            raise ValueError(f"hyperparameter names must be strings, got {key!r} in {str(path)!r}")
        if key in _UNSUPPORTED_ZOO_KEYS:
            raise ValueError(f"hyperparameter {key!r} (rl-zoo3) is not supported by arm3dof train-rl")
    return dict(section)


#: deepest nesting of mappings and lists in a config (rl-zoo3's files use 3)
MAX_CONFIG_DEPTH = 16


def _read_config(path: Path) -> str:
    """Read a regular file's text, at most :data:`~arm3dof.limits.MAX_CONFIG_BYTES` (YAML parsing grows with size)."""
    with open(path, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise ValueError(f"hyperparameter file {str(path)!r} is not a regular file")
        data = fh.read(MAX_CONFIG_BYTES + 1)
    if len(data) > MAX_CONFIG_BYTES:
        raise ValueError(f"hyperparameter file {str(path)!r} is over {MAX_CONFIG_BYTES} bytes, the most that is read")
    return data.decode("utf-8")


def _check_yaml_shape(yaml: Any, text: str, path: Path) -> None:
    """Refuse aliases (an alias bomb grew to 4.4 GB) and nesting over :data:`MAX_CONFIG_DEPTH`, before building.

    Read from the parser's events, so nothing is constructed and no recursion can overflow.
    """
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.AliasEvent):
            raise ValueError(f"hyperparameter file {str(path)!r} uses a YAML alias (*{event.anchor}); write values out")
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_CONFIG_DEPTH:
                raise ValueError(f"hyperparameter file {str(path)!r} is nested deeper than {MAX_CONFIG_DEPTH} levels")
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1


# --------------------------------------------------------------------------- string values


def _literal(node: ast.AST, text: str) -> Any:
    """Evaluate a parsed rl-zoo3 value: literals, dict(...) calls, nn.<Activation>."""
    if isinstance(node, ast.Call):
        if not (isinstance(node.func, ast.Name) and node.func.id == "dict") or node.args:
            raise ValueError(f"only dict(key=value, ...) calls are allowed, got {text!r}")
        out = {}
        for kw in node.keywords:
            if kw.arg is None:
                raise ValueError(f"**-expansion is not allowed in {text!r}")
            out[kw.arg] = _literal(kw.value, text)
        return out
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in ("nn", "th", "torch"):
        if node.attr not in _ACTIVATIONS:
            raise ValueError(f"unknown activation {node.attr!r} in {text!r}; expected one of {list(_ACTIVATIONS)}")
        return f"nn.{node.attr}"
    if isinstance(node, ast.Dict):
        return {_literal(k, text): _literal(v, text) for k, v in zip(node.keys, node.values)}  # type: ignore[arg-type]
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_literal(e, text) for e in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    try:
        return ast.literal_eval(node)
    except ValueError:
        raise ValueError(f"cannot parse {text!r}: only literals, dict(...) and nn.<Activation> are allowed") from None


def _parse_text(value: Any) -> Any:
    if not isinstance(value, str):
        return value
    try:
        tree = ast.parse(value.strip(), mode="eval")
    except SyntaxError:
        raise ValueError(f"cannot parse {value!r}") from None
    return _literal(tree.body, value)


def parse_policy_kwargs(value: Any) -> dict[str, Any]:
    """``policy_kwargs`` as a JSON-able dict (activation functions kept as "nn.ReLU")."""
    if value is None:
        return {}
    parsed = _parse_text(value)
    if not isinstance(parsed, dict):
        raise ValueError(f"policy_kwargs must be a mapping or a dict(...) string, got {value!r}")
    return parsed


def parse_normalize(value: Any) -> dict[str, Any] | None:
    """``normalize``: false/None -> None, true -> observations only, or VecNormalize kwargs."""
    parsed = _parse_text(value)
    if parsed is None or parsed is False:
        return None
    if parsed is True:
        return {"norm_obs": True, "norm_reward": False}
    if not isinstance(parsed, dict):
        raise ValueError(f"normalize must be true, false or a mapping of VecNormalize options, got {value!r}")
    unknown = sorted(set(parsed) - set(_NORMALIZE_KEYS))
    if unknown:
        raise ValueError(f"unknown normalize option(s) {unknown}; expected {list(_NORMALIZE_KEYS)}")
    return {"norm_obs": True, "norm_reward": False, **parsed}


def parse_schedule(value: Any, name: str = "learning_rate") -> float | Callable[[float], float]:
    """Parse a positive number, or ``lin_<x>``: x * progress_remaining (1 at the start, 0 at the end)."""
    if isinstance(value, str) and value.startswith("lin_"):
        initial = _positive_number(value[4:], name)

        def schedule(progress_remaining: float) -> float:
            return progress_remaining * initial

        return schedule
    return _positive_number(value, name)


def _positive_number(value: Any, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or lin_<number>, got {value!r}") from None
    if not x > 0 or x == float("inf"):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return x


# --------------------------------------------------------------------------- to SB3 kwargs


def _policy_kwargs_to_sb3(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    from torch import nn

    def convert(v: Any) -> Any:
        if isinstance(v, str) and v.startswith("nn."):
            return getattr(nn, v[3:])
        if isinstance(v, dict):
            return {k: convert(x) for k, x in v.items()}
        return v

    return {k: convert(v) for k, v in kwargs.items()}


#: integer hyperparameters SB3 asserts on (or allocates by): their largest accepted value
_POSITIVE_INTS = {
    "batch_size": 2**20,
    "n_steps": 2**24,
    "n_epochs": 10_000,
    "buffer_size": 10**8,
    "gradient_steps": 10**6,
    "learning_starts": 10**9,
    "policy_delay": 10**6,
    "target_update_interval": 10**9,
}
_FRACTIONS = ("gamma", "gae_lambda", "tau")


#: real hyperparameters and their accepted range [lowest, highest] (beyond them training turns into NaN)
_REALS = {
    "learning_rate": (0.0, 1.0),
    "ent_coef": (0.0, 1e3),
    "vf_coef": (0.0, 1e3),
    "max_grad_norm": (0.0, 1e6),
    "clip_range": (0.0, 1e3),
    "clip_range_vf": (0.0, 1e3),
    "target_kl": (0.0, 1e6),
}
#: the SB3 policies for Arm3DOF-v0's Box observation (CnnPolicy needs images, MultiInputPolicy a Dict)
POLICIES = ("MlpPolicy",)


def _check_values(hyperparams: Mapping[str, Any], out: Mapping[str, Any]) -> None:
    """Types and ranges of the values SB3 and torch would only fail on later, or train into NaN with."""
    policy = hyperparams.get("policy", "MlpPolicy")
    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {list(POLICIES)} (Arm3DOF-v0 observes a vector), got {policy!r}")
    timesteps = hyperparams.get("n_timesteps")
    if timesteps is not None and (isinstance(timesteps, (int, float)) and not isinstance(timesteps, bool)):
        if not 1 <= timesteps <= MAX_TIMESTEPS:
            raise ValueError(f"n_timesteps must be in [1, {MAX_TIMESTEPS:.0e}], got {timesteps!r}")
    for key, (lowest, highest) in _REALS.items():
        value = out.get(key)
        if (
            value is None
            or callable(value)
            or (key == "ent_coef" and isinstance(value, str) and value.startswith("auto"))
        ):
            continue
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        if not ok or not lowest <= value <= highest:
            raise ValueError(
                f"hyperparameter {key} must be a finite number in [{lowest:g}, {highest:g}], got {value!r}"
            )
    if "learning_rate" in hyperparams and isinstance(hyperparams["learning_rate"], str):
        initial = (
            float(str(hyperparams["learning_rate"])[4:])
            if str(hyperparams["learning_rate"]).startswith("lin_")
            else None
        )
        if initial is not None and initial > _REALS["learning_rate"][1]:
            raise ValueError(f"hyperparameter learning_rate must start at most 1, got {hyperparams['learning_rate']!r}")
    arch = parse_policy_kwargs(hyperparams.get("policy_kwargs")).get("net_arch")
    if arch is not None:
        nets = arch.values() if isinstance(arch, dict) else [arch]
        for net in nets:
            ok = isinstance(net, (list, tuple)) and len(net) <= MAX_LAYERS - 1
            ok = ok and all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= MAX_WIDTH for w in net)
            if not ok:
                raise ValueError(
                    f"policy_kwargs net_arch must be lists of at most {MAX_LAYERS - 1} layer widths in "
                    f"[1, {MAX_WIDTH}], got {arch!r}"
                )
    normalize = parse_normalize(hyperparams.get("normalize"))
    for key in ("clip_obs", "clip_reward", "epsilon"):
        value = None if normalize is None else normalize.get(key)
        if value is None:
            continue
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        if not ok or not 0 < value <= 1e6:
            raise ValueError(f"normalize {key} must be a positive finite number (at most 1e6), got {value!r}")


def build_algo_kwargs(algo: str, hyperparams: Mapping[str, Any], n_actions: int = 3) -> dict[str, Any]:
    """Keyword arguments for the SB3 constructor from a hyperparameter section.

    The rl-zoo3 keys (``n_timesteps``, ``policy``, ``n_envs``, ``normalize``) are left out;
    ``noise_type``/``noise_std`` become ``action_noise``; strings become their values; any
    key the constructor does not take is rejected.
    """
    cls = algorithm_class(algo)
    params = inspect.signature(cls.__init__).parameters
    reserved = {"self", "env", "policy", "seed", "device", "verbose", "tensorboard_log", "_init_setup_model"}
    out: dict[str, Any] = {}
    for key, value in hyperparams.items():
        if key in _ZOO_KEYS:
            continue
        if key in reserved or key not in params:
            raise ValueError(f"unknown hyperparameter {key!r} for {cls.__name__}")
        if key == "policy_kwargs":
            out[key] = _policy_kwargs_to_sb3(parse_policy_kwargs(value))
        elif key in ("learning_rate", "clip_range", "clip_range_vf"):
            out[key] = parse_schedule(value, key)
        elif key == "train_freq" and isinstance(value, list):
            out[key] = tuple(value)
        else:
            out[key] = _parse_text(value) if key not in ("policy",) else value
        if key in _POSITIVE_INTS:
            v = out[key]
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= _POSITIVE_INTS[key]:
                raise ValueError(
                    f"hyperparameter {key} must be an integer in [1, {_POSITIVE_INTS[key]}], got {value!r}"
                )
        elif key in _FRACTIONS:
            v = out[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
                raise ValueError(f"hyperparameter {key} must be a number in [0, 1], got {value!r}")
    _check_values(hyperparams, out)
    noise_type = hyperparams.get("noise_type")
    if noise_type is not None:
        if "action_noise" not in params:
            raise ValueError(f"noise_type is not used by {cls.__name__}")
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        std = _positive_number(hyperparams.get("noise_std", 0.1), "noise_std")
        kinds = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}
        if noise_type not in kinds:
            raise ValueError(f"unknown noise_type {noise_type!r}; expected one of {list(kinds)}")
        out["action_noise"] = kinds[noise_type](mean=np.zeros(n_actions), sigma=std * np.ones(n_actions))
    return out
