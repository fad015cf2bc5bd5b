"""The controllers every report section compares, built once from the shipped inputs.

MPC at the thesis's omega0 = 7.5 and at the torque edge ``tune-mpc`` finds, PID with the
thesis's and our GA's gains (and the shipped robust design: gains, friction fraction and
integrator clamp), the constrained MPC, the classical laws sampled at the RL policies' 10 ms,
and the shipped RL policies (``reports/rl/<dir>``).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

from arm3dof.reports.inputs import DEFAULT_OUT, _ga_result, _mpc_result

#: the constrained MPC's label (online torque constraint, its QP compiled; arm3dof.control.ConstrainedMPC)
CMPC_LABEL = "cmpc (40 N m online)"
#: [s] the RL policies' control period: the classical laws sampled at it (torque held) compare like for like
SAMPLED_PERIOD = 0.01
#: the continuous classical laws that also run sampled (label suffix SAMPLED_SUFFIX)
SAMPLED_LAWS = ("MPC (omega0 = 7.5)", "PIDGA (thesis gains)")
SAMPLED_SUFFIX = ", sampled 10 ms"
#: the shipped robust design (tune-pid --plants): PID gains from wider bounds, the fraction of the
#: viscous friction its feedback linearization cancels, and an integrator clamp. Named by how it was
#: made, not by one of its parts: the ablation (:func:`robust_design_note`) credits the friction
#: fraction and the wider bounds, not the integrator.
INTEGRAL_LABEL = "PID, robust GA design (tune-pid --plants)"


def _robust_design_path(ctx: dict) -> Path:
    path = ctx["committed"] / "robust-tuning" / "result.json"
    return path if path.exists() else DEFAULT_OUT / "robust-tuning" / "result.json"


def _not_kernel(ctrls: dict[str, Any]) -> tuple[str, ...]:
    """Return the labels of controllers with no compiled law (a Python loop per plant).

    Those are too slow for 1000-plant Monte Carlos. Every controller of the reports has one
    (the constrained MPC's QP included), so the tuple is empty unless a Python-only one is added.
    """
    return tuple(k for k, c in ctrls.items() if not hasattr(c, "kernel_law"))


def _controllers(ctx: dict, with_rl: bool = True) -> dict[str, Any]:
    # lazy: imports scipy.sparse and osqp, needed by a constrained-MPC run only
    from arm3dof.control import (
        ConstrainedMPC,
        MPCController,
        PIDController,
        SampledLaw,
        load_pid_design,
        pid_from_design,
    )

    doc = _ga_result(ctx)
    # a robust result (tune-pid --plants) carries its clamp and friction fraction in "design"
    design = {k: v for k, v in (doc.get("design") or {}).items() if k in ("friction_fraction", "integrator_limit")}
    ctrls: dict[str, Any] = {"MPC (omega0 = 7.5)": MPCController(7.5, 0.74)}
    mpc = _mpc_result(ctx)
    if mpc and mpc.get("omega0"):
        # The analytic law at the largest omega0 whose torques stay within 40 N m (tune-mpc):
        # the same torque budget as cmpc and the RL policies.
        ctrls[f"MPC (edge omega0 = {mpc['omega0']:.3f})"] = MPCController(float(mpc["omega0"]), 0.74)
    ctrls["PIDGA (thesis gains)"] = PIDController()
    ctrls["PIDGA (our GA gains)"] = pid_from_design(
        {**doc["gains"], **{k: v for k, v in design.items() if v is not None}}
    )
    robust = _robust_design_path(ctx)
    if robust.exists():
        ctrls[INTEGRAL_LABEL] = pid_from_design(load_pid_design(robust))
    ctrls[CMPC_LABEL] = ConstrainedMPC()  # its QP compiled: a sampled law of the closed-loop driver
    for name in SAMPLED_LAWS:
        ctrls[name + SAMPLED_SUFFIX] = SampledLaw(ctrls[name], SAMPLED_PERIOD)
    if with_rl:
        ctrls.update(_rl_controllers(ctx))
    return ctrls


#: shipped policies (``reports/rl/<dir>``, written by ``arm3dof train-rl``) and their labels
RL_POLICIES = {"ppo_torque": "RL PPO, raw torque", "ppo_fl_chi300": "RL PPO via FL (chi <= 300)"}


def _rl_controllers(ctx: dict) -> dict[str, Any]:
    # lazy: not at report's start-up: --help and argument errors stay light
    from arm3dof.agents.policy import load_policy

    out = {}
    for sub, label in RL_POLICIES.items():
        path = ctx["committed"] / "rl" / sub
        if not (path / "model.zip").exists():  # a custom --out: use the repository's shipped policies
            path = DEFAULT_OUT / "rl" / sub
        if (path / "model.zip").exists():
            out[label] = load_policy(path)
    return out


def robust_design_note(ctx: dict, label: str = INTEGRAL_LABEL) -> str:
    """One paragraph: what the shipped robust design is, and what the ablation credits for its robustness.

    Read from the shipped ``robust-tuning/result.json`` and ``ablation.json``; empty when the
    design is not shipped. Each ablation step adds one design variable, so the held-out pass
    rates say which one buys what.
    """
    path = _robust_design_path(ctx)
    if not path.exists():
        return ""
    doc = json.loads(path.read_text())
    design = doc.get("design") or {}
    # lazy: not at report's start-up: --help and argument errors stay light
    from arm3dof.tuning.pid import TunePIDConfig  # its defaults are the thesis's bounds

    def bounds(b) -> str:
        return f"[{b[0]:g}, {b[1]:g}]"

    cfg = doc.get("config", {})
    ours = ", ".join(
        f"{k.capitalize()} {bounds(cfg[f'{k}_bounds'])}" for k in ("kp", "ki", "kd") if f"{k}_bounds" in cfg
    )
    thesis = ", ".join(
        f"{k.capitalize()} {bounds(getattr(TunePIDConfig(), f'{k}_bounds'))}" for k in ("kp", "ki", "kd")
    )
    text = (
        f"'{label}' is the shipped `tune-pid --plants` result: Kp "
        + ", ".join(f"{v:.4g}" for v in doc["gains"]["kp"])
        + ", Ki "
        + ", ".join(f"{v:.4g}" for v in doc["gains"]["ki"])
        + ", Kd "
        + ", ".join(f"{v:.4g}" for v in doc["gains"]["kd"])
        + f" (GA bounds {ours}; the thesis's {thesis}), its feedback linearization cancelling "
        f"{design.get('friction_fraction', 1.0):.3g} of the nominal viscous friction, and an integrator clamp of "
        f"{design.get('integrator_limit') or float('inf'):.3g} rad s."
    )
    ablation = path.parent / "ablation.json"
    if ablation.exists():
        runs = json.loads(ablation.read_text())["runs"]
        steps = ", ".join(f"{r['name']} {100 * r['held_out']['pass_rate']:.1f} %" for r in runs)
        gains = sorted(
            (
                (100 * (b["held_out"]["pass_rate"] - a["held_out"]["pass_rate"]), b["name"].lstrip("+ "))
                for a, b in itertools.pairwise(runs)
            ),
            reverse=True,
        )
        text += (
            " What makes it robust, by the ablation (smaller GA runs adding one design variable at a time; share "
            f"of the held-out plants meeting spec v1): {steps}. Per step: "
            + ", ".join(f"{name} {d:+.1f} points" for d, name in gains)
            + " (see ../robust-tuning-evaluation/README.md)."
        )
    return text + "\n\n"
