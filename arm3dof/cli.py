"""``arm3dof`` command: one entry point, one module per subcommand (imported lazily)."""

from __future__ import annotations

import importlib
import sys

from arm3dof import __version__

#: subcommand -> module exposing ``main(argv: list[str] | None) -> int``
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("arm3dof.commands.simulate", "run one experiment and print or write its metrics"),
    "tune-pid": ("arm3dof.commands.tune_pid", "tune the PID gains with a genetic algorithm (thesis PIDGA)"),
    "tune-mpc": ("arm3dof.commands.tune_mpc", "search the MPC natural frequency under the torque constraint"),
    "train-rl": ("arm3dof.commands.train_rl", "train a stable-baselines3 agent on Arm3DOF-v0"),
    "evaluate": ("arm3dof.commands.evaluate", "evaluate a trained policy on the thesis experiments"),
    "robustness": ("arm3dof.commands.robustness", "evaluate a controller over sampled plants (spec v1)"),
    "report": ("arm3dof.commands.report", "regenerate reports/"),
    "export": ("arm3dof.commands.export", "write the arm as URDF or MJCF (Pinocchio, MuJoCo, PyBullet)"),
}


def _usage() -> str:
    lines = ["usage: arm3dof COMMAND [options]", "", "commands:"]
    lines += [f"  {name:<11} {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "arm3dof COMMAND --help shows a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run ``arm3dof COMMAND [options]`` through the command's own ``main``; return its exit code (2: unknown)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name == "--version":
        print(__version__)
        return 0
    if name not in COMMANDS:
        print(f"arm3dof: error: unknown command {name!r}; expected one of {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    return int(module.main(rest) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
