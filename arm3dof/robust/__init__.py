"""Controllers over uncertain plants: the plant distribution, spec v1 and the Monte Carlo evaluation.

:mod:`arm3dof.robust.plants` draws the plants (masses, payload and friction factors, one
noise realisation each, from one seed) and states spec v1; :mod:`arm3dof.robust.evaluate`
runs any controller over them in chunks, locally or on Ray (:mod:`arm3dof.distributed`),
and summarises the outcome.
"""

from arm3dof.robust.evaluate import PlantEvaluation, evaluate_over_plants
from arm3dof.robust.plants import (
    DEFAULT_FRICTION_SPREAD,
    DEFAULT_MASS_SPREAD,
    SPEC,
    SPEC_TEXT,
    SPEC_V1,
    PlantSample,
    check_spread,
    draw_plants,
)

__all__ = [
    "DEFAULT_FRICTION_SPREAD",
    "DEFAULT_MASS_SPREAD",
    "SPEC",
    "SPEC_TEXT",
    "SPEC_V1",
    "PlantEvaluation",
    "PlantSample",
    "check_spread",
    "draw_plants",
    "evaluate_over_plants",
]
