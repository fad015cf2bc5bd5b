"""A new compiled law, defined here and registered, runs through simulate, simulate_batch and the commands.

PD with gravity compensation and no feedback linearization: tau = Kp e - Kd qd + g(q), with the
thesis model's gravity terms (eqs. 3.73-3.76). Nothing in arm3dof/model/ knows about it: the law is
a :class:`arm3dof.control.CompiledLaw` (two compiled functions over its parameter vector) and a
controller class with ``kernel_law()``; the registry makes it a ``--controller`` of every command.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from arm3dof import ThesisModel, simulate, simulate_batch
from arm3dof.control import CompiledLaw, controller_names, register_controller
from arm3dof.control.registry import _REGISTRY
from arm3dof.model.reference import THESIS_TARGET

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import _pure_python as pure

KP, KD = 400.0, 40.0


@njit(cache=True, inline="always")
def _pdg_rate(W, rp, lane, x, r):
    """tau_i = kp_i (r_i - q_i) - kd_i qd_i + g_i(q): the gravity of the thesis model, G1 cos q2 + G2 cos(q2 + q3)."""
    c2 = math.cos(x[1])
    c23 = math.cos(x[1] + x[2])
    g2 = W[rp + 6, lane] * c2 + W[rp + 7, lane] * c23
    g3 = W[rp + 7, lane] * c23
    t1 = W[rp, lane] * (r[0] - x[0]) - W[rp + 3, lane] * x[3]
    t2 = W[rp + 1, lane] * (r[1] - x[1]) - W[rp + 4, lane] * x[4] + g2
    t3 = W[rp + 2, lane] * (r[2] - x[2]) - W[rp + 5, lane] * x[5] + g3
    return t1, t2, t3


@njit(cache=True, inline="always")
def _no_state(W, rp, lane, x, r):
    return 0.0, 0.0, 0.0


PDG_LAW = CompiledLaw("test_pd_gravity", 8, "torque", rate=_pdg_rate, zdot=_no_state)


@dataclass(frozen=True)
class PDGravity:
    """PD + gravity compensation: a controller with a compiled law."""

    kp: tuple = (KP, KP, KP)
    kd: tuple = (KD, KD, KD)
    model: object = None

    def kernel_law(self):
        p = ThesisModel().params
        g1 = p.m2 * p.a2 * p.g / 2.0 + p.m3 * p.a2 * p.g
        g2 = p.m3 * p.a3 * p.g / 2.0
        return PDG_LAW, np.array([*self.kp, *self.kd, g1, g2], dtype=np.float64), ()

    def describe(self):
        return {"kind": "pdg", "kp": list(self.kp), "kd": list(self.kd)}


def _pdg(kp=(KP, KP, KP), kd=(KD, KD, KD)) -> PDGravity:
    return PDGravity(tuple(float(v) for v in kp), tuple(float(v) for v in kd))


@pytest.fixture
def registered():
    register_controller("pdg", _pdg, "PD + gravity compensation (a test law)", ("kp", "kd"))
    yield
    _REGISTRY.pop("pdg")


def _reference_run(seconds: float, dt: float = 1e-3) -> np.ndarray:
    """The same law and plant in plain Python (math only, RK4, Coulomb sign held per step): q at every step."""
    target = THESIS_TARGET
    g1 = pure.M2 * pure.A2 * pure.G / 2 + pure.M3 * pure.A2 * pure.G
    g2c = pure.M3 * pure.A3 * pure.G / 2

    def deriv(x, sg):
        q, v = x[:3], x[3:6]
        m11, m22, m23, m32, m33, h1, h2, h3 = pure._terms(q[1], q[2], v[0], v[1], v[2], *sg)
        c2, c23 = math.cos(q[1]), math.cos(q[1] + q[2])
        tau = [KP * (target[j] - q[j]) - KD * v[j] for j in range(3)]
        tau[1] += g1 * c2 + g2c * c23
        tau[2] += g2c * c23
        tau = [max(-pure.LIM, min(pure.LIM, t)) for t in tau]
        det = m22 * m33 - m23 * m32
        r1, r2, r3 = tau[0] - h1, tau[1] - h2, tau[2] - h3
        return [v[0], v[1], v[2], r1 / m11, (m33 * r2 - m23 * r3) / det, (m22 * r3 - m32 * r2) / det]

    x = [0.0] * 6
    out = [x[:3]]
    for _ in range(round(seconds / dt)):
        sg = [pure._sign(x[3]), pure._sign(x[4]), pure._sign(x[5])]
        k1 = deriv(x, sg)
        k2 = deriv([x[i] + 0.5 * dt * k1[i] for i in range(6)], sg)
        k3 = deriv([x[i] + 0.5 * dt * k2[i] for i in range(6)], sg)
        k4 = deriv([x[i] + dt * k3[i] for i in range(6)], sg)
        x = [x[i] + dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(6)]
        out.append(x[:3])
    return np.array(out)


def test_simulate_runs_the_new_law_as_the_plain_python_loop_does():
    r = simulate(PDGravity(), seconds=2.0)
    want = _reference_run(2.0)
    assert np.max(np.abs(r.q - want)) < 1e-9  # libm's cos against the kernels' sincos: round-off only
    assert np.all(np.isnan(r.chi))  # a torque law has no synthetic control
    assert np.max(np.abs(r.tau)) <= 40.0
    # gravity compensated: the PD settles within the Coulomb friction's offset Fs / Kp of the target
    assert np.all(np.abs(r.error[-1]) < 2 * 0.04 / KP + 1e-6)


def test_simulate_batch_mixes_it_with_the_built_in_laws():
    from arm3dof import MPCController, PIDController

    ctrls = [PDGravity(), MPCController(), PDGravity(kp=(100.0,) * 3, kd=(20.0,) * 3), PIDController(), PDGravity()]
    b = simulate_batch(ctrls, seconds=2.0, disturbance="both", seeds=3, record=True)
    one = simulate(PDGravity(kp=(100.0,) * 3, kd=(20.0,) * 3), seconds=2.0, disturbance="both", seed=3)
    assert np.array_equal(b.recordings[2].q, one.q) and np.array_equal(b.recordings[2].tau, one.tau)
    assert np.array_equal(b.iae[0], b.iae[4]) and b.iae[0] != b.iae[2]
    assert np.array_equal(b.iae[1], simulate_batch([MPCController()], seconds=2.0, disturbance="both", seeds=3).iae[0])


def test_the_registry_makes_it_a_controller_of_the_commands(registered, capsys):
    from arm3dof.commands import robustness
    from arm3dof.commands import simulate as simulate_cmd

    assert "pdg" in controller_names()
    assert simulate_cmd.main(["--controller", "pdg", "--kp", "300", "300", "300", "--json", "--seconds", "2"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["run"]["controller"] == {"kind": "pdg", "kp": [300.0] * 3, "kd": [KD] * 3}
    assert simulate_cmd.main(["--controller", "pdg", "--seconds", "1"]) == 0
    assert "pdg" in capsys.readouterr().out
    assert " ".join(simulate_cmd.build_parser().format_help().split()).count("pdg: PD + gravity compensation") == 1
    assert robustness.main(["--controller", "pdg", "--plants", "8", "--json"]) == 0
    rob = json.loads(capsys.readouterr().out)
    assert rob["n_plants"] == 8 and 0.0 <= rob["pass_rate"] <= 1.0
    assert robustness.main(["--controller", "pdg", "--plants", "8", "--spec", "v2", "--json"]) == 0
    assert "tracking_pass_rate" in json.loads(capsys.readouterr().out)


def test_an_option_of_another_controller_is_refused(registered, capsys):
    from arm3dof.commands import simulate as simulate_cmd

    assert simulate_cmd.main(["--controller", "pdg", "--omega0", "5"]) == 2
    assert "--omega0 applies to --controller mpc only, not pdg" in capsys.readouterr().err
