"""Metrics and experiments: stepinfo semantics, the analytic MPC response, integrals, torques."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from arm3dof import simulate_batch
from arm3dof.control import MPCController, OpenLoop, PIDController
from arm3dof.experiments import (
    EXPERIMENTS,
    default_seconds,
    experiment_kwargs,
    make_experiment_reference,
    run_experiment,
)
from arm3dof.metrics import JOINT_KEYS, TORQUE_KEYS, compute_metrics, step_metrics, torque_metrics
from arm3dof.model import THESIS_TARGET

TARGET = np.array(THESIS_TARGET)
OMEGA0, XI = 7.5, 0.74


@pytest.fixture(scope="module")
def mpc_step():
    return run_experiment(MPCController(omega0=OMEGA0, xi=XI), "step")


@pytest.fixture(scope="module")
def pid_step():
    return run_experiment(PIDController(), "step")


# --- the analytic second-order system alpha / (s^2 + beta s + alpha) -----------------------


def second_order_step(t):
    """Unit step response of omega0^2 / (s^2 + 2 xi omega0 s + omega0^2), underdamped."""
    wd = OMEGA0 * math.sqrt(1 - XI**2)
    phi = math.acos(XI)
    return 1 - np.exp(-XI * OMEGA0 * t) / math.sqrt(1 - XI**2) * np.sin(wd * t + phi)


def test_mpc_step_is_the_analytic_second_order_response(mpc_step):
    """Exact feedback linearization (same model in controller and plant): q_i = r_i y(t)."""
    expected = TARGET * second_order_step(mpc_step.t)[:, None]
    np.testing.assert_allclose(mpc_step.q, expected, rtol=0, atol=1e-8)
    # and the same response as python-control's simulation of the transfer function
    _, y = control.step_response(control.tf([OMEGA0**2], [1, 2 * XI * OMEGA0, OMEGA0**2]), mpc_step.t)
    np.testing.assert_allclose(mpc_step.q[:, 0], TARGET[0] * y, atol=1e-6)


def test_mpc_step_metrics_equal_textbook_formulas(mpc_step):
    wd = OMEGA0 * math.sqrt(1 - XI**2)
    overshoot = 100 * math.exp(-math.pi * XI / math.sqrt(1 - XI**2))  # 3.15 %, the thesis prints 0.275 %
    peak_time = math.pi / wd
    y = second_order_step
    rise = brentq(lambda t: y(t) - 0.9, 0.0, peak_time) - brentq(lambda t: y(t) - 0.1, 0.0, peak_time)
    # With ~3.2 % overshoot the response leaves the 2 % band once, above, and re-enters it on the
    # way down to the first undershoot (0.1 %), never to leave again.
    settling = brentq(lambda t: y(t) - 1.02, peak_time, 2 * peak_time)
    dt = mpc_step.dt
    m = compute_metrics(mpc_step)
    for j, jm in enumerate(m["joints"]):
        assert jm["overshoot"] == pytest.approx(overshoot, abs=1e-4)
        assert jm["peak"] == pytest.approx(TARGET[j] * (1 + overshoot / 100), rel=1e-6)
        assert abs(jm["peak_time"] - peak_time) <= dt
        # sampled levels: the first sample at or past a level is at most one dt late
        assert abs(jm["rise_time"] - rise) <= dt + 1e-12
        assert 0 <= jm["settling_time"] - settling <= dt + 1e-12
        assert abs(jm["steady_state_error"]) < 1e-9
    assert m["chi_start"] == pytest.approx(list(OMEGA0**2 * TARGET), rel=1e-14)


# --- cross-check with python-control's step_info on the same arrays ------------------------


@pytest.mark.parametrize("which", ["mpc", "pid"])
def test_step_metrics_agree_with_control_step_info(which, mpc_step, pid_step):
    res = mpc_step if which == "mpc" else pid_step
    m = compute_metrics(res)
    for j in range(3):
        ref = control.step_info(res.q[:, j], res.t, yfinal=TARGET[j])
        jm = m["joints"][j]
        assert jm["rise_time"] == ref["RiseTime"]
        assert jm["settling_time"] == ref["SettlingTime"]
        assert jm["overshoot"] == pytest.approx(ref["Overshoot"], rel=1e-12)
        assert jm["undershoot"] == pytest.approx(ref["Undershoot"], abs=1e-12)
        assert abs(jm["peak"]) == pytest.approx(ref["Peak"], rel=1e-15)
        assert jm["peak_time"] == ref["PeakTime"]
        assert jm["steady_state_error"] == pytest.approx(TARGET[j] - res.q[-1, j], abs=1e-15)


def test_step_metrics_shift_by_initial_value():
    """A step from y0 != 0 is measured relative to y0 (MATLAB's yinit)."""
    t = np.linspace(0, 10, 10001)
    y = 1 - np.exp(-t)
    base = step_metrics(t, y, 1.0)
    shifted = step_metrics(t, 3.0 - 2.0 * y, 1.0)  # from 3 down to 1: the same shape, scaled
    for key in ("rise_time", "settling_time", "overshoot"):
        assert shifted[key] == pytest.approx(base[key], rel=1e-9)
    ref = control.step_info(y, t, yfinal=1.0)
    assert base["rise_time"] == pytest.approx(ref["RiseTime"])
    assert base["rise_time"] == pytest.approx(math.log(9), abs=2e-3)  # ln 0.9 - ln 0.1
    assert base["settling_time"] == pytest.approx(-math.log(0.02), abs=2e-3)


def test_step_metrics_nan_when_never_settled():
    t = np.linspace(0, 5, 5001)
    slow = 0.5 * (1 - np.exp(-t))  # never reaches 90 % of the step to 1
    m = step_metrics(t, slow, 1.0)
    assert math.isnan(m["rise_time"]) and math.isnan(m["settling_time"])
    assert m["overshoot"] == 0.0 and m["undershoot"] == 0.0
    assert m["peak"] == pytest.approx(slow[-1])
    assert m["steady_state_error"] == pytest.approx(1 - slow[-1])

    ringing = 1 - np.cos(2 * np.pi * t)  # reaches the target, never stays within 2 %
    m = step_metrics(t, ringing, 1.0)
    assert m["rise_time"] > 0 and math.isnan(m["settling_time"])
    assert m["overshoot"] == pytest.approx(100.0, rel=1e-6)

    offset = 0.95 * (1 - np.exp(-5 * t))  # settles, but 5 % away from the commanded value
    assert math.isnan(step_metrics(t, offset, 1.0)["settling_time"])

    zero = step_metrics(t, np.zeros_like(t), 0.0)
    assert all(math.isnan(zero[k]) for k in ("rise_time", "settling_time", "overshoot"))
    bad = step_metrics(t, np.full_like(t, np.nan), 1.0)
    assert math.isnan(bad["peak"]) and math.isnan(bad["rise_time"])
    with pytest.raises(ValueError, match="same length"):
        step_metrics(t, slow[:-1], 1.0)


def test_negative_step_undershoot():
    t = np.linspace(0, 5, 5001)
    y = -(1 - np.exp(-3 * t)) + 0.2 * np.exp(-30 * t) * np.sin(30 * t)  # starts the wrong way
    m = step_metrics(t, y, -1.0)
    ref = control.step_info(y, t, yfinal=-1.0)
    assert m["undershoot"] == pytest.approx(ref["Undershoot"]) and m["undershoot"] > 0
    assert m["rise_time"] == pytest.approx(ref["RiseTime"])
    assert m["peak"] < 0


# --- integrals, torques, saturation: the same numbers as the batch kernel ---------------------


@pytest.mark.parametrize(
    ("controller", "disturbance"),
    [(MPCController(), "none"), (PIDController(), "both"), (MPCController(omega0=15.0), "payload")],
)
def test_metrics_equal_batch_kernel(controller, disturbance):
    kw = experiment_kwargs("step", disturbance=disturbance)
    res = run_experiment(controller, "step", disturbance=disturbance, seed=3)
    batch = simulate_batch([controller], **kw, seeds=3)
    m = compute_metrics(res)
    for key in ("iae", "ise", "itae", "saturated_fraction"):
        assert m[key] == pytest.approx(getattr(batch, key)[0], rel=1e-10), key
    np.testing.assert_allclose(m["torque"]["min"], batch.tau_min[0], rtol=1e-15)
    np.testing.assert_allclose(m["torque"]["max"], batch.tau_max[0], rtol=1e-15)
    np.testing.assert_allclose(m["final_error"], batch.final_error[0], rtol=1e-12, atol=1e-15)


def test_commanded_excess_and_time_at_the_limit_are_both_reported():
    # A bang-bang law at exactly +-40 N m commands no excess but sits at the limit all the time.
    from arm3dof import simulate

    bang = compute_metrics(simulate(OpenLoop(torque=(40.0, -40.0, 0.0)), seconds=0.2))
    assert bang["saturated_fraction"] == 0.0 and bang["time_at_limit_fraction"] == 1.0
    inside = compute_metrics(simulate(OpenLoop(torque=(39.9, -39.9, 0.0)), seconds=0.2))
    assert inside["saturated_fraction"] == 0.0 and inside["time_at_limit_fraction"] == 0.0
    # Saturating: the plant clips every excess command to the limit, so it is at the limit at least as often.
    sat = compute_metrics(run_experiment(MPCController(omega0=15.0), "step", seconds=1.0))
    assert 0.0 < sat["saturated_fraction"] <= sat["time_at_limit_fraction"] < 1.0


def test_torque_metrics_definitions():
    tau = np.array([[1.0, -2.0, 0.0], [3.0, 1.0, -5.0], [-4.0, 0.5, 2.0]])
    tm = torque_metrics(tau)
    assert tm["start"] == [1.0, -2.0, 0.0]
    assert tm["min"] == [-4.0, -2.0, -5.0]
    assert tm["max"] == [3.0, 1.0, 2.0]
    assert tm["peak"] == [-4.0, -2.0, -5.0]  # signed value of the largest magnitude
    assert tm["amplitude"] == [7.0, 3.0, 7.0]
    np.testing.assert_allclose(tm["rms"], np.sqrt(np.mean(tau**2, axis=0)))


def test_schema(mpc_step):
    m = compute_metrics(mpc_step)
    assert {"joints", "iae", "torque", "chi_start", "saturated_fraction"} <= set(m)
    assert len(m["joints"]) == 3
    for jm in m["joints"]:
        assert set(JOINT_KEYS) <= set(jm)
    assert set(m["torque"]) == set(TORQUE_KEYS)
    for key in TORQUE_KEYS:
        assert len(m["torque"][key]) == 3 and all(isinstance(v, float) for v in m["torque"][key])
    assert len(m["chi_start"]) == 3
    assert m["diverged"] is False


def test_tracking_experiments_have_no_step_metrics():
    res = run_experiment(MPCController(), "sine", seconds=2.0)
    m = compute_metrics(res)
    for jm in m["joints"]:
        assert math.isnan(jm["rise_time"]) and math.isnan(jm["settling_time"]) and math.isnan(jm["overshoot"])
        assert math.isfinite(jm["peak"]) and math.isfinite(jm["steady_state_error"])
    assert m["iae"] > 0


def test_diverged_run():
    """A constant 40 N m on every joint, no feedback: the arm spins up until it runs away."""
    res = run_experiment(OpenLoop(torque=(40.0, 40.0, 40.0)), "step", seconds=60.0, dt=1e-2)
    assert res.diverged
    m = compute_metrics(res)
    assert m["diverged"] is True
    assert math.isinf(m["iae"]) and math.isinf(m["ise"]) and math.isinf(m["itae"])
    for jm in m["joints"]:
        assert math.isnan(jm["rise_time"]) and math.isnan(jm["settling_time"])
    assert all(math.isfinite(v) for v in m["torque"]["max"])  # statistics of the samples before


# --- experiments ----------------------------------------------------------------------------


def test_default_horizons():
    assert default_seconds("step") == 5.0
    assert default_seconds("custom") == 5.0
    assert default_seconds("ramp") == 10.0 and default_seconds("sine") == 10.0
    for dist in ("payload", "noise", "both"):
        assert default_seconds("step", dist) == 10.0
    res = run_experiment(MPCController(), "step", disturbance="payload")
    assert res.t[-1] == pytest.approx(10.0)
    assert set(EXPERIMENTS) == {"step", "ramp", "sine", "custom"}


def test_experiment_references():
    assert make_experiment_reference("step").target == THESIS_TARGET
    assert make_experiment_reference("custom", target=(0.1, 0.2, 0.3)).target == (0.1, 0.2, 0.3)
    assert make_experiment_reference("step", target=(0.1, 0.2, 0.3)).target == (0.1, 0.2, 0.3)
    with pytest.raises(ValueError, match="custom experiment needs a target"):
        make_experiment_reference("custom")
    with pytest.raises(ValueError, match="ramp experiment takes no target"):
        make_experiment_reference("ramp", target=(0.1, 0.2, 0.3))
    with pytest.raises(ValueError, match="target must be three joint angles"):
        make_experiment_reference("custom", target=(0.1, 0.2))
    with pytest.raises(ValueError, match="unknown experiment 'square'"):
        run_experiment(MPCController(), "square")
    with pytest.raises(ValueError, match="unknown disturbance 'wind'"):
        run_experiment(MPCController(), "step", disturbance="wind")
    with pytest.raises(ValueError, match="seconds must be"):
        run_experiment(MPCController(), "step", seconds=-1.0)


def test_custom_target_run():
    target = (0.3, 0.2, -0.4)
    res = run_experiment(MPCController(), "custom", target=target, seconds=3.0)
    np.testing.assert_allclose(res.q[-1], target, atol=1e-6)
    assert res.info["experiment"] == "custom" and res.info["target"] == list(target)


def test_seeded_noise_is_reproducible():
    a = run_experiment(MPCController(), "step", disturbance="noise", seed=7, seconds=1.0)
    b = run_experiment(MPCController(), "step", disturbance="noise", seed=7, seconds=1.0)
    c = run_experiment(MPCController(), "step", disturbance="noise", seed=8, seconds=1.0)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.disturbance, b.disturbance)
    assert not np.array_equal(a.disturbance, c.disturbance)
    assert np.std(a.disturbance) == pytest.approx(math.sqrt(2e-6 / 1e-3), rel=0.1)


def test_payload_disturbance_unsettles_and_recovers():
    """Section 5.3: the 5-5.5 s pulse pushes the response out of the band; it settles again."""
    m = compute_metrics(run_experiment(MPCController(), "step", disturbance="payload"))
    for jm in m["joints"]:
        assert 5.0 < jm["settling_time"] < 10.0
        assert abs(jm["steady_state_error"]) < 1e-3


def test_result_exports(tmp_path):
    res = run_experiment(MPCController(), "step", seconds=0.1)
    df = res.to_pandas()
    assert df.shape == (101, 21) and df.index.name == "t"
    res.to_npz(tmp_path / "run.npz")
    with np.load(tmp_path / "run.npz") as data:
        np.testing.assert_array_equal(data["tau_1"], res.tau[:, 0])
