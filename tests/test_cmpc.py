"""ConstrainedMPC: the issue-14 acceptance on the thesis step, the fallback, arguments, determinism."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import arm3dof
from arm3dof.commands import simulate as simulate_cmd
from arm3dof.control import ConstrainedMPC, MPCController, describe_controller
from arm3dof.envs import SampledPolicy
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.model.dynamics import make_model

LIMIT = 40.0
#: [rad/s] the analytic law's edge at 40 N m (``tune-mpc``)
EDGE_OMEGA0 = 10.036


def _masses_scaled(factor: float):
    p = make_model("thesis").params
    return make_model("thesis", p.replace(m1=p.m1 * factor, m2=p.m2 * factor, m3=p.m3 * factor))


@pytest.fixture(scope="module")
def step_runs():
    ctrl = ConstrainedMPC()
    res = run_experiment(ctrl, "step", plant="thesis")
    edge = run_experiment(MPCController(omega0=EDGE_OMEGA0, xi=0.74), "step", plant="thesis")
    return ctrl, res, compute_metrics(res), compute_metrics(edge)


def test_acceptance_torque_limit_held(step_runs):
    ctrl, res, m, _ = step_runs
    assert res.torque_limit == LIMIT
    assert np.max(np.abs(res.tau)) <= LIMIT
    assert np.max(np.abs(res.tau_command)) <= LIMIT
    assert m["saturated_fraction"] == 0.0
    # The budget is used: the limit is reached (by the first moves), not merely respected.
    assert np.max(np.abs(res.tau_command)) > 0.99 * LIMIT
    assert ctrl.qp_failures == 0 and m["qp_failures"] == 0


def test_acceptance_faster_than_the_analytic_edge_without_overshoot(step_runs):
    _, _, m, edge = step_runs
    rise = max(j["rise_time"] for j in m["joints"])
    rise_edge = max(j["rise_time"] for j in edge["joints"])
    assert rise <= 0.8 * rise_edge, (rise, rise_edge)
    for j in m["joints"]:
        assert j["overshoot"] <= 5.0
    np.testing.assert_array_less(np.abs(m["final_error"]), 1e-3)


@pytest.mark.parametrize("factor", [0.8, 1.2])
def test_acceptance_offset_free_with_masses_20_percent_off(factor):
    nominal = _masses_scaled(factor)
    ctrl = ConstrainedMPC(model=nominal)
    m = compute_metrics(run_experiment(ctrl, "step", plant="thesis"))
    np.testing.assert_array_less(np.abs(m["final_error"]), 1e-3)
    assert m["qp_failures"] == 0
    assert m["saturated_fraction"] == 0.0
    # Without the disturbance estimate the same mismatch leaves a gravity offset (the check can fail).
    blind = compute_metrics(run_experiment(ConstrainedMPC(model=nominal, observer_gain=0.0), "step"))
    assert np.max(np.abs(blind["final_error"])) > 1e-3


def test_infeasible_qp_falls_back_to_the_shifted_plan_and_is_counted():
    ctrl = ConstrainedMPC(q_max=(1.0, 1.0, 1.0), qp_solver="osqp")  # the compiled solver refuses q_max
    q, qd, r, rd = np.zeros(3), np.zeros(3), np.array([0.5, -0.2, 0.3]), np.zeros(3)
    ctrl(0.0, q, qd, r, rd)
    assert ctrl.qp_failures == 0
    plan = ctrl.plan
    # Started beyond q_max on joint 1 (and unable to return in one period): no feasible plan.
    q2, qd2 = np.array([1.2, 0.0, 0.0]), np.array([2.0, 0.0, 0.0])
    tau = ctrl(0.01, q2, qd2, r, rd)
    assert ctrl.qp_failures == 1
    model = make_model("thesis")
    expected = np.clip(model.inertia(q2) @ plan[1] + model.bias(q2, qd2), -LIMIT, LIMIT)
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ctrl.plan[:-1], plan[1:])
    assert describe_controller(ctrl)["qp_failures"] == 1
    ctrl.reset()
    assert ctrl.qp_failures == 0 and ctrl.solve_times == []


def test_unconverged_qp_is_counted_and_the_torque_stays_within_the_limit():
    # in the compiled closed loop (the driver) and through the controller's Python call, which keeps its count
    ctrl = ConstrainedMPC(max_iter=1)
    res = arm3dof.simulate(ctrl, seconds=0.1)
    assert res.info["qp_failures"] > 0
    assert compute_metrics(res)["qp_failures"] == res.info["qp_failures"]
    assert np.max(np.abs(res.tau_command)) <= LIMIT
    again = arm3dof.simulate(ctrl, seconds=0.1, compiled=False)
    assert ctrl.qp_failures == again.info["qp_failures"] == res.info["qp_failures"]
    assert np.array_equal(again.tau_command, res.tau_command)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"horizon": 0}, "horizon.*0"),
        ({"horizon": 2.5}, "horizon.*2.5"),
        ({"control_period": -0.01}, "control_period.*-0.01"),
        ({"control_period": float("nan")}, "control_period.*nan"),
        ({"torque_limit": 0.0}, "torque_limit.*0.0"),
        ({"position_weight": 0.0}, "position_weight.*0.0"),
        ({"velocity_weight": -1.0}, "velocity_weight.*-1.0"),
        ({"move_weight": (1.0, 2.0)}, r"move_weight.*\(1.0, 2.0\)"),
        ({"observer_gain": 1.5}, "observer_gain.*1.5"),
        ({"q_min": 1.0, "q_max": 0.5}, "q_min.*1.0"),
        ({"max_iter": 0}, "max_iter.*0"),
        ({"model": "nope"}, "nope"),
        ({"qp_solver": "cvxopt"}, "qp_solver.*cvxopt"),
        ({"q_max": 1.0}, r"q_max=1.0.*qp_solver='osqp'"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_value(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ConstrainedMPC(**kwargs)


def test_same_inputs_same_result():
    ctrl = ConstrainedMPC()
    a = arm3dof.simulate(ctrl, seconds=1.0, disturbance="noise", seed=3)
    b = arm3dof.simulate(ctrl, seconds=1.0, disturbance="noise", seed=3)  # reset() between runs
    c = arm3dof.simulate(ConstrainedMPC(), seconds=1.0, disturbance="noise", seed=3)
    for other in (b, c):
        np.testing.assert_array_equal(a.q, other.q)
        np.testing.assert_array_equal(a.tau_command, other.tau_command)


def test_runs_in_the_environment_through_the_policy_adapter():
    env = gym.make("Arm3DOF-v0")
    ctrl = ConstrainedMPC(control_period=env.unwrapped.control_period)

    def policy(obs):
        o = np.asarray(obs, dtype=np.float64)
        return ctrl(0.0, o[0:3], o[3:6], o[6:9], o[9:12]) / env.unwrapped.torque_limit

    ctrl.reset()
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        assert not (terminated or truncated)
    q_env = env.unwrapped.q.copy()
    ctrl.reset()
    res = arm3dof.simulate(SampledPolicy(policy, env), seconds=2.0)
    np.testing.assert_array_equal(res.q[-1], q_env)
    np.testing.assert_array_less(np.abs(res.error[-1]), 1e-3)
    assert ctrl.qp_failures == 0


def test_simulate_command(capsys, tmp_path):
    rc = simulate_cmd.main(["--controller", "cmpc", "--mpc-horizon", "20", "--seconds", "1", "--json"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    doc = json.loads(out.out)
    assert doc["qp_failures"] == 0
    assert doc["run"]["controller"]["kind"] == "cmpc" and doc["run"]["controller"]["horizon"] == 20
    assert max(abs(v) for v in doc["torque"]["peak"]) <= LIMIT


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--controller", "cmpc", "--mpc-horizon", "0"], "--mpc-horizon.*'0'"),
        (["--controller", "cmpc", "--control-period", "0.0105"], "--control-period 0.0105"),
        (["--controller", "cmpc", "--omega0", "9"], "--omega0 applies"),
        (["--controller", "mpc", "--mpc-horizon", "10"], "--mpc-horizon applies"),
    ],
)
def test_simulate_command_bad_values_exit_2_before_work(capsys, tmp_path, argv, match):
    out_dir = tmp_path / "out"
    rc = simulate_cmd.main([*argv, "--out", str(out_dir)])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and __import__("re").search(match, err), err
    assert not out_dir.exists()
