"""Rendering of an episode as an RGB picture (matplotlib, headless)."""

from __future__ import annotations

import numpy as np

from .extras import require


def render_history(history: np.ndarray, u_max: float) -> np.ndarray:
    """Plot reference vs position, tracking error and valve command of rows (t, x, x_ref, error, u) in SI
    units; returns an (H, W, 3) uint8 image. matplotlib is imported here so the env runs without it."""
    FigureCanvasAgg = require("matplotlib.backends.backend_agg", "plot", "render_mode='rgb_array'").FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(6.4, 4.8), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax_x, ax_e, ax_u = fig.subplots(3, 1, sharex=True)
    t, x, x_ref, err, u = history.T if len(history) else (np.zeros(0),) * 5
    ax_x.plot(t, x_ref * 1e3, "k--", lw=1, label="reference")
    ax_x.plot(t, x * 1e3, "C0", lw=1, label="position")
    ax_x.set_ylabel("x [mm]")
    ax_x.legend(loc="upper right", fontsize=7)
    ax_e.plot(t, err * 1e6, "C3", lw=1)
    ax_e.set_ylabel("error [um]")
    ax_u.plot(t, u, "C2", lw=1)
    ax_u.set_ylim(-1.05 * u_max, 1.05 * u_max)
    ax_u.set_ylabel("u [V]")
    ax_u.set_xlabel("t [s]")
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
