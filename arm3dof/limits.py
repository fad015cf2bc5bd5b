"""Every size limit of arm3dof, in one place, with the checks that apply them before any allocation.

A request over one of these limits would take minutes to hours or more memory than a
workstation has (the sizes below say how much); it is refused with a ``ValueError`` naming
the value before anything is allocated, by every entry point that could receive it: the
commands (their flags and the files they read), the public API (:func:`arm3dof.simulation`'s
runners, :class:`arm3dof.tuning` configs), the environment's constructor and its vector
env, and :class:`arm3dof.control.cmpc.ConstrainedMPC`. The README lists them.

This module sits at the bottom of the package (it imports nothing of arm3dof), so that
every layer can check the same numbers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "MAX_CONFIG_BYTES",
    "MAX_CONTROL_PERIOD",
    "MAX_ENVS",
    "MAX_EVAL_EPISODES",
    "MAX_GENERATIONS",
    "MAX_JSON_BYTES",
    "MAX_MPC_HORIZON",
    "MAX_PLANTS",
    "MAX_POLICY_BYTES",
    "MAX_POPULATION",
    "MAX_REFERENCE",
    "MAX_REFERENCE_RATE",
    "MAX_REWARD_WEIGHT",
    "MAX_STEPS",
    "MAX_THREADS",
    "MAX_TIMESTEPS",
    "check_count",
    "check_steps",
]

#: integration steps of one run (runs x steps for a batch): about 176 bytes a step, 1.8 GB
MAX_STEPS = 10_000_000
#: Monte Carlo plants of one evaluation or robust tuning: their noise tables take about 2.4 GB here
MAX_PLANTS = 10_000
#: GA population: one generation then takes minutes and its batch some GB
MAX_POPULATION = 20_000
#: GA generations
MAX_GENERATIONS = 100_000
#: environments of one vector env or one training run (one copy of the episode tables each)
MAX_ENVS = 1024
#: control periods predicted by ConstrainedMPC: building its QP grows as the cube of the horizon
MAX_MPC_HORIZON = 500
#: [s] longest control period of the env or ConstrainedMPC (the arm's fastest mode is ~0.1 s)
MAX_CONTROL_PERIOD = 1.0
#: [rad] largest reference angle (as :data:`arm3dof.model.kinematics.MAX_ANGLE`): float32 observations
MAX_REFERENCE = 1e6
#: [rad/s] largest reference rate
MAX_REFERENCE_RATE = 1e6
#: largest reward weight: with errors within the observation bounds every reward stays finite
MAX_REWARD_WEIGHT = 1e6
#: [bytes] a JSON file read from outside (gains, result files, configs of policies)
MAX_JSON_BYTES = 64 * 2**20
#: [bytes] a train-rl ``--config`` YAML file
MAX_CONFIG_BYTES = 2**20
#: [bytes] the arrays of a ``policy.npz`` once decompressed (MAX_LAYERS of MAX_WIDTH^2 float64: 2 GB is not read)
MAX_POLICY_BYTES = 256 * 2**20
#: compute threads of one command
MAX_THREADS = 256
#: environment steps of one RL training run
MAX_TIMESTEPS = 10**9
#: evaluation episodes of one policy evaluation
MAX_EVAL_EPISODES = 10_000


def check_count(name: str, value: Any, lowest: int, highest: int, why: str = "") -> int:
    """``value`` as an int in ``[lowest, highest]``; ValueError naming ``name`` and the value otherwise.

    Booleans and non-integral numbers are refused (``True`` is not one environment).
    """
    if isinstance(value, bool) or not _is_integer(value):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if value < lowest:
        raise ValueError(f"{name} must be at least {lowest}, got {value}")
    if value > highest:
        raise ValueError(f"{name} must be at most {highest}{f' ({why})' if why else ''}, got {value}")
    return value


def check_steps(seconds: float, dt: float, *, runs: int = 1, seconds_name: str = "seconds", dt_name: str = "dt") -> int:
    """Refuse ``runs`` runs of ``seconds`` at step ``dt`` over :data:`MAX_STEPS` steps; the steps of one run.

    Computed without overflow for any finite or infinite input (``dt=1e-300`` is refused, not
    an ``OverflowError``).
    """
    steps = float(seconds) / float(dt) if dt > 0 else math.inf
    if not math.isfinite(steps) or steps * runs > MAX_STEPS:
        shown = f"{steps:.4g}" if math.isfinite(steps) else "too many"
        lot = f" x {runs} runs" if runs > 1 else ""
        raise ValueError(
            f"{seconds_name} {seconds:g} at {dt_name} {dt:g} is {shown} steps{lot}; at most {MAX_STEPS} "
            f"(about {MAX_STEPS * 176 / 1e9:.2g} GB of trajectory) are simulated"
        )
    return round(steps)


def _is_integer(value: Any) -> bool:
    return isinstance(value, (int, np.integer))
