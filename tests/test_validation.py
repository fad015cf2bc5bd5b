"""Issue 18, section 2: every command validates everything before any work, never a traceback.

Each case exits 2 with one line on stderr naming the option (or field) and the value, and
creates nothing: the command's work function is replaced by one that fails the test, and the
test's folder is compared before and after.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import pytest

from arm3dof.commands import evaluate, export, report, simulate, train_rl, tune_mpc, tune_pid

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "reports" / "rl" / "ppo_torque"
LONG = "x" * 300


def _deep(tmp: Path) -> str:
    path = tmp / "deep.json"
    path.write_text("[" * 200_000 + "]" * 200_000)
    return str(path)


def _dangling(tmp: Path) -> str:
    link = tmp / "dangling"
    link.symlink_to(tmp / "nowhere")
    return str(link)


def _batch_size(tmp: Path) -> str:
    path = tmp / "ppo.yml"
    text = (REPO / "arm3dof" / "agents" / "hyperparams" / "ppo.yml").read_text()
    path.write_text(text.replace("batch_size: 256", "batch_size: -64"))
    return str(path)


def _policy_env_kwargs(tmp: Path) -> str:
    policy = tmp / "policy"
    policy.mkdir()
    for name in ("policy.npz", "config.json"):
        shutil.copy(SHIPPED / name, policy / name)
    config = json.loads((policy / "config.json").read_text())
    config["env_kwargs"] = [1]
    (policy / "config.json").write_text(json.dumps(config))
    return str(policy)


def _reports_with_bad_gains(tmp: Path) -> str:
    out = tmp / "reports"
    (out / "tune-pid").mkdir(parents=True)
    (out / "tune-pid" / "result.json").write_text('{"gains": 1}')
    return str(out)


def _reports_with_symlinked_section(tmp: Path) -> str:
    out = tmp / "reports"
    (tmp / "elsewhere").mkdir()
    out.mkdir()
    (out / "tune-pid").symlink_to(tmp / "elsewhere")
    return str(out)


# (module, argv (a function of the test folder), words the one line must contain)
CASES = {
    "simulate-out-too-long": (simulate, lambda t: ["--out", str(t / LONG)], ["--out", "longer"]),
    "simulate-out-proc": (simulate, lambda t: ["--out", "/proc/x"], ["--out", "/proc"]),
    "simulate-out-sys": (simulate, lambda t: ["--out", "/sys/x"], ["--out", "/sys"]),
    "simulate-out-dangling": (simulate, lambda t: ["--out", _dangling(t)], ["--out", "does not exist"]),
    "simulate-out-empty": (simulate, lambda t: ["--out", ""], ["--out", "''"]),
    "simulate-seconds-1e9": (simulate, lambda t: ["--seconds", "1e9", "--out", str(t / "new")], ["--seconds", "1e+09"]),
    "simulate-dt-1e-12": (simulate, lambda t: ["--dt", "1e-12", "--out", str(t / "new")], ["--dt", "1e-12"]),
    "simulate-seed--1": (
        simulate,
        lambda t: ["--disturbance", "noise", "--seed", "-1", "--out", str(t / "new")],
        ["--seed", "-1"],
    ),
    "simulate-omega0-1e300": (simulate, lambda t: ["--omega0", "1e300"], ["omega0", "1e+300"]),
    "simulate-omega0-1e-300": (simulate, lambda t: ["--omega0", "1e-300"], ["omega0", "1e-300"]),
    "simulate-xi-1e300": (simulate, lambda t: ["--xi", "1e300"], ["xi", "1e+300"]),
    "simulate-gains-deep": (
        simulate,
        lambda t: ["--controller", "pid", "--gains", _deep(t)],
        ["gains", "nested too deeply"],
    ),
    "tune-mpc-out-too-long": (tune_mpc, lambda t: ["--out", str(t / LONG)], ["--out", "longer"]),
    "tune-mpc-out-proc": (tune_mpc, lambda t: ["--out", "/proc/x"], ["--out", "/proc"]),
    "tune-mpc-out-dangling": (tune_mpc, lambda t: ["--out", _dangling(t)], ["--out", "does not exist"]),
    "tune-mpc-out-empty": (tune_mpc, lambda t: ["--out", ""], ["--out", "''"]),
    "tune-mpc-horizon-1e9": (tune_mpc, lambda t: ["--horizon", "1e9", "--out", str(t / "n")], ["--horizon", "1e+09"]),
    "tune-mpc-dt-1e-12": (tune_mpc, lambda t: ["--dt", "1e-12", "--out", str(t / "n")], ["--dt", "1e-12"]),
    "tune-mpc-xi-1e300": (tune_mpc, lambda t: ["--xi", "1e300", "--out", str(t / "n")], ["xi", "1e+300"]),
    "tune-mpc-grid-1e300": (tune_mpc, lambda t: ["--grid", "1e300", "--out", str(t / "n")], ["--grid", "1e+300"]),
    "tune-mpc-grid-1e-300": (tune_mpc, lambda t: ["--grid", "1e-300", "--out", str(t / "n")], ["--grid", "1e-300"]),
    "tune-mpc-budget-deep": (tune_mpc, lambda t: ["--budget", _deep(t), "--out", str(t / "n")], ["nested too deeply"]),
    "tune-pid-out-too-long": (tune_pid, lambda t: ["--out", str(t / LONG)], ["--out", "longer"]),
    "tune-pid-out-sys": (tune_pid, lambda t: ["--out", "/sys/x"], ["--out", "/sys"]),
    "tune-pid-out-empty": (tune_pid, lambda t: ["--out", ""], ["--out", "''"]),
    "tune-pid-population-1e7": (
        tune_pid,
        lambda t: ["--population", "10000000", "--out", str(t / "n")],
        ["population", "10000000"],
    ),
    "train-rl-out-too-long": (train_rl, lambda t: ["--out", str(t / LONG), "--timesteps", "64"], ["--out", "longer"]),
    "train-rl-out-proc": (train_rl, lambda t: ["--out", "/proc/x", "--timesteps", "64"], ["--out", "/proc"]),
    "train-rl-n-envs-1e6": (
        train_rl,
        lambda t: ["--n-envs", "1000000", "--out", str(t / "n")],
        ["--n-envs", "1000000"],
    ),
    "train-rl-batch-size--64": (
        train_rl,
        lambda t: ["--config", _batch_size(t), "--out", str(t / "n")],
        ["batch_size", "-64"],
    ),
    "evaluate-out-proc": (evaluate, lambda t: ["--policy", str(SHIPPED), "--out", "/proc/x"], ["--out", "/proc"]),
    "evaluate-out-too-long": (evaluate, lambda t: ["--policy", str(SHIPPED), "--out", str(t / LONG)], ["longer"]),
    "evaluate-env-kwargs-list": (evaluate, lambda t: ["--policy", _policy_env_kwargs(t)], ["env_kwargs", "list"]),
    "report-out-too-long": (report, lambda t: ["--out", str(t / LONG), "--only", "tune-pid"], ["--out", "longer"]),
    "report-out-proc": (report, lambda t: ["--out", "/proc/x", "--only", "tune-pid"], ["--out", "/proc"]),
    "report-spot-0": (report, lambda t: ["--check", "--spot", "0", "--only", "tournament"], ["--spot", "got 0"]),
    "report-spot-no-check": (report, lambda t: ["--spot", "3", "--out", str(t / "n")], ["--spot", "--check"]),
    "report-spot-n-plants": (report, lambda t: ["--check", "--spot", "3", "--n-plants", "10"], ["--spot", "got 10"]),
    "report-n-plants-1e9": (report, lambda t: ["--out", str(t / "r"), "--n-plants", "1000000000"], ["--n-plants"]),
    "report-gains-1": (report, lambda t: ["--out", _reports_with_bad_gains(t), "--only", "thesis"], ["gains", "1"]),
    "report-symlinked-section": (
        report,
        lambda t: ["--out", _reports_with_symlinked_section(t), "--only", "tune-pid"],
        ["tune-pid", "symbolic link"],
    ),
    "export-out-too-long": (export, lambda t: ["--format", "urdf", "--out", str(t / LONG)], ["--out", "longer"]),
    "export-out-proc": (export, lambda t: ["--format", "urdf", "--out", "/proc/x.urdf"], ["--out", "/proc"]),
    "export-out-empty": (export, lambda t: ["--format", "urdf", "--out", ""], ["--out", "''"]),
}


@pytest.fixture
def no_work(monkeypatch):
    """Replace every command's work by a failure: validation must stop each case first."""

    def fail(*args, **kwargs):
        pytest.fail("the command started its work before refusing the input")

    monkeypatch.setattr("arm3dof.experiments.run_experiment", fail)
    monkeypatch.setattr(tune_pid, "tune", fail)
    monkeypatch.setattr(tune_mpc, "tune", fail)
    monkeypatch.setattr(train_rl, "train", fail)
    monkeypatch.setattr(evaluate, "evaluate_policy", fail)
    monkeypatch.setattr("arm3dof.reports.build.build", fail)
    monkeypatch.setattr("arm3dof.export.urdf", fail)


def _snapshot(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_exits_2_with_one_line_and_creates_nothing(case, tmp_path, capsys, no_work, monkeypatch):
    module, argv, words = CASES[case]
    work = tmp_path / "w"
    work.mkdir()
    monkeypatch.chdir(work)  # an accepted --out "" would write here
    args = argv(tmp_path)
    before = _snapshot(tmp_path)
    rc = module.main(args)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, (word, err)
    assert _snapshot(tmp_path) == before


def test_mpc_law_rejects_values_that_overflow():
    from arm3dof.control import MPCController, mpc_parameters

    for omega0, xi in ((1e300, 0.74), (1e-300, 0.74), (7.5, 1e300)):
        with pytest.raises(ValueError, match=re.escape(repr(omega0) if omega0 != 7.5 else "1e+300")):
            mpc_parameters(omega0, xi)
    with pytest.raises(ValueError, match="xi must be <="):
        MPCController(7.5, xi=1e200)
    p = mpc_parameters(7.5, 1e8)  # the ZeroDivisionError: finite now, and the law still matches
    assert p.alpha == pytest.approx(56.25) and p.beta == pytest.approx(2 * 1e8 * 7.5)
    assert mpc_parameters(7.5, 0.74).c == 2 * 0.74 - (4 * 0.74**2 - 2) ** 0.5  # the thesis range keeps its bits


def test_an_existing_result_set_of_the_command_is_accepted(tmp_path, capsys):
    out = tmp_path / "run"
    assert simulate.main(["--seconds", "0.05", "--out", str(out)]) == 0
    assert simulate.main(["--seconds", "0.05", "--out", str(out)]) == 0
    assert sorted(os.listdir(out)) == ["errors.png", "joints.png", "metrics.json", "torques.png", "trajectory.csv"]
