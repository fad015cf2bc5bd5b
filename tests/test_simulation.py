"""Simulation core: integrator, friction treatment, batch runner, disturbances, input checks."""

import math

import numpy as np
import pytest

from arm3dof import MPCController, OpenLoop, PIDController, RigidBodyModel, ThesisModel, simulate, simulate_batch
from arm3dof.model import BandLimitedWhiteNoise, PayloadPulse, make_disturbance, make_reference
from arm3dof.model import _kernels as K
from arm3dof.model.loop import step_held
from arm3dof.model.reference import THESIS_TARGET


@pytest.mark.parametrize("plant", ["thesis", "rigid_body"])
def test_pd_with_coulomb_friction_converges(plant):
    # The trap: FL + PD (Kp = 60, Kd = 10) with the same model in controller and plant
    # must converge as the linear closed loop promises, Coulomb friction included.
    res = simulate(PIDController(kp=60, ki=0, kd=10), plant=plant, seconds=5.0)
    assert np.max(np.abs(res.error[-1])) < 1e-6
    assert np.max(np.abs(res.qd[-1])) < 1e-5


def test_iae_is_smooth_in_the_gains():
    kd = np.linspace(9.5, 10.5, 41)
    b = simulate_batch([PIDController(kp=60, ki=0, kd=k) for k in kd])
    # A friction-induced jump of ~2 % (0.012 in IAE) between neighbours would show up here.
    assert np.max(np.abs(np.diff(b.iae, 2))) < 5e-5
    assert np.max(np.abs(np.diff(b.iae))) < 1e-3


def test_feedback_linearization_gives_double_integrators():
    # Same model in controller and plant, no saturation: qdd = chi exactly (eq. 4.5).
    res = simulate(MPCController(omega0=4.0), seconds=2.0)
    qdd = np.gradient(res.qd, res.t, axis=0)
    np.testing.assert_allclose(qdd[5:-5], res.chi[5:-5], atol=2e-4)


def test_batch_equals_single_bit_for_bit():
    ctrls = [PIDController(kp=(50, 40, 30), ki=(1, 0.5, 0), kd=(9, 8, 10)), MPCController(7.5), MPCController(10)]
    plants = ["thesis", "rigid_body", "thesis"]
    batch = simulate_batch(ctrls, plant=plants, disturbance="both", seeds=[1, 2, 3], seconds=6.0, record=True)
    for i, (c, p) in enumerate(zip(ctrls, plants)):
        single = simulate(c, plant=p, disturbance="both", seed=[1, 2, 3][i], seconds=6.0)
        for name in ("q", "qd", "tau", "chi", "disturbance"):
            np.testing.assert_array_equal(getattr(single, name), getattr(batch.recordings[i], name))
        single_b = simulate_batch([c], plant=p, disturbance="both", seeds=[[1, 2, 3][i]], seconds=6.0)
        assert single_b.iae[0] == batch.iae[i]


def test_batch_metrics_match_recording():
    b = simulate_batch([PIDController(), MPCController()], record=True)
    for i, rec in enumerate(b.recordings):
        ae = np.abs(rec.error).sum(axis=1)
        assert b.iae[i] == pytest.approx(np.trapezoid(ae, rec.t), rel=1e-12)
        np.testing.assert_allclose(b.tau_max[i], rec.tau.max(axis=0))
        np.testing.assert_allclose(b.tau_min[i], rec.tau.min(axis=0))
        np.testing.assert_allclose(b.final_error[i], rec.error[-1])


def test_saturation_inside_plant():
    res = simulate(MPCController(omega0=15.0))
    assert np.max(np.abs(res.tau)) <= 40.0
    assert np.max(np.abs(res.tau_command)) > 40.0
    b = simulate_batch([MPCController(omega0=15.0)])
    assert b.saturated_fraction[0] > 0


def test_divergence_is_flagged_not_nan():
    # Rigid-body plant driven by a thesis-model controller with huge gains runs away.
    b = simulate_batch(
        [PIDController(kp=1e6, ki=0, kd=0)],
        plant=ThesisModel(ThesisModel().params.replace(torque_limit=1e9)),
        seconds=2.0,
    )
    assert b.diverged[0] or np.isfinite(b.iae[0])
    assert not np.isnan(b.iae[0])


def test_sampled_controller_path():
    class HoldPD:
        control_period = 0.01

        def reset(self):
            self.calls = 0

        def __call__(self, t, q, qd, r, rd):
            self.calls += 1
            return 80.0 * (r - q) - 10.0 * qd + ThesisModel().gravload(q)

    ctrl = HoldPD()
    res = simulate(ctrl, seconds=3.0)
    assert ctrl.calls == 301
    assert np.max(np.abs(res.error[-1])) < 0.05
    # torque is held between samples
    assert np.all(res.tau_command[1:10] == res.tau_command[0])


# --- disturbances ---------------------------------------------------------------------------


def test_noise_variance_and_hold():
    noise = BandLimitedWhiteNoise(power=2e-6, sample_time=1e-3)
    s = noise.samples(100_000, np.random.default_rng(0))
    assert s.var(axis=0) == pytest.approx(np.full(3, 2e-3), rel=0.05)
    assert abs(s.mean()) < 3 * math.sqrt(2e-3 / 300_000) * 2
    # held for exactly one sample time (zero-order hold)
    t = np.arange(0, 0.01, 2.5e-4)
    held = noise.at(t, s)
    np.testing.assert_array_equal(held[0:4], np.repeat(s[0:1], 4, axis=0))
    np.testing.assert_array_equal(held[4:8], np.repeat(s[1:2], 4, axis=0))
    assert not np.array_equal(held[3], held[4])


def test_noise_seeds():
    d = make_disturbance("noise")
    t = np.arange(1001) * 1e-3
    a = d.table(t, np.random.default_rng(100))
    b = d.table(t, np.random.default_rng(100))
    c = d.table(t, np.random.default_rng(101))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    with pytest.raises(ValueError, match="seeded"):
        d.table(t, None)


def test_noise_needs_seed_in_simulation():
    with pytest.raises(ValueError, match="pass seed"):
        simulate_batch([MPCController()], disturbance="noise")


def test_payload_pulse_window():
    p = PayloadPulse()
    np.testing.assert_array_equal(p([4.999, 5.0, 5.25, 5.499, 5.5])[:, 0], [0, 8, 8, 8, 0])
    res = simulate(MPCController(), disturbance="payload", seconds=10.0)
    on = (res.t >= 5.0) & (res.t < 5.5)
    assert np.all(res.disturbance[on] == 8.0) and np.all(res.disturbance[~on] == 0.0)
    # the pulse knocks the arm off target, and it recovers
    assert np.max(np.abs(res.error[on])) > 1e-3
    assert np.max(np.abs(res.error[-1])) < 1e-4


def test_both_disturbances_sum():
    t = np.arange(10001) * 1e-3
    both = make_disturbance("both").table(t, np.random.default_rng(5))
    noise = make_disturbance("noise").table(t, np.random.default_rng(5))
    np.testing.assert_allclose(both, noise + PayloadPulse()(t))


def test_bad_disturbance_name():
    with pytest.raises(ValueError, match="unknown disturbance 'wind'"):
        make_disturbance("wind")


# --- references -----------------------------------------------------------------------------


def test_reference_tables():
    n, dt = 100, 0.01
    step = make_reference("step").table(dt, n)
    assert step.shape == (2 * n + 1, 6)
    np.testing.assert_array_equal(step[:, :3], np.broadcast_to(THESIS_TARGET, (2 * n + 1, 3)))
    ramp = make_reference("ramp").table(dt, n)
    np.testing.assert_allclose(ramp[-1, :3], np.asarray(THESIS_TARGET) * 0.1)
    sine = make_reference("sine").table(dt, n)
    np.testing.assert_allclose(np.gradient(sine[:, 0], dt / 2)[5:-5], sine[5:-5, 3], atol=1e-3)
    custom = make_reference(lambda t: (math.sin(t), 0.0, t)).table(dt, n)
    np.testing.assert_allclose(custom[:, 3], np.cos(np.arange(2 * n + 1) * dt / 2), atol=1e-6)
    with pytest.raises(ValueError, match="unknown reference 'zigzag'"):
        make_reference("zigzag")


def test_mpc_tracking_error_matches_linear_theory():
    # The closed loop is alpha / (s^2 + beta s + alpha): the law chi = alpha e - beta qd has no
    # velocity feed-forward, so a ramp of slope v lags by beta v / alpha and a sine of amplitude A
    # at w is tracked with error amplitude A |(-w^2 + j beta w) / (alpha - w^2 + j beta w)|.
    mpc = MPCController()
    alpha, beta = mpc.alpha, mpc.beta
    ramp = make_reference("ramp")
    res = simulate(mpc, reference=ramp, seconds=10.0)
    np.testing.assert_allclose(res.error[-1], beta * np.asarray(ramp.slope) / alpha, rtol=1e-6)
    sine = make_reference("sine")
    res = simulate(mpc, reference=sine, seconds=10.0)
    w = 2 * math.pi * sine.frequency
    gain = abs((-(w**2) + 1j * beta * w) / (alpha - w**2 + 1j * beta * w))
    last_period = res.t >= 10.0 - 1.0 / sine.frequency
    np.testing.assert_allclose(np.abs(res.error[last_period]).max(axis=0), gain * np.asarray(sine.amplitude), rtol=1e-3)


# --- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": -1e-3}, "dt must be a positive"),
        ({"dt": math.nan}, "dt must be a positive"),
        ({"seconds": 0.0}, "seconds must be a positive"),
        ({"q0": (0.0, math.nan, 0.0)}, "q0 must be finite"),
        ({"qd0": (0.0, 0.0)}, r"qd0 must have shape \(3,\)"),
        ({"plant": "puma"}, "unknown model 'puma'"),
    ],
)
def test_simulate_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        simulate(MPCController(), **kwargs)


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: PIDController(kp=(1, np.nan, 1)), "kp must be finite"),
        (lambda: PIDController(kd=-1), "kd must be non-negative"),
        (lambda: MPCController(omega0=-1.0), "omega0 must be a positive"),
        (lambda: MPCController(xi=0.7), "xi must be >= 1/sqrt"),
        (lambda: OpenLoop((0, np.inf, 0)), "torque must be finite"),
    ],
)
def test_controller_bad_input(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()


def test_nan_never_enters_state_silently():
    with pytest.raises(ValueError, match="disturbance_tables must be finite"):
        tables = np.zeros((1001, 3))
        tables[3, 1] = np.nan
        simulate_batch([MPCController()], seconds=1.0, disturbance_tables=tables)
    x = np.zeros(6)
    step_held(K.THESIS, RigidBodyModel()._P, x, np.array([1.0, 2.0, 3.0]), np.zeros((1, 3)), 1e-3, 1)
    assert np.all(np.isfinite(x))
