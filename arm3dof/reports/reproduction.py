"""Thesis reproduction: every table the thesis prints, "thesis" / "ours" / "difference".

Differences beyond 3 % carry a one-line reason. The closed loops of both controllers are
*linear* once feedback linearization cancels the (same) model exactly, so most of the
thesis's step figures can be checked against closed-form second- and third-order
responses; where the printed number is not what its own equations give, we say so.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof import thesis_values as TV
from arm3dof._format import fmt, md_table
from arm3dof._io import atomic_write_text, write_json
from arm3dof.control import MPCController, PIDController, mpc_parameters
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.model import ArmParams, ThesisModel, fk
from arm3dof.model.disturbance import BandLimitedWhiteNoise, PayloadPulse
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.reports.common import HEADLINE_COLUMNS, headline_row, rel_diff
from arm3dof.reports.thesis_figures import overlay_figures
from arm3dof.reports.unreported import unreported_section
from arm3dof.tuning.pid import derivative_lag_peaks, mpc_printed_check, pid_settling_without_integral, second_order_step

JOINTS = (1, 2, 3)
NOISE_SEED = 100  # the thesis's Band-Limited White Noise seed (our stream differs from MATLAB's)


def second_order_overshoot(xi: float) -> float:
    """Return the step overshoot [%] of alpha / (s^2 + beta s + alpha) at damping ratio ``xi`` < 1.

    Under exact feedback linearization the MPC loop is this system (eqs. 4.24-4.30), so with
    xi = 0.74 it overshoots by 3.2 %, not the 0.275 % of Tables 5.3-5.5.
    """
    return 100.0 * math.exp(-math.pi * xi / math.sqrt(1.0 - xi * xi))


def _reason(key: str, ours: float, thesis: float, ctx: dict[str, Any]) -> str:
    """One line explaining a difference above 3 %."""
    xi = ctx["xi"]
    c = ctx["mpc_check"]
    lo, hi = c["above_printed_level"]
    other = (
        f"another configuration: 0.275 % needs xi = {c['xi_for_printed_overshoot']:.4f} (rise "
        f"{c['rise_time_at_that_xi']:.4f} s at omega0 = 7.5; the printed rise needs omega0 = "
        f"{c['omega0_matching_printed_rise']:.3f}, settling {c['settling_time_at_matching_omega0']:.4f} s)"
    )
    ps = ctx["pid_settling"]
    reasons = {
        "mpc.overshoot": (
            f"the exact xi = {xi} loop overshoots {c['overshoot']:.3f} % and stays above 1.00275 from {lo:.3f} s to "
            f"{hi:.3f} s, so no logging finer than ~{hi - lo:.1f} s misses it; " + other
        ),
        "mpc.settling_time": (
            f"the exact loop settles at {c['settling_time']:.4f} s (3.15 % overshoot decays into the 2 % band); "
            + other
        ),
        "mpc.rise_time": (
            f"the exact loop rises in {c['rise_time']:.4f} s, as the thesis's own section 6.1 run prints (0.3006 s); "
            + other
        ),
        "pid.overshoot": (
            "with exact cancellation each joint is the linear loop (Kp s + Ki)/(s^3 + Kd s^2 + Kp s + Ki) of the "
            "printed gains; its overshoot is what 'ours' shows"
        ),
        "pid.rise_time": "same linear third-order loop of the printed (4-decimal) gains; the thesis's figure is not what it gives",
        "pid.settling_time": (
            "set by the decay of the 8-10 % overshoot, not by the integral: with Ki = 0 the settling times are "
            + " / ".join(fmt(v) for v in ps["ki_zero"]["settling_time"])
            + " s (with Ki "
            + " / ".join(fmt(v) for v in ps["with_ki"]["settling_time"])
            + " s)"
        ),
        "pid.amplitude": "min/max of the torque over the run of the linear loop; the thesis's traces are from Simulink's variable-step solver",
        "mpc.amplitude": "min/max of the torque over the run; the thesis's traces are from Simulink's variable-step solver",
        "pid.peak": (
            "the printed joint-1 peak exceeds the printed starting torque by 1.09 N m; not sign() spikes (Coulomb "
            "friction is +-0.04 N m and the FL cancels it); a lagged derivative raises the peak above the start: a "
            f"filtered derivative N = {ctx['lag']['n_match']:.1f} (the lag that gives the printed IAE 0.5607) peaks at "
            + ", ".join(fmt(v) for v in ctx["lag"]["torque_peak"])
            + " N m, the printed peaks lie between ours and these (see ../tune-pid/report.md)"
        ),
        "mpc.peak": "signed peak of the torque over the run",
        "pid.final_error": "printed to 4 decimals from a run of unknown length; ours is e(5 s)",
        "dist.settling_time": "torque injection: see the chi column, which reproduces it",
        "dist.overshoot": (
            "torque injection: FL does not cancel tau_d, so qdd = chi + M^-1 tau_d: a steady 8 N m would deflect the "
            f"loop by M^-1 tau_d / alpha = {ctx['pulse_deflection']} rad (joints 1-3)"
        ),
        "dist.rise_time": "the rise happens before the pulse: it is the undisturbed MPC rise time",
        "chi.overshoot": (
            "joints 2-3 step downwards, so the upward pulse gives undershoot and stepinfo reports the step's own "
            f"{c['overshoot']:.3f} %; the printed values are consistent with a logged sample {ctx['peak_offset_ms']} ms "
            f"after the {c['peak_time']:.3f} s peak (a hypothesis: a variable-step log would do it, but the thesis "
            "gives neither its solver nor its logging); noise moves joints 2 and 3 apart by "
            f"{ctx.get('noise_split', '?')} %-points here (thesis: "
            f"{abs(TV.DISTURBANCE_CASE['overshoot'][1] - TV.DISTURBANCE_CASE['overshoot'][2]):.4f})"
        ),
        "params.p": "eq. 4.29 gives c/omega0 = 0.13915; the thesis printed 0.13925",
        "table41": "extreme reached after t = 0: depends on the solver and logging of the whole run",
    }
    return reasons.get(key, "see the notes above the table")


def _rows(label: str, key: str, thesis: tuple, ours: list, ctx, absolute: bool = False) -> list[list[Any]]:
    rows = []
    for j in range(3):
        t, o = float(thesis[j]), float(ours[j])
        if absolute or t == 0:
            d = o - t
            diff_txt = f"{fmt(d)} (abs)"
            big = abs(d) > 0.03 * max(abs(t), 1e-3) and abs(d) > 5e-4
        else:
            d = rel_diff(o, t)
            diff_txt = f"{d:+.2f} %" if math.isfinite(d) else "NaN"
            big = not math.isfinite(d) or abs(d) > 3.0
        rows.append([f"{label} joint {j + 1}", fmt(t), fmt(o), diff_txt, _reason(key, o, t, ctx) if big else ""])
    return rows


def _headline_under_disturbance(m: dict[str, Any]) -> str:
    """Check the thesis's conclusion "MPC outperforms PIDGA" on its own disturbance case.

    The thesis prints the section 6.1 run for MPC only; here PIDGA (Table 5.1 gains) runs the same
    pulse and noise (seed :data:`NOISE_SEED`) at both injection points, chi first (the one that
    reproduces section 6.1).
    """
    rows = []
    for at, mk, pk in (("chi", "mpc_dist_chi", "pid_dist_chi"), ("torque", "mpc_dist", "pid_dist")):
        a, b = m[mk], m[pk]
        rows.append(headline_row(at, a, b))
    chi_winner = "MPC" if m["mpc_dist_chi"]["iae"] < m["pid_dist_chi"]["iae"] else "PIDGA"
    return (
        "\n### The thesis's headline comparison under this disturbance\n\n"
        "The thesis concludes that MPC outperforms PIDGA, but runs the disturbance case with MPC only. With the "
        f"Table 5.1 gains on the same pulse and noise (seed {NOISE_SEED}, nominal plant), the lower IAE is "
        f"{chi_winner}'s at chi, the injection that reproduces section 6.1:\n\n"
        + md_table(
            HEADLINE_COLUMNS,
            rows,
        )
    )


def disturbance_signal_stats(run) -> dict[str, Any]:
    """Split a run's disturbance signal (section 3.6.4) into pulse, noise and sum, with the noise's statistics.

    ``run.disturbance`` is the joint-space signal d(t) before its injection point scales it; the
    pulse is :class:`~arm3dof.model.disturbance.PayloadPulse`, the rest is the band-limited noise.
    """
    pulse = PayloadPulse()(run.t)
    noise = np.asarray(run.disturbance) - pulse
    return {
        "noise_std_expected": BandLimitedWhiteNoise().std,
        "noise_std": [float(np.std(noise[:, j])) for j in range(3)],
        "noise_mean": [float(np.mean(noise[:, j])) for j in range(3)],
        "noise_max_abs": [float(np.max(np.abs(noise[:, j]))) for j in range(3)],
        "pulse_amplitude": list(PayloadPulse().amplitude),
        "pulse_window_s": [PayloadPulse().start, PayloadPulse().stop],
    }


def _disturbance_signals_text(st: dict[str, Any]) -> str:
    return (
        "\n## Figs. 3.10-3.12: the disturbance signals (section 3.6.4)\n\n"
        f"`disturbance_signals.png` draws the payload pulse ({st['pulse_amplitude'][0]:g}: N m when added to the "
        "torques, rad/s^2 when added to chi; from "
        f"{st['pulse_window_s'][0]:g} s to {st['pulse_window_s'][1]:g} s on every joint), the vibration noise "
        f"(band-limited white noise, power 2e-6, sample time 1 ms, seed {NOISE_SEED}) and their sum, as our runs "
        "apply them. The pulse is the thesis's. The noise has the thesis's statistics, not its samples (MATLAB's "
        "random stream cannot be replayed in numpy), so a figure of it can only match in kind: its standard deviation "
        f"over the 10 s run is {', '.join(fmt(v) for v in st['noise_std'])} (joints 1-3) against "
        f"sqrt(power / sample time) = {fmt(st['noise_std_expected'])}, its largest |sample| "
        f"{', '.join(fmt(v) for v in st['noise_max_abs'])}.\n"
    )


def build_thesis(  # noqa: C901  one report page, written in the order it reads
    out: Path, ga_gains: dict | None = None, ga_fitness: float | None = None, sweep: list | None = None
) -> dict:
    """Write ``out/README.md``, ``out/results.json`` and the figures; return the results."""
    out.mkdir(parents=True, exist_ok=True)
    xi = 0.74
    mpc = MPCController(7.5, xi)
    pid = PIDController()
    runs = {
        "mpc": run_experiment(mpc, "step"),
        "pid": run_experiment(pid, "step"),
        "mpc_dist": run_experiment(mpc, "step", disturbance="both", seed=NOISE_SEED),
        "mpc_dist_chi": run_experiment(mpc, "step", disturbance="both", seed=NOISE_SEED, disturbance_at="chi"),
        "pid_dist_chi": run_experiment(pid, "step", disturbance="both", seed=NOISE_SEED, disturbance_at="chi"),
        "pid_dist": run_experiment(pid, "step", disturbance="both", seed=NOISE_SEED),
        "mpc_sine": run_experiment(mpc, "sine"),
        "mpc_ramp": run_experiment(mpc, "ramp"),
    }
    m = {k: compute_metrics(v) for k, v in runs.items()}

    M_t = ThesisModel().inertia(THESIS_TARGET)
    deflection = np.linalg.solve(M_t, np.full(3, 8.0)) / mpc.alpha

    mpc_check = mpc_printed_check()
    # offset from the exact peak at which the response reads the printed joint-2/3 overshoots
    peak_offset = []
    for printed in TV.DISTURBANCE_CASE["overshoot"][1:]:
        from scipy.optimize import brentq

        tp = mpc_check["peak_time"]
        peak_offset.append(
            brentq(
                lambda dt_, tp=tp, printed=printed: float(second_order_step(tp + dt_, xi, 7.5)) - 1 - printed / 100,
                0.0,
                0.3,
            )
            * 1e3
        )
    ctx = {
        "xi": xi,
        "pulse_deflection": ", ".join(f"{v:.3f}" for v in deflection),
        "mpc_check": mpc_check,
        "pid_settling": pid_settling_without_integral(),
        "lag": derivative_lag_peaks(),
        "peak_offset_ms": " / ".join(f"{v:.0f}" for v in peak_offset),
    }
    par = mpc_parameters(7.5, xi)
    sections: list[str] = []
    results: dict[str, Any] = {
        "config": {
            "model": "thesis",
            "dt": 1e-3,
            "step_seconds": 5.0,
            "disturbed_seconds": 10.0,
            "noise_seed": NOISE_SEED,
            "mpc": {"omega0": 7.5, "xi": xi},
            "pid_gains": "thesis Table 5.1",
        },
        "mpc_parameters": {k: getattr(par, k) for k in ("c", "p", "w", "alpha", "beta")},
    }

    # Parameters and DH
    p = ArmParams()
    sections.append("## Robot parameters (Tables 3.1, 3.2)\n")
    sections.append(
        md_table(
            ["DH link", "a(i-1) [m]", "alpha(i-1)", "d(i) [m]", "theta(i)"],
            [
                ["1", "0", "90 deg", fmt(p.d1), "theta1"],
                ["2", fmt(p.a2), "0", "0", "theta2"],
                ["3", fmt(p.a3), "0", "0", "theta3"],
            ],
        )
    )
    sections.append(
        "\n"
        + md_table(
            ["parameter", "thesis", "ours"],
            [
                [name, fmt(v), fmt(getattr(p, name))]
                for name, v in (
                    ("d1", 0.15),
                    ("a2", 0.5),
                    ("a3", 0.5),
                    ("m1", 0.5),
                    ("m2", 0.5),
                    ("m3", 0.5),
                    ("r1", 0.075),
                    ("g", 9.81),
                    ("viscous", 2.66),
                    ("coulomb", 0.04),
                    ("torque_limit", 40.0),
                )
            ],
        )
    )
    # FK checks
    fk_rows = []
    for label, pose in (
        ("(pi/2, -pi/6, -pi/4)", (math.pi / 2, -math.pi / 6, -math.pi / 4)),
        ("(0, 0, 0)", (0.0, 0.0, 0.0)),
    ):
        pos = fk(pose)[:3, 3]
        for axis, t_val, o_val in zip("xyz", TV.FK_POSES[label]["position"], pos):
            fk_rows.append([f"{label} {axis}", fmt(t_val), fmt(o_val), fmt(o_val - t_val) + " (abs)", ""])
    results["fk"] = {
        label: fk(q)[:3, 3].tolist()
        for label, q in (("pose", (math.pi / 2, -math.pi / 6, -math.pi / 4)), ("zero", (0, 0, 0)))
    }
    sections.append("\n## Forward kinematics checks (chapter 5)\n")
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], fk_rows))

    # Table 5.2
    rows = []
    for k in ("p", "w", "alpha", "beta"):
        t_val, o_val = TV.MPC_PARAMETERS[k], getattr(par, k)
        d = rel_diff(o_val, t_val)
        rows.append(
            [
                k,
                fmt(t_val),
                fmt(o_val, 5),
                f"{d:+.3f} %",
                _reason("params.p", o_val, t_val, ctx) if k == "p" else "",
            ]
        )
    sections.append("\n## MPC parameters at omega0 = 7.5 rad/s, xi = 0.74 (Table 5.2, eqs. 4.21-4.29)\n")
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))

    # Table 4.1
    if sweep:
        rows = []
        for entry in sweep:
            w0 = float(entry["omega0"])
            if w0 not in TV.TABLE_4_1:
                continue
            printed_row = TV.TABLE_4_1[w0]
            ours = [
                entry["tau_min"][0],
                entry["tau_max"][0],
                entry["tau_min"][1],
                entry["tau_max"][1],
                entry["tau_min"][2],
                entry["tau_max"][2],
            ]
            for name, t_val, o_val in zip(
                ("tau1 min", "tau1 max", "tau2 min", "tau2 max", "tau3 min", "tau3 max"), printed_row, ours
            ):
                d = rel_diff(o_val, t_val)
                rows.append(
                    [
                        f"omega0 = {fmt(w0, 1)} {name}",
                        fmt(t_val),
                        fmt(o_val),
                        f"{d:+.2f} %",
                        _reason("table41", o_val, t_val, ctx) if abs(d) > 3 else "",
                    ]
                )
        sections.append("\n## Table 4.1: torque range over the step response against omega0 (xi = 0.74)\n")
        sections.append(
            "Extremes reached at t = 0 are fixed by tau(0) = M(0) chi(0) + G(0) and match; the others depend on the whole run. "
            "The full sweep and the omega0 search are in [../tune-mpc/report.md](../tune-mpc/report.md).\n\n"
        )
        sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))

    # Table 5.1
    sections.append("\n## Table 5.1: PIDGA gains\n")
    if ga_gains is not None:
        assert ga_fitness is not None  # given with ga_gains
        rows = []
        for k in ("kp", "ki", "kd"):
            for j in range(3):
                t_val, o_val = TV.PIDGA_GAINS[k][j], ga_gains[k][j]
                rows.append(
                    [
                        f"{k.capitalize()}{j + 1}",
                        fmt(t_val),
                        fmt(o_val),
                        f"{rel_diff(o_val, t_val):+.1f} %",
                        "a GA optimum: see ../tune-pid/report.md" if abs(rel_diff(o_val, t_val)) > 3 else "",
                    ]
                )
        iae_thesis_gains = m["pid"]["iae"]
        rows.append(
            [
                "best fitness (IAE)",
                fmt(TV.PIDGA_FITNESS),
                fmt(ga_fitness),
                f"{rel_diff(ga_fitness, TV.PIDGA_FITNESS):+.2f} %",
                f"IAE of the printed gains on the printed equations is {fmt(iae_thesis_gains)}; no gains in the bounds reach 0.5607 (see ../tune-pid/report.md)",
            ]
        )
        sections.append(md_table(["gain", "thesis", "ours (tune-pid default)", "difference", "reason"], rows))
        results["pidga"] = {"gains": ga_gains, "fitness": ga_fitness, "iae_of_thesis_gains": iae_thesis_gains}

    # Tables 5.3-5.5
    sections.append("\n## Tables 5.3-5.5: step response (stepinfo: rise 10-90 %, settling 2 %, overshoot % of step)\n")
    sections.append(
        f"Both controllers act on exactly linearized joints, so MPC is alpha/(s^2+beta s+alpha) (overshoot "
        f"{second_order_overshoot(xi):.3f} % for xi = {xi}) and PIDGA is (Kp s+Ki)/(s^3+Kd s^2+Kp s+Ki) per joint.\n\n"
    )
    rows = []
    for ctrl in ("pid", "mpc"):
        for q in ("rise_time", "settling_time", "overshoot"):
            ours = [m[ctrl]["joints"][j][q] for j in range(3)]
            rows += _rows(
                f"{'PIDGA' if ctrl == 'pid' else 'MPC'} {q}", f"{ctrl}.{q}", TV.STEP_METRICS[ctrl][q], ours, ctx
            )
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))

    # Tables 5.6-5.8
    sections.append("\n## Tables 5.6-5.8: joint torques [N m] and synthetic control chi(0) [rad/s^2]\n")
    rows = []
    for ctrl in ("pid", "mpc"):
        lab = "PIDGA" if ctrl == "pid" else "MPC"
        for q in ("start", "amplitude", "peak"):
            rows += _rows(f"{lab} torque {q}", f"{ctrl}.{q}", TV.TORQUES[ctrl][q], m[ctrl]["torque"][q], ctx)
        rows += _rows(f"{lab} chi(0)", f"{ctrl}.chi", TV.CHI_START[ctrl], m[ctrl]["chi_start"], ctx)
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))

    # Table 5.9
    sections.append("\n## Table 5.9: final error e(5 s) [rad]\n")
    rows = []
    for ctrl in ("pid", "mpc"):
        ours = runs[ctrl].error[-1].tolist()
        rows += _rows(
            f"{'PIDGA' if ctrl == 'pid' else 'MPC'} final error",
            f"{ctrl}.final_error",
            TV.FINAL_ERROR[ctrl],
            ours,
            ctx,
            absolute=True,
        )
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))

    # Disturbance case (section 6.1), both injection points
    ctx["noise_split"] = fmt(
        abs(m["mpc_dist_chi"]["joints"][1]["overshoot"] - m["mpc_dist_chi"]["joints"][2]["overshoot"])
    )
    sections.append(
        f"\n## Section 6.1: MPC with payload pulse (8 u(t-5) - 8 u(t-5.5)) and vibration noise (seed {NOISE_SEED}), 10 s\n\n"
        "These values appear only in section 6.1 (conclusions), not in chapter 5. The thesis does not say where its "
        "diagram adds the disturbance. Added to the joint torques (eq. 3.75, `--disturbance-at torque`) the 8 N m "
        "pulse is far too strong; added to the synthetic control chi before the feedback linearization "
        "(`--disturbance-at chi`: qdd = chi + d, an 8 rad/s^2 pulse) it reproduces the printed rise and settling "
        "times and the joint-1 overshoot. Regenerate one run with `arm3dof simulate --controller mpc --disturbance "
        f"both --disturbance-at chi --seed {NOISE_SEED}`.\n\n"
    )
    rows = []
    for q in ("rise_time", "settling_time", "overshoot"):
        for j in range(3):
            t_val = float(TV.DISTURBANCE_CASE[q][j])
            o_chi = float(m["mpc_dist_chi"]["joints"][j][q])
            o_tq = float(m["mpc_dist"]["joints"][j][q])
            d_chi, d_tq = rel_diff(o_chi, t_val), rel_diff(o_tq, t_val)
            reason = ""
            if abs(d_chi) > 0.5:
                reason = _reason(f"chi.{q}", o_chi, t_val, ctx)
            elif abs(d_tq) > 3:
                reason = "chi: within 0.5 %; " + _reason(f"dist.{q}", o_tq, t_val, ctx)
            rows.append(
                [
                    f"MPC disturbed {q} joint {j + 1}",
                    fmt(t_val),
                    fmt(o_chi),
                    f"{d_chi:+.2f} %",
                    fmt(o_tq),
                    f"{d_tq:+.2f} %",
                    reason,
                ]
            )
    sections.append(
        md_table(["quantity", "thesis", "ours, at chi", "difference", "ours, at torque", "difference", "reason"], rows)
    )
    results["disturbance_case"] = {
        "chi": {q: [j[q] for j in m["mpc_dist_chi"]["joints"]] for q in ("rise_time", "settling_time", "overshoot")},
        "torque": {q: [j[q] for j in m["mpc_dist"]["joints"]] for q in ("rise_time", "settling_time", "overshoot")},
        "chi_fixed_point_iterations": runs["mpc_dist_chi"].info["chi_fixed_point_iterations"],
    }

    def late_error(run) -> list[float]:
        return [float(np.max(np.abs(run.error[run.t >= 7.0, j]))) for j in range(3)]

    recovered = {"chi": late_error(runs["mpc_dist_chi"]), "torque": late_error(runs["mpc_dist"])}
    sections.append(
        f"\nAfter the pulse the arm returns to steady operation: in the run at chi (the one that reproduces section "
        f"6.1) max |e| over 7-10 s = {', '.join(fmt(v) for v in recovered['chi'])} rad (joints 1-3), against a step "
        f"of {fmt(math.pi / 2)}, {fmt(math.pi / 6)}, {fmt(math.pi / 4)} rad (at the torque: "
        f"{', '.join(fmt(v) for v in recovered['torque'])} rad).\n"
    )
    sections.append(_headline_under_disturbance(m))

    sections.append(unreported_section(runs, results))
    figs = overlay_figures(out, runs)
    results["disturbance_signals"] = disturbance_signal_stats(runs["mpc_dist_chi"])
    sections.append(_disturbance_signals_text(results["disturbance_signals"]))
    sections.append(
        "\n## Figures (cf. thesis Figs. 3.10-3.12 and 5.4-5.30)\n\n"
        "The disturbance case is drawn as the run that reproduces section 6.1 (pulse and noise added to chi); "
        "every disturbed figure names its injection point in its title.\n\n"
        + "\n".join(f"![{f}]({f})" for f in figs)
        + "\n"
    )
    results["metrics"] = m
    results["disturbance_recovery_max_error"] = recovered
    header = (
        "# Thesis reproduction\n\n"
        "Every table the thesis prints, next to what its own equations give here (thesis model, exact feedback "
        "linearization, fixed-step RK4 at 1 ms, 5 s step from rest to (pi/2, -pi/6, -pi/4)). 'difference' is "
        "(ours - thesis)/|thesis|; every difference beyond 3 % has a reason. Regenerate with "
        "`arm3dof report --only thesis`.\n\n"
    )
    atomic_write_text(out / "README.md", header + "".join(sections))
    write_json(out / "results.json", results)
    return results
