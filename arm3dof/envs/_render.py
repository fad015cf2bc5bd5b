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

import numpy as np
from gymnasium.error import DependencyNotInstalled

from arm3dof.model.params import ArmParams

_NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template", "module://matplotlib_inline.backend_inline"}
_SIZE_INCHES = 4.0
_DPI = 100  # frames are 400 x 400 pixels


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
    """Base, shoulder, elbow and end-effector positions (eqs. 3.29-3.31), shape (4, 3)."""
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
    """Keeps one figure and updates its lines for every frame."""

    def __init__(self, mode: str, params: ArmParams, fps: float) -> None:
        self.mode = mode
        self.params = params
        self.fps = fps
        self._fig = None
        self._warned = False

    def _setup(self) -> None:
        matplotlib, Figure, FigureCanvasAgg = _import_matplotlib()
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
        ax = fig.add_subplot(projection="3d")
        reach = self.params.a2 + self.params.a3
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        z_low, z_high = min(0.0, self.params.d1 - reach), self.params.d1 + reach
        ax.set_zlim(z_low, z_high)
        ax.set_box_aspect((1.0, 1.0, (z_high - z_low) / (2.0 * reach)))
        fig.subplots_adjust(left=0.0, right=0.9, bottom=0.04, top=0.94)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        (self._target_line,) = ax.plot([], [], [], "--", color="tab:orange", lw=2, label="reference")
        (self._target_tip,) = ax.plot([], [], [], "o", color="tab:orange", ms=6)
        (self._arm_line,) = ax.plot([], [], [], "-o", color="tab:blue", lw=4, ms=5, label="arm")
        ax.legend(loc="upper left", fontsize=8)
        self._title = ax.set_title("")
        self._fig = fig

    def render(self, q: np.ndarray, r: np.ndarray, t: float) -> np.ndarray | None:
        if self._fig is None:
            self._setup()
        arm = arm_points(q, self.params)
        target = arm_points(r, self.params)
        self._arm_line.set_data_3d(arm[:, 0], arm[:, 1], arm[:, 2])
        self._target_line.set_data_3d(target[:, 0], target[:, 1], target[:, 2])
        self._target_tip.set_data_3d(target[-1:, 0], target[-1:, 1], target[-1:, 2])
        self._title.set_text(f"Arm3DOF  t = {t:.2f} s")
        if self.mode == "human":
            if self._interactive:
                self._fig.canvas.draw_idle()
                self._fig.canvas.flush_events()
                self._plt.show(block=False)
                self._plt.pause(1.0 / self.fps)
            else:
                self._fig.canvas.draw()
            return None
        self._fig.canvas.draw()
        return np.asarray(self._fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        if self._fig is not None and self.mode == "human":
            self._plt.close(self._fig)
        self._fig = None
