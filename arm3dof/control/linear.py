"""One joint's feedback-linearized loop as a python-control system.

Feedback linearization with a nominal model equal to the plant leaves, on every joint, the
double integrator ``qdd_i = chi_i`` (thesis eq. 4.5). The laws of :mod:`arm3dof.control.laws`
close it linearly (the compiled linear law, :data:`~arm3dof.control.laws.LINEAR_LAW`):

    chi = kp e + ki z + kd (derr rd - qd),   e = r - q,   z' = e,

with (kp, ki, kd, derr) = (alpha, 0, beta, 0) for the MPC law (eq. 4.22) and
(Kp, Ki, Kd, 1) for the PID (eq. 4.32). :func:`linear_loop` reads the gains from the
controller's own kernel vector and returns the loop from r_i to q_i as a
:class:`control.StateSpace`, so margins, Bode plots and step responses are python-control's:

* MPC: ``q / r = alpha / (s^2 + beta s + alpha)``;
* PID, reference rate zero (``reference_rate=False``, what :class:`~arm3dof.model.StepReference`
  supplies, so a step gives no derivative kick and chi(0) = Kp e(0)):
  ``q / r = (Kp s + Ki) / (s^3 + Kd s^2 + Kp s + Ki)``;
* PID, reference rate dr/dt (``reference_rate=True``, what smooth references such as
  :class:`~arm3dof.model.SineReference` supply): ``(Kd s^2 + Kp s + Ki) / (s^3 + Kd s^2 + Kp s + Ki)``.

The loop is exactly linear only while the plant does not saturate (|tau| below the torque
limit), the integrator clamp (``integrator_limit``) is not reached, and the nominal model
is the plant's (Coulomb sign held per step by both, so it cancels); otherwise it is the
small-signal model of the nominal loop.
"""

from __future__ import annotations

import numpy as np

from arm3dof.control.laws import LIN_DERR, LIN_KD, LIN_KI, LIN_KP, LINEAR_LAW

__all__ = ["linear_loop"]


def linear_loop(controller, joint: int, *, reference_rate: bool = False):
    """Return the closed loop r_joint -> q_joint of a feedback-linearized controller.

    Parameters
    ----------
    controller
        An :class:`~arm3dof.control.MPCController`, :class:`~arm3dof.control.PIDController`
        or any controller whose compiled law is the linear one (``kernel_law()``).
    joint
        1, 2 or 3 (the thesis's joint numbering).
    reference_rate
        Whether the law's ``rd`` is dr/dt (True: smooth references) or zero (False: steps,
        as :class:`~arm3dof.model.StepReference`). Only the PID uses ``rd``.

    Returns
    -------
    control.StateSpace
        Input ``r`` [rad], output ``q`` [rad]; states ``q``, ``qd`` (or ``qd - Kd r`` when
        the reference rate enters) and, when Ki != 0, ``z`` = int e.

    Notes
    -----
    Give :func:`control.step_info` and :func:`control.step_response` a time grid for the
    PID. Its integrator puts a pole and a zero close together near the origin (about
    -3.8e-5 rad/s for the thesis's joint 1 gains), and python-control sizes its default
    grid by the slowest pole, about 1e5 s long: joint 1's step then reads rise 0.0 s and
    settling 36 s. On ``T = numpy.linspace(0, 5, 5001)`` it reads 0.249 s, 0.774 s and
    7.9 % overshoot, arm3dof's own :func:`arm3dof.metrics.step_metrics` of the simulated
    step (``tests/test_linear_loop.py``).

    Examples
    --------
    >>> import control, numpy as np
    >>> from arm3dof.control import MPCController, PIDController, linear_loop
    >>> sys = linear_loop(MPCController(omega0=7.5, xi=0.74), joint=2)
    >>> [round(float(x), 4) for x in control.damp(sys, doprint=False)[1]]
    [0.74, 0.74]
    >>> info = control.step_info(linear_loop(PIDController(), joint=1), T=np.linspace(0, 5, 5001))
    >>> round(info["RiseTime"], 3), round(info["SettlingTime"], 3)
    (0.249, 0.774)
    """
    import control

    if isinstance(joint, bool) or not isinstance(joint, (int, np.integer)) or joint not in (1, 2, 3):
        raise ValueError(f"joint must be 1, 2 or 3, got {joint!r}")
    if not hasattr(controller, "kernel_law"):
        raise TypeError(f"{controller!r} has no kernel_law(); linear_loop takes MPCController or PIDController")
    law, v, _ = controller.kernel_law()
    if law is not LINEAR_LAW:
        raise ValueError(f"{controller!r} is not a feedback-linearizing linear law (open loop has no loop to analyse)")
    j = int(joint) - 1
    kp, ki, kd = float(v[LIN_KP + j]), float(v[LIN_KI + j]), float(v[LIN_KD + j])
    derr = float(v[LIN_DERR]) if reference_rate else 0.0
    # With the rate: qd' = kp (r - q) + ki z + kd (derr r' - qd). The state w = qd - kd derr r
    # removes r' (w' = kp (r - q) + ki z - kd (w + kd derr r)), so the input is r alone.
    f = kd * derr
    A = [[0.0, 1.0], [-kp, -kd]]
    B = [[f], [kp - kd * f]]
    states = ["q", "qd" if f == 0.0 else "qd - kd r"]
    if ki != 0.0:
        A = [[0.0, 1.0, 0.0], [-kp, -kd, ki], [-1.0, 0.0, 0.0]]
        B = [[f], [kp - kd * f], [1.0]]
        states.append("z")
    C = [[1.0] + [0.0] * (len(states) - 1)]
    return control.ss(A, B, C, [[0.0]], inputs=["r"], outputs=["q"], states=states, name=f"arm3dof joint {joint} loop")
