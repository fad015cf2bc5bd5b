"""Figures: what a legend lists is on the axes, and reference lines say what they are."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from arm3dof import thesis_values as TV
from arm3dof.agents.outputs import FINAL_ERROR_BOUND, _rolling_mean_per_timestep, plot_training, training_figure
from arm3dof.tuning.pid import TunePIDConfig
from arm3dof.tuning.pid._report import PANELS, figure_inputs, fitness_figure, response_figure


def _lockstep_record(n_envs=8, rounds=5, seed=0):
    """Episodes as a DummyVecEnv of ``n_envs`` truncating at 500 steps records them: in groups at one timestep."""
    rng = np.random.default_rng(seed)
    episodes = []
    for r in range(rounds):
        for _ in range(n_envs):
            episodes.append(
                (500 * n_envs * (r + 1), len(episodes) + 1, float(-5000.0 / (r + 1) - rng.uniform(0, 50)), 500)
            )
    evaluations = [
        {
            "timesteps": t,
            "step_iae": 1.0 / (i + 1),
            "step_final_error": [0.1 / (i + 1), -0.01, 0.002],
            "random_iae_mean": 1.5 / (i + 1),
            "random_final_error_max_mean": 0.08 / (i + 1),
            "random_final_error_max_worst": float("nan"),  # no random pairs: no legend entry
        }
        for i, t in enumerate((4000, 8000, 12000, 16000))
    ]
    return {"episodes": episodes, "evaluations": evaluations}


def test_rolling_mean_has_one_value_per_timestep_and_is_the_mean_of_the_last_k():
    steps = np.array([10, 10, 10, 20, 20, 30, 40, 40], dtype=float)
    values = np.arange(8, dtype=float) ** 2
    at, mean = _rolling_mean_per_timestep(steps, values, 3)
    assert at.tolist() == [10, 20, 30, 40]
    assert mean.tolist() == pytest.approx([np.mean(values[i - 2 : i + 1]) for i in (2, 4, 5, 7)])


def test_training_curve_is_a_function_of_time_and_its_lines_are_labelled():
    import matplotlib.pyplot as plt

    record = _lockstep_record()
    record["evaluations"] = record["evaluations"][::-1]  # joined in timestep order whatever the order given
    fig = training_figure(record, "title")
    ax1, ax2, ax3 = fig.axes
    ret = np.array([e[2] for e in record["episodes"]])
    (mean_line,) = [ln for ln in ax1.get_lines() if ln.get_label().startswith("mean of the last")]
    x = mean_line.get_xdata()
    assert np.all(np.diff(x) > 0)  # no vertical saw-teeth where 8 episodes end together
    # 40 episodes would give a window of 4, but one never spans less than a vector step's 8
    assert "mean of the last 8 episodes" in ax1.get_legend_handles_labels()[1]
    low, high = ax1.get_ylim()
    assert low <= ret.min() and ret.max() <= high  # no episode cut off
    labels = ax3.get_legend_handles_labels()[1]
    assert f"acceptance bound |e(T)| <= {FINAL_ERROR_BOUND:g} rad" in labels
    assert not any("worst" in label for label in labels)  # an all-NaN series is neither drawn nor listed
    low, high = ax3.get_ylim()
    assert low < FINAL_ERROR_BOUND < high
    for ax in (ax2, ax3):
        for line in ax.get_lines():
            if line.get_label().startswith("thesis step"):
                assert np.all(np.diff(line.get_xdata()) > 0)
    plt.close(fig)
    assert plot_training(record, "title")[:8] == b"\x89PNG\r\n\x1a\n"


def test_final_error_bound_is_spec_v1s():
    from arm3dof.robust.plants import SPEC_V1

    assert FINAL_ERROR_BOUND == SPEC_V1["final_error_max"]


def _result(config, best):
    best = np.asarray(best, dtype=float)
    return SimpleNamespace(config=config, history_best=list(best), history_mean=list(1.5 * best))


def _fitness_figure(result):
    """The fitness figure of a result-like object, from the data tune-pid passes the renderer."""
    from arm3dof.tuning.pid._report import response_runs

    return fitness_figure(*figure_inputs(result, response_runs(result.config, dict(TV.PIDGA_GAINS))))


def test_fitness_figure_shows_the_thesis_line_it_lists():
    import matplotlib.pyplot as plt

    fig = _fitness_figure(_result(TunePIDConfig(), np.linspace(0.9, 0.5975, 20)))  # never reaches 0.5607
    (ax,) = fig.axes
    (label,) = [lab for lab in ax.get_legend_handles_labels()[1] if "thesis" in lab]
    assert str(TV.PIDGA_FITNESS) in label
    low, high = ax.get_ylim()
    assert low < TV.PIDGA_FITNESS < high
    plt.close(fig)


@pytest.mark.parametrize("kwargs", [{"reference": "ramp"}, {"objective": "ise"}, {"max_overshoot": 5.0}])
def test_fitness_figure_has_no_thesis_line_where_0_5607_is_not_comparable(kwargs):
    import matplotlib.pyplot as plt

    fig = _fitness_figure(_result(TunePIDConfig(**kwargs), np.linspace(3.0, 1.0, 20)))
    (ax,) = fig.axes
    assert ax.get_legend_handles_labels()[1] == ["best", "mean"]
    plt.close(fig)


def _inside(fig) -> bool:
    """Every artist's drawn extent (tick labels, axis labels, legend, title) lies inside the figure."""
    renderer = fig.canvas.get_renderer()
    box = fig.get_tightbbox(renderer).transformed(fig.dpi_scale_trans)  # inches -> display
    frame = fig.bbox
    return (
        frame.x0 - 0.5 <= box.x0 and box.x1 <= frame.x1 + 0.5 and frame.y0 - 0.5 <= box.y0 and box.y1 <= frame.y1 + 0.5
    )


@pytest.mark.parametrize(
    ("config", "kp"),
    [
        (TunePIDConfig(), 60.0),  # the default experiment: labels of three to four characters
        (TunePIDConfig(kp_bounds=(0.0, 2000.0)), 2000.0),  # chi(0) near -3e3: labels such as -2000
        (TunePIDConfig(reference="ramp"), 60.0),  # the whole 10 s run
    ],
)
def test_tune_pid_figures_fixed_margins_hold_every_label(config, kp):
    import matplotlib.pyplot as plt

    from arm3dof.tuning.pid._report import response_runs

    gains = {"kp": [kp] * 3, "ki": [0.5] * 3, "kd": [10.0] * 3}
    runs = response_runs(config, gains)
    spec, arrays = figure_inputs(_result(config, np.geomspace(30.0, 1e-3, 20)), runs)
    figures = [fitness_figure(spec, arrays)]
    figures += [response_figure(spec, arrays, name) for name in PANELS]
    for fig in figures:
        assert _inside(fig), fig.axes[0].get_ylabel()
        plt.close(fig)


@pytest.mark.parametrize(
    "config",
    [TunePIDConfig(), TunePIDConfig(reference="ramp"), TunePIDConfig(kp_bounds=(0.0, 2000.0))],
    ids=["step", "ramp", "large-kp"],
)
def test_tune_pid_panels_drawn_into_one_figure_are_those_of_new_figures(config):
    """render() draws the three response panels into one figure in turn; no pixel may differ from a new figure's."""
    from arm3dof.tuning.pid._report import FIGURE_NAMES, png_bytes, render, response_runs

    kp = config.kp_bounds[1]
    runs = response_runs(config, {"kp": [kp] * 3, "ki": [0.5] * 3, "kd": [10.0] * 3})
    spec, arrays = figure_inputs(_result(config, np.geomspace(30.0, 1e-3, 20)), runs)
    images = render(spec, arrays)
    assert tuple(images) == FIGURE_NAMES
    for name in PANELS:
        assert images[name] == png_bytes(response_figure(spec, arrays, name)), name
    assert images["fitness.png"] == png_bytes(fitness_figure(spec, arrays))
