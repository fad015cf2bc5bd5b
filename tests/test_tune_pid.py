"""tune-pid: end to end on a small budget, determinism, bad input, the cost function."""

from __future__ import annotations

import itertools
import json
import math
import os

import numpy as np
import pytest

from arm3dof import PIDController, simulate, simulate_batch
from arm3dof.commands import tune_pid as pid
from arm3dof.control import THESIS_PID_GAINS
from arm3dof.metrics import compute_metrics
from arm3dof.tuning.pid import (
    DIVERGED_FACTOR,
    REJECTED_FACTOR,
    PIDObjective,
    TunePIDConfig,
    polynomial_mutation,
    sbx_crossover,
)

SMALL = ["--population", "8", "--generations", "3", "--horizon", "0.5"]
RESULT_KEYS = {"gains", "fitness", "history", "config", "seed", "versions", "timing"}
THESIS_GENES = np.concatenate([THESIS_PID_GAINS[k] for k in ("kp", "ki", "kd")])


def _run(tmp_path, name, *extra, capsys=None):
    out = tmp_path / name
    rc = pid.main([*SMALL, "--out", str(out), "--quiet", *extra])
    assert rc == 0
    return out, json.loads((out / "result.json").read_text())


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "run"
    assert pid.main([*SMALL, "--out", str(out), "--quiet"]) == 0
    return out, json.loads((out / "result.json").read_text())


def test_files_written_and_valid(small_run):
    out, doc = small_run
    assert set(doc) == RESULT_KEYS
    assert sorted(p.name for p in out.iterdir()) == sorted(pid.OUTPUT_FILES)  # no temporary files left
    for gain, (lo, hi) in (("kp", (0, 60)), ("ki", (0, 3)), ("kd", (0, 15))):
        assert len(doc["gains"][gain]) == 3
        assert all(lo <= v <= hi for v in doc["gains"][gain])
    best, mean = doc["history"]["best"], doc["history"]["mean"]
    assert len(best) == len(mean) == 3 + 1  # initial population + 3 generations
    assert all(b2 <= b1 for b1, b2 in itertools.pairwise(best))  # elitism: the best never gets worse
    assert all(m >= b for m, b in zip(mean, best))
    assert doc["fitness"] == best[-1]
    assert doc["seed"] == 0 and doc["config"]["population"] == 8 and doc["config"]["horizon"] == 0.5
    assert doc["timing"]["simulations"] <= 8 + 3 * 7
    report = (out / "report.md").read_text()
    for name in ("fitness.png", "joints.png", "torques.png", "chi.png"):
        assert f"]({name})" in report
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "0.5607" in report and "Table 5.1" in report


def test_fitness_is_the_iae_of_the_tuned_gains_and_simulate_replays_them(small_run, capsys):
    out, doc = small_run
    g = doc["gains"]
    res = simulate_batch([PIDController(g["kp"], g["ki"], g["kd"])], seconds=0.5)
    assert res.iae[0] == doc["fitness"]  # same kernel, bit for bit
    from arm3dof.commands import simulate as simulate_cmd

    capsys.readouterr()
    assert (
        simulate_cmd.main(["--controller", "pid", "--gains", str(out / "result.json"), "--seconds", "0.5", "--json"])
        == 0
    )
    replay = json.loads(capsys.readouterr().out)
    assert replay["iae"] == pytest.approx(doc["fitness"], rel=1e-12)
    assert replay["chi_start"][0] == pytest.approx(g["kp"][0] * math.pi / 2, rel=1e-12)


def test_same_seed_same_result_bit_for_bit(tmp_path, small_run):
    _, first = small_run
    _, again = _run(tmp_path, "again", "--workers", "1")
    _, other = _run(tmp_path, "other", "--seed", "1")
    strip = lambda d: {k: v for k, v in d.items() if k != "timing"}  # noqa: E731
    assert strip(again) == strip(first)
    assert other["gains"] != first["gains"]


def test_progress_lines_when_not_a_terminal_and_quiet(tmp_path, capsys):
    assert pid.main(["--population", "4", "--generations", "2", "--horizon", "0.2", "--out", str(tmp_path / "a")]) == 0
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert [ln.split()[1] for ln in lines] == ["0/2", "1/2", "2/2"]
    assert cap.out.startswith("tune-pid: IAE") and "kp =" in cap.out
    assert (
        pid.main(
            ["--population", "4", "--generations", "2", "--horizon", "0.2", "--quiet", "--out", str(tmp_path / "b")]
        )
        == 0
    )
    cap = capsys.readouterr()
    assert cap.err == "" and cap.out.startswith("tune-pid: IAE")


BAD = [
    (["--population", "1"], "at least 2"),
    (["--population", "x"], "not an integer"),
    (["--generations", "0"], "positive"),
    (["--seed", "-1"], "2\\*\\*32"),
    (["--kp-bounds", "5", "1"], "kp lower bound 5.0 is above"),
    (["--bounds", "0", "60", "0", "-3", "0", "15"], "non-negative"),
    (["--kd-bounds", "0", "nan"], "finite"),
    (["--ki-bounds", "0", "inf"], "finite"),
    (["--bounds", "0", "60", "0", "3", "0", "15", "--kp-bounds", "0", "1"], "cannot be combined"),
    (["--horizon", "-1"], "positive"),
    (["--dt", "0"], "positive"),
    (["--horizon", "0.0001"], "at least one step"),
    (["--model", "pendulum"], "invalid choice"),
    (["--reference", "square"], "invalid choice"),
    (["--objective", "mse"], "invalid choice"),
    (["--disturbance", "wind"], "invalid choice"),
    (["--torque-limit", "50"], "above the plant's saturation"),
    (["--reference", "ramp", "--max-overshoot", "5"], "need the step reference"),
    (["--constraint", "reject"], "needs a constraint"),
    (["--torque-limit", "30", "--constraint", "reject", "--penalty-weight", "3"], "penalised"),
    (["--workers", "0"], "positive"),
    (["--workers", "100000"], "workers must be"),
    (["--frobnicate"], "unrecognized"),
]


@pytest.mark.parametrize(("argv", "message"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_exits_2_with_one_line_and_no_file(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    assert pid.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tune-pid")
    assert __import__("re").search(message, err), err
    assert not out.exists()


def test_unwritable_out_exits_2(tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    for out in (blocker, blocker / "sub"):
        assert pid.main([*SMALL, "--out", str(out)]) == 2
        assert "--out" in capsys.readouterr().err
    assert blocker.read_text() == "x"


def test_dispatch_through_arm3dof(tmp_path, capsys):
    from arm3dof.cli import main

    assert main(["tune-pid", "--population", "1"]) == 2
    assert "at least 2" in capsys.readouterr().err


def test_ctrl_c_during_the_ga_leaves_no_result(tmp_path, monkeypatch, capsys):
    def interrupt(self, generation, best, mean, elapsed):
        if generation == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(pid._Progress, "__call__", interrupt)
    out = tmp_path / "out"
    assert pid.main([*SMALL, "--out", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists()


def test_interrupt_while_staging_leaves_the_directory_as_it_was(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text("old")
    calls = []
    real_fsync = os.fsync

    def flaky_fsync(fd):
        calls.append(fd)
        if len(calls) == 3:
            raise KeyboardInterrupt
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", flaky_fsync)
    files = {name: b"new" for name in pid.OUTPUT_FILES}
    with pytest.raises(KeyboardInterrupt):
        pid.write_outputs(out, files)
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]
    assert (out / "result.json").read_text() == "old"
    monkeypatch.setattr(os, "fsync", real_fsync)
    fresh = tmp_path / "fresh"
    for name in ("replace", "rename"):
        monkeypatch.setattr(os, name, lambda a, b: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError):
        pid.write_outputs(fresh, files)
    assert not fresh.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging folder left


# --------------------------------------------------------------------------- cost function


def test_cost_is_the_objective_and_divergence_gets_a_finite_penalty():
    obj = PIDObjective(TunePIDConfig(horizon=5.0))
    assert obj.baseline == pytest.approx(sum(abs(v) for v in (math.pi / 2, math.pi / 6, math.pi / 4)) * 5.0)
    assert obj(THESIS_GENES[None])[0] == pytest.approx(0.6053217, abs=1e-6)  # Table 5.1 gains, 5 s
    assert obj.simulations == 1
    # Kp = 1e4 saturates the torque; RK4 at 0.1 s is then unstable on the friction's time scale.
    coarse = PIDObjective(TunePIDConfig(horizon=5.0, dt=0.1))
    stiff = np.r_[[1e4] * 3, [0.0] * 3, [10.0] * 3]
    res = coarse.simulate(np.stack([THESIS_GENES, stiff]))
    assert res.diverged.tolist() == [False, True]
    cost = coarse.costs(res)
    assert cost[0] == res.iae[0]
    assert cost[1] == DIVERGED_FACTOR * coarse.baseline and math.isfinite(cost[1])
    res.iae[0] = np.nan  # a non-finite objective is penalised the same way
    assert coarse.costs(res)[0] == DIVERGED_FACTOR * coarse.baseline


def test_torque_constraint_penalises_or_rejects():
    gentle = np.r_[[10.0] * 3, [0.0] * 3, [5.0] * 3]
    genes = np.stack([THESIS_GENES, gentle])
    free = PIDObjective(TunePIDConfig(horizon=1.0))(genes)
    pen = PIDObjective(TunePIDConfig(horizon=1.0, torque_limit=20.0))
    rej = PIDObjective(TunePIDConfig(horizon=1.0, torque_limit=20.0, constraint="reject"))
    res = pen.simulate(genes)
    peak = res.tau_peak_abs.max(axis=1)
    assert peak[0] > 20.0 > peak[1]
    v = pen.violation(res)
    assert v[0] == pytest.approx((peak[0] - 20.0) / 20.0) and v[1] == 0.0
    assert pen.costs(res)[0] == pytest.approx(free[0] + 10.0 * pen.baseline * v[0])
    assert pen.costs(res)[1] == free[1] == rej.costs(res)[1]
    assert rej.costs(res)[0] == pytest.approx(REJECTED_FACTOR * rej.baseline + rej.baseline * v[0])


def test_overshoot_and_settling_estimates_match_stepinfo():
    cfg = TunePIDConfig(horizon=2.0, max_overshoot=5.0, max_settling=0.5)
    obj = PIDObjective(cfg)
    m = compute_metrics(simulate(PIDController(), seconds=2.0))
    overshoot = np.array([j["overshoot"] for j in m["joints"]])
    settling = np.array([j["settling_time"] for j in m["joints"]])
    expected = np.maximum(0, overshoot - 5.0).sum() / 100 + np.maximum(0, settling - 0.5).sum() / 0.5
    assert obj.violation(obj.simulate(THESIS_GENES[None]))[0] == pytest.approx(expected, rel=1e-9)


def test_noise_uses_one_realisation_for_every_run(tmp_path):
    _, doc = _run(tmp_path, "noise", "--disturbance", "noise", "--seed", "4")
    g = doc["gains"]
    assert doc["config"]["noise_seed"] == 4 and doc["config"]["common_random_numbers"]
    ctrl = PIDController(g["kp"], g["ki"], g["kd"])
    same = simulate(ctrl, disturbance="noise", seconds=0.5, seed=4)
    other = simulate(ctrl, disturbance="noise", seconds=0.5, seed=5)
    assert compute_metrics(same)["iae"] == pytest.approx(doc["fitness"], rel=1e-12)
    assert compute_metrics(other)["iae"] != pytest.approx(doc["fitness"], rel=1e-12)


def test_operators_stay_in_bounds_and_are_seeded():
    lo = np.r_[[0.0] * 3, [0.0] * 3, [5.0] * 3]
    hi = np.r_[[60.0] * 3, [3.0] * 3, [5.0] * 3]  # Kd fixed
    rng = np.random.default_rng(0)
    parents = rng.uniform(lo, hi, size=(6, 9))
    kids = sbx_crossover(parents, 10, np.random.default_rng(1), lo, hi, 30.0)
    again = sbx_crossover(parents, 10, np.random.default_rng(1), lo, hi, 30.0)
    assert np.array_equal(kids, again) and kids.shape == (10, 9)
    mut = polynomial_mutation(kids, np.random.default_rng(2), lo, hi, 20.0, 0.5)
    for arr in (kids, mut):
        assert np.all(arr >= lo) and np.all(arr <= hi)
    assert np.all(mut[:, 6:] == 5.0)
    assert 0 < np.count_nonzero(mut != kids) < mut.size
