"""Issue 18, section 3: the model API never returns NaN silently; messages name the bad value."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import arm3dof  # noqa: F401  (registers the environment)
from arm3dof import ArmParams, MPCController, PIDController, ThesisModel, fk, make_model, simulate
from arm3dof.model import jacobian

ZERO = [0.0, 0.0, 0.0]


@pytest.mark.parametrize("model", ["thesis", "rigid_body"])
@pytest.mark.parametrize(
    "call, match",
    [
        (lambda m: m.forward_dynamics(ZERO, ZERO, [1e308] * 3), "tau must be within"),
        (lambda m: m.forward_dynamics(ZERO, [1e200] * 3, ZERO), "qd must be within"),
        (lambda m: m.forward_dynamics(ZERO, [1e154] * 3, ZERO), "qd must be within"),
        (lambda m: m.bias(ZERO, [1e200] * 3), "qd must be within"),
        (lambda m: m.inertia([1e308] * 3), "q must be within"),
    ],
)
def test_huge_inputs_raise_instead_of_nan(model, call, match):
    with pytest.raises(ValueError, match=match):
        call(make_model(model))


@pytest.mark.parametrize("model", ["thesis", "rigid_body"])
def test_the_largest_accepted_inputs_give_finite_results(model):
    m = make_model(model)
    assert np.all(np.isfinite(m.forward_dynamics([1e6] * 3, [1e6] * 3, [1e12] * 3)))
    assert np.all(np.isfinite(m.bias([1e6] * 3, [1e6] * 3)))


def test_fk_rejects_huge_angles_and_wrong_params():
    with pytest.raises(ValueError, match=r"q must be within .*1e\+308"):
        fk([1e308] * 3)
    with pytest.raises(TypeError, match=r"params must be an ArmParams, got \{\}"):
        fk(ZERO, params={})
    with pytest.raises(TypeError, match=r"got \{\}"):
        jacobian(ZERO, params={})


@pytest.mark.parametrize(
    "field, value",
    [("a2", 1e200), ("a3", 1e-200), ("m1", 1e-320), ("m2", 1e-320), ("d1", 1e9), ("torque_limit", 1e300)],
)
def test_arm_params_are_bounded_to_physical_ranges(field, value):
    with pytest.raises(ValueError, match=rf"ArmParams\.{field} must be within .*got {value!r}".replace("+", r"\+")):
        ArmParams(**{field: value})


def test_a_kernel_exception_never_escapes_as_system_error():
    from arm3dof.simulation import _kernel_errors

    with pytest.raises(ValueError, match="ZeroDivisionError"):
        with _kernel_errors():
            try:
                raise ZeroDivisionError("division by zero")
            except ZeroDivisionError as exc:
                raise SystemError("CPUDispatcher(closed_loop_batch) returned a result with an exception set") from exc
    assert np.all(np.isfinite(ThesisModel(ArmParams(a3=1e-4)).inertia(ZERO)))  # the smallest link, finite


@pytest.mark.parametrize(
    "call, words",
    [
        (lambda: PIDController(kp="abc"), ["kp", "'abc'"]),
        (lambda: simulate(MPCController(), seconds=0.01, disturbance="noise", seed=-1), ["seed", "-1"]),
        (lambda: simulate(MPCController(), seconds=0.01, reference=lambda t: (0.0, 0.0)), ["reference", "(0.0, 0.0)"]),
        (lambda: gym.make("Arm3DOF-v0").reset(options={"target": "abc"}), ["target", "'abc'"]),
    ],
)
def test_messages_name_the_bad_value(call, words):
    with pytest.raises((ValueError, TypeError)) as info:
        call()
    for word in words:
        assert word in str(info.value)
