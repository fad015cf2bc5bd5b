"""``arm3dof robustness``: a controller over sampled plants, summarised against spec v1 or v2.

Draws ``--plants`` plants from ``--seed`` (link masses and the payload pulse amplitude
x U(1 - s_m, 1 + s_m), viscous and Coulomb friction x U(1 - s_f, 1 + s_f), each plant its own
vibration noise; :mod:`arm3dof.robust.plants`) and runs the controller on each, locally or
on Ray, with the disturbance entering at ``--disturbance-at`` (the joint torques, default,
or chi):

* ``--spec v1`` (default): the disturbed 10 s step (:func:`arm3dof.robust.evaluate_over_plants`):
  the pass rate with percentiles of IAE, overshoot, settling time and peak torque;
* ``--spec v2``: step tracking and disturbance rejection judged apart
  (:func:`arm3dof.robust.evaluate_spec_v2`): the pass rates (both, tracking, rejection)
  with percentiles of the worst joint's overshoot, settling time, errors, peak deflection
  and recovery time, and the plants saturating or at the limit.

Examples::

    arm3dof robustness --controller mpc --omega0 7.5 --json
    arm3dof robustness --controller mpc --spec v2 --disturbance-at chi --plants 200
    arm3dof robustness --controller pid --gains reports/robust-tuning/result.json --out runs/robust
    arm3dof robustness --controller rl --policy reports/rl/ppo_torque --plants 200
    arm3dof robustness --controller pid --backend ray --ray-address 10.0.0.1:6379

``--json`` prints the summary document (spec v1: ``{n_plants, seed, spec, pass_rate,
pass_rate_ci, iae, overshoot, settling_time, peak_torque, saturated_plants, diverged_plants,
disturbance_at}``, each metric as {p5, median, p95, max}); every pass rate ``KEY`` is followed by
``KEY_ci``, its exact (Clopper-Pearson) 95 % interval ``[low, high]`` over the plants
(:mod:`arm3dof.robust.stats`), and the text line prints it too; ``--out DIR`` writes it as ``robustness.json``, the
per-plant values as ``plants.csv`` and their empirical CDFs as ``cdf.png``, as one set
swapped in at once. Bad input (N <= 0, a spread outside [0, 1), an unreachable Ray
address, ...) exits 2 with one line before any work. Every controller with a compiled law (the constrained
MPC's QP included) runs both specs at both injection points, locally or on Ray.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from arm3dof._io import dumps_json, write_result_set
from arm3dof.commands._cli import (
    ArgumentParser,
    CommandError,
    add_controller_argument,
    check_writable_dir,
    controller_from_args,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
    run_command,
    spread,
)
from arm3dof.limits import MAX_PLANTS

__all__ = ["OUTPUT_FILES", "build_parser", "main"]

PROG = "arm3dof robustness"
OUTPUT_FILES = ("robustness.json", "plants.csv", "cdf.png")


def build_parser() -> ArgumentParser:
    """Build the parser of ``arm3dof robustness``."""
    p = ArgumentParser(prog=PROG, description="Evaluate a controller over sampled plants (spec v1 or v2).")
    c = p.add_argument_group("controller")
    add_controller_argument(c, "mpc", "which controller")
    c.add_argument("--omega0", type=positive_float, help="MPC natural frequency [rad/s] (default 7.5)")
    c.add_argument("--xi", type=positive_float, help="MPC damping ratio (default 0.74)")
    for g in ("kp", "ki", "kd"):
        c.add_argument(f"--{g}", type=non_negative_float, nargs="+", metavar="K", help=f"PID {g} (1 or 3 values)")
    c.add_argument("--gains", metavar="FILE", help="PID design from a tune-pid result.json (nominal or robust)")
    c.add_argument(
        "--policy",
        metavar="PATH",
        help="RL policy: what train-rl wrote (policy.npz), an rl-zoo3 log folder or an SB3 .zip (with --trust-pickle)",
    )
    c.add_argument(
        "--trust-pickle",
        action="store_true",
        help="convert an rl-zoo3 folder or SB3 .zip by unpickling it (can run code: only for files you trust)",
    )
    d = p.add_argument_group("plants")
    d.add_argument("--plants", type=positive_int, default=1000, metavar="N", help="plants to draw (default 1000)")
    d.add_argument("--seed", type=non_negative_int, default=2022, help="seed of plants and noise (default 2022)")
    d.add_argument("--mass-spread", type=spread, default=0.3, help="s_m: masses, pulse x U(1-s, 1+s) (0.3)")
    d.add_argument("--friction-spread", type=spread, default=0.5, help="s_f: friction x U(1-s, 1+s) (0.5)")
    d.add_argument(
        "--disturbance-at",
        choices=("torque", "chi"),
        default="torque",
        help="where the pulse and noise enter: the joint torques or the synthetic control chi (default torque)",
    )
    d.add_argument(
        "--spec",
        choices=("v1", "v2"),
        default="v1",
        help="v1: the disturbed 10 s step; v2: step tracking and disturbance rejection judged apart (default v1)",
    )
    r = p.add_argument_group("run")
    r.add_argument("--backend", choices=("local", "ray"), default="local", help="where the chunks run (local)")
    r.add_argument("--ray-address", metavar="HOST:PORT", help="join this Ray cluster (default: start one here)")
    o = p.add_argument_group("output")
    o.add_argument("--json", action="store_true", help="print the summary as one JSON document")
    o.add_argument("--out", metavar="DIR", help="write robustness.json, plants.csv and cdf.png here")
    return p


def _controller(args: argparse.Namespace) -> Any:
    if args.controller == "rl" and args.policy is not None:
        # lazy: not at robustness's start-up: --help and argument errors stay light
        from arm3dof.commands.evaluate import resolve_policy_argument

        args.policy = str(resolve_policy_argument(args.policy, args.trust_pickle))
    return controller_from_args(args)


def _run(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    # Everything is checked before any plant is drawn or anything written.
    if args.plants > MAX_PLANTS:
        raise CommandError(f"--plants must be at most {MAX_PLANTS}, got {args.plants}")
    if args.ray_address is not None and args.backend != "ray":
        raise CommandError("--ray-address needs --backend ray")
    controller = _controller(args)
    out = check_writable_dir(args.out, own=OUTPUT_FILES, command="robustness") if args.out is not None else None
    # lazy: not at robustness's start-up: --help and argument errors stay light
    from arm3dof.distributed import make_executor
    from arm3dof.robust import draw_plants, evaluate_over_plants, evaluate_spec_v2

    executor = make_executor(args.backend, address=args.ray_address)  # an unreachable address fails here
    title = f"{args.controller}, {args.plants} plants, seed {args.seed}"
    # before the Monte Carlo, which runs for minutes at 1000 plants: say what it is doing
    print(f"{PROG}: running {title}, spec {args.spec}, {args.backend} backend ...", file=sys.stderr, flush=True)
    try:
        if args.spec == "v1":
            ev = evaluate_over_plants(
                controller,
                args.plants,
                args.seed,
                args.mass_spread,
                args.friction_spread,
                executor=executor,
                disturbance_at=args.disturbance_at,
            )
        else:
            sample = draw_plants(args.plants, args.seed, args.mass_spread, args.friction_spread)
            ev_v2 = evaluate_spec_v2(
                controller, sample=sample, seed=args.seed, disturbance_at=args.disturbance_at, executor=executor
            )
    finally:
        executor.close()
    # lazy: not at robustness's start-up: --help and argument errors stay light
    from arm3dof.robust.stats import with_pass_rate_intervals

    if args.spec == "v1":
        # lazy: not at robustness's start-up: --help and argument errors stay light
        from arm3dof.reports.robust_tuning import evaluation_files

        doc = with_pass_rate_intervals(ev.summary(), {"pass_rate": ev.meets_spec})
        files = evaluation_files(ev, title) if out is not None else {}
    else:
        # lazy: not at robustness's start-up: --help and argument errors stay light
        from arm3dof.reports.spec_v2 import spec_v2_files, spec_v2_summary

        outcomes = {"pass_rate": ev_v2.meets_spec, "tracking_pass_rate": ev_v2.meets_tracking}
        doc = with_pass_rate_intervals(
            spec_v2_summary(ev_v2), {**outcomes, "rejection_pass_rate": ev_v2.meets_rejection}
        )
        files = spec_v2_files(ev_v2, sample.draws, title) if out is not None else {}
    if out is not None:
        files["robustness.json"] = dumps_json(doc).encode()  # the printed document, intervals included
        try:
            write_result_set(out, files, OUTPUT_FILES, command="robustness")
        except OSError as exc:
            raise CommandError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}") from None
    if args.json:
        sys.stdout.write(dumps_json(doc))
    else:
        at = f" (disturbance at {args.disturbance_at})"
        if args.spec == "v1":
            text = (
                f"meets spec v1 on {_rate(doc, 'pass_rate')} of {doc['n_plants']} plants{at} "
                f"(seed {doc['seed']}); IAE median {doc['iae']['median']:.4g}, p95 {doc['iae']['p95']:.4g}; "
                f"{doc['saturated_plants']} saturated, {doc['diverged_plants']} diverged"
            )
        else:
            text = (
                f"meets spec v2 on {_rate(doc, 'pass_rate')} of {doc['n_plants']} plants{at} "
                f"(seed {doc['seed']}): tracking {_rate(doc, 'tracking_pass_rate')}, rejection "
                f"{_rate(doc, 'rejection_pass_rate')}; peak deflection median "
                f"{doc['peak_deflection']['median']:.4g} rad; {doc['saturated_plants']} saturating, "
                f"{doc['at_limit_plants']} at the limit, {doc['diverged_plants']} diverged"
            )
        print(f"{PROG}: {args.controller} {text}" + (f"; wrote {out}/{{{', '.join(OUTPUT_FILES)}}}" if out else ""))
    return 0


def _rate(doc: dict[str, Any], key: str) -> str:
    """Format a pass rate with its exact 95 % interval, in percent: ``99.8 % (95 % CI 99.3-100.0 %)``."""
    low, high = doc[f"{key}_ci"]
    return f"{100 * doc[key]:.1f} % (95 % CI {100 * low:.1f}-{100 * high:.1f} %)"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``arm3dof robustness``; returns the exit code (2 for bad input)."""
    return run_command(PROG, lambda: _run(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
