"""arm3dof.robust.references: the thesis step, the step x 1.1 and seeded random targets."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import arm3dof  # noqa: F401  (registers Arm3DOF-v0)
from arm3dof.envs.arm import RANDOM_HIGH, RANDOM_LOW
from arm3dof.model.reference import THESIS_TARGET, StepReference
from arm3dof.robust.references import reference_set


def test_the_set_is_the_thesis_step_the_larger_step_and_k_random_targets():
    refs = reference_set(seed=7, k=6)
    assert [r.name for r in refs] == ["thesis step", "step x1.1", *(f"random {i}" for i in range(1, 7))]
    assert refs[0].target == THESIS_TARGET
    assert np.allclose(refs[1].target, 1.1 * np.asarray(THESIS_TARGET), rtol=1e-15, atol=0)
    targets = np.array([r.target for r in refs[2:]])
    assert np.all((targets >= RANDOM_LOW) & (targets <= RANDOM_HIGH))
    assert len({t.tobytes() for t in targets}) == 6
    for r in refs:
        assert isinstance(r.reference, StepReference) and r.reference.target == r.target
        q, qd = r.reference.evaluate(np.array([0.0, 5.0, 10.0]))
        assert np.array_equal(q, np.tile(r.target, (3, 1))) and not qd.any()
    assert refs[0].smallest_step == pytest.approx(np.pi / 6)


def test_random_targets_are_seeded_and_drawn_as_the_environment_draws_them():
    a, b = reference_set(seed=11, k=5), reference_set(seed=11, k=5)
    assert [r.target for r in a] == [r.target for r in b]
    assert [r.target for r in a[2:]] != [r.target for r in reference_set(seed=12, k=5)[2:]]
    # more targets extend the list without changing the first ones
    assert [r.target for r in reference_set(seed=11, k=8)[:7]] == [r.target for r in a]
    # the environment's reference="random" reset with the same seed draws the first target first
    obs, _ = gym.make("Arm3DOF-v0", reference="random").reset(seed=11)
    assert np.array_equal(obs[6:9], np.float32(a[2].target))
    assert len(reference_set(seed=0, k=0)) == 2


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"), ({"seed": True}, "seed"), ({"k": -1}, "k "),
     ({"k": 2.0}, "k "), ({"scale": 0.0}, "scale"), ({"scale": float("inf")}, "scale"), ({"scale": "1.1"}, "scale")],
)  # fmt: skip
def test_bad_arguments_are_refused(kw, match):
    args = {"seed": 0, **kw}
    with pytest.raises(ValueError, match=match):
        reference_set(**args)
