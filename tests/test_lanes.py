"""The lane kernels (arm3dof.model._lanes) against _run_one: the same metrics and recordings, bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from arm3dof import MPCController, OpenLoop, PIDController, RigidBodyModel, ThesisModel, simulate, simulate_batch
from arm3dof.model import _kernels as K
from arm3dof.model import _lanes as L
from arm3dof.model.params import ArmParams


@pytest.fixture
def lanes_spy(monkeypatch):
    """Counts, per closed_loop_batch call, the runs handed in and the runs the lane kernels left."""
    calls = []
    real = K._run_lanes

    def spy(pair, sel, *args):
        rest = real(pair, sel, *args)
        calls.append((sel.size, rest.size))
        return rest

    monkeypatch.setattr(K, "_run_lanes", spy)
    return calls


def _scalar(monkeypatch, f, *args, **kw):
    """``f`` with every run on _run_one (the lane kernels bypassed)."""
    with monkeypatch.context() as m:
        m.setattr(K, "_run_lanes", lambda pair, sel, *a: sel)
        return f(*args, **kw)


def _assert_same(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "recordings":
            assert (x is None) == (y is None)
            for ra, rb in zip(x or [], y or []):
                _assert_same(ra, rb)
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), f.name
        elif f.name != "info":
            assert x == y, f.name


def _random_pids(n, seed, high=(300.0, 60.0, 40.0)):
    rng = np.random.default_rng(seed)
    return [
        PIDController(
            kp=tuple(rng.uniform(0, high[0], 3)),
            ki=tuple(rng.uniform(0, high[1], 3)),
            kd=tuple(rng.uniform(0, high[2], 3)),
        )
        for _ in range(n)
    ]


def test_sincos_lanes_is_sincos_bit_for_bit():
    rng = np.random.default_rng(0)
    edges = np.array([k * np.pi / 4 for k in range(-40, 41)])
    near = np.concatenate([np.nextafter(edges, np.inf), edges, np.nextafter(edges, -np.inf)])
    for _ in range(3):
        near = np.concatenate([near, np.nextafter(near, np.inf), np.nextafter(near, -np.inf)])
    x = np.concatenate(
        [
            near,
            rng.uniform(-4.0, 4.0, 20000),
            rng.uniform(-1e5, 1e5, 20000) * (1 - 1e-12),
            10.0 ** rng.uniform(-320, -1, 2000) * rng.choice([-1.0, 1.0], 2000),
            [0.0, -0.0, 5e-324, -5e-324, np.pi / 4, -np.pi / 4, 99999.9],
        ]
    )

    @K.njit
    def both(x, out):
        for i in range(x.size):
            out[i, 0], out[i, 1] = K.sincos(x[i])
            out[i, 2], out[i, 3] = L.sincos_lanes(x[i])

    out = np.empty((x.size, 4))
    both(x, out)
    assert np.array_equal(out[:, :2].view(np.int64), out[:, 2:].view(np.int64))


def test_ga_like_batches_are_identical_and_run_on_lanes(monkeypatch, lanes_spy):
    for n in (1, 3, 4, 5, 38):  # padding lanes (n not a multiple of LANES) and the GA's batch
        ctrls = _random_pids(n, seed=n)
        got = simulate_batch(ctrls, seconds=2.0)
        _assert_same(got, _scalar(monkeypatch, simulate_batch, ctrls, seconds=2.0))
    assert lanes_spy == [(n, 0) for n in (1, 3, 4, 5, 38)]


def test_saturating_and_diverging_runs_are_identical(monkeypatch, lanes_spy):
    # huge gains: runs that sit at the torque limit and runs that run away at different steps,
    # mixed in one chunk with runs that converge (their lanes keep going after the others stop)
    # (a constant torque spins the arm up until it runs away, later for a smaller one)
    ctrls = _random_pids(9, seed=7, high=(5e4, 5e3, 2e3)) + _random_pids(3, seed=8)
    ctrls += [OpenLoop(torque=(40.0, 40.0, 40.0)), OpenLoop(torque=(0.0, 25.0, 30.0)), OpenLoop(torque=(5.0, 0, 0))]
    kw = dict(seconds=60.0, dt=1e-2, record=True)
    got = simulate_batch(ctrls, **kw)
    want = _scalar(monkeypatch, simulate_batch, ctrls, **kw)
    assert 0 < got.diverged.sum() < len(ctrls) and (got.saturated_fraction > 0.5).any()
    _assert_same(got, want)
    assert lanes_spy == [(len(ctrls), 0)]


def test_references_disturbances_and_mismatched_plants_are_identical(monkeypatch, lanes_spy):
    ctrls = [MPCController(), MPCController(omega0=20.0, xi=0.9), PIDController(), OpenLoop(torque=(1.0, -2.0, 3.0))]
    ctrls += _random_pids(3, seed=3)
    heavy = ThesisModel(ArmParams(m3=1.5, viscous=0.3))
    plants = ["thesis", heavy, RigidBodyModel(), "thesis", heavy, RigidBodyModel(), "thesis"]
    for kw in (
        dict(reference="sine", disturbance="both", seeds=4),
        dict(reference="ramp", disturbance="noise", seeds=[1, 2, 3, 4, 5, 6, 7]),
        dict(plant=plants, disturbance="payload"),
        dict(plant=plants, reference="sine", disturbance="both", seeds=2, record=True),
    ):
        got = simulate_batch(ctrls, seconds=6.0, **kw)
        _assert_same(got, _scalar(monkeypatch, simulate_batch, ctrls, seconds=6.0, **kw))
    # one call per model pair: the thesis pairs on lanes, the two rigid-body plants (nominal: their
    # own model) of the last two batches on _run_one
    assert lanes_spy == [(7, 0), (7, 0), (5, 0), (2, 2), (5, 0), (2, 2)]


def test_single_recorded_simulation_is_identical(monkeypatch, lanes_spy):
    for ctrl in (PIDController(), MPCController(omega0=12.0)):
        got = simulate(ctrl, seconds=2.0, disturbance="both", seed=5)
        want = _scalar(monkeypatch, simulate, ctrl, seconds=2.0, disturbance="both", seed=5)
        _assert_same(got, want)
    assert lanes_spy == [(1, 0), (1, 0)]


class _HeldPID(PIDController):
    """A PID whose kernel vector asks for the torque held over each step (CTRL_SAMPLED)."""

    def kernel_vector(self):
        v = super().kernel_vector()
        v[K.CTRL_SAMPLED] = 1.0
        return v


def test_held_torque_stays_on_run_one_and_chi_disturbance_runs_on_lanes(monkeypatch, lanes_spy):
    ctrls = [MPCController(), PIDController(), _HeldPID()]
    kw = dict(seconds=1.0, disturbance="both", seeds=1)
    chi = simulate_batch(ctrls, disturbance_at="chi", **kw)
    _assert_same(chi, _scalar(monkeypatch, simulate_batch, ctrls, disturbance_at="chi", **kw))
    held = simulate_batch(ctrls, **kw)
    _assert_same(held, _scalar(monkeypatch, simulate_batch, ctrls, **kw))
    assert lanes_spy == [(3, 1), (3, 1)]  # the held torque's run on _run_one, at chi or not
    assert not np.array_equal(held.iae[1], held.iae[2])  # the held torque is another loop
    assert not np.array_equal(chi.iae[:2], held.iae[:2])  # at chi, the disturbance is another input


def test_chi_disturbance_on_drawn_plants_is_identical(monkeypatch, lanes_spy):
    # the Monte Carlo's case: perturbed thesis plants (nominal: the thesis default), payload + noise at
    # chi, mixed with torque-disturbed runs in one batch, recorded (the recorded d is M_nom(q_k) d_k)
    heavy = ThesisModel(ArmParams(m2=0.62, m3=0.63, viscous=3.6, coulomb=0.055))
    light = ThesisModel(ArmParams(m2=0.37, m3=0.41, viscous=1.4, coulomb=0.022))
    ctrls = [MPCController(), PIDController(), MPCController(omega0=12.0)] + _random_pids(5, seed=11)
    plants = [heavy, light] * 4
    for record in (False, True):
        kw = dict(plant=plants, disturbance="both", seeds=list(range(8)), seconds=10.0, record=record)
        got = simulate_batch(ctrls, disturbance_at="chi", **kw)
        _assert_same(got, _scalar(monkeypatch, simulate_batch, ctrls, disturbance_at="chi", **kw))
    assert lanes_spy == [(8, 0), (8, 0)]


def test_far_angles_fall_back_to_run_one(monkeypatch, lanes_spy):
    # an angle beyond the polynomial range (1e5 rad): the chunk stops, its runs go to _run_one (libm's sin/cos)
    q0 = np.zeros((6, 3))
    q0[1, 1] = 2.0e5
    ctrls = [PIDController()] * 6
    got = simulate_batch(ctrls, seconds=0.5, q0=q0)
    _assert_same(got, _scalar(monkeypatch, simulate_batch, ctrls, seconds=0.5, q0=q0))
    assert lanes_spy == [(6, L.LANES)]  # the chunk of run 1 went back; the other chunk ran on lanes


def test_lane_kernels_have_one_signature():
    simulate_batch([PIDController()], seconds=0.01)
    simulate_batch([PIDController()] * 40, seconds=0.01)
    simulate_batch([PIDController()] * 40, seconds=0.01, q0=np.zeros((40, 3)), record=True)
    simulate(PIDController(), seconds=0.01, q0=np.zeros(3)[::-1])
    assert len(L.lane_kernel(K.THESIS, K.THESIS, True).signatures) == 1
    assert all(len(k.signatures) == 1 for k in L._LANE_KERNELS.values())


def test_tuple_readers_list_every_element():
    W = np.arange(L.ROWS, dtype=np.float64)[:, None] * np.ones((1, L.LANES))
    assert L._params.py_func(W, L.R_P, 2) == tuple(W[L.R_P : L.R_P + K.KERNEL_PARAM_SIZE, 2])
    assert L._params.py_func(W, L.R_N, 1) == tuple(W[L.R_N : L.R_N + K.KERNEL_PARAM_SIZE, 1])
    assert L._controller.py_func(W, 3) == tuple(W[L.R_C : L.R_C + K.CTRL_SIZE, 3])
