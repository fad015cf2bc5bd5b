"""tune-pid's figures in a child process: the same images, a child that loads no numba, and a fallback."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from arm3dof import _figure_process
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
    assert _figure_process.decode_images(_figure_process.encode_images(images)) == images
    with pytest.raises(ValueError, match="header says"):
        _figure_process.decode_images(_figure_process.encode_images(images)[:-1])
    with pytest.raises(ValueError, match="truncated"):
        _figure_process.decode_images(b"\x01")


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

    def failing(renderer, spec, arrays, **kw):
        return real_start(_renderer(tmp_path, "    raise RuntimeError('broken')\n"), spec, arrays, **kw)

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


@pytest.mark.parametrize("module", [_figure_process, _pid_figures], ids=lambda m: m.__name__)
def test_what_the_child_loads_imports_only_the_standard_library_numpy_and_matplotlib(module):
    import ast
    from pathlib import Path

    tree = ast.parse(Path(module.__file__).read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 0}
    assert not any(isinstance(n, ast.ImportFrom) and n.level > 0 for n in ast.walk(tree))  # no relative imports
    assert names - set(sys.stdlib_module_names) <= {"numpy", "matplotlib"}, names
