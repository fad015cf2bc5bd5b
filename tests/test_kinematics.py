"""Forward/inverse kinematics and the Jacobian (thesis eqs. 3.29-3.43, chapter 5 checks)."""

import math

import numpy as np
import pytest

from arm3dof import fk, ik, jacobian
from arm3dof.model import ArmParams, UnreachableError, position


def test_fk_thesis_pose():
    # Chapter 5, Peter Corke's toolbox at theta = (pi/2, -pi/6, -pi/4).
    H = fk([math.pi / 2, -math.pi / 6, -math.pi / 4])
    np.testing.assert_allclose(H[:3, 3], [0.0, 0.5624, -0.5830], atol=5e-5)
    np.testing.assert_allclose(H[:3, :3], [[0, 0, 1], [0.2588, 0.9659, 0], [-0.9659, 0.2588, 0]], atol=5e-5)


def test_fk_zero_pose():
    np.testing.assert_allclose(fk([0, 0, 0]), [[1, 0, 0, 1], [0, 0, -1, 0], [0, 1, 0, 0.15], [0, 0, 0, 1]], atol=1e-12)


def test_fk_rotation_is_orthonormal_and_batched(rng):
    q = rng.uniform(-math.pi, math.pi, size=(4, 5, 3))
    H = fk(q)
    assert H.shape == (4, 5, 4, 4)
    R = H[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(H[1, 2], fk(q[1, 2]))


def test_ik_of_zero_pose_is_zero():
    # The thesis's ikine check.
    np.testing.assert_allclose(ik(position([0.0, 0.0, 0.0])), [0, 0, 0], atol=1e-7)


@pytest.mark.parametrize("elbow", ["up", "down"])
def test_ik_round_trip(rng, elbow):
    q = rng.uniform([-math.pi, -math.pi, 0.05], [math.pi, math.pi, math.pi - 0.05], size=(2000, 3))
    if elbow == "up":
        q[:, 2] = -q[:, 2]
    p = position(q)
    q_ik = ik(p, elbow=elbow)
    np.testing.assert_allclose(position(q_ik), p, atol=1e-10)
    assert np.all(q_ik[:, 2] <= 1e-12) if elbow == "up" else np.all(q_ik[:, 2] >= -1e-12)


def test_ik_branches_differ():
    p = position([0.3, 0.2, -0.8])
    up, down = ik(p, "up"), ik(p, "down")
    np.testing.assert_allclose(up, [0.3, 0.2, -0.8], atol=1e-10)
    assert down[2] > 0
    np.testing.assert_allclose(position(down), p, atol=1e-12)


@pytest.mark.parametrize("point", [[2.0, 0.0, 0.15], [0.0, 0.0, 1.2], [0.0, 0.0, 0.15 + 1.0 + 1e-6]])
def test_ik_unreachable_raises(point):
    with pytest.raises(UnreachableError, match="unreachable"):
        ik(point)


def test_ik_unreachable_with_short_forearm():
    params = ArmParams(a3=0.2)
    with pytest.raises(UnreachableError, match=r"\[0.3, 0.7\]"):
        ik([0.05, 0.0, 0.15], params=params)


def test_ik_bad_elbow():
    with pytest.raises(ValueError, match="elbow"):
        ik([0.5, 0.0, 0.3], elbow="sideways")  # type: ignore[arg-type]


def test_jacobian_matches_finite_differences(rng):
    q = rng.uniform(-math.pi, math.pi, size=(200, 3))
    J = jacobian(q)
    eps = 1e-6
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = eps
        fd = (position(q + dq) - position(q - dq)) / (2 * eps)
        np.testing.assert_allclose(J[:, :, j], fd, atol=1e-8)


@pytest.mark.parametrize("bad", [[0.0, 0.0], [[1.0, 2.0]], [np.nan, 0, 0], [0, np.inf, 0]])
def test_bad_joint_input(bad):
    with pytest.raises(ValueError, match="q must"):
        fk(bad)
    with pytest.raises(ValueError, match="q must"):
        jacobian(bad)


def test_ik_bad_position():
    with pytest.raises(ValueError, match="position must be finite"):
        ik([np.nan, 0.0, 0.0])
