"""Disturbance injection point (torque | chi), the viscous-factor sweep and the printed-value checks."""

import math

import numpy as np
import pytest

from arm3dof import thesis_values as TV
from arm3dof.commands.simulate import main as simulate_main
from arm3dof.control import MPCController
from arm3dof.experiments import run_experiment


def test_chi_injection_reproduces_section_6_1():
    m = run_experiment(MPCController(7.5, 0.74), "step", disturbance="both", seed=100, disturbance_at="chi")
    from arm3dof.metrics import compute_metrics

    j = compute_metrics(m)["joints"]
    for k in range(3):
        assert j[k]["settling_time"] == pytest.approx(TV.DISTURBANCE_CASE["settling_time"][k], rel=5e-3)
        assert j[k]["rise_time"] == pytest.approx(TV.DISTURBANCE_CASE["rise_time"][k], rel=5e-3)
    assert j[0]["overshoot"] == pytest.approx(TV.DISTURBANCE_CASE["overshoot"][0], rel=5e-3)
    assert m.info["disturbance_at"] == "chi" and m.info["chi_fixed_point_change"] < 1e-9


def test_chi_injection_is_an_acceleration_under_exact_linearization():
    # chi = MPC law + d: with the nominal plant the loop is linear, q'' = alpha e - beta qd + d
    r = run_experiment(MPCController(7.5, 0.74), "step", disturbance="payload", disturbance_at="chi")
    t = run_experiment(MPCController(7.5, 0.74), "step", disturbance="payload")
    assert np.allclose(r.q[:5000], t.q[:5000])  # identical before the pulse
    # joint 2 and joint 3 deflect by the same 8 / alpha rad (scaled response), unlike the torque injection
    dev = r.q[r.t >= 5.45][0] - r.reference[0]
    assert dev[1] == pytest.approx(dev[2], rel=1e-3)
    assert dev[1] == pytest.approx(8.0 / 56.25, rel=0.05)


def test_bad_disturbance_at():
    with pytest.raises(ValueError, match="disturbance_at 'joint'"):
        run_experiment(MPCController(7.5, 0.74), "step", disturbance_at="joint")
    from arm3dof.envs.arm import Arm3DOFEnv

    with pytest.raises(ValueError, match="disturbance_at 'x'"):
        Arm3DOFEnv(disturbance_at="x")


def test_simulate_cli_rejects_bad_point(capsys, tmp_path):
    assert simulate_main(["--disturbance-at", "foo", "--out", str(tmp_path / "o")]) == 2
    assert "--disturbance-at" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_env_chi_point_accelerates_by_the_pulse():
    from arm3dof.envs.arm import Arm3DOFEnv

    env = Arm3DOFEnv(
        action="chi", disturbance="payload", disturbance_at="chi", episode_seconds=6.0, control_period=1e-3
    )
    env.reset(seed=0)
    for _ in range(5500):
        obs, *_ = env.step(np.zeros(3))
    # chi = 0 holds the arm; an 8 rad/s^2 pulse for 0.5 s moves each joint by 1 rad (held friction costs ~3 %)
    assert np.allclose(obs[:3], 1.0, atol=0.05)


def test_viscous_sweep_linear_factor():
    from arm3dof.model import ThesisModel
    from arm3dof.model.reference import THESIS_TARGET
    from arm3dof.reports.viscous_sweep import _abscissa, block_gain, linear_runaway_factor

    g = block_gain()
    M = ThesisModel().inertia(np.asarray(THESIS_TARGET))
    assert g["m23"] > g["m33"]
    assert g["block_eig_max"] < 1.0 / M[2, 2]
    c = MPCController(7.5, 0.74, model=ThesisModel())
    f = linear_runaway_factor(c)
    assert _abscissa(c, f - 1e-3) > 0 > _abscissa(c, f + 1e-3)
    # the 2x2 block, not 1/m33, decides: beta = (1 - f) Fv lambda_max within the 9-state loop's accuracy
    assert 1.0 - 11.1 / (2.66 * g["block_eig_max"]) == pytest.approx(f, abs=0.02)


def test_printed_mpc_figures_need_another_configuration():
    from arm3dof.tuning.pid import mpc_printed_check, second_order_step

    c = mpc_printed_check()
    lo, hi = c["above_printed_level"]
    assert second_order_step(0.5 * (lo + hi), 0.74, 7.5) > 1.00275
    xi = c["xi_for_printed_overshoot"]
    peak = second_order_step(math.pi / (7.5 * math.sqrt(1 - xi * xi)), xi, 7.5)
    assert 100 * (peak - 1) == pytest.approx(0.275, rel=1e-6)
    assert c["rise_time_at_that_xi"] > 0.3168 * 1.1


def test_filtered_derivative_reaches_printed_fitness():
    from arm3dof.control import THESIS_PID_GAINS
    from arm3dof.tuning.pid._gap import PRINTED_FITNESS, _filtered_derivative, derivative_lag_peaks

    d = derivative_lag_peaks()
    assert d["iae"] == pytest.approx(PRINTED_FITNESS, abs=1e-4)
    g = [THESIS_PID_GAINS[k] for k in ("kp", "ki", "kd")]
    assert _filtered_derivative(*g, 100.0) > PRINTED_FITNESS + 0.005
