"""The compiled QP solver of ConstrainedMPC against OSQP: the same QPs, the closed loop, the thesis step."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numba import njit

from arm3dof.commands import simulate as simulate_cmd
from arm3dof.control import ConstrainedMPC
from arm3dof.control import _cmpc_qp as qp
from arm3dof.control._boxqp import ACTIVE_SET_ITERS
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.model.dynamics import make_model
from arm3dof.simulation import simulate

LIMIT = 40.0


def _mismatched_plant():
    """Masses 20 % heavy and viscous friction doubled: the nominal model under-estimates both."""
    p = make_model("thesis").params
    return make_model("thesis", p.replace(m1=p.m1 * 1.2, m2=p.m2 * 1.2, m3=p.m3 * 1.2, viscous=p.viscous * 2.0))


SCENARIOS = {
    "disturbed": {"disturbance": "both", "seed": 1},
    "mismatched": {"plant": _mismatched_plant(), "disturbance": "both", "seed": 2},
}


class _Recorder:
    """A compiled-solver ConstrainedMPC that keeps each period's inputs and its state before the call."""

    def __init__(self) -> None:
        self.inner = ConstrainedMPC()
        self.control_period = self.inner.control_period
        self.rows: list[tuple[np.ndarray, ...]] = []

    def reset(self) -> None:
        self.inner.reset()
        self.rows = []

    def __call__(self, t, q, qd, r, rd):
        args = [np.array(v, dtype=np.float64) for v in (q, qd, r, rd)]
        self.rows.append((*args, self.inner._state.copy()))
        return self.inner(t, q, qd, r, rd)


def _law_args(model, q, qd, r, rd):
    M, h = model.inertia(q), model.bias(q, qd)
    return (*q, *qd, *r, *rd, M[0, 0], M[1, 1], M[1, 2], M[2, 1], M[2, 2], *h)


@pytest.fixture(scope="module")
def recorded():
    out = {}
    for name, kw in SCENARIOS.items():
        rec = _Recorder()
        run_experiment(rec, "step", **kw)
        assert rec.inner.qp_failures == 0
        out[name] = rec
    return out


def _osqp_at(ref: ConstrainedMPC, s0: np.ndarray, q, qd, r, rd) -> np.ndarray:
    """OSQP's answer to the period the compiled solver saw: its observer and plan set from ``s0``."""
    N = ref.horizon
    ref._prev_qd = s0[qp.S_PREV_QD : qp.S_PREV_QD + 3].copy() if s0[qp.S_HAS_PREV] else None
    ref.chi = s0[qp.S_CHI : qp.S_CHI + 3].copy()
    ref.disturbance = s0[qp.S_D : qp.S_D + 3].copy()
    ref._plan = s0[qp.S_PLAN : qp.S_PLAN + 3 * N].reshape(N, 3).copy()
    return ref(0.0, q, qd, r, rd)


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_same_qps_as_osqp(recorded, scenario):
    """Each recorded period's QP, solved by both: the applied chi and torque agree to 1e-6.

    The compiled solution satisfies the KKT conditions to rounding (exact stopping rule);
    OSQP is run at eps 1e-10 (the cost scaled to a unit Hessian), so the difference is
    OSQP's residual, far below 1e-6 of the move. Periods with torque bounds active in the
    plan must be among them, or the test would not exercise the constraint.
    """
    rec = recorded[scenario]
    ctrl, N = rec.inner, rec.inner.horizon
    ref = ConstrainedMPC(qp_solver="osqp", eps=1e-10, max_iter=200_000)
    held_periods = 0
    for q, qd, r, rd, s0 in rec.rows:
        s = s0.copy()
        tau = np.array(qp.cmpc_sample(ctrl._params, s, *_law_args(ctrl.model, q, qd, r, rd)))
        assert s[qp.S_FAILURES] == s0[qp.S_FAILURES]
        tau_ref = _osqp_at(ref, s0, q, qd, r, rd)
        chi, chi_ref = s[qp.S_PLAN : qp.S_PLAN + 3], ref.plan[0]
        scale = np.max(np.abs(chi_ref))
        np.testing.assert_array_less(np.abs(chi - chi_ref), 1e-6 * scale + 1e-300)
        np.testing.assert_array_less(np.abs(tau - tau_ref), 1e-6 * LIMIT)
        held_periods += bool(np.any(s[qp.S_PLAN + 3 * N : qp.S_PLAN + 6 * N] != 0.0))
    assert ref.qp_failures == 0
    assert held_periods >= 10, held_periods


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_closed_loop_metrics_match_osqp(scenario):
    """Whole runs, each solver in its own loop: OSQP at eps 1e-9 gives the same metrics to 1e-6."""
    runs = {
        solver: compute_metrics(run_experiment(ConstrainedMPC(qp_solver=solver, **kw), "step", **SCENARIOS[scenario]))
        for solver, kw in (("compiled", {}), ("osqp", {"eps": 1e-9, "max_iter": 100_000}))
    }
    a, b = runs["compiled"], runs["osqp"]
    assert a["qp_failures"] == b["qp_failures"] == 0
    np.testing.assert_allclose(a["iae"], b["iae"], rtol=1e-6)
    for ja, jb in zip(a["joints"], b["joints"], strict=True):
        assert ja["rise_time"] == jb["rise_time"]
        assert abs(ja["overshoot"] - jb["overshoot"]) <= 1e-6
    np.testing.assert_allclose(a["torque"]["peak"], b["torque"]["peak"], rtol=0, atol=1e-6 * LIMIT)


def test_thesis_step_figures_with_the_compiled_solver():
    """Rise and IAE within 1 % of OSQP's (0.112/0.079/0.085 s), overshoot <= 0.014 %, |tau| <= 40."""
    compiled = ConstrainedMPC()
    res = run_experiment(compiled, "step", plant="thesis")
    m = compute_metrics(res)
    ref = compute_metrics(run_experiment(ConstrainedMPC(qp_solver="osqp"), "step", plant="thesis"))
    assert compiled.qp_solver == "compiled" and m["qp_failures"] == 0
    for j, jr in zip(m["joints"], ref["joints"], strict=True):
        assert abs(j["rise_time"] - jr["rise_time"]) <= 0.01 * jr["rise_time"]
        assert j["overshoot"] <= 0.014
    assert abs(m["iae"] - ref["iae"]) <= 0.01 * ref["iae"]
    assert np.max(np.abs(res.tau_command)) <= LIMIT
    assert np.max(np.abs(res.tau_command)) > 0.99 * LIMIT  # the budget is used, not merely respected


@njit(cache=True)
def _replay(p, s, rows):
    """cmpc_sample over recorded inputs, from compiled code (as the closed-loop driver calls it)."""
    out = np.empty((rows.shape[0], 3))
    for i in range(rows.shape[0]):
        x = rows[i]
        t1, t2, t3 = qp.cmpc_sample(
            p, s, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11],
            x[12], x[13], x[14], x[15], x[16], x[17], x[18], x[19],
        )  # fmt: skip
        out[i, 0], out[i, 1], out[i, 2] = t1, t2, t3
    return out


def test_callable_from_compiled_code_with_the_same_bits(recorded):
    rec = recorded["mismatched"]
    ctrl = rec.inner
    rows = np.array([_law_args(ctrl.model, q, qd, r, rd) for q, qd, r, rd, _ in rec.rows])
    taus = []
    s = np.zeros(qp.cmpc_state_size(ctrl._params))
    qp.cmpc_init(ctrl._params, s)
    for x in rows:
        taus.append(qp.cmpc_sample(ctrl._params, s, *x))
    s2 = np.full_like(s, np.nan)  # cmpc_init must reset every entry that matters
    qp.cmpc_init(ctrl._params, s2)
    replayed = _replay(ctrl._params, s2, rows)
    np.testing.assert_array_equal(replayed, np.array(taus))
    np.testing.assert_array_equal(s2, s)
    # The Python loop of the recorded run saw the same states: its last state equals the replay's
    # state before the last period.
    np.testing.assert_array_equal(rec.rows[-1][4][: qp.S_PLAN + 6 * ctrl.horizon], _state_before_last(ctrl, rows))


def _state_before_last(ctrl, rows):
    s = np.zeros(qp.cmpc_state_size(ctrl._params))
    qp.cmpc_init(ctrl._params, s)
    for x in rows[:-1]:
        qp.cmpc_sample(ctrl._params, s, *x)
    return s[: qp.S_PLAN + 6 * ctrl.horizon]


def test_unsolved_compiled_qp_falls_back_to_the_shifted_plan_and_is_counted():
    ctrl = ConstrainedMPC()
    model = ctrl.model
    q, qd, r, rd = np.zeros(3), np.zeros(3), np.array([np.pi / 2, -np.pi / 6, -np.pi / 4]), np.zeros(3)
    ctrl(0.0, q, qd, r, rd)
    plan, s = ctrl.plan, ctrl._state
    assert ctrl.qp_failures == 0 and np.any(s[qp.S_PLAN + 75 : qp.S_PLAN + 150] != 0.0)
    # One iteration allowed and the target reversed: the active set must change, so it fails.
    p1 = ctrl._params.copy()
    p1[13] = 1
    q2, qd2 = np.array([0.01, -0.005, -0.008]), np.array([1.5, -0.5, -0.8])
    tau = np.array(qp.cmpc_sample(p1, s, *_law_args(model, q2, qd2, -r, rd)))
    assert s[qp.S_FAILURES] == 1 and s[qp.S_SOLVES] == 2
    got = s[qp.S_PLAN : qp.S_PLAN + 75].reshape(25, 3)
    np.testing.assert_array_equal(got[:-1], plan[1:])
    np.testing.assert_array_equal(got[-1], plan[-1])
    expected = np.clip(model.inertia(q2) @ plan[1] + model.bias(q2, qd2), -LIMIT, LIMIT)
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-12)


def test_params_layout_names_the_horizon_and_the_limits():
    ctrl = ConstrainedMPC(horizon=12, control_period=0.02, torque_limit=30.0, observer_gain=0.25, max_iter=50)
    p = qp.cmpc_params(ctrl)
    assert (p[0], p[1], p[2], p[12], p[13]) == (12, 0.02, 30.0, 0.25, 50)
    assert p.dtype == np.float64 and p.flags.c_contiguous
    assert p.size == qp.P_HEADER + 3 * 12 + 8 * 12 * 12
    s = np.zeros(qp.cmpc_state_size(p))
    tau = qp.cmpc_sample(
        p, s, *_law_args(ctrl.model, np.zeros(3), np.zeros(3), np.array([2.0, -1.0, 1.0]), np.zeros(3))
    )
    assert max(abs(v) for v in tau) == pytest.approx(30.0)


def test_simulate_command_takes_the_qp_solver(capsys):
    rc = simulate_cmd.main(["--controller", "cmpc", "--qp-solver", "osqp", "--seconds", "0.5", "--json"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    doc = json.loads(out.out)
    assert doc["run"]["controller"]["qp_solver"] == "osqp" and doc["qp_failures"] == 0
    rc = simulate_cmd.main(["--controller", "mpc", "--qp-solver", "osqp"])
    err = capsys.readouterr().err
    assert rc == 2 and "--qp-solver applies to --controller cmpc only" in err


def _solve_both_ways(ctrl, row, s0):
    """The recorded period's QP by the fast path and by the torque-space fallback, from one state."""
    q, qd, r, rd = row
    args = _law_args(ctrl.model, q, qd, r, rd)
    plans, helds = [], []
    for path in ("range_space", "split"):
        s = s0.copy()
        qp.cmpc_sample(ctrl._params, s, *args)  # the observer and the linear cost of this period
        s[qp.S_PLAN : qp.S_PLAN + 6 * ctrl.horizon] = s0[qp.S_PLAN : qp.S_PLAN + 6 * ctrl.horizon]
        m = args[12:17]
        h = args[17:20]
        if path == "range_space":
            it = qp._range_space(ctrl._params, s, ctrl.horizon, *m, *h, 4000)
        else:
            it = 1 if qp._solve(ctrl._params, s, ctrl.horizon, *m, *h, 4000) else -1
        assert it > 0, path
        plans.append(s[qp.S_PLAN : qp.S_PLAN + 3 * ctrl.horizon].copy())
        helds.append(s[qp.S_PLAN + 3 * ctrl.horizon : qp.S_PLAN + 6 * ctrl.horizon].copy())
    return plans, helds


def test_fallback_solver_gives_the_fast_paths_plan(recorded):
    """The torque-space solver (used when the active-set method of the fast path does not settle)
    finds the same exact solution: the same active set, the plan to 1e-9 of its size."""
    rec = recorded["disturbed"]
    ctrl = rec.inner
    checked = 0
    for q, qd, r, rd, s0 in rec.rows[:40]:
        (fast, split), (held_fast, held_split) = _solve_both_ways(ctrl, (q, qd, r, rd), s0)
        np.testing.assert_array_equal(held_fast, held_split)
        np.testing.assert_array_less(np.abs(fast - split), 1e-9 * np.max(np.abs(fast)))
        checked += bool(np.any(held_fast != 0.0))
    assert checked >= 5, checked


def test_fallback_in_a_closed_loop_where_the_active_set_method_cycles():
    """At 15 N m the active-set rule cycles at t = 0 (a cold start): the torque-space solver
    takes over, nothing fails, and the run matches OSQP's to 1e-6."""
    runs = {}
    for solver, kw in (("compiled", {}), ("osqp", {"eps": 1e-9, "max_iter": 100_000})):
        ctrl = ConstrainedMPC(torque_limit=15.0, qp_solver=solver, **kw)
        # the controller's own Python call (compiled=False), so that its state can be read afterwards
        res = simulate(ctrl, plant="thesis", disturbance="both", seed=4, seconds=3.0, compiled=False)
        runs[solver] = (ctrl, compute_metrics(res), res)
    ctrl, m, res = runs["compiled"]
    assert ctrl._state[qp.S_MAX_ITERS] > ACTIVE_SET_ITERS  # the fallback ran
    assert ctrl.qp_failures == 0 and runs["osqp"][0].qp_failures == 0
    assert np.max(np.abs(res.tau_command)) <= 15.0
    np.testing.assert_allclose(m["iae"], runs["osqp"][1]["iae"], rtol=1e-6)


def test_in_the_compiled_driver_it_is_its_python_call_bit_for_bit():
    # ConstrainedMPC's compiled law (a sampled CompiledLaw) in the closed-loop driver against the same solver
    # called from Python once per period (simulate(compiled=False)): the same float64 operations
    from arm3dof import RigidBodyModel, simulate_batch
    from arm3dof.robust import draw_plants, evaluate_over_plants
    from arm3dof.robust.evaluate import _tabulated

    for kw in ({"disturbance": "both", "seed": 3, "seconds": 4.0}, {"plant": RigidBodyModel(), "seconds": 2.0}):
        a = simulate(ConstrainedMPC(), **kw)
        b = simulate(ConstrainedMPC(), compiled=False, **kw)
        for g in ("q", "qd", "chi", "tau_command", "tau"):
            assert np.array_equal(getattr(a, g), getattr(b, g)), g
        assert a.info == b.info == {"qp_failures": 0}
    # over drawn plants (the Monte Carlo's batch): each plant as simulated alone
    sample = draw_plants(5, 9)
    ev = evaluate_over_plants(ConstrainedMPC(), 5, 9, sample=sample)
    for i in (0, 3):
        r = simulate(ConstrainedMPC(), plant=sample.plants[i], disturbance=_tabulated(sample.tables[i]), seconds=10.0)
        one = simulate_batch([ConstrainedMPC()], plant=[sample.plants[i]], seconds=10.0,
                             disturbance_tables=sample.tables[i])  # fmt: skip
        assert np.array_equal(one.iae[0], ev.iae[i]) and np.max(np.abs(r.tau)) <= 40.0
