"""``tune-pid``'s report: ``report.md`` and its four PNG figures, built in memory.

Every file is returned as bytes so that the caller writes the whole set at once (see
:func:`arm3dof.tuning.pid.report`). :func:`build_report` writes ``report.md`` from the
result, the recorded runs of the tuned and the Table 5.1 gains (:func:`response_runs`),
their step metrics (:mod:`arm3dof.metrics`) and the thesis-gap analysis
(:mod:`arm3dof.tuning.pid._gap`).

The figures are drawn from plain data (:func:`figure_inputs`: a spec of numbers and strings,
and arrays), which keeps them apart from the simulator: the tests draw them from made-up
histories and runs, and :func:`render` gives the same bytes for the same data.
``spec`` (JSON-able): ``objective``, ``population``, ``seed``, ``thesis_line`` (the thesis's
printed best cost where it is comparable, else None), ``step`` (the reference is a step),
``step_window`` [s], ``torque_limit`` [N m]. ``arrays``: ``history_best``,
``history_mean`` (cost per generation) and, for ``run`` in ``tuned`` and ``thesis``,
``{run}_t``, ``{run}_q``, ``{run}_tau``, ``{run}_chi``, ``{run}_reference`` of the recorded
runs.
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np

from arm3dof import thesis_values as TV
from arm3dof._format import fmt, md_table
from arm3dof.control import THESIS_PID_GAINS, PIDController, pid_from_design
from arm3dof.metrics import compute_metrics
from arm3dof.model import ThesisModel
from arm3dof.model.disturbance import make_disturbance
from arm3dof.simulation import SimulationResult, simulate
from arm3dof.tuning.pid._config import TunePIDConfig
from arm3dof.tuning.pid._ga import TunePIDResult
from arm3dof.tuning.pid._gap import mpc_printed_check, pid_settling_without_integral
from arm3dof.tuning.pid._objective import RobustPIDObjective

__all__ = [
    "FIGURES",
    "FIGURE_NAMES",
    "PANELS",
    "STEP_WINDOW",
    "build_report",
    "figure_inputs",
    "fitness_figure",
    "png_bytes",
    "render",
    "render_figures",
    "response_figure",
    "response_runs",
]


#: [s] time shown in the response figures of a step (the transient is over by then)
STEP_WINDOW = 2.0

#: figure file -> what it shows
FIGURES = {
    "fitness.png": "best and mean cost per generation",
    "joints.png": "joint angles, tuned vs Table 5.1 gains",
    "torques.png": "applied torques, tuned vs Table 5.1 gains",
    "chi.png": "synthetic control chi, tuned vs Table 5.1 gains",
}


def response_runs(
    config: TunePIDConfig, gains: dict[str, Any], design: dict[str, float] | None = None
) -> dict[str, SimulationResult]:
    """Record runs of the tuned design and the Table 5.1 gains on the tuning (nominal) experiment."""
    dist = make_disturbance(config.disturbance)
    kw: dict[str, Any] = {
        "plant": config.model,
        "reference": config.reference,
        "disturbance": dist,
        "seconds": config.horizon,
        "dt": config.dt,
        "seed": config.noise_seed if dist.is_random else None,
    }
    return {
        "tuned": simulate(pid_from_design({**gains, **(design or {})}), **kw),
        "thesis": simulate(PIDController(**THESIS_PID_GAINS), **kw),
    }


def figure_inputs(
    result: TunePIDResult, runs: dict[str, SimulationResult]
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Gather the plain data :func:`arm3dof.tuning.pid._report.render` draws the figures from."""
    cfg = result.config
    comparable = (
        cfg.objective == "iae"
        and not cfg.robust
        and not cfg.has_constraints
        and (cfg.model, cfg.reference, cfg.disturbance) == ("thesis", "step", "none")
    )
    spec = {
        "objective": cfg.objective,
        "population": cfg.population,
        "seed": cfg.seed,
        "thesis_line": TV.PIDGA_FITNESS if comparable else None,
        "step": cfg.reference == "step",
        "step_window": STEP_WINDOW,
        "torque_limit": float(runs["tuned"].torque_limit),
    }
    arrays = {
        "history_best": np.asarray(result.history_best, dtype=np.float64),
        "history_mean": np.asarray(result.history_mean, dtype=np.float64),
    }
    for run in ("tuned", "thesis"):
        for attr in ("t", "q", "tau", "chi", "reference"):
            arrays[f"{run}_{attr}"] = getattr(runs[run], attr)
    return spec, arrays


def render_figures(result: TunePIDResult, runs: dict[str, SimulationResult]) -> dict[str, bytes]:
    """Draw the figures of :data:`FIGURES` in this process."""
    return render(*figure_inputs(result, runs))


def _gains_table(result: TunePIDResult) -> str:
    header = ["gains", *(f"{g}{j}" for g in ("Kp", "Ki", "Kd") for j in (1, 2, 3))]
    rows = [
        ["tuned (tune-pid)", *(result.gains[g][j] for g in ("kp", "ki", "kd") for j in range(3))],
        ["thesis Table 5.1", *(TV.PIDGA_GAINS[g][j] for g in ("kp", "ki", "kd") for j in range(3))],
    ]
    return md_table(header, rows)


def _metrics_table(m_tuned: dict, m_thesis: dict) -> str:
    pid = TV.STEP_METRICS["pid"]
    tq = TV.TORQUES["pid"]
    rows: list[list[Any]] = []
    for key, label, unit in (
        ("rise_time", "rise time", "s"),
        ("settling_time", "settling time (2 %)", "s"),
        ("overshoot", "overshoot", "%"),
    ):
        for j in range(3):
            rows.append(
                [f"{label} [{unit}]", str(j + 1), m_tuned["joints"][j][key], m_thesis["joints"][j][key], pid[key][j]]
            )
    for key, label in (
        ("start", "torque at t = 0"),
        ("amplitude", "torque amplitude (max - min)"),
        ("peak", "torque peak"),
    ):
        for j in range(3):
            rows.append(
                [f"{label} [N m]", str(j + 1), m_tuned["torque"][key][j], m_thesis["torque"][key][j], tq[key][j]]
            )
    for j in range(3):
        rows.append(
            ["chi(0) [rad/s^2]", str(j + 1), m_tuned["chi_start"][j], m_thesis["chi_start"][j], TV.CHI_START["pid"][j]]
        )
    for j in range(3):
        rows.append(
            [
                "final error [rad]",
                str(j + 1),
                m_tuned["final_error"][j],
                m_thesis["final_error"][j],
                TV.FINAL_ERROR["pid"][j],
            ]
        )
    rows.append(["IAE", "all", m_tuned["iae"], m_thesis["iae"], TV.PIDGA_FITNESS])
    for key, label in (
        ("saturated_fraction", "commanded > limit [% of samples]"),
        ("time_at_limit_fraction", "applied at limit [% of samples]"),
    ):
        rows.append([label, "all", 100 * m_tuned[key], 100 * m_thesis[key], "-"])
    header = ["metric", "joint", "tuned gains (ours)", "Table 5.1 gains (ours)", "thesis (Tables 5.1, 5.3-5.9)"]
    return md_table(header, rows)


def _printed_mpc_text() -> str:
    """Why the printed MPC step figures (Tables 5.3-5.5) are not the xi = 0.74 loop's, computed."""
    c = mpc_printed_check()
    p = pid_settling_without_integral()
    lo, hi = c["above_printed_level"]
    return (
        "The printed PIDGA overshoots and settling times are lower than the equations give for the same gains, while "
        "the rise times agree. The PIDGA settling times are set by the decay of the 8-10 % overshoot, not by the "
        "integral: with Ki = 0 they are "
        + " / ".join(fmt(v) for v in p["ki_zero"]["settling_time"])
        + " s against "
        + " / ".join(fmt(v) for v in p["with_ki"]["settling_time"])
        + " s with the Table 5.1 Ki.\n\n"
        f"The printed MPC figures cannot come from the printed MPC loop, and not because of coarse logging: the exact "
        f"xi = {c['xi']} response at omega0 = {c['omega0']} overshoots by {c['overshoot']:.3f} % and stays above "
        f"1 + {c['printed']['overshoot']} % from {lo:.3f} s to {hi:.3f} s, so any logging step finer than about "
        f"{hi - lo:.2f} s records an overshoot near {c['overshoot']:.1f} %. An overshoot of {c['printed']['overshoot']} % "
        f"needs xi = {c['xi_for_printed_overshoot']:.4f}, which at omega0 = {c['omega0']} rises in "
        f"{c['rise_time_at_that_xi']:.4f} s, not the printed {c['printed']['rise_time']} s; that xi gives the printed "
        f"rise time at omega0 = {c['omega0_matching_printed_rise']:.3f} rad/s, whose settling time is "
        f"{c['settling_time_at_matching_omega0']:.4f} s (printed {c['printed']['settling_time']} s). The thesis's own "
        f"disturbed run (section 6.1) prints rise 0.3006 s and overshoot 3.104 / 3.108 % on joints 2 and 3, i.e. the "
        f"exact xi = {c['xi']} loop (rise {c['rise_time']:.4f} s): Tables 5.3-5.5 come from another configuration, "
        "which the thesis does not state and which is not determined here. The xi = "
        f"{c['xi_for_printed_overshoot']:.2f}, {c['omega0_matching_printed_rise']:.1f} rad/s loop that fits their "
        f"overshoot and rise is not it: its chi(0) is alpha = omega0^2 = {c['omega0_matching_printed_rise'] ** 2:.1f} "
        f"per rad of step, where the thesis's chi(0) = {TV.CHI_START['mpc'][0]} (which we reproduce exactly) needs "
        f"alpha = {TV.CHI_START['mpc'][0] / (math.pi / 2):.2f} (../thesis/README.md says the same)."
    )


def _gap_section(gap: dict[str, Any]) -> str:
    h = gap["horizon"]
    bd = gap["backward_difference"]
    match = gap["backward_difference_match"]
    opt = gap["bound_optimum"]
    need = gap["kp_needed"]
    fd = gap["filtered_derivative"]
    lines = [
        "## Why the thesis's 0.5607 is not reached",
        "",
        "All numbers on the thesis experiment (thesis model, step from rest to (pi/2, -pi/6, -pi/4) rad), "
        "computed when this report was written (`arm3dof.tuning.pid.thesis_gap`).",
        "",
        f"- **The Table 5.1 gains on the printed equations give IAE {fmt(h['5'])}** over 5 s with RK4 at 1 ms, "
        f"{100 * (h['5'] / gap['printed'] - 1):.1f} % above the printed 0.5607. The run does not saturate "
        f"({100 * gap['saturated_fraction']:.1f} % of samples), so feedback linearization is exact and the closed loop is "
        "linear: the exact solution of that linear loop (matrix exponential, sampled every 1 ms) gives "
        f"{gap['linear_reference']:.9f} (kernel: {h['5']:.9f}).",
        f"- **Solver**: RK4 at dt = 10, 1, 0.1 ms gives {fmt(gap['dt']['0.01'], 7)}, {fmt(gap['dt']['0.001'], 7)}, "
        f"{fmt(gap['dt']['0.0001'], 7)}: converged. A Simulink-default variable-step ode45 (Dormand-Prince, rtol 1e-3, "
        f"max step T/50), with the IAE taken over its own {gap['ode45']['5']['steps']} / {gap['ode45']['10']['steps']} "
        f"steps as `EvalObj` does, gives {fmt(gap['ode45']['5']['iae'])} (5 s) and {fmt(gap['ode45']['10']['iae'])} (10 s, "
        "Simulink's default stop time): *higher*, not lower.",
        "- **Logging step**: the trapezoid rule over samples every 1, 10, 50, 100, 200 ms gives "
        + ", ".join(fmt(v) for v in gap["logging"].values())
        + ": coarser logging also raises the value.",
        "- **Horizon**: with Ki > 0 the loop has a slow real pole near -Ki/Kp that unwinds the integral, so the IAE "
        "grows with the horizon: "
        + ", ".join(f"{k} s: {fmt(v)}" for k, v in h.items())
        + f". Only a horizon of {gap['horizon_for_printed']:.3f} s would give 0.5607, shorter than the thesis's own "
        "settling times (0.66-0.71 s, Tables 5.3-5.5), so its runs were longer than that.",
        f"- **Bounds**: each joint is the linear loop e''' + Kd e'' + Kp e' + Ki e = 0 with the same IAE per radian of "
        f"step, so the best IAE inside the bounds is at Kp = 60, Ki = 0, Kd = {opt['kd']:.4f} on every joint: "
        f"**{opt['iae']:.5f}**. With Ki = 0 and the damping ratio fixed the response is a time-scaled copy "
        f"(IAE ~ 1/sqrt(Kp)), so 0.5607 would need Kp = {need['kp']:.2f} (Kd = {need['kd']:.3f}; simulated: "
        f"{fmt(need['iae'])}), outside the thesis's bound of 60. The thesis widened the GA's bounds until the gains "
        "stopped changing; with the optimum on the Kp = 60 bound and the IAE still falling like 1/sqrt(Kp) there, "
        "that procedure cannot have converged: each wider Kp bound would have moved the gains again.",
        "- **A mechanism that does lower it**: a derivative taken as a backward difference over the solver step h "
        "(as Simulink's Derivative block does; here explicit Euler at step h) removes damping early in the response: "
        "h = 1, 5, 10, 20 ms give " + ", ".join(fmt(v) for v in bd.values()) + f"; h = {1e3 * match['h']:.1f} ms gives "
        f"{fmt(match['iae'])} (Euler with the exact derivative gives {fmt(gap['euler_only']['0.01'])} at 10 ms and "
        f"{fmt(gap['euler_only']['0.02'])} at 20 ms: the lowering comes from the lagged derivative). It leaves chi(0) and tau(0) unchanged (which we reproduce exactly) and raises the torque "
        f"peaks to {', '.join(fmt(v) for v in match['torque_peak'])} N m (ours: "
        f"{', '.join(fmt(v) for v in gap['ours_torque_peak'])}; thesis: {', '.join(fmt(v) for v in TV.TORQUES['pid']['peak'])}). "
        "The thesis's peaks lie between the two.",
        f"- **The same lag, filtered**: Simulink's PID block with a filtered derivative Kd N s/(s + N) (filter state "
        f"started at e(0), so chi(0) = Kp e(0) is kept) gives {fmt(fd['iae_default'])} at its default N = 100 and "
        f"{fmt(fd['iae_match'])} at N = {fd['n_match']:.1f} (time constant {1e3 * fd['tau_match']:.1f} ms; torque peaks "
        f"{', '.join(fmt(v) for v in fd['torque_peak'])} N m). A backward difference over h = {1e3 * match['h']:.1f} ms "
        "lags the derivative by about h, a filter by 1/N: the mechanism that reaches the printed 0.5607 is a "
        "derivative lag of about 15 ms of either kind, not specifically a backward difference. The thesis gives "
        "neither its solver nor its derivative block, so which one it was stays open.",
        "",
        "Conclusion: on the printed equations no gains inside the printed bounds reach 0.5607 (the bounded optimum is "
        f"{opt['iae']:.5f}); the Table 5.1 gains are {100 * (h['5'] / opt['iae'] - 1):.2f} % above that optimum"
        + (
            f", the gains tuned here {100 * (gap['tuned']['5'] / opt['iae'] - 1):.2f} % (IAE {gap['tuned']['5']:.5f} "
            "over 5 s)."
            if "tuned" in gap
            else "."
        ),
        "",
    ]
    return "\n".join(lines)


def _constraints_text(config: TunePIDConfig, result: TunePIDResult) -> str:
    if not config.has_constraints:
        return "none (as the thesis: the plant saturates at the torque limit)"
    parts = []
    if config.torque_limit is not None:
        parts.append(f"|tau| <= {config.torque_limit:g} N m")
    if config.max_overshoot is not None:
        parts.append(f"overshoot <= {config.max_overshoot:g} %")
    if config.max_settling is not None:
        parts.append(f"settling time <= {config.max_settling:g} s")
    how = (
        f"penalised (weight {config.penalty_weight:g} C0)"
        if config.constraint == "penalize"
        else "rejected (10 C0 + violation)"
    )
    state = "feasible" if result.violation == 0 else f"violated (normalised violation {result.violation:.4g})"
    return f"{', '.join(parts)}, {how}; best candidate {state}"


def build_report(
    result: TunePIDResult,
    *,
    versions: dict[str, str],
    timing: dict[str, float],
    gap: dict[str, Any] | None,
    runs: dict[str, SimulationResult] | None = None,
) -> dict[str, bytes]:
    """``report.md`` and the figures of :data:`FIGURES`, as bytes by file name.

    ``runs``: :func:`response_runs` of the result, if the caller has them.
    """
    cfg = result.config
    if runs is None:
        runs = response_runs(cfg, result.gains, result.design)
    files = render_figures(result, runs)
    m_tuned, m_thesis = compute_metrics(runs["tuned"]), compute_metrics(runs["thesis"])
    baseline = None
    if result.robust is not None:  # the Table 5.1 gains on the same tuning plants, with the same objective
        thesis_pid = PIDController(**THESIS_PID_GAINS, model=ThesisModel())  # the nominal model the GA's designs scale
        baseline = RobustPIDObjective(cfg).controller_summary(thesis_pid)
    random_noise = make_disturbance(cfg.disturbance).is_random
    thesis_experiment = cfg.model == "thesis" and cfg.reference == "step" and cfg.disturbance == "none"
    lines = [
        "# tune-pid: genetic-algorithm PID tuning (the thesis's PIDGA)",
        "",
        "Feedback linearization + PID (eq. 4.32), nine gains tuned by a genetic algorithm (pygad "
        f"{versions.get('pygad', '?')}) as the thesis's Appendix B does with MATLAB `ga`.",
        "",
        "| setting | value |",
        "|---|---|",
        f"| population, generations | {cfg.population}, {cfg.generations} |",
        f"| bounds | Kp [{cfg.kp_bounds[0]:g}, {cfg.kp_bounds[1]:g}], Ki [{cfg.ki_bounds[0]:g}, {cfg.ki_bounds[1]:g}], "
        f"Kd [{cfg.kd_bounds[0]:g}, {cfg.kd_bounds[1]:g}] |",
        f"| experiment | model {cfg.model}, reference {cfg.reference}, disturbance {cfg.disturbance}"
        + (f" (one noise realisation, seed {cfg.noise_seed}, shared by every run)" if random_noise else "")
        + " |",
        f"| simulation | fixed-step RK4, dt {cfg.dt:g} s, horizon {cfg.horizon:g} s |",
        f"| objective | {cfg.objective.upper()} (trapezoid rule, summed over joints, eq. 4.31); pygad maximises -cost |",
        f"| constraints | {_constraints_text(cfg, result)} |",
        f"| GA | tournament (k = 3), SBX (eta 30), polynomial mutation (eta 20, p = 1/9), elite {cfg.elitism}, "
        f"{cfg.parents_mating} parents, seed {cfg.seed} |",
        # Wall-clock times stay out of the Markdown (they live in result.json "timing") so that two
        # runs with the same seed give byte-identical reports.
        f"| work | {result.simulations} closed-loop simulations on {timing['workers']} threads "
        "(wall times in `result.json`, key `timing`) |",
        "",
        "## Gains",
        "",
        _gains_table(result),
        f"Best cost: **{result.fitness:.5f}**"
        + (
            f" (the Table 5.1 gains on the same {cfg.plants} tuning plants with the same objective: "
            f"{baseline['cost']:.5f}, {100 * baseline['tuning_pass_rate']:.1f} % of the plants meeting spec v1)."
            if baseline is not None
            else f" (the Table 5.1 gains on the same experiment: {m_thesis['iae']:.5f}; thesis printed {TV.PIDGA_FITNESS})."
            if cfg.objective == "iae" and not cfg.has_constraints and thesis_experiment
            else f" (the Table 5.1 gains on the same experiment: {m_thesis[cfg.objective]:.5f})."
            if not cfg.has_constraints
            else "."
        ),
        "",
        "## Fitness per generation",
        "",
        "![fitness per generation](fitness.png)",
        "",
        "## Responses",
        "",
        "Tuned gains (solid) and the thesis's Table 5.1 gains (dashed) on the same experiment"
        + (f" (the first {STEP_WINDOW:g} s of the step response)." if cfg.reference == "step" else "."),
        "",
        "![joint angles](joints.png)",
        "",
        "![torques](torques.png)",
        "",
        "![chi](chi.png)",
        "",
        "## Metrics",
        "",
        "Step metrics as MATLAB `stepinfo` (`arm3dof.metrics.compute_metrics`: 10-90 % rise, 2 % settling, "
        "overshoot in % of the step); torques are the applied ones. The thesis column is the printed value"
        + ("" if thesis_experiment else " (for the thesis's step experiment, not the one tuned here)")
        + ".",
        "",
        _metrics_table(m_tuned, m_thesis),
        _printed_mpc_text(),
        "",
    ]
    if baseline is not None:  # set above exactly when result.robust is not None
        lines.append(_robust_section(result, baseline))
    if gap is not None:
        lines.append(_gap_section(gap))
    files["report.md"] = ("\n".join(lines)).encode("utf-8")
    return files


def _robust_section(result: TunePIDResult, baseline: dict[str, Any]) -> str:
    r = result.robust or {}
    b = baseline
    d = result.design
    lim = d.get("integrator_limit", float("inf"))
    return "\n".join(
        [
            "## Robust tuning",
            "",
            f"Every candidate was scored on the same {r['plants']} sampled plants (plant seed {r['plant_seed']}; "
            f"masses and pulse x U(1 -/+ {r['mass_spread']:g}), friction x U(1 -/+ {r['friction_spread']:g}); "
            f"disturbed 10 s step) with the `{r['objective']}` objective (per plant min(IAE, C0) + C0 if it misses "
            f"spec v1, C0 = {r['penalty_per_failing_plant']:.4g}). The experiment above is the nominal plant's.",
            "",
            "| on the tuning plants | tuned design | Table 5.1 gains |",
            "|---|---|---|",
            f"| meet spec v1 | {100 * r['tuning_pass_rate']:.1f} % | {100 * b['tuning_pass_rate']:.1f} % |",
            f"| mean IAE | {r['tuning_mean_iae']:.5f} | {b['tuning_mean_iae']:.5f} |",
            f"| mean cost, CVaR 10 % cost | {r['tuning_mean_cost']:.5f}, {r['tuning_cvar_cost']:.5f} | "
            f"{b['tuning_mean_cost']:.5f}, {b['tuning_cvar_cost']:.5f} |",
            f"| friction fraction (viscous cancelled) | {d.get('friction_fraction', 1.0):.5f} | 1 |",
            f"| integrator clamp [rad s] | {'none' if lim == float('inf') else f'{lim:.5g}'} | none |",
            "",
        ]
    )


#: response figure -> (recorded array, y label, with the reference)
PANELS = {
    "joints.png": ("q", "joint angle [rad]", True),
    "torques.png": ("tau", "applied torque [N m]", False),
    "chi.png": ("chi", "chi [rad/s^2]", False),
}

#: the files :func:`render` returns, in order
FIGURE_NAMES = ("fitness.png", *PANELS)

# The torques first: drawn into axes that held another panel, two corner pixels of its +-limit
# lines can come out differently; the other two panels come out as on new axes, pixel for pixel
# (tests/test_plots.py compares them).
_DRAWING_ORDER = ("torques.png", "joints.png", "chi.png")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fixed_layout(fig, left: float, right: float, bottom: float, top: float, hspace: float = 0.12) -> None:
    """Set the margins in inches, once, instead of ``tight_layout``, which measures every label twice.

    They hold tick labels of five characters (such as -1500) beside a two-line axis label
    (tests/test_plots.py).
    """
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left / w, right=1.0 - right / w, bottom=bottom / h, top=1.0 - top / h, hspace=hspace)


def png_bytes(fig) -> bytes:
    """Return ``fig`` as PNG bytes and close it."""
    data = _savefig(fig)
    _pyplot().close(fig)
    return data


def fitness_figure(spec: dict[str, Any], arrays: dict[str, np.ndarray]):
    """Best and mean cost per generation; the thesis's printed best where it is comparable."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    gens = np.arange(len(arrays["history_best"]))
    ax.semilogy(gens, arrays["history_best"], "-", lw=1.5, label="best")
    ax.semilogy(gens, arrays["history_mean"], ":", lw=1.2, label="mean")
    # The printed 0.5607 is a cost of the thesis's own experiment only; it lies below every
    # cost reachable on the printed equations (report.md, "Why the thesis's 0.5607 is not
    # reached"), so the axis is extended down to it: a reference line must be seen to be listed.
    line = spec["thesis_line"]
    if line is not None:
        ax.axhline(line, color="0.3", ls="--", lw=0.9, label=f"thesis's printed best {line}")
        low, high = ax.get_ylim()
        ax.set_ylim(min(low, 0.97 * line), high)
    ax.set_xlabel("generation")
    ax.set_ylabel(f"cost ({spec['objective'].upper()})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(f"pygad, population {spec['population']}, seed {spec['seed']}", fontsize="small")
    _fixed_layout(fig, left=0.95, right=0.15, bottom=0.55, top=0.3)
    return fig


def response_figure(spec: dict[str, Any], arrays: dict[str, np.ndarray], name: str, fig=None):
    """One of :data:`PANELS`: the tuned and the Table 5.1 runs, a joint per axes.

    ``fig``: a figure this function drew before, to draw into instead of a new one (its
    lines and legend are replaced; axes, ticks and fonts are kept, which saves a third of
    the drawing time).
    """
    plt = _pyplot()
    attr, ylabel, with_ref = PANELS[name]
    t_tuned, t_thesis = arrays["tuned_t"], arrays["thesis_t"]
    t_end = min(float(t_tuned[-1]), spec["step_window"]) if spec["step"] else float(t_tuned[-1])
    # Only the samples shown are drawn (the step window is 2 s of 5): Agg's time grows with the points.
    a = np.searchsorted(t_tuned, t_end, side="right")
    b = np.searchsorted(t_thesis, t_end, side="right")
    tuned, thesis = arrays[f"tuned_{attr}"], arrays[f"thesis_{attr}"]
    limit = spec["torque_limit"]
    if fig is None:
        fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7.0, 6.5))
        fresh = True
    else:
        axes, fresh = fig.axes, False
    for j, ax in enumerate(axes):
        if not fresh:
            for line in list(ax.lines):
                line.remove()
            if ax.get_legend() is not None:
                ax.get_legend().remove()
            ax.set_prop_cycle(None)  # the same colours as on new axes
        ax.plot(t_tuned[:a], tuned[:a, j], "-", lw=1.3, label="tuned (tune-pid)")
        ax.plot(t_thesis[:b], thesis[:b, j], "--", lw=1.1, label="thesis Table 5.1 gains")
        if with_ref:
            ax.plot(t_tuned[:a], arrays["tuned_reference"][:a, j], ":", color="0.4", lw=1.0, label="reference")
        if attr == "tau":
            for s in (-1, 1):
                lab = f"+-{limit:g} N m limit" if s == 1 else None
                ax.axhline(s * limit, color="0.6", lw=0.8, ls="--", label=lab)
        if not fresh:
            ax.relim()
            ax.autoscale(True)
        ax.set_ylabel(f"joint {j + 1}\n{ylabel}")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(0.0, t_end)
    if fresh:
        _fixed_layout(fig, left=1.05, right=0.3, bottom=0.55, top=0.15)
    return fig


def _savefig(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    return buf.getvalue()


def render(spec: dict[str, Any], arrays: dict[str, np.ndarray]) -> dict[str, bytes]:
    """Render the PNG images of :data:`FIGURE_NAMES`, by file name."""
    images = {"fitness.png": png_bytes(fitness_figure(spec, arrays))}
    fig = None
    for name in _DRAWING_ORDER:  # one figure for the three: each panel replaces the lines of the one before
        fig = response_figure(spec, arrays, name, fig)
        images[name] = _savefig(fig)
    _pyplot().close(fig)
    return {name: images[name] for name in FIGURE_NAMES}
