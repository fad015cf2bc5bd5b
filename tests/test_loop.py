"""The compiled closed-loop driver (arm3dof.model.loop): results, batching, fallbacks, signatures, cache keys."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from arm3dof import MPCController, OpenLoop, PIDController, RigidBodyModel, ThesisModel, simulate, simulate_batch
from arm3dof.control import SampledLaw
from arm3dof.model import _kernels as K
from arm3dof.model import loop as L
from arm3dof.model.params import ArmParams

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import make_loop_golden  # noqa: E402

GOLDEN = ROOT / "tests" / "data" / "loop_golden.npz"


def _assert_same(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "recordings":
            assert (x is None) == (y is None)
            for ra, rb in zip(x or [], y or []):
                _assert_same(ra, rb)
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), f.name
        elif f.name not in ("info",):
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


@pytest.mark.parametrize("case", [c[0] for c in make_loop_golden.cases()])
def test_results_equal_the_kernels_it_replaced(case):
    # tests/data/loop_golden.npz was written by tools/make_loop_golden.py on the kernels the driver
    # replaced (_run_one and the lane kernels, d46d846): the same float64 operations, so the same bits
    golden = np.load(GOLDEN)
    name, ctrls, kw = next(c for c in make_loop_golden.cases() if c[0] == case)
    b = simulate_batch(ctrls, **kw)
    for m in make_loop_golden.METRICS:
        assert np.array_equal(np.asarray(getattr(b, m)), golden[f"{name}.{m}"], equal_nan=True), m
    for i, r in enumerate(b.recordings or []):
        for g in make_loop_golden.RECORDED:
            assert np.array_equal(getattr(r, g), golden[f"{name}.{i}.{g}"], equal_nan=True), (i, g)
    if case == "diverging":
        assert 0 < b.diverged.sum() < len(ctrls)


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


def test_a_run_is_the_same_alone_and_anywhere_in_a_batch():
    # chunks of LANES with padding lanes, several laws (continuous, sampled) and model pairs in one call
    heavy = ThesisModel(ArmParams(m3=1.5, viscous=0.3))
    ctrls = _random_pids(6, seed=1) + [MPCController(), OpenLoop(torque=(1.0, -2.0, 3.0))]
    ctrls += [SampledLaw(PIDController(), 0.01), SampledLaw(MPCController(omega0=9.0), 0.005)]
    plants = ["thesis", heavy, RigidBodyModel()] * 3 + ["thesis"]
    kw = dict(seconds=1.0, disturbance="both", seeds=list(range(len(ctrls))), record=True)
    for at in ("torque", "chi"):
        batch = simulate_batch(ctrls, plant=plants, disturbance_at=at, **kw)
        for i in (0, 3, 5, 6, 7, 8, 9):
            one = simulate_batch([ctrls[i]], plant=[plants[i]], disturbance_at=at, **{**kw, "seeds": [kw["seeds"][i]]})
            for f in ("iae", "tau_max", "last_outside_band", "final_error"):
                assert np.array_equal(getattr(batch, f)[i], getattr(one, f)[0]), (at, i, f)
            _assert_same(batch.recordings[i], one.recordings[0])


def test_sampled_law_holds_its_command_over_the_period():
    r = simulate(SampledLaw(PIDController(), 0.01), seconds=0.5, disturbance="noise", seed=3)
    cmd = r.tau_command[:500].reshape(50, 10, 3)
    assert np.all(cmd == cmd[:, :1])  # constant within each 10 ms period
    assert not np.all(cmd[1:, 0] == cmd[:-1, 0])
    assert np.all(np.isfinite(r.chi)) and np.all(r.chi[:500].reshape(50, 10, 3) == r.chi[:500:10, None])


def test_far_angles_run_again_with_exact_sines():
    # an angle beyond the polynomial range (1e5 rad): that chunk runs again with libm's sin and cos;
    # the result equals the exact kernel's, and the other chunk is untouched
    q0 = np.zeros((6, 3))
    q0[1, 1] = 2.0e5
    got = simulate_batch([PIDController()] * 6, seconds=0.3, q0=q0)
    assert np.all(np.isfinite(got.iae))
    assert np.array_equal(got.iae[4:], simulate_batch([PIDController()] * 2, seconds=0.3).iae)
    exact = [k for k in PIDController().kernel_law()[0]._kernels if k[3]]
    assert exact, "the exact-sine kernel was not used"


def test_a_singular_inertia_is_a_clear_error():
    # valid parameters keep M regular (ArmParams' ranges); a raw kernel vector with m11's coefficients
    # zeroed reaches the driver's check, which raises instead of integrating infinities
    from arm3dof.control.laws import OPEN_LOOP_LAW

    P = ThesisModel()._P.copy()
    P[[K._KA0, K._KA1, K._KA2, K._KA3]] = 0.0
    with pytest.raises(ValueError, match="singular inertia"):
        L.run_closed_loop(
            OPEN_LOOP_LAW, [K.THESIS], P[None], [K.THESIS], P[None], np.zeros((1, 3)), (), np.zeros((1, 21, 6)),
            [0], np.zeros((1, 11, 3)), [0], np.zeros((1, 3)), np.zeros((1, 3)), 1e-3, 10,
        )  # fmt: skip


def test_kernels_have_one_signature():
    simulate_batch([PIDController()], seconds=0.01)
    simulate_batch([PIDController()] * 40, seconds=0.01)
    simulate_batch([PIDController()] * 40, seconds=0.01, q0=np.zeros((40, 3)), record=True)
    simulate(PIDController(), seconds=0.01, q0=np.zeros(3)[::-1])  # a negative-stride view
    law = PIDController().kernel_law()[0]
    assert law._kernels and all(len(k.signatures) == 1 for k in law._kernels.values())


def test_readers_list_every_element():
    W = np.arange(L.R_LAW + 4, dtype=np.float64)[:, None] * np.ones((1, L.LANES))
    assert L._params.py_func(W, L.R_P, 2) == tuple(W[L.R_P : L.R_P + K.KERNEL_PARAM_SIZE, 2])
    assert L._state.py_func(W, L.R_X, 1) == tuple(W[L.R_X : L.R_X + 9, 1])
    assert L.stored_terms.py_func(W, L.R_NOM, 3) == tuple(W[L.R_NOM : L.R_NOM + 8, 3])
    assert L._ref.py_func(W, L.R_REF + 6, 0) == tuple(W[L.R_REF + 6 : L.R_REF + 12, 0])


def test_generated_drivers_are_cached_across_processes_and_kept_apart(tmp_path):
    # numba keys a closure's cache by its pickled cells, and a pickled dispatcher carries a per-process
    # UUID: without loop._stable_cache_key every new process would compile a driver again. And numba
    # names a function's code by its qualified name and a per-process counter: without loop._unique_names,
    # a driver loaded from the cache (law A) linked to the chunk function of one just compiled (law B).
    (tmp_path / "tiny_laws.py").write_text(
        textwrap.dedent(
            """
            from numba import njit
            from arm3dof.model.loop import CompiledLaw

            @njit(cache=True, inline="always")
            def p_rate(W, rp, lane, x, r):
                return W[rp, lane] * (r[0] - x[0]), W[rp, lane] * (r[1] - x[1]), W[rp, lane] * (r[2] - x[2])

            @njit(cache=True, inline="always")
            def hold(W, rp, lane, x, r):
                return W[rp, lane], W[rp, lane], W[rp, lane]

            @njit(cache=True, inline="always")
            def zdot(W, rp, lane, x, r):
                return 0.0, 0.0, 0.0

            A = CompiledLaw("tiny_p", 1, "chi", rate=p_rate, zdot=zdot)
            B = CompiledLaw("tiny_hold", 1, "torque", rate=hold, zdot=zdot)
            """
        )
    )
    script = textwrap.dedent(
        """
        import sys
        sys.path.insert(0, sys.argv[1])
        import numpy as np
        import tiny_laws
        from arm3dof import ThesisModel
        from arm3dof.model import loop

        P = ThesisModel()._P[None]
        out = []
        for name in sys.argv[2:]:
            law = getattr(tiny_laws, name)
            met, _ = loop.run_closed_loop(law, [0], P, [0], P, np.array([[5.0]]), (), np.ones((1, 21, 6)), [0],
                                          np.zeros((1, 11, 3)), [0], np.zeros((1, 3)), np.zeros((1, 3)), 1e-3, 10)
            stats = loop.driver(0, 0, law, True).stats
            out += [repr(met[0, 0]), str(sum(stats.cache_hits.values()))]
        print(" ".join(out))
        """
    )
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)}

    def run(*laws):
        r = subprocess.run(
            [sys.executable, "-c", script, str(tmp_path), *laws], env=env, capture_output=True, text=True
        )
        assert r.returncode == 0, r.stderr
        return r.stdout.split()

    iae_a, hits = run("A")
    assert hits == "0"  # compiled
    iae_b, hits_b, iae_a_again, hits_a = run("B", "A")  # B compiled here, then A from the cache
    assert (hits_b, hits_a) == ("0", "1")
    assert iae_a_again == iae_a and iae_b != iae_a
    # the case seen: the MPC law's driver compiled in one process, loaded from the cache in another
    # right after a new law's driver was compiled there
    mpc = "from arm3dof import MPCController, simulate; print(*simulate(MPCController(), seconds=0.01).tau[0])"
    first = subprocess.run([sys.executable, "-c", mpc], env=env, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    then = script.replace('print(" ".join(out))', 'print(" ".join(out))\n' + mpc.replace("; ", "\n"))
    r = subprocess.run([sys.executable, "-c", then, str(tmp_path), "B"], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == first.stdout.strip()
    assert np.allclose([float(v) for v in first.stdout.split()], [22.3378, -8.4406, 2.1466], atol=5e-5)
