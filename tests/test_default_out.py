"""Where the commands write by default: ``arm3dof-out/<command>`` under the current folder, never ``reports/``.

Only ``arm3dof report`` writes ``reports/`` (issue 16, rough edge 1: the README's own examples used to
overwrite the committed reports, and created ``./reports/`` when run from another folder).
"""

from __future__ import annotations

import json

import pytest

from arm3dof.commands import evaluate, simulate, train_rl, tune_mpc, tune_pid


@pytest.mark.parametrize(
    ("parser", "expected"),
    [
        (tune_pid.build_parser, "arm3dof-out/tune-pid"),
        (tune_mpc._parser, "arm3dof-out/tune-mpc"),
    ],
)
def test_default_out_is_a_folder_of_its_own(parser, expected):
    assert parser().parse_args([]).out == expected


def test_bare_out_of_simulate_and_evaluate():
    assert simulate.build_parser().parse_args([]).out is None  # nothing written without --out
    assert simulate.build_parser().parse_args(["--out"]).out == "arm3dof-out/simulate"
    assert evaluate.build_parser().parse_args(["--policy", "p", "--out"]).out == "arm3dof-out/evaluate"
    assert train_rl.DEFAULT_OUT == "arm3dof-out/train-rl"
    (out,) = [a for a in train_rl.build_parser()._actions if a.dest == "out"]
    assert "arm3dof-out/train-rl/ALGO-seedN" in out.help


def test_tune_pid_default_writes_arm3dof_out_not_reports(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert tune_pid.main(["--population", "4", "--generations", "1", "--horizon", "0.2", "--quiet"]) == 0
    assert not (tmp_path / "reports").exists()
    doc = json.loads((tmp_path / "arm3dof-out" / "tune-pid" / "result.json").read_text())
    assert doc["config"]["population"] == 4
    assert "/arm3dof-out/tune-pid/{" in capsys.readouterr().out  # the summary says where (the real path)


def test_simulate_bare_out_writes_arm3dof_out_and_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert simulate.main(["--seconds", "0.2", "--json", "--out"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == json.loads((tmp_path / "arm3dof-out/simulate/metrics.json").read_text())
    assert "wrote arm3dof-out/simulate/trajectory.csv" in captured.err  # stdout stays one JSON document
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm3dof-out"]
