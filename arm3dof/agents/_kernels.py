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

from arm3dof.agents.network import forward
from arm3dof.model import _kernels as K

# Policy configuration vector (see policy_config).
CFG_SIZE = 9
CFG_ANGLE, CFG_VEL, CFG_TRACKING, CFG_NORM, CFG_EPS, CFG_CLIP, CFG_MODE, CFG_TAU, CFG_CHI = range(CFG_SIZE)
MODE_TORQUE = 0.0
MODE_CHI = 1.0

# Accumulators of policy_batch, per plant.
ACC_SIZE = 13
ACC_IAE, ACC_PREV_AE, ACC_SAT, ACC_DIVERGED, ACC_PEAK, ACC_LASTOUT, ACC_TAUPEAK = 0, 1, 2, 3, 4, 7, 10


@njit(cache=True, inline="always")
def _bounded32(x, lim):
    if x != x:
        return np.float32(0.0)
    if x > lim:
        x = lim
    elif x < -lim:
        x = -lim
    return np.float32(x)


@njit(cache=True)
def policy_torque(cfg, layout, params, mean, var, nom_model, NP, q, qd, r, rd, x, buf_a, buf_b, action):
    """Torque (t1, t2, t3) the policy commands at (q, qd, r, rd); ``action`` receives a in [-1, 1]^3.

    ``x`` (the network's input width), ``buf_a`` and ``buf_b`` (the widest layer) are scratch.
    """
    qa = cfg[CFG_ANGLE]
    va = cfg[CFG_VEL]
    o = np.empty(12, dtype=np.float32)
    for j in range(3):
        o[j] = _bounded32(q[j], qa)
        o[3 + j] = _bounded32(qd[j], va)
        o[6 + j] = np.float32(r[j])
        o[9 + j] = np.float32(rd[j])
    if cfg[CFG_TRACKING] != 0.0:
        for j in range(3):
            x[j] = np.float64(o[6 + j] - o[j])
            x[3 + j] = np.float64(o[9 + j] - o[3 + j])
            x[6 + j] = np.float64(o[j])
        n_obs = 9
    else:
        for j in range(12):
            x[j] = np.float64(o[j])
        n_obs = 12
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
    forward(layout, params, x, buf_a, buf_b, action)
    for j in range(3):
        a = action[j]
        if a > 1.0:
            a = 1.0
        elif a < -1.0:
            a = -1.0
        action[j] = a
    if cfg[CFG_MODE] == MODE_TORQUE:
        lim = cfg[CFG_TAU]
        return action[0] * lim, action[1] * lim, action[2] * lim
    chi_lim = cfg[CFG_CHI]
    c1 = action[0] * chi_lim
    c2 = action[1] * chi_lim
    c3 = action[2] * chi_lim
    m11, m22, m23, m32, m33, h1, h2, h3 = K.model_terms(
        nom_model, q[1], q[2], qd[0], qd[1], qd[2], K.sgn(qd[0]), K.sgn(qd[1]), K.sgn(qd[2]), NP
    )
    return m11 * c1 + h1, m22 * c2 + m23 * c3 + h2, m32 * c2 + m33 * c3 + h3


@njit(cache=True, parallel=True)
def policy_batch(ids, PP, cfg, layout, params, mean, var, nom_model, NP, tables, target, q0, n_ctrl, n_sub, dt, X, acc):
    """Run N plants for ``n_ctrl`` control periods of ``n_sub`` RK4 steps with the policy in the loop.

    Plant i: model ``ids[i]``, parameters ``PP[i]``, state ``X[i]`` (q, qd; updated in
    place), disturbance table ``tables[i]`` ((n_ctrl n_sub + 1, 3), held over each step),
    step reference ``target`` from ``q0``. ``acc[i]`` (``ACC_*``): IAE (trapezoid), the
    previous |e| sum, commanded torque beyond the limit at any sample (0/1), diverged
    (0/1), the peak excursion along the step's direction, the last time outside the 2 %
    band, and the peak applied |tau|, per joint. ``acc[i, ACC_PREV_AE]`` must start at
    the initial |e| sum.
    """
    N = X.shape[0]
    width = 0
    for layer in range(layout.shape[0]):
        width = max(width, layout[layer, 0], layout[layer, 1])
    for i in prange(N):
        x_in = np.empty(max(12, layout[0, 0]))
        buf_a = np.empty(width)
        buf_b = np.empty(width)
        action = np.empty(layout[layout.shape[0] - 1, 1])
        tau = np.empty(3)
        zero = np.zeros(3)
        lim = PP[i, 10]
        for c in range(n_ctrl):
            if acc[i, ACC_DIVERGED] != 0.0:
                break
            t1, t2, t3 = policy_torque(
                cfg,
                layout,
                params,
                mean,
                var,
                nom_model,
                NP,
                X[i, :3],
                X[i, 3:],
                target,
                zero,
                x_in,
                buf_a,
                buf_b,
                action,
            )
            tau[0], tau[1], tau[2] = t1, t2, t3
            for j in range(3):
                if abs(tau[j]) > lim:
                    acc[i, ACC_SAT] = 1.0
                acc[i, ACC_TAUPEAK + j] = max(acc[i, ACC_TAUPEAK + j], min(abs(tau[j]), lim))
            k0 = c * n_sub
            for s in range(n_sub):
                k = k0 + s
                K.step_held(ids[i], PP[i], X[i], tau, tables[i, k : k + 1], dt, 1)
                ae = 0.0
                for j in range(3):
                    e = target[j] - X[i, j]
                    ae += abs(e)
                    st = target[j] - q0[j]
                    sd = 1.0 if st > 0 else -1.0
                    acc[i, ACC_PEAK + j] = max(acc[i, ACC_PEAK + j], (X[i, j] - q0[j]) * sd)
                    if abs(e) > 0.02 * abs(st):
                        acc[i, ACC_LASTOUT + j] = (k + 1) * dt
                acc[i, ACC_IAE] += 0.5 * dt * (acc[i, ACC_PREV_AE] + ae)
                acc[i, ACC_PREV_AE] = ae
                bad = False
                for j in range(6):
                    if not np.isfinite(X[i, j]):
                        bad = True
                for j in range(3, 6):
                    if abs(X[i, j]) > K.DIVERGENCE_RATE:
                        bad = True
                if bad:
                    acc[i, ACC_DIVERGED] = 1.0
                    break
