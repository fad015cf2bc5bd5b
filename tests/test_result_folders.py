"""Issue 33 class 4 and issue 32 item 4: what a result folder may hold, and where default runs go.

- A folder holding another command's result is refused before any work (``simulate --out X``
  then ``tune-pid --out X`` left X holding files of both).
- A run without ``--out`` never replaces an earlier run's result: the default folder is
  numbered (``arm3dof-out/tune-pid-2``), as rl-zoo3 numbers its log folders.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from arm3dof.commands import _cli


def test_result_files_match_each_commands_outputs():
    from arm3dof.agents.outputs import OUTPUT_FILES as TRAIN
    from arm3dof.commands import robustness, simulate
    from arm3dof.tuning.mpc import OUTPUT_FILES as MPC
    from arm3dof.tuning.pid import OUTPUT_FILES as PID

    expected = {"simulate": simulate.OUTPUT_FILES, "tune-pid": PID, "tune-mpc": MPC, "train-rl": TRAIN}
    expected["robustness"] = robustness.OUTPUT_FILES
    for command, files in expected.items():
        assert set(_cli.RESULT_FILES[command]) == set(files), command


def test_tune_pid_refuses_a_simulate_result_before_the_ga(tmp_path, capsys, monkeypatch):
    from arm3dof.commands import simulate, tune_pid

    out = tmp_path / "X"
    assert simulate.main(["--seconds", "0.05", "--out", str(out)]) == 0
    before = sorted(p.name for p in out.iterdir())
    monkeypatch.setattr(tune_pid, "tune", lambda *a, **k: pytest.fail("the GA ran"))
    assert tune_pid.main(["--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a simulate result" in err, err
    assert sorted(p.name for p in out.iterdir()) == before


def test_a_policy_folder_takes_evaluates_plots_and_its_own_retraining(tmp_path):
    folder = tmp_path / "policy"
    folder.mkdir()
    for name in ("config.json", "policy.npz", "metrics.json", "step_joints.png"):
        (folder / name).write_text("x")
    from arm3dof.agents.outputs import OUTPUT_FILES

    assert _cli.check_writable_dir(folder, own=OUTPUT_FILES, command="train-rl") == folder
    with pytest.raises(_cli.CommandError, match="a train-rl result"):
        _cli.check_writable_dir(folder, own=("robustness.json", "plants.csv", "cdf.png"), command="robustness")


def test_the_default_folder_is_numbered_not_replaced(tmp_path, monkeypatch, capsys):
    from arm3dof.commands import tune_pid

    monkeypatch.chdir(tmp_path)
    argv = ["--population", "4", "--generations", "1", "--horizon", "0.2", "--quiet"]
    assert tune_pid.main([*argv, "--seed", "1"]) == 0
    assert tune_pid.main([*argv, "--seed", "2"]) == 0
    first = json.loads((tmp_path / "arm3dof-out" / "tune-pid" / "result.json").read_text())
    second = json.loads((tmp_path / "arm3dof-out" / "tune-pid-2" / "result.json").read_text())
    assert (first["config"]["seed"], second["config"]["seed"]) == (1, 2)
    assert "arm3dof-out/tune-pid-2" in capsys.readouterr().out
    # a given --out is replaced as a set
    assert tune_pid.main([*argv, "--seed", "3", "--out", "arm3dof-out/tune-pid"]) == 0
    assert json.loads((tmp_path / "arm3dof-out" / "tune-pid" / "result.json").read_text())["config"]["seed"] == 3


def test_numbered_default_takes_an_empty_folder(tmp_path):
    (tmp_path / "a").mkdir()
    assert _cli.numbered_default(tmp_path / "a") == tmp_path / "a"
    (tmp_path / "a" / "f").write_text("x")
    assert _cli.numbered_default(tmp_path / "a") == tmp_path / "a-2"


def test_report_outside_a_checkout_needs_out(tmp_path, monkeypatch, capsys):
    from arm3dof.commands import report

    monkeypatch.setattr(report, "DEFAULT_OUT", tmp_path / "site-packages" / "reports")
    assert report.main(["--only", "tune-mpc", "--check"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "give --out DIR" in err, err


def test_the_missing_input_hint_names_the_same_out(tmp_path, capsys):
    """Run as printed, the hint writes the user's --out, not the committed reports/."""
    from arm3dof.commands import report

    out = tmp_path / "mine"
    out.mkdir()
    assert report.main(["--out", str(out), "--only", "comparison", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"run `arm3dof report --only tune-pid --out {out}` first" in err, err


def test_report_retrain_refuses_a_linked_policy_folder(tmp_path, capsys):
    """Issue 33 class 10: the retrained policy would have been written into the link's target."""
    from arm3dof.commands import report
    from arm3dof.reports.controllers import RL_POLICIES

    out = tmp_path / "reports"
    (out / "rl").mkdir(parents=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    name = next(iter(RL_POLICIES))
    shipped = Path(__file__).resolve().parents[1] / "reports" / "rl" / name / "config.json"
    (elsewhere / "config.json").write_bytes(shipped.read_bytes())  # a valid config: only the link is wrong
    (out / "rl" / name).symlink_to(elsewhere)
    assert report.main(["--out", str(out), "--only", "rl", "--retrain", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a symbolic link" in err, err
    assert sorted(p.name for p in elsewhere.iterdir()) == ["config.json"]
