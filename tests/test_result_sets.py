"""Issue 18, section 1: a result set lands whole or not at all, and nothing else is lost.

A fault-injection helper counts every call of the steps that change the file system during
a write (``os.rename``, ``os.replace``, ``os.unlink``, ``os.link``, ``os.fsync``,
``shutil.rmtree`` and the one-step folder exchange), then makes the n-th call fail, for
every n: in-process by raising, and in a subprocess by SIGKILL at that call (the barrier).
After each failure the destination holds exactly the old set or exactly the new one, with
the user's other files untouched, and the next run cleans up and says so.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest

from arm3dof import _io

OLD = {"a.txt": b"old-a", "b.txt": b"old-b"}
NEW = {"a.txt": b"new-a", "c.txt": b"new-c"}
OWN = ("a.txt", "b.txt", "c.txt")
STEPS = ("rename", "replace", "unlink", "link", "fsync", "rmtree", "exchange")


def _state(dest: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(dest.iterdir()) if p.name in OWN}


def _setup(tmp_path: Path) -> Path:
    dest = tmp_path / "runs" / "out"
    _io.write_result_set(dest, OLD, OWN, command="test")
    (dest / "notes.txt").write_bytes(b"mine")  # the user's file, not an output
    return dest


def _patch_steps(monkeypatch, on_call) -> None:
    """Route every file-system step of a write through ``on_call(step)`` before doing it."""
    real = {
        "rename": os.rename,
        "replace": os.replace,
        "unlink": os.unlink,
        "link": os.link,
        "fsync": os.fsync,
        "rmtree": shutil.rmtree,
        "exchange": _io._exchange,
    }

    def wrap(step):
        def fn(*a, **k):
            on_call(step)
            return real[step](*a, **k)

        return fn

    for step in ("rename", "replace", "unlink", "link", "fsync"):
        monkeypatch.setattr(os, step, wrap(step))
    monkeypatch.setattr(shutil, "rmtree", wrap("rmtree"))
    monkeypatch.setattr(_io, "_exchange", wrap("exchange"))


def _count_steps(tmp_path: Path, monkeypatch, fallback: bool) -> list[str]:
    dest = _setup(tmp_path / "count")
    calls: list[str] = []
    with monkeypatch.context() as m:
        if fallback:
            m.setattr(_io, "_renameat2", None)
        _patch_steps(m, calls.append)
        _io.write_result_set(dest, NEW, OWN, command="test")
    assert _state(dest) == NEW
    return calls


@pytest.mark.parametrize("fallback", [False, True], ids=["exchange", "two-renames"])
@pytest.mark.parametrize("error", [OSError, KeyboardInterrupt])
def test_a_failure_at_every_step_leaves_the_old_set_or_the_new_one(tmp_path, monkeypatch, fallback, error):
    steps = _count_steps(tmp_path, monkeypatch, fallback)
    assert "exchange" in steps or fallback
    assert steps.count("rename") >= (2 if fallback else 0)
    for n in range(len(steps)):
        root = tmp_path / f"case{n}"
        dest = _setup(root)
        counter = iter(range(10**6))

        def fail_at_n(step, n=n, counter=counter):
            if next(counter) == n:
                raise error(f"injected at step {n} ({step})")

        with monkeypatch.context() as m:
            if fallback:
                m.setattr(_io, "_renameat2", None)
            _patch_steps(m, fail_at_n)
            try:
                _io.write_result_set(dest, NEW, OWN, command="test")
            except error:
                pass
        if fallback and not dest.exists():  # between the two renames: the next run restores the old set
            assert _io.recover(dest)
        assert _state(dest) in (OLD, NEW), f"mixed set after a failure at step {n} ({steps[n]})"
        assert (dest / "notes.txt").read_bytes() == b"mine"
        # the next run lands whole and leaves nothing beside or inside the destination
        _io.write_result_set(dest, NEW, OWN, command="test")
        assert _state(dest) == NEW
        assert sorted(p.name for p in dest.parent.iterdir()) == ["out"]
        assert sorted(p.name for p in dest.iterdir()) == ["a.txt", "c.txt", "notes.txt"]


_KILL_SCRIPT = textwrap.dedent(
    """
    import importlib.util, os, shutil, signal, sys
    spec = importlib.util.spec_from_file_location("io_under_test", sys.argv[1])
    io = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(io)
    dest, n, fallback = sys.argv[2], int(sys.argv[3]), sys.argv[4] == "1"
    if fallback:
        io._renameat2 = None
    count = [0]
    def wrap(fn):
        def inner(*a, **k):
            if count[0] == n:
                os.kill(os.getpid(), signal.SIGKILL)  # the barrier: die exactly here
            count[0] += 1
            return fn(*a, **k)
        return inner
    for step in ("rename", "replace", "unlink", "link", "fsync"):
        setattr(os, step, wrap(getattr(os, step)))
    shutil.rmtree = wrap(shutil.rmtree)
    io._exchange = wrap(io._exchange)
    io.write_result_set(dest, {"a.txt": b"new-a", "c.txt": b"new-c"}, ("a.txt", "b.txt", "c.txt"), command="test")
    """
)


@pytest.mark.parametrize("fallback", [False, True], ids=["exchange", "two-renames"])
def test_sigkill_at_every_step_leaves_the_old_set_or_the_new_one(tmp_path, monkeypatch, fallback):
    n_steps = len(_count_steps(tmp_path, monkeypatch, fallback))
    script = tmp_path / "kill.py"
    script.write_text(_KILL_SCRIPT)
    killed = 0
    for n in range(n_steps + 1):
        dest = _setup(tmp_path / f"kill{n}")
        proc = subprocess.run(
            [sys.executable, str(script), _io.__file__, str(dest), str(n), "1" if fallback else "0"],
            capture_output=True,
            text=True,
        )
        killed += proc.returncode == -signal.SIGKILL
        assert proc.returncode in (0, -signal.SIGKILL), proc.stderr
        if not fallback:  # one-step exchange: old or new at every instant, before any recovery
            assert _state(dest) in (OLD, NEW), f"mixed or missing set after SIGKILL at step {n}"
        leftovers = _io.recover(dest)  # what the next run does first (under the lock)
        assert _state(dest) in (OLD, NEW), f"mixed or missing set after SIGKILL at step {n}"
        assert (dest / "notes.txt").read_bytes() == b"mine"
        assert sorted(p.name for p in dest.parent.iterdir()) == ["out"], leftovers
    assert killed == n_steps  # every step was a barrier; the last run finished


def test_the_next_run_removes_and_reports_a_killed_runs_leftovers(tmp_path, capsys):
    dest = _setup(tmp_path)
    dead = subprocess.Popen(["true"])
    dead.wait()
    stage = dest.parent / f".out.stage-{dead.pid}-abcd"
    stage.mkdir()
    (stage / "a.txt").write_bytes(b"half")
    tmp = dest / f".a.txt.{dead.pid}-xyz.tmp"
    tmp.write_bytes(b"half")
    _io.write_result_set(dest, NEW, OWN, command="test")
    err = capsys.readouterr().err
    assert stage.name in err and tmp.name in err and "interrupted run" in err
    assert sorted(p.name for p in dest.parent.iterdir()) == ["out"]
    assert sorted(p.name for p in dest.iterdir()) == ["a.txt", "c.txt", "notes.txt"]


def test_a_live_runs_staging_folder_is_left_alone(tmp_path):
    dest = _setup(tmp_path)
    live = dest.parent / f".out.stage-{os.getppid()}-abcd"  # our parent process is alive
    live.mkdir()
    _io.write_result_set(dest, NEW, OWN, command="test")
    assert live.is_dir()


def test_two_writers_never_interleave(tmp_path):
    """Two processes swap sets into one folder 40 times each; a reader always sees one whole set."""
    dest = tmp_path / "out"
    _io.write_result_set(dest, {"a.txt": b"0", "b.txt": b"0"}, ("a.txt", "b.txt"), command="test")
    script = tmp_path / "writer.py"
    script.write_text(
        textwrap.dedent(
            """
            import importlib.util, sys
            spec = importlib.util.spec_from_file_location("io_under_test", sys.argv[1])
            io = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(io)
            for i in range(40):
                tag = f"{sys.argv[3]}{i}".encode()
                io.write_result_set(sys.argv[2], {"a.txt": tag, "b.txt": tag}, ("a.txt", "b.txt"), command="t")
            """
        )
    )
    procs = [subprocess.Popen([sys.executable, str(script), _io.__file__, str(dest), w]) for w in "xy"]
    seen = set()
    while any(p.poll() is None for p in procs):
        fd = os.open(dest, os.O_RDONLY)  # pins one folder: one whole set (unless it is the old one, being removed)
        try:
            a = os.read(fd_a := os.open("a.txt", os.O_RDONLY, dir_fd=fd), 100)
            os.close(fd_a)
            b = os.read(fd_b := os.open("b.txt", os.O_RDONLY, dir_fd=fd), 100)
            os.close(fd_b)
        except FileNotFoundError:  # the pinned folder was the old set, removed after the swap
            continue
        finally:
            os.close(fd)
        assert a == b
        seen.add(a)
    assert [p.returncode for p in procs] == [0, 0]
    assert (dest / "a.txt").read_bytes() == (dest / "b.txt").read_bytes() in (b"x39", b"y39")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "writer.py"]
    assert len(seen) > 1


def test_a_folder_of_other_things_is_refused_before_any_work(tmp_path):
    dest = tmp_path / "home"
    (dest / "projects").mkdir(parents=True)
    with pytest.raises(ValueError, match="holds the folder 'projects'"):
        _io.write_result_set(dest, NEW, OWN, command="test")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home"]
    assert sorted(p.name for p in dest.iterdir()) == ["projects"]


def test_a_symlinked_destination_writes_through_the_link(tmp_path):
    real = _setup(tmp_path)
    link = tmp_path / "link"
    link.symlink_to(real)
    _io.write_result_set(link, NEW, OWN, command="test")
    assert link.is_symlink() and _state(real) == NEW and (real / "notes.txt").read_bytes() == b"mine"


# --------------------------------------------------------------------------- the commands


def test_simulate_keeps_the_users_files_and_replaces_its_own(tmp_path):
    from arm3dof.commands import simulate

    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "joints.png").write_bytes(b"stale")
    assert simulate.main(["--seconds", "0.05", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["errors.png", "joints.png", "metrics.json", "notes.txt", "torques.png", "trajectory.csv"]
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "joints.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_simulate_interrupted_at_the_swap_writes_nothing_new(tmp_path, monkeypatch, capsys):
    from arm3dof.commands import simulate

    out = tmp_path / "run"
    assert simulate.main(["--seconds", "0.05", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupt(a, b):
        raise KeyboardInterrupt

    monkeypatch.setattr(_io, "_exchange", interrupt)
    assert simulate.main(["--seconds", "0.1", "--out", str(out)]) == 130
    assert "interrupted; no result written" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_tune_pid_refuses_a_folder_holding_other_folders_before_the_ga(tmp_path, capsys, monkeypatch):
    from arm3dof.commands import tune_pid

    (tmp_path / "src").mkdir()
    monkeypatch.setattr(tune_pid, "tune", lambda *a, **k: pytest.fail("the GA ran"))
    assert tune_pid.main(["--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds the folder 'src'" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src"]


def test_train_rl_outputs_are_one_set(tmp_path, monkeypatch):
    """A policy folder interrupted at config.json keeps its old model and config together."""
    from arm3dof.agents import outputs

    out = tmp_path / "policy"
    out.mkdir()
    for name in outputs.OUTPUT_FILES:
        (out / name).write_text("old")
    (out / "step_joints.png").write_text("evaluate's plot")

    def fail_config(path, obj):
        if Path(path).name == "config.json":
            raise KeyboardInterrupt
        (Path(path)).write_text(json.dumps(obj))

    class Model:
        def save(self, buf):
            buf.write(b"new model")

    monkeypatch.setattr(outputs, "network_from_sb3", lambda m, n: type("N", (), {"save": lambda s, p: None})())
    monkeypatch.setattr(outputs, "write_json", fail_config)
    monkeypatch.setattr(outputs, "plot_training", lambda record, title: b"png")
    record = {
        "episodes": [],
        "evaluations": [],
        "wall_seconds": 1.0,
        "timesteps_done": 1,
        "parameters_sha256": "x",
        "normalization_sha256": None,
        "env_bounds": {},
    }
    monkeypatch.setattr(outputs, "_evaluation_rows", lambda ev: (["a"], []))
    from arm3dof.agents.train import TrainConfig

    with pytest.raises(KeyboardInterrupt):
        outputs.write_outputs(out, Model(), None, TrainConfig(), record, "cmd")
    assert all((out / name).read_text() == "old" for name in outputs.OUTPUT_FILES)
    assert (out / "step_joints.png").read_text() == "evaluate's plot"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy"]


def test_run_command_turns_sigterm_into_cleanup_and_exit_143(tmp_path, capsys):
    from arm3dof.commands._cli import run_command

    dest = _setup(tmp_path)
    before = signal.getsignal(signal.SIGTERM)  # SIG_DFL, or what an earlier test left (ray.init's)

    def body():
        with _io.staged_result(dest, OWN, command="test") as stage:
            (stage / "a.txt").write_bytes(b"half")
            signal.raise_signal(signal.SIGTERM)
        return 0

    assert run_command("arm3dof test", body) == 143
    assert capsys.readouterr().err == "arm3dof test: terminated; no result written\n"
    assert _state(dest) == OLD
    assert sorted(p.name for p in dest.parent.iterdir()) == ["out"]
    assert signal.getsignal(signal.SIGTERM) is before  # put back as it was


def test_report_swaps_each_section_whole(tmp_path, monkeypatch, capsys):
    """A failure at the second section's swap leaves the first new, the second old, neither missing."""
    from arm3dof.commands import report
    from arm3dof.reports import build

    out = tmp_path / "reports"
    for sub in ("tune-pid", "tune-mpc"):
        (out / sub).mkdir(parents=True)
        (out / sub / "result.json").write_text('{"old": true}')
        (out / sub / "report.md").write_text("old")

    def fake(name):
        def section(target, ctx):
            target.mkdir(parents=True, exist_ok=True)
            (target / "result.json").write_text(json.dumps({"new": name}))
            return {}

        return section

    monkeypatch.setitem(build.RUNNERS, "tune-pid", fake("tune-pid"))
    monkeypatch.setitem(build.RUNNERS, "tune-mpc", fake("tune-mpc"))
    real_exchange = _io._exchange
    calls = []

    def second_interrupted(a, b):
        calls.append(b)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_exchange(a, b)

    monkeypatch.setattr(_io, "_exchange", second_interrupted)
    argv = ["--out", str(out), "--only", "tune-pid", "--only", "tune-mpc", "--quiet"]
    assert report.main(argv) == 130
    err = capsys.readouterr().err
    assert err == "arm3dof report: interrupted; written: tune-pid; left as they were: tune-mpc\n"
    assert json.loads((out / "tune-pid" / "result.json").read_text())["new"] == "tune-pid"
    assert not (out / "tune-pid" / "report.md").exists()  # the section is replaced as a whole
    assert (out / "tune-mpc" / "report.md").read_text() == "old"
    assert sorted(p.name for p in out.iterdir()) == ["tune-mpc", "tune-pid"]


def test_report_ctrl_c_in_its_tune_pid_step_is_one_line(tmp_path, monkeypatch, capsys):
    from arm3dof.commands import report
    from arm3dof.reports import build

    out = tmp_path / "reports"
    (out / "tune-pid").mkdir(parents=True)
    (out / "tune-pid" / "result.json").write_text("old")

    def interrupted(target, ctx):
        target.mkdir(parents=True)
        (target / "joints.png").write_text("half")
        raise KeyboardInterrupt

    monkeypatch.setitem(build.RUNNERS, "tune-pid", interrupted)
    assert report.main(["--out", str(out), "--only", "tune-pid", "--quiet"]) == 130
    assert capsys.readouterr().err == "arm3dof report: interrupted; left as they were: tune-pid\n"
    assert sorted(p.name for p in (out / "tune-pid").iterdir()) == ["result.json"]
    assert sorted(p.name for p in out.iterdir()) == ["tune-pid"]


def test_report_cleans_up_a_killed_runs_staging_folder(tmp_path, monkeypatch, capsys):
    from arm3dof.commands import report
    from arm3dof.reports import build

    out = tmp_path / "reports"
    (out / ".report-abc123" / "tune-pid").mkdir(parents=True)  # an older version's staging folder
    dead = subprocess.Popen(["true"])
    dead.wait()
    (out / f".report.stage-{dead.pid}-xyz").mkdir()
    monkeypatch.setitem(build.RUNNERS, "tune-pid", lambda target, ctx: target.mkdir(parents=True) or {})
    assert report.main(["--out", str(out), "--only", "tune-pid", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert ".report-abc123" in err and f".report.stage-{dead.pid}-xyz" in err
    assert sorted(p.name for p in out.iterdir()) == ["provenance.json", "tune-pid"]


def test_concurrent_lock_waits(tmp_path):
    """The lock is exclusive: a second holder waits until the first lets go."""
    dest = tmp_path / "out"
    order = []
    with _io.locked(dest):

        def second():
            with _io.locked(dest):
                order.append("second")

        t = threading.Thread(target=second)
        t.start()
        t.join(0.3)
        order.append("first")
    t.join(5)
    assert order == ["first", "second"]


@pytest.mark.parametrize("sig, rc, word", [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")])
def test_signal_during_the_swap_is_acted_on_after_it(tmp_path, monkeypatch, capsys, sig, rc, word):
    """Issue 34 item 4: a signal in the swap window is held, then ends the command with the new set in place."""
    from arm3dof.commands._cli import run_command

    dest = _setup(tmp_path)
    real_exchange = _io._exchange
    after = []

    def exchange_with_signal(a, b):
        signal.raise_signal(sig)  # arrives in the middle of the swap
        done = real_exchange(a, b)
        after.append(_state(dest))  # still running: the signal waits for the swap to finish
        return done

    monkeypatch.setattr(_io, "_exchange", exchange_with_signal)

    def body():
        _io.write_result_set(dest, NEW, OWN, command="test")
        pytest.fail("the signal was not acted on after the swap")

    assert run_command("arm3dof test", body) == rc
    assert after == [NEW]
    assert _state(dest) == NEW
    assert (dest / "notes.txt").read_bytes() == b"mine"
    assert capsys.readouterr().err == f"arm3dof test: {word} after writing {dest}\n"
    assert sorted(p.name for p in dest.parent.iterdir()) == ["out"]


def test_sigterm_in_the_swap_window_exits_143_in_a_process(tmp_path):
    """The same through a real process and a real SIGTERM (default action): 143, the new set in place."""
    dest = _setup(tmp_path)
    script = tmp_path / "swap.py"
    script.write_text(
        textwrap.dedent(
            """
            import os, signal, sys
            from arm3dof import _io
            real = _io._exchange
            def exchange(a, b):
                os.kill(os.getpid(), signal.SIGTERM)
                return real(a, b)
            _io._exchange = exchange
            _io.write_result_set(sys.argv[1], {"a.txt": b"new-a", "c.txt": b"new-c"}, ("a.txt", "b.txt", "c.txt"),
                                 command="t")
            print("not reached")
            """
        )
    )
    proc = subprocess.run([sys.executable, str(script), str(dest)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == -signal.SIGTERM, proc.stderr
    assert "not reached" not in proc.stdout
    assert _state(dest) == NEW
    assert sorted(p.name for p in dest.parent.iterdir()) == ["out"]


def test_an_old_set_that_cannot_be_removed_is_not_an_error(tmp_path, monkeypatch, capsys):
    """Issue 33 class 3: after the swap, failing to delete the old set is reported, not raised."""
    dest = _setup(tmp_path)
    real_rmtree = shutil.rmtree

    def rmtree(path, *a, **k):
        if ".stage-" in str(path) and not k.get("ignore_errors"):
            raise PermissionError(1, "Operation not permitted", str(path))
        return real_rmtree(path, *a, **k)

    monkeypatch.setattr(shutil, "rmtree", rmtree)
    _io.write_result_set(dest, NEW, OWN, command="test")
    assert _state(dest) == NEW
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "could not remove the previous set" in err


def test_the_up_front_check_probes_the_parent_where_the_swap_happens(tmp_path, monkeypatch):
    """Issue 33 class 10: an --out that exists but whose parent is read-only is refused before any work."""
    from arm3dof.commands._cli import CommandError, check_path

    dest = tmp_path / "ro" / "out"
    dest.mkdir(parents=True)
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if Path(p) == dest.parent else real_access(p, mode))
    with pytest.raises(CommandError, match=r"is not writable \(.*/ro' is not a writable folder"):
        check_path(dest)
    monkeypatch.setattr(os.path, "ismount", lambda p: Path(p) == dest)
    monkeypatch.setattr(os, "access", real_access)
    with pytest.raises(CommandError, match="is a mount point"):
        check_path(dest)


def test_a_nested_destination_waits_for_the_swap_of_its_ancestor(tmp_path):
    """Issue 33 class 10: --out X/Y and --out X lock each other out (X/Y landed in the old X, then deleted)."""
    outer = tmp_path / "X"
    inner = outer / "Y"
    order = []
    with _io.locked(outer):

        def nested():
            with _io.locked(inner):
                order.append("inner")

        t = threading.Thread(target=nested)
        t.start()
        t.join(0.3)
        order.append("outer done")
    t.join(5)
    assert order == ["outer done", "inner"]


def test_the_up_front_check_tries_the_parent(tmp_path, monkeypatch, capsys):
    """Issue 33 class 3: a parent that access() calls writable but is not (immutable) is refused before the work."""
    import tempfile

    from arm3dof.commands import simulate

    def refuse(*a, **k):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(tempfile, "mkdtemp", refuse)
    monkeypatch.setattr(simulate, "simulate", lambda *a, **k: pytest.fail("simulated first"), raising=False)
    assert simulate.main(["--seconds", "0.05", "--out", str(tmp_path / "ro" / "X")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Operation not permitted" in err, err
    assert list(tmp_path.iterdir()) == []


def test_report_removes_a_killed_runs_provenance_temporary(tmp_path, monkeypatch, capsys):
    """Issue 33 class 10: a provenance.json temporary file of a killed run was left behind."""
    from arm3dof.commands import report
    from arm3dof.reports import build

    out = tmp_path / "reports"
    out.mkdir()
    dead = subprocess.Popen(["true"])
    dead.wait()
    (out / f".provenance.json.{dead.pid}-abc.tmp").write_text("{")
    monkeypatch.setitem(build.RUNNERS, "tune-pid", lambda target, ctx: target.mkdir(parents=True) or {})
    assert report.main(["--out", str(out), "--only", "tune-pid", "--quiet"]) == 0
    assert f".provenance.json.{dead.pid}-abc.tmp" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["provenance.json", "tune-pid"]
