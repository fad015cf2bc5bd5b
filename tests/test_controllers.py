"""Controllers: the MPC law's parameters, thesis starting values, saturation, PID, interface."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from arm3dof._io import dumps_json
from arm3dof.control import (
    THESIS_PID_GAINS,
    XI_MIN,
    MPCController,
    OpenLoop,
    PIDController,
    SampledLaw,
    check_controller,
    describe_controller,
    load_pid_gains,
    make_controller,
    mpc_parameters,
    mpc_parameters_from_horizon,
)
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.model import RigidBodyModel, ThesisModel

# Thesis Tables 5.6-5.8 (starting torque, N m) and the chi(0) values of chapter 5 (rad/s^2).
THESIS_TAU0 = {"mpc": (22.3378, -8.4406, 2.1466), "pid": (23.776, -8.8490, 2.0723)}
THESIS_CHI0 = {"mpc": (88.3573, -29.4524, -44.1786), "pid": (94.0459, -29.9132, -46.999)}


def assert_sig_digits(actual, printed, digits: int = 4) -> None:
    """|actual - printed| within half a unit of the printed value's last kept significant digit."""
    for a, p in zip(np.atleast_1d(actual), np.atleast_1d(printed)):
        unit = 10.0 ** (math.floor(math.log10(abs(p))) - (digits - 1))
        assert abs(a - p) <= 0.5 * unit, f"{a!r} != {p!r} to {digits} significant digits"


# --- MPC parameters (eqs. 4.17-4.30, Table 5.2) ------------------------------------------


def test_mpc_parameters_thesis_values():
    par = mpc_parameters(7.5, 0.74)
    assert_sig_digits(par.w, 5.6329e-4, 5)
    assert_sig_digits(par.p, 0.13915, 5)  # the thesis prints 0.13925; the formula gives 0.13915
    assert par.alpha == pytest.approx(56.25, rel=1e-12)
    assert par.beta == pytest.approx(11.1, rel=1e-12)
    assert par.c == pytest.approx(2 * 0.74 - math.sqrt(4 * 0.74**2 - 2), rel=1e-15)
    # eq. 4.21 from (p, w) gives alpha = omega0^2 and beta = 2 xi omega0 back
    assert 2 * par.p / (par.p**3 + 4 * par.w) == pytest.approx(56.25, rel=1e-12)
    assert (2 * par.p**3 + 4 * par.w) / (par.p**4 + 4 * par.p * par.w) == pytest.approx(11.1, rel=1e-12)


@pytest.mark.parametrize("omega0", [1.0, 4.0, 7.0, 7.5, 10.0, 15.0])
def test_mpc_from_horizon_round_trip(omega0):
    par = mpc_parameters(omega0, 0.74)
    back = mpc_parameters_from_horizon(par.p, par.w)
    assert back.alpha == pytest.approx(omega0**2, rel=1e-10)
    assert back.beta == pytest.approx(2 * 0.74 * omega0, rel=1e-10)
    ctrl = MPCController.from_horizon(par.p, par.w)
    assert ctrl.omega0 == pytest.approx(omega0, rel=1e-10)
    assert ctrl.xi == pytest.approx(0.74, rel=1e-10)


@pytest.mark.parametrize(
    ("omega0", "xi", "match"),
    [
        (7.5, 0.7, r"xi must be >= 1/sqrt\(2\)"),
        (7.5, XI_MIN - 1e-9, "xi must be"),
        (0.0, 0.74, "omega0 must be a positive"),
        (-1.0, 0.74, "omega0 must be a positive"),
        (math.nan, 0.74, "omega0"),
        (7.5, math.inf, "xi"),
    ],
)
def test_mpc_rejects_bad_parameters(omega0, xi, match):
    with pytest.raises(ValueError, match=match):
        MPCController(omega0=omega0, xi=xi)


def test_mpc_at_critical_damping_ratio_is_allowed():
    par = mpc_parameters(7.5, XI_MIN)
    assert par.beta == pytest.approx(2 * XI_MIN * 7.5)


def test_mpc_from_horizon_damping_is_at_least_critical():
    """xi = (2 + u) / (2 sqrt(2 (1 + u))) with u = 4 w / p^3: never below 1/sqrt(2) for w >= 0."""
    for p in (0.01, 0.1, 0.5, 2.0):
        assert MPCController.from_horizon(p, 0.0).xi == pytest.approx(XI_MIN, rel=1e-12)
        for w in (1e-6, 1e-3, 1.0):
            u = 4 * w / p**3
            xi = mpc_parameters_from_horizon(p, w).xi
            assert xi == pytest.approx((2 + u) / (2 * math.sqrt(2 * (1 + u))), rel=1e-12)
            assert xi >= XI_MIN
    with pytest.raises(ValueError, match="p must be"):
        mpc_parameters_from_horizon(0.0, 1e-4)
    with pytest.raises(ValueError, match="w must be"):
        mpc_parameters_from_horizon(0.1, -1.0)


def test_mpc_docstring_states_no_constraint_handling():
    assert "no online constraint" in " ".join(MPCController.__doc__.split())


# --- Starting values against the thesis (Tables 5.6-5.8) -----------------------------------


@pytest.mark.parametrize(
    ("name", "controller"),
    [("mpc", MPCController(omega0=7.5, xi=0.74)), ("pid", PIDController(**THESIS_PID_GAINS))],
)
def test_starting_torque_and_chi_match_thesis(name, controller):
    res = run_experiment(controller, "step", seconds=0.01)
    assert_sig_digits(res.chi[0], THESIS_CHI0[name])
    assert_sig_digits(res.tau[0], THESIS_TAU0[name])
    assert_sig_digits(res.tau_command[0], THESIS_TAU0[name])


def test_chi0_is_gain_times_initial_error():
    """chi(0) = Kp e(0) for PID (derivative on the error, from rest) and alpha e(0) for MPC."""
    target = np.array([math.pi / 2, -math.pi / 6, -math.pi / 4])
    pid = run_experiment(PIDController(), "step", seconds=0.01)
    np.testing.assert_allclose(pid.chi[0], np.array(THESIS_PID_GAINS["kp"]) * target, rtol=1e-14)
    mpc = run_experiment(MPCController(), "step", seconds=0.01)
    np.testing.assert_allclose(mpc.chi[0], 56.25 * target, rtol=1e-14)


# --- Saturation ----------------------------------------------------------------------------


def test_saturation_at_omega0_15():
    res = run_experiment(MPCController(omega0=15.0, xi=0.74), "step")
    m = compute_metrics(res)
    assert np.max(np.abs(res.tau)) <= 40.0
    assert np.max(np.abs(res.tau_command)) > 40.0
    assert m["saturated_fraction"] > 0
    assert max(abs(v) for v in m["torque"]["peak"]) == pytest.approx(40.0)


def test_no_saturation_at_omega0_7_5():
    m = compute_metrics(run_experiment(MPCController(omega0=7.5, xi=0.74), "step"))
    assert m["saturated_fraction"] == 0.0
    assert max(abs(v) for v in m["torque"]["peak"]) < 40.0


# --- PID -----------------------------------------------------------------------------------


def test_pid_defaults_are_table_5_1():
    pid = PIDController()
    assert pid.kp == THESIS_PID_GAINS["kp"]
    assert pid.ki == THESIS_PID_GAINS["ki"]
    assert pid.kd == THESIS_PID_GAINS["kd"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kp": (-1.0, 1.0, 1.0)}, "kp must be non-negative"),
        ({"ki": (0.0, math.nan, 0.0)}, "ki must be finite"),
        ({"kd": (1.0, 2.0)}, "kd takes one value or three"),
        ({"integrator_limit": 0.0}, "integrator_limit must be positive"),
    ],
)
def test_pid_rejects_bad_gains(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PIDController(**kwargs)


def _integral_state(res, pid: PIDController) -> np.ndarray:
    # chi = kp e + ki z + kd (rd - qd) with rd = 0 for a step: recover z from the recording.
    kp, ki, kd = (np.asarray(g) for g in (pid.kp, pid.ki, pid.kd))
    return (res.chi - kp * res.error + kd * res.qd) / ki


def test_pid_integrator_clamping():
    """With a model mismatch the integral winds up; integrator_limit bounds it."""
    kw = {"kp": (20.0, 20.0, 20.0), "ki": (5.0, 5.0, 5.0), "kd": (9.0, 9.0, 9.0), "model": ThesisModel()}
    free = PIDController(**kw)
    clamped = PIDController(**kw, integrator_limit=0.02)
    z_free = _integral_state(run_experiment(free, "step", plant=RigidBodyModel(), seconds=2.0), free)
    res = run_experiment(clamped, "step", plant=RigidBodyModel(), seconds=2.0)
    z_clamped = _integral_state(res, clamped)
    assert np.max(np.abs(z_free)) > 0.05
    # Conditional integration stops z once it is beyond the limit, so it can pass the limit
    # by at most one step's worth of |e| dt.
    assert np.max(np.abs(z_clamped)) <= 0.02 + np.max(np.abs(res.error)) * res.dt
    assert np.max(np.abs(z_clamped[-100:])) <= 0.02 + 1e-3


def test_pid_removes_offset_under_model_mismatch():
    """Thesis model in the controller, rigid-body plant: integral action drives e to ~0."""
    res = run_experiment(PIDController(model=ThesisModel()), "step", plant=RigidBodyModel(), seconds=5.0)
    assert np.max(np.abs(res.error[-1])) < 5e-3


# --- Interface -----------------------------------------------------------------------------


def test_make_and_describe_controller():
    mpc = make_controller("mpc", omega0=5.0, xi=0.8, model="rigid_body")
    assert isinstance(mpc, MPCController) and isinstance(mpc.model, RigidBodyModel)
    d = describe_controller(mpc)
    assert d["kind"] == "mpc" and d["model"] == "rigid_body"
    assert d["alpha"] == pytest.approx(25.0) and d["beta"] == pytest.approx(8.0)
    pid = make_controller("pid", kp=[1, 2, 3])
    assert pid.kp == (1.0, 2.0, 3.0) and pid.ki == THESIS_PID_GAINS["ki"]
    assert describe_controller(pid)["kp"] == [1.0, 2.0, 3.0]
    assert describe_controller(make_controller("none", torque=5.0)) == {"kind": "none", "torque": [5.0, 5.0, 5.0]}
    assert json.loads(dumps_json(describe_controller(pid)))["integrator_limit"] is None  # inf -> null
    with pytest.raises(ValueError, match="unknown controller 'lqr'"):
        make_controller("lqr")
    with pytest.raises(ValueError, match="kp takes three values"):
        make_controller("pid", kp=[1, 2])


def test_check_controller():
    for c in (MPCController(), PIDController(), OpenLoop(), SampledLaw(MPCController(), 1e-3)):
        assert check_controller(c) is c
    with pytest.raises(TypeError, match="is not a controller"):
        check_controller(object())


def test_load_pid_gains(tmp_path):
    path = tmp_path / "result.json"
    path.write_text(json.dumps({"gains": {"kp": [50, 51, 52], "ki": [0, 0.1, 0.2], "kd": [9, 9, 9]}, "iae": 0.5}))
    gains = load_pid_gains(path)
    assert gains == {"kp": (50.0, 51.0, 52.0), "ki": (0.0, 0.1, 0.2), "kd": (9.0, 9.0, 9.0)}
    path.write_text(json.dumps({"gains": {"kp": [50, 51, 52], "ki": [0, 0, 0]}}))
    with pytest.raises(ValueError, match=r"lacks gains\.kd"):
        load_pid_gains(path)
    path.write_text(json.dumps({"gains": {"kp": [50, 51], "ki": [0, 0, 0], "kd": [1, 1, 1]}}))
    with pytest.raises(ValueError, match="three values"):
        load_pid_gains(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_pid_gains(path)
    with pytest.raises(ValueError, match="cannot read gains file"):
        load_pid_gains(tmp_path / "missing.json")


def test_sampled_law_matches_kernel_controller():
    """The same law, sampled at 1 ms with the torque held, stays close to the continuous one."""
    for ctrl in (MPCController(), PIDController()):
        cont = run_experiment(ctrl, "step", seconds=2.0)
        samp = run_experiment(SampledLaw(ctrl, 1e-3), "step", seconds=2.0)
        np.testing.assert_allclose(samp.tau[0], cont.tau[0], rtol=1e-12)
        assert np.max(np.abs(samp.q - cont.q)) < 1e-2
        assert np.max(np.abs(samp.q[-1] - cont.q[-1])) < 1e-3
    with pytest.raises(ValueError, match="control_period"):
        SampledLaw(MPCController(), 0.0)
    with pytest.raises(TypeError, match="kernel controller"):
        SampledLaw(object(), 1e-3)  # type: ignore[arg-type]


def test_parameter_mismatch_in_the_nominal_model():
    """Link 3 twice as heavy as the controller assumes: the MPC law (no integral action) keeps
    a gravity-induced offset; PID with enough integral gain integrates it away (the thesis's
    Table 5.1 Ki, at most 0.3, would take minutes)."""
    from arm3dof.model import ArmParams

    plant = ThesisModel(ArmParams().replace(m3=1.0))
    exact = run_experiment(MPCController(), "step")
    off = run_experiment(MPCController(model=ThesisModel()), "step", plant=plant)
    np.testing.assert_allclose(off.tau[0], exact.tau[0], rtol=1e-14)  # tau(0) from the nominal model
    assert np.max(np.abs(off.q - exact.q)) > 1e-2
    assert abs(off.error[-1, 0]) < 1e-5  # joint 1 carries no gravity
    assert np.min(np.abs(off.error[-1, 1:])) > 0.05
    pid = PIDController(kp=60.0, ki=50.0, kd=10.0, model=ThesisModel())
    pid = run_experiment(pid, "step", plant=plant, seconds=10.0)
    assert np.max(np.abs(pid.error[-1])) < np.min(np.abs(off.error[-1, 1:])) / 5
