"""``arm3dof train-rl``: train a stable-baselines3 agent on ``Arm3DOF-v0``.

Examples::

    arm3dof train-rl                                   # PPO, raw torques, random step targets
    arm3dof train-rl --algo sac --timesteps 50000 --out runs/sac
    arm3dof train-rl --action fl --out runs/ppo_fl     # actions = chi, through feedback linearization
    arm3dof train-rl --config my_ppo.yml --reward effort=0.1 --reward tracking=1
    arm3dof train-rl --plants --seed 1 --out runs/ppo_dr  # a new arm per episode (domain randomization)
    arm3dof train-rl --algo sac --plants --config arm3dof/agents/hyperparams/sac_plants.yml

Hyperparameters come from ``arm3dof/agents/hyperparams/<algo>.yml`` (rl-zoo3's layout,
see :mod:`arm3dof.agents.config`) or ``--config FILE``; ``--timesteps`` and ``--n-envs``
override its ``n_timesteps`` and ``n_envs``. torch runs on the CPU with a fixed number of
threads (``--threads``, default 1), the environments are seeded ``seed, seed + 1, ...``,
so the same command on the same machine gives the same parameters (``training.json``
records their SHA-256). ``--vec-env native`` steps the ``--n-envs`` environments in one
compiled call (:class:`arm3dof.agents.Arm3DOFSB3VecEnv`) instead of SB3's ``DummyVecEnv``
(the default, which trained the shipped policies): the trajectories, and so the trained
parameters, are the same bit for bit (``tests/test_agents.py``); the gain in env steps/s is
measured by ``benchmarks/bench_vec_sb3.py`` (largest for bare stepping, small for PPO and
SAC, where the networks take most of the time).

``--out DIR`` (default ``arm3dof-out/train-rl/ALGO-seedN`` under the current folder)
receives, as one result set swapped in whole once training has finished (:mod:`arm3dof._io`;
other files in ``DIR``, such as ``evaluate``'s plots, are kept):

``policy.npz`` (what evaluation reads), ``config.json``, SB3's ``model.zip`` and
``vecnormalize.pkl``, the training curve and evaluations, and ``training.json``: each file is
described in :mod:`arm3dof.agents.outputs`.

``--plants`` trains on the robustness study's uncertain arm (domain randomization): every
episode draws new link masses and payload pulse amplitude x U(1 - s_m, 1 + s_m) and friction
x U(1 - s_f, 1 + s_f) (``--mass-spread``, ``--friction-spread``: 0.3 and 0.5) from the
environment's seeded generator (``gym.make("Arm3DOF-v0", plants=...)``,
:mod:`arm3dof.model.plant_distribution`), and the defaults become the study's disturbance
and horizon (``--disturbance both --episode-seconds 10``), so that every episode meets the
payload pulse at 5-5.5 s; the targets stay ``--reference``'s (random by default). The policy still sees only the observation: it is trained to work
on every arm, not told which one it has.

Bad values exit with code 2 and one line on stderr before anything is trained or written. A run
whose training diverges (the policy's parameters or a rollout's values turn NaN or infinite,
e.g. ``policy_kwargs: dict(log_std_init=100)``) stops at once with one line naming the step and
the update's scales the file sets, exit code 2, and nothing written
(:class:`arm3dof.agents.train.TrainingDiverged`).
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from pathlib import Path
from typing import Any

from arm3dof.agents.config import (
    ALGOS,
    DEFAULT_ALGO,
    ENV_ID,
    HYPERPARAMS_DIR,
    build_algo_kwargs,
    default_hyperparams_path,
    load_hyperparams,
)
from arm3dof.agents.outputs import OUTPUT_FILES, write_outputs
from arm3dof.agents.train import DEFAULT_REWARD, VEC_ENVS, TrainConfig, check_env, train
from arm3dof.agents.wrappers import OBSERVATIONS
from arm3dof.commands._cli import (
    ArgumentParser,
    CommandError,
    DefaultPath,
    check_steps,
    check_writable_dir,
    non_negative_int,
    positive_float,
    positive_int,
    run_command,
    spread,
)
from arm3dof.limits import MAX_ENVS, MAX_EVAL_EPISODES, MAX_THREADS, MAX_TIMESTEPS

__all__ = ["build_parser", "main", "make_env_kwargs"]

PROG = "arm3dof train-rl"
#: parallel environments: each is an ``Arm3DOF-v0`` in this process (``DummyVecEnv``)
MAX_N_ENVS = MAX_ENVS
MODELS = ("thesis", "rigid_body")
REFERENCES = ("random", "step", "ramp", "sine")
DISTURBANCES = ("none", "payload", "noise", "both")
ACTIONS = ("torque", "fl")
DEFAULT_OUT = "arm3dof-out/train-rl"  # + /ALGO-seedN; never reports/: only `arm3dof report` writes there


def _reward_item(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number in {text!r}") from None
    if not math.isfinite(number) or number < 0:
        raise argparse.ArgumentTypeError(f"reward weight must be finite and non-negative, got {text!r}")
    return name, number


def build_parser() -> ArgumentParser:
    """Build the parser of ``arm3dof train-rl``."""
    p = ArgumentParser(prog=PROG, description="Train a stable-baselines3 agent on Arm3DOF-v0.")
    a = p.add_argument_group("agent")
    a.add_argument("--algo", choices=ALGOS, default=DEFAULT_ALGO, help=f"algorithm (default {DEFAULT_ALGO})")
    a.add_argument("--timesteps", type=positive_int, help="environment steps (default: the file's n_timesteps)")
    a.add_argument("--seed", type=non_negative_int, default=0, help="seed of the agent and environments (default 0)")
    a.add_argument("--n-envs", type=positive_int, help="parallel environments (default: the file's n_envs)")
    a.add_argument("--config", metavar="FILE", help="rl-zoo3 style YAML (default arm3dof/agents/hyperparams/ALGO.yml)")
    a.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1)")
    a.add_argument(
        "--vec-env",
        choices=VEC_ENVS,
        default="dummy",
        help="how the n-envs environments are stepped: SB3's DummyVecEnv, one Python step each (default, as the "
        "shipped policies were trained), or native, all in one compiled call (same trajectories for the same seed)",
    )
    e = p.add_argument_group("environment")
    e.add_argument("--model", choices=MODELS, default="thesis", help="plant model (default thesis)")
    e.add_argument("--reference", choices=REFERENCES, default="random", help="training targets (default random)")
    e.add_argument("--disturbance", choices=DISTURBANCES, help="thesis section 5.3 (default none; both with --plants)")
    e.add_argument(
        "--action", choices=ACTIONS, default="torque", help="torque: raw joint torques; fl: chi through feedback lin."
    )
    e.add_argument("--nominal-model", choices=MODELS, help="fl: model of the linearization (default: the plant's)")
    e.add_argument("--chi-limit", type=positive_float, help="fl: chi of a full action [rad/s^2] (default 100)")
    e.add_argument("--episode-seconds", type=positive_float, help="episode length [s] (default 5; 10 with --plants)")
    e.add_argument("--control-period", type=positive_float, default=0.01, help="action hold time [s] (default 0.01)")
    e.add_argument(
        "--reward",
        type=_reward_item,
        action="append",
        metavar="NAME=VALUE",
        help="reward weight (tracking, tracking_abs, velocity, effort, termination), repeatable; "
        "default tracking_abs=1 effort=0.01 termination=10, the others 0",
    )
    e.add_argument("--observation", choices=OBSERVATIONS, default="tracking", help="agent input (default tracking)")
    e.add_argument(
        "--plants",
        action="store_true",
        help="draw a new arm every episode from the robustness study's distribution (masses, payload, friction)",
    )
    e.add_argument("--mass-spread", type=spread, help="--plants: s_m, masses and pulse x U(1-s, 1+s) (0.3)")
    e.add_argument("--friction-spread", type=spread, help="--plants: s_f, friction x U(1-s, 1+s) (0.5)")
    o = p.add_argument_group("output")
    o.add_argument(
        "--out",
        metavar="DIR",
        help="output directory (default arm3dof-out/train-rl/ALGO-seedN, under the current folder)",
    )
    o.add_argument(
        "--eval-freq", type=non_negative_int, default=0, help="timesteps between evaluations (0: 10 per run)"
    )
    o.add_argument(
        "--eval-episodes", type=non_negative_int, default=5, help="random start/target pairs per evaluation (default 5)"
    )
    o.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def make_env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``gym.make`` keyword arguments (JSON-able) from the command line."""
    if args.action != "fl":
        given = [n for n in ("nominal_model", "chi_limit") if getattr(args, n) is not None]
        if given:
            names = ", ".join(f"--{n.replace('_', '-')}" for n in given)
            raise CommandError(f"{names} applies to --action fl only")
    if not args.plants:
        given = [n for n in ("mass_spread", "friction_spread") if getattr(args, n) is not None]
        if given:
            raise CommandError(f"{', '.join('--' + n.replace('_', '-') for n in given)} needs --plants")
    kw: dict[str, Any] = {
        "model": args.model,
        "reference": args.reference,
        "disturbance": args.disturbance or ("both" if args.plants else "none"),
        "control_period": args.control_period,
        "episode_seconds": args.episode_seconds or (10.0 if args.plants else 5.0),
        "action": "chi" if args.action == "fl" else "torque",
    }
    if args.plants:
        # lazy: not at train-rl's start-up: --help and argument errors stay light
        from arm3dof.model.plant_distribution import PlantDistribution

        spreads = {k: getattr(args, k) for k in ("mass_spread", "friction_spread") if getattr(args, k) is not None}
        kw["plants"] = PlantDistribution(**spreads).to_dict()
    if args.action == "fl":
        kw["nominal_model"] = args.nominal_model or args.model
        kw["chi_limit"] = 100.0 if args.chi_limit is None else args.chi_limit
    weights = dict(args.reward or ())
    if len(weights) != len(args.reward or ()):
        raise CommandError("--reward names a weight twice")
    kw["reward_weights"] = {**DEFAULT_REWARD, **weights}
    return kw


def _config_from_args(args: argparse.Namespace) -> TrainConfig:
    path = Path(args.config) if args.config else default_hyperparams_path(args.algo)
    hyper = load_hyperparams(path, ENV_ID)
    timesteps = args.timesteps if args.timesteps is not None else hyper.get("n_timesteps")
    if timesteps is None:
        raise CommandError(f"--timesteps not given and {str(path)!r} has no n_timesteps")
    timesteps = _as_positive_int(timesteps, "n_timesteps", path)
    n_envs = _as_positive_int(args.n_envs if args.n_envs is not None else hyper.get("n_envs", 1), "n_envs", path)
    if n_envs > MAX_N_ENVS:
        raise CommandError(
            f"--n-envs / n_envs must be at most {MAX_N_ENVS} (one environment each, in one process), got {n_envs}"
        )
    hyper = {**hyper, "n_timesteps": timesteps, "n_envs": n_envs}
    for option, value, highest in (
        ("--timesteps / n_timesteps", timesteps, MAX_TIMESTEPS),
        ("--threads", args.threads, MAX_THREADS),
        ("--eval-episodes", args.eval_episodes, MAX_EVAL_EPISODES),
    ):
        if value > highest:
            raise CommandError(f"{option} must be at most {highest}, got {value}")
    env_kwargs = make_env_kwargs(args)
    # the env's integration steps (1 ms unless given), checked before any work: --episode-seconds 1e308 is refused
    check_steps(env_kwargs["episode_seconds"], env_kwargs.get("dt", 1e-3), "--episode-seconds", "dt")
    steps = env_kwargs["episode_seconds"] / env_kwargs["control_period"]
    if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
        raise CommandError(
            f"--episode-seconds {env_kwargs['episode_seconds']:g} is not a whole number of --control-period "
            f"{args.control_period:g}"
        )
    return TrainConfig(
        algo=args.algo,
        timesteps=timesteps,
        seed=args.seed,
        n_envs=n_envs,
        env_kwargs=env_kwargs,
        max_episode_steps=int(round(steps)),
        observation=args.observation,
        hyperparams=hyper,
        hyperparams_file=_display_path(path),
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        threads=args.threads,
    )


def _as_positive_int(value: Any, name: str, path: Path) -> int:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise CommandError(f"{name} in {str(path)!r} must be a positive integer, got {value!r}") from None
    if not math.isfinite(number) or number < 1 or number != int(number):
        raise CommandError(f"{name} in {str(path)!r} must be a positive integer, got {value!r}")
    return int(number)


def _display_path(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        try:
            return "arm3dof/agents/hyperparams/" + str(path.resolve().relative_to(HYPERPARAMS_DIR))
        except ValueError:
            return str(path)


def _run(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    # Validate everything (hyperparameters against the algorithm, the environment's
    # keywords, the output directory) before training or writing anything.
    config = _config_from_args(args)
    try:  # every value SB3 and torch would fail on later, or train into NaN with
        build_algo_kwargs(config.algo, config.hyperparams)
    except ValueError as exc:
        raise CommandError(f"{config.hyperparams_file}: {exc}") from None
    env, _ = check_env(config)
    env.close()
    default = DefaultPath(f"{DEFAULT_OUT}/{config.algo}-seed{config.seed}")
    out = check_writable_dir(args.out or default, own=OUTPUT_FILES, command="train-rl")
    command = "arm3dof train-rl " + shlex.join(sys.argv[1:] if argv is None else argv)

    log = (lambda *a, **k: None) if args.quiet else print
    progress = not args.quiet and sys.stderr.isatty()
    plants = config.env_kwargs.get("plants")
    log(
        f"training {config.algo.upper()} on {ENV_ID} for {config.timesteps} steps ({config.n_envs} envs, "
        f"seed {config.seed}, {config.env_kwargs['action']} actions, {config.env_kwargs['reference']} references"
        + (
            f", a new arm per episode: spreads {plants['mass_spread']:g} mass, {plants['friction_spread']:g} friction)"
            if plants
            else ")"
        )
    )
    model, normalizer, record = train(config, progress=progress, log=log, vec_env=args.vec_env)
    try:
        written = write_outputs(out, model, normalizer, config, record, command)
    except OSError as exc:
        raise CommandError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}") from None
    final = record["evaluations"][-1]
    log(
        f"done: {record['timesteps_done']} steps (the last rollout completed) in {record['wall_seconds']:.1f} s; "
        f"thesis step: IAE {final['step_iae']:.4f}, final error "
        f"{[round(v, 4) for v in final['step_final_error']]} rad; parameters sha256 {record['parameters_sha256'][:16]}"
    )
    log(f"wrote {', '.join(p.name for p in written)} in {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``arm3dof train-rl``; returns the exit code (2 for bad input)."""
    return run_command(PROG, lambda: _run(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


def argv_from_config(config: dict[str, Any], out: Path) -> list[str]:
    """Return the ``train-rl`` arguments that retrain a policy from its ``config.json``, writing to ``out``.

    The command is rebuilt from validated fields (never from the stored ``command`` string,
    which is informative only), and only the package's own hyperparameter files are used:
    a ``config.json`` is data, it cannot make ``arm3dof report --retrain`` run anything else
    or write anywhere but ``out``.
    """

    def pick(value: Any, choices: tuple[str, ...], name: str) -> str:
        if not isinstance(value, str) or value not in choices:
            raise CommandError(f"config.json: {name} {value!r} is not one of {list(choices)}")
        return value

    def number(value: Any, name: str, kind=float) -> str:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise CommandError(f"config.json: {name} must be a number, got {value!r}")
        return repr(kind(value))

    if not isinstance(config, dict) or not isinstance(config.get("env_kwargs"), dict):
        raise CommandError("config.json: not a train-rl configuration")
    algo = pick(config.get("algo"), ALGOS, "algo")
    env = config["env_kwargs"]

    packaged = {f"arm3dof/agents/hyperparams/{p.name}": p for p in sorted(HYPERPARAMS_DIR.glob("*.yml"))}
    hyperparams_file = config.get("hyperparams_file")
    if not isinstance(hyperparams_file, str) or hyperparams_file not in packaged:
        raise CommandError(
            f"config.json: hyperparams_file {hyperparams_file!r} is not one of the packaged {sorted(packaged)}"
        )
    action = {"torque": "torque", "chi": "fl"}.get(env.get("action"))
    if action is None:
        raise CommandError(f"config.json: env_kwargs.action {env.get('action')!r} is not 'torque' or 'chi'")
    argv = [
        "--algo", algo,
        "--seed", number(config.get("seed"), "seed", int),
        "--timesteps", number(config.get("timesteps"), "timesteps", int),
        "--n-envs", number(config.get("n_envs"), "n_envs", int),
        "--threads", number(config.get("threads", 1), "threads", int),
        "--eval-freq", number(config.get("eval_freq", 0), "eval_freq", int),
        "--eval-episodes", number(config.get("eval_episodes", 5), "eval_episodes", int),
        "--model", pick(env.get("model"), MODELS, "env_kwargs.model"),
        "--reference", pick(env.get("reference"), REFERENCES, "env_kwargs.reference"),
        "--disturbance", pick(env.get("disturbance", "none"), DISTURBANCES, "env_kwargs.disturbance"),
        "--action", action,
        "--episode-seconds", number(env.get("episode_seconds"), "env_kwargs.episode_seconds"),
        "--control-period", number(env.get("control_period"), "env_kwargs.control_period"),
        "--observation", pick(config.get("observation"), OBSERVATIONS, "observation"),
    ]  # fmt: skip
    plants = env.get("plants")
    if plants is not None:
        if not isinstance(plants, dict) or set(plants) != {"mass_spread", "friction_spread"}:
            raise CommandError(
                f"config.json: env_kwargs.plants must be {{mass_spread, friction_spread}}, got {plants!r}"
            )
        argv += ["--plants", "--mass-spread", number(plants["mass_spread"], "env_kwargs.plants.mass_spread")]
        argv += ["--friction-spread", number(plants["friction_spread"], "env_kwargs.plants.friction_spread")]
    if action == "fl":
        argv += ["--chi-limit", number(env.get("chi_limit"), "env_kwargs.chi_limit")]
        argv += ["--nominal-model", pick(env.get("nominal_model"), MODELS, "env_kwargs.nominal_model")]
    weights = env.get("reward_weights", {})
    if not isinstance(weights, dict):
        raise CommandError("config.json: env_kwargs.reward_weights must be an object")
    for name, value in sorted(weights.items()):
        if not isinstance(name, str) or not name.isidentifier():
            raise CommandError(f"config.json: reward weight name {name!r} is not a plain name")
        argv += ["--reward", f"{name}={number(value, f'reward_weights.{name}')}"]
    if hyperparams_file != f"arm3dof/agents/hyperparams/{algo}.yml":  # e.g. sac_plants.yml
        argv += ["--config", str(packaged[hyperparams_file])]
    return [*argv, "--out", str(out)]
