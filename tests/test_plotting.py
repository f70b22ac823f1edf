import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from vibench import _plotting as plotting

SCHEMES = ["spacetime-vi", "diffrax-tsit5"]
ORDERS = {"spacetime-vi": 2, "diffrax-tsit5": 5}


def convergence_df(status="ok"):
    rows = []
    for scheme in SCHEMES:
        for dt in (0.1, 0.05, 0.025, 0.0125):
            p = ORDERS[scheme]
            rows.append({"scheme": scheme, "dt": dt, "status": status, "rtol": None,
                         "error_vs_reference": 3.0 * dt**p, "wall_time_s": 0.01 / dt,
                         "temporal_order": p})
    return pd.DataFrame(rows)


def history_df(with_momentum=True):
    t = np.linspace(0.0, 10.0, 50)
    frames = []
    for k, scheme in enumerate(SCHEMES):
        frames.append(pd.DataFrame({
            "scheme": scheme, "t": t, "energy_error": (k + 1) * 1e-9 * np.sin(t),
            "momentum_error": 1e-14 * t if with_momentum else np.nan,
            "angular_momentum_error": np.nan,
        }))
    return pd.concat(frames, ignore_index=True)


def stability_df():
    rows = []
    for u0 in (0.0, 0.5, 1.0, 1.5):
        for branch, x_star, rate in (("trivial", 0.0, u0 - 1.0), ("buckled", u0**0.5, -0.3)):
            for scheme in SCHEMES:
                rows.append({"scheme": scheme, "status": "ok", "case_u0": u0,
                             "case_branch": branch, "case_x_star": x_star,
                             "case_growth_rate_theory": rate,
                             "case_growth_rate_measured": rate * 1.01})
    return pd.DataFrame(rows)


def visible_lines(ax):
    return [ln for ln in ax.get_lines() if len(ln.get_xdata())]


def test_module_import_does_not_pull_pyplot():
    # pyplot would select a GUI backend and keep a global figure registry.
    code = "import sys, vibench._plotting; print('matplotlib.pyplot' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_scheme_colors_fixed_and_stable():
    assert plotting.scheme_color("spacetime-vi") == plotting.SCHEME_COLORS["spacetime-vi"]
    assert plotting.scheme_color("spacetime-vi (dt=0.1, N=3)") == plotting.scheme_color(
        "spacetime-vi")
    assert plotting.scheme_color("my-new-scheme") == plotting.scheme_color("my-new-scheme")
    known = set(plotting.SCHEME_COLORS.values())
    assert len(known) == len(plotting.SCHEME_COLORS)  # no two known schemes share a colour


def test_work_precision_one_line_per_scheme():
    fig = plotting.work_precision(convergence_df(), title="wp")
    assert isinstance(fig, Figure)
    (ax,) = fig.axes
    lines = ax.get_lines()
    assert [ln.get_label() for ln in lines] == sorted(SCHEMES)
    assert all(len(ln.get_xdata()) == 4 for ln in lines)
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert ax.get_xlabel() == "wall time [s] (compile excluded)"
    assert ax.get_ylabel() == "max error vs reference"


def test_work_precision_notes_failed_cells():
    df = convergence_df()
    df.loc[[0, 1], "status"] = "unstable"
    df.loc[[0, 1], "error_vs_reference"] = np.nan
    fig = plotting.work_precision(df)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "diffrax-tsit5" in labels
    assert "spacetime-vi (2 unstable/failed)" in labels
    assert len(fig.axes[0].get_lines()[1].get_xdata()) == 2
    # the hollow markers of the two failed cells, plus their legend entry
    hollow = [c for c in fig.axes[0].collections if len(c.get_offsets())]
    assert len(hollow) == 1 and len(hollow[0].get_offsets()) == 2
    assert "hollow, top: not ok" in labels


def test_all_failed_input_does_not_raise():
    df = convergence_df(status="failed").assign(error_vs_reference=np.nan, wall_time_s=np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for chart in (plotting.work_precision, plotting.order_chart):
            fig = chart(df)
            assert isinstance(fig, Figure)
            assert not any(visible_lines(ax) for ax in fig.axes)
            texts = [t.get_text() for t in fig.axes[0].texts]
            assert any("no successful" in t for t in texts)


def test_empty_frames_do_not_raise():
    empty = pd.DataFrame()
    for chart in (plotting.work_precision, plotting.order_chart, plotting.energy_history,
                  plotting.momentum_history, plotting.equilibria_chart):
        assert isinstance(chart(empty), Figure)


def test_energy_history_semilogy_with_floor():
    hist = history_df()
    fig = plotting.energy_history(hist, title="energy")
    (ax,) = fig.axes
    assert len(ax.get_lines()) == len(SCHEMES)
    assert ax.get_yscale() == "log"
    y = ax.get_lines()[0].get_ydata()
    assert np.all(y > 0) and y.min() == pytest.approx(1e-17)  # sin(0) = 0 is clipped


def test_momentum_history_two_panels_and_not_applicable():
    fig = plotting.momentum_history(history_df())
    linear, angular = fig.axes
    assert len(linear.get_lines()) == len(SCHEMES)
    assert len(angular.get_lines()) == 0
    assert [t.get_text() for t in angular.texts] == ["not applicable"]
    fig = plotting.momentum_history(history_df(with_momentum=False))
    assert all([t.get_text() for t in ax.texts] == ["not applicable"] for ax in fig.axes)


def test_order_chart_slopes_and_declared_lines():
    fig = plotting.order_chart(convergence_df())
    (ax,) = fig.axes
    data = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
    declared = [ln for ln in ax.get_lines() if ln.get_label() == "_declared"]
    assert len(declared) == len(SCHEMES)
    assert [ln.get_label() for ln in data] == [
        "diffrax-tsit5: slope 5.00", "spacetime-vi: slope 2.00", "declared order"]
    assert declared[0].get_linestyle() == "--"


def test_order_chart_skips_adaptive_runs():
    df = convergence_df()
    df.loc[df["scheme"] == "diffrax-tsit5", "rtol"] = 1e-6
    labels = [ln.get_label() for ln in plotting.order_chart(df).axes[0].get_lines()]
    assert not any(label.startswith("diffrax-tsit5") for label in labels)


def test_ls_slope_matches_power_law():
    dts = np.array([0.1, 0.05, 0.025])
    assert plotting.ls_slope(dts, 7 * dts**3) == pytest.approx(3.0)
    assert np.isnan(plotting.ls_slope([0.1], [1.0]))


def test_equilibria_chart_panels_markers():
    fig = plotting.equilibria_chart(stability_df(), title="stretch3")
    ax_x, ax_g = fig.axes
    assert len(ax_x.get_lines()) == 2  # one line per branch
    assert len(ax_g.get_lines()) == 3  # theory per branch + the zero line
    # stable (filled) and unstable (hollow) scatter per branch, and measured per scheme
    assert len(ax_x.collections) == 4
    assert len(ax_g.collections) == len(SCHEMES)
    white = np.array(to_rgba("white"))

    def points(hollow):
        return sum(len(c.get_offsets()) for c in ax_x.collections
                   if bool(np.allclose(c.get_facecolors(), white)) == hollow
                   and len(c.get_offsets()))

    # trivial branch: rate = u0 - 1, so u0 = 1.0 (neutral) and 1.5 are not stable
    assert points(hollow=True) == 2
    assert points(hollow=False) == 6


def test_save_png_small_and_atomic(tmp_path):
    path = tmp_path / "wp.png"
    plotting.save_png(plotting.work_precision(convergence_df()), path)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) < 100_000
    assert [p.name for p in tmp_path.iterdir()] == ["wp.png"]
