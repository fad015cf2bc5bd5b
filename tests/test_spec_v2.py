"""Spec v2 (tracking and rejection judged apart) and the disturbance entering at chi in the compiled loops."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from arm3dof.agents import load_policy
from arm3dof.control import MPCController, PIDController
from arm3dof.model import ArmParams, ThesisModel
from arm3dof.model.disturbance import PayloadPulse
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.robust import SPEC_V2, draw_plants, evaluate_over_plants, evaluate_spec_v2
from arm3dof.robust.plants import PlantSample
from arm3dof.robust.spec_v2 import rejection_metrics, tracking_metrics
from arm3dof.robust.stats import pass_rate_interval
from arm3dof.simulation import simulate, simulate_batch

POLICY = Path(__file__).resolve().parents[1] / "reports" / "rl" / "ppo_fl_chi300"
TARGET = np.asarray(THESIS_TARGET)


def _nominal_pulse_sample() -> PlantSample:
    t = np.arange(10001) * 1e-3
    return PlantSample([ThesisModel()], PayloadPulse()(t)[None], np.ones((1, 6)))


def _times_inertia(model, q, accel):
    M = model.inertia(q)
    return np.stack(
        [
            M[:, 0, 0] * accel[:, 0],
            M[:, 1, 1] * accel[:, 1] + M[:, 1, 2] * accel[:, 2],
            M[:, 2, 1] * accel[:, 1] + M[:, 2, 2] * accel[:, 2],
        ],
        axis=1,
    )


def test_kernel_chi_injection_is_the_torque_m_nom_q_d():
    # A mismatched plant: the torque the plant receives is M_nom(q_k) d_k of the *nominal* model,
    # at the run's own angles. Feeding exactly that table back as a joint torque reproduces the run.
    plant = ThesisModel(ArmParams().replace(m2=ArmParams().m2 * 1.2, viscous=2.3))
    nominal = ThesisModel()
    ctrl = MPCController(7.5, 0.74, model=nominal)
    accel = PayloadPulse()(np.arange(10001) * 1e-3) * np.array([1.0, -0.7, 0.4])
    chi = simulate_batch([ctrl], plant=plant, seconds=10.0, disturbance_tables=accel, record=True, disturbance_at="chi")
    r = chi.recordings[0]
    torque = _times_inertia(nominal, r.q, accel)
    assert np.array_equal(r.disturbance, torque)  # the recorded disturbance is the torque it applied
    again = simulate_batch([ctrl], plant=plant, seconds=10.0, disturbance_tables=torque, record=True)
    assert np.array_equal(again.recordings[0].q, r.q)
    # and it is not the torque injection of the same table
    plain = simulate_batch([ctrl], plant=plant, seconds=10.0, disturbance_tables=accel)
    assert not np.allclose(plain.final_error, chi.final_error, atol=1e-6) or not np.allclose(
        plain.iae, chi.iae, rtol=1e-6
    )


def test_chi_injection_under_exact_linearization_is_the_linear_pulse_response():
    # nominal plant = nominal model: qdd = -alpha e - beta qd + d on every joint alike
    from scipy import signal

    res = evaluate_spec_v2(MPCController(7.5, 0.74), sample=_nominal_pulse_sample(), disturbance_at="chi")
    alpha, beta = 7.5**2, 2 * 0.74 * 7.5
    t = np.arange(5001) * 1e-3
    u = 8.0 * (t < 0.5)
    _, y, _ = signal.lsim(([1.0], [1.0, beta, alpha]), u, t)
    # M_nom(q_k) d_k is held over each 1 ms step while q moves, so the match is to O(dt): 2e-4 measured
    assert res.peak_deflection[0] == pytest.approx(np.full(3, np.max(np.abs(y))), rel=1e-3)
    assert res.meets_tracking[0] and res.meets_rejection[0]
    # at the joint torques the same 8 N m throws the wrist (m33 = 0.0417 kg m^2) about 3 rad
    at_torque = evaluate_spec_v2(MPCController(7.5, 0.74), sample=_nominal_pulse_sample(), disturbance_at="torque")
    assert at_torque.peak_deflection[0, 2] > 2.0 and not at_torque.meets_rejection[0]
    assert np.array_equal(at_torque.overshoot, res.overshoot)  # no pulse before 5 s: the same tracking run


def test_tracking_metrics_are_step_info_about_the_final_value():
    import control

    r = simulate_batch([PIDController()], plant="thesis", seconds=5.0, record=True).recordings[0]
    m = tracking_metrics(r.q[None])
    for j in range(3):
        info = control.step_info(r.q[:, j], r.t, SettlingTimeThreshold=0.02)
        assert m["overshoot"][0, j] == info["Overshoot"] and m["settling_time"][0, j] == info["SettlingTime"]
    # the exact xi = 0.74 overshoot of the MPC loop
    q = simulate_batch([MPCController(7.5, 0.74)], plant="thesis", seconds=5.0, record=True).recordings[0].q
    exact = 100 * math.exp(-math.pi * 0.74 / math.sqrt(1 - 0.74**2))
    assert tracking_metrics(q[None])["overshoot"][0] == pytest.approx(np.full(3, exact), rel=2e-3)


def test_rejection_metrics_by_hand():
    q = np.tile(TARGET, (1, 11, 1)).astype(float)
    q[0, 5:, 1] += 0.01  # an offset before the onset is not a deflection
    q[0, 6, 1] += 0.3  # a deflection at t = 6 dt
    q[0, 8, 1] += 0.03  # last sample beyond 0.02 rad of q(t_on) at 8 dt
    m = rejection_metrics(q, dt=1.0, onset=5.0, band=0.02)
    assert m["peak_deflection"][0].tolist() == [0.0, pytest.approx(0.3), 0.0]
    assert m["recovery_time"][0].tolist() == [0.0, 4.0, 0.0]  # (8 + 1) - 5
    assert m["final_error"][0, 1] == pytest.approx(-0.01)
    nan = q.copy()
    nan[0, 9:, 2] = np.nan  # a diverged run: infinite deflection, never recovered
    m = rejection_metrics(nan, dt=1.0, onset=5.0, band=0.02)
    assert m["peak_deflection"][0, 2] == np.inf and m["recovery_time"][0, 2] == 5.0


def test_spec_v2_result_does_not_depend_on_chunking_or_backend_and_policy_runs():
    sample = draw_plants(7, 11)
    for ctrl in (MPCController(8.0, 0.8), load_policy(POLICY)):
        a = evaluate_spec_v2(ctrl, sample=sample, disturbance_at="chi", chunk_size=3)
        b = evaluate_spec_v2(ctrl, sample=sample, disturbance_at="chi", chunk_size=50)
        for key in ("overshoot", "settling_time", "peak_deflection", "recovery_time", "final_error"):
            assert np.array_equal(getattr(a, key), getattr(b, key), equal_nan=True)
        assert np.array_equal(a.meets_spec, b.meets_spec)


def test_policy_chi_injection_is_the_torque_m_nom_q_d():
    # Recorded policy runs: at chi, replaying M_nom(q_k) d_k at the torque gives the same angles.
    from arm3dof.robust.spec_v2 import _run_kernel

    policy = load_policy(POLICY)
    sample = draw_plants(2, 3)
    chi = _run_kernel([policy] * 2, sample.plants, sample.tables, TARGET, 10.0, "chi")
    torque = np.stack([_times_inertia(policy.nominal_model, chi.q[i], sample.tables[i]) for i in range(2)])
    again = _run_kernel([policy] * 2, sample.plants, torque, TARGET, 10.0, "torque")
    assert np.array_equal(again.q, chi.q)
    # the recording's end is the run's end state, as the unrecorded Monte Carlo sees it
    v1 = evaluate_over_plants(policy, 2, 3, disturbance_at="chi")
    assert v1.disturbance_at == "chi" and v1.summary()["disturbance_at"] == "chi"


def test_spec_v2_verdicts_follow_the_thresholds():
    sample = draw_plants(30, 2022)
    r = evaluate_spec_v2(MPCController(7.5, 0.74), sample=sample, disturbance_at="chi")
    tr, rj = SPEC_V2["tracking"], SPEC_V2["rejection"]
    with np.errstate(invalid="ignore"):
        tracking = (
            (np.max(r.overshoot, axis=1) <= tr["overshoot_max"])
            & (np.max(r.settling_time, axis=1) <= tr["settling_max"])
            & (np.max(np.abs(r.tracking_error), axis=1) <= tr["final_error_max"])
        )
        rejection = (
            (np.max(r.peak_deflection, axis=1) <= rj["peak_deflection_max"])
            & (np.max(r.recovery_time, axis=1) <= rj["recovery_max"])
            & (np.max(np.abs(r.final_error), axis=1) <= rj["final_error_max"])
        )
    assert np.array_equal(r.meets_tracking, tracking & ~r.diverged)
    assert np.array_equal(r.meets_rejection, rejection & ~r.diverged)
    assert 0 < r.meets_tracking.sum() < 30  # the sample has both kinds of plants
    s = r.summary()
    assert s["pass_rate"] == pytest.approx(np.mean(r.meets_tracking & r.meets_rejection))
    assert s["spec"]["name"] == "v2" and s["disturbance_at"] == "chi"


def test_bad_disturbance_at_is_refused_before_any_run():
    with pytest.raises(ValueError, match="'joint'"):
        evaluate_spec_v2(MPCController(7.5, 0.74), 2, disturbance_at="joint")
    with pytest.raises(ValueError, match="'joint'"):
        simulate_batch([MPCController(7.5, 0.74)], disturbance_at="joint")
    with pytest.raises(TypeError, match="spec v2"):
        evaluate_spec_v2(object(), 2)


def test_robustness_command_spec_v2(tmp_path, capsys):
    from arm3dof.commands.robustness import main

    out = tmp_path / "v2"
    rc = main(
        ["--controller", "mpc", "--spec", "v2", "--disturbance-at", "chi", "--plants", "3", "--json", "--out", str(out)]
    )
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["spec"]["name"] == "v2" and doc["n_plants"] == 3 and doc["disturbance_at"] == "chi"
    assert sorted(p.name for p in out.iterdir()) == ["cdf.png", "plants.csv", "robustness.json"]
    assert json.loads((out / "robustness.json").read_text()) == doc
    for key in ("pass_rate", "tracking_pass_rate", "rejection_pass_rate"):  # each rate with its exact interval
        assert doc[f"{key}_ci"] == list(pass_rate_interval(round(doc[key] * 3), 3))
    assert len((out / "plants.csv").read_text().splitlines()) == 4
    # the constrained MPC (its QP compiled) runs spec v2 at chi too
    assert main(["--controller", "cmpc", "--spec", "v2", "--disturbance-at", "chi", "--plants", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_plants"] == 3
    # bad input exits 2 before any work
    assert main(["--controller", "mpc", "--disturbance-at", "joints"]) == 2


@pytest.mark.parametrize("law", [MPCController(7.5, 0.74), PIDController()], ids=["mpc", "pid"])
def test_compiled_sampled_law_is_sampled_law(law):
    # SampledLaw runs compiled (the closed-loop driver, a sampled law); it is the same law as its Python
    # __call__, which simulate(compiled=False) samples: the same angles to rounding, on a drawn plant.
    from arm3dof.control import SampledLaw
    from arm3dof.robust.evaluate import _tabulated

    sample = draw_plants(2, 5)
    for i in range(2):
        kw = dict(plant=sample.plants[i], disturbance=_tabulated(sample.tables[i]), seconds=10.0)
        compiled = simulate(SampledLaw(law, 0.01), **kw)
        r = simulate(SampledLaw(law, 0.01), compiled=False, **kw)
        assert np.max(np.abs(compiled.q - r.q)) < 1e-9
        assert np.max(np.abs(compiled.tau_command - r.tau_command)) < 1e-7


def test_policy_saturation_is_the_share_of_samples_as_for_kernel_controllers():
    # spec v1's saturated_fraction: the share of 1 ms samples commanding beyond the limit, for a
    # policy as for a kernel controller (it was 0 or 1 per plant for policies)
    from arm3dof.robust.evaluate import _tabulated

    policy = load_policy(POLICY)
    sample = draw_plants(2, 3)
    ev = evaluate_over_plants(policy, 2, 3, sample=sample)
    for i in range(2):
        r = simulate(policy, plant=sample.plants[i], disturbance=_tabulated(sample.tables[i]), seconds=10.0)
        over = np.any(np.abs(r.tau_command) > 40.0, axis=1)  # the held command at every sample
        assert ev.saturated_fraction[i] == over.mean()
    assert np.all((ev.saturated_fraction > 0) & (ev.saturated_fraction < 1))


def test_worst_joint_keeps_infinite_and_undefined_joints_failed():
    from arm3dof.robust.spec_v2 import worst_joint

    v = np.array([[1.0, np.inf, 0.0], [np.nan, 1.0, 2.0], [0.5, -3.0, 1.0]])
    assert worst_joint(v).tolist() == [np.inf, np.inf, 3.0]
