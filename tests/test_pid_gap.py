"""The thesis-gap analysis (arm3dof.tuning.pid._gap): its shortcuts give what the direct computations give.

* every horizon's IAE from one recorded run equals a run of that horizon, bit for bit;
* the exact (matrix-exponential) linear loops agree with a tight DOP853 integration to its tolerance;
* the Euler loops as matrix powers agree with the step-by-step recurrence to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from arm3dof.control import THESIS_PID_GAINS, PIDController
from arm3dof.simulation import simulate, simulate_batch
from arm3dof.tuning.pid import _gap as G

GAINS = tuple(np.asarray(THESIS_PID_GAINS[k]) for k in ("kp", "ki", "kd"))
TARGET = G._TARGET


def test_every_horizon_from_one_run_is_that_horizons_run_bit_for_bit():
    kp, ki, kd = GAINS
    cumulative = G._cumulative_iae(simulate(PIDController(kp, ki, kd), seconds=20.0))
    for seconds in (*G.HORIZONS, 0.3, 0.5546, 0.7771, 1.0005):
        direct = simulate_batch([PIDController(kp, ki, kd)], seconds=seconds).iae[0]
        assert G._iae_at(cumulative, seconds) == direct, seconds


def test_gap_horizons_and_root_are_the_kernels():
    gap = G.thesis_gap({"kp": (60.0,) * 3, "ki": (0.0,) * 3, "kd": (10.0,) * 3})
    kp, ki, kd = GAINS
    for key, seconds in (("0.5", 0.5), ("5", 5.0), ("20", 20.0)):
        assert gap["horizon"][key] == G._iae(kp, ki, kd, seconds=seconds)
    root = gap["horizon_for_printed"]
    assert G._iae(kp, ki, kd, seconds=root - 1e-3) < G.PRINTED_FITNESS <= G._iae(kp, ki, kd, seconds=root + 1e-3)
    assert gap["dt"]["0.001"] == G._iae(kp, ki, kd)
    assert gap["tuned"]["10"] == G._iae((60.0,) * 3, (0.0,) * 3, (10.0,) * 3, seconds=10.0)
    run = simulate(PIDController(kp, ki, kd), seconds=5.0)
    assert gap["ours_torque_peak"] == [float(run.tau[np.argmax(np.abs(run.tau[:, j])), j]) for j in range(3)]


def test_orbit_is_the_sequence_of_powers():
    from scipy.linalg import expm

    rng = np.random.default_rng(3)
    # one-step matrices of stable loops, as in the analysis (eigenvalues of A - 2 I in the left half-plane)
    step = np.stack([expm(0.01 * (rng.normal(size=(4, 4)) - 2.0 * np.eye(4))) for _ in range(3)])
    y0 = rng.normal(size=(3, 4))
    for n in (0, 1, 7, 100, 1001, 5000):
        ys = [y0]
        for _ in range(n):
            ys.append(np.einsum("jab,jb->ja", step, ys[-1]))
        ys = np.array(ys)
        # rounding relative to each sample's size; the step-by-step reference itself drifts by ~n eps
        scale = np.abs(ys).max(axis=2, keepdims=True)
        assert np.all(np.abs(G._orbit(step, y0, n) - ys) <= 1e-12 * scale), n


def _dop853_filtered(kp, ki, kd, n_filter, seconds=5.0, dt=1e-3):
    def rhs(t, x):
        e = TARGET - x[:3]
        d = n_filter * (e - x[9:])
        return np.concatenate([x[3:6], kp * e + ki * x[6:9] + kd * d, e, d])

    t = np.arange(int(round(seconds / dt)) + 1) * dt
    sol = solve_ivp(rhs, (0.0, t[-1]), np.concatenate([np.zeros(9), TARGET]), method="DOP853", rtol=1e-12,
                    atol=1e-14, t_eval=t)  # fmt: skip
    return G._trapezoid(np.abs(TARGET[:, None] - sol.y[:3]).sum(axis=0), sol.t)


@pytest.mark.parametrize("n_filter", [30.0, 70.5, 100.0])
def test_filtered_derivative_exact_solution_matches_dop853(n_filter):
    assert G._filtered_derivative(*GAINS, n_filter) == pytest.approx(_dop853_filtered(*GAINS, n_filter), rel=1e-10)


def test_linear_reference_matches_dop853_and_the_kernel():
    kp, ki, kd = GAINS

    def rhs(t, x):
        e = TARGET - x[:3]
        return np.concatenate([x[3:6], kp * e + ki * x[6:] - kd * x[3:6], e])

    t = np.arange(5001) * 1e-3
    sol = solve_ivp(rhs, (0.0, 5.0), np.zeros(9), method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t)
    dop = G._trapezoid(np.abs(TARGET[:, None] - sol.y[:3]).sum(axis=0), sol.t)
    exact = G._linear_reference(kp, ki, kd)
    assert exact == pytest.approx(dop, rel=1e-10)
    # the report prints both to 9 decimals: RK4 at 1 ms is that close to the exact solution
    assert abs(exact - G._iae(kp, ki, kd)) < 5e-10


def _euler_loop(kp, ki, kd, h, seconds=5.0, lagged=True):
    """The recurrence step by step, as the thesis-gap text states it."""
    n = int(round(seconds / h))
    q, qd, z, e_prev = np.zeros(3), np.zeros(3), np.zeros(3), TARGET.copy()
    ae, states = [], []
    for _ in range(n + 1):
        e = TARGET - q
        ae.append(np.abs(e).sum())
        chi = kp * e + ki * z + (kd * (e - e_prev) / h if lagged else -kd * qd)
        states.append((q, qd, chi))
        e_prev = e
        q, qd, z = q + h * qd, qd + h * chi, z + h * e
    ae = np.array(ae)
    qs, qds, chis = (np.array(v) for v in zip(*states))
    return h * float(ae.sum() - 0.5 * (ae[0] + ae[-1])), G._torques(qs, qds, chis)


@pytest.mark.parametrize(("h", "lagged"), [(0.001, True), (0.0148, True), (0.02, False)])
def test_euler_as_matrix_powers_matches_the_recurrence(h, lagged):
    iae, taus = G._backward_difference(*GAINS, h, torque=True, lagged=lagged)
    iae_loop, taus_loop = _euler_loop(*GAINS, h, lagged=lagged)
    assert iae == pytest.approx(iae_loop, rel=1e-12)
    np.testing.assert_allclose(taus, taus_loop, rtol=1e-11, atol=1e-11)
