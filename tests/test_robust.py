"""The plant distribution, evaluate_over_plants, the robust tuner and their commands (local backend)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from arm3dof.control import MPCController, PIDController, load_pid_design, pid_from_design
from arm3dof.model import ArmParams, ThesisModel
from arm3dof.robust import draw_plants, evaluate_over_plants
from arm3dof.robust.evaluate import METRIC_KEYS
from arm3dof.robust.stats import pass_rate_interval
from arm3dof.simulation import simulate_batch

SUMMARY_KEYS = {
    "n_plants",
    "seed",
    "spec",
    "disturbance_at",
    "pass_rate",
    "iae",
    "overshoot",
    "settling_time",
    "peak_torque",
    "saturated_plants",
    "diverged_plants",
}
#: what ``arm3dof robustness`` prints and writes: the summary and the pass rate's exact interval
COMMAND_KEYS = SUMMARY_KEYS | {"pass_rate_ci"}


def test_draw_plants_is_the_documented_distribution():
    a = draw_plants(40, 3, mass_spread=0.1, friction_spread=0.2)
    b = draw_plants(40, 3, mass_spread=0.1, friction_spread=0.2)
    assert np.array_equal(a.tables, b.tables) and np.array_equal(a.draws, b.draws)
    assert np.all((a.draws[:, :4] >= 0.9) & (a.draws[:, :4] <= 1.1))
    assert np.all((a.draws[:, 4:] >= 0.8) & (a.draws[:, 4:] <= 1.2))
    base = ArmParams()
    p = a.plants[5].params
    assert p.m2 == base.m2 * a.draws[5, 1] and p.viscous == base.viscous * a.draws[5, 4]
    assert p.coulomb == base.coulomb * a.draws[5, 5] and p.torque_limit == base.torque_limit
    # the pulse (5-5.5 s) is 8 N m x the payload factor, plus noise of std sqrt(2e-6 / 1e-3)
    pulse = a.tables[5, 5200] - a.tables[5, 4000]
    assert abs(pulse.mean() - 8.0 * a.draws[5, 3]) < 0.3
    # the same seed with other spreads: the same uniforms, rescaled
    c = draw_plants(40, 3)
    assert np.allclose((c.draws[:, :4] - 1) / 0.3, (a.draws[:, :4] - 1) / 0.1)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"n": 0}, "positive integer"),
        ({"mass_spread": 1.0}, r"mass_spread must be in \[0, 1\)"),
        ({"friction_spread": -0.1}, r"friction_spread must be in \[0, 1\)"),
        ({"seed": -1}, "seed"),
    ],
)
def test_draw_plants_rejects_bad_input(kw, match):
    args = {"n": 3, "seed": 0, **kw}
    with pytest.raises(ValueError, match=match):
        draw_plants(args.pop("n"), args.pop("seed"), **args)


def test_evaluation_is_the_batch_kernel_and_independent_of_chunking():
    pid = PIDController()
    a = evaluate_over_plants(pid, 7, 11, chunk_size=2)
    b = evaluate_over_plants(pid, 7, 11, chunk_size=50)
    for key in (*METRIC_KEYS, "final_error", "meets_spec", "saturated_fraction"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    plants, tables, _ = draw_plants(7, 11)
    from arm3dof.model import ThesisModel

    direct = simulate_batch(
        [PIDController(model=ThesisModel())] * 7, plant=plants, seconds=10.0, disturbance_tables=tables
    )
    assert np.array_equal(a.iae, direct.iae)
    assert np.array_equal(a.final_error, direct.final_error)
    s = a.summary()
    assert set(s) == SUMMARY_KEYS
    assert s["pass_rate"] == np.mean(a.meets_spec)
    assert s["iae"]["median"] == np.median(a.iae) and set(s["iae"]) == {"p5", "median", "p95", "max"}


def test_spec_v1_counts_each_clause():
    ev = evaluate_over_plants(MPCController(7.5), 30, 2022)
    ok = (
        np.all(np.abs(ev.final_error) <= 0.05, axis=1)
        & (ev.overshoot <= 100.0)
        & (ev.saturated_fraction == 0)
        & ~ev.diverged
    )
    assert np.array_equal(ok, ev.meets_spec)
    assert 0 < ok.sum() < 30  # the nominal-tuned MPC fails some plants (report: 36.5 % of 1000 pass)


def test_load_pid_design_reads_a_robust_result(tmp_path):
    path = tmp_path / "result.json"
    gains = {"kp": [80, 70, 60], "ki": [1, 2, 3], "kd": [12, 11, 10]}
    path.write_text(json.dumps({"gains": gains, "design": {"friction_fraction": 0.25, "integrator_limit": 0.2}}))
    d = load_pid_design(path)
    assert d["friction_fraction"] == 0.25 and d["integrator_limit"] == 0.2
    c = pid_from_design(d)
    assert c.integrator_limit == 0.2 and c.kp == (80.0, 70.0, 60.0)
    assert c.model.params.viscous == ArmParams().viscous * 0.25
    assert c.model.params.coulomb == ArmParams().coulomb
    path.write_text(json.dumps({"gains": gains}))  # a nominal result: no design
    c = pid_from_design(load_pid_design(path))
    assert c.model is None and math.isinf(c.integrator_limit)
    path.write_text(json.dumps({"gains": gains, "design": {"friction_fraction": "a lot"}}))
    with pytest.raises(ValueError, match=r"design\.friction_fraction"):
        load_pid_design(path)


# --------------------------------------------------------------------------- robust tuning


def _config(**kw):
    from arm3dof.tuning.pid import TunePIDConfig

    return TunePIDConfig(population=4, generations=1, plants=5, **kw)


def test_robust_objective_uses_common_random_numbers_and_penalises_failures():
    from arm3dof.tuning.pid import RobustPIDObjective

    cfg = _config(friction_bounds=(0.0, 1.0), clamp_bounds=(0.01, 1.0))
    obj = RobustPIDObjective(cfg, chunk_size=3)
    genes = np.array([[60, 60, 60, 0, 0, 0, 10, 10, 10, 1.0, 1.0], [60, 60, 60, 0, 0, 0, 10, 10, 10, 0.2, 1.0]])
    first = obj(genes)
    assert np.array_equal(first, obj(genes[::-1])[::-1])  # the same plants and noise every call
    o = obj.plant_outcomes(genes)
    c = obj.plant_costs(o)
    assert np.allclose(c.mean(axis=1), first)
    assert np.all(c[~o["meets_spec"]] >= obj.baseline)  # every failing plant pays C0
    assert np.all(c[o["meets_spec"]] < obj.baseline)
    # cvar: the worst 10 % of 5 plants is the single worst
    cvar = RobustPIDObjective(_config(robust_objective="cvar", friction_bounds=(0.0, 1.0), clamp_bounds=(0.01, 1.0)))
    assert np.array_equal(cvar(genes), c.max(axis=1))
    passing = RobustPIDObjective(_config(robust_objective="pass", friction_bounds=(0.0, 1.0), clamp_bounds=(0.01, 1)))
    p = passing(genes)
    assert np.array_equal(np.floor(p), (~o["meets_spec"]).sum(axis=1))


def test_the_robust_objective_scores_constrained_mpc_candidates_in_one_batch():
    # the same machinery as PID's (common plants and noise, the same costs) takes cmpc designs: a batch of
    # candidates of one compiled law, each scored as it scores alone
    from arm3dof.control import ConstrainedMPC
    from arm3dof.tuning.pid import RobustPIDObjective

    obj = RobustPIDObjective(_config(), chunk_size=3)
    designs = [ConstrainedMPC(), ConstrainedMPC(position_weight=0.2, observer_gain=0.0)]
    both = obj.plant_costs(obj.outcomes_of(designs))
    for i, d in enumerate(designs):
        assert np.array_equal(both[i], obj.plant_costs(obj.outcomes_of([d]))[0])
    assert not np.array_equal(both[0], both[1])


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"friction_bounds": (0.0, 1.5)}, r"friction fraction bounds must lie in \[0, 1\]"),
        ({"clamp_bounds": (0.0, 1.0)}, "integrator clamp bounds must be positive"),
        ({"robust_objective": "median"}, "unknown robust objective"),
        ({"disturbance": "both"}, "spec v1's experiment"),
        ({"horizon": 5.0}, "horizon is spec v1's 10 s"),
        ({"mass_spread": 1.2}, "mass_spread"),
    ],
)
def test_robust_config_rejects_bad_input(kw, match):
    with pytest.raises(ValueError, match=match):
        _config(**kw)


def test_nominal_config_document_is_unchanged():
    """A nominal run's result.json config has no robust keys (so the committed tune-pid report stays)."""
    from arm3dof.tuning.pid import TunePIDConfig

    doc = TunePIDConfig().to_dict()
    assert "plants" not in doc and "friction_bounds" not in doc and len(doc["genes"]) == 9
    assert len(TunePIDConfig(clamp_bounds=(0.1, 1)).to_dict()["genes"]) == 10


def test_tune_pid_plants_end_to_end_and_its_result_is_accepted(tmp_path, capsys):
    from arm3dof.commands.robustness import main as robustness
    from arm3dof.commands.simulate import main as simulate
    from arm3dof.commands.tune_pid import main as tune_pid

    out = tmp_path / "tuned"
    argv = ["--plants", "4", "--population", "4", "--generations", "1", "--friction-bounds", "0", "1"]
    argv += ["--clamp-bounds", "0.01", "1", "--bounds", "0", "100", "0", "5", "0", "20", "--quiet", "--out", str(out)]
    assert tune_pid(argv) == 0
    doc = json.loads((out / "result.json").read_text())
    assert doc["command"].startswith("tune-pid --plants 4")
    assert doc["config"]["genes"][-2:] == ["friction_fraction", "integrator_limit"]
    assert 0 <= doc["design"]["friction_fraction"] <= 1 and 0.01 <= doc["design"]["integrator_limit"] <= 1
    assert doc["robust"]["plants"] == 4 and doc["robust"]["objective"] == "mean"
    # the fitness is the objective's: the mean per-plant cost on the tuning plants
    assert doc["fitness"] == pytest.approx(doc["robust"]["tuning_mean_cost"], rel=1e-12)
    capsys.readouterr()
    assert robustness(["--controller", "pid", "--gains", str(out / "result.json"), "--plants", "3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == COMMAND_KEYS and summary["n_plants"] == 3
    assert simulate(["--controller", "pid", "--gains", str(out / "result.json"), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["run"]["controller"]["integrator_limit"] == doc["design"]["integrator_limit"]
    # and the design really is the one evaluated: the same numbers through the library
    ev = evaluate_over_plants(pid_from_design(load_pid_design(out / "result.json")), 3, 2022)
    assert summary["iae"]["max"] == float(ev.iae.max())


def test_robustness_command_writes_json_csv_and_cdfs(tmp_path, capsys):
    from arm3dof.commands.robustness import main

    out = tmp_path / "r"
    assert main(["--controller", "mpc", "--omega0", "7.5", "--plants", "6", "--seed", "4", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    doc = json.loads((out / "robustness.json").read_text())
    assert set(doc) == COMMAND_KEYS and doc["seed"] == 4
    # the exact interval of k of 6 plants, in the file and on the line
    k = round(doc["pass_rate"] * 6)
    low, high = pass_rate_interval(k, 6)
    assert doc["pass_rate_ci"] == [low, high] and low <= doc["pass_rate"] <= high
    assert f"meets spec v1 on {100 * k / 6:.1f} % (95 % CI {100 * low:.1f}-{100 * high:.1f} %) of 6 plants" in text
    lines = (out / "plants.csv").read_text().splitlines()
    assert len(lines) == 7 and lines[0].startswith("plant,iae,")
    assert (out / "cdf.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "argv",
    [
        ["--plants", "0"],
        ["--plants", "-3"],
        ["--mass-spread", "1"],
        ["--friction-spread", "-0.1"],
        ["--mass-spread", "nan"],
        ["--ray-address", "127.0.0.1:6379"],  # without --backend ray
        ["--backend", "ray", "--ray-address", "no-port"],
        ["--backend", "ray", "--ray-address", "127.0.0.1:1"],  # nothing listens there
        ["--controller", "mpc", "--kp", "3"],
        ["--controller", "rl"],
        ["--controller", "pid", "--gains", "missing.json"],
    ],
)
def test_robustness_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, argv):
    from arm3dof.commands.robustness import main

    out = tmp_path / "never"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("arm3dof robustness") and "\n" not in err
    assert not out.exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["--plants", "0"],
        ["--plants", "5", "--friction-bounds", "0", "2"],
        ["--plants", "5", "--mass-spread", "1.5"],
        ["--plant-seed", "3"],  # needs --plants
        ["--plants", "5", "--disturbance", "both"],
        ["--backend", "ray"],  # needs --plants
        ["--plants", "5", "--backend", "ray", "--ray-address", "127.0.0.1:1"],
    ],
)
def test_tune_pid_robust_bad_input_exits_2(tmp_path, capsys, argv):
    from arm3dof.commands.tune_pid import main

    out = tmp_path / "never"
    assert main([*argv, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tune-pid") and "\n" not in err
    assert not out.exists()


def test_robust_tuning_section_evaluates_the_shipped_design(tmp_path):
    from arm3dof.reports.robust_tuning import HELD_OUT_SEED, build_robust_tuning

    shipped = tmp_path / "shipped"
    shipped.mkdir()
    gains = {"kp": [60, 60, 60], "ki": [0, 0, 0], "kd": [10, 10, 10]}
    design = {"friction_fraction": 0.5, "integrator_limit": None}
    (shipped / "result.json").write_text(json.dumps({"gains": gains, "design": design, "command": "tune-pid ..."}))
    res = build_robust_tuning(tmp_path / "out", shipped, {"MPC (omega0 = 7.5)": MPCController(7.5)}, n_plants=4)
    robust = res["held_out"]["robust GA (tune-pid --plants)"]
    assert set(robust) == SUMMARY_KEYS and robust["seed"] == HELD_OUT_SEED
    expected = evaluate_over_plants(pid_from_design({**gains, "friction_fraction": 0.5}), 4, HELD_OUT_SEED)
    assert robust["iae"]["max"] == float(expected.iae.max())
    assert "robust GA (tune-pid --plants)" in res["nominal_step"] and "MPC (omega0 = 7.5)" not in res["nominal_step"]
    assert "tune-pid ..." in (tmp_path / "out" / "README.md").read_text()


def test_constrained_mpc_runs_plant_by_plant():
    from arm3dof.control import ConstrainedMPC

    ev = evaluate_over_plants(ConstrainedMPC(), 2, 3)
    assert ev.meets_spec.dtype == bool and ev.meets_spec.shape == (2,)
    assert np.all(ev.peak_torque <= 40.0) and np.all(ev.saturated_fraction == 0)  # the QP keeps |tau| <= limit
    assert np.all(np.isfinite(ev.iae)) and np.all(ev.iae > 0)


def test_a_rigid_body_nominal_model_is_kept_over_plants():
    # the chunks carry the nominal model's kind, not only its parameters
    from arm3dof.model import RigidBodyModel

    ctrl = MPCController(7.5, 0.74, model=RigidBodyModel())
    sample = draw_plants(3, 8)
    ev = evaluate_over_plants(ctrl, 3, 8, sample=sample)
    direct = simulate_batch([ctrl] * 3, plant=sample.plants, seconds=10.0, disturbance_tables=sample.tables)
    assert np.array_equal(ev.iae, direct.iae)
    thesis = evaluate_over_plants(MPCController(7.5, 0.74, model=ThesisModel()), 3, 8, sample=sample)
    assert not np.array_equal(ev.iae, thesis.iae)


def test_perturbed_start_over_plants_matches_a_direct_batch():
    sample = draw_plants(4, 9)
    q0 = np.random.default_rng(1).normal(0.0, 1e-3, size=(4, 3))
    ctrl = MPCController(7.5, 0.74, model=ThesisModel())
    ev = evaluate_over_plants(ctrl, 4, 9, sample=sample, q0=q0)
    direct = simulate_batch([ctrl] * 4, plant=sample.plants, seconds=10.0, disturbance_tables=sample.tables, q0=q0)
    assert np.array_equal(ev.iae, direct.iae)
    with pytest.raises(ValueError, match="q0 must be finite with shape"):
        evaluate_over_plants(ctrl, 4, 9, sample=sample, q0=np.zeros((3, 3)))
