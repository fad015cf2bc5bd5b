"""A constrained, receding-horizon MPC on the feedback-linearized arm, solved by OSQP.

The thesis's "MPC" (:class:`~arm3dof.control.MPCController`, eqs. 4.17-4.30) is a fixed
linear feedback whose torque limit is met only by choosing omega0 offline. This controller
solves one quadratic programme per control period instead, with the torque limit as a
constraint:

1. **Prediction model.** Feedback linearization (eq. 4.2) turns the arm into three double
   integrators qdd = chi (eq. 4.5). With chi held over each control period T (zero-order
   hold, as the sampled loop holds the torque) and an estimated input disturbance d,
   ``q[k+1] = q[k] + T qd[k] + T^2/2 (chi[k] + d)``, ``qd[k+1] = qd[k] + T (chi[k] + d)``.
   The decision variables are chi[0..N-1] (3 N of them); the states are eliminated
   (condensed QP), so the Hessian is fixed and block diagonal by joint.
2. **Cost.** Over k = 1..N: ``w_q |r[k] - q[k]|^2 + w_v |rd - qd[k]|^2`` plus, over
   k = 0..N-1, the move size ``w_dchi |chi[k] - chi[k-1]|^2`` (chi[-1]: the last move
   applied). The reference is extrapolated as r[k] = r + rd k T. Only the move size of chi
   is penalised, never chi itself, so holding a steady state that needs chi = -d costs
   nothing and the controller is offset-free.
3. **Offset-free estimate.** An input-disturbance observer on chi: after each period the
   measured acceleration mismatch ``(qd - qd_prev) / T - chi_prev`` is filtered into d
   (``d += L (mismatch - d)``). A nominal model that is off (masses, friction) leaves a
   constant mismatch at rest (gravity), which d absorbs, so the arm still reaches the target.
4. **Torque constraint.** ``tau_min <= M(q) chi[k] + h(q, qd) <= tau_max`` with M and h of
   the *nominal* model at the *measured* state for every k. For k = 0 this is exact: the
   torque M(q) chi[0] + h(q, qd) is what is commanded and held over the period, so the
   commanded torque never exceeds the limit. For k >= 1 the same M and h are a
   simplification (not re-linearized along the prediction): they under-estimate viscous
   friction while the arm speeds up, which makes the later plan optimistic but never
   the applied torque larger; replanning every period corrects it.
5. **Optional joint position limits** ``q_min <= q[k] <= q_max`` (hard; they can make the
   QP infeasible, e.g. when started outside them).
6. **Solver.** By default (``qp_solver="compiled"``) :mod:`arm3dof.control._cmpc_qp`
   does the whole period (observer, QP, fallback, clip) in compiled code: an active-set
   method on the torque rows with the cost's fixed inverse Hessians, the torque-space box
   QPs behind it, exact solutions with no tolerance (its docstring says how and why). It
   refuses the position limits of 5. ``qp_solver="osqp"`` keeps OSQP as the reference:
   the sparsity pattern is built once (:meth:`reset`); every period only the linear cost,
   the bounds and the values of the M-dependent rows are updated, and the solver
   warm-starts from the previous solution. With either solver, an unsolved QP (OSQP: any
   status but solved; compiled: the iteration limit reached) falls back to the previous
   plan shifted by one period, its first move's torque clipped to the limit; such events
   are counted in :attr:`ConstrainedMPC.qp_failures`, never silent. Every solve is timed
   (:attr:`ConstrainedMPC.solve_times`).

Default horizon: N = 25 periods of 10 ms, 0.25 s, about the time the thesis step takes at
the torque limit (settled within 2 % after 0.21 s), so the prediction sees the arm come to
rest and brakes in time without a terminal cost. The response hardly depends on it: on the
thesis step every N from 15 to 40 gives the same rise times (0.112, 0.082, 0.083 s), and on
a larger step to (3, -1.5, 2.3) rad N = 10 to 40 agree within 0.01 s; the solve time grows
about as N (``benchmarks/bench_cmpc.py`` measures it).

The commanded torque is finally clipped to +-torque_limit; this only removes the solver's
tolerance-level excess (``max_clip`` records the largest amount removed).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp
from numba import njit

from arm3dof._jit import notify_if_compiling
from arm3dof.control._cmpc_qp import (
    S_CHI,
    S_D,
    S_FAILURES,
    S_MAX_CLIP,
    S_PLAN,
    cmpc_init,
    cmpc_params,
    cmpc_sample,
    cmpc_sample_model,
    cmpc_state_size,
)
from arm3dof.limits import MAX_CONTROL_PERIOD, MAX_MPC_HORIZON
from arm3dof.model.compiled import solve_block
from arm3dof.model.dynamics import ArmModel, make_model
from arm3dof.model.loop import R_CHI, R_NOM, R_REF, R_U, R_X, CompiledLaw

__all__ = ["ConstrainedMPC"]

#: default horizon [control periods] (0.25 s at the default 10 ms; see the module docstring)
DEFAULT_HORIZON = 25
#: the QP solvers: the compiled box-QP solver (default) and OSQP (the reference)
QP_SOLVERS = ("compiled", "osqp")


# The prediction's matrix products, with sums in index order: numpy's ``@`` goes to BLAS,
# whose kernels (and so the last bits of every QP) differ from one CPU to another.
@njit(cache=True)
def _gram(S):
    """S^T S."""
    n, m = S.shape
    out = np.zeros((m, m))
    for a in range(m):
        for b in range(m):
            acc = 0.0
            for k in range(n):
                acc += S[k, a] * S[k, b]
            out[a, b] = acc
    return out


@njit(cache=True)
def _transposed_times(S, v):
    """S^T v."""
    n, m = S.shape
    out = np.zeros(m)
    for a in range(m):
        acc = 0.0
        for k in range(n):
            acc += S[k, a] * v[k]
        out[a] = acc
    return out


def _times(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """M x for 3 x 3 M, each row summed left to right."""
    return np.array([M[a, 0] * x[0] + M[a, 1] * x[1] + M[a, 2] * x[2] for a in range(3)])


def _positive(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _weights(name: str, value: Any, *, positive: bool) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be one number or three, got {value!r}") from None
    if arr.shape not in ((), (3,)):
        raise ValueError(f"{name} takes one value or three (one per joint), got {value!r}")
    arr = np.array(np.broadcast_to(arr, (3,)))
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or (positive and np.any(arr == 0)):
        kind = "positive" if positive else "non-negative"
        raise ValueError(f"{name} must be {kind} and finite, got {value!r}")
    return arr


def _limits(name: str, value: Any, default: float) -> np.ndarray:
    if value is None:
        return np.full(3, default)
    try:
        arr = np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)))
    except (TypeError, ValueError):
        raise ValueError(f"{name} takes one value or three (one per joint), got {value!r}") from None
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} must not be NaN, got {value!r}")
    return arr


@njit(cache=True)
def _law_init(S, CP, MEM, W, i0, m):
    for lane in range(m):
        cmpc_init(CP[i0 + lane], MEM[i0 + lane])


@njit(cache=True)
def _law_sample(S, CP, MEM, W, i0, m, k, t):
    """Run one control period of every run of the chunk.

    Calls :func:`~arm3dof.control._cmpc_qp.cmpc_sample` with the measured state, the reference and
    the nominal model's M and h at that state (the driver's ``R_NOM``).
    """
    for lane in range(m):
        i = i0 + lane
        p, s = CP[i], MEM[i]
        tau = cmpc_sample(
            p, s, W[R_X, lane], W[R_X + 1, lane], W[R_X + 2, lane], W[R_X + 3, lane], W[R_X + 4, lane],
            W[R_X + 5, lane], W[R_REF, lane], W[R_REF + 1, lane], W[R_REF + 2, lane], W[R_REF + 3, lane],
            W[R_REF + 4, lane], W[R_REF + 5, lane], W[R_NOM, lane], W[R_NOM + 1, lane], W[R_NOM + 2, lane],
            W[R_NOM + 3, lane], W[R_NOM + 4, lane], W[R_NOM + 5, lane], W[R_NOM + 6, lane], W[R_NOM + 7, lane],
        )  # fmt: skip
        for j in range(3):
            W[R_U + j, lane] = tau[j]
            W[R_CHI + j, lane] = s[S_CHI + j]


def _law_info(memory: np.ndarray) -> dict[str, Any]:
    return {"qp_failures": int(memory[S_FAILURES])}


#: the constrained MPC with its QP in compiled code, a sampled law: parameters and memory of
#: :mod:`arm3dof.control._cmpc_qp` (their sizes depend on the horizon)
CMPC_LAW = CompiledLaw(
    "cmpc", None, "torque", init=_law_init, sample=_law_sample, memory_size=cmpc_state_size, info=_law_info
)


class ConstrainedMPC:
    """Constrained receding-horizon MPC on the feedback-linearized arm, a sampled controller.

    Parameters
    ----------
    horizon
        N, the number of control periods predicted (default 25: 0.25 s at 10 ms).
    control_period
        [s] sampling period T; the torque is held over it (default 0.01).
    model
        Nominal model of the feedback linearization and the torque constraint:
        ``"thesis"``, ``"rigid_body"`` or an :class:`~arm3dof.model.dynamics.ArmModel`
        (possibly with perturbed parameters). It need not be the plant.
    torque_limit
        [N m] |tau_i| bound of the constraint; default the nominal model's (40).
    position_weight
        w_q [1/rad^2], one value or one per joint (default 1).
    velocity_weight
        w_v [s^2/rad^2] on the velocity error rd - qd (default 1e-3: 10 rad/s cost as much
        as 0.32 rad of error). It damps the approach: on the thesis step 0 gives 5-8 %
        overshoot, 1e-2 slows the rise to 0.235 s (the analytic edge law's 0.225 s).
    move_weight
        w_dchi [s^4/rad^2] on chi[k] - chi[k-1] (default 1e-7: a move of 100 rad/s^2 costs
        1e-3, as 0.03 rad of error for one period). Small enough to let the first moves
        jump to the limit; 1e-6 leaves 1.6 % overshoot on joint 3 of the thesis step.
    observer_gain
        L in [0, 1] of the input-disturbance observer (default 0.5: the estimate halves
        its error every period); 0 switches it off (no offset-free action). With masses
        20 % light the 8 N m payload pulse gives a peak error of 0.071 rad at L = 0.2,
        0.048 at 0.5 and 0.032 at 1 (deadbeat, which passes every velocity measurement's
        noise straight into the torque).
    q_min, q_max
        [rad] optional joint position limits (one value or three; default none).
    max_iter
        Iteration limit per solve (default 4000): OSQP's, or the compiled solver's
        iterations in all (one in most periods).
    eps
        OSQP absolute and relative tolerance (default 1e-6); the compiled solver is exact.
    qp_solver
        ``"compiled"`` (default: the torque-box QP solved exactly in compiled code, no
        position limits) or ``"osqp"``.

    Attributes
    ----------
    qp_failures : int
        QPs since :meth:`reset` that were not solved (infeasible, unconverged), each
        answered by the shifted previous plan.
    solve_times : list of float
        [s] wall time of every solve since :meth:`reset` (compiled: the whole period).
    max_clip : float
        [N m] largest amount the final clip to the limit removed since :meth:`reset`.
    chi, disturbance : ndarray (3,)
        The last move applied and the current disturbance estimate d [rad/s^2].

    Examples
    --------
    >>> import arm3dof
    >>> ctrl = ConstrainedMPC()
    >>> res = arm3dof.simulate(ctrl, seconds=1.0)
    >>> bool(abs(res.tau_command).max() <= 40.0), ctrl.qp_failures
    (True, 0)
    """

    def __init__(
        self,
        horizon: int = DEFAULT_HORIZON,
        control_period: float = 0.01,
        *,
        model: str | ArmModel = "thesis",
        torque_limit: float | None = None,
        position_weight: float | Sequence[float] = 1.0,
        velocity_weight: float | Sequence[float] = 1e-3,
        move_weight: float | Sequence[float] = 1e-7,
        observer_gain: float = 0.5,
        q_min: float | Sequence[float] | None = None,
        q_max: float | Sequence[float] | None = None,
        max_iter: int = 4000,
        eps: float = 1e-6,
        qp_solver: str = "compiled",
    ) -> None:
        if qp_solver not in QP_SOLVERS:
            raise ValueError(f"qp_solver must be one of {', '.join(QP_SOLVERS)}, got {qp_solver!r}")
        self.qp_solver = qp_solver
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be a positive whole number of control periods, got {horizon!r}")
        if horizon > MAX_MPC_HORIZON:  # building the QP grows as the cube of the horizon
            raise ValueError(f"horizon must be at most {MAX_MPC_HORIZON} control periods, got {horizon!r}")
        self.horizon = int(horizon)
        self.control_period = _positive("control_period", control_period)
        if self.control_period > MAX_CONTROL_PERIOD:  # the prediction's matrix exponentials overflow beyond
            raise ValueError(f"control_period must be at most {MAX_CONTROL_PERIOD:g} s, got {control_period!r}")
        self.model = make_model(model)
        limit = self.model.params.torque_limit if torque_limit is None else torque_limit
        self.torque_limit = _positive("torque_limit", limit)
        self.position_weight = _weights("position_weight", position_weight, positive=True)
        self.velocity_weight = _weights("velocity_weight", velocity_weight, positive=False)
        self.move_weight = _weights("move_weight", move_weight, positive=True)
        try:
            gain = float(observer_gain)
        except (TypeError, ValueError):
            raise ValueError(f"observer_gain must be a number in [0, 1], got {observer_gain!r}") from None
        if not 0.0 <= gain <= 1.0:
            raise ValueError(f"observer_gain must be in [0, 1], got {observer_gain!r}")
        self.observer_gain = gain
        self.q_min = _limits("q_min", q_min, -math.inf)
        self.q_max = _limits("q_max", q_max, math.inf)
        if np.any(self.q_min >= self.q_max):
            raise ValueError(f"q_min must be below q_max on every joint, got q_min={q_min!r}, q_max={q_max!r}")
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")
        self.max_iter = int(max_iter)
        self.eps = _positive("eps", eps)
        self._position_limited = bool(np.any(np.isfinite(self.q_min)) or np.any(np.isfinite(self.q_max)))
        if self._position_limited and qp_solver == "compiled":
            raise ValueError(
                f"q_min/q_max (q_min={q_min!r}, q_max={q_max!r}) need qp_solver='osqp': the compiled "
                "solver takes the torque constraint only (a box in the torques)"
            )
        self._build_matrices()
        self._params: np.ndarray | None = None
        if qp_solver == "compiled":  # a line on stderr before numba compiles the solver (once, cached)
            probe = (np.zeros(1), np.zeros(1), 0, np.zeros(1), *([0.0] * 12))
            notify_if_compiling(cmpc_sample_model, probe, "constrained MPC's QP solver")
            self._params = cmpc_params(self)
        self.reset()

    # -- QP structure (fixed) -------------------------------------------------------------

    def _build_matrices(self) -> None:
        N, T = self.horizon, self.control_period
        k = np.arange(1, N + 1)[:, None]
        i = np.arange(N)[None, :]
        # q[k] - (q0 + k T qd0) = sum_{i<k} T^2 (k - i - 1/2) (chi_i + d); qd[k] - qd0 = sum_{i<k} T (chi_i + d)
        self._Sq = np.where(i < k, T * T * (k - i - 0.5), 0.0)
        self._Sv = np.where(i < k, T, 0.0)
        self._kT = k[:, 0] * T
        # Row sums (the free response to a constant d), exactly rounded: math.fsum.
        self._Sq_rows = np.array([math.fsum(row) for row in self._Sq.tolist()])
        self._Sv_rows = np.array([math.fsum(row) for row in self._Sv.tolist()])
        D = np.eye(N) - np.eye(N, k=-1)
        self._hess = []  # one N x N block per joint
        for j in range(3):
            H = 2.0 * (
                self.position_weight[j] * _gram(self._Sq)
                + self.velocity_weight[j] * _gram(self._Sv)
                + self.move_weight[j] * _gram(D)
            )
            self._hess.append(H)
        # Variable index of chi_k on joint j: 3 k + j.
        P = np.zeros((3 * N, 3 * N))
        for j in range(3):
            P[j::3, j::3] = self._hess[j]
        # The cost's entries are of order T^4 w_q: scale the whole cost (which leaves the
        # minimiser unchanged) so that the largest Hessian entry is 1 and OSQP's absolute
        # tolerance means the same thing for any period and weights.
        self._cost_scale = 1.0 / float(np.max(np.abs(P)))
        self._P = sp.csc_matrix(np.triu(P * self._cost_scale))
        # Constraint rows: 3 N torque rows (row 3 k + a: sum_b M[a, b] chi_k[b]), then, with
        # position limits, 3 N rows q_k[j] (row 3 N + 3 (k - 1) + j). The torque blocks keep all
        # nine entries of M in the pattern (explicit zeros included), so that only the values
        # change from period to period.
        rows, cols = [], []
        for kk in range(N):
            for a in range(3):
                for b in range(3):
                    rows.append(3 * kk + a)
                    cols.append(3 * kk + b)
        vals = [1.0] * len(rows)
        n_rows = 3 * N
        if self._position_limited:
            for kk in range(N):
                for j in range(3):
                    for ii in range(kk + 1):
                        rows.append(3 * N + 3 * kk + j)
                        cols.append(3 * ii + j)
                        vals.append(self._Sq[kk, ii])
            n_rows += 3 * N
        order = np.lexsort((np.asarray(rows), np.asarray(cols)))  # CSC order: by column, then row
        rows_a, cols_a, vals_a = (np.asarray(x)[order] for x in (rows, cols, vals))
        indptr = np.searchsorted(cols_a, np.arange(3 * N + 1))
        self._A = sp.csc_matrix((vals_a.astype(np.float64), rows_a, indptr), shape=(n_rows, 3 * N))
        # Where each M entry of each torque block sits in A.data, to update Ax in place.
        is_torque = rows_a < 3 * N
        self._torque_data = np.flatnonzero(is_torque)
        kk = rows_a[is_torque] // 3
        self._torque_m_index = (rows_a[is_torque] - 3 * kk) * 3 + (cols_a[is_torque] - 3 * kk)
        self._n_rows = n_rows

    def _new_solver(self):
        import osqp

        solver = osqp.OSQP()
        n = 3 * self.horizon
        # Copies: OSQP keeps and updates the matrices it is given in place, and every fresh
        # solver must start from the same pattern and values for runs to repeat bit for bit.
        solver.setup(
            self._P.copy(),
            np.zeros(n),
            self._A.copy(),
            np.full(self._n_rows, -1e30),
            np.full(self._n_rows, 1e30),
            verbose=False,
            warm_starting=True,
            polishing=False,
            eps_abs=self.eps,
            eps_rel=self.eps,
            max_iter=self.max_iter,
            # A fixed interval: OSQP's default (0) adapts rho after a share of the *setup time*,
            # which would make the iterates, and so the runs, depend on the machine's speed.
            adaptive_rho_interval=25,
        )
        return solver

    # -- SampledController --------------------------------------------------------------

    def reset(self) -> None:
        """Forget the previous run: a fresh solver (no warm start), zero estimate and counters."""
        self._solver = self._new_solver() if self.qp_solver == "osqp" else None
        if self._params is not None:
            self._state = np.zeros(cmpc_state_size(self._params))
            cmpc_init(self._params, self._state)
        self._plan = np.zeros((self.horizon, 3))
        self._prev_qd: np.ndarray | None = None
        self.chi = np.zeros(3)
        self.disturbance = np.zeros(3)
        self.qp_failures = 0
        self.solve_times: list[float] = []
        self.max_clip = 0.0

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray) -> np.ndarray:
        """Solve one period's QP (compiled or OSQP) and return the first move's torque [N m], clipped."""
        q = np.asarray(q, dtype=np.float64)
        qd = np.asarray(qd, dtype=np.float64)
        r = np.asarray(r, dtype=np.float64)
        rd = np.asarray(rd, dtype=np.float64)
        if self._solver is None:
            return self._compiled_call(q, qd, r, rd)
        N, T = self.horizon, self.control_period
        if self._prev_qd is not None and self.observer_gain > 0:
            mismatch = (qd - self._prev_qd) / T - self.chi
            self.disturbance = self.disturbance + self.observer_gain * (mismatch - self.disturbance)
        d = self.disturbance
        M = self.model.inertia(q)
        h = self.model.bias(q, qd)

        # Free response (chi = 0) of the prediction, per joint: (N, 3).
        q_free = q + np.outer(self._kT, qd) + np.outer(self._Sq_rows, d)
        qd_free = qd + np.outer(self._Sv_rows, d)
        r_pred = r + np.outer(self._kT, rd)
        lin = np.empty((N, 3))
        for j in range(3):
            g = self.position_weight[j] * _transposed_times(self._Sq, q_free[:, j] - r_pred[:, j])
            g += self.velocity_weight[j] * _transposed_times(self._Sv, qd_free[:, j] - rd[j])
            g[0] -= self.move_weight[j] * self.chi[j]
            lin[:, j] = 2.0 * g
        lo = np.tile(-self.torque_limit - h, N)
        hi = np.tile(self.torque_limit - h, N)
        if self._position_limited:
            lo = np.concatenate([lo, (self.q_min - q_free).ravel()])
            hi = np.concatenate([hi, (self.q_max - q_free).ravel()])
        Ax = np.empty_like(self._A.data)
        Ax[:] = self._A.data
        Ax[self._torque_data] = M.ravel()[self._torque_m_index]
        solver = self._solver
        solver.update(q=lin.ravel() * self._cost_scale, l=lo, u=hi, Ax=Ax)
        start = time.perf_counter()
        res = solver.solve(raise_error=False)
        self.solve_times.append(time.perf_counter() - start)

        import osqp

        if res.info.status_val == osqp.SolverStatus.OSQP_SOLVED and np.all(np.isfinite(res.x)):
            self._plan = res.x.reshape(N, 3).copy()
        else:
            # Fallback: the previous plan shifted by one period (its last move repeated).
            self.qp_failures += 1
            self._plan = np.vstack([self._plan[1:], self._plan[-1:]])
        tau_raw = _times(M, self._plan[0]) + h
        tau = np.clip(tau_raw, -self.torque_limit, self.torque_limit)
        self.max_clip = max(self.max_clip, float(np.max(np.abs(tau_raw - tau))))
        # The move actually applied (after the clip), for the observer and the move-size cost.
        # M's block structure (M01 = M02 = M10 = M20 = 0, both models), solved as the kernels solve it
        self.chi = np.array(solve_block(M[0, 0], M[1, 1], M[1, 2], M[2, 1], M[2, 2], *(tau - h).tolist()))
        self._prev_qd = qd.copy()
        return tau

    def _compiled_call(self, q: np.ndarray, qd: np.ndarray, r: np.ndarray, rd: np.ndarray) -> np.ndarray:
        # M and h of the nominal model in the same compiled call (the bits of inertia() and bias())
        s = self._state
        start = time.perf_counter()
        tau = cmpc_sample_model(
            self._params, s, int(self.model.kernel_id), self.model._P, *q.tolist(), *qd.tolist(), *r.tolist(),
            *rd.tolist(),
        )  # fmt: skip
        self.solve_times.append(time.perf_counter() - start)
        self._plan = s[S_PLAN : S_PLAN + 3 * self.horizon].reshape(self.horizon, 3)
        self.chi = s[S_CHI : S_CHI + 3].copy()
        self.disturbance = s[S_D : S_D + 3].copy()
        self.qp_failures = int(s[S_FAILURES])
        self.max_clip = float(s[S_MAX_CLIP])
        return np.array(tau)

    @property
    def kernel_law(self):
        """Give ``kernel_law()``: the compiled law (:data:`CMPC_LAW`), this controller's row, no shared data.

        With it the closed-loop driver runs the controller (``qp_solver="compiled"`` only; with
        OSQP the controller is a Python one, run plant by plant, and has no ``kernel_law``).
        """
        if self._params is None:
            raise AttributeError("kernel_law: qp_solver='osqp' runs in Python, not in the compiled closed loop")
        params = self._params
        return lambda: (CMPC_LAW, params, ())

    @property
    def plan(self) -> np.ndarray:
        """The current plan chi[0..N-1], shape (N, 3) [rad/s^2] (a copy): solved, or the fallback."""
        return self._plan.copy()

    def describe(self) -> dict[str, Any]:
        """JSON-ready description (the ``run.controller`` entry of the metrics document).

        Solve times are left out, so that the same run gives the same document; they are in
        :attr:`solve_times` (and ``benchmarks/bench_cmpc.py``).
        """
        return {
            "kind": "cmpc",
            "qp_solver": self.qp_solver,
            "model": self.model.name,
            "horizon": self.horizon,
            "control_period": self.control_period,
            "torque_limit": self.torque_limit,
            "position_weight": self.position_weight.tolist(),
            "velocity_weight": self.velocity_weight.tolist(),
            "move_weight": self.move_weight.tolist(),
            "observer_gain": self.observer_gain,
            "q_min": self.q_min.tolist() if np.any(np.isfinite(self.q_min)) else None,
            "q_max": self.q_max.tolist() if np.any(np.isfinite(self.q_max)) else None,
            "qp_failures": self.qp_failures,
            "qp_solves": len(self.solve_times),
        }

    def run_info(self) -> dict[str, Any]:
        """Return what the last run leaves in ``SimulationResult.info``: the QP failure count."""
        return {"qp_failures": self.qp_failures}

    def __repr__(self) -> str:
        return (
            f"ConstrainedMPC(horizon={self.horizon}, control_period={self.control_period!r}, "
            f"model={self.model.name!r}, torque_limit={self.torque_limit!r}, qp_solver={self.qp_solver!r})"
        )
