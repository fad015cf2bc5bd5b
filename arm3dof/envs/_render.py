"""Drawing the arm for ``render_mode="rgb_array"`` and ``"human"`` (matplotlib, optional).

``rgb_array`` draws on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, so it
neither needs a display nor touches pyplot's global backend. ``human`` uses pyplot and
needs an interactive backend (TkAgg, QtAgg, ...); without one (a headless machine) it
falls back quietly to drawing off-screen: the note is logged once at INFO level on the
``arm3dof.envs`` logger, not warned, so that gymnasium's ``check_env`` passes with warnings
turned into errors.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, cast

import numpy as np
from gymnasium.error import DependencyNotInstalled

from arm3dof.model.params import ArmParams

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D

_NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template", "module://matplotlib_inline.backend_inline"}
_SIZE_INCHES = 4.0
_DPI = 100  # frames are 400 x 400 pixels
_TICK_FONT = 7  # [pt]
_LABEL_FONT = 9  # [pt]
#: the 3-D axes' rectangle, in figure fractions (room for the labels below and on the right)
_AXES_LEFT, _AXES_BOTTOM, _AXES_WIDTH, _AXES_HEIGHT = 0.0, 0.06, 0.9, 0.88


def _import_matplotlib():
    try:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - matplotlib is a dependency
        raise DependencyNotInstalled(
            "rendering Arm3DOF-v0 needs matplotlib: run `pip install matplotlib` or use render_mode=None"
        ) from exc
    return matplotlib, Figure, FigureCanvasAgg


def arm_points(q: np.ndarray, params: ArmParams) -> np.ndarray:
    """Return the base, shoulder, elbow and end-effector positions (eqs. 3.29-3.31), shape (4, 3)."""
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    c23, s23 = np.cos(q[1] + q[2]), np.sin(q[1] + q[2])
    elbow_reach = params.a2 * c2
    reach = elbow_reach + params.a3 * c23
    return np.array(
        [
            [0.0, 0.0, 0.0],
            [0.0, 0.0, params.d1],
            [c1 * elbow_reach, s1 * elbow_reach, params.d1 + params.a2 * s2],
            [c1 * reach, s1 * reach, params.d1 + params.a2 * s2 + params.a3 * s23],
        ]
    )


class ArmRenderer:
    """Keeps one figure and draws only what moves on every frame (blitting).

    The static part of the frame (panes, grid, ticks, labels, legend) depends only on the
    view, which never changes, so it is drawn once and kept as a background; a frame
    restores that background and draws the two lines, the target's tip and the time over
    it (matplotlib's blitting recipe). The background is taken again after every full draw
    (the ``draw_event``), so a resized window in ``human`` mode stays right.

    ``blit=False`` draws the whole figure for every frame instead (much slower): the reference
    that the tests compare the blitted frames with, and ``benchmarks/bench_render.py`` times.
    """

    def __init__(self, mode: str, params: ArmParams, fps: float, *, blit: bool = True) -> None:
        self.mode = mode
        self.params = params
        self.fps = fps
        self.blit = blit
        self._fig: Figure | None = None
        self._warned = False

    def _setup(self) -> None:
        matplotlib, Figure, FigureCanvasAgg = _import_matplotlib()
        from matplotlib.ticker import MaxNLocator

        self._interactive = False
        if self.mode == "human":
            import matplotlib.pyplot as plt

            self._plt = plt
            backend = matplotlib.get_backend().lower()
            self._interactive = backend not in _NON_INTERACTIVE
            if not self._interactive and not self._warned:
                self._warned = True
                # Quietly off-screen (no warning, so that gymnasium's check_env passes with
                # warnings as errors on a headless machine); the note is logged at INFO level.
                logging.getLogger("arm3dof.envs").info(
                    f"render_mode='human' needs an interactive matplotlib backend, but the backend is {backend!r} "
                    "(no display?): no window is shown. Set MPLBACKEND (e.g. TkAgg, QtAgg) or use "
                    "render_mode='rgb_array'."
                )
            fig = plt.figure(figsize=(_SIZE_INCHES, _SIZE_INCHES), dpi=_DPI)
        else:
            fig = Figure(figsize=(_SIZE_INCHES, _SIZE_INCHES), dpi=_DPI)
            FigureCanvasAgg(fig)
        # The 3-D box is drawn inside its axes' rectangle but its tick labels and axis labels
        # stand outside it: the rectangle leaves them room at the bottom and on the right.
        # cast: matplotlib's stubs type add_axes as returning Axes whatever the projection
        ax = cast("Axes3D", fig.add_axes((_AXES_LEFT, _AXES_BOTTOM, _AXES_WIDTH, _AXES_HEIGHT), projection="3d"))
        reach = self.params.a2 + self.params.a3
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        z_low, z_high = min(0.0, self.params.d1 - reach), self.params.d1 + reach
        ax.set_zlim(z_low, z_high)
        ax.set_box_aspect((1.0, 1.0, (z_high - z_low) / (2.0 * reach)))
        # Five labels at most per axis, so that they do not touch; x's last and y's first
        # would share the front corner, so neither is labelled.
        for axis, name, prune in ((ax.xaxis, "x", "upper"), (ax.yaxis, "y", "lower"), (ax.zaxis, "z", None)):
            axis.set_major_locator(MaxNLocator(nbins=4, prune=prune))
            axis.set_tick_params(labelsize=_TICK_FONT, pad=0)
            axis.set_label_text(f"{name} [m]", fontsize=_LABEL_FONT)
            axis.labelpad = 0
        artists = (
            ax.plot([], [], [], "--", color="tab:orange", lw=2, label="reference")[0],
            ax.plot([], [], [], "o", color="tab:orange", ms=6)[0],
            ax.plot([], [], [], "-o", color="tab:blue", lw=4, ms=5, label="arm")[0],
            fig.text(0.5, 0.97, "", ha="center", va="top", fontsize=_LABEL_FONT + 1),
        )
        self._target_line, self._target_tip, self._arm_line, self._title = artists
        ax.legend(loc="upper left", fontsize=_TICK_FONT, bbox_to_anchor=(-0.02, 1.06))
        # Blitting needs a canvas that can copy and restore its pixels (every Agg-based one:
        # rgb_array, TkAgg, QtAgg, macosx); on another (a cairo GUI) every frame is a full draw.
        self._blit = self.blit and bool(fig.canvas.supports_blit)
        if self._blit:
            for a in artists:
                a.set_animated(True)  # left out of full draws: the background holds none of them
            fig.canvas.mpl_connect("draw_event", self._on_draw)
        self._artists = artists
        self._background = None
        self._fig = fig

    def _on_draw(self, event) -> None:
        """After a full draw: keep it as the background and draw the moving artists over it."""
        assert self._fig is not None  # connected in _setup
        # a canvas that supports blitting (Agg-based) has copy_from_bbox; matplotlib's stubs type the base canvas
        self._background = self._fig.canvas.copy_from_bbox(self._fig.bbox)  # type: ignore[attr-defined]
        self._draw_artists()

    def _draw_artists(self) -> None:
        assert self._fig is not None  # called after _setup
        for a in self._artists:
            self._fig.draw_artist(a)

    def render(self, q: np.ndarray, r: np.ndarray, t: float) -> np.ndarray | None:
        if self._fig is None:
            self._setup()
        assert self._fig is not None  # set by _setup
        arm = arm_points(q, self.params)
        target = arm_points(r, self.params)
        self._arm_line.set_data_3d(arm[:, 0], arm[:, 1], arm[:, 2])
        self._target_line.set_data_3d(target[:, 0], target[:, 1], target[:, 2])
        self._target_tip.set_data_3d(target[-1:, 0], target[-1:, 1], target[-1:, 2])
        self._title.set_text(f"Arm3DOF  t = {t:.2f} s")
        canvas = self._fig.canvas
        if self._blit and self._background is not None:
            canvas.restore_region(self._background)
            self._draw_artists()
        else:
            canvas.draw()  # with blitting, only the first frame: the background (and the artists, in _on_draw)
        if self.mode == "human":
            if self._interactive:
                if self._blit:
                    canvas.blit(self._fig.bbox)
                canvas.flush_events()
                self._plt.show(block=False)
                self._plt.pause(1.0 / self.fps)
            return None
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]  # rgb_array: an Agg canvas

    def close(self) -> None:
        if self._fig is not None and self.mode == "human":
            self._plt.close(self._fig)
        self._fig = None
