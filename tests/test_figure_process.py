"""tune-pid's report worker: figures and metrics in a child process, the same images and numbers,
a child that loads no numba, started before the simulator, and a fallback."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from arm3dof import OpenLoop, _figure_process, metrics
from arm3dof.control import THESIS_PID_GAINS
from arm3dof.experiments import run_experiment
from arm3dof.tuning import _pid_figures
from arm3dof.tuning._pid_config import TunePIDConfig

needs_two_cores = pytest.mark.skipif(_figure_process.usable_cores() < 2, reason="a child process needs two cores")


def _inputs(config=None):
    from arm3dof import thesis_values as TV
    from arm3dof.tuning._pid_report import figure_inputs, response_runs

    config = TunePIDConfig() if config is None else config
    best = np.geomspace(1.0, 0.6, 6)
    result = type("R", (), {"config": config, "history_best": list(best), "history_mean": list(1.4 * best)})()
    return figure_inputs(result, response_runs(config, dict(TV.PIDGA_GAINS)))


def _renderer(tmp_path, body: str):
    path = tmp_path / "renderer.py"
    path.write_text("import sys, json\n\n\ndef render(spec, arrays):\n" + body)
    return path


def test_request_and_reply_round_trip_without_pickle():
    spec = {"a": 1, "b": [1.5, None], "c": "text"}
    arrays = {"x": np.arange(6.0).reshape(2, 3), "y": np.array([np.nan, np.inf])}
    got_spec, got = _figure_process.decode_request(_figure_process.encode_request(spec, arrays))
    assert got_spec == spec and set(got) == {"x", "y"}
    for name in arrays:
        np.testing.assert_array_equal(got[name], arrays[name])
        assert got[name].dtype == arrays[name].dtype
    images = {"one.png": b"\x89PNG1", "two.png": b"", "three.png": bytes(range(256))}
    metrics = {"run": {"iae": 0.5, "rise_time": float("nan"), "itae": float("inf"), "joints": [{"peak": -1.0}]}}
    got_images, got_metrics = _figure_process.decode_reply(_figure_process.encode_reply(images, metrics))
    assert got_images == images and json.dumps(got_metrics) == json.dumps(metrics)  # NaN, inf kept
    assert _figure_process.decode_reply(_figure_process.encode_reply(images)) == (images, None)
    with pytest.raises(ValueError, match="header says"):
        _figure_process.decode_reply(_figure_process.encode_reply(images)[:-1])
    with pytest.raises(ValueError, match="truncated"):
        _figure_process.decode_reply(b"\x01")


def test_an_object_array_is_refused_not_unpickled():
    data = _figure_process.encode_request({}, {"x": np.array([{"a": 1}], dtype=object)})
    with pytest.raises(ValueError, match="pickle"):
        _figure_process.decode_request(data)


@needs_two_cores
def test_the_child_draws_the_same_images_as_this_process():
    spec, arrays = _inputs()
    job = _figure_process.start(_pid_figures.__file__, spec, arrays)
    assert job is not None
    images = job.result()
    assert job.error is None
    assert images == _pid_figures.render(spec, arrays)
    from arm3dof.tuning._pid_report import FIGURES

    assert tuple(images) == _pid_figures.FIGURE_NAMES == tuple(FIGURES)


@needs_two_cores
def test_the_child_computes_the_same_metrics_as_this_process():
    from arm3dof.metrics import compute_metrics, run_record
    from arm3dof.tuning._pid_report import METRIC_RUNS, metric_runs, response_runs

    config = TunePIDConfig()
    runs = metric_runs(response_runs(config, dict(THESIS_PID_GAINS)))
    assert tuple(runs) == METRIC_RUNS
    # NaN and inf in its document (as tests/test_metrics.py's diverged run)
    runs["diverged"] = run_experiment(OpenLoop(torque=(40.0, 40.0, 40.0)), "step", seconds=60.0, dt=1e-2)
    assert runs["diverged"].diverged
    job = _figure_process.start(_pid_figures.__file__, metrics=True)  # no request yet: it loads and waits
    assert job is not None and not job.sent
    spec, arrays = _inputs()
    job.send(spec, arrays, runs={name: run_record(run) for name, run in runs.items()})
    with pytest.raises(RuntimeError, match="request already"):
        job.send(spec, arrays)
    assert job.result() == _pid_figures.render(spec, arrays), job.error
    assert set(job.metrics) == set(runs)
    for name, run in runs.items():  # the same floats bit for bit (JSON keeps repr), NaN and inf included
        assert json.dumps(job.metrics[name]) == json.dumps(compute_metrics(run)), name
    job.close()


@needs_two_cores
def test_a_child_that_fails_before_reading_its_request_says_why(tmp_path):
    path = tmp_path / "broken.py"
    path.write_text("raise ImportError('no renderer today')\n")
    job = _figure_process.start(path)
    job.send({}, {"x": np.zeros(1_000_000)})  # 8 MB: more than the pipe holds, so the write breaks
    assert job.result() is None
    assert job.error.startswith("exit code 1") and "no renderer today" in job.error, job.error
    job.close()


@needs_two_cores
def test_a_job_never_sent_is_killed_and_reaped_by_close():
    job = _figure_process.start(_pid_figures.__file__, metrics=True)
    assert job.result() is None and job.error == "no request was sent"
    job.close()
    assert job._proc.returncode is not None and job._proc.stdout.closed


@needs_two_cores
def test_a_child_that_does_not_answer_in_time_is_killed(tmp_path):
    job = _figure_process.start(_renderer(tmp_path, "    import time\n    time.sleep(60)\n"), {}, {}, timeout=1.0)
    assert job.result() is None
    assert job.error == "no answer in 1 s"
    assert job._proc.returncode is not None
    job.close()


@needs_two_cores
def test_the_child_loads_neither_arm3dof_nor_numba_and_not_the_current_folder(tmp_path, monkeypatch, capsys):
    # A module named like a dependency in the current folder must not be picked up by the child.
    (tmp_path / "numpy.py").write_text("raise SystemExit('the current folder was searched')\n")
    monkeypatch.chdir(tmp_path)
    body = (
        "    print('drawn')\n"  # what the drawing prints goes to stderr, not into the reply
        "    return {'modules': json.dumps(sorted(sys.modules)).encode(), 'path': json.dumps(sys.path).encode()}\n"
    )
    job = _figure_process.start(_renderer(tmp_path, body), {}, {"x": np.zeros(1)})
    images = job.result()
    assert job.error is None, job.error
    assert capsys.readouterr().err == "drawn\n"  # passed on, as drawing in process would have printed it
    modules = json.loads(images["modules"])
    assert "numpy" in modules
    assert not [m for m in modules if m.split(".")[0] in ("arm3dof", "numba", "scipy", "control", "torch")]
    assert json.loads(images["path"]) == sys.path


@needs_two_cores
def test_a_failing_child_says_why_and_tune_pid_draws_in_process(tmp_path, monkeypatch):
    job = _figure_process.start(_renderer(tmp_path, "    raise RuntimeError('no figures today')\n"), {}, {})
    assert job.result() is None
    assert job.error.startswith("exit code 1") and "no figures today" in job.error

    from arm3dof.tuning import pid

    real_start = _figure_process.start

    def failing(renderer, *args, **kw):
        return real_start(_renderer(tmp_path, "    raise RuntimeError('broken')\n"), *args, **kw)

    monkeypatch.setattr(_figure_process, "start", failing)
    config = TunePIDConfig(population=4, generations=1)
    out = pid.tune_pid_outputs(config, figure_process=True)
    assert out.timing["figures"].startswith("in process (the child process failed: exit code 1")
    reference = pid.tune_pid_outputs(config)
    assert reference.timing["figures"] == "in process"
    assert {k: v for k, v in out.files.items() if k != "result.json"} == {
        k: v for k, v in reference.files.items() if k != "result.json"
    }


def test_without_an_interpreter_there_is_no_child(monkeypatch):
    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    assert _figure_process.start(_pid_figures.__file__, {}, {}) is None
    monkeypatch.setattr(sys, "executable", "")
    assert _figure_process.start(_pid_figures.__file__, {}, {}) is None


def test_one_core_draws_in_process(monkeypatch):
    monkeypatch.setattr(_figure_process, "usable_cores", lambda: 1)
    assert _figure_process.start(_pid_figures.__file__, {}, {}) is None


@needs_two_cores
def test_an_interrupted_report_kills_the_child(monkeypatch):
    from arm3dof.tuning import _pid_gap, pid

    jobs = []
    real_start = _figure_process.start

    def start(*args, **kw):
        jobs.append(real_start(*args, **kw))
        return jobs[-1]

    def interrupted(*args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(_figure_process, "start", start)
    monkeypatch.setattr(_pid_gap, "thesis_gap", interrupted)
    with pytest.raises(KeyboardInterrupt):
        pid.tune_pid_outputs(TunePIDConfig(population=4, generations=1), figure_process=True)
    (job,) = jobs
    assert job._proc.poll() is not None  # killed and reaped, not left drawing


@pytest.mark.parametrize(
    ("module", "allowed"),
    [(_figure_process, {"numpy"}), (_pid_figures, {"numpy", "matplotlib"}), (metrics, {"numpy", "control"})],
    ids=lambda v: getattr(v, "__name__", ""),
)
def test_what_the_child_loads_imports_only_the_standard_library_numpy_matplotlib_and_control(module, allowed):
    import ast
    from pathlib import Path

    tree = ast.parse(Path(module.__file__).read_text())
    for node in ast.walk(tree):  # what type checkers alone read is not run
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            node.body = []
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 0}
    assert not any(isinstance(n, ast.ImportFrom) and n.level > 0 for n in ast.walk(tree))  # no relative imports
    assert names - set(sys.stdlib_module_names) <= allowed, names


_COMMAND = """
import json, os, sys
from arm3dof import _figure_process
real = _figure_process.start
seen = []
def start(*args, **kw):
    seen.append({"numba": "numba" in sys.modules, "pygad": "pygad" in sys.modules, "metrics": kw.get("metrics")})
    return real(*args, **kw)
_figure_process.start = start
from arm3dof.commands.tune_pid import main
rc = main(["--population", "4", "--generations", "1", "--quiet", "--out", sys.argv[1]])
print(json.dumps({"rc": rc, "starts": seen, "omp": os.environ.get("OMP_WAIT_POLICY"),
                  "figures": json.load(open(os.path.join(sys.argv[1], "result.json")))["timing"]["figures"]}))
"""


@needs_two_cores
@pytest.mark.parametrize("user_policy", [None, "active"])
def test_tune_pid_starts_its_worker_before_loading_the_simulator(tmp_path, user_policy):
    import os
    import subprocess

    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if user_policy is not None:
        env["OMP_WAIT_POLICY"] = user_policy
    run = subprocess.run(
        [sys.executable, "-c", _COMMAND, str(tmp_path / "out")], env=env, capture_output=True, text=True, check=True
    )
    doc = json.loads(run.stdout.strip().splitlines()[-1])
    assert doc["rc"] == 0
    # one worker, started before numba and pygad were imported, and the one that made the report
    assert doc["starts"] == [{"numba": False, "pygad": False, "metrics": True}]
    assert doc["figures"] == "child process"
    assert doc["omp"] == (
        user_policy or "passive"
    )  # the GA's OpenMP threads sleep while they wait; a user's value wins


@needs_two_cores
def test_on_bad_input_tune_pid_kills_its_worker_and_writes_nothing(tmp_path, monkeypatch, capsys):
    from arm3dof.commands import tune_pid

    jobs = []
    real_start = _figure_process.start

    def start(*args, **kw):
        jobs.append(real_start(*args, **kw))
        return jobs[-1]

    monkeypatch.setattr(_figure_process, "start", start)
    monkeypatch.setattr(tune_pid, "tune_pid_outputs", lambda *a, **k: pytest.fail("the GA ran"))
    rc = tune_pid.main(["--kp-bounds", "5", "1", "--out", str(tmp_path / "out")])  # refused by validation
    assert rc == 2 and "kp lower bound 5.0 is above its upper bound 1.0" in capsys.readouterr().err
    (job,) = jobs
    assert job._proc.returncode is not None and not job.sent  # killed and reaped, never given work
    assert not (tmp_path / "out").exists()


@needs_two_cores
@pytest.mark.parametrize("plants", [None, 2], ids=["nominal", "robust"])
def test_the_worker_makes_the_report_this_process_would_byte_for_byte(plants):
    from arm3dof.tuning import pid

    config = TunePIDConfig(population=4, generations=2, plants=plants)
    worker = pid.tune_pid_outputs(config, figure_process=True)  # a robust run starts its child after the GA
    here = pid.tune_pid_outputs(config)
    assert worker.timing["figures"] == "child process" and here.timing["figures"] == "in process"
    assert set(worker.files) == set(here.files)
    for name in worker.files:
        if name != "result.json":  # its timing differs
            assert worker.files[name] == here.files[name], name
    a, b = (json.loads(o.files["result.json"]) for o in (worker, here))
    a.pop("timing"), b.pop("timing")
    assert a == b


def _children(pid: int) -> list[int]:
    from pathlib import Path

    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # gone meanwhile
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    """Running (a zombie that init has not reaped yet counts as gone)."""
    from pathlib import Path

    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


@needs_two_cores
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("signame", ["SIGTERM", "SIGKILL"])
def test_a_signal_during_the_ga_leaves_no_worker_behind(tmp_path, signame):
    import signal
    import subprocess
    import time

    code = "import sys; from arm3dof.commands.tune_pid import main; sys.exit(main())"
    argv = ["--generations", "400", "--out", str(tmp_path / "out")]  # a GA of several seconds
    proc = subprocess.Popen([sys.executable, "-c", code, *argv], stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()  # one line per generation off a terminal: the GA is running
        assert line.startswith("generation   0/400"), line
        workers = _children(proc.pid)
        assert len(workers) == 1, workers  # the report worker, waiting for its request
        proc.send_signal(getattr(signal, signame))
        proc.stderr.read()
        rc = proc.wait(timeout=60)
    finally:
        proc.kill()
        proc.wait()
    assert rc == (143 if signame == "SIGTERM" else -9)
    deadline = time.monotonic() + 30  # SIGKILL: the orphan reads the end of its input and exits
    while _alive(workers[0]) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(workers[0])
    assert not (tmp_path / "out").exists()
