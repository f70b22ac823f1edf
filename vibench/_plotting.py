"""Charts of the results table: each function takes a DataFrame and returns a Figure.

Figures are built with :class:`matplotlib.figure.Figure` directly, not pyplot:
no global figure registry, nothing for the caller to close, and no GUI backend
is ever selected.  This module imports matplotlib, so only the report imports it.
"""

from __future__ import annotations

import hashlib
import io
import os
import re

import numpy as np
import pandas as pd
from matplotlib.container import ErrorbarContainer
from matplotlib.figure import Figure
from matplotlib.ticker import LogFormatter, MaxNLocator, NullLocator

from vibench._results import atomic_write_bytes

# Fixed per-scheme styles so a scheme looks the same in every chart of every report.
SCHEME_COLORS: dict[str, str] = {
    "spacetime-vi": "#1f77b4",
    "symplectic-euler": "#2ca02c",
    "diffrax-heun": "#ff7f0e",
    "diffrax-tsit5": "#d62728",
    "diffrax-dopri5": "#9467bd",
    "diffrax-dopri8": "#8c564b",
    "diffrax-kvaerno5": "#e377c2",
    "spacetime-vi-midpoint": "#17becf",
    "pyelastica-verlet": "#7f7f7f",
}
SCHEME_MARKERS: dict[str, str] = {
    "spacetime-vi": "o",
    "symplectic-euler": "s",
    "diffrax-heun": "^",
    "diffrax-tsit5": "v",
    "diffrax-dopri5": "D",
    "diffrax-dopri8": "P",
    "diffrax-kvaerno5": "X",
    "spacetime-vi-midpoint": "<",
    "pyelastica-verlet": "*",
}
_EXTRA_COLORS = ("#bcbd22", "#393b79", "#637939", "#8c6d31", "#843c39")
_EXTRA_MARKERS = (">", "p", "h", "d", "8")
_FLOOR = 1e-17  # below double rounding of a relative error; stands in for exact zeros on log axes
# Fractions of the axes: two markers closer than _TOUCH hide each other; two series that
# agree point for point within _SAME cannot be told apart on the chart.
_TOUCH, _SAME = 0.01, 0.003


def _base(label: str) -> str:
    # Labels may carry a suffix such as "spacetime-vi (dt=0.01)"; style by the scheme name.
    return str(label).split(" ")[0]


def _stable_index(name: str, n: int) -> int:
    # A hash, not order of appearance: an unknown scheme keeps its colour across charts.
    return int(hashlib.sha256(name.encode()).hexdigest(), 16) % n


def scheme_color(label: str) -> str:
    name = _base(label)
    return SCHEME_COLORS.get(name) or _EXTRA_COLORS[_stable_index(name, len(_EXTRA_COLORS))]


def scheme_marker(label: str) -> str:
    name = _base(label)
    return SCHEME_MARKERS.get(name) or _EXTRA_MARKERS[_stable_index(name, len(_EXTRA_MARKERS))]


# --- helpers ------------------------------------------------------------------------


def _num(df: pd.DataFrame, col: str) -> pd.Series:
    """Column as floats; a missing column reads as all-NaN."""
    if col not in df.columns:
        return pd.Series(np.nan, index=df.index, dtype=float)
    return pd.to_numeric(df[col], errors="coerce").astype(float)


def _positive(*series: pd.Series) -> pd.Series:
    mask = pd.Series(True, index=series[0].index)
    for s in series:
        mask &= np.isfinite(s) & (s > 0)
    return mask


def _is_ok(df: pd.DataFrame) -> pd.Series:
    if "status" not in df.columns:
        return pd.Series(False, index=df.index)
    return df["status"].astype(object).eq("ok")


def _schemes(df: pd.DataFrame) -> list[str]:
    if "scheme" not in df.columns:
        return []
    return sorted(str(s) for s in df["scheme"].dropna().unique())


def _new_figure(ncols: int = 1, width: float = 7.0, height: float = 4.2):
    fig = Figure(figsize=(width, height), layout="constrained")
    axes = fig.subplots(1, ncols, squeeze=False)[0]
    return fig, list(axes)


def _legend(ax, source=None, title: str | None = None) -> None:
    # Outside the axes on the right, so the legend never hides data points; ``source``:
    # the axes whose labelled series it lists (default ``ax``'s own); ``title``: a note
    # on what is not drawn, above the entries.
    handles, labels = (source or ax).get_legend_handles_labels()
    if handles or title:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  fontsize="small", frameon=False, title=title, title_fontsize="small",
                  alignment="left")


def _series(ax) -> list[tuple[str, object, np.ndarray]]:
    """The axes' labelled, drawn series in drawing order: (label, artist, points), the
    points in fractions of the axes (NaN where not on the axes)."""
    ax.get_xlim(), ax.get_ylim()  # settle autoscaled limits
    to_axes = ax.transScale + ax.transLimits
    bars = {c.lines[0]: c.get_label() for c in ax.containers
            if isinstance(c, ErrorbarContainer)}
    out = []
    for artist in ax.get_children():
        if artist in bars:
            label, xy = bars[artist], artist.get_xydata()
        elif artist in ax.lines:
            label, xy = artist.get_label(), artist.get_xydata()
        elif artist in ax.collections and artist.get_offset_transform() == ax.transData:
            label, xy = artist.get_label(), artist.get_offsets()
        else:
            continue
        xy = np.ma.filled(np.ma.asarray(xy, dtype=float), np.nan).reshape(-1, 2)
        if str(label).startswith("_") or not np.isfinite(xy).all(axis=1).any():
            continue
        with np.errstate(all="ignore"):
            pts = to_axes.transform(xy)
        out.append((str(label), artist, np.where(np.isfinite(pts), pts, np.nan)))
    return out


def _has_marker(artist) -> bool:
    return not hasattr(artist, "get_marker") or artist.get_marker() not in ("None", "", " ", None)


def _gaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (the larger of the two axes') from each point of ``a`` to each of ``b``."""
    return np.abs(a[:, None, :] - b[None, :, :]).max(axis=-1)


def _touches(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.any(_gaps(a, b) <= _TOUCH))


def _ring(artist, grow: float) -> None:
    """Hollow and ``grow`` times larger: a ring around the markers it would hide."""
    if hasattr(artist, "set_markerfacecolor"):
        artist.set_markerfacecolor("none")
        artist.set_markersize(artist.get_markersize() * grow)
    else:
        edge = artist.get_facecolor()
        artist.set_facecolor("none")
        artist.set_edgecolor(edge)
        artist.set_sizes(np.asarray(artist.get_sizes()) * grow**2)


def _same(a: list, b: list) -> bool:
    """Two series drawn on the same panels, each point of either within ``_SAME`` of a
    point of the other (in any order: scatter rows need not come sorted)."""
    if [ax for ax, _ in a] != [ax for ax, _ in b]:
        return False
    for (_, p), (_, q) in zip(a, b, strict=True):
        p, q = p[np.isfinite(p).all(axis=1)], q[np.isfinite(q).all(axis=1)]
        if p.shape != q.shape:
            return False
        if np.abs(p - q).max(initial=0.0) <= _SAME:
            continue
        if len(p) > 500:  # long lines are compared in order only
            return False
        gaps = _gaps(p, q) <= _SAME
        if not (gaps.any(axis=0).all() and gaps.any(axis=1).all()):
            return False
    return True


def _name(label: str) -> str:
    # "spacetime-vi: order 2.01" and "symplectic-euler (2 unstable/failed), fixed" name a
    # scheme by their first word; a label without that form names itself
    m = re.match(r"(\S+?)[:,]?(?: \(|: |, |$)", label)
    return m.group(1) if m else label


def _mark_coincident(axes) -> None:
    """Keep every labelled series visible, and say where two cannot be told apart.

    A series with a marker within ``_TOUCH`` of an earlier series' marker on some panel
    is drawn hollow and larger than every marker it touches, a ring around them, on
    every panel (one style per series, as the shared legend shows it).  A series that
    agrees with an earlier one point for point within ``_SAME`` on every panel that
    draws either is labelled "B (= A)".  Call it before the legend.
    """
    points: dict[str, list] = {}  # label -> [(panel, points)]
    artists: dict[str, list] = {}  # label -> its artists, each with the one to relabel
    rank: dict[str, int] = {}
    for ax in axes:
        bars = {c.lines[0]: c for c in ax.containers if isinstance(c, ErrorbarContainer)}
        here: dict[str, np.ndarray] = {}
        for label, artist, pts in _series(ax):
            points.setdefault(label, []).append((ax, pts))
            artists.setdefault(label, []).append((artist, bars.get(artist, artist)))
            if not _has_marker(artist):
                continue
            near = [rank[lab] for lab, q in here.items() if _touches(pts, q)]
            rank[label] = max(rank.get(label, 0), 1 + max(near) if near else 0)
            here[label] = pts
    for label, r in rank.items():
        for artist, _ in artists[label]:
            if r and _has_marker(artist):
                _ring(artist, 1.0 + 0.3 * r)
    roots: list[str] = []
    for label, drawn in points.items():
        root = next((r for r in roots if _same(points[r], drawn)), None)
        if root is None:
            roots.append(label)
            continue
        for _, named in artists[label]:
            named.set_label(f"{label} (= {_name(root)})")


def _note(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def _blank(ax, text: str) -> None:
    # An empty panel keeps its place (so panels line up) but shows no meaningless ticks.
    _note(ax, text)
    ax.set_xticks([])
    ax.set_yticks([])


class _ShortLogFormatter(LogFormatter):
    """The minor ticks LogFormatter would label, written short: 0.4, 2, 3e-05."""

    def __call__(self, x, pos=None):
        return f"{x:.3g}" if super().__call__(x, pos) else ""


def _zero_floor(values) -> float:
    """Where an exact zero is drawn on a log axis: a decade below the decade of the
    smallest positive value (so the axis keeps the data's range), else ``_FLOOR``."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return float(10.0 ** (np.floor(np.log10(v.min())) - 1)) if v.size else _FLOOR


def _zero_line(ax, floor: float) -> None:
    # the stand-in for exact zeros, marked as such at the right edge
    ax.axhline(floor, color="0.6", lw=0.8)
    ax.annotate("exactly 0", (1.0, floor), xycoords=("axes fraction", "data"), ha="right",
                va="bottom", fontsize="x-small", color="0.4")


def _corner(ax, text: str) -> None:
    # a note on the panel that names what it does not draw: above the axes, never on data
    ax.set_title(text, loc="right", fontsize="x-small", color="0.3")


def _finish(fig: Figure, axes, title: str | None) -> Figure:
    for ax in axes:
        ax.grid(True, which="major", alpha=0.3)
        # On a log axis spanning about one decade the default minor labels ("3x10^-2")
        # collide; plain short numbers in a smaller font do not.
        for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
            if scale == "log":
                axis.set_minor_formatter(_ShortLogFormatter(labelOnlyBase=False))
                axis.set_tick_params(which="minor", labelsize="x-small")
    if title:
        fig.suptitle(title)
    return fig


def ls_slope(x, y) -> float:
    """Least-squares slope of log(y) against log(x); NaN without two distinct positive x.

    With (dt, error) it is the observed order; with (nodes, time per step) the
    exponent of the cost in the problem size.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    keep = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if keep.sum() < 2 or np.unique(x[keep]).size < 2:
        return float("nan")
    try:
        from vibench._metrics import observed_order
    except ImportError:  # the metrics module is optional here; the fit is one line
        return float(np.polyfit(np.log(x[keep]), np.log(y[keep]), 1)[0])
    return float(observed_order(x[keep], y[keep]))


# --- charts -----------------------------------------------------------------------------


def _precision_series(ax, df: pd.DataFrame, ycol: str, floor: float | None = None,
                      failed: str = "markers") -> int:
    """One series per scheme of ``ycol`` against wall time, fixed steps solid, adaptive dashed.

    Rows that are not ok are left out of the lines and counted in the scheme's
    label; ``failed="markers"`` also draws their wall times as hollow markers on
    the top edge.  ``floor`` (if given) stands in for values below it, so that an
    exact zero stays on a log axis.  Returns the number of points drawn.
    """
    wall, y_all, dt = _num(df, "wall_time_s"), _num(df, ycol), _num(df, "dt")
    if floor is not None:
        y_all = y_all.where(~(y_all >= 0) | (y_all >= floor), floor)
    good = _is_ok(df) & _positive(wall, y_all)
    rtol = _num(df, "rtol")
    adaptive = rtol.notna()
    drew_failed, drawn = False, 0
    for scheme in _schemes(df):
        mine = df["scheme"].astype(object).eq(scheme)
        bad = mine & ~_is_ok(df)
        label = scheme + (f" ({int(bad.sum())} unstable/failed)" if bad.any() else "")
        style = dict(color=scheme_color(scheme), marker=scheme_marker(scheme))
        # fixed steps (solid, ordered by dt) and adaptive runs (dashed, ordered by
        # tolerance) are separate series: one line through both would zigzag
        both = (mine & good & adaptive).any() and (mine & good & ~adaptive).any()
        for kind, sel, key, ls in (("fixed", mine & good & ~adaptive, dt, "-"),
                                   ("adaptive", mine & good & adaptive, rtol, "--")):
            if not sel.any():
                continue
            order = np.argsort(-key[sel].to_numpy(), kind="stable")
            x, y = wall[sel].to_numpy()[order], y_all[sel].to_numpy()[order]
            ax.plot(x, y, ls=ls, label=label + (f", {kind}" if both else ""), **style)
            drawn += len(x)
            label = scheme
        # Failed cells have no error, so mark their wall time as hollow markers on the top edge.
        xb = wall[bad & _positive(wall)].to_numpy() if failed == "markers" else np.array([])
        if label != scheme and xb.size:  # no line carried the count of the runs not ok
            ax.plot([], [], ls="none", label=label, **style)
        if xb.size:
            ax.scatter(xb, np.full(xb.size, 0.97), transform=ax.get_xaxis_transform(),
                       facecolors="none", edgecolors=style["color"], marker=style["marker"])
            drew_failed = True
    if drew_failed:
        ax.scatter([], [], facecolors="none", edgecolors="0.3", label="hollow, top: not ok")
    return drawn


def work_precision(df: pd.DataFrame, title: str | None = None) -> Figure:
    """Error against wall time per scheme; one line per scheme, failures noted in the legend."""
    fig, (ax,) = _new_figure()
    if not _precision_series(ax, df, "error_vs_reference"):
        _note(ax, "no successful runs with an error and a time")
        # a log axis needs limits when no line sets them (the hollow markers do not)
        walls = [x for c in ax.collections for x in np.asarray(c.get_offsets())[:, 0]]
        ax.set_xlim((min(walls) / 2, max(walls) * 2) if walls else (1e-3, 1e1))
        ax.set_ylim(1e-12, 1e0)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time [s] (compile excluded)")
    ax.set_ylabel("max error vs reference")
    _mark_coincident([ax])
    _legend(ax)
    return _finish(fig, [ax], title)


def _merged_legend(axes, title: str | None = None) -> None:
    """One legend, right of the last panel, with every label of every panel once."""
    seen: dict[str, object] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, handle)
    if seen or title:
        axes[-1].legend(list(seen.values()), list(seen), loc="upper left",
                        bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False,
                        title=title, title_fontsize="small", alignment="left")


def axes_chart(df: pd.DataFrame, axes: list[tuple[str, str]], title: str | None = None,
               targets: tuple[float, ...] = ()) -> Figure:
    """One panel per accuracy axis ``(column, what)``: its error against wall time (log-log).

    The series are those of :func:`work_precision` (fixed steps solid, adaptive
    dashed, runs not ok left out and noted above the legend); dotted lines mark the
    ``targets`` within two decades of a panel's data.  An error of exactly 0 is drawn
    a decade below the panel's smallest positive error, on a line marked so.
    """
    n = max(1, len(axes))
    fig, panels = _new_figure(ncols=n, width=min(4.2 * n + 2.0, 18.0), height=4.0)
    ok = _is_ok(df)
    wall = _num(df, "wall_time_s")
    for ax, (col, what) in zip(panels, axes, strict=False):
        y = _num(df, col).where(ok & _positive(wall))
        floor = _zero_floor(y)
        if not _precision_series(ax, df, col, floor=floor, failed="note"):
            _note(ax, "no successful runs with this measure and a time")
            ax.set_xlim(1e-3, 1e1)
            ax.set_ylim(1e-12, 1e0)
        elif (y == 0).any():
            _zero_line(ax, floor)
        drawn = y[y > 0]
        for t in targets:  # a target far from every value would only squash the data
            if drawn.empty or drawn.min() / 100 <= t <= drawn.max() * 100:
                ax.axhline(t, ls=":", lw=1.0, color="0.35")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel(col)
        ax.set_title(what, fontsize="medium")
    bad = int((~ok).sum()) if len(df) else 0
    none_ok = [s for s in _schemes(df) if not (df["scheme"].astype(object).eq(s) & ok).any()]
    note = [f"{bad} run{'s' if bad > 1 else ''} not ok: not drawn"] if bad else []
    if none_ok:
        note.append("no run ok: " + ", ".join(none_ok))
    _mark_coincident(panels)
    _merged_legend(panels, "\n".join(note) or None)
    return _finish(fig, panels, title)


def per_step_time(df: pd.DataFrame) -> pd.Series:
    """``wall_time_s`` per step taken: over ``num_steps``, else over ``steps``."""
    steps = _num(df, "num_steps")
    steps = steps.where(steps > 0, _num(df, "steps"))
    return _num(df, "wall_time_s") / steps.where(steps > 0)


def scaling_points(df: pd.DataFrame) -> pd.DataFrame:
    """Ok rows with a positive node count and time per step: scheme, nodes, per_step [s]."""
    pts = pd.DataFrame({
        "scheme": df["scheme"].astype(str) if "scheme" in df.columns else "?",
        "nodes": _num(df, "nodes"), "per_step": per_step_time(df),
    }, index=df.index)
    pts = pts[_is_ok(df) & _positive(pts["nodes"], pts["per_step"])]
    return pts.sort_values(["scheme", "nodes"], kind="stable")


def scaling_chart(df: pd.DataFrame, title: str | None = None) -> Figure:
    """Wall time per step against nodes per scheme (log-log), with a dashed slope-1 guide.

    Repeated (scheme, nodes) rows are drawn at their fastest; rows that are not ok
    are counted in the scheme's label.
    """
    fig, (ax,) = _new_figure()
    pts = scaling_points(df)
    best = pts.groupby(["scheme", "nodes"], sort=True)["per_step"].min().reset_index()
    ok = _is_ok(df)
    untimed = []
    for scheme in _schemes(df):
        line = best[best["scheme"] == scheme]
        if line.empty:
            untimed.append(scheme)
            continue
        bad = int((df["scheme"].astype(object).eq(scheme) & ~ok).sum())
        ax.plot(line["nodes"], line["per_step"] * 1e6, color=scheme_color(scheme),
                marker=scheme_marker(scheme), label=scheme + (f" ({bad} not ok)" if bad else ""))
    if best.empty:
        _note(ax, "no successful timed runs")
        ax.set_xlim(16, 1024)
    else:
        # through half the fastest time at the smallest N: below the data, slope 1
        n0 = best["nodes"].min()
        y0 = 0.5 * best.loc[best["nodes"] == n0, "per_step"].min() * 1e6
        grid = np.array([n0, best["nodes"].max()])
        ax.plot(grid, y0 * grid / n0, ls="--", lw=1, color="0.4", label="slope 1 (cost ∝ N)")
        ax.set_yscale("log")
    _node_axis(ax, best["nodes"], "nodes N")
    ax.set_ylabel("wall time per step [µs] (compile excluded)")
    _mark_coincident([ax])
    _legend(ax, title=("no successful timed run: " + ", ".join(untimed))
            if untimed and not best.empty else None)
    return _finish(fig, [ax], title)


def _node_axis(ax, nodes, label: str) -> None:
    """A log2 x axis with one tick per node count that ran."""
    ax.set_xscale("log", base=2)
    nodes = np.unique(nodes)
    if nodes.size:
        ax.set_xticks(nodes, labels=[f"{n:g}" for n in nodes])
        ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xlabel(label)


def _history_panel(ax, hist: pd.DataFrame, column: str, ylabel: str,
                   log_time: bool = False) -> None:
    values = _num(hist, column)
    if not np.isfinite(values).any():
        _blank(ax, "not applicable")
        ax.set_ylabel(ylabel)
        return
    t = _num(hist, "t")
    exact = []
    for scheme in _schemes(hist):
        # exact zeros (the initial state, an invariant kept to the last bit) have no
        # place on a log axis: left out, and a scheme with nothing else is named apart;
        # a scheme without values (a run that blew up) is not drawn
        finite = hist["scheme"].astype(object).eq(scheme) & np.isfinite(values)
        if log_time:  # t = 0 has no place on a log axis
            finite &= t > 0
        mine = finite & (values != 0)
        if not mine.any():
            if finite.any():
                exact.append(scheme)
            continue
        order = np.argsort(t[mine].to_numpy(), kind="stable")
        y = np.abs(values[mine].to_numpy()[order])
        ax.plot(t[mine].to_numpy()[order], y, color=scheme_color(scheme), lw=1.2, label=scheme)
    if exact:
        _corner(ax, "exactly 0: " + ", ".join(exact))
    ax.set_yscale("log")
    if log_time:
        ax.set_xscale("log")
    ax.set_xlabel("t")
    ax.set_ylabel(ylabel)


_HISTORY_LABELS = {
    "energy_error": "|E(t) - E(0)| / energy scale",
    "energy_balance_error": "|E(t) - E(0) - ∫P dt| / energy scale",
    "volume_error": "|volume / constraint residual|",
    "rotation_drift": "max_i | |quaternion_i| - 1 |",
}


def energy_history(hist: pd.DataFrame, title: str | None = None,
                   column: str = "energy_error", log_time: bool = False) -> Figure:
    """|relative energy error| against time per scheme (exact zeros left out and named); on a log
    time axis with ``log_time`` (long horizons: bounded and drifting errors apart)."""
    fig, (ax,) = _new_figure()
    _history_panel(ax, hist, column, _HISTORY_LABELS.get(column, f"|{column}|"), log_time)
    _mark_coincident([ax])
    _legend(ax)
    return _finish(fig, [ax], title)


def volume_history(hist: pd.DataFrame, title: str | None = None) -> Figure:
    """|volume error| against time per scheme (exact zeros left out and named)."""
    return energy_history(hist, title, column="volume_error")


def momentum_history(hist: pd.DataFrame, title: str | None = None) -> Figure:
    """Linear and angular momentum errors against time, side by side (and the fluid's
    momentum: a closed loop of fluid); a momentum the history has no values of gets no
    panel (one "not applicable" panel where it has none at all)."""
    panels = [(col, name) for col, name in (("momentum_error", "linear"),
                                            ("angular_momentum_error", "angular"),
                                            ("fluid_momentum_error", "fluid"))
              if np.isfinite(_num(hist, col)).any()] or [("momentum_error", "linear")]
    fig, axes = _new_figure(ncols=len(panels), width=max(7.0, 4.5 * len(panels)),
                            height=3.8)
    for ax, (col, name) in zip(axes, panels, strict=True):
        _history_panel(ax, hist, col, f"{name} momentum error")
        ax.set_title(name, fontsize="medium", loc="left")
    _mark_coincident(axes)
    _merged_legend(axes)
    return _finish(fig, axes, title)


def rotation_history(hist: pd.DataFrame, title: str | None = None) -> Figure:
    """max_i | |quaternion_i| - 1 | against time per scheme (exact zeros left out and named)."""
    return energy_history(hist, title, column="rotation_drift")


def centreline(hist: pd.DataFrame) -> np.ndarray:
    """Node positions per history row, ``(rows, nodes, 3)``, from ``case_r{k}_{x,y,z}``."""
    nodes = 0
    while f"case_r{nodes}_x" in hist.columns:
        nodes += 1
    return np.stack([np.stack([_num(hist, f"case_r{k}_{c}").to_numpy() for c in "xyz"],
                              axis=-1) for k in range(nodes)], axis=1)


#: snapshots of the centreline drawn in the 3-D panel, over the last ``_SNAP_SPAN`` of a run
_SNAPSHOTS, _SNAP_SPAN = 12, 0.5


def whirl_chart(hist: pd.DataFrame, title: str | None = None) -> Figure:
    """The hanging hose in space, one row per scheme.

    Left: the tip's distance from the hanging axis against time (the growth to
    the limit cycle, log scale).  Middle: the tip's path seen from below (the
    ``(y, z)`` plane), coloured by time.  Right: the centreline in 3-D at
    ``_SNAPSHOTS`` instants over the run's last ``_SNAP_SPAN`` time units.
    """
    schemes = [s for s in _schemes(hist)
               if np.isfinite(_num(hist[hist["scheme"].astype(object).eq(s)], "case_r0_x")).any()]
    rows = max(1, len(schemes))
    fig = Figure(figsize=(12.0, 3.6 * rows), layout="constrained")
    if not schemes:
        ax = fig.add_subplot(1, 1, 1)
        _blank(ax, "no centreline histories")
        return _finish(fig, [ax], title)
    flat = []
    for i, scheme in enumerate(schemes):
        mine = hist[hist["scheme"].astype(object).eq(scheme)]
        mine = mine.iloc[np.argsort(_num(mine, "t").to_numpy(), kind="stable")]
        t, r = _num(mine, "t").to_numpy(), centreline(mine)
        tip = r[:, -1]
        color = scheme_color(scheme)
        ax = fig.add_subplot(rows, 3, 3 * i + 1)
        dist = np.hypot(tip[:, 1], tip[:, 2])
        ax.plot(t, np.maximum(dist, _zero_floor(dist)), color=color, lw=1.0)
        ax.set_yscale("log")
        ax.set_xlabel("t")
        ax.set_ylabel("tip distance from the axis")
        ax.set_title(scheme, fontsize="medium")
        top = fig.add_subplot(rows, 3, 3 * i + 2)
        top.scatter(tip[:, 1], tip[:, 2], c=t, cmap="viridis", s=4)
        top.set_aspect("equal", adjustable="datalim")
        top.set_xlabel("tip y")
        top.set_ylabel("tip z")
        top.set_title("tip path from below (colour: t)", fontsize="medium")
        space = fig.add_subplot(rows, 3, 3 * i + 3, projection="3d")
        late = np.nonzero(t >= t[-1] - _SNAP_SPAN)[0]
        pick = late[np.unique(np.linspace(0, len(late) - 1, _SNAPSHOTS).round().astype(int))]
        for j, k in enumerate(pick):
            shade = 0.25 + 0.75 * (j + 1) / len(pick)
            space.plot(r[k, :, 1], r[k, :, 2], -r[k, :, 0], color=color, alpha=shade, lw=1.2)
        reach = max(float(np.abs(r[pick][:, :, 1:]).max()), 1e-12)
        space.set_xlim(-reach, reach)
        space.set_ylim(-reach, reach)
        space.set_box_aspect((1.0, 1.0, 1.6), zoom=0.85)
        for axis in (space.xaxis, space.yaxis, space.zaxis):  # few ticks: none collide
            axis.set_major_locator(MaxNLocator(3))
        space.tick_params(labelsize="x-small", pad=0)
        space.set_xlabel("y", labelpad=-6)
        space.set_ylabel("z", labelpad=-6)
        space.set_zlabel("-x", labelpad=6)
        space.zaxis.set_tick_params(pad=4)
        space.set_title(f"centreline, last {_SNAP_SPAN:g} of t", fontsize="medium")
        flat += [ax, top]
    return _finish(fig, flat, title)


def _declared_line(ax, dt: np.ndarray, err: np.ndarray, order: float, color: str) -> None:
    # Anchored at the finest step, where the asymptotic regime is most likely reached, and
    # shifted below the data so that a scheme exactly at its order does not hide the line.
    i = int(np.argmin(dt))
    grid = np.array([dt.min(), dt.max()])
    ref = 0.3 * err[i] * (grid / dt[i]) ** order
    ax.plot(grid, ref, ls="--", lw=1, color=color, label="_declared")


def convergence_points(df: pd.DataFrame) -> pd.DataFrame:
    """Rows that enter an order fit: ok, fixed step, positive finite dt and error; by dt."""
    pts = pd.DataFrame({
        "scheme": df["scheme"].astype(str) if "scheme" in df.columns else "?",
        "dt": _num(df, "dt"),
        "error_vs_reference": _num(df, "error_vs_reference"),
        "temporal_order": _num(df, "temporal_order"),
    }, index=df.index)
    # An adaptive run's error is set by its tolerance, not by its initial step.
    fixed = ~np.isfinite(_num(df, "rtol"))
    good = _is_ok(df) & _positive(pts["dt"], pts["error_vs_reference"]) & fixed
    return pts[good].sort_values(["scheme", "dt"], kind="stable")


def order_chart(df: pd.DataFrame, title: str | None = None) -> Figure:
    """Error against time step per scheme, with dashed lines of the declared order."""
    fig, (ax,) = _new_figure()
    pts = convergence_points(df)
    drew_declared = False
    for scheme, g in pts.groupby("scheme", sort=True):
        x, y = g["dt"].to_numpy(), g["error_vs_reference"].to_numpy()
        color = scheme_color(scheme)
        from vibench._metrics import windowed_order

        p_obs = windowed_order(x, y)[0]
        ax.plot(x, y, marker=scheme_marker(scheme), color=color,
                label=f"{scheme}: order " + (f"{p_obs:.2f}" if np.isfinite(p_obs) else "—"))
        p = g["temporal_order"].dropna()
        if len(p) and np.unique(x).size >= 2:
            _declared_line(ax, x, y, float(p.iloc[0]), color)
            drew_declared = True
    if drew_declared:
        ax.plot([], [], ls="--", lw=1, color="0.3", label="declared order")
    if pts.empty:
        _note(ax, "no successful fixed-step runs")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time step dt")
    ax.set_ylabel("max error vs reference")
    _mark_coincident([ax])
    _legend(ax)
    return _finish(fig, [ax], title)


_BRANCH_STYLES = (("k", "-"), ("0.45", "--"), ("#8c6d31", "-."), ("#393b79", ":"))


def _equilibria(df: pd.DataFrame) -> pd.DataFrame:
    """One row per (branch, u0): the theory columns are repeated on every scheme's row."""
    branch = (df["case_branch"].map(lambda b: f"{b:g}" if isinstance(b, float) else str(b))
              if "case_branch" in df else "equilibrium")
    eq = pd.DataFrame({
        "branch": branch,
        "u0": _num(df, "case_u0"),
        "x_star": _num(df, "case_x_star"),
        "rate": _num(df, "case_growth_rate_theory"),
    }, index=df.index)
    eq = eq[np.isfinite(eq["u0"])].drop_duplicates(["branch", "u0"])
    return eq.sort_values(["branch", "u0"])


def equilibria_chart(df: pd.DataFrame, title: str | None = None) -> Figure:
    """Equilibria x* against flow speed u0 per branch (filled: stable), and growth rates."""
    fig, (ax_x, ax_g) = _new_figure(ncols=2, width=10.0, height=4.0)
    eq = _equilibria(df)
    for k, (branch, sub) in enumerate(eq.groupby("branch", sort=False)):
        color, ls = _BRANCH_STYLES[k % len(_BRANCH_STYLES)]
        ax_x.plot(sub["u0"], sub["x_star"], color=color, ls=ls, lw=1, label=f"branch {branch}")
        ax_g.plot(sub["u0"], sub["rate"], color=color, ls=ls, lw=1, label=f"theory, {branch}")
        stable = (sub["rate"] < 0).to_numpy()
        ax_x.scatter(sub["u0"][stable], sub["x_star"][stable], color=color, zorder=3)
        ax_x.scatter(sub["u0"][~stable], sub["x_star"][~stable], facecolors="white",
                     edgecolors=color, zorder=3)
    measured = _num(df, "case_growth_rate_measured")
    for scheme in _schemes(df):
        mine = df["scheme"].astype(object).eq(scheme) & np.isfinite(measured)
        if mine.any():
            ax_g.scatter(_num(df, "case_u0")[mine], measured[mine], s=14, zorder=3,
                         color=scheme_color(scheme), marker=scheme_marker(scheme), label=scheme)
    if eq.empty:
        _note(ax_x, "no equilibria")
    ax_g.axhline(0.0, color="0.6", lw=0.8)
    ax_x.set(xlabel="flow speed u0", ylabel="equilibrium x*")
    ax_x.set_title("filled: stable, hollow: unstable", fontsize="medium")
    ax_g.set(xlabel="flow speed u0", ylabel="growth rate (Re of leading eigenvalue)")
    _mark_coincident([ax_x, ax_g])
    _legend(ax_x)
    _legend(ax_g)
    return _finish(fig, [ax_x, ax_g], title)


def apparent_speed_chart(app: pd.DataFrame, title: str | None = None,
                         tol: float | None = None) -> Figure:
    """Apparent critical speed against dt per scheme: u_app (left, the linear theory's
    u_critical as a line, the final bracket as error bars) and |u_app / u_critical - 1|
    (right, log-log; ``tol``, the bracket's width, dashed).

    ``app`` has the columns of ``vibench.studies.flutter.apparent_critical_speed``;
    only the schemes with an apparent speed are drawn; a shift of exactly 0 is drawn
    a decade below the smallest nonzero one, on a line marked so.
    """
    fig, (left, right) = _new_figure(2, width=11.0)
    dt, u_app = _num(app, "dt"), _num(app, "u_app")
    u_c, width = _num(app, "u_critical"), _num(app, "bracket")
    good = _positive(dt) & np.isfinite(u_app)
    shift = _num(app, "rel_shift").abs().where(good)
    floor = _zero_floor(shift)
    if (shift == 0).any():
        _zero_line(right, floor)
    shift = shift.clip(lower=floor)
    for scheme in _schemes(app):
        mine = (app["scheme"].astype(object).eq(scheme) & good).to_numpy()
        if not mine.any():
            continue
        order = np.argsort(dt[mine].to_numpy(), kind="stable")
        x = dt[mine].to_numpy()[order]
        style = {"color": scheme_color(scheme), "marker": scheme_marker(scheme)}
        err = (0.5 * width * u_c)[mine].to_numpy()[order]
        left.errorbar(x, u_app[mine].to_numpy()[order], yerr=np.nan_to_num(err), label=scheme,
                      capsize=2, **style)
        right.plot(x, shift[mine].to_numpy()[order], label=scheme, **style)
    crit = u_c[np.isfinite(u_c)]
    if len(crit):
        left.axhline(float(crit.iloc[0]), color="0.3", linestyle="--", linewidth=1,
                     label="linear theory")
    for ax in (left, right):
        ax.set_xscale("log")
        ax.set_xlabel("time step dt")
    if good.any():
        right.set_yscale("log")
        if tol:
            right.axhline(tol, color="0.5", linestyle=":", linewidth=1)
            right.annotate("bracket width", (1.0, tol), xycoords=("axes fraction", "data"),
                           ha="right", va="bottom", fontsize="x-small", color="0.4")
    else:
        for ax in (left, right):
            _note(ax, "no apparent critical speed")
        span = dt[_positive(dt)]
        for ax in (left, right):
            ax.set_xlim((span.min() / 2, span.max() * 2) if len(span) else (1e-4, 1e-1))
    left.set_ylabel("apparent u_cf")
    right.set_ylabel("|apparent u_cf / linear theory - 1|")
    _mark_coincident([left, right])
    _legend(right, source=left)
    return _finish(fig, [left, right], title)


def dt_tries(df: pd.DataFrame) -> pd.DataFrame:
    """The dt tries with a positive node count and dt: scheme, nodes, dt, ok (status 'ok')."""
    pts = pd.DataFrame({
        "scheme": df["scheme"].astype(str) if "scheme" in df.columns else "?",
        "nodes": _num(df, "nodes"), "dt": _num(df, "dt"), "ok": _is_ok(df),
    }, index=df.index)
    return pts[_positive(pts["nodes"], pts["dt"])].sort_values(["scheme", "nodes", "dt"])


def largest_stable_dt(df: pd.DataFrame) -> pd.DataFrame:
    """Largest stable dt per (scheme, nodes); NaN where no try was stable."""
    pts = dt_tries(df)
    pts = pts.assign(dt=pts["dt"].where(pts["ok"]))
    return pts.groupby(["scheme", "nodes"], sort=True)["dt"].max().reset_index()


def dt_limit_chart(df: pd.DataFrame, title: str | None = None) -> Figure:
    """Every dt try against nodes (filled: stable, hollow: not), and the largest stable dt."""
    fig, (ax,) = _new_figure()
    pts, best = dt_tries(df), largest_stable_dt(df).dropna()
    groups = list(pts.groupby("scheme", sort=True))
    for k, (scheme, g) in enumerate(groups):
        color, marker = scheme_color(scheme), scheme_marker(scheme)
        # Schemes usually try the same dt: shift each a little along the log2 axis.
        shift = 2.0 ** (0.05 * (k - (len(groups) - 1) / 2))
        line = best[best["scheme"] == scheme]
        ax.plot(line["nodes"] * shift, line["dt"], color=color, marker=marker, label=scheme)
        ok, bad = g[g["ok"]], g[~g["ok"]]
        ax.scatter(ok["nodes"] * shift, ok["dt"], color=color, marker=marker, s=22, zorder=3)
        ax.scatter(bad["nodes"] * shift, bad["dt"], facecolors="none", edgecolors=color,
                   marker=marker, s=22, zorder=3)
    if pts.empty:
        _note(ax, "no dt tries")
    else:
        ax.scatter([], [], color="0.3", label="stable")
        ax.scatter([], [], facecolors="none", edgecolors="0.3", label="unstable / failed")
    ax.set_yscale("log")
    _node_axis(ax, pts["nodes"], "nodes")
    ax.set_ylabel("time step dt")
    _legend(ax)
    return _finish(fig, [ax], title)


def dt_stiffness_chart(df: pd.DataFrame, table: pd.DataFrame,
                       title: str | None = None) -> Figure:
    """Largest stable dt against stiffness per scheme (log-log), with the limits of the
    linear theory from ``table``'s rows named ``(...)`` (dashed)."""
    fig, (ax,) = _new_figure()
    cols = [c for c in table.columns if str(c).startswith("EA=")]
    ea = np.array([float(c[3:]) for c in cols])
    drew = False
    for _, row in table.iterrows():
        name = str(row["scheme"])
        y = pd.to_numeric(row[cols], errors="coerce").to_numpy(float)
        good = np.isfinite(y)
        if name.startswith("("):
            if good.any():
                ax.plot(ea, y, ls="--", color="0.3" if "omega" in name else "0.6", lw=1.2,
                        label=name.strip("()"))
            continue
        if good.any():
            ax.plot(ea[good], y[good], color=scheme_color(name), marker=scheme_marker(name),
                    label=name)
            drew = True
    if not drew:
        _note(ax, "no stable tries")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("EA = GA")
    ax.set_ylabel("largest stable dt")
    _mark_coincident([ax])
    _legend(ax)
    return _finish(fig, [ax], title)


def mode_jumps(omega: np.ndarray) -> np.ndarray:
    """Indices ``i`` where the flutter frequency jumps between samples ``i`` and ``i + 1``
    (another mode takes over): a step above three times the median step and above 10%
    of the frequency.  Where the onset frequency is unknown, none."""
    omega = np.asarray(omega, dtype=float)
    if omega.size < 3 or not np.isfinite(omega).all():
        return np.array([], dtype=int)
    step = np.abs(np.diff(omega))
    big = (step > 3.0 * np.median(step)) & (step > 0.1 * np.abs(omega[:-1]))
    return np.nonzero(big)[0]


def _critical_panel(ax, computed: pd.DataFrame, reference: pd.DataFrame, col: str,
                    ref_col: str, ylabel: str) -> None:
    beta, value = _num(computed, "beta"), _num(computed, col)
    good = np.isfinite(beta) & np.isfinite(value)
    nodes = _num(computed, "nodes")
    omega = _num(computed, "omega_critical")
    for k, n in enumerate(pd.unique(nodes[good])):
        mine = good & ((nodes == n) | (np.isnan(n) & nodes.isna()))
        order = np.argsort(beta[mine].to_numpy(), kind="stable")
        x, y = beta[mine].to_numpy()[order], value[mine].to_numpy()[order]
        # no line across a jump of the flutter mode (the frequency's)
        cut = mode_jumps(omega[mine].to_numpy()[order])
        x, y = np.insert(x, cut + 1, np.nan), np.insert(y, cut + 1, np.nan)
        color, ls = _BRANCH_STYLES[k % len(_BRANCH_STYLES)]
        ax.plot(x, y, color=color, ls=ls, marker="o", ms=3,
                label="computed" + ("" if np.isnan(n) else f", N={n:g}"))
    rb, rv = _num(reference, "beta"), _num(reference, ref_col)
    shown = np.isfinite(rb) & np.isfinite(rv)
    if shown.any():
        ax.scatter(rb[shown], rv[shown], marker="*", s=90, color="#d62728", zorder=4,
                   label="reference")
    if not (good.any() or shown.any()):
        _blank(ax, "no data")
    ax.set_xlabel("mass ratio beta")
    ax.set_ylabel(ylabel)


def critical_speed_chart(computed: pd.DataFrame, reference: pd.DataFrame | None = None,
                         title: str | None = None) -> Figure:
    """u_cf(beta) and omega_cf(beta): computed curves per node count, reference points."""
    reference = pd.DataFrame() if reference is None else reference
    fig, axes = _new_figure(ncols=2, width=10.0, height=4.0)
    _critical_panel(axes[0], computed, reference, "u_critical", "u_cf", "critical speed u_cf")
    _critical_panel(axes[1], computed, reference, "omega_critical", "omega_cf",
                    "frequency at onset omega_cf")
    _legend(axes[1] if axes[1].get_legend_handles_labels()[0] else axes[0])
    return _finish(fig, axes, title)


#: the report's figures: sharp on a high-density screen and in print
DPI = 150


def resonance_chart(pts: pd.DataFrame, title: str | None = None) -> Figure:
    """Energy error against the macro step (in stiff half-periods, one line per contrast)
    and against the step ratio (``vibench.studies.asynchronous.resonance_points``)."""
    fig, (left, right) = _new_figure(2, width=11.0)
    ok = pts[pts["energy"].notna() & (pts["energy"] > 0)]
    top = float(ok["energy"].max()) * 10 if not ok.empty else 1.0
    for ax, sweeps, x in ((left, [k for k in pts["sweep"].unique() if k != "ratio"],
                           "half_periods"), (right, ["ratio"], "ratio")):
        for j, key in enumerate(sorted(sweeps, key=lambda k: float(k) if k != "ratio" else 0)):
            g = pts[pts["sweep"] == key].sort_values(x)
            label = "step-ratio sweep" if key == "ratio" else f"contrast {float(key):g}"
            color = "tab:green" if key == "ratio" else ("tab:blue", "tab:orange", "tab:purple")[
                j % 3]
            good = g[g["energy"].notna()]
            ax.plot(good[x], good["energy"], color=color, marker="o", ms=4, lw=1, label=label)
            res = good[good["resonant"]]
            ax.scatter(res[x], res["energy"], color="tab:red", s=30, zorder=4)
            div = g[g["energy"].isna()]
            ax.scatter(div[x], np.full(len(div), top), facecolors="none", edgecolors=color,
                       marker="^", s=36, zorder=4)
        ax.set_yscale("log")
        ax.set_ylabel("max relative energy error")
    if not pts.empty:  # the resonances' expected places: whole stiff half-periods
        for n in range(1, int(left.get_xlim()[1]) + 1):
            left.axvline(n, color="0.7", lw=0.8, ls=":")
    left.scatter([], [], color="tab:red", s=30, label="resonant")
    left.scatter([], [], facecolors="none", edgecolors="0.3", marker="^", s=36,
                 label="diverged (drawn at the top)")
    left.set_xlabel("macro step in stiff half-periods, dt omega_stiff / pi")
    right.set_xlabel("step ratio k (contrast k^2), dt at half the soft limit")
    _legend(left)
    _legend(right)
    return _finish(fig, [left, right], title)


def save_png(fig: Figure, path: str | os.PathLike, dpi: int = DPI) -> None:
    """Write the figure as a PNG, atomically."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    atomic_write_bytes(path, buf.getvalue())
