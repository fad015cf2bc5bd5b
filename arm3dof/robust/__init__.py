"""Controllers over uncertain plants: the plant distribution, specs v1 and v2 and the Monte Carlo evaluation.

:mod:`arm3dof.robust.plants` draws the plants (masses, payload and friction factors, one
noise realisation each, from one seed; the factors by
:class:`~arm3dof.model.plant_distribution.PlantDistribution`, which the domain-randomized
environment shares) and states spec v1; :mod:`arm3dof.robust.evaluate`
runs any controller over them in chunks, locally or on Ray (:mod:`arm3dof.distributed`),
and summarises the outcome. :mod:`arm3dof.robust.spec_v2` judges step tracking and
disturbance rejection apart, with the disturbance at the joint torques or at chi.
:mod:`arm3dof.robust.references` lists the references a design is judged on (the thesis
step, the step x 1.1, seeded random targets); :mod:`arm3dof.robust.stats` gives every pass rate its exact (Clopper-Pearson) interval, and
the spread across seeds (median, range, interquartile mean with a bootstrap interval).
"""

from arm3dof.robust.evaluate import PlantEvaluation, evaluate_over_plants
from arm3dof.robust.plants import (
    DEFAULT_FRICTION_SPREAD,
    DEFAULT_MASS_SPREAD,
    SPEC,
    SPEC_TEXT,
    SPEC_V1,
    PlantDistribution,
    PlantSample,
    check_spread,
    draw_plants,
)
from arm3dof.robust.spec_v2 import SPEC_V2, SPEC_V2_TEXT, SpecV2Result, evaluate_spec_v2

__all__ = [
    "DEFAULT_FRICTION_SPREAD",
    "DEFAULT_MASS_SPREAD",
    "SPEC",
    "SPEC_TEXT",
    "SPEC_V1",
    "SPEC_V2",
    "SPEC_V2_TEXT",
    "PlantDistribution",
    "PlantEvaluation",
    "PlantSample",
    "SpecV2Result",
    "check_spread",
    "draw_plants",
    "evaluate_over_plants",
    "evaluate_spec_v2",
]
