"""Write tests/data/loop_golden.npz: closed-loop results of a fixed set of cases.

The file committed with the compiled closed-loop driver (arm3dof/model/loop.py) was written by this
script run on the kernels it replaced (commit d46d846: _run_one and the lane kernels of _lanes.py),
so tests/test_loop.py checks that the driver gives those results bit for bit. The script uses only
the public API (simulate_batch, simulate), so it runs on either version:

    PYTHONPATH=<checkout> python tools/make_loop_golden.py tests/data/loop_golden.npz
"""

from __future__ import annotations

import sys

import numpy as np

from arm3dof import MPCController, OpenLoop, PIDController, RigidBodyModel, ThesisModel, simulate_batch
from arm3dof.model.params import ArmParams

METRICS = ("iae", "ise", "itae", "tau_min", "tau_max", "saturated_fraction", "peak_excursion",
           "last_outside_band", "final_error", "diverged")  # fmt: skip
RECORDED = ("q", "qd", "reference", "disturbance", "tau_command", "tau")


def cases():
    """(name, controllers, keyword arguments of simulate_batch)."""
    rng = np.random.default_rng(5)
    pids = [
        PIDController(
            kp=tuple(rng.uniform(0, 300, 3)),
            ki=tuple(rng.uniform(0, 60, 3)),
            kd=tuple(rng.uniform(0, 40, 3)),
            integrator_limit=float(rng.choice([np.inf, 0.05])),
        )
        for _ in range(13)
    ]
    wild = [PIDController(kp=(5e4,) * 3, ki=(5e3,) * 3, kd=(0.0,) * 3), OpenLoop(torque=(40.0, 40.0, 40.0))]
    classic = [MPCController(), MPCController(omega0=10.036), PIDController(), OpenLoop(torque=(5.0, 5.0, 5.0))]
    heavy = ThesisModel(ArmParams(m3=1.5, viscous=0.3))
    plants = ["thesis", heavy, RigidBodyModel(), "thesis"]
    far = np.zeros((5, 3))
    far[1, 1] = 2.0e5
    yield "ga_torque", pids + classic, dict(seconds=3.0, disturbance="both", seeds=100)
    yield "ga_chi", pids + classic, dict(seconds=3.0, disturbance="both", seeds=100, disturbance_at="chi")
    yield "diverging", wild + classic[:2], dict(seconds=20.0, dt=1e-2)
    yield (
        "mismatch_torque",
        classic,
        dict(plant=plants, seconds=0.4, disturbance="both", seeds=[1, 2, 3, 4], record=True),
    )
    yield (
        "mismatch_chi",
        [MPCController(model=ThesisModel())] * 2 + [PIDController(model=ThesisModel())] * 2,
        dict(plant=plants, seconds=0.4, disturbance="both", seeds=[5, 6, 7, 8], disturbance_at="chi", record=True),
    )
    yield "sine", classic[:3], dict(reference="sine", seconds=0.4, record=True)
    yield "far", [PIDController()] * 5, dict(seconds=0.3, q0=far)


def main(path: str) -> None:
    out = {}
    for name, ctrls, kw in cases():
        b = simulate_batch(ctrls, **kw)
        for m in METRICS:
            out[f"{name}.{m}"] = np.asarray(getattr(b, m))
        for i, r in enumerate(b.recordings or []):
            for g in RECORDED:
                out[f"{name}.{i}.{g}"] = getattr(r, g)
    np.savez_compressed(path, **out)


if __name__ == "__main__":
    main(sys.argv[1])
