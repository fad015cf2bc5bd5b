"""``arm3dof simulate``: run one experiment and print or write its metrics.

Examples::

    arm3dof simulate                                   # MPC, omega0 = 7.5, xi = 0.74, step
    arm3dof simulate --controller pid --json           # thesis Table 5.1 gains
    arm3dof simulate --controller pid --gains runs/pid/result.json --disturbance both
    arm3dof simulate --omega0 15 --reference sine --out runs/sine15
    arm3dof simulate --model thesis --plant rigid_body # model mismatch
    arm3dof simulate --controller none --torque 5 5 5  # thesis Fig. 5.2 (open loop)
    arm3dof simulate --controller cmpc --mpc-horizon 25 --control-period 0.01 --json  # constrained MPC
    arm3dof simulate --controller cmpc --qp-solver osqp  # the same, its QP solved by OSQP

``--json`` prints one JSON document (:func:`arm3dof.metrics.compute_metrics` plus a
``run`` object with the settings); ``--out DIR`` (a bare ``--out``: ``arm3dof-out/simulate``
under the current folder; nothing is written without it) writes ``trajectory.csv``,
``metrics.json`` (the same document), ``joints.png``, ``errors.png`` and ``torques.png``, as one
result set (:mod:`arm3dof._io`: staged beside ``DIR`` and swapped in whole; other files in ``DIR``
are kept).
Bad values exit with code 2 and one line on stderr, before anything is simulated or
written. A run that diverges (runaway joint rates) still reports, and exits with code 1.
"""

from __future__ import annotations

import io
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof._format import fmt_g
from arm3dof._io import dumps_json, write_result_set
from arm3dof.commands._cli import (
    ArgumentParser,
    CommandError,
    DefaultPath,
    add_controller_argument,
    check_steps,
    check_writable_dir,
    controller_from_args,
    finite_float,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
    run_command,
)

PROG = "arm3dof simulate"
REFERENCES = ("step", "ramp", "sine", "custom")
MODELS = ("thesis", "rigid_body")
DISTURBANCES = ("none", "payload", "noise", "both")
DEFAULT_OUT = "arm3dof-out/simulate"  # of a bare --out; never reports/: only `arm3dof report` writes there

__all__ = ["build_parser", "main", "plot_result", "write_outputs"]


def build_parser() -> ArgumentParser:
    """Build the parser of ``arm3dof simulate``."""
    p = ArgumentParser(prog=PROG, description="Run one experiment of the thesis and report its metrics.")
    c = p.add_argument_group("controller")
    add_controller_argument(c, None)
    c.add_argument("--omega0", type=positive_float, help="MPC natural frequency [rad/s] (default 7.5)")
    c.add_argument("--xi", type=finite_float, help="MPC damping ratio, >= 1/sqrt(2) (default 0.74)")
    for name, what in (("kp", "proportional"), ("ki", "integral"), ("kd", "derivative")):
        c.add_argument(
            f"--{name}",
            type=non_negative_float,
            nargs=3,
            metavar=("J1", "J2", "J3"),
            help=f"PID {what} gains (default: thesis Table 5.1)",
        )
    c.add_argument("--gains", metavar="FILE", help="PID gains from a tune-pid result.json")
    c.add_argument("--integrator-limit", type=positive_float, help="PID: clamp |int e| at this value [rad s]")
    c.add_argument(
        "--torque", type=finite_float, nargs=3, metavar=("T1", "T2", "T3"), help="open loop: torque [N m] (default 0)"
    )
    c.add_argument("--mpc-horizon", type=positive_int, help="cmpc: horizon [control periods] (default 25)")
    c.add_argument("--control-period", type=positive_float, help="cmpc: control period [s] (default 0.01)")
    c.add_argument("--policy", metavar="DIR", help="rl: a policy folder (what train-rl wrote; policy.npz)")
    c.add_argument(
        "--qp-solver",
        choices=("compiled", "osqp"),
        help="cmpc: QP solver, the compiled box-QP solver or OSQP, the reference (default compiled)",
    )
    c.add_argument("--model", choices=MODELS, default="thesis", help="controller's model (default thesis)")
    e = p.add_argument_group("experiment")
    e.add_argument("--plant", choices=MODELS, help="simulated plant, if not the controller's model")
    e.add_argument(
        "--reference",
        choices=REFERENCES,
        default="step",
        help="test signal (default step: the thesis's, from rest at 0 to (pi/2, -pi/6, -pi/4) rad; ramp, sine: "
        "thesis Figs. 5.21, 5.20; custom: a step from rest at 0 to --target, which it needs)",
    )
    e.add_argument(
        "--target",
        type=finite_float,
        nargs=3,
        metavar=("Q1", "Q2", "Q3"),
        help="step target [rad] of --reference custom (or step)",
    )
    e.add_argument("--disturbance", choices=DISTURBANCES, default="none", help="thesis section 5.3 (default none)")
    e.add_argument(
        "--disturbance-at",
        choices=("torque", "chi"),
        default="torque",
        help="where the disturbance enters: joint torques (eq. 3.75) or the synthetic control chi before the "
        "feedback linearization, which reproduces the thesis's section 6.1 (default torque)",
    )
    e.add_argument("--seconds", type=positive_float, help="horizon [s] (default 5; 10 for ramp, sine, disturbed)")
    e.add_argument("--dt", type=positive_float, default=1e-3, help="RK4 step [s] (default 0.001)")
    e.add_argument("--seed", type=non_negative_int, default=0, help="seed of the noise disturbance (default 0)")
    o = p.add_argument_group("output")
    o.add_argument("--json", action="store_true", help="print the metrics as one JSON document")
    o.add_argument(
        "--out",
        nargs="?",
        const=DefaultPath(DEFAULT_OUT),
        metavar="DIR",
        help=f"write trajectory.csv, metrics.json and plots here (a bare --out: {DEFAULT_OUT}; "
        "without --out nothing is written)",
    )
    return p


def _controller(args):
    controller = controller_from_args(args)
    period = getattr(controller, "control_period", None)
    if period is not None and (
        abs(round(period / args.dt) * args.dt - period) > 1e-9 * period or round(period / args.dt) < 1
    ):
        raise CommandError(f"--control-period {period:g} must be a whole number of --dt {args.dt:g}")
    return controller


def _experiment(args) -> tuple[str, Any]:
    if args.target is not None and args.reference not in ("step", "custom"):
        raise CommandError(f"--target applies to --reference step or custom, not {args.reference}")
    if args.reference == "custom" and args.target is None:
        raise CommandError("--reference custom needs --target Q1 Q2 Q3 [rad]")
    return ("custom" if args.target is not None else args.reference), args.target


def plot_result(result, title: str = "") -> dict[str, bytes]:
    """PNG images of a run: ``joints.png`` (q and r), ``errors.png`` (r - q) and ``torques.png``.

    ``torques.png`` shows the applied and the commanded torque, the +-limit lines (labelled)
    and the disturbance torque when there is one. The names are ``tune-pid``'s. The title
    is wrapped to the figure's width rather than clipped.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    images = {}
    t = result.t
    lim = result.torque_limit
    error = result.reference - result.q
    disturbed = bool(np.any(result.disturbance != 0.0))
    panels = (
        ("joints.png", "angle [rad]", ((result.q, "q", "-"), (result.reference, "r", "--"))),
        ("errors.png", "error r - q [rad]", ((error, "r - q", "-"),)),
        (
            "torques.png",
            "torque [N m]",
            ((result.tau, "applied", "-"), (result.tau_command, "commanded", ":"))
            + (((result.disturbance, "disturbance", "-."),) if disturbed else ()),
        ),
    )
    for name, ylabel, series in panels:
        fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7.0, 6.5), layout="constrained")
        for j, ax in enumerate(axes):
            for values, label, style in series:
                ax.plot(t, values[:, j], style, lw=1.2, label=label)
            if name == "torques.png":
                ax.axhline(lim, color="0.5", lw=0.8, ls="--", label=f"+-{lim:g} N m limit")
                ax.axhline(-lim, color="0.5", lw=0.8, ls="--")
            ax.set_ylabel(f"joint {j + 1}\n{ylabel}")
            ax.grid(True, alpha=0.3)
        axes[0].legend(loc="best", fontsize="small", ncol=len(axes[0].get_legend_handles_labels()[1]))
        axes[-1].set_xlabel("t [s]")
        if title:
            fig.suptitle(textwrap.fill(title, 90), fontsize="small")
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
        plt.close(fig)
        images[name] = buf.getvalue()
    return images


#: every file simulate writes, and the name of earlier versions' torque plot (replaced, not kept)
OUTPUT_FILES = ("trajectory.csv", "joints.png", "errors.png", "torques.png", "torque.png", "metrics.json")


def write_outputs(result, document: dict[str, Any], out: str | Path, title: str = "") -> list[Path]:
    """Write ``trajectory.csv``, the plots and ``metrics.json`` as ``out``'s result set, in one swap."""
    files = {"trajectory.csv": result.csv_text().encode("utf-8")}
    files.update(plot_result(result, title))
    files["metrics.json"] = dumps_json(document).encode("utf-8")
    return write_result_set(out, files, OUTPUT_FILES, command="simulate")


def _summary(doc: dict[str, Any]) -> str:
    run = doc["run"]
    ctrl = run["controller"]
    if ctrl["kind"] == "mpc":
        what = f"MPC omega0={ctrl['omega0']:g} xi={ctrl['xi']:g} (p={ctrl['p']:.5g}, w={ctrl['w']:.5g})"
    elif ctrl["kind"] == "cmpc":
        what = (
            f"constrained MPC N={ctrl['horizon']} T={ctrl['control_period']:g} s ({ctrl['qp_solver']} QP), "
            f"{ctrl['qp_failures']} QP failures"
        )
    elif ctrl["kind"] == "pid":
        what = "PID " + " ".join(f"{g}={[round(v, 4) for v in ctrl[g]]}" for g in ("kp", "ki", "kd"))
    elif ctrl["kind"] == "none":
        what = f"open loop, torque {ctrl['torque']} N m"
    else:  # a registered controller's own description
        what = " ".join([str(ctrl["kind"])] + [f"{k}={v}" for k, v in ctrl.items() if k != "kind"])
    lines = [
        f"{what}; model {run['model']}, plant {run['plant']}",
        f"{run['experiment']} for {run['seconds']:g} s, dt {run['dt']:g} s, disturbance {run['disturbance']}"
        + (f" at {run['disturbance_at']}" if run["disturbance"] != "none" else "")
        + (f", seed {run['seed']}" if run["seed"] is not None else ""),
        "",
        f"{'joint':<6}{'rise [s]':>10}{'settle [s]':>12}{'overshoot %':>13}{'peak [rad]':>12}{'ss error':>12}"
        f"{'tau(0)':>10}{'tau min':>10}{'tau max':>10}{'chi(0)':>10}",
    ]
    tq = doc["torque"]
    for j, m in enumerate(doc["joints"]):
        lines.append(
            f"{j + 1:<6}{fmt_g(m['rise_time']):>10}{fmt_g(m['settling_time']):>12}{fmt_g(m['overshoot']):>13}"
            f"{fmt_g(m['peak']):>12}{fmt_g(m['steady_state_error'], 3):>12}{fmt_g(tq['start'][j]):>10}"
            f"{fmt_g(tq['min'][j]):>10}{fmt_g(tq['max'][j]):>10}{fmt_g(doc['chi_start'][j]):>10}"
        )
    lines += [
        "",
        f"IAE {fmt_g(doc['iae'])}  ISE {fmt_g(doc['ise'])}  ITAE {fmt_g(doc['itae'])}  "
        f"commanded > limit {100 * doc['saturated_fraction']:.2f} %, at limit {100 * doc['time_at_limit_fraction']:.2f} %"
        " of samples" + ("  DIVERGED" if doc["diverged"] else ""),
    ]
    return "\n".join(lines)


def _run(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    # Validate everything before simulating or writing anything.
    # lazy: not at simulate's start-up: --help and argument errors stay light
    from arm3dof.control import describe_controller
    from arm3dof.experiments import experiment_kwargs, run_experiment
    from arm3dof.metrics import compute_metrics

    controller = _controller(args)
    experiment, target = _experiment(args)
    plant = args.model if args.plant is None else args.plant
    kw = experiment_kwargs(experiment, disturbance=args.disturbance, seconds=args.seconds, target=target)
    if round(kw["seconds"] / args.dt) < 1:
        raise CommandError(f"--seconds {kw['seconds']:g} is shorter than one step (--dt {args.dt:g})")
    check_steps(kw["seconds"], args.dt)
    out = (
        None
        if args.out is None
        else check_writable_dir(
            args.out,
            own=OUTPUT_FILES,
            command="simulate",
        )
    )

    result = run_experiment(
        controller,
        experiment,
        plant=plant,
        disturbance=args.disturbance,
        seconds=kw["seconds"],
        dt=args.dt,
        seed=args.seed,
        target=target,
        disturbance_at=args.disturbance_at,
    )
    doc = compute_metrics(result)
    doc["run"] = {
        "controller": describe_controller(controller),
        "model": args.model,
        "plant": plant,
        "experiment": experiment,
        "target": result.info["target"],
        "disturbance": args.disturbance,
        "disturbance_at": args.disturbance_at,
        "seconds": kw["seconds"],
        "dt": args.dt,
        "seed": result.info["seed"],
    }
    if out is not None:
        try:
            write_outputs(result, doc, out, title=_summary(doc).splitlines()[0])
        except OSError as exc:
            raise CommandError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}") from None
    if args.json:
        sys.stdout.write(dumps_json(doc))
    else:
        print(_summary(doc))
    if out is not None:  # on stderr under --json, so that stdout stays one JSON document
        wrote = f"wrote {out}/trajectory.csv, joints.png, errors.png, torques.png, metrics.json"
        print(wrote if args.json else f"\n{wrote}", file=sys.stderr if args.json else sys.stdout)
    return 1 if result.diverged else 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``arm3dof simulate``; returns the exit code (2 for bad input)."""
    return run_command(PROG, lambda: _run(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
