"""``arm3dof evaluate``: run a trained policy through the thesis's experiments.

Examples::

    arm3dof evaluate --policy reports/rl/ppo_torque                 # all four, a table
    arm3dof evaluate --policy reports/rl/ppo_torque --experiment step --json
    arm3dof evaluate --policy runs/rl-ppo-seed0 --plant rigid_body --out runs/eval

The policy (``policy.npz``, read without unpickling; see :mod:`arm3dof.agents.policy`)
runs in compiled float64 code, without torch, as a :class:`~arm3dof.agents.PolicyController` through
:func:`arm3dof.experiments.run_experiment`, exactly as the classical controllers do
(sampled every control period, torque held, RK4 of ``--dt`` underneath), deterministically
(the mean action). The experiments:

===============  ======================================================  =======
name             run                                                     horizon
===============  ======================================================  =======
``step``         (0, 0, 0) -> (pi/2, -pi/6, -pi/4) (thesis section 5.1)   5 s
``ramp``         thesis Fig. 5.21 (see :mod:`arm3dof.experiments`)        10 s
``sine``         thesis Fig. 5.20                                         10 s
``disturbance``  the step with payload pulse and vibration noise          10 s
                 (``"both"``, section 5.3; noise seed ``--seed``)
===============  ======================================================  =======

The JSON document maps each experiment's name to the document ``arm3dof simulate --json``
prints for that run (:func:`arm3dof.metrics.compute_metrics` plus its ``run`` settings);
``--out DIR`` (a bare ``--out``: ``arm3dof-out/evaluate`` under the current folder)
writes it as ``metrics.json`` with ``<experiment>_joints.png``, ``<experiment>_errors.png``
and ``<experiment>_torques.png``. Bad input (a missing policy file, unknown names) exits with
code 2 and one line on stderr; a run that diverges still reports, and exits with code 1.
"""

from __future__ import annotations

import pickle
import sys
import zipfile
from pathlib import Path
from typing import Any

from arm3dof._format import fmt_g
from arm3dof._io import dumps_json, write_result_set
from arm3dof.agents.evaluate import EVALUATIONS, evaluate_policy
from arm3dof.agents.policy import load_policy, read_policy_config
from arm3dof.commands._cli import (
    ArgumentParser,
    CommandError,
    DefaultPath,
    check_writable_dir,
    integer,
    positive_float,
    run_command,
)

__all__ = ["build_parser", "main"]

PROG = "arm3dof evaluate"
MODELS = ("thesis", "rigid_body")
DEFAULT_OUT = "arm3dof-out/evaluate"  # of a bare --out; never reports/: only `arm3dof report` writes there


def build_parser() -> ArgumentParser:
    """Build the parser of ``arm3dof evaluate``."""
    p = ArgumentParser(prog=PROG, description="Evaluate a trained policy on the thesis's experiments.")
    p.add_argument(
        "--policy",
        metavar="PATH",
        required=True,
        help="directory written by arm3dof train-rl --out, an rl-zoo3 log folder or an SB3 model .zip "
        "(the last two converted to policy.npz once, with --trust-pickle)",
    )
    p.add_argument(
        "--experiment",
        nargs="+",
        choices=(*EVALUATIONS, "all"),
        default=["all"],
        help="experiments to run (default all: step ramp sine disturbance)",
    )
    p.add_argument("--plant", choices=MODELS, help="simulated plant (default: the training model)")
    p.add_argument("--seed", type=integer, default=0, help="seed of the vibration noise (default 0)")
    p.add_argument("--dt", type=positive_float, default=1e-3, help="RK4 step [s] (default 0.001)")
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="read SB3's pickles (model.zip, vecnormalize.pkl) of a directory without policy.npz, an rl-zoo3 "
        "folder or a .zip (unpickling can run code: only for files you trust)",
    )
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON document")
    p.add_argument(
        "--out",
        nargs="?",
        const=DefaultPath(DEFAULT_OUT),
        metavar="DIR",
        help=f"write metrics.json and plots here (a bare --out: {DEFAULT_OUT}; without --out nothing is written)",
    )
    return p


def _experiments(names: list[str]) -> list[str]:
    if "all" in names:
        if len(names) > 1:
            raise CommandError("--experiment all cannot be combined with other names")
        return list(EVALUATIONS)
    return list(dict.fromkeys(names))


def _summary(doc: dict[str, Any], policy: str) -> str:
    lines = [f"policy {policy}", ""]
    header = (
        f"{'experiment':<12}{'joint':<6}{'rise [s]':>10}{'settle [s]':>12}{'overshoot %':>13}"
        f"{'e(T) [rad]':>12}{'tau min':>10}{'tau max':>10}"
    )
    lines.append(header)
    for name, m in doc.items():
        for j, jm in enumerate(m["joints"]):
            lines.append(
                f"{name if j == 0 else '':<12}{j + 1:<6}{fmt_g(jm['rise_time']):>10}{fmt_g(jm['settling_time']):>12}"
                f"{fmt_g(jm['overshoot']):>13}{fmt_g(m['final_error'][j], 3):>12}"
                f"{fmt_g(m['torque']['min'][j]):>10}{fmt_g(m['torque']['max'][j]):>10}"
            )
        lines.append(
            f"{'':<12}IAE {fmt_g(m['iae'])}  ISE {fmt_g(m['ise'])}  commanded > limit "
            f"{100 * m['saturated_fraction']:.2f} %, at limit {100 * m['time_at_limit_fraction']:.2f} % of samples"
            + ("  DIVERGED" if m["diverged"] else "")
        )
    return "\n".join(lines)


def _run(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)

    experiments = _experiments(args.experiment)
    out = None if args.out is None else check_writable_dir(args.out, own=_own, command="evaluate")
    policy = resolve_policy_argument(args.policy, args.trust_pickle)  # an rl-zoo3 folder or SB3 zip: converted once
    try:  # validates the directory before loading anything
        config = read_policy_config(policy, trust_pickle=args.trust_pickle)
    except ValueError as exc:
        raise CommandError(f"--policy: {exc}") from None
    period = float(config["env_kwargs"].get("control_period", 0.01))
    n_sub = round(period / args.dt)
    if n_sub < 1 or abs(n_sub * args.dt - period) > 1e-9 * period:
        raise CommandError(f"--dt {args.dt:g} must divide the policy's control period ({period:g} s)")
    plant = args.plant or config["env_kwargs"].get("model", "thesis")

    try:
        controller = load_policy(policy, trust_pickle=args.trust_pickle)
    except ValueError as exc:
        raise CommandError(f"cannot load the policy in {args.policy!r}: {exc}") from None
    except (OSError, EOFError, KeyError, pickle.UnpicklingError, zipfile.BadZipFile) as exc:  # --trust-pickle only
        raise CommandError(f"cannot load the policy in {args.policy!r}: {exc}") from None
    doc, results = evaluate_policy(controller, experiments, plant=plant, seed=args.seed, dt=args.dt)

    if out is not None:
        try:
            _write(out, doc, results)
        except OSError as exc:
            raise CommandError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}") from None
    if args.json:
        sys.stdout.write(dumps_json(doc))
    else:
        print(_summary(doc, args.policy))
    if out is not None:  # on stderr under --json, so that stdout stays one JSON document
        wrote = f"wrote {out}/metrics.json and plots"
        print(wrote if args.json else f"\n{wrote}", file=sys.stderr if args.json else sys.stdout)
    return 1 if any(m["diverged"] for m in doc.values()) else 0


def resolve_policy_argument(policy: str, trust_pickle: bool) -> Path:
    """``--policy`` as a policy directory: an rl-zoo3 log folder or an SB3 zip is converted once.

    Shared with ``arm3dof robustness``; a conversion prints one line on stderr.
    """
    # lazy: not at evaluate's start-up: --help and argument errors stay light
    from arm3dof.agents.foreign import resolve_policy

    try:
        directory, note = resolve_policy(policy, trust_pickle=trust_pickle)
    except ValueError as exc:
        raise CommandError(f"--policy: {exc}") from None
    except (OSError, EOFError, KeyError, pickle.UnpicklingError, zipfile.BadZipFile) as exc:  # --trust-pickle only
        raise CommandError(f"--policy: cannot convert {policy!r}: {exc}") from None
    if note is not None:
        print(f"arm3dof: {note}", file=sys.stderr)
    return directory


def _own(name: str) -> bool:
    """Tell whether ``name`` is a file ``evaluate`` writes.

    Those are ``metrics.json`` and ``EXPERIMENT_{joints,errors,torques}.png``; the
    ``EXPERIMENT_torque.png`` of earlier versions counts as its own too, so it is replaced, not kept.
    """
    plots = ("joints", "errors", "torques", "torque")
    return name == "metrics.json" or any(name == f"{e}_{k}.png" for e in EVALUATIONS for k in plots)


def _write(out: Path, doc: dict[str, Any], results: dict[str, Any]) -> None:
    """Write the plots and ``metrics.json`` as ``out``'s result set; the policy's own files are kept."""
    # lazy: not at evaluate's start-up: --help and argument errors stay light
    from arm3dof.commands.simulate import plot_result

    files = {}
    for name, result in results.items():
        for file, data in plot_result(result, title=f"RL policy, {name}").items():
            files[f"{name}_{file}"] = data
    files["metrics.json"] = dumps_json(doc).encode("utf-8")
    write_result_set(out, files, _own, command="evaluate")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``arm3dof evaluate``; returns the exit code (2 for bad input)."""
    return run_command(PROG, lambda: _run(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
