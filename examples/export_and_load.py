"""Export the arm as URDF and MJCF, load it in Pinocchio, MuJoCo and PyBullet, and compare M(q).

:mod:`arm3dof.export` writes :class:`arm3dof.RigidBodyModel` (thesis parameters) in both
formats; each tool's mass matrix at a few random states should equal arm3dof's to
round-off. A tool that is not installed is skipped (``pip install pin mujoco pybullet``).

    python examples/export_and_load.py --out /tmp/arm      # writes arm3dof.urdf and arm3dof.xml there
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import numpy as np

from arm3dof import ArmParams, RigidBodyModel
from arm3dof.export import mjcf, urdf


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("arm3dof-out/examples"), help="folder for the two files")
    parser.add_argument("--quick", action="store_true", help="10 states instead of 1000")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "arm3dof.urdf").write_text(urdf())
    (args.out / "arm3dof.xml").write_text(mjcf())
    print(f"wrote {args.out / 'arm3dof.urdf'} and {args.out / 'arm3dof.xml'}")

    params = ArmParams()
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, size=(10 if args.quick else 1000, 3))
    M = RigidBodyModel(params).inertia(q)

    if importlib.util.find_spec("pinocchio"):
        import pinocchio as pin

        model = pin.buildModelFromUrdf(str(args.out / "arm3dof.urdf"))
        data = model.createData()
        worst = 0.0
        for qi, Mi in zip(q, M):
            Mp = pin.crba(model, data, np.column_stack([np.cos(qi), np.sin(qi)]).ravel())  # continuous joints
            worst = max(worst, np.abs(np.triu(Mp) + np.triu(Mp, 1).T - Mi).max())
        print(f"Pinocchio: max |M - M_arm3dof| = {worst:.1e}")
    else:
        print("Pinocchio: not installed, skipped")

    if importlib.util.find_spec("mujoco"):
        import mujoco

        model = mujoco.MjModel.from_xml_path(str(args.out / "arm3dof.xml"))
        data = mujoco.MjData(model)
        worst, full = 0.0, np.zeros((3, 3))
        for qi, Mi in zip(q, M):
            data.qpos[:] = qi
            mujoco.mj_forward(model, data)
            try:
                mujoco.mj_fullM(model, data, full)  # mujoco >= 4
            except TypeError:
                mujoco.mj_fullM(model, full, data.qM)  # mujoco 3
            worst = max(worst, np.abs(full - Mi).max())
        print(f"MuJoCo:    max |M - M_arm3dof| = {worst:.1e} (the rods' 1e-12 kg m^2 axial inertia floor included)")
    else:
        print("MuJoCo: not installed, skipped")

    if importlib.util.find_spec("pybullet"):
        import pybullet as pb

        client = pb.connect(pb.DIRECT)
        robot = pb.loadURDF(
            str(args.out / "arm3dof.urdf"),
            useFixedBase=True,
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        worst = max(
            np.abs(np.array(pb.calculateMassMatrix(robot, qi.tolist(), physicsClientId=client)) - Mi).max()
            for qi, Mi in zip(q, M)
        )
        pb.disconnect(client)
        print(f"PyBullet:  max |M - M_arm3dof| = {worst:.1e} (loaded with URDF_USE_INERTIA_FROM_FILE)")
    else:
        print("PyBullet: not installed, skipped")


if __name__ == "__main__":
    main()
