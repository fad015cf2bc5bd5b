"""Run a trained policy (or any controller) through the thesis's experiments: :func:`evaluate_policy`.

The experiments (:data:`EVALUATIONS`):

===============  ======================================================  =======
name             run                                                     horizon
===============  ======================================================  =======
``step``         (0, 0, 0) -> (pi/2, -pi/6, -pi/4) (thesis section 5.1)   5 s
``ramp``         thesis Fig. 5.21 (see :mod:`arm3dof.experiments`)        10 s
``sine``         thesis Fig. 5.20                                         10 s
``disturbance``  the step with payload pulse and vibration noise          10 s
                 (``"both"``, section 5.3)
===============  ======================================================  =======

Each run goes through :func:`arm3dof.experiments.run_experiment`, exactly as the classical
controllers do; the command line is :mod:`arm3dof.commands.evaluate`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["EVALUATIONS", "evaluate_policy"]

#: experiment name -> (experiment of arm3dof.experiments, disturbance)
EVALUATIONS: dict[str, tuple[str, str]] = {
    "step": ("step", "none"),
    "ramp": ("ramp", "none"),
    "sine": ("sine", "none"),
    "disturbance": ("step", "both"),
}


def evaluate_policy(
    controller, experiments: list[str] | None = None, *, plant: str = "thesis", seed: int = 0, dt: float = 1e-3
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run ``controller`` through ``experiments``; return (document, results by name).

    The document maps each name to ``compute_metrics(result)`` plus a ``run`` entry laid
    out as ``arm3dof simulate --json``'s.
    """
    # lazy: not at evaluate's start-up: --help and argument errors stay light
    from arm3dof.experiments import run_experiment
    from arm3dof.metrics import compute_metrics

    doc: dict[str, Any] = {}
    results = {}
    describe = getattr(controller, "describe", None)
    description = describe() if callable(describe) else {"kind": type(controller).__name__}
    for name in experiments or list(EVALUATIONS):
        if name not in EVALUATIONS:
            raise ValueError(f"unknown experiment {name!r}; expected one of {list(EVALUATIONS)}")
        experiment, disturbance = EVALUATIONS[name]
        result = run_experiment(controller, experiment, plant=plant, disturbance=disturbance, seed=seed, dt=dt)
        metrics = compute_metrics(result)
        metrics["run"] = {
            "controller": description,
            "model": description.get("nominal_model") or description.get("model"),
            "plant": result.info["plant"],
            "experiment": experiment,
            "target": result.info["target"],
            "disturbance": disturbance,
            "seconds": result.info["seconds"],
            "dt": dt,
            "seed": result.info["seed"],
        }
        doc[name] = metrics
        results[name] = result
    return doc, results
