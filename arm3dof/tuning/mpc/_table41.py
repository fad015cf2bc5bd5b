"""Thesis Table 4.1 next to exact feedback linearization: the MPC law's torque extremes per omega0.

The thesis prints, for xi = 0.74 and omega0 in (1, 4, 7, 7.5, 10) rad/s, the minimum and
maximum applied torque of each joint over the step response (30 numbers).
:func:`table_4_1_comparison` runs those five MPC laws as one recorded batch and, for each
extreme, says where it occurs: at t = 0 it is tau(0) = M(0) chi(0) + G(0), fixed exactly by
the equations (chi(0) = alpha e(0), the joints at rest); just after, the Coulomb term
Fs sgn(qd) switches on, giving the right limit tau(0+) = tau(0) + Fs sgn(chi(0)); anything
else is a transient. Entries more than ``REASON_THRESHOLD`` off the printed value carry a
reason that follows from those equations. :func:`format_table_4_1` writes the Markdown.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from arm3dof import thesis_values as TV
from arm3dof.control import MPCController, mpc_parameters
from arm3dof.model.dynamics import ArmModel, make_model
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.simulation import simulate_batch

__all__ = ["REASON_THRESHOLD", "TABLE_4_1", "format_table_4_1", "table_4_1_comparison"]

#: Thesis Table 4.1 (xi = 0.74): omega0 -> ((tau1 min, max), (tau2 min, max), (tau3 min, max)) [N m]
TABLE_4_1: dict[float, tuple[tuple[float, float], ...]] = {
    omega0: tuple(zip(row[0::2], row[1::2])) for omega0, row in TV.TABLE_4_1.items()
}
#: a Table 4.1 entry more than this far (relative) from the printed value gets a reason
REASON_THRESHOLD = 0.03


def _start_torques(model: ArmModel, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """tau(0) = M(0) chi(0) + G(0) and its right limit tau(0+) (exact FL, step from rest).

    At t = 0 the joints are at rest, so the Coulomb term Fs sgn(qd) is 0; just after,
    sgn(qd_i(0+)) = sgn(chi_i(0)) because qdd = chi under exact feedback linearization,
    so tau_i(0+) = tau_i(0) + Fs sgn(chi_i(0)). A fixed-step run holds sgn(qd(0)) = 0 over
    its first step and never samples tau(0+); a continuous-time Simulink run does.
    """
    q0 = np.zeros(3)
    chi0 = alpha * (np.asarray(THESIS_TARGET) - q0)
    tau0 = model.inertia(q0) @ chi0 + model.bias(q0, np.zeros(3))
    return tau0, tau0 + model.params.coulomb * np.sign(chi0)


def _reason(entry: dict[str, Any]) -> str:
    """One line on why an entry is more than REASON_THRESHOLD off the printed value."""
    ours, printed, start, kind = entry["computed"], entry["printed"], entry["tau_start"], entry["extreme"]
    if (kind == "min" and printed > start + 1e-9) or (kind == "max" and printed < start - 1e-9):
        rel = "above" if kind == "min" else "below"
        return (
            f"the printed {kind} lies {rel} tau(0) = M(0) chi(0) + G(0) = {start:.4f}, where every run "
            "starts, so the printed range cannot include t = 0 (a different window or run)"
        )
    if abs(ours - printed) < 0.01:
        return f"a near-zero value: the difference is only {abs(ours - printed):.4f} N m"
    beyond = ours < printed if kind == "min" else ours > printed
    if beyond:
        return (
            f"our torque reaches further (at t = {entry['time']:.3f} s): exact FL gives the exact "
            "second-order response (3.1 % overshoot at xi = 0.74), the thesis's runs are not (0.275 %, Tables 5.3-5.5; see ../thesis/README.md)"
        )
    where = "starts at its extreme" if entry["where"] != "transient" else f"peaks at t = {entry['time']:.3f} s"
    return (
        f"the thesis's torque goes further than ours (as its tau1 at 7.5 rad/s climbs from 22.3378 at t = 0 to "
        f"22.9040, Table 5.6); under exact FL ours {where}: the printed run is not the exact-FL one"
    )


def table_4_1_comparison(
    *, model: str | ArmModel = "thesis", xi: float = 0.74, seconds: float = 5.0, dt: float = 1e-3
) -> list[dict[str, Any]]:
    """All 30 torque extremes of Table 4.1, ours next to the printed ones.

    Runs the five omega0 rows (step from rest, no disturbance) in one recorded batch.
    Each entry: ``omega0``, ``alpha``, ``beta``, ``joint`` (1-3), ``extreme``
    (``"min"``/``"max"``), ``computed`` (our applied-torque extreme), ``time`` (when it
    occurs), ``printed``, ``rel_diff`` ((computed - printed) / |printed|), ``where``,
    ``exact``, ``tau_start`` (tau_i(0)) and ``reason``.

    ``where`` is ``"t=0"`` when the extreme is tau(0) itself, fixed exactly by the
    equations (tau(0) = M(0) chi(0) + G(0)); ``"t=0+"`` when it is the right limit at 0,
    where the Coulomb term Fs sgn(qd) switches on toward the extreme (the fixed-step run
    samples it one step late; ``exact`` is the limit tau(0) + Fs sgn(chi(0))); otherwise
    ``"transient"`` (``exact`` None). ``reason`` is one line for entries more than 3 % off,
    else "".
    """
    plant = make_model(model)
    om = sorted(TABLE_4_1)
    batch = simulate_batch([MPCController(o, xi) for o in om], plant=plant, seconds=seconds, dt=dt, record=True)
    entries = []
    for k, o in enumerate(om):
        assert batch.recordings is not None  # record=True
        rec = batch.recordings[k]
        par = mpc_parameters(o, xi)
        tau0, tau0p = _start_torques(plant, par.alpha)
        for j in range(3):
            for e, kind in enumerate(("min", "max")):
                series = rec.tau[:, j]
                idx = int(np.argmin(series) if kind == "min" else np.argmax(series))
                value = float(batch.tau_min[k, j] if kind == "min" else batch.tau_max[k, j])
                toward = (tau0p[j] < tau0[j]) if kind == "min" else (tau0p[j] > tau0[j])
                if idx == 0 and not toward:
                    where, exact = "t=0", float(tau0[j])
                elif idx <= 1 and toward:
                    where, exact = "t=0+", float(tau0p[j])
                else:
                    where, exact = "transient", None
                printed = TABLE_4_1[o][j][e]
                entry: dict[str, Any] = {
                    "omega0": o,
                    "alpha": par.alpha,
                    "beta": par.beta,
                    "joint": j + 1,
                    "extreme": kind,
                    "computed": value,
                    "time": float(rec.t[idx]),
                    "printed": printed,
                    "rel_diff": (value - printed) / abs(printed),
                    "where": where,
                    "exact": exact,
                    "tau_start": float(tau0[j]),
                }
                entry["reason"] = _reason(entry) if abs(entry["rel_diff"]) > REASON_THRESHOLD else ""
                entries.append(entry)
    return entries


def format_table_4_1(entries: Sequence[dict[str, Any]]) -> str:
    """Markdown: the 30 entries of :func:`table_4_1_comparison`, ours next to the thesis's."""
    lines = [
        "| omega0 | joint | extreme | ours [N m] | at t [s] | where | exact [N m] | thesis [N m] | diff | reason |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in entries:
        exact = "" if e["exact"] is None else f"{e['exact']:.4f}"
        lines.append(
            f"| {e['omega0']:g} | {e['joint']} | {e['extreme']} | {e['computed']:.4f} | {e['time']:.3f} | "
            f"{e['where']} | {exact} | {e['printed']:g} | {100 * e['rel_diff']:+.2f} % | {e['reason']} |"
        )
    return "\n".join(lines) + "\n"
