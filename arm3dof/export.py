"""The arm as URDF and MJCF text, for Pinocchio, MuJoCo, PyBullet, robotics-toolbox and rl-zoo3 users.

Both files describe :class:`arm3dof.model.RigidBodyModel` (not the thesis's appendix
equations, which no rigid-body tool can represent, see ``ThesisModel``):

1. Geometry: the thesis's standard Denavit-Hartenberg table (Table 3.1),
   ``Rz(q1) Tz(d1) Rx(90 deg) . Rz(q2) Tx(a2) . Rz(q3) Tx(a3)``. Each joint turns about the
   z axis of its own frame; the end-effector frame sits at ``Tx(a3)`` in link 3's frame
   and equals :func:`arm3dof.model.fk`.
2. Inertia: link 1 has mass m1 on the base axis and ``m1 r1^2`` about it (a thin ring of
   radius r1, so ``m1 r1^2 / 2`` about the two other axes, which joint 1 never turns);
   links 2 and 3 are uniform slender rods, centre of mass at mid-length,
   ``m a^2 / 12`` about the two axes across the rod and nothing about the rod's own axis.
3. Friction: viscous ``Fv qd`` and Coulomb ``Fs sgn(qd)`` on every joint (eq. 3.74).
4. Actuators: a torque source on each joint, saturated at ``|tau| <= torque_limit`` (eq. 4.12).

What each format cannot say exactly
-----------------------------------
* URDF: ``<dynamics damping friction>`` carries Fv and Fs, but what a consumer does with
  them is its own: Pinocchio stores them in ``model.damping`` / ``model.friction`` and
  leaves them out of ``rnea``/``nle``; PyBullet applies ``damping`` as a viscous joint
  torque in its simulation and ignores ``friction``; robotics-toolbox reads ``friction``
  as its viscous coefficient and ignores ``damping``. The end effector (and the fixed
  base) carry a zero-mass ``<inertial>``: without one PyBullet gives a link 1 kg and
  1 kg m^2. The visual and collision geometry (a base disc, a cylinder of radius r1 and
  height d1 for link 1, rods of :func:`rod_radius` along links 2 and 3) is for viewers
  and contact only: PyBullet recomputes the inertia from the collision shapes unless it
  is loaded with ``flags=pybullet.URDF_USE_INERTIA_FROM_FILE``. The joints are
  ``continuous`` (the arm has no joint stops); Pinocchio represents such a joint by
  (cos q, sin q), so its configuration vector has 6 entries for 3 velocities. URDF requires
  a velocity limit; the model has none, so arm3dof's runaway threshold
  (:data:`arm3dof.model._kernels.DIVERGENCE_RATE`) is written. The rods' zero axial
  inertia is written as zero (URDF and Pinocchio accept it).
* MJCF: MuJoCo rejects a moving body whose principal inertia is below ``mjMINVAL``
  (1e-15), so the rods' axial inertia is written as :data:`MJCF_AXIAL_INERTIA`
  (1e-12 kg m^2). This adds at most that much to any entry of M(q) (it enters M11 as
  ``1e-12 (sin^2 q2 + sin^2 (q2 + q3))``). ``damping`` is exactly ``Fv qd`` (a passive
  force), but ``frictionloss`` is not ``Fs sgn(qd)``: MuJoCo solves dry friction as a
  soft constraint force of magnitude at most Fs, which holds a joint at rest instead of
  chattering, and is regularised (``solreffriction``), so trajectories with Coulomb
  friction differ from arm3dof's sign-held-per-step term. The torque limit is both the
  motors' ``ctrlrange`` and ``forcerange``. The file sets ``integrator="RK4"`` with
  ``timestep`` = ``dt`` (default 1 ms), the integrator and step of :func:`arm3dof.simulate`.
  Its geoms (the same shapes as the URDF's, a floor, a light and the camera ``overview``)
  have no mass and no contacts, so they change nothing in the dynamics.

Both generated files repeat these notes in comments.
"""

from __future__ import annotations

import math

from arm3dof.model.compiled import DIVERGENCE_RATE
from arm3dof.model.params import ArmParams

__all__ = ["FORMATS", "MJCF_AXIAL_INERTIA", "mjcf", "rod_radius", "urdf"]

#: Formats of :func:`arm3dof.export` functions and of ``arm3dof export --format``.
FORMATS = ("urdf", "mjcf")

#: [kg m^2] the rods' inertia about their own axis in MJCF (zero in the model; MuJoCo needs > 1e-15).
MJCF_AXIAL_INERTIA = 1e-12


def _f(x: float) -> str:
    """Format a float so that it reads back as the same double."""
    return repr(float(x))


def rod_radius(params: ArmParams) -> float:
    """[m] radius of the drawn rods of links 2 and 3: a third of link 1's radius r1.

    The model's rods are lines (no thickness enters the dynamics); this only makes them
    visible in a viewer, in proportion to the arm.
    """
    return params.r1 / 3.0


def _params(params: ArmParams | None) -> ArmParams:
    if params is None:
        return ArmParams()
    if not isinstance(params, ArmParams):
        raise TypeError(f"params must be an ArmParams, got {type(params).__name__}")
    return params


def _parameter_comment(p: ArmParams) -> str:
    return (
        f"d1={p.d1!r} a2={p.a2!r} a3={p.a3!r} m m1={p.m1!r} m2={p.m2!r} m3={p.m3!r} kg r1={p.r1!r} m "
        f"g={p.g!r} m/s^2 Fv={p.viscous!r} N m s/rad Fs={p.coulomb!r} N m torque_limit={p.torque_limit!r} N m"
    )


def urdf(params: ArmParams | None = None) -> str:
    """Return the arm as a URDF document (see the module docstring for what URDF cannot say).

    Parameters
    ----------
    params
        Physical parameters; None: the thesis's (:class:`ArmParams` defaults).

    Returns
    -------
    str
        URDF text: links ``base_link``, ``link1``-``link3``, ``end_effector``; continuous
        joints ``joint1``-``joint3`` with ``<dynamics damping=Fv friction=Fs>`` and
        ``<limit effort=torque_limit>``; gravity is the consumer's (URDF has no gravity),
        ``-g`` along the base z axis in arm3dof.

    Examples
    --------
    >>> import pinocchio as pin  # doctest: +SKIP
    >>> model = pin.buildModelFromXML(urdf())  # doctest: +SKIP
    """
    p = _params(params)
    I1 = p.m1 * p.r1**2
    rod2 = p.m2 * p.a2**2 / 12.0
    rod3 = p.m3 * p.a3**2 / 12.0
    half_pi = _f(math.pi / 2.0)

    def inertial(mass: float, com_x: float, ixx: float, iyy: float, izz: float) -> str:
        return (
            "    <inertial>\n"
            f'      <origin xyz="{_f(com_x)} 0 0" rpy="0 0 0"/>\n'
            f'      <mass value="{_f(mass)}"/>\n'
            f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>\n'
            "    </inertial>\n"
        )

    def shape(xyz: str, rpy: str, geometry: str) -> str:
        # the same shape as <visual> and <collision> (no mass: see the module docstring)
        origin = f'      <origin xyz="{xyz}" rpy="{rpy}"/>\n'
        body = f"      <geometry>{geometry}</geometry>\n"
        return f"    <visual>\n{origin}{body}    </visual>\n    <collision>\n{origin}{body}    </collision>\n"

    def cylinder(radius: float, length: float) -> str:
        return f'<cylinder radius="{_f(radius)}" length="{_f(length)}"/>'

    def rod(length: float) -> str:  # along the link's x axis (URDF cylinders lie along z)
        return shape(f"{_f(length / 2.0)} 0 0", f"0 {half_pi} 0", cylinder(rod_radius(p), length))

    massless = (
        "    <inertial>\n"
        '      <mass value="0"/>\n'
        '      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>\n'
        "    </inertial>\n"
    )
    base = shape(f"0 0 {_f(-p.d1 / 10.0)}", "0 0 0", cylinder(2.0 * p.r1, p.d1 / 5.0))

    def joint(name: str, parent: str, child: str, xyz: str, rpy: str) -> str:
        return (
            f'  <joint name="{name}" type="continuous">\n'
            f'    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n'
            f'    <origin xyz="{xyz}" rpy="{rpy}"/>\n'
            '    <axis xyz="0 0 1"/>\n'
            f'    <dynamics damping="{_f(p.viscous)}" friction="{_f(p.coulomb)}"/>\n'
            f'    <limit effort="{_f(p.torque_limit)}" velocity="{_f(DIVERGENCE_RATE)}"/>\n'
            "  </joint>\n"
        )

    return (
        '<?xml version="1.0"?>\n'
        "<!-- arm3dof: the 3-DOF articulated arm of the thesis as arm3dof.model.RigidBodyModel.\n"
        f"     Parameters: {_parameter_comment(p)}.\n"
        "     Geometry: standard DH (thesis Table 3.1): Rz(q1) Tz(d1) Rx(90 deg) Rz(q2) Tx(a2) Rz(q3) Tx(a3);\n"
        "     every joint turns about the z axis of its frame; end_effector is the DH frame 3.\n"
        "     Gravity: URDF has none; arm3dof uses -g along base_link's z axis.\n"
        "     Inertia: link1 m1 r1^2 about the base axis (a thin ring; its x/y values are never excited);\n"
        "     links 2 and 3 uniform slender rods, m a^2/12 across, exactly 0 about the rod axis (x).\n"
        "     Friction: arm3dof's is Fv qd + Fs sgn(qd) (thesis eq. 3.74): damping = Fv, friction = Fs;\n"
        "     how a consumer uses them is its own: Pinocchio keeps both out of rnea/nle; PyBullet applies\n"
        "     damping (viscous) and ignores friction; robotics-toolbox reads friction as its viscous\n"
        "     coefficient and ignores damping.\n"
        "     base_link and end_effector have a zero-mass inertial (PyBullet gives a link without one 1 kg).\n"
        "     Visual and collision geometry: a base disc, link1 a cylinder of radius r1 and height d1, links 2\n"
        "     and 3 rods of radius r1/3; PyBullet computes inertia from these shapes unless loaded with\n"
        "     flags=URDF_USE_INERTIA_FROM_FILE, which gives the inertia written here.\n"
        "     Joints are continuous (no joint stops; Pinocchio represents each by cos q, sin q).\n"
        "     Limits: effort = torque limit (thesis eq. 4.12); the model has no velocity limit, URDF\n"
        "     requires one, and the value written is arm3dof's runaway threshold. -->\n"
        '<robot name="arm3dof">\n'
        '  <link name="base_link">\n' + massless + base + "  </link>\n"
        '  <link name="link1">\n'
        + inertial(p.m1, 0.0, I1 / 2.0, I1 / 2.0, I1)
        + shape(f"0 0 {_f(p.d1 / 2.0)}", "0 0 0", cylinder(p.r1, p.d1))
        + "  </link>\n"
        '  <link name="link2">\n' + inertial(p.m2, p.a2 / 2.0, 0.0, rod2, rod2) + rod(p.a2) + "  </link>\n"
        '  <link name="link3">\n' + inertial(p.m3, p.a3 / 2.0, 0.0, rod3, rod3) + rod(p.a3) + "  </link>\n"
        '  <link name="end_effector">\n'
        + massless
        + "  </link>\n"
        + joint("joint1", "base_link", "link1", "0 0 0", "0 0 0")
        + joint("joint2", "link1", "link2", f"0 0 {_f(p.d1)}", f"{half_pi} 0 0")
        + joint("joint3", "link2", "link3", f"{_f(p.a2)} 0 0", "0 0 0")
        + '  <joint name="end_effector_joint" type="fixed">\n'
        '    <parent link="link3"/>\n'
        '    <child link="end_effector"/>\n'
        f'    <origin xyz="{_f(p.a3)} 0 0" rpy="0 0 0"/>\n'
        "  </joint>\n"
        "</robot>\n"
    )


def mjcf(params: ArmParams | None = None, *, dt: float = 1e-3) -> str:
    """Return the arm as an MJCF (MuJoCo) document (see the module docstring for what MJCF cannot say).

    Parameters
    ----------
    params
        Physical parameters; None: the thesis's (:class:`ArmParams` defaults).
    dt
        [s] ``<option timestep>``; the file uses MuJoCo's RK4 integrator, as arm3dof.

    Returns
    -------
    str
        MJCF text: bodies ``link1``-``link3``, hinges ``joint1``-``joint3`` with
        ``damping`` = Fv and ``frictionloss`` = Fs (a constraint, not ``Fs sgn(qd)``),
        motors ``motor1``-``motor3`` with ``ctrlrange`` = ``forcerange`` = +-torque_limit,
        a site ``end_effector`` at the DH frame 3 and gravity -g along z.

    Examples
    --------
    >>> import mujoco  # doctest: +SKIP
    >>> model = mujoco.MjModel.from_xml_string(mjcf())  # doctest: +SKIP
    """
    p = _params(params)
    dt = float(dt)
    if not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
    I1 = p.m1 * p.r1**2
    rod2 = p.m2 * p.a2**2 / 12.0
    rod3 = p.m3 * p.a3**2 / 12.0
    ax = _f(MJCF_AXIAL_INERTIA)
    q45 = _f(math.cos(math.pi / 4.0))  # quaternion of Rx(90 deg): (cos 45, sin 45, 0, 0)
    lim = _f(p.torque_limit)
    link = _f(rod_radius(p))  # visual radius of the rods (geoms carry no mass and no contacts here)
    reach = p.a2 + p.a3
    # camera "overview": from the front right, looking at the shoulder (0, 0, d1); MuJoCo's
    # xyaxes are the camera's right and up axes (it looks along -z)
    eye = (1.2 * reach, -1.2 * reach, p.d1 + 0.8 * reach)
    look = (-eye[0], -eye[1], p.d1 - eye[2])
    right = (look[1], -look[0], 0.0)  # look x z: level
    up = (right[1] * look[2], -right[0] * look[2], right[0] * look[1] - right[1] * look[0])  # right x look
    xyaxes = " ".join(_f(v / math.hypot(*axis)) for axis in (right, up) for v in axis)

    def hinge(name: str) -> str:
        return (
            f'<joint name="{name}" type="hinge" axis="0 0 1" damping="{_f(p.viscous)}" frictionloss="{_f(p.coulomb)}"/>'
        )

    def motor(j: int) -> str:
        return (
            f'    <motor name="motor{j}" joint="joint{j}" gear="1" ctrlrange="-{lim} {lim}" '
            f'forcerange="-{lim} {lim}"/>\n'
        )

    return (
        '<mujoco model="arm3dof">\n'
        "  <!-- arm3dof: the 3-DOF articulated arm of the thesis as arm3dof.model.RigidBodyModel.\n"
        f"       Parameters: {_parameter_comment(p)}.\n"
        "       Geometry: standard DH (thesis Table 3.1): Rz(q1) Tz(d1) Rx(90 deg) Rz(q2) Tx(a2) Rz(q3) Tx(a3);\n"
        "       every hinge turns about the z axis of its body; site end_effector is the DH frame 3.\n"
        "       Inertia: link1 m1 r1^2 about the base axis; links 2 and 3 uniform slender rods, m a^2/12 across.\n"
        "       The rods have no inertia about their own axis (x); MuJoCo rejects inertia below mjMINVAL = 1e-15,\n"
        f"       so {ax} kg m^2 is written there: M(q) differs from arm3dof's by at most that much.\n"
        "       Friction: arm3dof's is Fv qd + Fs sgn(qd) (thesis eq. 3.74). damping = Fv is exact; frictionloss = Fs\n"
        "       is MuJoCo's dry-friction constraint (at most Fs, holds a joint at rest, regularised by\n"
        "       solreffriction), not a sgn() term, so runs with Coulomb friction differ from arm3dof's.\n"
        "       Actuators: torque motors saturated at the torque limit (thesis eq. 4.12): ctrlrange = forcerange.\n"
        "       Integrator: RK4, as arm3dof.simulate. Geoms (floor, base, links: rods of radius r1/3), the light\n"
        "       and the camera overview are for viewers only: no mass, no contacts. -->\n"
        '  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>\n'
        f'  <option timestep="{_f(dt)}" integrator="RK4" gravity="0 0 {_f(-p.g)}"/>\n'
        "  <default>\n"
        '    <geom contype="0" conaffinity="0" mass="0" rgba="0.6 0.6 0.7 1"/>\n'
        "  </default>\n"
        "  <worldbody>\n"
        f'    <light name="sun" pos="0 0 {_f(4.0 * reach)}" dir="0 0 -1" directional="true"/>\n'
        f'    <camera name="overview" pos="{" ".join(_f(e) for e in eye)}" xyaxes="{xyaxes}"/>\n'
        f'    <geom name="floor" type="plane" pos="0 0 {_f(-p.d1 / 5.0)}" size="{_f(2 * reach)} {_f(2 * reach)} {_f(reach / 10)}" '
        'rgba="0.85 0.85 0.8 1"/>\n'
        f'    <geom name="base" type="cylinder" fromto="0 0 {_f(-p.d1 / 5.0)} 0 0 0" size="{_f(2.0 * p.r1)}"/>\n'
        '    <body name="link1" pos="0 0 0">\n'
        f"      {hinge('joint1')}\n"
        f'      <inertial pos="0 0 0" mass="{_f(p.m1)}" diaginertia="{_f(I1 / 2)} {_f(I1 / 2)} {_f(I1)}"/>\n'
        f'      <geom type="cylinder" fromto="0 0 0 0 0 {_f(p.d1)}" size="{_f(p.r1)}"/>\n'
        f'      <body name="link2" pos="0 0 {_f(p.d1)}" quat="{q45} {q45} 0 0">\n'
        f"        {hinge('joint2')}\n"
        f'        <inertial pos="{_f(p.a2 / 2)} 0 0" mass="{_f(p.m2)}" diaginertia="{ax} {_f(rod2)} {_f(rod2)}"/>\n'
        f'        <geom type="capsule" fromto="0 0 0 {_f(p.a2)} 0 0" size="{link}"/>\n'
        f'        <body name="link3" pos="{_f(p.a2)} 0 0">\n'
        f"          {hinge('joint3')}\n"
        f'          <inertial pos="{_f(p.a3 / 2)} 0 0" mass="{_f(p.m3)}" diaginertia="{ax} {_f(rod3)} {_f(rod3)}"/>\n'
        f'          <geom type="capsule" fromto="0 0 0 {_f(p.a3)} 0 0" size="{link}"/>\n'
        f'          <site name="end_effector" pos="{_f(p.a3)} 0 0"/>\n'
        "        </body>\n"
        "      </body>\n"
        "    </body>\n"
        "  </worldbody>\n"
        "  <actuator>\n" + motor(1) + motor(2) + motor(3) + "  </actuator>\n"
        "</mujoco>\n"
    )
