"""Policies trained outside ``arm3dof train-rl``: an rl-zoo3 log folder or a Stable-Baselines3 ``model.zip``.

``arm3dof evaluate --policy`` and ``arm3dof robustness --controller rl --policy`` read a
policy directory (``policy.npz`` and ``config.json``, :mod:`arm3dof.agents.policy`). A run
of rl-zoo3 (``python -m rl_zoo3.train --env Arm3DOF-v0 ...``) or of plain SB3
(``model.save("ppo_arm")``) leaves SB3's pickles instead, which :func:`resolve_policy`
converts once into such a directory:

1. **Recognise** the source without unpickling anything. An rl-zoo3 run folder
   (``logs/ppo/Arm3DOF-v0_1/``) holds ``<env>.zip`` (or ``best_model.zip``) and
   ``<env>/args.yml`` with the algorithm and the environment's keyword arguments;
   ``<env>/vecnormalize.pkl`` when it trained with ``normalize``. A ``model.zip`` is
   SB3's zip archive: its ``data`` member is JSON, which gives the algorithm (SAC's and
   TD3's policy modules, PPO's ``clip_range``) and the observation's size (12: the raw
   observation of ``Arm3DOF-v0``; 9: train-rl's tracking features). A ``vecnormalize.pkl``
   beside a bare ``model.zip`` is taken as its normalisation.
2. **Convert**, only with ``trust_pickle=True`` (``--trust-pickle``: unpickling a file can
   run arbitrary code): load the model (and normaliser) with SB3 and write the
   deterministic actor as ``policy.npz`` (plain arrays) with a ``config.json`` that
   records the source file and its SHA-256. An rl-zoo3 folder receives the two files
   itself; a bare ``NAME.zip`` gets them in a folder ``NAME-policy/`` beside it.
3. **Reuse**: a source whose converted directory exists, with the same SHA-256, is read
   from ``policy.npz`` with no pickle and no flag.

A bare ``model.zip`` says nothing about the environment it was trained on: it is taken as
trained on ``gym.make("Arm3DOF-v0")`` with the default arguments (raw torque, 10 ms), or
with train-rl's tracking features when its observation has 9 entries.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym

from arm3dof._io import atomic_write_bytes, dumps_json, read_json
from arm3dof.agents.network import POLICY_FILE, network_from_sb3
from arm3dof.agents.policy import CONFIG_FILE, MODEL_FILE, NORMALIZE_FILE, _load_sb3
from arm3dof.envs.arm import Arm3DOFEnv

__all__ = ["CONVERTED_SUFFIX", "ZOO_ENV_ID", "resolve_policy"]

ZOO_ENV_ID = "Arm3DOF-v0"  #: the environment id rl-zoo3 names its files after
CONVERTED_SUFFIX = "-policy"  #: NAME.zip -> NAME-policy/
_ALGOS = ("ppo", "sac", "td3")
_MAX_DATA_BYTES = 50_000_000  # the JSON member of an SB3 zip (observations included) stays far below this


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _zip_data(path: Path) -> dict[str, Any]:
    """Read the JSON ``data`` member of an SB3 zip (no pickle is read); ValueError if it is not one."""
    try:
        with zipfile.ZipFile(path) as archive:
            info = archive.getinfo("data")
            if info.file_size > _MAX_DATA_BYTES:
                raise ValueError(f"{str(path)!r}: its data member is {info.file_size} bytes")
            data = json.loads(archive.read(info))
    except (zipfile.BadZipFile, KeyError, UnicodeDecodeError, json.JSONDecodeError, OSError) as exc:
        raise ValueError(f"{str(path)!r} is not a Stable-Baselines3 model.zip ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{str(path)!r} is not a Stable-Baselines3 model.zip (its data is not an object)")
    return data


def _algo_of(data: dict[str, Any], path: Path) -> str:
    module = str((data.get("policy_class") or {}).get("__module__", ""))
    for algo in ("sac", "td3"):
        if f"stable_baselines3.{algo}." in module:
            return algo
    if module == "stable_baselines3.common.policies" and "clip_range" in data:
        return "ppo"
    raise ValueError(f"{str(path)!r}: cannot tell its algorithm (arm3dof evaluates {', '.join(_ALGOS)})")


def _observation_size(data: dict[str, Any], path: Path) -> int:
    shape = (data.get("observation_space") or {}).get("_shape")
    if shape not in ([12], [9]):
        raise ValueError(f"{str(path)!r}: observation shape {shape!r}; Arm3DOF-v0's is [12] (or [9] tracking)")
    return shape[0]


def _zoo_yaml(path: Path) -> dict[str, Any]:
    """rl-zoo3's ``args.yml``: a YAML ``OrderedDict`` of the command's arguments, read as data."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def ordered(loader, node):  # !!python/object/apply:collections.OrderedDict [[[k, v], ...]]
        (pairs,) = loader.construct_sequence(node, deep=True)
        return {str(k): v for k, v in pairs}

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered)
    try:
        doc = yaml.load(path.read_text(), Loader=Loader)  # a SafeLoader plus one data-only tag
    except (yaml.YAMLError, ValueError, TypeError) as exc:
        raise ValueError(f"{str(path)!r} is not rl-zoo3's args.yml ({type(exc).__name__})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{str(path)!r} is not rl-zoo3's args.yml (not a mapping)")
    return doc


def _env_bounds(env_kwargs: dict[str, Any]) -> list[float]:
    """Return the observation bounds (angle, rate) of ``Arm3DOF-v0`` with these arguments, as train-rl records them."""
    try:
        env = Arm3DOFEnv(**env_kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"the run's env_kwargs {env_kwargs!r} do not make Arm3DOF-v0: {exc}") from None
    space = env.observation_space
    assert isinstance(space, gym.spaces.Box)  # the environment's own, always a Box
    return [float(space.high[0]), float(space.high[3])]


def _zoo_source(folder: Path) -> tuple[Path, dict[str, Any]] | None:
    """(model zip, config without network) of an rl-zoo3 run folder, or None if it is not one."""
    args_file = folder / ZOO_ENV_ID / "args.yml"
    models = [folder / f"{ZOO_ENV_ID}.zip", folder / "best_model.zip"]
    model = next((m for m in models if m.is_file()), None)
    if model is None or not args_file.is_file():
        return None
    args = _zoo_yaml(args_file)
    algo = str(args.get("algo", "")).lower()
    if algo not in _ALGOS:
        raise ValueError(f"{str(args_file)!r}: algorithm {args.get('algo')!r}; arm3dof evaluates {', '.join(_ALGOS)}")
    env_id = str(args.get("env", ""))
    if env_id.split(":")[-1] != ZOO_ENV_ID:
        raise ValueError(f"{str(args_file)!r}: trained on {env_id!r}, not {ZOO_ENV_ID}")
    env_kwargs = args.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{str(args_file)!r}: env_kwargs must be a mapping, got {env_kwargs!r}")
    normalizer = folder / ZOO_ENV_ID / NORMALIZE_FILE
    return model, {"algo": algo, "env_kwargs": dict(env_kwargs), "normalizer": normalizer}


def _converted(directory: Path, digest: str) -> bool:
    config = directory / CONFIG_FILE
    if not ((directory / POLICY_FILE).is_file() and config.is_file()):
        return False

    try:
        doc = read_json(config)
    except ValueError:
        return False
    return isinstance(doc, dict) and isinstance(doc.get("source"), dict) and doc["source"].get("sha256") == digest


def resolve_policy(path: str | Path, *, trust_pickle: bool = False) -> tuple[Path, str | None]:
    """Return a policy directory for ``path``, converting an rl-zoo3 folder or an SB3 zip once (see the module doc).

    Returns
    -------
    (directory, note)
        The directory to load with :func:`arm3dof.agents.policy.load_policy` and, when this
        call converted something, a line saying what it wrote (None otherwise).

    Raises
    ------
    ValueError
        ``path`` is none of the three, is malformed, or needs converting without ``trust_pickle``.
    """
    path = Path(path)
    if not path.exists() or (path.is_dir() and (path / CONFIG_FILE).is_file()):
        return path, None  # train-rl's directory, one converted before, or nothing (read_policy_config says so)
    if path.is_dir():
        found = _zoo_source(path)
        if found is None:
            return path, None  # let read_policy_config name what is missing
        model, info = found
        target, kind = path, "an rl-zoo3 log folder"
    elif path.is_file() and path.suffix == ".zip":
        model = path
        normalizer = path.with_name(NORMALIZE_FILE)
        info = {"algo": None, "env_kwargs": {}, "normalizer": normalizer}
        target, kind = path.with_name(path.stem + CONVERTED_SUFFIX), "a Stable-Baselines3 model"
    else:
        raise ValueError(f"{str(path)!r} is neither a policy directory, an rl-zoo3 log folder nor an SB3 .zip")
    data = _zip_data(model)
    algo = _algo_of(data, model)
    if info["algo"] is not None and info["algo"] != algo:
        raise ValueError(f"{str(model)!r} holds a {algo} model, its args.yml says {info['algo']}")
    n_obs = _observation_size(data, model)
    digest = _sha256(model)
    if _converted(target, digest):
        return target, None
    if not trust_pickle:
        raise ValueError(
            f"{str(path)!r} is {kind} (SB3 pickles): converting it to {POLICY_FILE} unpickles them; "
            "pass --trust-pickle, only for files you trust"
        )
    normalize = info["normalizer"].is_file()
    config = {
        "algo": algo,
        "env_kwargs": info["env_kwargs"],
        "observation": "raw" if n_obs == 12 else "tracking",
        "normalize": {"norm_obs": True, "norm_reward": False} if normalize else None,
        "env_bounds": _env_bounds(info["env_kwargs"]),
        "name": re.sub(r"[^A-Za-z0-9_.-]", "_", path.stem if path.is_file() else f"{algo}_{path.name}"),
        "source": {"kind": kind.split(" ", 1)[1], "path": str(model), "sha256": digest},
    }
    _write_converted(target, model, info["normalizer"] if normalize else None, config)
    return (
        target,
        f"converted {kind}, {str(path)!r}, to {str(target / POLICY_FILE)!r} (read without pickle next time)",
    )


def _write_converted(target: Path, model: Path, normalizer: Path | None, config: dict[str, Any]) -> None:
    """Unpickle the model (and normaliser) with SB3 and write ``policy.npz`` and ``config.json`` as one set."""
    with tempfile.TemporaryDirectory() as tmp:  # _load_sb3 reads a directory's model.zip and vecnormalize.pkl
        staged = Path(tmp)
        shutil.copyfile(model, staged / MODEL_FILE)
        if normalizer is not None:
            shutil.copyfile(normalizer, staged / NORMALIZE_FILE)
        network = network_from_sb3(*_load_sb3(config["algo"], staged, normalizer is not None))
    # beside the run's own files (an rl-zoo3 folder holds folders too, so not a result set of its own): each
    # file written whole and renamed into place, the policy last, so that a policy.npz always has its config
    atomic_write_bytes(target / CONFIG_FILE, dumps_json(config).encode())
    atomic_write_bytes(target / POLICY_FILE, network.to_bytes())
