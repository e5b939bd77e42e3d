"""Rendering of an episode as an RGB picture, drawn with numpy alone (no matplotlib: lines are rasterised per pixel
column, text is a 5x7 bitmap font), 1-3 ms a frame (matplotlib took 200 ms), so that a video of every step of an
episode records in seconds.

A frame (`FRAME_HEIGHT` x `FRAME_WIDTH`, uint8 RGB) shows, from the top:

- the time t [s], the position x and the reference x_ref [mm] and the error [um] now, and the cylinder: its barrel over
  the stroke (+-x_stroke), the piston and its rods at x, a marker at x_ref;
- the position x against the reference x_ref (dashed) [mm] over the episode so far;
- the tracking error [um];
- the valve voltage u [V] (axis +-u_max).

The time axis spans the whole episode (0 to `duration`), so a video does not rescale it; the x and error panels scale
to the episode so far and show their range.

`Trace` keeps the rows (t, x, x_ref, error, u) of each env's current episode (and of its previous one, whose last
frame an env that has already restarted shows after the ending step) and its last frame, redrawn only when
the episode has advanced `refresh_steps` steps (`REFRESH_HZ` frames per simulated second) or restarted: the
envs' `render()` returns that frame (the same array until the next one), so that a video recorded one frame per step
(Gymnasium's `RecordVideo`) at the envs' `render_fps` (their steps per second) plays in real time and holds
`REFRESH_HZ` distinct frames a second, few enough to keep in memory.
"""

from __future__ import annotations

import numpy as np

FRAME_HEIGHT, FRAME_WIDTH = 320, 480
#: distinct frames per simulated second (`Trace`)
REFRESH_HZ = 50.0

_WHITE, _TEXT, _GRID, _BORDER = (255, 255, 255), (40, 40, 40), (225, 225, 225), (170, 170, 170)
_REF, _POSITION, _ERROR, _COMMAND = (0, 0, 0), (31, 119, 180), (214, 39, 40), (44, 160, 44)
_BARREL, _BORE, _ROD = (120, 120, 120), (236, 236, 236), (150, 150, 150)

# layout: a left margin for the labels, the cylinder strip on top, three panels, the time axis
_LEFT, _RIGHT = 64, FRAME_WIDTH - 8
_PLOT_W = _RIGHT - _LEFT
_PANEL_H, _PANEL_TOPS = 74, (64, 144, 224)
_AXIS_Y = _PANEL_TOPS[-1] + _PANEL_H + 6
_BARREL_Y = (28, 50)

# 5x7 glyphs, rows top to bottom, '#' set
_GLYPH_ROWS = {
    "0": (".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###."),
    "1": ("..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###."),
    "2": (".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####"),
    "3": ("####.", "....#", "....#", ".###.", "....#", "....#", "####."),
    "4": ("...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#."),
    "5": ("#####", "#....", "####.", "....#", "....#", "#...#", ".###."),
    "6": ("..##.", ".#...", "#....", "####.", "#...#", "#...#", ".###."),
    "7": ("#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#..."),
    "8": (".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###."),
    "9": (".###.", "#...#", "#...#", ".####", "....#", "...#.", ".##.."),
    ".": (".....", ".....", ".....", ".....", ".....", ".##..", ".##.."),
    "-": (".....", ".....", ".....", "#####", ".....", ".....", "....."),
    "+": (".....", "..#..", "..#..", "#####", "..#..", "..#..", "....."),
    "[": (".###.", ".#...", ".#...", ".#...", ".#...", ".#...", ".###."),
    "]": (".###.", "...#.", "...#.", "...#.", "...#.", "...#.", ".###."),
    " ": (".....",) * 7,
    "a": (".....", ".....", ".###.", "....#", ".####", "#...#", ".####"),
    "e": (".....", ".....", ".###.", "#...#", "#####", "#....", ".###."),
    "f": ("..##.", ".#..#", ".#...", "###..", ".#...", ".#...", ".#..."),
    "m": (".....", ".....", "##.#.", "#.#.#", "#.#.#", "#...#", "#...#"),
    "n": (".....", ".....", "#.##.", "##..#", "#...#", "#...#", "#...#"),
    "o": (".....", ".....", ".###.", "#...#", "#...#", "#...#", ".###."),
    "r": (".....", ".....", "#.##.", "##..#", "#....", "#....", "#...."),
    "s": (".....", ".....", ".####", "#....", ".###.", "....#", "####."),
    "t": (".#...", ".#...", "###..", ".#...", ".#...", ".#..#", "..##."),
    "u": (".....", ".....", "#...#", "#...#", "#...#", "#..##", ".##.#"),
    "x": (".....", ".....", "#...#", ".#.#.", "..#..", ".#.#.", "#...#"),
    "V": ("#...#", "#...#", "#...#", "#...#", "#...#", ".#.#.", "..#.."),
}
_GLYPHS = {ch: np.array([[c == "#" for c in row] for row in rows]) for ch, rows in _GLYPH_ROWS.items()}
_ADVANCE = 6


def _text(img: np.ndarray, y: int, x: int, text: str, color: tuple[int, int, int], right: bool = False) -> None:
    """Write `text` with its top-left corner (top-right if `right`) at row y, column x; unknown characters are
    blanks and what falls outside `img` is cut."""
    if right:
        x -= _ADVANCE * len(text) - 1
    h, w = img.shape[:2]
    for k, ch in enumerate(text):
        glyph = _GLYPHS.get(ch)
        x0 = x + _ADVANCE * k
        if glyph is None or x0 < 0 or x0 + 5 > w or y < 0 or y + 7 > h:
            continue
        img[y:y + 7, x0:x0 + 5][glyph] = color


def _number(v: float) -> str:
    s = f"{v:.3g}"
    return "0" if s == "-0" else s


def _background(u_max: float, duration: float) -> np.ndarray:
    """What every frame of a task shows: panel borders, labels, the command's and the time axis' ranges."""
    img = np.full((FRAME_HEIGHT, FRAME_WIDTH, 3), 255, dtype=np.uint8)
    for top, label in zip(_PANEL_TOPS, ("x [mm]", "e [um]", "u [V]"), strict=True):
        bottom = top + _PANEL_H - 1
        img[top, _LEFT - 1:_RIGHT + 1] = img[bottom, _LEFT - 1:_RIGHT + 1] = _BORDER
        img[top:bottom + 1, _LEFT - 1] = img[top:bottom + 1, _RIGHT] = _BORDER
        _text(img, top + _PANEL_H // 2 - 3, 4, label, _TEXT)
    top = _PANEL_TOPS[2]
    img[top + _PANEL_H // 2, _LEFT:_RIGHT] = _GRID
    _text(img, top + 1, _LEFT - 4, _number(u_max), _TEXT, right=True)
    _text(img, top + _PANEL_H - 8, _LEFT - 4, _number(-u_max), _TEXT, right=True)
    _text(img, _AXIS_Y, _LEFT, "0", _TEXT)
    _text(img, _AXIS_Y, _RIGHT - 1, _number(duration), _TEXT, right=True)
    _text(img, _AXIS_Y, (_LEFT + _RIGHT) // 2 - 15, "t [s]", _TEXT)
    for k, (name, color) in enumerate((("ref", _REF), ("x", _POSITION))):  # the legend: a line and its name
        y = _PANEL_TOPS[0] + 3 + 9 * k
        _text(img, y, _RIGHT - 22, name, color)
        img[y + 3, _RIGHT - 40:_RIGHT - 26] = color
        if name == "ref":
            img[y + 3, _RIGHT - 35:_RIGHT - 31] = _WHITE
    return img


def _line(panel: np.ndarray, u: np.ndarray, y: np.ndarray, color: tuple[int, int, int], dashed: bool = False
          ) -> None:
    """Draw the polyline through (u, y) into `panel` (H, W, 3): u the column coordinate (increasing), y the row
    coordinate (0 at the top), both in pixels; each column gets the polyline's extent over it, 2 pixels thick."""
    h, w = panel.shape[:2]
    if len(u) == 0:
        return
    j0, j1 = int(np.rint(u[0])), int(np.rint(u[-1]))
    if len(u) == 1 or j1 == j0:
        lo, hi = np.array([y.min()]), np.array([y.max()])
    else:
        edges = np.clip(np.arange(j0, j1 + 2) - 0.5, u[0], u[-1])
        ye = np.interp(edges, u, y)
        lo, hi = np.minimum(ye[:-1], ye[1:]), np.maximum(ye[:-1], ye[1:])
        col = np.rint(u).astype(np.intp) - j0
        starts = np.flatnonzero(np.r_[True, col[1:] != col[:-1]])
        at = col[starts]
        lo[at] = np.minimum(lo[at], np.minimum.reduceat(y, starts))
        hi[at] = np.maximum(hi[at], np.maximum.reduceat(y, starts))
    rows = np.arange(h)[:, None]
    mask = (rows >= np.rint(lo - 0.5)) & (rows <= np.rint(hi + 0.5))
    if dashed:
        mask &= ((np.arange(j0, j0 + len(lo)) // 5) % 2 == 0)[None, :]
    cols = slice(max(j0, 0), min(j0 + len(lo), w))
    panel[:, cols][mask[:, cols.start - j0:cols.stop - j0]] = color


def _scale(values: list[np.ndarray], min_span: float, with_zero: bool = False) -> tuple[float, float]:
    """(low, high) of the values, widened by 5 % on each side and to at least `min_span` (and to 0 if asked)."""
    lo, hi = min(float(v.min()) for v in values), max(float(v.max()) for v in values)
    if with_zero:
        lo, hi = min(lo, 0.0), max(hi, 0.0)
    pad = max(0.05 * (hi - lo), 0.5 * max(min_span - (hi - lo), 0.0))
    return lo - pad, hi + pad


def draw_frame(rows: np.ndarray, u_max: float, x_stroke: float, duration: float,
               background: np.ndarray | None = None) -> np.ndarray:
    """The frame (module docstring) of an episode's rows (n, 5): (t, x, x_ref, error, u) in SI units (u in V);
    `background` is `_background(u_max, duration)` if given (a cache of the static parts)."""
    img = (_background(u_max, duration) if background is None else background).copy()
    rows = rows[np.isfinite(rows).all(axis=1)]
    if len(rows) == 0:
        return img
    t, x, x_ref, err, u = rows.T
    x_mm, ref_mm, e_um = x * 1e3, x_ref * 1e3, err * 1e6
    col = t / duration * (_PLOT_W - 1)
    inner = _PANEL_H - 4  # 2 pixels of border room above and below the traces

    def panel_rows(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
        return 1.0 + (hi - v) / (hi - lo) * (inner - 1)

    # position against reference
    lo, hi = _scale([x_mm, ref_mm], 1e-3)
    panel = img[_PANEL_TOPS[0] + 1:_PANEL_TOPS[0] + _PANEL_H - 1, _LEFT:_RIGHT]
    _line(panel, col, panel_rows(ref_mm, lo, hi), _REF, dashed=True)
    _line(panel, col, panel_rows(x_mm, lo, hi), _POSITION)
    _text(img, _PANEL_TOPS[0] + 2, _LEFT - 4, _number(hi), _TEXT, right=True)
    _text(img, _PANEL_TOPS[0] + _PANEL_H - 9, _LEFT - 4, _number(lo), _TEXT, right=True)
    # error, with its zero line
    lo, hi = _scale([e_um], 1.0, with_zero=True)
    panel = img[_PANEL_TOPS[1] + 1:_PANEL_TOPS[1] + _PANEL_H - 1, _LEFT:_RIGHT]
    zero = int(np.rint(panel_rows(np.array([0.0]), lo, hi)[0]))
    panel[zero, :] = _GRID
    _line(panel, col, panel_rows(e_um, lo, hi), _ERROR)
    _text(img, _PANEL_TOPS[1] + 2, _LEFT - 4, _number(hi), _TEXT, right=True)
    _text(img, _PANEL_TOPS[1] + _PANEL_H - 9, _LEFT - 4, _number(lo), _TEXT, right=True)
    # valve command over +-1.05 u_max
    panel = img[_PANEL_TOPS[2] + 1:_PANEL_TOPS[2] + _PANEL_H - 1, _LEFT:_RIGHT]
    _line(panel, col, panel_rows(np.clip(u, -1.05 * u_max, 1.05 * u_max), -1.05 * u_max, 1.05 * u_max), _COMMAND)
    # the state now, and the cylinder over the stroke
    _text(img, 4, 4, f"t {t[-1]:.3f} s   x {x_mm[-1]:.3f} mm   ref {ref_mm[-1]:.3f} mm   "
                     f"e {_number(e_um[-1])} um", _TEXT)

    def at(pos: float) -> int:
        return int(np.rint(_LEFT + (np.clip(pos / x_stroke, -1.0, 1.0) + 1.0) / 2.0 * (_PLOT_W - 1)))

    top, bottom = _BARREL_Y
    mid = (top + bottom) // 2
    img[top:bottom + 1, _LEFT:_RIGHT] = _BARREL
    img[top + 2:bottom - 1, _LEFT + 2:_RIGHT - 2] = _BORE
    piston = at(x[-1])
    img[mid - 2:mid + 3, max(piston - _PLOT_W // 2 - 24, 0):min(piston + _PLOT_W // 2 + 24, FRAME_WIDTH)] = _ROD
    img[top + 2:bottom - 1, max(piston - 4, _LEFT + 2):min(piston + 5, _RIGHT - 2)] = _POSITION
    ref = at(x_ref[-1])
    for k in range(5):  # a downward triangle on the barrel's top edge
        img[top - 6 + k, max(ref - 4 + k, 0):ref + 5 - k] = _REF
    img[top:bottom + 1:3, ref] = _REF
    return img


class Trace:
    """The rows (t, x, x_ref, error, u) of each of `num_envs` envs' current episode and of its previous one, and
    their last frames (module docstring).

    Args:
        num_envs: N.
        capacity: rows per env to allocate (an episode's steps + 1); more are made room for.
        u_max: the valve voltage at a = 1 [V] (the command panel's range).
        x_stroke: the half stroke [m] (the cylinder's).
        duration: the episode's length [s] (the time axis).
        refresh_steps: steps between two distinct frames.
    """

    def __init__(self, num_envs: int, capacity: int, u_max: float, x_stroke: float, duration: float,
                 refresh_steps: int) -> None:
        self.rows = np.zeros((num_envs, max(int(capacity), 1), 5))
        self.count = np.zeros(num_envs, dtype=np.intp)
        self.u_max, self.x_stroke, self.duration = float(u_max), float(x_stroke), float(duration)
        self.refresh_steps = max(int(refresh_steps), 1)
        self._frames: list[np.ndarray | None] = [None] * num_envs
        self._drawn = np.zeros(num_envs, dtype=np.intp)
        self._previous: list[np.ndarray | None] = [None] * num_envs
        self._previous_frames: list[np.ndarray | None] = [None] * num_envs
        self._background: np.ndarray | None = None

    def restart(self, mask: np.ndarray | None = None) -> None:
        """Start a new episode for the envs in `mask` (bool (N,), default all); the one they ran becomes their
        previous one."""
        idx = range(len(self.count)) if mask is None else np.flatnonzero(mask)
        for i in idx:
            if self.count[i]:
                self._previous[i], self._previous_frames[i] = self.rows[i, :self.count[i]].copy(), None
            self.count[i] = 0
            self._frames[i] = None

    def add(self, rows: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Append its row of `rows` (N, 5) to every env (or to those in `mask`)."""
        if self.count.max() >= self.rows.shape[1]:
            self.rows = np.concatenate([self.rows, np.zeros_like(self.rows)], axis=1)
        if mask is None:
            self.rows[np.arange(len(self.count)), self.count] = rows
            self.count += 1
        else:
            idx = np.flatnonzero(mask)
            self.rows[idx, self.count[idx]] = rows[idx]
            self.count[idx] += 1

    def add_one(self, t: float, x: float, x_ref: float, error: float, u: float) -> None:
        """Append a row to env 0 (the single env's)."""
        n = self.count[0]
        if n >= self.rows.shape[1]:
            self.rows = np.concatenate([self.rows, np.zeros_like(self.rows)], axis=1)
        self.rows[0, n] = (t, x, x_ref, error, u)
        self.count[0] = n + 1

    def frame(self, i: int = 0, previous: bool = False) -> np.ndarray:
        """Env i's frame: redrawn if its episode advanced `refresh_steps` rows since the last one or restarted, else
        the last one (the same array); with `previous`, the last frame of its previous episode (if any)."""
        if self._background is None:
            self._background = _background(self.u_max, self.duration)
        if previous and self._previous[i] is not None:
            if self._previous_frames[i] is None:
                self._previous_frames[i] = draw_frame(self._previous[i], self.u_max, self.x_stroke, self.duration,
                                                      self._background)
            return self._previous_frames[i]
        n = int(self.count[i])
        frame = self._frames[i]
        if frame is None or n - self._drawn[i] >= self.refresh_steps or n < self._drawn[i]:
            frame = draw_frame(self.rows[i, :n], self.u_max, self.x_stroke, self.duration, self._background)
            self._frames[i], self._drawn[i] = frame, n
        return frame


def refresh_steps(control_rate: float) -> int:
    """Plant steps between two distinct frames at `control_rate` [Hz]: `REFRESH_HZ` frames per simulated second."""
    return max(int(round(control_rate / REFRESH_HZ)), 1)


def render_fps(steps_per_second: float) -> int | float:
    """The `render_fps` of an env stepped `steps_per_second` times per simulated second: one frame per step plays in
    real time (an int when it is one, as Gymnasium's `RecordVideo` expects)."""
    r = float(steps_per_second)
    return int(round(r)) if abs(r - round(r)) < 1e-9 * r else r


#: the render modes of every ehss-gym env and vector env (a vector env's `render()` returns one frame per env)
RENDER_MODES = ["rgb_array"]


def check_render_mode(render_mode: str | None) -> None:
    """Raise `ValueError` unless `render_mode` is None or one of `RENDER_MODES`."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")


def trace_for(config, num_envs: int, render_mode: str | None) -> Trace | None:
    """The `Trace` of `num_envs` envs of the task `config` (an `ehss_gym.task.TaskConfig`) when `render_mode` is
    set, else None (`check_render_mode` first)."""
    check_render_mode(render_mode)
    if render_mode is None:
        return None
    return Trace(num_envs, config.max_steps + 1, config.u_max, config.params.x_stroke, config.duration,
                 refresh_steps(config.control_rate))
