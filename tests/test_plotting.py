import io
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


def test_work_precision_splits_fixed_and_adaptive_series():
    df = convergence_df()
    tsit = df.index[df["scheme"] == "diffrax-tsit5"][:2]
    df["rtol"] = np.nan
    df.loc[tsit, "rtol"] = [1e-4, 1e-8]
    lines = plotting.work_precision(df).axes[0].get_lines()
    labels = [ln.get_label() for ln in lines]
    assert "diffrax-tsit5, fixed" in labels and "diffrax-tsit5, adaptive" in labels
    adaptive = lines[labels.index("diffrax-tsit5, adaptive")]
    assert len(adaptive.get_xdata()) == 2 and adaptive.get_linestyle() == "--"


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


def test_energy_history_semilogy_leaves_out_exact_zeros():
    hist = history_df()
    fig = plotting.energy_history(hist, title="energy")
    (ax,) = fig.axes
    assert len(ax.get_lines()) == len(SCHEMES)
    assert ax.get_yscale() == "log"
    y = ax.get_lines()[0].get_ydata()
    # sin(0) = 0 is left out: the log axis is not pulled down to a stand-in floor
    assert np.all(y > 0) and y.min() > 1e-12 and len(y) == 49
    # a scheme whose error is exactly 0 throughout is named, not drawn
    zero = hist.assign(energy_error=np.where(hist["scheme"] == SCHEMES[0], 0.0,
                                             hist["energy_error"]))
    (ax,) = plotting.energy_history(zero, title="energy").axes
    assert len(ax.get_lines()) == len(SCHEMES) - 1
    assert ax.get_title(loc="right") == f"exactly 0: {SCHEMES[0]}"  # above the axes
    # a scheme without values (a run that blew up) is neither drawn nor called exact
    blown = hist.assign(energy_error=np.where(hist["scheme"] == SCHEMES[0], np.nan,
                                              hist["energy_error"]))
    (ax,) = plotting.energy_history(blown, title="energy").axes
    assert len(ax.get_lines()) == len(SCHEMES) - 1 and not ax.get_title(loc="right")


def test_energy_history_on_a_log_time_axis_leaves_out_t_zero():
    fig = plotting.energy_history(history_df(), log_time=True)
    (ax,) = fig.axes
    assert ax.get_xscale() == ax.get_yscale() == "log"
    assert all(ln.get_xdata().min() > 0 and len(ln.get_xdata()) == 49 for ln in ax.get_lines())


def test_momentum_history_panels_only_for_momenta_with_values():
    hist = history_df()
    hist["angular_momentum_error"] = 2e-14 * hist["t"]
    linear, angular = plotting.momentum_history(hist).axes
    assert len(linear.get_lines()) == len(angular.get_lines()) == len(SCHEMES)
    assert [linear.get_title(loc="left"), angular.get_title(loc="left")] == ["linear", "angular"]
    # no empty "not applicable" panel beside one with data
    (linear,) = plotting.momentum_history(history_df()).axes
    assert len(linear.get_lines()) == len(SCHEMES) and not linear.texts
    fig = plotting.momentum_history(history_df(with_momentum=False))
    assert [[t.get_text() for t in ax.texts] for ax in fig.axes] == [["not applicable"]]


def test_order_chart_slopes_and_declared_lines():
    fig = plotting.order_chart(convergence_df())
    (ax,) = fig.axes
    data = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
    declared = [ln for ln in ax.get_lines() if ln.get_label() == "_declared"]
    assert len(declared) == len(SCHEMES)
    assert [ln.get_label() for ln in data] == [
        "diffrax-tsit5: order 5.00", "spacetime-vi: order 2.00", "declared order"]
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


# --- tube studies: flutter, dt-limit, u_cf(beta), volume ---------------------------------


def apparent_df():
    rows = []
    for scheme, shift in (("spacetime-vi", 0.0), ("diffrax-tsit5", 0.2)):
        for dt in (1e-3, 2e-3, 4e-3):
            u_app = 5.0 + shift * dt / 1e-3
            rows.append({"scheme": scheme, "dt": dt, "u_app": u_app, "bracket": 1e-4,
                         "u_critical": 5.0, "rel_shift": u_app / 5.0 - 1})
    rows.append({"scheme": "diffrax-tsit5", "dt": 8e-3, "u_app": np.nan, "bracket": np.nan,
                 "u_critical": 5.0, "rel_shift": np.nan})
    rows.append({"scheme": "diffrax-heun", "dt": 1e-3, "u_app": np.nan, "bracket": np.nan,
                 "u_critical": 5.0, "rel_shift": np.nan})
    return pd.DataFrame(rows)


def dt_limit_df():
    rows = []
    for scheme, limit in (("spacetime-vi", 0.08), ("diffrax-tsit5", 0.02)):
        for nodes in (8, 16, 32):
            for dt in (0.1, 0.05, 0.025, 0.0125):
                stable = dt <= limit * 8 / nodes
                rows.append({"scheme": scheme, "nodes": nodes, "dt": dt,
                             "status": "ok" if stable else "unstable"})
    return pd.DataFrame(rows)


def test_apparent_speed_chart_lines_and_theory():
    fig = plotting.apparent_speed_chart(apparent_df(), title="flutter", tol=1e-4)
    left, right = fig.axes[:2]
    assert left.get_xscale() == right.get_xscale() == "log" and right.get_yscale() == "log"
    # the legend names only the schemes drawn (heun has no apparent speed), and the theory
    labels = [t.get_text() for t in right.get_legend().get_texts()]
    assert labels == ["linear theory", "diffrax-tsit5", "spacetime-vi"]
    (theory,) = [ln for ln in left.get_lines() if ln.get_label() == "linear theory"]
    assert theory.get_ydata()[0] == 5.0
    tsit5 = [ln for ln in right.get_lines() if ln.get_color() == plotting.scheme_color(
        "diffrax-tsit5")]
    assert len(tsit5[0].get_xdata()) == 3  # the NaN rung is not drawn
    assert any(ln.get_ydata()[0] == 1e-4 for ln in right.get_lines())  # the bracket width


def test_apparent_speed_chart_without_values_notes():
    app = apparent_df().assign(u_app=np.nan, rel_shift=np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = plotting.apparent_speed_chart(app)
        fig.savefig(io.BytesIO(), format="png")  # a log axis with nothing on it must still draw
    assert not any(len(ln.get_xdata()) for ln in fig.axes[1].get_lines())
    assert any("no apparent critical speed" in t.get_text() for t in fig.axes[0].texts)


def test_largest_stable_dt():
    best = plotting.largest_stable_dt(dt_limit_df())
    got = {(r.scheme, r.nodes): r.dt for r in best.itertuples()}
    assert got[("spacetime-vi", 8)] == 0.05 and got[("spacetime-vi", 32)] == 0.0125
    assert got[("diffrax-tsit5", 8)] == 0.0125
    assert np.isnan(got[("diffrax-tsit5", 16)])  # no stable try at all


def test_dt_limit_chart_filled_hollow_and_limit_line():
    df = dt_limit_df()
    fig = plotting.dt_limit_chart(df, title="dt map")
    (ax,) = fig.axes
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert ax.xaxis.get_transform().base == 2
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert list(lines["spacetime-vi"].get_ydata()) == [0.05, 0.025, 0.0125]
    assert len(lines["diffrax-tsit5"].get_xdata()) == 1
    hollow = sum(len(c.get_offsets()) for c in ax.collections
                 if len(c.get_offsets()) and len(c.get_facecolors()) == 0)
    filled = sum(len(c.get_offsets()) for c in ax.collections
                 if len(c.get_offsets()) and len(c.get_facecolors()))
    assert filled == int(df["status"].eq("ok").sum())
    assert hollow == int((~df["status"].eq("ok")).sum())
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "stable" in labels and "unstable / failed" in labels


def test_critical_speed_chart_curve_and_reference():
    computed = pd.DataFrame({"beta": [0.0, 0.1, 0.2], "u_critical": [4.5, 4.8, 5.6],
                             "omega_critical": [11.0, 14.0, 13.7], "kind": "flutter",
                             "nodes": 16})
    reference = pd.DataFrame({"beta": [0.1, 0.5], "u_cf": [4.75, 9.3],
                              "omega_cf": [14.2, 26.5], "source": ["a", "b"]})
    fig = plotting.critical_speed_chart(computed, reference, title="u_cf")
    ax_u, ax_w = fig.axes
    (line,) = ax_u.get_lines()
    assert line.get_label() == "computed, N=16" and list(line.get_ydata()) == [4.5, 4.8, 5.6]
    (points,) = ax_u.collections
    assert points.get_label() == "reference" and len(points.get_offsets()) == 2
    assert len(ax_w.get_lines()) == 1
    # without reference points: the curve alone
    fig = plotting.critical_speed_chart(computed)
    assert not fig.axes[0].collections and len(fig.axes[0].get_lines()) == 1


def test_volume_history_floors_zeros():
    t = np.linspace(0.0, 1.0, 20)
    hist = pd.concat([pd.DataFrame({"scheme": s, "t": t, "volume_error": 1e-15 * t})
                      for s in SCHEMES], ignore_index=True)
    (ax,) = plotting.volume_history(hist, "volume").axes
    assert len(ax.get_lines()) == len(SCHEMES) and ax.get_yscale() == "log"
    assert ax.get_lines()[0].get_ydata().min() == pytest.approx(1e-17)
    (ax,) = plotting.volume_history(history_df()).axes  # no volume column
    assert [t.get_text() for t in ax.texts] == ["not applicable"]


def test_tube_charts_on_empty_frames():
    empty = pd.DataFrame()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for chart in (plotting.apparent_speed_chart, plotting.dt_limit_chart,
                      plotting.critical_speed_chart, plotting.volume_history):
            fig = chart(empty)
            assert isinstance(fig, Figure)
            fig.savefig(io.BytesIO(), format="png")
    assert plotting.largest_stable_dt(empty).empty


# --- scaling and long-time studies -------------------------------------------------------


def scaling_df():
    rows = []
    for scheme, power in (("spacetime-vi", 1.0), ("diffrax-tsit5", 2.0)):
        for nodes in (32, 64, 128):
            rows.append({"scheme": scheme, "nodes": nodes, "status": "ok", "steps": 1000,
                         "num_steps": 1000, "wall_time_s": 1e-3 * (nodes / 32) ** power})
    rows.append({"scheme": "diffrax-tsit5", "nodes": 256, "status": "failed", "steps": 1000,
                 "num_steps": np.nan, "wall_time_s": np.nan})
    return pd.DataFrame(rows)


def long_time_df():
    rows = []
    for dt, energy, wall in ((2.5e-4, 5e-4, 1.0), (1e-4, 3e-5, 2.0)):
        rows.append({"scheme": "spacetime-vi", "dt": dt, "rtol": np.nan, "status": "ok",
                     "wall_time_s": wall, "energy_error": energy,
                     "error_vs_reference": 10 * energy})
    for rtol, energy, wall in ((1e-5, 1e-3, 0.5), (1e-7, 1e-6, 3.0), (1e-9, 0.0, 9.0)):
        rows.append({"scheme": "diffrax-tsit5", "dt": 1e-4, "rtol": rtol, "status": "ok",
                     "wall_time_s": wall, "energy_error": energy,
                     "error_vs_reference": rtol})
    rows.append({"scheme": "diffrax-tsit5", "dt": 1e-3, "rtol": np.nan, "status": "ok",
                 "wall_time_s": 0.2, "energy_error": 1e-2, "error_vs_reference": 1e-1})
    rows.append({"scheme": "spacetime-vi", "dt": 1e-3, "rtol": np.nan, "status": "unstable",
                 "wall_time_s": 0.1, "energy_error": np.nan, "error_vs_reference": np.nan})
    return pd.DataFrame(rows)


def test_ls_slope_of_cost_against_nodes():
    nodes = np.array([32, 64, 128, 256, 512])
    assert plotting.ls_slope(nodes, 3e-6 * nodes) == pytest.approx(1.0)
    assert plotting.ls_slope(nodes, 3e-6 * nodes**1.5) == pytest.approx(1.5)
    assert np.isnan(plotting.ls_slope(nodes, np.full(5, np.nan)))


def test_per_step_time_falls_back_to_steps():
    df = pd.DataFrame({"wall_time_s": [1.0, 1.0, 1.0], "steps": [100, 100, np.nan],
                       "num_steps": [50, np.nan, np.nan]})
    per = plotting.per_step_time(df)
    assert per[0] == pytest.approx(0.02) and per[1] == pytest.approx(0.01) and np.isnan(per[2])
    assert plotting.per_step_time(pd.DataFrame({"wall_time_s": [1.0]})).isna().all()


def test_scaling_chart_lines_and_slope_one_guide():
    fig = plotting.scaling_chart(scaling_df(), title="scaling")
    (ax,) = fig.axes
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert set(lines) == {"diffrax-tsit5 (1 not ok)", "spacetime-vi", "slope 1 (cost ∝ N)"}
    vi = lines["spacetime-vi"]
    assert list(vi.get_xdata()) == [32, 64, 128]
    assert vi.get_ydata() == pytest.approx([1.0, 2.0, 4.0])  # microseconds per step
    assert len(lines["diffrax-tsit5 (1 not ok)"].get_xdata()) == 3  # the failed N is not drawn
    guide = lines["slope 1 (cost ∝ N)"]
    x, y = guide.get_xdata(), guide.get_ydata()
    assert guide.get_linestyle() == "--"
    assert np.log(y[-1] / y[0]) / np.log(x[-1] / x[0]) == pytest.approx(1.0)
    assert vi.get_color() == plotting.scheme_color("spacetime-vi")
    assert vi.get_marker() == plotting.scheme_marker("spacetime-vi")


AXES = [("energy_error", "energy"), ("error_vs_reference", "configuration")]


def test_axes_chart_one_panel_per_axis_with_targets_and_not_ok_note():
    fig = plotting.axes_chart(long_time_df(), AXES, "stiff rod", targets=(1e-3, 1e-6))
    energy, conf = fig.axes
    assert [ax.get_title() for ax in fig.axes] == ["energy", "configuration"]
    assert all(ax.get_xscale() == "log" and ax.get_yscale() == "log" for ax in fig.axes)
    lines = {ln.get_label(): ln for ln in energy.get_lines()}
    fixed, adaptive = lines["diffrax-tsit5, fixed"], lines["diffrax-tsit5, adaptive"]
    assert fixed.get_linestyle() == "-" and adaptive.get_linestyle() == "--"
    # an exact zero: a decade below the smallest positive energy error (1e-6), not at
    # 1e-17, on a line marked "exactly 0"
    assert adaptive.get_ydata()[-1] == 1e-7
    assert energy.get_ylim()[0] > 1e-8
    assert [t.get_text() for t in energy.texts] == ["exactly 0"]
    vi = lines["spacetime-vi (1 unstable/failed)"]
    assert list(vi.get_xdata()) == [1.0, 2.0]  # the unstable run is left out
    dotted = [ln for ln in conf.get_lines() if ln.get_linestyle() == ":"]
    assert sorted(ln.get_ydata()[0] for ln in dotted) == [1e-6, 1e-3]
    # the runs not ok are noted above the legend, off the data
    assert conf.get_legend().get_title().get_text() == "1 run not ok: not drawn"


def test_axes_chart_leaves_out_far_targets_and_names_schemes_with_no_run_ok():
    df = long_time_df()
    df.loc[df["scheme"] == "diffrax-tsit5", "energy_error"] *= 1e-10  # far below the targets
    df = pd.concat([df, pd.DataFrame([{"scheme": "diffrax-heun", "dt": 1e-3, "status": "failed",
                                       "wall_time_s": np.nan}])], ignore_index=True)
    energy, conf = plotting.axes_chart(df, AXES, targets=(1e-3, 1e-12)).axes
    assert sorted(ln.get_ydata()[0] for ln in energy.get_lines()
                  if ln.get_linestyle() == ":") == [1e-12, 1e-3]
    assert [ln.get_ydata()[0] for ln in conf.get_lines()
            if ln.get_linestyle() == ":"] == [1e-3]  # 1e-12 is 8 decades below the data
    legend = conf.get_legend()
    assert "no run ok: diffrax-heun" in legend.get_title().get_text()
    assert not any("diffrax-heun" in t.get_text() for t in legend.get_texts())


def test_scaling_and_long_time_charts_on_empty_or_failed_frames():
    failed = long_time_df().assign(status="failed")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for fig in (plotting.scaling_chart(pd.DataFrame()), plotting.axes_chart(
                pd.DataFrame(), AXES), plotting.scaling_chart(scaling_df().assign(status="failed")),
                plotting.axes_chart(failed, AXES)):
            assert isinstance(fig, Figure)
            fig.savefig(io.BytesIO(), format="png")
    assert plotting.scaling_points(pd.DataFrame()).empty
    texts = [t.get_text() for t in plotting.axes_chart(failed, AXES).axes[0].texts]
    assert "no successful runs with this measure and a time" in texts


def test_momentum_history_adds_a_fluid_panel_when_present():
    hist = history_df()
    hist["angular_momentum_error"] = 2e-14 * hist["t"]
    fig = plotting.momentum_history(hist)
    assert len(fig.axes) == 2
    hist["fluid_momentum_error"] = 1e-15 * hist["t"]
    fig = plotting.momentum_history(hist)
    assert [ax.get_title(loc="left") for ax in fig.axes] == ["linear", "angular", "fluid"]
    assert len(visible_lines(fig.axes[2])) == len(SCHEMES)


def whirl_df(nodes=4, frames=60):
    t = np.linspace(0.0, 4.0, frames)
    rows = []
    for k, scheme in enumerate(SCHEMES):
        amp = 0.02 * np.exp(t) / (1 + 0.02 * np.exp(t))  # growth to a limit cycle
        d = {"scheme": scheme, "t": t}
        for j in range(nodes):
            s = j / (nodes - 1)
            d[f"case_r{j}_x"] = s + 0 * t
            d[f"case_r{j}_y"] = amp * s**2 * np.cos(15 * t + k)
            d[f"case_r{j}_z"] = amp * s**2 * np.sin(15 * t + k)
        rows.append(pd.DataFrame(d))
    return pd.concat(rows, ignore_index=True)


def test_centreline_reads_the_node_columns():
    r = plotting.centreline(whirl_df(nodes=5, frames=7)[lambda d: d.scheme == SCHEMES[0]])
    assert r.shape == (7, 5, 3)
    np.testing.assert_allclose(r[:, -1, 0], 1.0)


def test_whirl_chart_one_row_per_scheme_with_a_3d_panel():
    fig = plotting.whirl_chart(whirl_df(), "hose")
    assert len(fig.axes) == 3 * len(SCHEMES)
    growth, top, space = fig.axes[:3]
    assert growth.get_yscale() == "log" and growth.get_title() == sorted(SCHEMES)[0]
    assert len(top.collections) == 1  # the tip path, coloured by time
    t = np.linspace(0.0, 4.0, 60)  # whirl_df's frames: those in the last _SNAP_SPAN are drawn
    late = int((t >= 4.0 - plotting._SNAP_SPAN).sum())
    assert space.name == "3d" and len(space.lines) == min(late, plotting._SNAPSHOTS)
    tip = growth.get_lines()[0].get_ydata()
    assert tip[-1] > 10 * tip[0]


def test_whirl_chart_without_centreline_notes():
    fig = plotting.whirl_chart(history_df())
    assert len(fig.axes) == 1 and fig.axes[0].texts


def test_the_critical_speed_chart_draws_no_line_across_a_mode_jump():
    omega = np.array([13.7, 14.0, 14.3, 26.5, 27.0, 27.5])
    assert plotting.mode_jumps(omega).tolist() == [2]
    assert plotting.mode_jumps(np.linspace(10.0, 14.0, 6)).tolist() == []
    beta = np.linspace(0.1, 0.6, 6)
    computed = pd.DataFrame({"beta": beta, "u_critical": 5.0 + beta, "omega_critical": omega,
                             "nodes": 16})
    fig = plotting.critical_speed_chart(computed)
    for ax in fig.axes[:2]:
        (line,) = ax.get_lines()
        y = line.get_ydata()
        assert np.isnan(y).sum() == 1 and np.isnan(y[3])  # broken between samples 2 and 3


# --- legends list only what is drawn; coinciding series stay visible and are named ------


def legend_labels(fig):
    return [t.get_text() for ax in fig.axes if ax.get_legend()
            for t in ax.get_legend().get_texts()]


def test_a_series_without_values_gets_no_legend_entry():
    hist = history_df()
    hist.loc[hist["scheme"] == "diffrax-tsit5", "energy_error"] = np.nan  # a run that blew up
    fig = plotting.energy_history(hist)
    assert legend_labels(fig) == ["spacetime-vi"]
    assert [ln.get_label() for ln in visible_lines(fig.axes[0])] == ["spacetime-vi"]
    # likewise a scheme with no successful timed run in the scaling chart
    fig = plotting.scaling_chart(scaling_df().assign(
        status=lambda d: np.where(d["scheme"] == "diffrax-tsit5", "failed", d["status"])))
    assert not any(label.startswith("diffrax-tsit5") for label in legend_labels(fig))
    assert "diffrax-tsit5" in fig.axes[0].get_legend().get_title().get_text()
    # and a limit of the linear theory the table has no values of
    table = pd.DataFrame({"scheme": ["spacetime-vi", "(h / c_axial)"],
                          "EA=100": [1e-2, np.nan], "EA=1000": [3e-3, np.nan]})
    fig = plotting.dt_stiffness_chart(pd.DataFrame(), table)
    assert legend_labels(fig) == ["spacetime-vi"]


def test_coinciding_series_are_named_and_drawn_as_rings():
    df = convergence_df()
    twin = df[df["scheme"] == "spacetime-vi"].assign(scheme="spacetime-vi-midpoint")
    df = pd.concat([df, twin], ignore_index=True)
    (ax,) = plotting.order_chart(df).axes
    lines = {ln.get_label(): ln for ln in visible_lines(ax) if not ln.get_label().startswith("_")}
    first = lines["spacetime-vi: order 2.00"]
    ring = lines["spacetime-vi-midpoint: order 2.00 (= spacetime-vi)"]  # from the data
    assert first.get_markerfacecolor() != "none" and ring.get_markerfacecolor() == "none"
    assert ring.get_markersize() > first.get_markersize()
    assert "spacetime-vi-midpoint: order 2.00 (= spacetime-vi)" in legend_labels(ax.figure)
    # a scheme apart from the others keeps its filled marker and its plain label
    assert lines["diffrax-tsit5: order 5.00"].get_markerfacecolor() != "none"
    # no coincidence, no note: the plain chart is unchanged
    assert not any("(=" in label for label in legend_labels(plotting.order_chart(
        convergence_df())))


def test_coincidence_is_found_whatever_the_order_of_the_rows():
    df = stability_df()
    df["case_growth_rate_measured"] = df["case_growth_rate_theory"]  # both schemes agree
    df = pd.concat([df[df["scheme"] == SCHEMES[0]],
                    df[df["scheme"] == SCHEMES[1]].iloc[::-1]], ignore_index=True)
    ax_g = plotting.equilibria_chart(df).axes[1]
    labels = [t.get_text() for t in ax_g.get_legend().get_texts()]
    assert "spacetime-vi (= diffrax-tsit5)" in labels and "diffrax-tsit5" in labels
    hollow = [c for c in ax_g.collections if c.get_label().startswith("spacetime-vi")]
    assert len(hollow) == 1 and len(hollow[0].get_facecolors()) == 0  # a ring
    # apart by more than a marker: neither note nor ring
    df.loc[df["scheme"] == SCHEMES[0], "case_growth_rate_measured"] += 1.0
    ax_g = plotting.equilibria_chart(df).axes[1]
    assert not any("(=" in t.get_text() for t in ax_g.get_legend().get_texts())
    assert all(len(c.get_facecolors()) for c in ax_g.collections if len(c.get_offsets()))


def test_minor_log_labels_are_short_numbers():
    fig = Figure()
    ax = fig.add_subplot()
    ax.plot([0.35, 3.8], [1.0, 2.0])
    ax.set_xscale("log")
    plotting._finish(fig, [ax], None)
    fig.savefig(io.BytesIO(), format="png")
    minor = [t.get_text() for t in ax.get_xticklabels(minor=True) if t.get_text()]
    assert minor and all("e" not in t for t in minor)  # 0.4, 2, ... not 4e-01
