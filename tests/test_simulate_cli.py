"""``arm3dof simulate``: JSON schema, options, outputs, one-line errors with exit code 2."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from arm3dof import cli
from arm3dof.commands import simulate
from arm3dof.control import THESIS_PID_GAINS
from arm3dof.metrics import JOINT_KEYS, TORQUE_KEYS


def run_json(capsys, *argv: str) -> dict:
    rc = simulate.main(["--json", *argv])
    out = capsys.readouterr()
    assert rc == 0, out.err
    return json.loads(out.out)


def test_json_schema_and_thesis_start_values(capsys):
    doc = run_json(capsys)
    assert len(doc["joints"]) == 3
    for jm in doc["joints"]:
        assert set(JOINT_KEYS) <= set(jm)
    assert set(doc["torque"]) == set(TORQUE_KEYS)
    assert all(len(doc["torque"][k]) == 3 for k in TORQUE_KEYS)
    assert {"iae", "chi_start", "saturated_fraction"} <= set(doc)
    np.testing.assert_allclose(doc["torque"]["start"], [22.3378, -8.4406, 2.1466], atol=5e-5)
    np.testing.assert_allclose(doc["chi_start"], [88.3573, -29.4524, -44.1786], atol=5e-5)
    assert doc["run"]["controller"]["kind"] == "mpc"
    assert doc["run"]["controller"]["omega0"] == 7.5 and doc["run"]["seconds"] == 5.0
    assert doc["saturated_fraction"] == 0.0


def test_pid_defaults_and_gains_file_agree(tmp_path, capsys):
    default = run_json(capsys, "--controller", "pid", "--seconds", "1")
    np.testing.assert_allclose(default["chi_start"], [94.0459, -29.9132, -46.999], atol=5e-4)
    gains = {"kp": [40.0, 41.0, 42.0], "ki": [0.1, 0.2, 0.3], "kd": [8.0, 8.5, 9.0]}
    path = tmp_path / "result.json"
    path.write_text(json.dumps({"gains": gains, "fitness": 0.6}))
    from_file = run_json(capsys, "--controller", "pid", "--gains", str(path), "--seconds", "1")
    explicit = run_json(
        capsys,
        "--controller",
        "pid",
        *("--kp", "40", "41", "42"),
        *("--ki", "0.1", "0.2", "0.3"),
        *("--kd", "8", "8.5", "9"),
        "--seconds",
        "1",
    )
    assert from_file == explicit
    assert from_file["run"]["controller"]["kp"] == gains["kp"]
    assert from_file["chi_start"] != default["chi_start"]
    only_kp = run_json(capsys, "--controller", "pid", "--kp", "40", "41", "42", "--seconds", "1")
    assert only_kp["run"]["controller"]["ki"] == list(THESIS_PID_GAINS["ki"])


def test_plant_differs_from_model(capsys):
    same = run_json(capsys, "--seconds", "2")
    mismatch = run_json(capsys, "--plant", "rigid_body", "--seconds", "2")
    assert mismatch["run"]["plant"] == "rigid_body" and mismatch["run"]["model"] == "thesis"
    assert mismatch["iae"] != same["iae"]
    # the controller computes tau(0) with its own (thesis) model either way
    assert mismatch["torque"]["start"] == same["torque"]["start"]
    rb = run_json(capsys, "--model", "rigid_body", "--seconds", "2")
    assert rb["run"]["plant"] == "rigid_body" and rb["torque"]["start"] != same["torque"]["start"]


def test_omega0_15_saturates(capsys):
    doc = run_json(capsys, "--omega0", "15")
    assert doc["saturated_fraction"] > 0
    assert max(max(abs(a), abs(b)) for a, b in zip(doc["torque"]["min"], doc["torque"]["max"])) <= 40.0


def test_references_and_disturbances(capsys):
    sine = run_json(capsys, "--reference", "sine", "--seconds", "2")
    assert sine["joints"][0]["rise_time"] is None  # NaN -> null: no step metrics for tracking
    custom = run_json(capsys, "--reference", "custom", "--target", "0.2", "0.1", "-0.3", "--seconds", "3")
    assert custom["run"]["target"] == [0.2, 0.1, -0.3]
    assert custom["run"]["experiment"] == "custom"
    dist = run_json(capsys, "--disturbance", "both", "--seed", "5")
    assert dist["run"]["seconds"] == 10.0 and dist["run"]["seed"] == 5
    again = run_json(capsys, "--disturbance", "both", "--seed", "5")
    other = run_json(capsys, "--disturbance", "both", "--seed", "6")
    assert dist == again and dist != other
    openloop = run_json(capsys, "--controller", "none", "--torque", "5", "5", "5", "--seconds", "1")
    assert openloop["torque"]["start"] == [5.0, 5.0, 5.0]


def test_out_writes_csv_plots_and_metrics(tmp_path, capsys):
    out = tmp_path / "run"
    rc = simulate.main(["--json", "--seconds", "1", "--out", str(out)])
    printed = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "errors.png",
        "joints.png",
        "metrics.json",
        "torques.png",
        "trajectory.csv",
    ]
    assert json.loads((out / "metrics.json").read_text()) == printed
    lines = (out / "trajectory.csv").read_text().splitlines()
    assert lines[0].startswith("t,q_1,q_2,q_3,") and "tau_3" in lines[0]
    assert len(lines) == 1 + 1001
    for png in ("joints.png", "errors.png", "torques.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary left


def test_text_summary(capsys):
    assert simulate.main(["--seconds", "1"]) == 0
    text = capsys.readouterr().out
    assert "MPC omega0=7.5" in text and "IAE" in text and "22.34" in text


def test_help_returns_0(capsys):
    assert simulate.main(["--help"]) == 0
    assert "--omega0" in capsys.readouterr().out


def test_diverged_run_exits_1(capsys):
    doc_rc = simulate.main(
        ["--json", "--controller", "none", "--torque", "40", "40", "40", "--seconds", "60", "--dt", "0.01"]
    )
    doc = json.loads(capsys.readouterr().out)
    assert doc_rc == 1 and doc["diverged"] is True and doc["iae"] is None


def test_dispatch_through_arm3dof_cli(capsys):
    assert cli.main(["simulate", "--json", "--seconds", "0.5"]) == 0
    assert json.loads(capsys.readouterr().out)["run"]["seconds"] == 0.5


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--xi", "0.5"], r"xi must be >= 1/sqrt\(2\)"),
        (["--omega0", "0"], "--omega0: must be positive"),
        (["--omega0", "abc"], "--omega0: not a number"),
        (["--controller", "lqr"], "invalid choice: 'lqr'"),
        (["--controller", "pid", "--omega0", "5"], "--omega0 applies to --controller mpc only"),
        (["--controller", "mpc", "--kp", "1", "2", "3"], "--kp applies to --controller pid only"),
        (["--omega0", "5", "--kp", "1", "2", "3"], "--kp applies to --controller pid only, not mpc"),
        (["--controller", "pid", "--kp", "1", "2"], "--kp: expected 3 arguments"),
        (["--controller", "pid", "--kp", "-1", "2", "3"], "must be non-negative"),
        (["--controller", "pid", "--gains", "/nonexistent/result.json"], "cannot read gains file"),
        (["--controller", "pid", "--torque", "1", "1", "1"], "--torque applies to --controller none only"),
        (["--model", "urdf"], "invalid choice: 'urdf'"),
        (["--plant", "pinocchio"], "invalid choice: 'pinocchio'"),
        (["--reference", "square"], "invalid choice: 'square'"),
        (["--reference", "custom"], "needs --target"),
        (["--reference", "ramp", "--target", "1", "1", "1"], "--target applies to --reference step or custom"),
        (["--disturbance", "wind"], "invalid choice: 'wind'"),
        (["--seconds", "-1"], "--seconds: must be positive"),
        (["--seconds", "inf"], "--seconds: must be finite"),
        (["--dt", "0"], "--dt: must be positive"),
        (["--seconds", "0.0001"], "shorter than one step"),
        (["--seed", "x"], "--seed: not an integer"),
        (["--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_bad_values_exit_2_with_one_line(argv, match, tmp_path, capsys):
    out = tmp_path / "out"
    rc = simulate.main([*argv, "--out", str(out)])
    err = capsys.readouterr()
    assert rc == 2
    assert err.out == ""
    lines = err.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("arm3dof simulate")
    assert re.search(match, lines[0]), lines[0]
    assert not out.exists()  # nothing written


def test_bad_gains_files(tmp_path, capsys):
    path = tmp_path / "bad.json"
    for text, match in (
        ("{oops", "not valid JSON"),
        (json.dumps({"gains": {"kp": [1, 2, 3], "ki": [0, 0, 0]}}), r"lacks gains\.kd"),
        (json.dumps({"gains": {"kp": [1, 2, 3], "ki": [0, 0, 0], "kd": [1, 1]}}), "three values"),
        (json.dumps({"gains": {"kp": [1, 2, 3], "ki": [0, 0, 0], "kd": [1, 1, -1]}}), "kd must be non-negative"),
    ):
        path.write_text(text)
        assert simulate.main(["--controller", "pid", "--gains", str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and re.search(match, err), err
    path.write_text(json.dumps({"gains": {"kp": [1, 2, 3], "ki": [0, 0, 0], "kd": [1, 1, 1]}}))
    assert simulate.main(["--controller", "pid", "--gains", str(path), "--kp", "1", "1", "1"]) == 2
    assert "--gains cannot be combined with --kp" in capsys.readouterr().err


def test_out_not_a_directory(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert simulate.main(["--out", str(f)]) == 2
    assert "is not a directory" in capsys.readouterr().err
    assert f.read_text() == "x"


def test_nan_written_as_null(capsys):
    doc = run_json(capsys, "--reference", "ramp", "--seconds", "1")
    assert doc["joints"][1]["settling_time"] is None
    assert math.isfinite(doc["iae"])


def test_options_of_one_law_imply_its_controller(tmp_path, capsys):
    gains = {"kp": [50.123456789, 51.0, 52.0], "ki": [0.5, 0.25, 0.125], "kd": [9.87654321, 9.0, 8.0]}
    path = tmp_path / "result.json"
    path.write_text(json.dumps({"gains": gains}))
    assert simulate.main(["--gains", str(path), "--seconds", "0.1"]) == 0  # no --controller pid needed
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("PID kp=[50.1235, 51.0, 52.0] ki=[0.5, 0.25, 0.125] kd=[9.8765, 9.0, 8.0];"), first
    for argv, kind in (
        (["--kp", "1", "2", "3"], "pid"),
        (["--torque", "1", "1", "1"], "none"),
        (["--mpc-horizon", "10"], "cmpc"),
        (["--omega0", "8"], "mpc"),
        ([], "mpc"),
    ):
        doc = run_json(capsys, *argv, "--seconds", "0.05")
        assert doc["run"]["controller"]["kind"] == kind, argv
