"""The controllers every report section compares, built once from the shipped inputs.

MPC at the thesis's omega0 = 7.5 and at the torque edge ``tune-mpc`` finds, PID with the
thesis's and our GA's gains (and the shipped robust design, with integral action and
anti-windup), the constrained MPC, the classical laws sampled at the RL policies' 10 ms,
and the shipped RL policies (``reports/rl/<dir>``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from arm3dof.reports.inputs import DEFAULT_OUT, _ga_result, _mpc_result

#: the constrained MPC's label (online torque constraint, OSQP; arm3dof.control.ConstrainedMPC)
CMPC_LABEL = "cmpc (OSQP, 40 N m online)"
#: [s] the RL policies' control period: the classical laws sampled at it (torque held) compare like for like
SAMPLED_PERIOD = 0.01
#: the continuous classical laws that also run sampled (label suffix SAMPLED_SUFFIX)
SAMPLED_LAWS = ("MPC (omega0 = 7.5)", "PIDGA (thesis gains)")
SAMPLED_SUFFIX = ", sampled 10 ms"
#: a PID with integral action and anti-windup: the shipped robust design (tune-pid --plants), Ki 3-10, clamp
INTEGRAL_LABEL = "PID + integral, anti-windup (robust GA)"


def _robust_design_path(ctx: dict) -> Path:
    path = ctx["committed"] / "robust-tuning" / "result.json"
    return path if path.exists() else DEFAULT_OUT / "robust-tuning" / "result.json"


def _not_kernel(ctrls: dict[str, Any]) -> tuple[str, ...]:
    """Labels run in Python loops (cmpc's QP): too slow for 1000-plant Monte Carlos. The sampled
    laws run compiled (:func:`arm3dof.model._kernels.sampled_law_batch`) and are in them."""
    return tuple(k for k in ctrls if k == CMPC_LABEL)


def _controllers(ctx: dict, with_rl: bool = True) -> dict[str, Any]:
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
    # OSQP, as the label says, until these sections are regenerated with the compiled solver
    ctrls[CMPC_LABEL] = ConstrainedMPC(qp_solver="osqp")
    for name in SAMPLED_LAWS:
        ctrls[name + SAMPLED_SUFFIX] = SampledLaw(ctrls[name], SAMPLED_PERIOD)
    if with_rl:
        ctrls.update(_rl_controllers(ctx))
    return ctrls


#: shipped policies (``reports/rl/<dir>``, written by ``arm3dof train-rl``) and their labels
RL_POLICIES = {"ppo_torque": "RL PPO, raw torque", "ppo_fl_chi300": "RL PPO via FL (chi <= 300)"}


def _rl_controllers(ctx: dict) -> dict[str, Any]:
    from arm3dof.agents.policy import load_policy

    out = {}
    for sub, label in RL_POLICIES.items():
        path = ctx["committed"] / "rl" / sub
        if not (path / "model.zip").exists():  # a custom --out: use the repository's shipped policies
            path = DEFAULT_OUT / "rl" / sub
        if (path / "model.zip").exists():
            out[label] = load_policy(path)
    return out
