"""Issue 33 class 1: every size limit (``arm3dof.limits``) is checked before any allocation, at every entry point.

Each case was a traceback, an ``OverflowError``, minutes of work or an out-of-memory kill
before: it is now a ``ValueError`` naming the value (exit 2 with one line from a command),
raised before the expensive part runs (the GA, the tables, the QP build).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from arm3dof import limits


def test_check_steps_is_overflow_free():
    assert limits.check_steps(5.0, 1e-3) == 5000
    for seconds, dt in ((1e5, 1e-3), (5.0, 1e-300), (1e308, 1e-3), (float("inf"), 1.0)):
        with pytest.raises(ValueError, match=f"at most {limits.MAX_STEPS}"):
            limits.check_steps(seconds, dt)
    with pytest.raises(ValueError, match="x 2 runs"):
        limits.check_steps(limits.MAX_STEPS * 1e-3, 1e-3, runs=2)


@pytest.mark.parametrize("value", [True, 1.5, "3", None])
def test_check_count_refuses_non_integers(value):
    with pytest.raises(ValueError, match="must be an integer"):
        limits.check_count("n", value, 1, 10)


@pytest.mark.parametrize("flags", [["--horizon", "1e5"], ["--dt", "1e-9"], ["--horizon", "1e9"]])
def test_tune_pid_refuses_too_many_steps_before_the_ga(flags, capsys, monkeypatch, tmp_path):
    from arm3dof.commands import tune_pid

    monkeypatch.setattr(tune_pid, "tune", lambda *a, **k: pytest.fail("the GA ran"))
    t0 = time.perf_counter()
    assert tune_pid.main([*flags, "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"at most {limits.MAX_STEPS}" in err, err
    assert time.perf_counter() - t0 < 60  # no reference table of 1e8 steps was built
    assert not (tmp_path / "o").exists()


def test_tune_pid_config_refuses_too_many_plants():
    from arm3dof.tuning.pid import TunePIDConfig

    with pytest.raises(ValueError, match=f"plants must be at most {limits.MAX_PLANTS}"):
        TunePIDConfig(plants=limits.MAX_PLANTS + 1)


def test_robustness_refuses_too_many_plants(capsys):
    from arm3dof.commands import robustness
    from arm3dof.robust import draw_plants

    assert robustness.main(["--plants", str(limits.MAX_PLANTS + 1)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"at most {limits.MAX_PLANTS}" in err
    with pytest.raises(ValueError, match=f"at most {limits.MAX_PLANTS}"):
        draw_plants(limits.MAX_PLANTS + 1, 0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"episode_seconds": 1e5}, "at most"),
        ({"integration_dt": 1e-300}, "at most"),
        ({"episode_seconds": 1e308}, "at most"),
        ({"control_period": 2.0, "episode_seconds": 10.0}, "control_period must be at most"),
        ({"reward_weights": {"tracking": 1e308}}, "must be at most"),
        ({"reference": lambda t: (np.full(3, 1e300), np.zeros(3))}, "reaches"),
    ],
)
def test_env_constructor_refuses_what_cannot_be_finite_or_allocated(kwargs, match):
    from arm3dof.envs.arm import Arm3DOFEnv

    with pytest.raises(ValueError, match=match):
        Arm3DOFEnv(**kwargs)


def test_vector_env_refuses_too_many_environments():
    from arm3dof.envs.vector import Arm3DOFVectorEnv

    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=f"num_envs must be at most {limits.MAX_ENVS}"):
        Arm3DOFVectorEnv(num_envs=limits.MAX_ENVS + 1)
    assert time.perf_counter() - t0 < 10  # refused before any copy is made


def test_env_reset_refuses_boolean_targets():
    from arm3dof.envs.arm import Arm3DOFEnv

    env = Arm3DOFEnv()
    with pytest.raises(ValueError, match="options\\['target'\\]"):
        env.reset(options={"target": [True, False, True]})
    env.reset(options={"target": [1, 0, 1]})  # integers are numbers


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"horizon": 3000}, f"horizon must be at most {limits.MAX_MPC_HORIZON}"),
        ({"horizon": 10**6}, f"horizon must be at most {limits.MAX_MPC_HORIZON}"),
        ({"control_period": 1e300}, "control_period must be at most"),
    ],
)
def test_constrained_mpc_refuses_sizes_before_building_its_qp(kwargs, match, capfd):
    from arm3dof.control.cmpc import ConstrainedMPC

    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=match):
        ConstrainedMPC(**kwargs)
    assert time.perf_counter() - t0 < 5
    assert capfd.readouterr().out == ""  # OSQP printed its non-convexity error to stdout
