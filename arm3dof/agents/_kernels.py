"""Compiled policy evaluation: observation, network and torque, and the policy-in-the-loop batch.

:func:`policy_torque` is the whole sampled law of a trained agent at one sample, exactly as
``Arm3DOF-v0`` (and :class:`~arm3dof.agents.wrappers.TrackingObservation`) present the
state to the agent and turn its action into torque:

1. the observation (q, qd, r, rd) with q and qd clipped to the environment's bounds (NaN
   read as 0) and rounded to float32, as the environment returns it; with
   ``observation="tracking"`` the features (r - q, rd - qd, q) formed in float32
   arithmetic, as :func:`~arm3dof.agents.wrappers.tracking_features`;
2. normalisation and the network (:mod:`arm3dof.agents.network`), float64;
3. the action clipped to [-1, 1], then ``tau = torque_limit * a``, or, through feedback
   linearization with the nominal model (eq. 4.2), ``tau = M_nom(q) chi + h_nom(q, qd)``
   with ``chi = chi_limit * a`` and the Coulomb sign of the measured qd.

:data:`POLICY_LAW` is the same law as a sampled :class:`~arm3dof.model.loop.CompiledLaw`, so that
the closed-loop driver runs a policy on many plants with the torque held over each control
period, the network evaluated for a chunk of plants at once. Each plant's run is independent of
the chunk and of the thread it runs on.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from arm3dof.agents.network import forward, forward_columns
from arm3dof.envs import observation_bound
from arm3dof.model import compiled as K
from arm3dof.model.loop import R_CHI, R_NOM, R_REF, R_U, R_X, CompiledLaw, linearize, stored_terms

# Policy configuration vector (see policy_config).
CFG_SIZE = 10
CFG_ANGLE, CFG_VEL, CFG_TRACKING, CFG_NORM, CFG_EPS, CFG_CLIP, CFG_MODE, CFG_TAU, CFG_CHI, CFG_DIST_CHI = range(
    CFG_SIZE
)
MODE_TORQUE = 0.0
MODE_CHI = 1.0


@njit(cache=True, inline="always")
def _bounded32(x, lim):
    # the environment's observation bound (NaN read as 0), then its float32 rounding
    return np.float32(observation_bound(x, lim))


@njit(cache=True, inline="always")
def _observation(cfg, mean, var, q, qd, r, rd, x):
    """Fill ``x`` with the network's input at (q, qd, r, rd); returns its length."""
    qa = cfg[CFG_ANGLE]
    va = cfg[CFG_VEL]
    tracking = cfg[CFG_TRACKING] != 0.0
    for j in range(3):
        q32 = _bounded32(q[j], qa)
        qd32 = _bounded32(qd[j], va)
        r32 = np.float32(r[j])
        rd32 = np.float32(rd[j])
        if tracking:  # float32 arithmetic, as tracking_features
            x[j] = np.float64(r32 - q32)
            x[3 + j] = np.float64(rd32 - qd32)
            x[6 + j] = np.float64(q32)
        else:
            x[j] = np.float64(q32)
            x[3 + j] = np.float64(qd32)
            x[6 + j] = np.float64(r32)
            x[9 + j] = np.float64(rd32)
    n_obs = 9 if tracking else 12
    if cfg[CFG_NORM] != 0.0:
        eps = cfg[CFG_EPS]
        lim = cfg[CFG_CLIP]
        for j in range(n_obs):
            v = (x[j] - mean[j]) / np.sqrt(var[j] + eps)
            if v > lim:
                v = lim
            elif v < -lim:
                v = -lim
            x[j] = v
    return n_obs


@njit(cache=True, inline="always")
def _clip1(a):
    if a > 1.0:
        return 1.0
    if a < -1.0:
        return -1.0
    return a


@njit(cache=True, inline="always")
def _action_torque(cfg, nom_model, NP, q, qd, a1, a2, a3):
    """Torque of the (clipped) action, as ``Arm3DOF-v0`` maps it (raw torque or chi through FL)."""
    if cfg[CFG_MODE] == MODE_TORQUE:
        lim = cfg[CFG_TAU]
        return a1 * lim, a2 * lim, a3 * lim
    chi_lim = cfg[CFG_CHI]
    c1 = a1 * chi_lim
    c2 = a2 * chi_lim
    c3 = a3 * chi_lim
    m11, m22, m23, m32, m33, h1, h2, h3 = K.model_terms(
        nom_model, q[1], q[2], qd[0], qd[1], qd[2], K.sgn(qd[0]), K.sgn(qd[1]), K.sgn(qd[2]), NP
    )
    return m11 * c1 + h1, m22 * c2 + m23 * c3 + h2, m32 * c2 + m33 * c3 + h3


@njit(cache=True)
def policy_torque(cfg, layout, params, mean, var, nom_model, NP, q, qd, r, rd, x, buf_a, buf_b, action):
    """Torque (t1, t2, t3) the policy commands at (q, qd, r, rd); ``action`` receives a in [-1, 1]^3.

    ``x`` (the network's input width), ``buf_a`` and ``buf_b`` (the widest layer) are scratch.
    """
    _observation(cfg, mean, var, q, qd, r, rd, x)
    forward(layout, params, x, buf_a, buf_b, action)
    for j in range(3):
        action[j] = _clip1(action[j])
    return _action_torque(cfg, nom_model, NP, q, qd, action[0], action[1], action[2])


@njit(cache=True)
def _policy_init(S, CP, MEM, W, i0, m):
    pass


@njit(cache=True)
def _policy_sample(S, CP, MEM, W, i0, m, k, t):
    """Evaluate the policy at one sample for the chunk's runs.

    Observation, network (vectorised across the runs, :func:`~arm3dof.agents.network.forward_columns`)
    and the torque of the clipped action, with the nominal model's terms at the measured state that
    the driver put in ``W[R_NOM]``.
    """
    cfg, layout, params, mean, var = S
    width = 12
    for layer in range(layout.shape[0]):
        width = max(width, layout[layer, 0], layout[layer, 1])
    A = np.empty((width, m))
    B = np.empty((width, m))
    x = np.empty(width)
    q = np.empty(3)
    qd = np.empty(3)
    r = np.empty(3)
    rd = np.empty(3)
    for lane in range(m):
        for j in range(3):
            q[j] = W[R_X + j, lane]
            qd[j] = W[R_X + 3 + j, lane]
            r[j] = W[R_REF + j, lane]
            rd[j] = W[R_REF + 3 + j, lane]
        n_obs = _observation(cfg, mean, var, q, qd, r, rd, x)
        for j in range(n_obs):
            A[j, lane] = x[j]
    out = forward_columns(layout, params, A, B)
    chi_mode = cfg[CFG_MODE] != MODE_TORQUE
    for lane in range(m):
        a1 = _clip1(out[0, lane])
        a2 = _clip1(out[1, lane])
        a3 = _clip1(out[2, lane])
        if chi_mode:
            chi_lim = cfg[CFG_CHI]
            c1, c2, c3 = a1 * chi_lim, a2 * chi_lim, a3 * chi_lim
            W[R_CHI, lane], W[R_CHI + 1, lane], W[R_CHI + 2, lane] = c1, c2, c3
            W[R_U, lane], W[R_U + 1, lane], W[R_U + 2, lane] = linearize(stored_terms(W, R_NOM, lane), c1, c2, c3)
        else:
            lim = cfg[CFG_TAU]
            W[R_U, lane], W[R_U + 1, lane], W[R_U + 2, lane] = a1 * lim, a2 * lim, a3 * lim


#: an RL policy (shared data: its configuration, layout, weights and normalisation) sampled every control
#: period; 16 runs per chunk, so that the network's loops run over 16 samples at once
POLICY_LAW = CompiledLaw("rl_policy", 0, "torque", init=_policy_init, sample=_policy_sample, lanes=16)
