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

:func:`policy_batch` runs N plants in lockstep with the policy inside the compiled loop
(torque held over each control period, RK4 of ``dt`` underneath through the core's
:func:`~arm3dof.model._kernels.step_held`), accumulating the Monte Carlo metrics. Each
plant's run is independent of the thread it runs on.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from arm3dof.agents.network import forward, forward_columns
from arm3dof.envs._kernels import _bound
from arm3dof.model import _kernels as K

# the accumulators of policy_batch are the core's (shared with its sampled-law batch)
from arm3dof.model._kernels import ACC_DIVERGED as ACC_DIVERGED
from arm3dof.model._kernels import ACC_IAE as ACC_IAE
from arm3dof.model._kernels import ACC_LASTOUT as ACC_LASTOUT
from arm3dof.model._kernels import ACC_PEAK as ACC_PEAK
from arm3dof.model._kernels import ACC_PREV_AE as ACC_PREV_AE
from arm3dof.model._kernels import ACC_SAT as ACC_SAT
from arm3dof.model._kernels import ACC_SIZE as ACC_SIZE
from arm3dof.model._kernels import ACC_TAUPEAK as ACC_TAUPEAK
from arm3dof.model._kernels import advance_held as _advance_one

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
    return np.float32(_bound(x, lim))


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


#: plants per lockstep chunk: the network is vectorised across a chunk's plants
CHUNK = 64


@njit(cache=True, parallel=True)
def policy_batch(
    ids, PP, cfg, layout, params, mean, var, nom_model, NP, tables, target, q0, n_ctrl, n_sub, dt, X, acc, rec
):
    """Run N plants for ``n_ctrl`` control periods of ``n_sub`` RK4 steps with the policy in the loop.

    Plant i: model ``ids[i]``, parameters ``PP[i]``, state ``X[i]`` (q, qd; updated in
    place), disturbance table ``tables[i]`` ((n_ctrl n_sub + 1, 3), held over each step),
    step reference ``target`` from ``q0``. ``acc[i]`` (``ACC_*``): IAE (trapezoid), the
    previous |e| sum, the count of 1 ms samples commanding torque beyond the limit, diverged
    (0/1), the peak excursion along the step's direction, the last time outside the 2 %
    band, and the peak applied |tau|, per joint. ``acc[i, ACC_PREV_AE]`` must start at
    the initial |e| sum. ``cfg[CFG_DIST_CHI]`` set: the tables are accelerations added to
    chi (the plant receives M_nom(q_k) d_k, the policy's nominal model). ``rec`` (N, n_ctrl n_sub + 1, 6), or (N, 0, 6) for none, receives
    per step k the angles q(t_k) and the commanded torque held over step k (the last row
    repeats the last torque); a diverged plant's rows after its divergence stay as given.

    The plants are split into chunks of :data:`CHUNK`, run in parallel (one parallel
    region for the whole run: many short ones stall whenever another process holds a
    core). Within a chunk the plants advance in lockstep: every period the network runs on
    the whole chunk at once (:func:`~arm3dof.agents.network.forward_columns`, vectorised across plants). A plant's
    numbers are those of :func:`policy_torque` and :func:`~arm3dof.model._kernels.step_held`
    run for it alone, whatever the chunking or the thread.
    """
    N = X.shape[0]
    width = 12
    for layer in range(layout.shape[0]):
        width = max(width, layout[layer, 0], layout[layer, 1])
    n_chunks = (N + CHUNK - 1) // CHUNK
    for ci in prange(n_chunks):
        lo = ci * CHUNK
        hi = min(N, lo + CHUNK)
        m = hi - lo
        A = np.empty((width, m))
        B = np.empty((width, m))
        x = np.empty(width)
        zero = np.zeros(3)
        dist_chi = cfg[CFG_DIST_CHI] != 0.0
        if rec.shape[1] > 0:
            for n in range(m):
                for j in range(3):
                    rec[lo + n, 0, j] = X[lo + n, j]
        for c in range(n_ctrl):
            for n in range(m):
                n_obs = _observation(cfg, mean, var, X[lo + n, :3], X[lo + n, 3:], target, zero, x)
                for j in range(n_obs):
                    A[j, n] = x[j]
            out = forward_columns(layout, params, A, B)
            for n in range(m):
                i = lo + n
                a1 = _clip1(out[0, n])
                a2 = _clip1(out[1, n])
                a3 = _clip1(out[2, n])
                t1, t2, t3 = _action_torque(cfg, nom_model, NP, X[i, :3], X[i, 3:], a1, a2, a3)
                TAU_i = np.empty((1, 3))
                TAU_i[0, 0], TAU_i[0, 1], TAU_i[0, 2] = t1, t2, t3
                _advance_one(
                    0,
                    ids[i : i + 1],
                    PP[i : i + 1],
                    X[i : i + 1],
                    TAU_i,
                    tables[i : i + 1],
                    target,
                    q0,
                    c * n_sub,
                    n_sub,
                    dt,
                    acc[i : i + 1],
                    rec[i : i + 1],
                    dist_chi,
                    nom_model,
                    NP,
                )
