"""URDF and MJCF export: Pinocchio and MuJoCo load the files and agree with RigidBodyModel."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from arm3dof import ArmParams, OpenLoop, RigidBodyModel, simulate
from arm3dof.commands import export as export_cmd
from arm3dof.export import MJCF_AXIAL_INERTIA, mjcf, urdf
from arm3dof.model import fk

PARAMS = [ArmParams(), ArmParams(m1=0.7, m2=0.3, m3=1.1, a2=0.4, a3=0.6, d1=0.2, r1=0.05, g=9.7)]


def random_states(rng, n=1000):
    return rng.uniform(-math.pi, math.pi, size=(n, 3)), rng.uniform(-5, 5, size=(n, 3))


# --------------------------------------------------------------------------- URDF / Pinocchio


def _pinocchio(params):
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromXML(urdf(params))
    model.gravity.linear = np.array([0.0, 0.0, -params.g])  # URDF has no gravity; arm3dof's is -g z
    return pin, model, model.createData()


def _pin_q(q):
    # continuous joints: Pinocchio's configuration is (cos q_i, sin q_i) per joint
    return np.column_stack([np.cos(q), np.sin(q)]).ravel()


@pytest.mark.parametrize("params", PARAMS)
def test_urdf_matches_rigid_body_model_in_pinocchio(rng, params):
    pin, pmodel, pdata = _pinocchio(params)
    assert (pmodel.nq, pmodel.nv) == (6, 3)
    ours = RigidBodyModel(params)
    q, qd = random_states(rng)
    M, g, vel = ours.inertia(q), ours.gravload(q), ours.velocity_terms(q, qd)
    worst = np.zeros(3)
    for i in range(len(q)):
        qp = _pin_q(q[i])
        M_pin = pin.crba(pmodel, pdata, qp).copy()
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        g_pin = pin.computeGeneralizedGravity(pmodel, pdata, qp).copy()
        nle = pin.nonLinearEffects(pmodel, pdata, qp, qd[i]).copy()  # C qd + g, friction not included
        worst = np.maximum(
            worst, [np.abs(M_pin - M[i]).max(), np.abs(g_pin - g[i]).max(), np.abs(nle - g[i] - vel[i]).max()]
        )
    print(f"URDF/Pinocchio max |dM| {worst[0]:.2e}, |dg| {worst[1]:.2e}, |d(C qd)| {worst[2]:.2e}")
    assert np.all(worst <= 1e-10), worst


def test_urdf_friction_limits_and_end_effector(rng):
    params = ArmParams()
    pin, pmodel, pdata = _pinocchio(params)
    np.testing.assert_array_equal(pmodel.damping, [params.viscous] * 3)
    np.testing.assert_array_equal(pmodel.friction, [params.coulomb] * 3)
    np.testing.assert_array_equal(pmodel.effortLimit, [params.torque_limit] * 3)
    frame = pmodel.getFrameId("end_effector")
    for q in random_states(rng, 50)[0]:
        pin.framesForwardKinematics(pmodel, pdata, _pin_q(q))
        np.testing.assert_allclose(pdata.oMf[frame].homogeneous, fk(q, params), atol=1e-14)


def test_urdf_is_well_formed_and_documents_its_limits():
    root = ET.fromstring(urdf())
    assert root.tag == "robot"
    assert [j.get("type") for j in root.iter("joint")] == ["continuous"] * 3 + ["fixed"]
    text = urdf()
    assert "sgn(qd)" in text and "velocity limit" in text


# --------------------------------------------------------------------------- MJCF / MuJoCo


def _mujoco(params, **kw):
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_string(mjcf(params, **kw))
    return mujoco, model, mujoco.MjData(model)


def _full_inertia(mujoco, model, data):
    dst = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, dst)  # mujoco >= 4
    except TypeError:
        mujoco.mj_fullM(model, dst, data.qM)  # mujoco 3
    return dst


def _axial_terms(q, qd, I):
    """What the rods' axial inertia I adds, from T_extra = I/2 qd1^2 (sin^2 q2 + sin^2 (q2 + q3)).

    Joint 1 turns each rod about its own axis at qd1 sin(angle of the rod above the horizon);
    Lagrange's equations of T_extra give M11 += I S, h1 += I qd1 dS/dt, h2,3 -= I/2 qd1^2 dS/dq2,3.
    """
    s2, c2 = np.sin(q[1]), np.cos(q[1])
    s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
    dM = np.zeros((3, 3))
    dM[0, 0] = I * (s2**2 + s23**2)
    dh = I * np.array(
        [
            2 * qd[0] * (s2 * c2 * qd[1] + s23 * c23 * (qd[1] + qd[2])),
            -(qd[0] ** 2) * (s2 * c2 + s23 * c23),
            -(qd[0] ** 2) * s23 * c23,
        ]
    )
    return dM, dh


@pytest.mark.parametrize("params", PARAMS)
def test_mjcf_matches_rigid_body_model_in_mujoco(rng, params):
    mujoco, model, data = _mujoco(params)
    ours = RigidBodyModel(params)
    q, qd = random_states(rng)
    M = ours.inertia(q)
    h = ours.bias(q, qd) - ours.friction(qd)  # MuJoCo's qfrc_bias: C qd + g; damping is qfrc_passive
    H = fk(q, params)
    site = model.site("end_effector").id
    raw = np.zeros(4)  # differences before / after adding the documented axial-inertia floor
    worst = np.zeros(4)
    for i in range(len(q)):
        data.qpos[:] = q[i]
        data.qvel[:] = qd[i]
        mujoco.mj_forward(model, data)
        M_mj = _full_inertia(mujoco, model, data)
        dM, dh = _axial_terms(q[i], qd[i], MJCF_AXIAL_INERTIA)
        raw = np.maximum(raw, [np.abs(M_mj - M[i]).max(), np.abs(data.qfrc_bias - h[i]).max(), 0.0, 0.0])
        worst = np.maximum(
            worst,
            [
                np.abs(M_mj - M[i] - dM).max(),
                np.abs(data.qfrc_bias - h[i] - dh).max(),
                np.abs(data.site_xpos[site] - H[i, :3, 3]).max(),
                np.abs(data.site_xmat[site].reshape(3, 3) - H[i, :3, :3]).max(),
            ],
        )
    print(
        f"MJCF/MuJoCo max |dM| {raw[0]:.2e} and |d bias| {raw[1]:.2e} (axial floor {MJCF_AXIAL_INERTIA:g} included); "
        f"without the floor's own terms {worst[0]:.2e}, {worst[1]:.2e}; FK position {worst[2]:.2e}, rotation {worst[3]:.2e}"
    )
    # The floor itself moves M11 by at most 2 I_axial.
    assert raw[0] <= 2 * MJCF_AXIAL_INERTIA * (1 + 1e-3) + 1e-13
    assert np.all(worst <= 1e-10), worst


def test_mjcf_friction_actuators_and_options():
    params = ArmParams()
    mujoco, model, _ = _mujoco(params, dt=5e-4)
    np.testing.assert_array_equal(model.dof_damping, [params.viscous] * 3)
    np.testing.assert_array_equal(model.dof_frictionloss, [params.coulomb] * 3)
    np.testing.assert_array_equal(model.actuator_ctrlrange, [[-40.0, 40.0]] * 3)
    np.testing.assert_array_equal(model.actuator_forcerange, [[-40.0, 40.0]] * 3)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.timestep == 5e-4
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, -params.g])
    assert "frictionloss = Fs" in mjcf() and "mjMINVAL" in mjcf()


def test_mjcf_motor_torque_is_the_joint_torque():
    # With ctrl = tau the MuJoCo acceleration is M^-1 (tau - C qd - g - Fv qd) (no Coulomb term).
    params = ArmParams(coulomb=0.0)
    mujoco, model, data = _mujoco(params)
    ours = RigidBodyModel(params)
    q, qd, tau = np.array([0.3, -0.4, 0.9]), np.array([0.5, -1.0, 2.0]), np.array([5.0, -7.0, 3.0])
    data.qpos[:], data.qvel[:], data.ctrl[:] = q, qd, tau
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.qacc, ours.forward_dynamics(q, qd, tau), rtol=1e-9, atol=1e-9)
    data.ctrl[:] = [100.0, -100.0, 0.0]  # saturated at the torque limit
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.actuator_force, [40.0, -40.0, 0.0])


def test_mujoco_passive_rollout_tracks_our_rk4():
    """2 s of free motion with viscous damping (no Coulomb: frictionloss is a different model).

    MuJoCo's RK4 integrator is the classical four-stage tableau, ours too, on the same ODE
    and step, so the two differ by round-off and the axial-inertia floor only, far below
    the truncation error that either makes. The tolerance is 1 % of our RK4's global error
    at this step, estimated by step doubling (Richardson: |q_dt - q_dt/2| * 16/15); a
    semi-implicit Euler step (MuJoCo's default) would miss it by about 1e5 times.
    """
    params = ArmParams(coulomb=0.0)
    dt, seconds = 1e-3, 2.0
    mujoco, model, data = _mujoco(params, dt=dt)
    q0, qd0 = np.array([0.3, 0.5, -0.7]), np.array([1.0, -0.5, 0.8])
    plant = RigidBodyModel(params)
    ours = simulate(OpenLoop((0.0, 0.0, 0.0)), plant=plant, seconds=seconds, dt=dt, q0=q0, qd0=qd0)
    half = simulate(OpenLoop((0.0, 0.0, 0.0)), plant=plant, seconds=seconds, dt=dt / 2, q0=q0, qd0=qd0)
    trunc_q = np.abs(ours.q - half.q[::2]).max() * 16 / 15
    trunc_qd = np.abs(ours.qd - half.qd[::2]).max() * 16 / 15
    data.qpos[:], data.qvel[:] = q0, qd0
    n = round(seconds / dt)
    q, qd = np.empty((n + 1, 3)), np.empty((n + 1, 3))
    q[0], qd[0] = q0, qd0
    for k in range(n):
        mujoco.mj_step(model, data)
        q[k + 1], qd[k + 1] = data.qpos, data.qvel
    dq, dqd = np.abs(q - ours.q).max(), np.abs(qd - ours.qd).max()
    print(
        f"MuJoCo RK4 vs arm3dof RK4 over {seconds} s: |dq| {dq:.2e} rad, |dqd| {dqd:.2e} rad/s; "
        f"RK4 global error {trunc_q:.2e} rad, {trunc_qd:.2e} rad/s"
    )
    assert np.ptp(ours.q[:, 1]) > 0.1  # it moved
    assert dq <= 0.01 * trunc_q, (dq, trunc_q)
    assert dqd <= 0.01 * trunc_qd, (dqd, trunc_qd)


# --------------------------------------------------------------------------- command


@pytest.mark.parametrize(("fmt", "root"), [("urdf", "robot"), ("mjcf", "mujoco")])
def test_export_command_writes_the_file(tmp_path, capsys, fmt, root):
    out = tmp_path / "sub" / f"arm.{fmt}"
    assert export_cmd.main(["--format", fmt, "--out", str(out)]) == 0
    text = out.read_text()
    assert text == (urdf() if fmt == "urdf" else mjcf())
    assert ET.fromstring(text).tag == root
    assert str(out) in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--format", "sdf", "--out", "x"], "invalid choice: 'sdf'"),
        (["--format", "urdf"], "--out"),
        (["--format", "urdf", "--dt", "0.001", "--out", "x.urdf"], "--dt applies to --format mjcf only"),
        (["--format", "mjcf", "--dt", "-1", "--out", "x.xml"], "must be positive"),
    ],
)
def test_export_command_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, monkeypatch, argv, match):
    monkeypatch.chdir(tmp_path)
    assert export_cmd.main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_export_command_out_is_a_directory(tmp_path, capsys):
    assert export_cmd.main(["--format", "urdf", "--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_export_through_the_cli(tmp_path):
    from arm3dof import cli

    out = tmp_path / "arm.xml"
    assert cli.main(["export", "--format", "mjcf", "--out", str(out)]) == 0
    assert out.read_text() == mjcf()


def test_export_rejects_bad_arguments():
    with pytest.raises(TypeError, match="ArmParams"):
        urdf({"m1": 1.0})
    with pytest.raises(ValueError, match="dt must be a positive"):
        mjcf(dt=0.0)


# --------------------------------------------------------------------------- URDF / PyBullet


@pytest.mark.parametrize("params", PARAMS)
def test_urdf_matches_rigid_body_model_in_pybullet(tmp_path, rng, params):
    """PyBullet (DIRECT mode, inertia from the file) gives RigidBodyModel's M(q) and g(q).

    Without the zero-mass ``<inertial>`` of the end effector PyBullet gives it 1 kg (M off
    by about 2, g by about 9 N m); without ``URDF_USE_INERTIA_FROM_FILE`` it recomputes
    the inertia from the collision cylinders.
    """
    pb = pytest.importorskip("pybullet")
    path = tmp_path / "arm.urdf"
    path.write_text(urdf(params))
    client = pb.connect(pb.DIRECT)
    try:
        robot = pb.loadURDF(str(path), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        pb.setGravity(0.0, 0.0, -params.g, physicsClientId=client)
        assert pb.getNumJoints(robot, physicsClientId=client) == 4  # three continuous, one fixed
        info = [pb.getJointInfo(robot, j, physicsClientId=client) for j in range(3)]
        assert [i[6] for i in info] == [params.viscous] * 3  # damping read; friction is not applied
        ours = RigidBodyModel(params)
        q = random_states(rng, 200)[0]
        M, g = ours.inertia(q), ours.gravload(q)
        zeros = [0.0] * 3
        worst = np.zeros(2)
        for i in range(len(q)):
            qi = [float(v) for v in q[i]]
            M_pb = np.array(pb.calculateMassMatrix(robot, qi, physicsClientId=client))
            g_pb = np.array(pb.calculateInverseDynamics(robot, qi, zeros, zeros, physicsClientId=client))
            worst = np.maximum(worst, [np.abs(M_pb - M[i]).max(), np.abs(g_pb - g[i]).max()])
    finally:
        pb.disconnect(client)
    print(f"URDF/PyBullet max |dM| {worst[0]:.2e}, |dg| {worst[1]:.2e}")
    assert np.all(worst <= 1e-9), worst


def test_urdf_has_visual_and_collision_geometry_and_massless_frames():
    p = ArmParams()
    root = ET.fromstring(urdf(p))
    links = {link.get("name"): link for link in root.iter("link")}
    for name in ("base_link", "link1", "link2", "link3"):
        assert links[name].find("visual/geometry/cylinder") is not None, name
        assert links[name].find("collision/geometry/cylinder") is not None, name
    lengths = [float(links[n].find("visual/geometry/cylinder").get("length")) for n in ("link1", "link2", "link3")]
    assert lengths == [p.d1, p.a2, p.a3]
    for name in ("base_link", "end_effector"):
        assert float(links[name].find("inertial/mass").get("value")) == 0.0
    text = urdf(p)
    assert "PyBullet applies\n     damping" in text and "robotics-toolbox reads friction" in text


def test_mjcf_has_a_light_a_floor_and_a_camera():
    mujoco, model, _ = _mujoco(ArmParams())
    assert model.nlight == 1 and model.ncam == 1 and model.camera("overview").id == 0
    assert model.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE
    np.testing.assert_array_equal(model.geom_contype, 0)  # viewers only: no contacts, no mass
    np.testing.assert_array_equal(model.body_mass[1:], [0.5, 0.5, 0.5])
    assert model.geom_size[model.geom("floor").id][0] > 0


_RENDER = """
import sys, numpy as np, mujoco
from arm3dof.export import mjcf
model = mujoco.MjModel.from_xml_string(mjcf()); data = mujoco.MjData(model)
try:
    renderer = mujoco.Renderer(model, 120, 160)
except Exception as exc:
    print("no GL:", exc); sys.exit(3)
frames = []
for q in ([0.0, 0.0, 0.0], [1.0, 1.2, -0.8]):
    data.qpos[:] = q; mujoco.mj_forward(model, data)
    renderer.update_scene(data, camera="overview"); frames.append(renderer.render().astype(float))
print(frames[0].std(), np.abs(frames[0] - frames[1]).mean())
"""


def test_mjcf_renders_headless_and_shows_the_arm():
    """Off-screen render (EGL) from the file's camera: a lit scene, and the arm moves in it."""
    import os
    import subprocess
    import sys

    pytest.importorskip("mujoco")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.run([sys.executable, "-c", _RENDER], capture_output=True, text=True, env=env, timeout=120)
    if proc.returncode == 3:
        pytest.skip(proc.stdout.strip())
    assert proc.returncode == 0, proc.stderr[-2000:]
    spread, moved = map(float, proc.stdout.split())
    assert spread > 10.0  # not a black (unlit) or empty frame
    assert moved > 0.5  # the arm is in view: moving it changes the picture
