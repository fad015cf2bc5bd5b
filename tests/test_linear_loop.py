"""arm3dof.control.linear_loop: python-control's responses equal arm3dof.simulate on the exact loop."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from arm3dof import MPCController, OpenLoop, PIDController, simulate
from arm3dof.control import linear_loop
from arm3dof.model import SineReference, StepReference

TARGET = (0.2, -0.15, 0.1)  # [rad] small enough that no joint saturates (checked below)


def _fastest_pole(sys) -> float:
    return float(np.max(np.abs(control.poles(sys))))


@pytest.mark.parametrize("plant", ["thesis", "rigid_body"])
@pytest.mark.parametrize("controller", [MPCController(omega0=7.5, xi=0.74), PIDController()], ids=["mpc", "pid"])
def test_step_response_equals_simulation(plant, controller):
    """The same model in plant and controller makes the loop exactly linear (eq. 4.5).

    python-control's step response of a continuous system is exact (matrix exponential),
    so what remains is our RK4's global error, bounded by the sum of its local errors:
    |x| T (w dt)^5 / (120 dt) = |x| T w^5 dt^4 / 120, with w the loop's fastest pole.
    """
    dt, seconds = 1e-3, 3.0
    res = simulate(controller, plant=plant, reference=StepReference(TARGET), seconds=seconds, dt=dt)
    assert np.abs(res.tau).max() < res.torque_limit  # no saturation: the loop is linear
    for j in (1, 2, 3):
        sys = linear_loop(controller, j)
        step = control.step_response(sys, T=res.t)
        y = TARGET[j - 1] * np.asarray(step.outputs)
        w = _fastest_pole(sys)
        tol = abs(TARGET[j - 1]) * seconds * w**5 * dt**4 / 120
        err = np.abs(y - res.q[:, j - 1]).max()
        assert err <= tol, (j, err, tol)
        assert np.ptp(res.q[:, j - 1]) > 0.5 * abs(TARGET[j - 1])  # the joint really moved


def test_step_error_is_fourth_order_in_dt():
    # The difference is RK4's truncation error, not a modelling error: halving dt divides it by ~16.
    controller = MPCController(omega0=7.5, xi=0.74)
    sys = linear_loop(controller, 1)
    errs = []
    for dt in (2e-3, 1e-3):
        res = simulate(controller, plant="rigid_body", reference=StepReference(TARGET), seconds=3.0, dt=dt)
        y = TARGET[0] * np.asarray(control.step_response(sys, T=res.t).outputs)
        errs.append(np.abs(y - res.q[:, 0]).max())
    assert 10 < errs[0] / errs[1] < 20, errs


def test_pid_sine_needs_the_reference_rate():
    """A smooth reference feeds rd = dr/dt to the PID's derivative term (Kd s in the numerator).

    forced_response interpolates r linearly between samples, an error of at most
    dt^2 / 8 max|r''| = dt^2 / 8 A (2 pi f)^2 in the input; the loop's gain at f is about 1,
    so twice that bounds the output error (the RK4 term, as above, is far smaller).
    """
    ref = SineReference()
    dt, seconds = 1e-3, 5.0
    controller = PIDController()
    res = simulate(controller, plant="rigid_body", reference=ref, seconds=seconds, dt=dt)
    r = ref.evaluate(res.t)[0]
    for j in (1, 2, 3):
        amp = ref.amplitude[j - 1]
        tol = 2 * dt**2 / 8 * amp * (2 * math.pi * ref.frequency) ** 2
        y = np.asarray(
            control.forced_response(linear_loop(controller, j, reference_rate=True), T=res.t, U=r[:, j - 1]).outputs
        )
        assert np.abs(y - res.q[:, j - 1]).max() <= tol
        y0 = np.asarray(control.forced_response(linear_loop(controller, j), T=res.t, U=r[:, j - 1]).outputs)
        assert np.abs(y0 - res.q[:, j - 1]).max() > 100 * tol  # without Kd s the model is wrong here


def test_transfer_functions_are_the_laws():
    mpc = MPCController(omega0=7.5, xi=0.74)
    tf = control.ss2tf(linear_loop(mpc, 3))
    np.testing.assert_allclose(tf.den[0][0], [1.0, mpc.beta, mpc.alpha], rtol=1e-12)
    np.testing.assert_allclose(tf.num[0][0][-1], mpc.alpha, rtol=1e-12)
    pid = PIDController()
    kp, ki, kd = pid.kp[1], pid.ki[1], pid.kd[1]
    for rate, num in ((False, [kp, ki]), (True, [kd, kp, ki])):
        tf = control.ss2tf(linear_loop(pid, 2, reference_rate=rate))
        np.testing.assert_allclose(tf.den[0][0], [1.0, kd, kp, ki], rtol=1e-10)
        np.testing.assert_allclose(np.trim_zeros(np.round(tf.num[0][0], 12), "f"), num, rtol=1e-10)
    # python-control's analysis works on it directly: the MPC loop has the design's damping ratio.
    np.testing.assert_allclose(control.damp(linear_loop(mpc, 1), doprint=False)[1], [0.74, 0.74], rtol=1e-12)


@pytest.mark.parametrize(
    ("controller", "joint", "err", "match"),
    [
        (MPCController(), 0, ValueError, "joint must be 1, 2 or 3, got 0"),
        (MPCController(), 4, ValueError, "joint must be 1, 2 or 3, got 4"),
        (MPCController(), True, ValueError, "joint must be 1, 2 or 3"),
        (OpenLoop((1.0, 1.0, 1.0)), 1, ValueError, "not a feedback-linearizing linear law"),
        (object(), 1, TypeError, "no kernel_law"),
    ],
)
def test_linear_loop_rejects_bad_input(controller, joint, err, match):
    with pytest.raises(err, match=match):
        linear_loop(controller, joint)


def test_step_info_needs_a_time_grid_and_then_matches_simulation():
    """The PID's integrator makes a pole/zero pair near -4e-5 rad/s, which stretches
    python-control's default grid to about 1e5 s (rise 0.0 s, settling 36 s for joint 1);
    on the documented grid T = 0..5 s, step_info gives arm3dof's own step metrics."""
    from arm3dof.metrics import step_metrics

    ctrl = PIDController()
    seconds, dt = 5.0, 1e-3
    T = np.arange(round(seconds / dt) + 1) * dt
    res = simulate(ctrl, reference=StepReference(TARGET), seconds=seconds, dt=dt)
    assert np.abs(res.tau).max() < res.torque_limit  # linear: no saturation
    assert control.step_info(linear_loop(ctrl, 1))["RiseTime"] < dt  # the default grid's answer
    for j in (1, 2, 3):
        info = control.step_info(linear_loop(ctrl, j), T=T)
        ours = step_metrics(res.t, res.q[:, j - 1], TARGET[j - 1], initial=0.0)
        assert abs(info["RiseTime"] - ours["rise_time"]) <= dt, (j, info, ours)
        assert abs(info["SettlingTime"] - ours["settling_time"]) <= dt, (j, info, ours)
        assert abs(info["Overshoot"] - ours["overshoot"]) <= 1e-6 * max(1.0, ours["overshoot"]), (j, info, ours)
