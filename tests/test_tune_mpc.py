"""``arm3dof tune-mpc``: the omega0 edge under the torque bound, Table 4.1, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import arm3dof
from arm3dof.cli import main as cli_main
from arm3dof.commands import tune_mpc
from arm3dof.control import MPCController, PIDController
from arm3dof.tuning import mpc as tm

RESULT_KEYS = {"omega0", "xi", "p", "w", "alpha", "beta", "budget", "sweep", "metrics", "config", "versions"}
SWEEP_KEYS = {"omega0", "alpha", "beta", "p", "w", "tau_min", "tau_max"}


def _run(tmp_path, name, *args):
    out = tmp_path / name
    rc = tune_mpc.main([*args, "--out", str(out)])
    return rc, out


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune-mpc") / "limit"
    rc = cli_main(["tune-mpc", "--out", str(out)])  # through the dispatcher
    return rc, out, json.loads((out / "result.json").read_text())


@pytest.fixture(scope="module")
def pidga_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune-mpc") / "pidga"
    rc = tune_mpc.main(["--budget", "pidga", "--out", str(out)])
    return rc, out, json.loads((out / "result.json").read_text())


def _batch(omegas, **kw):
    return arm3dof.simulate_batch([MPCController(o, 0.74) for o in omegas], seconds=5.0, dt=1e-3, **kw)


# --------------------------------------------------------------------------- the edge


def test_default_is_the_largest_omega0_under_40_nm(default_run):
    rc, out, doc = default_run
    assert rc == 0
    assert set(doc) == RESULT_KEYS | {"online_constraint"}  # the thesis experiment: cmpc beside the edge law
    assert {p.name for p in out.iterdir()} == {"result.json", "report.md", "peak_torque.png"}
    assert 9.9 < doc["omega0"] < 10.2  # our result: the 40 N m limit alone allows about 10 rad/s
    assert doc["budget"] == [40.0, 40.0, 40.0]
    par = arm3dof.mpc_parameters(doc["omega0"], 0.74)
    assert (doc["p"], doc["w"], doc["alpha"], doc["beta"]) == (par.p, par.w, par.alpha, par.beta)
    assert doc["metrics"]["search"]["status"] == "ok"
    assert len(doc["metrics"]["joints"]) == 3
    assert doc["metrics"]["saturated_fraction"] == 0.0


def test_default_edge_really_is_the_edge(default_run):
    _, _, doc = default_run
    om = doc["omega0"]
    at, above = _batch([om, om + 0.01]).tau_peak_abs, _batch([om + 0.01])
    assert np.all(at[0] <= 40.0)
    assert _batch([om]).saturated_fraction[0] == 0.0
    # applied torque is clipped at the limit, so "above the bound" shows in the command
    assert above.saturated_fraction[0] > 0.0
    cmd = arm3dof.simulate(MPCController(om + 0.01, 0.74)).tau_command
    assert np.max(np.abs(cmd)) > 40.0
    assert doc["metrics"]["search"]["upper"] - om <= 1e-3 + 1e-12


def test_pidga_budget_lands_near_7_5_and_is_the_edge(pidga_run):
    rc, out, doc = pidga_run
    assert rc == 0
    budget = arm3dof.simulate_batch([PIDController()], seconds=5.0).tau_peak_abs[0]
    np.testing.assert_array_equal(doc["budget"], budget)
    om = doc["omega0"]
    assert abs(om - 7.5) < 0.25
    peaks = _batch([om, om + 0.01]).tau_peak_abs
    assert np.all(peaks[0] <= budget)
    assert np.any(peaks[1] > budget)
    report = (out / "report.md").read_text()
    assert f"omega0 = {om:.3f} rad/s" in report
    assert "differs from 7.5 because" in report
    assert "joint 2's start torque" in report  # the binding torque, and why the edge sits above 7.5
    assert "peak_torque.png" in report


def test_sweep_rows_have_table_4_1_columns(default_run):
    _, _, doc = default_run
    grid = [r["omega0"] for r in doc["sweep"]]
    assert {1.0, 4.0, 7.0, 7.5, 10.0} <= set(grid)
    for row in doc["sweep"]:
        assert set(row) == SWEEP_KEYS
        assert row["alpha"] == pytest.approx(row["omega0"] ** 2)
        assert row["beta"] == pytest.approx(2 * 0.74 * row["omega0"])
    row = doc["sweep"][grid.index(7.5)]
    assert row["w"] == pytest.approx(5.6329e-4, rel=1e-4)
    batch = _batch([7.5])
    assert row["tau_min"] == batch.tau_min[0].tolist()
    assert row["tau_max"] == batch.tau_max[0].tolist()


def test_run_is_deterministic(tmp_path, pidga_run):
    _, first, _ = pidga_run
    rc, again = _run(tmp_path, "again", "--budget", "pidga")
    assert rc == 0
    for name in ("result.json", "report.md", "peak_torque.png"):
        assert (again / name).read_bytes() == (first / name).read_bytes(), name


def test_json_flag_prints_the_result(tmp_path, capsys):
    rc, out = _run(tmp_path, "j", "--json", "--grid", "7", "7.5", "10", "11", "--horizon", "2")
    assert rc == 0
    assert json.loads(capsys.readouterr().out) == json.loads((out / "result.json").read_text())


# --------------------------------------------------------------------------- the search itself


def _fake(fn):
    """peaks(omegas) from a ratio function: joint 1 = 40 fn(omega0), others small."""

    def peaks(om):
        om = np.asarray(om)
        return np.column_stack([40.0 * fn(om), np.ones_like(om), np.ones_like(om)]), np.zeros(len(om), bool)

    return peaks


def test_find_edge_resolves_a_monotone_crossing():
    edge = 10.01234
    res = tm.find_edge(_fake(lambda w: (w / edge) ** 2), [40.0] * 3, [1, 4, 7, 12])
    assert res.status == "ok"
    assert res.omega0 <= edge < res.omega0 + 1e-3
    assert res.upper - res.omega0 <= 1e-3 + 1e-12
    assert res.binding_joint == 1


def test_find_edge_extends_an_all_feasible_grid():
    res = tm.find_edge(_fake(lambda w: (w / 30.0) ** 2), [40.0] * 3, [1, 2])
    assert res.status == "ok"
    assert res.omega0 <= 30.0 < res.omega0 + 1e-3


def test_find_edge_reports_a_dip_inside_the_bracket():
    # rises, dips between 8.5 and 9, crosses 1 at 10: one crossing, but g is not monotone
    def ratio(w):
        return w / 10.0 - 0.2 * np.clip((w - 8.5) / 0.5, 0, 1) + 0.2 * np.clip((w - 9.0) / 0.5, 0, 1)

    res = tm.find_edge(_fake(ratio), [40.0] * 3, [8.0, 12.0])
    assert res.status == "non-monotonic"
    assert res.omega0 is None
    assert "not monotonic" in res.message


def test_find_edge_warns_when_small_omega0_also_exceeds_the_bound():
    # over the bound below 2 (a disturbance or gravity can need torque at small omega0),
    # within it from 2 up to the edge at 7: the upper edge is the answer, with a note
    res = tm.find_edge(_fake(lambda w: np.where(w < 2, 1.5, w / 7.0)), [40.0] * 3, [1, 5, 6, 8])
    assert res.status == "ok"
    assert res.omega0 <= 7.0 < res.omega0 + 1e-3
    assert len(res.warnings) == 1 and "omega0 = 1 rad/s" in res.warnings[0]


def test_find_edge_infeasible_and_unbounded():
    assert tm.find_edge(_fake(lambda w: 2 + 0 * w), [40.0] * 3, [1.0]).status == "infeasible"
    assert tm.find_edge(_fake(lambda w: 0 * w), [40.0] * 3, [1.0]).status == "unbounded"


def test_non_monotonic_peak_torque_exits_1_without_an_edge(tmp_path, monkeypatch, capsys):
    # a peak torque that dips inside the bracket: the command reports it and returns no edge
    def fake_sweep(omegas, config):
        om = np.asarray(sorted({float(o) for o in omegas}))
        peak = 40.0 * (om / 10.0 - 0.2 * ((om > 8.5) & (om < 9.5)))
        tau_max = np.column_stack([peak, np.ones_like(om), np.ones_like(om)])
        return tm.Sweep(om, -tau_max / 2, tau_max, np.zeros(len(om)), np.zeros(len(om), bool))

    monkeypatch.setattr(tm, "run_sweep", fake_sweep)
    rc, out = _run(tmp_path, "nm", "--grid", "1", "8", "12")
    assert rc == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "not monotonic" in err
    doc = json.loads((out / "result.json").read_text())
    assert set(doc) == RESULT_KEYS
    assert doc["omega0"] is None and doc["p"] is None
    assert doc["metrics"]["search"]["status"] == "non-monotonic"
    assert "not monotonic" in (out / "report.md").read_text()


# --------------------------------------------------------------------------- Table 4.1


@pytest.fixture(scope="module")
def table41():
    return tm.table_4_1_comparison()


def _sig4(a, b):
    return abs(a - b) <= 0.5 * 10.0 ** (math.floor(math.log10(abs(b))) - 3)


def test_table_4_1_all_30_extremes_computed(table41):
    assert len(table41) == 30
    keys = {(e["omega0"], e["joint"], e["extreme"]) for e in table41}
    assert keys == {(o, j, x) for o in (1.0, 4.0, 7.0, 7.5, 10.0) for j in (1, 2, 3) for x in ("min", "max")}
    for e in table41:
        assert (
            math.isfinite(e["computed"])
            and e["printed"] == tm.TABLE_4_1[e["omega0"]][e["joint"] - 1][("min", "max").index(e["extreme"])]
        )
        if abs(e["rel_diff"]) > 0.03:
            assert e["reason"], e
        else:
            assert e["reason"] == ""


def test_table_4_1_start_torques_match_to_4_digits(table41):
    t0 = [e for e in table41 if e["where"] == "t=0"]
    # tau3 max in every row and tau2 max at 1 rad/s are the start torque itself
    assert {(e["omega0"], e["joint"], e["extreme"]) for e in t0} >= {(o, 3, "max") for o in (1, 4, 7, 7.5, 10)}
    for e in t0:
        assert e["time"] == 0.0
        assert e["computed"] == pytest.approx(e["exact"], abs=1e-9)  # tau(0) = M(0) chi(0) + G(0)
        assert _sig4(e["computed"], e["printed"]), e


def test_table_4_1_right_limit_explains_tau2_min(table41):
    # the thesis's tau2 min for omega0 >= 7 is tau2(0+): the Coulomb term -0.04 N m switches on
    for o in (7.0, 7.5, 10.0):
        (e,) = [e for e in table41 if (e["omega0"], e["joint"], e["extreme"]) == (o, 2, "min")]
        assert e["where"] == "t=0+"
        assert e["exact"] == pytest.approx(e["tau_start"] - 0.04)
        assert _sig4(e["exact"], e["printed"]), e


def test_format_table_4_1(table41):
    text = tm.format_table_4_1(table41)
    assert len([ln for ln in text.splitlines() if ln.startswith("| ") and ln[2].isdigit()]) == 30


def test_report_has_the_side_by_side_table(default_run):
    _, out, _ = default_run
    report = (out / "report.md").read_text()
    assert "Table 4.1" in report and "22.909" in report
    assert "joint 1's start torque" in report
    # issue 15: "about 10 rad/s" is our result; the thesis chose 7.5 as "bounded by PIDGA output"
    assert (
        "'About 10 rad/s' is this project's result, not the thesis's" in report and "bounded by PIDGA output" in report
    )
    assert (out / "peak_torque.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- bad input


def _bad_file(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--xi", "0.7"], "xi"),
        (["--xi", "nan"], "xi"),
        (["--xi", "abc"], "xi"),
        (["--torque-limit", "0"], "torque-limit"),
        (["--torque-limit", "-5"], "torque-limit"),
        (["--budget", "no/such/file.json"], "budget"),
        (["--grid", "0"], "positive"),
        (["--grid", "4", "abc"], "not a number"),
        (["--grid", "2,-1"], "positive"),
        (["--grid=-3"], "positive"),
        (["--model", "foo"], "model"),
        (["--reference", "foo"], "reference"),
        (["--disturbance", "foo"], "disturbance"),
        (["--horizon", "0"], "horizon"),
        (["--dt", "0"], "dt"),
        (["--dt", "0.01", "--horizon", "0.001"], "horizon"),
        (["--seed", "-1"], "seed"),
        (["--frobnicate"], "unrecognized"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_file(tmp_path, capsys, args, match):
    out = tmp_path / "out"
    assert tune_mpc.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and match in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{not json", "not valid JSON"),
        ('{"gains": {"kp": [1, 2], "ki": [0, 0, 0], "kd": [1, 1, 1]}}', "three values"),
        ('{"gains": {"kp": [1, 2, 3], "ki": [0, 0, 0]}}', "kd"),
        ('{"gains": {"kp": [1, -2, 3], "ki": [0, 0, 0], "kd": [1, 1, 1]}}', "non-negative"),
    ],
)
def test_bad_budget_file_exits_2(tmp_path, capsys, text, match):
    out = tmp_path / "out"
    path = _bad_file(tmp_path, "gains.json", text)
    assert tune_mpc.main(["--budget", path, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and match in err, err
    assert not out.exists()


def test_out_that_is_a_file_exits_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert tune_mpc.main(["--out", str(f)]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert f.read_text() == "x"


def test_budget_file_uses_its_gains(tmp_path):
    gains = {"kp": [40.0, 40.0, 40.0], "ki": [0.0, 0.0, 0.0], "kd": [8.0, 8.0, 8.0]}
    path = _bad_file(tmp_path, "result.json", json.dumps({"gains": gains}))
    rc, out = _run(tmp_path, "file", "--budget", path, "--grid", "4", "7", "8")
    assert rc == 0
    doc = json.loads((out / "result.json").read_text())
    budget = arm3dof.simulate_batch([PIDController(**gains)], seconds=5.0).tau_peak_abs[0]
    np.testing.assert_array_equal(doc["budget"], budget)
    assert doc["config"]["budget_gains"] == gains
    om = doc["omega0"]
    peaks = _batch([om, om + 0.01]).tau_peak_abs
    assert np.all(peaks[0] <= budget) and np.any(peaks[1] > budget)


def test_online_constraint_buys_speed_and_offset_freedom(default_run):
    """Issue 14's acceptance beside the edge law: same 40 N m, faster rise, no offset under a 20 % mass error."""
    _, out, doc = default_run
    c = doc["online_constraint"]
    a, q = c["nominal"]["analytic"], c["nominal"]["cmpc"]
    assert q["rise_time_max"] <= 0.8 * a["rise_time_max"]
    assert max(q["peak_torque"]) <= 40.0 and q["saturated_fraction"] == 0.0 and q["qp_failures"] == 0
    assert q["overshoot_max"] <= 5.0 and q["final_error_max"] <= 1e-3
    low = c["masses_low"]
    assert low["cmpc"]["final_error_max"] <= 1e-3 < low["analytic"]["final_error_max"]
    assert "What the online constraint buys" in (out / "report.md").read_text()
