"""One joint's feedback-linearized loop in python-control: step metrics, bandwidth and a Bode plot.

With the controller's model equal to the plant and no saturation, feedback linearization
leaves a double integrator per joint (thesis eq. 4.5), which the MPC law or the PID closes
linearly; :func:`arm3dof.control.linear_loop` returns that loop as a ``control.StateSpace``.

    python examples/python_control_analysis.py --out /tmp/loops   # writes bode.png there
"""

from __future__ import annotations

import argparse
from pathlib import Path

import control
import matplotlib
import numpy as np

from arm3dof.control import MPCController, PIDController, linear_loop

matplotlib.use("Agg")  # files only, no window


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("arm3dof-out/examples"), help="folder for bode.png")
    parser.add_argument("--quick", action="store_true", help="accepted for the example runner; this is fast anyway")
    args = parser.parse_args(argv)

    # A time grid: the PID's integrator pole/zero pair near -4e-5 rad/s would stretch
    # python-control's default grid to ~1e5 s (see linear_loop's Notes).
    T = np.linspace(0.0, 5.0, 5001)
    for name, ctrl in (("MPC omega0=7.5", MPCController(omega0=7.5, xi=0.74)), ("PID (thesis PIDGA)", PIDController())):
        for joint in (1, 2, 3):
            info = control.step_info(linear_loop(ctrl, joint), T=T)
            print(
                f"{name:18s} joint {joint}: rise {info['RiseTime']:.3f} s, settling {info['SettlingTime']:.3f} s, "
                f"overshoot {info['Overshoot']:.1f} %"
            )

    pid = linear_loop(PIDController(), joint=1, reference_rate=True)  # smooth references feed dr/dt
    print(f"PID joint 1, closed loop with the reference rate: -3 dB bandwidth {control.bandwidth(pid):.2f} rad/s")
    plot = control.bode_plot(pid)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bode.png"
    plot.figure.savefig(path, dpi=100)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
