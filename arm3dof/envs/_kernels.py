"""Compiled step of the environment: physics, observation and reward in one numba call.

The physics is the model core's (:func:`arm3dof.model._kernels.step_held`: RK4, torque
held over the control period and saturated at the plant's limit, Coulomb sign held over
each integration step) and feedback linearization uses the core's
:func:`~arm3dof.model._kernels.model_terms` exactly as the closed-loop kernel does
(eq. 4.2), so the environment and :func:`arm3dof.simulate` cannot drift apart. What lives
here is only the environment's bookkeeping: action scaling, the runaway test, the
observation and the reward terms.

Layouts
-------
``cfg`` (float64, :data:`CFG_SIZE`): the configuration, fixed for an environment, with
the plant's and the nominal model's kernel parameter vectors at :data:`C_P` and
:data:`C_NP`. ``st`` (float64, :data:`ST_SIZE`): the state (q, qd), the index of the
next control step and a 3-vector of scratch for the commanded torque. ``out`` (float64,
:data:`OUT_SIZE`): reward, its terms, applied torque, mean disturbance torque,
end-effector position and time after the step.
"""

from __future__ import annotations

import math

from numba import njit

from arm3dof.model import compiled as K
from arm3dof.model.loop import step_held
from arm3dof.model.params import PARAM_FIELDS

# Configuration vector.
(
    C_MODEL,
    C_NOM_MODEL,
    C_ACTION_MODE,
    C_NSUB,
    C_DT,
    C_TAU_LIM,
    C_CHI_LIM,
    C_W_TRACK,
    C_W_ABS,
    C_W_VEL,
    C_W_EFFORT,
    C_W_TERM,
    C_QLIM,
    C_QDLIM,
    C_NSTEPS,
    C_TRUNC,
) = range(16)
C_P = 16
C_NP = C_P + K.KERNEL_PARAM_SIZE
CFG_SIZE = C_NP + K.KERNEL_PARAM_SIZE

ACTION_TORQUE = 0  # action * torque_limit is the commanded torque
ACTION_CHI = 1  # action * chi_limit is chi; tau = M_nom chi + h_nom (eq. 4.2)

# State vector.
S_X = 0  # (q1, q2, q3, qd1, qd2, qd3)
S_K = 6  # index of the next control step
S_TAU = 7  # scratch: commanded torque handed to step_held
ST_SIZE = 10

# Output vector.
O_REWARD, O_TRACKING, O_TRACKING_ABS, O_VELOCITY, O_EFFORT, O_TERMINATION = range(6)
O_TAU = 6  # applied (saturated) torque [N m]
O_DIST = 9  # disturbance torque averaged over the control period [N m]
O_EE = 12  # end-effector position (x, y, z) [m]
O_TIME = 15  # time after the step [s]
OUT_SIZE = 16
OBS_SIZE = 12

# Return codes of env_step (non-negative: bit 0 terminated, bit 1 truncated).
TERMINATED = 1
TRUNCATED = 2
ERR_NONFINITE = -1
ERR_FINISHED = -2

_D1 = PARAM_FIELDS.index("d1")
_A2 = PARAM_FIELDS.index("a2")
_A3 = PARAM_FIELDS.index("a3")


@njit(cache=True, inline="always")
def observation_bound(x, lim):
    """``x`` clipped to [-lim, lim], NaN reported as 0 (only on a runaway state)."""
    if x != x:
        return 0.0
    return K.clip(x, lim)


@njit(cache=True)
def end_effector(P, q1, q2, q3):
    """End-effector position (eq. 3.31), checked against :func:`arm3dof.fk` in the tests."""
    c2 = math.cos(q2)
    c23 = math.cos(q2 + q3)
    reach = P[_A2] * c2 + P[_A3] * c23
    return (
        math.cos(q1) * reach,
        math.sin(q1) * reach,
        P[_D1] + P[_A2] * math.sin(q2) + P[_A3] * math.sin(q2 + q3),
    )


@njit(cache=True, inline="always")
def _command(cfg, x, a1, a2, a3, tau):
    """Commanded torque (before the plant's saturation) of a finite action at state ``x``."""
    a1 = K.clip(a1, 1.0)
    a2 = K.clip(a2, 1.0)
    a3 = K.clip(a3, 1.0)
    if int(cfg[C_ACTION_MODE]) == ACTION_CHI:
        chi_lim = cfg[C_CHI_LIM]
        chi1 = a1 * chi_lim
        chi2 = a2 * chi_lim
        chi3 = a3 * chi_lim
        # Feedback linearization (eq. 4.2) with the nominal model and the friction sign of
        # qd now (the plant's first integration step uses the same sign), as the closed-loop
        # kernel's _linearizing_torque.
        m11, m22, m23, m32, m33, h1, h2, h3 = K.model_terms(
            int(cfg[C_NOM_MODEL]),
            x[1],
            x[2],
            x[3],
            x[4],
            x[5],
            K.sgn(x[3]),
            K.sgn(x[4]),
            K.sgn(x[5]),
            cfg[C_NP:CFG_SIZE],
        )
        tau[0] = m11 * chi1 + h1
        tau[1] = m22 * chi2 + m23 * chi3 + h2
        tau[2] = m32 * chi2 + m33 * chi3 + h3
    else:
        lim = cfg[C_TAU_LIM]
        tau[0] = a1 * lim
        tau[1] = a2 * lim
        tau[2] = a3 * lim


@njit(cache=True)
def command_torque(cfg, x, action, tau):
    """:func:`_command` for Python callers (a policy run outside the environment)."""
    _command(cfg, x, float(action[0]), float(action[1]), float(action[2]), tau)


@njit(cache=True)
def env_step(cfg, st, action, ref, dist, obs, out):
    """One control step: ``n_sub`` RK4 steps of ``dt`` with the torque held.

    ``ref`` (n_steps + 1, 6) holds (r, rdot) at the control instants, ``dist``
    (n_steps * n_sub, 3) the disturbance torque of every integration step. Leaves ``st``
    untouched and returns :data:`ERR_NONFINITE` for a NaN or infinite action, and
    :data:`ERR_FINISHED` once the episode's tables are used up.
    """
    a1 = float(action[0])
    a2 = float(action[1])
    a3 = float(action[2])
    if not (math.isfinite(a1) and math.isfinite(a2) and math.isfinite(a3)):
        return ERR_NONFINITE
    k = int(st[S_K])
    n_steps = int(cfg[C_NSTEPS])
    if k >= n_steps:
        return ERR_FINISHED
    model = int(cfg[C_MODEL])
    P = cfg[C_P:C_NP]
    lim = cfg[C_TAU_LIM]
    x = st[S_X : S_X + 6]
    tau = st[S_TAU : S_TAU + 3]
    _command(cfg, x, a1, a2, a3, tau)
    n_sub = int(cfg[C_NSUB])
    j0 = k * n_sub
    t1, t2, t3 = step_held(model, P, x, tau, dist[j0 : j0 + n_sub], cfg[C_DT], n_sub)
    k += 1
    st[S_K] = k

    qlim = cfg[C_QLIM]
    qdlim = cfg[C_QDLIM]
    runaway = False
    for j in range(3):
        if not (abs(x[j]) <= qlim and abs(x[3 + j]) <= qdlim):
            runaway = True
    q1 = observation_bound(x[0], qlim)
    q2 = observation_bound(x[1], qlim)
    q3 = observation_bound(x[2], qlim)
    v1 = observation_bound(x[3], qdlim)
    v2 = observation_bound(x[4], qdlim)
    v3 = observation_bound(x[5], qdlim)
    r = ref[k]
    obs[0] = q1
    obs[1] = q2
    obs[2] = q3
    obs[3] = v1
    obs[4] = v2
    obs[5] = v3
    for j in range(6):
        obs[6 + j] = r[j]

    e1 = r[0] - q1
    e2 = r[1] - q2
    e3 = r[2] - q3
    w1 = r[3] - v1
    w2 = r[4] - v2
    w3 = r[5] - v3
    u1 = t1 / lim
    u2 = t2 / lim
    u3 = t3 / lim
    tracking = -cfg[C_W_TRACK] * (e1 * e1 + e2 * e2 + e3 * e3)
    tracking_abs = -cfg[C_W_ABS] * (abs(e1) + abs(e2) + abs(e3))
    velocity = -cfg[C_W_VEL] * (w1 * w1 + w2 * w2 + w3 * w3)
    effort = -cfg[C_W_EFFORT] * (u1 * u1 + u2 * u2 + u3 * u3)
    # A runaway ends the episode early; charging every step it would have lasted keeps
    # running away from ever paying better than staying.
    termination = -cfg[C_W_TERM] * (n_steps - k + 1) if runaway else 0.0
    # The reward is the left-to-right sum of the terms in this order (the info's order).
    out[O_REWARD] = tracking + tracking_abs + velocity + effort + termination
    out[O_TRACKING] = tracking
    out[O_TRACKING_ABS] = tracking_abs
    out[O_VELOCITY] = velocity
    out[O_EFFORT] = effort
    out[O_TERMINATION] = termination
    out[O_TAU] = t1
    out[O_TAU + 1] = t2
    out[O_TAU + 2] = t3
    d1 = 0.0
    d2 = 0.0
    d3 = 0.0
    for j in range(j0, j0 + n_sub):
        d1 += dist[j, 0]
        d2 += dist[j, 1]
        d3 += dist[j, 2]
    out[O_DIST] = d1 / n_sub
    out[O_DIST + 1] = d2 / n_sub
    out[O_DIST + 2] = d3 / n_sub
    ex, ey, ez = end_effector(P, q1, q2, q3)
    out[O_EE] = ex
    out[O_EE + 1] = ey
    out[O_EE + 2] = ez
    out[O_TIME] = (k * n_sub) * cfg[C_DT]
    code = TERMINATED if runaway else 0
    if k >= int(cfg[C_TRUNC]):
        code += TRUNCATED
    return code
