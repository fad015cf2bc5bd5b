"""The tournament's evaluation (:mod:`arm3dof.robust.tournament`) and its rows (:mod:`arm3dof.reports.tournament_designs`).

The thesis step's verdicts must be those of :func:`arm3dof.robust.evaluate_over_plants` and
:func:`arm3dof.robust.evaluate_spec_v2` bit for bit (the same plants, the same loops); a design's
outcome must not depend on the designs batched with it; and a design whose file is missing is
reported missing, never made up.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import control
import numpy as np
import pytest

from arm3dof.control import MPCController, PIDController, load_pid_design, pid_from_design
from arm3dof.robust import draw_plants, evaluate_over_plants, evaluate_spec_v2
from arm3dof.robust.references import reference_set
from arm3dof.robust.tournament import STEP_FLOOR, evaluate_designs, spec_v2_pass, tracking_metrics

REPORTS = Path(__file__).resolve().parents[1] / "reports"
N = 6


@pytest.fixture(scope="module")
def sample():
    return draw_plants(N, 2026)


@pytest.fixture(scope="module")
def refs():
    return reference_set(2026)[:2]  # the thesis step and its x1.1: no floored joint, spec v1 and v2 as defined


@pytest.fixture(scope="module")
def outcome(sample, refs):
    designs = {"mpc": MPCController(7.5, 0.74), "pid": PIDController(), "edge": MPCController(10.036, 0.74)}
    return designs, evaluate_designs(designs, sample, refs, [N, 3])


def test_the_thesis_step_is_spec_v1_and_v2_bit_for_bit(sample, outcome):
    designs, out = outcome
    for name, ctrl in designs.items():
        v1 = evaluate_over_plants(ctrl, N, 2026, sample=sample)
        run = out[name].runs[("thesis step", "torque")]
        assert np.array_equal(run["v1"], v1.meets_spec)
        assert np.array_equal(run["iae"], v1.iae)
        assert np.array_equal(run["peak_torque"], v1.peak_torque)
        for at in ("torque", "chi"):
            v2 = evaluate_spec_v2(ctrl, sample=sample, seed=2026, disturbance_at=at)
            run = out[name].runs[("thesis step", at)]
            assert np.array_equal(run["tracking"], v2.meets_tracking)
            assert np.array_equal(run["rejection"], v2.meets_rejection)
            assert np.array_equal(run["v2"], v2.meets_spec)


def test_a_design_does_not_depend_on_its_batch(sample, refs, outcome):
    _, together = outcome
    alone = evaluate_designs({"pid": PIDController()}, sample, refs, [N, 3])
    for key, run in alone["pid"].runs.items():
        for k, v in run.items():
            assert np.array_equal(v, together["pid"].runs[key][k]), (key, k)
    assert len(together["pid"].runs[("step x1.1", "chi")]["v1"]) == 3  # the reference's own plant count


def test_tracking_metrics_are_step_info_on_the_thesis_step(sample):
    from arm3dof.robust import spec_v2
    from arm3dof.simulation import simulate_batch

    b = simulate_batch(
        [MPCController(7.5, 0.74), PIDController()] * 3,
        plant=sample.plants,
        seconds=5.0,
        disturbance_tables=sample.tables[:, :5001],
        record=True,
    )
    q = np.stack([r.q for r in b.recordings])
    assert np.array_equal(q, b.recorded[:, 0])  # the recordings are the slices of one array
    ours = tracking_metrics(q, spec_v2._TARGET)
    again = spec_v2.tracking_metrics(q)
    # python-control's step_info itself, run by run and joint by joint (MATLAB's stepinfo(y, t))
    t = np.arange(q.shape[1]) * 1e-3
    theirs = {"overshoot": np.full((len(q), 3), np.nan), "settling_time": np.full((len(q), 3), np.nan)}
    for i in range(len(q)):
        for j in range(3):
            info = control.step_info(q[i, :, j], t, SettlingTimeThreshold=0.02)
            theirs["overshoot"][i, j] = float(info["Overshoot"])
            theirs["settling_time"][i, j] = float(info["SettlingTime"])
    theirs["tracking_error"] = spec_v2._TARGET - q[:, -1, :]
    for key in ("overshoot", "settling_time", "tracking_error"):
        assert np.array_equal(ours[key], theirs[key], equal_nan=True), key
        assert np.array_equal(again[key], theirs[key], equal_nan=True), key


def test_a_small_joint_step_is_judged_against_the_floor():
    t = np.arange(101) * 0.01
    # joint 3 moves 0.05 rad and overshoots by about 0.018 rad: over 20 % of its own step, 3.5 % of the floor
    y3 = 0.05 + 0.05 * np.exp(-5 * t) * np.sin(6 * t) * (t > 0)
    q = np.stack([1.0 * (1 - np.exp(-8 * t)), -0.6 * (1 - np.exp(-8 * t)), y3], axis=1)[None]
    m = tracking_metrics(q, (1.0, -0.6, 0.05))
    excess = (np.max(y3) - y3[-1]) / STEP_FLOOR * 100
    assert m["overshoot"][0, 2] == pytest.approx(excess, rel=1e-12)
    assert m["overshoot"][0, 2] < 20.0 < 100 * (np.max(y3) - y3[-1]) / y3[-1]


def test_the_spec_v2_thresholds_re_threshold(outcome):
    _, out = outcome
    run = out["edge"].runs[("thesis step", "chi")]
    tracking, rejection = spec_v2_pass(run)
    assert np.array_equal(tracking, run["tracking"])
    assert np.array_equal(rejection, run["rejection"])
    _, strict = spec_v2_pass(run, recovery_max=0.0, deflection_max=0.0)
    _, loose = spec_v2_pass(run, recovery_max=10.0, deflection_max=10.0)
    assert not strict.any() and np.all(loose >= rejection)


def test_bad_input_is_refused(sample, refs):
    with pytest.raises(ValueError, match="one plant count per reference"):
        evaluate_designs({"mpc": MPCController()}, sample, refs, [N])
    with pytest.raises(ValueError, match=r"step x1\.1"):
        evaluate_designs({"mpc": MPCController()}, sample, refs, [N, N + 1])
    with pytest.raises(TypeError, match="no compiled law"):
        evaluate_designs({"x": object()}, sample, refs, [N, N])


def _committed(tmp_path: Path) -> Path:
    out = tmp_path / "reports"
    for sub in ("tune-pid", "tune-mpc"):
        (out / sub).mkdir(parents=True)
        shutil.copy(REPORTS / sub / "result.json", out / sub / "result.json")
    return out


def test_a_tuned_design_comes_from_its_file_through_the_loader(tmp_path, monkeypatch):
    from arm3dof.reports import tournament_designs
    from arm3dof.tuning import mpc as tuning_mpc

    committed = _committed(tmp_path)
    doc = {"design": {"omega0": [9.0, 9.0, 9.0], "xi": 0.8, "friction_fraction": 0.5}, "timing": {"simulations": 12}}
    (committed / "robust-tuning-mpc").mkdir()
    (committed / "robust-tuning-mpc" / "result.json").write_text(json.dumps(doc))
    seen = []
    real = tuning_mpc.controller_from_design

    def load(d):
        if "omega0" not in d["design"]:  # another tuned file (the shipped robust cmpc): the real loader
            return real(d)
        seen.append(d["design"]["friction_fraction"])
        return MPCController(float(d["design"]["omega0"][0]), float(d["design"]["xi"]))

    monkeypatch.setattr(tuning_mpc, "controller_from_design", load, raising=False)
    rows = {r.label: r for r in tournament_designs.rows({"committed": committed})}
    row = rows["robust MPC (tune-mpc --plants)"]
    assert not row.missing and row.members[""].omega0 == 9.0
    assert seen == [0.5, 1.0]  # the design, then its friction-fraction ablation
    assert row.cost["simulations"] == 12
    monkeypatch.delattr(tuning_mpc, "controller_from_design", raising=False)
    rows = {r.label: r for r in tournament_designs.rows({"committed": committed})}
    assert "controller_from_design is not" in rows["robust MPC (tune-mpc --plants)"].missing


def test_a_missing_design_is_listed_not_made_up(tmp_path):
    from arm3dof.reports import tournament_designs

    rows = {r.label: r for r in tournament_designs.rows({"committed": _committed(tmp_path)})}
    for label, rel in (
        ("robust cmpc (tune-mpc --controller cmpc --plants)", tournament_designs.ROBUST_CMPC),
        ("RL randomized (SAC)", "rl/tournament/sac_plants_seed0/policy.npz"),
    ):
        if (REPORTS / rel).exists():  # shipped since: the row is real
            assert rows[label].members
            continue
        assert rows[label].missing.startswith("not yet") and not rows[label].members
    robust = rows["robust PID (tune-pid --plants)"]
    design = load_pid_design(REPORTS / tournament_designs.ROBUST_PID)  # the file the row reads
    seeds = sorted(p.parent.name for p in (REPORTS / "robust-tuning-seeds").glob("pid-seed*/result.json"))
    # the shipped run alone, or as seed 0 beside the further GA seeds of the same command
    first = robust.members["seed 0" if seeds else ""]
    assert len(robust.members) == 1 + len(seeds)
    assert first.kp == pid_from_design(design).kp
    assert first.integrator_limit == design["integrator_limit"]
    for name in seeds:
        other = load_pid_design(REPORTS / "robust-tuning-seeds" / name / "result.json")
        assert robust.members[f"seed {name[-1]}"].kp == pid_from_design(other).kp
    assert robust.ablations["no integrator clamp"].integrator_limit == np.inf
    assert robust.ablations["friction fraction 1 (full cancellation)"].model is None


def test_several_seeds_give_median_range_and_iqm():
    from arm3dof.reports.tournament_common import IQM_SEED, aggregate, headline, rate_cell
    from arm3dof.robust.stats import iqm_interval

    members = {
        f"seed {i}": {"all_references": {"chi": {"v2": {"passed": k, "n": 200, "rate": k / 200, "ci": [0.0, 1.0]}}}}
        for i, k in enumerate((150, 190, 170))
    }
    a = aggregate(members, ("all_references", "chi", "v2", "rate"))
    assert (a["median"], a["min"], a["max"], a["n"]) == (0.85, 0.75, 0.95, 3)
    assert a["iqm"] == iqm_interval([0.75, 0.95, 0.85], IQM_SEED)
    cell = rate_cell(members, ("all_references", "chi", "v2"))
    assert cell.startswith(f"IQM {100 * a['iqm']['iqm']:.1f} %") and "median 85.0 % (75.0-95.0, 3 seeds)" in cell
    assert headline(members, ("all_references", "chi", "v2")) == (a["iqm"]["iqm"], *a["iqm"]["ci"])
