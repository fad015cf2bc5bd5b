"""The references a robust design is judged on: the thesis step, a larger step, and seeded random targets.

Method
------
Every verdict so far rests on one reference, the thesis step (0, 0, 0) -> (pi/2, -pi/6,
-pi/4); a design tuned on it can sit at the torque limit there and beyond it on any larger
move. :func:`reference_set` gives the set issue 30 asks a plant to pass on, all steps from
rest at q = 0 over the same 10 s:

1. ``"thesis step"``: :data:`~arm3dof.model.reference.THESIS_TARGET`;
2. ``"step x1.1"``: the same step scaled by ``scale`` (1.1), so that a design with no torque
   margin on the thesis step fails here;
3. ``"random 1"`` .. ``"random k"``: k targets drawn uniformly from the environment's target
   box :data:`~arm3dof.envs.arm.RANDOM_LOW` .. :data:`~arm3dof.envs.arm.RANDOM_HIGH` (the
   box ``reference="random"`` trains RL on), from ``numpy.random.default_rng(seed)``, one
   (3,) draw per target in order.

A plant passes a specification when it passes on every reference. Spec v1's overshoot is a
percentage of each joint's step, so a random target with a joint step near 0 makes that
joint's overshoot large from millimetres of motion: :attr:`ReferenceCase.smallest_step`
reports it, for whoever wires the set into the Monte Carlo to decide how to judge such joints.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from arm3dof.envs.arm import RANDOM_HIGH, RANDOM_LOW
from arm3dof.model.reference import THESIS_TARGET, StepReference

__all__ = ["STEP_SCALE", "ReferenceCase", "reference_set"]

STEP_SCALE = 1.1  #: the larger step: the thesis step x 1.1


class ReferenceCase(NamedTuple):
    """One reference of the set: its name, target [rad] and the reference object."""

    name: str
    target: tuple[float, float, float]  #: [rad] the step's end, from rest at q = 0
    reference: StepReference

    @property
    def smallest_step(self) -> float:
        """[rad] the smallest |target_i| over the joints (what spec v1's overshoot % divides by)."""
        return float(np.min(np.abs(self.target)))


def reference_set(seed: int, k: int = 5, scale: float = STEP_SCALE) -> list[ReferenceCase]:
    """Return the thesis step, the step x ``scale`` and ``k`` seeded random targets (see the module doc).

    Parameters
    ----------
    seed
        Seed of the random targets (a non-negative integer).
    k
        Number of random targets, >= 0.
    scale
        Factor of the larger step, > 0 (1.1 in issue 30).

    Returns
    -------
    list of ReferenceCase
        ``2 + k`` references, in the order above.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ValueError(f"k (the number of random targets) must be a non-negative integer, got {k!r}")
    if isinstance(scale, bool) or not isinstance(scale, (int, float, np.floating)) or not 0 < scale < np.inf:
        raise ValueError(f"scale must be a positive finite number, got {scale!r}")
    thesis = (float(THESIS_TARGET[0]), float(THESIS_TARGET[1]), float(THESIS_TARGET[2]))
    larger = (float(scale) * thesis[0], float(scale) * thesis[1], float(scale) * thesis[2])
    rng = np.random.default_rng(int(seed))
    draws = [rng.uniform(RANDOM_LOW, RANDOM_HIGH) for _ in range(int(k))]
    drawn = [(float(x[0]), float(x[1]), float(x[2])) for x in draws]
    cases = [("thesis step", thesis), (f"step x{float(scale):g}", larger)]
    cases += [(f"random {i + 1}", target) for i, target in enumerate(drawn)]
    return [ReferenceCase(name, target, StepReference(target)) for name, target in cases]
