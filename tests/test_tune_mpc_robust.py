"""``arm3dof tune-mpc --plants N``: robust tuning of the analytic MPC law and of the constrained MPC (issue 30).

End-to-end runs on tiny budgets, the result document's shape, the objective's common random
numbers (the same plants as ``tune-pid --plants`` for the same plant seed), the torque clause,
:func:`arm3dof.tuning.mpc.controller_from_design` both ways, and bad input (exit 2, one line,
nothing written).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from arm3dof.commands import tune_mpc
from arm3dof.control import ConstrainedMPC, MPCController
from arm3dof.model import ThesisModel
from arm3dof.tuning import mpc as tm
from arm3dof.tuning.pid import RobustPIDObjective, TunePIDConfig

RESULT_KEYS = {
    "controller",
    "design",
    "fitness",
    "history",
    "config",
    "seed",
    "robust",
    "timing",
    "versions",
    "command",
}
MPC_DESIGN = {"omega0", "xi", "friction_fraction"}
CMPC_DESIGN = {
    "position_weight",
    "velocity_weight",
    "move_weight",
    "observer_gain",
    "friction_fraction",
    "horizon",
    "control_period",
}
TINY = ["--plants", "3", "--population", "4", "--generations", "1", "--workers", "1", "--quiet"]


@pytest.fixture(scope="module")
def mpc_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("robust") / "mpc"
    rc = tune_mpc.main([*TINY, "--out", str(out)])
    return rc, out, json.loads((out / "result.json").read_text())


@pytest.fixture(scope="module")
def cmpc_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("robust") / "cmpc"
    rc = tune_mpc.main(["--controller", "cmpc", *TINY, "--horizon-steps", "10", "--control-period", "0.02"]
                       + ["--out", str(out)])  # fmt: skip
    return rc, out, json.loads((out / "result.json").read_text())


def _check_document(doc, controller, design_keys):
    assert set(doc) == RESULT_KEYS
    assert doc["controller"] == controller
    assert set(doc["design"]) == design_keys
    assert doc["seed"] == 0 == doc["config"]["seed"]
    assert len(doc["history"]["best"]) == len(doc["history"]["mean"]) == 2  # generation 0 and 1
    assert doc["fitness"] == doc["history"]["best"][-1] <= doc["history"]["best"][0]  # the elite survives
    assert doc["robust"]["plants"] == 3 and doc["robust"]["plant_seed"] == 1
    assert doc["robust"]["tuning_mean_cost"] == doc["fitness"]  # mean objective: the cost is the plants' mean
    t = doc["timing"]
    assert {"simulations", "ga_seconds", "total_seconds", "workers", "backend"} <= set(t)
    assert t["workers"] == 1 and t["backend"] == {"backend": "local"}
    # 4 candidates x 3 plants in generation 0, then the offspring pygad has no fitness for
    assert 12 <= t["simulations"] <= 2 * 4 * 3 and t["simulations"] % 3 == 0
    assert doc["command"].startswith("tune-mpc ") and "--plants 3" in doc["command"]


def test_mpc_run_writes_the_result_set(mpc_run):
    rc, out, doc = mpc_run
    assert rc == 0
    assert {p.name for p in out.iterdir()} == set(tm.ROBUST_OUTPUT_FILES)
    _check_document(doc, "mpc", MPC_DESIGN)
    d = doc["design"]
    lo, hi = tm.DEFAULT_BOUNDS["mpc"]["omega0"]
    assert len(d["omega0"]) == 3 and all(lo <= w <= hi for w in d["omega0"])
    assert tm.DEFAULT_BOUNDS["mpc"]["xi"][0] <= d["xi"] and 0.0 <= d["friction_fraction"] <= 1.0
    assert doc["config"]["genes"] == ["omega0_1", "omega0_2", "omega0_3", "xi", "friction_fraction"]
    assert "![fitness per generation](fitness.png)" in (out / "report.md").read_text()


def test_cmpc_run_writes_the_result_set(cmpc_run):
    rc, out, doc = cmpc_run
    assert rc == 0
    assert {p.name for p in out.iterdir()} == set(tm.ROBUST_OUTPUT_FILES)
    _check_document(doc, "cmpc", CMPC_DESIGN)
    d = doc["design"]
    assert (d["horizon"], d["control_period"]) == (10, 0.02)
    for w in ("position_weight", "velocity_weight", "move_weight"):
        lo, hi = tm.DEFAULT_BOUNDS["cmpc"][w]
        assert len(d[w]) == 3 and all(lo * (1 - 1e-12) <= v <= hi * (1 + 1e-12) for v in d[w])
    assert len(doc["config"]["genes"]) == 11


def test_the_same_options_give_the_same_result(mpc_run, tmp_path):
    _, _, first = mpc_run
    assert tune_mpc.main([*TINY, "--out", str(tmp_path / "again")]) == 0
    again = json.loads((tmp_path / "again" / "result.json").read_text())
    for doc in (first, again):
        doc.pop("timing")
        doc.pop("command")  # the --out differs
    assert again == first


# --------------------------------------------------------------------------- the objective


def _mpc_config(**kw):
    return tm.RobustMPCConfig(plants=4, population=4, generations=1, **kw)


def test_the_objective_gives_identical_costs_for_identical_candidates():
    cfg = _mpc_config()
    genes = np.array([[9.0, 12.0, 14.0, 0.8, 0.6], [6.0, 7.0, 8.0, 1.1, 1.0], [9.0, 12.0, 14.0, 0.8, 0.6]])
    first = tm.RobustMPCObjective(cfg)(genes)
    again = tm.RobustMPCObjective(cfg)(genes[::-1])  # a new objective, the same plant seed, another order
    assert first[0] == first[2]
    assert np.array_equal(first, again[::-1])
    assert first[0] != first[1]
    other = tm.RobustMPCObjective(_mpc_config(plant_seed=2))(genes)
    assert not np.array_equal(first, other)  # another plant seed, other plants


def test_the_plants_and_costs_are_tune_pids_for_the_same_plant_seed():
    cfg = _mpc_config()
    mpc_obj = tm.RobustMPCObjective(cfg)
    pid_obj = RobustPIDObjective(TunePIDConfig(plants=4, plant_seed=1, population=4, generations=1))
    assert np.array_equal(mpc_obj.draws, pid_obj.draws)
    ctrl = MPCController((9.0, 12.0, 14.0), 0.8, model=ThesisModel())
    assert mpc_obj.controller_summary(ctrl) == pid_obj.controller_summary(ctrl)
    genes = np.array([[9.0, 12.0, 14.0, 0.8, 1.0]])  # friction fraction 1: the nominal model as it is
    assert mpc_obj(genes)[0] == pid_obj.controller_summary(ctrl)["cost"]


def test_a_candidate_that_saturates_fails_every_plant_it_saturates_on():
    cfg = _mpc_config()
    obj = tm.RobustMPCObjective(cfg)
    # the second: below the torque edge, and cancelling half the viscous friction (cancelling all of it makes
    # the loop's damping negative on the plants with less friction than nominal, which then run away and saturate)
    o = obj.plant_outcomes(np.array([[30.0, 30.0, 30.0, 0.74, 1.0], [8.0, 8.0, 8.0, 0.74, 0.5]]))
    assert np.all(o["saturated_fraction"][0] > 0)  # omega0 = 30 asks for far more than 40 N m on the step
    assert not o["meets_spec"][0].any()
    costs = obj.plant_costs(o)
    assert np.all(costs[0] >= obj.baseline)  # each saturating plant costs C0 on top of its IAE
    assert np.all(o["saturated_fraction"][1] == 0) and o["meets_spec"][1].all()
    assert np.all(costs[1] < obj.baseline)


# --------------------------------------------------------------------------- the design document


def test_controller_from_design_round_trips_mpc(mpc_run):
    _, _, doc = mpc_run
    cfg = tm.RobustMPCConfig(plants=3)
    ctrl = tm.controller_from_design(doc)
    assert isinstance(ctrl, MPCController)
    assert list(ctrl.omega0) == doc["design"]["omega0"] and ctrl.xi == doc["design"]["xi"]
    assert ctrl.model.params.viscous == pytest.approx(ThesisModel().params.viscous * doc["design"]["friction_fraction"])
    genes = [*doc["design"]["omega0"], doc["design"]["xi"], doc["design"]["friction_fraction"]]
    (again,) = tm.RobustMPCObjective(cfg).controllers(np.array([genes]))
    assert np.array_equal(ctrl.kernel_law()[1], again.kernel_law()[1])
    assert np.array_equal(ctrl.model.params.to_array(), again.model.params.to_array())
    assert tm.design_of(cfg, genes) == doc["design"]


def test_controller_from_design_round_trips_cmpc(cmpc_run):
    _, _, doc = cmpc_run
    ctrl = tm.controller_from_design(doc)
    assert isinstance(ctrl, ConstrainedMPC)
    d = doc["design"]
    assert (ctrl.horizon, ctrl.control_period, ctrl.observer_gain) == (
        d["horizon"],
        d["control_period"],
        d["observer_gain"],
    )
    for w in ("position_weight", "velocity_weight", "move_weight"):
        assert getattr(ctrl, w).tolist() == d[w]
    assert ctrl.model.params.viscous == pytest.approx(ThesisModel().params.viscous * d["friction_fraction"])
    twin = ConstrainedMPC(d["horizon"], d["control_period"], model=ctrl.model, position_weight=d["position_weight"],
                          velocity_weight=d["velocity_weight"], move_weight=d["move_weight"],
                          observer_gain=d["observer_gain"])  # fmt: skip
    assert np.array_equal(ctrl.kernel_law()[1], twin.kernel_law()[1])


_MPC = {"controller": "mpc", "design": {"omega0": [9.0, 12.0, 14.0], "xi": 0.8, "friction_fraction": 0.5}}


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"controller": "pid"}, "controller must be one of mpc, cmpc"),
        ({"design": None}, "'design' must be an object"),
        ({"design": {"omega0": [9.0, 12.0], "xi": 0.8, "friction_fraction": 0.5}}, "design.omega0 takes three"),
        ({"design": {"omega0": ["9", 12.0, 14.0], "xi": 0.8, "friction_fraction": 0.5}}, "design.omega0"),
        ({"design": {"omega0": [9.0, 12.0, 14.0], "xi": True, "friction_fraction": 0.5}}, "design.xi"),
        ({"design": {"omega0": [9.0, 12.0, 14.0], "xi": 0.5, "friction_fraction": 0.5}}, "design.xi"),
        ({"design": {"omega0": [9.0, 12.0, 14.0], "xi": 0.8, "friction_fraction": 1.5}}, "design.friction_fraction"),
        ({"design": {"omega0": [9.0, 12.0, 14.0], "xi": 0.8}}, "design.friction_fraction"),
        ({"controller": "cmpc"}, "design.position_weight"),
    ],
)
def test_controller_from_design_names_the_file_and_key(change, match):
    doc = {**_MPC, **change}
    with pytest.raises(ValueError, match=match) as info:
        tm.controller_from_design(doc, source="runs/x/result.json")
    assert "'runs/x/result.json'" in str(info.value)


def test_controller_from_design_checks_cmpc_sizes(cmpc_run):
    _, _, doc = cmpc_run
    for key, value in (("horizon", 0), ("horizon", 2.5), ("control_period", -0.01), ("observer_gain", 2.0)):
        bad = {**doc, "design": {**doc["design"], key: value}}
        with pytest.raises(ValueError, match=f"design.{key}"):
            tm.controller_from_design(bad, source="f.json")


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--plants", "0"], "--plants"),
        (["--plants", "-3"], "--plants"),
        (["--plants", "3", "--mass-spread", "1"], "--mass-spread"),
        (["--plants", "3", "--friction-spread", "-0.1"], "--friction-spread"),
        (["--plants", "3", "--controller", "pid"], "unknown controller 'pid'"),
        (["--controller", "rl"], "unknown controller 'rl'"),
        (["--controller", "cmpc"], "--controller cmpc needs --plants N"),
        (["--population", "8"], "--population needs --plants N"),
        (["--plants", "3", "--omega-bounds", "5", "1"], "--omega-bounds"),
        (["--plants", "3", "--omega-bounds", "0", "10"], "--omega-bounds"),
        (["--plants", "3", "--xi-bounds", "0.5", "1"], "--xi-bounds"),
        (["--plants", "3", "--friction-bounds", "0", "2"], "--friction-bounds"),
        (["--plants", "3", "--controller", "cmpc", "--omega-bounds", "1", "5"], "--omega-bounds"),
        (["--plants", "3", "--controller", "cmpc", "--velocity-weight-bounds", "0", "1"], "--velocity-weight-bounds"),
        (["--plants", "3", "--controller", "cmpc", "--observer-bounds", "0", "1.5"], "--observer-bounds"),
        (["--plants", "3", "--controller", "cmpc", "--control-period", "0.0105"], "--control-period"),
        (["--plants", "3", "--controller", "cmpc", "--horizon-steps", "501"], "--horizon-steps"),
        (["--plants", "3", "--horizon-steps", "10"], "apply to --controller cmpc"),
        (["--plants", "3", "--xi", "0.8"], "--xi applies to the edge search"),
        (["--plants", "3", "--ray-address", "localhost:1"], "--ray-address needs --backend ray"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, args, match):
    out = tmp_path / "out"
    assert tune_mpc.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err, err
    assert not out.exists()
