"""The values tune-pid's options take, importing nothing.

``tune-pid`` builds its parser from these and starts its report worker
(:mod:`arm3dof._figure_process`) before it loads the simulator, numba and pygad; the
modules that use them (:mod:`arm3dof.tuning._pid_config`, :mod:`arm3dof.tuning.pid`)
import them from here.
"""

from __future__ import annotations

__all__ = ["CONSTRAINT_MODES", "OBJECTIVES", "OUTPUT_FILES", "ROBUST_OBJECTIVES", "THESIS_BOUNDS"]

#: Thesis Appendix B: LB = 0, UB = (60, 60, 60, 3, 3, 3, 15, 15, 15).
THESIS_BOUNDS = {"kp": (0.0, 60.0), "ki": (0.0, 3.0), "kd": (0.0, 15.0)}
OBJECTIVES = ("iae", "ise", "itae")
CONSTRAINT_MODES = ("penalize", "reject")
#: scores of a candidate over N plants (``tune-pid --robust-objective``, see :mod:`arm3dof.tuning._pid_robust`)
ROBUST_OBJECTIVES = ("mean", "cvar", "pass")
#: the files of a run, in the order they are moved into place (result.json last)
OUTPUT_FILES = ("fitness.png", "joints.png", "torques.png", "chi.png", "report.md", "result.json")
