"""The whirling hose as an animated GIF, drawn from stored centreline histories.

One panel per scheme, side by side and on the same axes: the centreline in
3-D (the clamp at the top, gravity down), its shadow on the floor below the
tip's lowest reach, and the tip's trail over the last ``TRAIL`` of time.  The
frames are the history's saved instants, thinned to ``FRAMES`` evenly spaced
in time; every panel shows the same instant.  Written with matplotlib's
Pillow writer (Pillow is one of matplotlib's own dependencies), so the GIF
needs nothing beyond the report's own libraries, and the self-contained HTML
report embeds it as it embeds a PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

#: frames of the GIF, evenly spaced in time over the run, and its frame rate
FRAMES, FPS = 60, 10
#: the tip's trail, in time units
TRAIL = 0.3
#: pixels: width per panel, and height
PANEL_PX, HEIGHT_PX, DPI = 360, 400, 80


def _panels(hist: pd.DataFrame) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(scheme, times, centreline (frames, nodes, 3)) of each scheme with positions."""
    from vibench._plotting import _num, _schemes, centreline

    out: list = []
    if "case_r0_x" not in hist.columns:
        return out
    for scheme in _schemes(hist):
        mine = hist[hist["scheme"].astype(object).eq(scheme)]
        mine = mine.iloc[np.argsort(_num(mine, "t").to_numpy(), kind="stable")]
        t, r = _num(mine, "t").to_numpy(), centreline(mine)
        ok = np.isfinite(t) & np.isfinite(r).all(axis=(1, 2))
        if ok.sum() >= 2:
            out.append((scheme, t[ok], r[ok]))
    return out


def whirl_gif(hist: pd.DataFrame, path: str | Path, title: str) -> bool:
    """Write the animation of ``hist``'s centrelines to ``path``; False if none to draw."""
    import matplotlib.animation as animation
    from matplotlib.figure import Figure

    from vibench._plotting import scheme_color

    panels = _panels(hist)
    if not panels:
        return False
    start = max(p[1][0] for p in panels)
    stop = min(p[1][-1] for p in panels)
    if not stop > start:
        return False
    times = np.linspace(start, stop, FRAMES)
    # the same box for every panel: lateral reach over every run, the hose's length below
    reach = max(float(np.abs(r[:, :, 1:]).max()) for _, _, r in panels) or 1.0
    depth = max(float(r[:, :, 0].max()) for _, _, r in panels)
    floor = -1.05 * depth
    fig = Figure(figsize=(PANEL_PX * len(panels) / DPI, HEIGHT_PX / DPI), dpi=DPI,
                 layout="constrained")
    artists = []
    for i, (scheme, _t, _r) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1, projection="3d")
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_zlim(floor, 0.0)
        ax.set_box_aspect((1.0, 1.0, 1.6), zoom=0.9)
        ax.set_xlabel("y")
        ax.set_ylabel("z")
        ax.set_zlabel("-x")
        ax.set_title(scheme, fontsize="medium")
        ax.tick_params(labelsize="x-small")
        color = scheme_color(scheme)
        (line,) = ax.plot([], [], [], color=color, lw=2.0)
        (shadow,) = ax.plot([], [], [], color="0.55", lw=1.5)
        (trail,) = ax.plot([], [], [], color=color, lw=0.8, alpha=0.5)
        artists.append((line, shadow, trail))
    stamp = fig.suptitle(title)
    # the constrained layout of the first frame, kept for all: the artists change, the
    # axes do not (a layout per frame took half the GIF's time)
    draw_frame = _drawer(panels, artists, times, floor, stamp, title)
    draw_frame(0)
    fig.draw_without_rendering()
    fig.set_layout_engine("none")
    anim = animation.FuncAnimation(fig, draw_frame, frames=len(times), blit=False)
    anim.save(str(path), writer=animation.PillowWriter(fps=FPS), dpi=DPI)
    return True


def _drawer(panels, artists, times, floor, stamp, title):
    """The frame function: frame ``k`` puts every panel at the instant ``times[k]``."""

    def draw(k: int):
        now = times[k]
        for (_, t, r), (line, shadow, trail) in zip(panels, artists, strict=True):
            j = int(np.clip(np.searchsorted(t, now), 0, len(t) - 1))
            y, z, x = r[j, :, 1], r[j, :, 2], -r[j, :, 0]
            line.set_data_3d(y, z, x)
            shadow.set_data_3d(y, z, np.full_like(y, floor))
            back = (t >= now - TRAIL) & (t <= t[j])
            trail.set_data_3d(r[back, -1, 1], r[back, -1, 2], -r[back, -1, 0])
        stamp.set_text(f"{title}, t = {now:.2f}")
        return []

    return draw
