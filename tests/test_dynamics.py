"""The two dynamics models: thesis transcription, rigid-body physics, Pinocchio cross-check."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from arm3dof import ArmParams, OpenLoop, RigidBodyModel, ThesisModel, make_model, simulate
from arm3dof.model import _kernels as K

ROOT = Path(__file__).resolve().parents[1]


def appendix_fcn1(q, qd, u):
    """Literal transcription of the thesis's Appendix B ``fcn1`` (sin/cos of multiple angles as printed)."""
    _, q2, q3 = q
    q1dot, q2dot, q3dot = qd
    g, r1, a2, a3, m1, m2, m3 = 9.81, 0.075, 0.5, 0.5, 0.5, 0.5, 0.5
    cos, sin = math.cos, math.sin
    m11 = (
        m1 * r1**2
        + m2 * a2**2 * (cos(q2)) ** 2 / 4
        + m3 * a3**2 * (cos(q2 + q3)) ** 2 / 4
        + m3 * a2**2 * (cos(q2)) ** 2
        + m2 * a2 * a3 * cos(q2) * cos(q2 + q3) / 2
    )
    m22 = m2 * a2**2 / 4 + m3 * a2**2 + m3 * a3**2 / 4 + m3 * a2 * a3 * cos(q3)
    m23 = m3 * a2 * a3 * cos(q3) / 2 + m3 * a3**2 / 4
    m32 = -m3 * a2 * a3 * cos(q3) / 2 - m3 * a3**2 / 4
    m33 = m3 * a3**2 / 3
    M = np.array([[m11, 0, 0], [0, m22, m23], [0, m32, m33]])
    g2 = m2 * a2 * g * cos(q2) / 2 + m3 * a2 * g * cos(q2) + m3 * a3 * g * cos(q2 + q3) / 2
    g3 = m3 * a3 * g * cos(q2 + q3) / 2
    gvec = np.array([0.0, g2, g3])
    b11 = (
        -m2 * a2**2 * sin(2 * q2) / 4
        - m3 * a2**2 * sin(2 * q2)
        - m3 * a2 * a3 * sin((2 * q2) + q3)
        - m3 * a2**2 * sin(2 * (q2 + q3)) / 4
    ) * q1dot * q2dot + (-m3 * a2 * a3 * cos(q2) * sin(q2 + q3) - m3 * a3**2 * sin(2 * (q2 + q3)) / 4) * q1dot * q3dot
    b21 = (-m2 * a2 * a3 * sin(q3)) * q2dot * q3dot
    b31 = (m3 * a2 * a3 * sin(q3) / 2) * q2dot * q3dot
    c11 = 2.66 * q1dot + 0.04 * np.sign(q1dot)
    c21 = (
        (
            m2 * a2**2 * sin(2 * q2) / 8
            + m3 * a2**2 * sin(2 * q2) / 2
            + a2 * a3 * m3 * sin((2 * q2) + q3) / 2
            + m3 * a3**2 * sin(2 * (q2 + q3)) / 8
        )
        * q1dot**2
        + (-m3 * a2 * a3 * sin(q3) / 2) * q3dot
        + 2.66 * q2dot
        + 0.04 * np.sign(q2dot)
    )
    c31 = (
        (m3 * a3 * sin(q2 + q3) * a2 * cos(q2) / 2 + m3 * a3 * sin(q2 + q3) * a3 * cos(q2 + q3) / 4) * q2dot**2
        + 2.66 * q3dot
        + 0.04 * np.sign(q3dot)
    )
    h = np.array([b11, b21, b31]) + np.array([c11, c21, c31]) + gvec
    return M, h, np.linalg.inv(M) @ (np.asarray(u) - h)


def random_states(rng, n=1000):
    q = rng.uniform(-math.pi, math.pi, size=(n, 3))
    qd = rng.uniform(-5, 5, size=(n, 3))
    tau = rng.uniform(-40, 40, size=(n, 3))
    return q, qd, tau


def test_thesis_model_equals_appendix_code(rng):
    model = ThesisModel()
    q, qd, tau = random_states(rng, 1000)
    M = model.inertia(q)
    h = model.bias(q, qd)
    qdd = model.forward_dynamics(q, qd, tau)
    tau_back = model.inverse_dynamics(q, qd, qdd)
    for i in range(len(q)):
        M_ref, h_ref, qdd_ref = appendix_fcn1(q[i], qd[i], tau[i])
        np.testing.assert_allclose(M[i], M_ref, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(h[i], h_ref, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(qdd[i], qdd_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tau_back, tau, atol=1e-9)


def test_thesis_model_is_not_physical():
    # Kept as printed: M is not symmetric (m32 = -m23).
    M = ThesisModel().inertia([0.1, 0.2, 0.3])
    assert M[1, 2] > 0 and M[2, 1] == pytest.approx(-M[1, 2])


def _pinocchio_model(params: ArmParams):
    pin = pytest.importorskip("pinocchio")
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -params.g])
    se3 = pin.SE3
    rot_x90 = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    j1 = model.addJoint(0, pin.JointModelRZ(), se3.Identity(), "joint1")
    I1 = params.m1 * params.r1**2
    model.appendBodyToJoint(j1, pin.Inertia(params.m1, np.zeros(3), np.diag([I1 / 2, I1 / 2, I1])), se3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRZ(), se3(rot_x90, np.array([0.0, 0.0, params.d1])), "joint2")
    rod2 = params.m2 * params.a2**2 / 12
    model.appendBodyToJoint(
        j2, pin.Inertia(params.m2, np.array([params.a2 / 2, 0, 0]), np.diag([0.0, rod2, rod2])), se3.Identity()
    )
    j3 = model.addJoint(j2, pin.JointModelRZ(), se3(np.eye(3), np.array([params.a2, 0.0, 0.0])), "joint3")
    rod3 = params.m3 * params.a3**2 / 12
    model.appendBodyToJoint(
        j3, pin.Inertia(params.m3, np.array([params.a3 / 2, 0, 0]), np.diag([0.0, rod3, rod3])), se3.Identity()
    )
    return pin, model, model.createData()


@pytest.mark.parametrize("params", [ArmParams(), ArmParams(m1=0.7, m2=0.3, m3=1.1, a2=0.4, a3=0.6, d1=0.2)])
def test_rigid_body_matches_pinocchio(rng, params):
    pin, pmodel, pdata = _pinocchio_model(params)
    ours = RigidBodyModel(params)
    q, qd, _ = random_states(rng, 1000)
    M = ours.inertia(q)
    g = ours.gravload(q)
    vel = ours.velocity_terms(q, qd)
    for i in range(len(q)):
        M_pin = pin.crba(pmodel, pdata, q[i]).copy()
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        g_pin = pin.computeGeneralizedGravity(pmodel, pdata, q[i]).copy()
        nle = pin.rnea(pmodel, pdata, q[i], qd[i], np.zeros(3)).copy()
        np.testing.assert_allclose(M[i], M_pin, atol=1e-10)
        np.testing.assert_allclose(g[i], g_pin, atol=1e-10)
        np.testing.assert_allclose(vel[i], nle - g_pin, atol=1e-10)


def test_rigid_body_inertia_symmetric_positive_definite(rng):
    q, _, _ = random_states(rng, 1000)
    M = RigidBodyModel().inertia(q)
    np.testing.assert_allclose(M, np.swapaxes(M, -1, -2), atol=1e-15)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_rigid_body_passivity(rng):
    # Mdot - 2C is skew-symmetric (Christoffel-symbol Coriolis matrix).
    model = RigidBodyModel()
    q, qd, _ = random_states(rng, 1000)
    eps = 1e-6
    Mdot = (model.inertia(q + eps * qd) - model.inertia(q - eps * qd)) / (2 * eps)
    N = Mdot - 2 * model.coriolis(q, qd)
    np.testing.assert_allclose(N, -np.swapaxes(N, -1, -2), atol=1e-7)
    np.testing.assert_allclose(
        np.einsum("nij,nj->ni", model.coriolis(q, qd), qd), model.velocity_terms(q, qd), atol=1e-12
    )


def _free_motion(model, seconds=10.0, dt=1e-3):
    frictionless = type(model)(model.params.replace(viscous=0.0, coulomb=0.0))
    q0 = np.array([0.3, 0.5, -0.7])
    qd0 = np.array([1.0, -0.5, 0.8])
    res = simulate(OpenLoop((0.0, 0.0, 0.0)), plant=frictionless, seconds=seconds, dt=dt, q0=q0, qd0=qd0)
    return frictionless, res


def test_rigid_body_conserves_energy():
    model, res = _free_motion(RigidBodyModel())
    E = model.energy(res.q, res.qd)
    assert np.ptp(E) <= 1e-6
    assert np.ptp(res.q[:, 1]) > 0.5  # it really moved


def test_thesis_model_does_not_conserve_energy():
    # The thesis model's inconsistencies (notes section 3) show up as an energy drift.
    model, res = _free_motion(ThesisModel())
    E = RigidBodyModel(model.params).energy(res.q, res.qd)
    assert np.ptp(E) > 1e-2


@pytest.mark.parametrize("name", ["thesis", "rigid_body"])
def test_open_loop_constant_torque_leaves_rest(name):
    # Fig. 5.2: 5 N m on every joint, no controller: finite but not at rest.
    res = simulate(OpenLoop((5.0, 5.0, 5.0)), plant=name, seconds=5.0)
    assert not res.diverged
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.qd))
    assert np.max(np.abs(res.q[-1])) > 0.1


def test_friction_formula():
    model = ThesisModel()
    np.testing.assert_allclose(model.friction([1.0, -2.0, 0.0]), [2.66 + 0.04, -5.32 - 0.04, 0.0])


def test_inverse_forward_round_trip_rigid_body(rng):
    model = RigidBodyModel()
    q, qd, tau = random_states(rng, 200)
    np.testing.assert_allclose(model.inverse_dynamics(q, qd, model.forward_dynamics(q, qd, tau)), tau, atol=1e-9)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("a2", -0.5, "a2 must be positive"),
        ("m3", 0.0, "m3 must be positive"),
        ("g", math.nan, "g must be finite"),
        ("viscous", -1.0, "viscous must be non-negative"),
        ("torque_limit", math.inf, "torque_limit must be finite"),
    ],
)
def test_params_validation(field, value, match):
    with pytest.raises(ValueError, match=match):
        ArmParams(**{field: value})


def test_params_defaults_and_frozen():
    p = ArmParams()
    assert (p.d1, p.a2, p.a3, p.m1, p.r1, p.viscous, p.coulomb, p.torque_limit) == (
        0.15,
        0.5,
        0.5,
        0.5,
        0.075,
        2.66,
        0.04,
        40.0,
    )
    with pytest.raises(AttributeError):
        p.a2 = 1.0  # type: ignore[misc]
    assert ArmParams.from_array(p.to_array()) == p


@pytest.mark.parametrize("bad", [[0.0, 0.0], [np.nan, 0.0, 0.0]])
def test_model_bad_input(bad):
    with pytest.raises(ValueError, match="q must"):
        ThesisModel().inertia(bad)


def test_make_model():
    assert isinstance(make_model("rigid_body"), RigidBodyModel)
    with pytest.raises(ValueError, match="unknown model 'puma'"):
        make_model("puma")


def test_block_structure_of_both_models(rng):
    # The kernels solve M x = r assuming M01 = M02 = M10 = M20 = 0; check it for both models.
    q, _, _ = random_states(rng, 100)
    for model in (ThesisModel(), RigidBodyModel()):
        M = model.inertia(q)
        assert np.all(M[:, 0, 1:] == 0) and np.all(M[:, 1:, 0] == 0)
    assert K.KERNEL_PARAM_SIZE == len(ArmParams().kernel_array())


def test_generated_rigid_body_terms_are_up_to_date():
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "derive_rigid_body.py"), "--print"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out == (ROOT / "arm3dof" / "model" / "_rigid_body_terms.py").read_text()
