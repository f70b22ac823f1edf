"""The studies' own tables and report sections, from hand-made rows."""

import json

import numpy as np
import pandas as pd
import pytest

from vibench import _report as rp
from vibench._report import markdown_table, write_report
from vibench._results import ResultStore, cell_id
from vibench._runner import Cell, run_cell
from vibench._study import run_to_end
from vibench.studies.critical_speed import critical_speed_table
from vibench.studies.dt_limit import largest_stable_table
from vibench.studies.flutter import (
    APPARENT_COLUMNS,
    U_TOL,
    WIDEST,
    apparent_critical_speed,
    boundary_search,
    boundary_text,
    bracket,
    crossing,
    first_bracket,
    growth_rate_table,
)
from vibench.studies.long_time import _equal_dt_text, energy_measure
from vibench.studies.scaling import scaling_table


def _add(store, history=None, **row):
    row["cell_id"] = cell_id(row)
    store.add(row, history)
    return row["cell_id"]


def _history(scale, momentum=True):
    t = np.linspace(0.0, 5.0, 30)
    return pd.DataFrame({"t": t, "energy_error": scale * np.sin(t),
                         "momentum_error": 1e-15 * t if momentum else np.nan,
                         "angular_momentum_error": np.nan})


# --- tube studies: flutter, dt-limit, u_cf(beta), volume ---------------------------------

U_C = 5.0


def _growth_law(u_star, curvature=0.3):
    """A measured growth rate with its zero at ``u_star`` and curvature in u."""
    return lambda u: 0.5 * (u - u_star) + curvature * (u - u_star) ** 2


def _run_search(search, law, status=lambda dt, u: "ok"):
    """Run a search on made-up rows: cells are (dt, u); returns the rows and the rounds."""
    rows, rounds = [], 0

    def run(cells):
        nonlocal rounds
        rounds += 1
        out = [{"scheme": "s", "dt": dt, "status": status(dt, u),
                "params": json.dumps({"beta": 0.2, "u": u}), "case_u_critical": U_C,
                "case_growth_rate_theory": 0.5 * (u - U_C),
                "case_growth_rate_measured": law(dt, u) if status(dt, u) == "ok" else None}
               for dt, u in cells]
        rows.extend(out)
        return out

    run_to_end(search, run)
    return pd.DataFrame(rows), rounds


@pytest.mark.parametrize("u_star", [5.02, 5.31, 4.62])
def test_flutter_search_brackets_the_crossing_to_its_tolerance(u_star):
    law = _growth_law(u_star)
    search = crossing(lambda u: (1e-3, u), U_C)
    rows, rounds = _run_search(search, lambda dt, u: law(u))
    seen = zip(rp.flow_speed(rows), rows["case_growth_rate_measured"], strict=True)
    lo, hi = bracket(dict(seen))
    assert lo < u_star < hi and hi - lo <= U_TOL * U_C
    # the first round (three speeds), then one of two: the quadratic through the three
    # runs nearest the crossing is exact on this law
    assert rounds == 2 and len(rows) == 5
    (row,) = apparent_critical_speed(rows).to_dict("records")
    assert row["u_app"] == pytest.approx(u_star, rel=1e-6) and row["note"] == ""
    assert row["bracket"] <= U_TOL and row["rel_shift"] == pytest.approx(u_star / U_C - 1,
                                                                         abs=1e-6)


def test_flutter_search_widens_a_bracket_without_sign_change():
    # decays at 0.9 and 1.1 u_c: the search looks higher, by WIDEN at a time
    law = _growth_law(1.5 * U_C, curvature=0.0)
    rows, _ = _run_search(crossing(lambda u: (1e-3, u), U_C, rounds=20), lambda dt, u: law(u))
    (row,) = apparent_critical_speed(rows).to_dict("records")
    assert row["u_app"] == pytest.approx(1.5 * U_C, rel=1e-9)
    # beyond WIDEST it gives up, and the row says where it looked
    law = _growth_law(3 * U_C, curvature=0.0)
    rows, _ = _run_search(crossing(lambda u: (1e-3, u), U_C, rounds=20), lambda dt, u: law(u))
    (row,) = apparent_critical_speed(rows).to_dict("records")
    assert np.isnan(row["u_app"]) and row["note"].startswith("decays at every speed run")
    assert rp.flow_speed(rows).max() <= WIDEST[1] * U_C


def test_flutter_ladder_stops_at_the_first_dt_that_fails():
    law = _growth_law(U_C)
    search = boundary_search(lambda dt, u: (dt, u), (1e-5, 1e-3, 2e-3, 4e-3, 8e-3), U_C)
    rows, _ = _run_search(search, lambda dt, u: law(u) - dt,
                     status=lambda dt, u: "unstable" if dt >= 4e-3 and u > U_C else "ok")
    assert sorted(rows["dt"].unique()) == [1e-5, 1e-3, 2e-3, 4e-3]
    app = apparent_critical_speed(rows).set_index("dt")
    # the scheme's damping (-dt) moves its boundary up by dt / 0.5 to first order
    assert app.loc[2e-3, "u_app"] > app.loc[1e-3, "u_app"] > U_C
    failed = app.loc[4e-3]
    assert np.isnan(failed["u_app"]) and np.isnan(failed["rel_shift"])
    assert failed["note"] == "u=5.5: unstable" and failed["runs"] == 3
    text = boundary_text(apparent_critical_speed(rows))
    assert "`s` +0.000798 at dt = 0.002 (up: false stability" in text
    assert "not ok at dt = 0.004" in text


def test_apparent_critical_speed_empty_and_unbracketed():
    assert apparent_critical_speed(pd.DataFrame()).empty
    rows = pd.DataFrame({"scheme": "s", "dt": 0.01, "status": "ok", "case_u_critical": 2.0,
                         "params": ['{"u": 1.0}', '{"u": 3.0}'],
                         "case_growth_rate_measured": [0.1, 0.5]})
    (row,) = apparent_critical_speed(rows).to_dict("records")
    assert list(apparent_critical_speed(rows).columns) == APPARENT_COLUMNS
    assert np.isnan(row["u_app"]) and row["note"] == "grows at every speed run, down to u=1"
    wide = rows.assign(case_growth_rate_measured=[-0.1, 0.5])
    (row,) = apparent_critical_speed(wide).to_dict("records")
    # the chord's zero, 1 + 0.1 * 2 / 0.6, and a bracket wider than the tolerance
    assert row["u_app"] == pytest.approx(1 + 0.2 / 0.6) and row["bracket"] == 1.0
    assert row["note"] == "bracket wider than 0.0001"


def test_horizon_drift_verdicts_from_the_histories(tmp_path):
    from vibench.studies.horizon import drift_rows, drift_text

    store = ResultStore(tmp_path)
    t = np.linspace(0.0, 100.0, 201)
    laws = {"spacetime-vi": 1e-4 * np.sin(3 * t) ** 2,  # bounded: no trend
            "symplectic-euler": 1e-5 * t}  # drifting: all trend
    for scheme, err in laws.items():
        _add(store, pd.DataFrame({"t": t, "energy_balance_error": err}), study="horizon",
             case="cantilever-flutter", scheme=scheme, nodes=12, dt=2.5e-4, steps=400_000,
             status="ok", energy_balance_error=float(np.max(np.abs(err))))
    _add(store, pd.DataFrame({"t": t[:3], "energy_balance_error": [0.0, 1.0, 2.0]}),
         study="horizon", case="cantilever-flutter", scheme="spacetime-vi", nodes=12,
         dt=2.5e-3, steps=40_000, status="unstable")
    table = drift_rows(store.table(), store).set_index("scheme")
    assert list(table.index) == ["spacetime-vi", "symplectic-euler"]  # the ok runs only
    assert table.loc["spacetime-vi", "verdict"] == "bounded"
    assert table.loc["symplectic-euler", "verdict"] == "drifting"
    assert table.loc["symplectic-euler", "trend"] == pytest.approx(1e-3)
    assert table.loc["symplectic-euler", "largest"] == pytest.approx(1e-3)
    assert table["measure"].eq("energy_balance_error").all()
    assert "`symplectic-euler` (dt = 0.00025) drifting: largest 0.001" in drift_text(
        table.reset_index())
    # a closed case: the row's own maximum and trend over every frame, no history needed
    closed = ResultStore(tmp_path / "closed")
    _add(closed, study="horizon", case="supported-pipe", scheme="spacetime-vi", nodes=12,
         dt=2.5e-4, steps=400_000, status="ok", energy_error=1e-2, energy_drift=-6e-3)
    (row,) = drift_rows(closed.table(), closed).to_dict("records")
    assert (row["measure"], row["largest"], row["trend"], row["verdict"]) == (
        "energy_error", 1e-2, -6e-3, "drifting")


def _flutter_rows():
    """Two schemes, two dt, the first bracket: growth rates s(u) = k (u - u_app)."""
    rows = []
    for scheme, u_app in (("spacetime-vi", 5.0), ("diffrax-tsit5", 5.2)):
        for dt in (1e-3, 2e-3):
            for u in (0.9 * U_C, 1.1 * U_C, 1.01 * U_C):
                rows.append({"scheme": scheme, "dt": dt, "status": "ok",
                             "params": json.dumps({"beta": 0.2, "u": u}),
                             "case_u_critical": U_C, "case_growth_rate_theory": 0.5 * (u - U_C),
                             "case_growth_rate_measured": 0.5 * (u - u_app)})
    return pd.DataFrame(rows)


def test_first_bracket_keeps_the_runs_at_the_factors():
    kept = first_bracket(_flutter_rows())
    assert len(kept) == 8 and sorted(rp.flow_speed(kept).unique()) == [4.5, 5.5]


def test_growth_rate_table_sign():
    rows = _flutter_rows()
    rows.loc[0, "case_growth_rate_measured"] = 0.1  # below u_c, theory decays: wrong sign
    rows.loc[1, "case_growth_rate_measured"] = None
    table = growth_rate_table(rows)
    assert list(table.columns) == ["scheme", "dt", "u", "theory", "measured", "status", "sign ok"]
    signs = table.set_index(["scheme", "dt", "u"])["sign ok"]
    assert signs[("spacetime-vi", 1e-3, 4.5)] is False
    assert signs[("spacetime-vi", 1e-3, 5.5)] is None
    assert signs[("spacetime-vi", 2e-3, 5.5)] is True


def _dt_limit_rows():
    rows = []
    for scheme, limit in (("spacetime-vi", 0.05), ("diffrax-tsit5", 0.01)):
        for nodes in (8, 16):
            for dt in (0.1, 0.05, 0.025, 0.0125):
                rows.append({"scheme": scheme, "nodes": nodes, "dt": dt,
                             "status": "ok" if dt <= limit * 8 / nodes else "unstable"})
    return pd.DataFrame(rows)


def test_largest_stable_table():
    table = largest_stable_table(_dt_limit_rows())
    assert list(table.columns) == ["scheme", "N=8", "N=16"]
    got = table.set_index("scheme")
    assert got.loc["spacetime-vi", "N=8"] == 0.05 and got.loc["spacetime-vi", "N=16"] == 0.025
    assert np.isnan(got.loc["diffrax-tsit5", "N=8"])
    assert list(largest_stable_table(pd.DataFrame()).columns) == ["scheme"]


def test_critical_speed_table_matches_betas():
    computed = pd.DataFrame({"beta": [0.1, 0.2 + 1e-12, 0.3], "u_critical": [4.8, 5.6, 6.0],
                             "omega_critical": [14.0, 13.7, 15.0], "kind": "flutter",
                             "nodes": 16})
    reference = pd.DataFrame({"beta": [0.1, 0.2, 0.5], "u_cf": [4.75, 5.591, 9.322],
                              "omega_cf": [14.22, 13.71, 26.5], "source": ["a", "b", "c"]})
    table = critical_speed_table(computed, reference).set_index("beta")
    assert len(table) == 3
    assert table.loc[0.1, "u_cf computed"] == 4.8
    assert table.loc[0.1, "u_cf rel. error"] == pytest.approx(4.8 / 4.75 - 1)
    assert table.loc[0.2, "omega_cf computed"] == 13.7  # within 1e-9
    assert np.isnan(table.loc[0.5, "u_cf computed"]) and pd.isna(table.loc[0.5, "kind"])
    assert table.loc[0.5, "source"] == "c"


def _tube_history(volume=True):
    t = np.linspace(0.0, 1.0, 20)
    hist = pd.DataFrame({"t": t, "energy_balance_error": 1e-8 * t})
    if volume:
        hist["volume_error"] = 1e-16 * np.sin(t)  # 0 at t = 0
    return hist


def _tube_store(path, stability=True):
    store = ResultStore(path)
    for scheme in ("spacetime-vi", "diffrax-tsit5"):
        _add(store, _tube_history(), study="long", case="cantilever-flutter", scheme=scheme,
             nodes=16, dt=1e-3, steps=100, status="ok", energy_balance_error=1e-8,
             volume_error=1e-16)
    for row in _flutter_rows().to_dict("records"):
        _add(store, study="flutter", case="cantilever-flutter", nodes=16, steps=100, **row)
    for row in _dt_limit_rows().to_dict("records"):
        _add(store, study="dt-limit", case="cantilever-flutter", steps=100, **row)
    if stability:
        for beta, u, w in ((0.0, 4.48, 11.0), (0.1, 4.75, 14.2), (0.2, 5.6, 13.7)):
            _add(store, study="critical-speed", task="stability", case="cantilever-flutter",
                 nodes=16, status="ok", params=json.dumps({"beta": beta}), case_u_critical=u,
                 case_omega_critical=w, case_kind="flutter")
    return store


def test_report_tube_studies_write_figures(tmp_path):
    store = _tube_store(tmp_path / "out")
    written = write_report(store.out_dir)
    figures = sorted(k for k in written if k.startswith("figures/"))
    assert figures == ["figures/cantilever-flutter-dt-limit.png",
                       "figures/cantilever-flutter-energy.png",
                       "figures/cantilever-flutter-flutter-speed.png",
                       "figures/cantilever-flutter-volume.png",
                       "figures/critical-speed-beta.png"]
    md = written["report.md"].read_text(encoding="utf-8")
    for text in ("Flutter boundary on the cantilever (study `flutter`)", "study `dt-limit`",
                 "Critical flow speed against mass ratio", "| energy_balance_error |",
                 "| spacetime-vi | 0.05 | 0.025 |",
                 "| 0.1 | 16 | flutter | 4.75 | 4.75 | 2.17e-05 |"):
        assert text in md, text
    long = md.split("(study `long`)\n")[1].split("\n## ")[0]
    assert "volume_error" in long
    # bisection tries that were unstable are not listed as failed runs
    assert "Runs that did not succeed" not in md
    assert md.index("(study `critical-speed`)") < md.index("(study `flutter`)") < md.index(
        "(study `dt-limit`)")
    # the reference values are the copy of the shared file, to all their digits
    assert "| 0.8 | 16 | — | 13.5 | — |" in md


def test_report_without_critical_speed_rows_has_no_such_section(tmp_path):
    written = write_report(_tube_store(tmp_path / "b", stability=False).out_dir)
    assert "figures/critical-speed-beta.png" not in written
    assert "Critical flow speed" not in written["report.md"].read_text(encoding="utf-8")


def test_report_all_failed_tube_studies(tmp_path):
    store = ResultStore(tmp_path)
    for row in _flutter_rows().to_dict("records"):
        row.update(status="failed", case_growth_rate_measured=None)
        _add(store, _tube_history(volume=False).iloc[:0], study="flutter",
             case="cantilever-flutter", **row)
    for row in _dt_limit_rows().to_dict("records"):
        _add(store, study="dt-limit", case="cantilever-flutter", **(row | {"status": "failed"}))
    _add(store, pd.DataFrame({"t": [0.0]}), study="long", case="collapsible-tube",
         scheme="spacetime-vi", nodes=8, dt=0.1, steps=10, status="failed")
    written = write_report(tmp_path)
    assert "figures/cantilever-flutter-dt-limit.png" in written
    # nothing to draw, no figure: no scheme has an apparent speed, no volume history
    assert "figures/cantilever-flutter-flutter-speed.png" not in written
    assert "figures/collapsible-tube-volume.png" not in written
    md = written["report.md"].read_text(encoding="utf-8")
    assert "u=4.5: failed; u=5.05: failed; u=5.5: failed" in md


# --- scaling and long-time studies -------------------------------------------------------


def _scaling_rows(jacobian=True):
    """Per-step time c N for spacetime-vi, c N^2 for diffrax-tsit5; kvaerno5 to N=64."""
    rows = []
    for scheme, c, power, cap in (("spacetime-vi", 1e-7, 1.0, 512),
                                  ("diffrax-tsit5", 1e-8, 2.0, 512),
                                  ("diffrax-kvaerno5", 1e-6, 3.0, 64)):
        for nodes in (32, 64, 128, 256, 512):
            if nodes > cap:
                continue
            row = {"scheme": scheme, "nodes": nodes, "dt": 1e-5, "steps": 1000,
                   "num_steps": 1000, "status": "ok", "wall_time_s": 1000 * c * nodes**power,
                   "compile_time_s": 2.0 if nodes == 32 else 4.0}
            if scheme != "diffrax-tsit5":
                row |= {"newton_iterations": 2.0, "jacobian_updates": 0.5}
            rows.append(row)
    rows[0]["num_steps"] = None  # falls back to 'steps'
    rows.append({"scheme": "spacetime-vi", "nodes": 1024, "dt": 1e-5, "steps": 1000,
                 "status": "failed", "wall_time_s": None})
    df = pd.DataFrame(rows)
    return df if jacobian else df.drop(columns="jacobian_updates")


def test_scaling_table_slope_ratio_and_node_step():
    table = scaling_table(_scaling_rows()).set_index("scheme")
    assert list(table.columns[:5]) == ["N=32", "N=64", "N=128", "N=256", "N=512"]
    assert "N=1024" not in table.columns  # the failed run has no time
    vi, tsit, kv = (table.loc[s] for s in ("spacetime-vi", "diffrax-tsit5", "diffrax-kvaerno5"))
    assert vi["N=32"] == pytest.approx(1e-7 * 32 * 1e6)  # microseconds per step
    assert vi["slope"] == pytest.approx(1.0) and tsit["slope"] == pytest.approx(2.0)
    assert kv["slope"] == pytest.approx(3.0) and np.isnan(kv["N=128"])
    ratio = "vs diffrax-tsit5 at N=128"
    assert vi[ratio] == pytest.approx(1e-7 * 128 / (1e-8 * 128**2))
    assert tsit[ratio] == pytest.approx(1.0) and np.isnan(kv[ratio])
    assert vi["largest N"] == 512 and kv["largest N"] == 64
    assert vi["ns/node-step at largest N"] == pytest.approx(100.0)  # 1e-7 s per node
    assert kv["Newton its/step"] == 2.0 and kv["Jacobian updates/step"] == 0.5
    assert np.isnan(tsit["Newton its/step"]) and np.isnan(tsit["Jacobian updates/step"])
    assert vi["compile (mean) [s]"] == pytest.approx((2.0 + 4 * 4.0 + 0) / 5)


def test_scaling_table_old_tables_and_missing_reference():
    rows = _scaling_rows(jacobian=False)
    rows = rows[rows["scheme"] != "diffrax-tsit5"]
    table = scaling_table(rows).set_index("scheme")
    assert table["Jacobian updates/step"].isna().all()
    assert table["vs diffrax-tsit5 at N=128"].isna().all()
    assert table.loc["spacetime-vi", "slope"] == pytest.approx(1.0)
    empty = scaling_table(pd.DataFrame())
    assert empty.empty and "slope" in empty.columns
    md = markdown_table(scaling_table(rows.assign(status="failed")))
    assert "| spacetime-vi | — | — |" in md


def _long_time_rows():
    """A stiff-rod-like grid: energy errors and wall times chosen per run."""
    rows = []

    def add(scheme, energy, wall, dt=1e-4, rtol=None, status="ok"):
        family = {"spacetime-vi": "variational", "symplectic-euler": "variational",
                  "pyelastica-verlet": "peer"}.get(scheme, "runge-kutta")
        rows.append({"scheme": scheme, "family": family, "dt": dt, "rtol": rtol,
                     "status": status,
                     "nodes": 32, "steps": round(28.1 / dt), "num_steps": round(28.1 / dt),
                     "t_final": 28.1, "wall_time_s": wall, "energy_error": energy,
                     "error_vs_reference": 10 * energy if energy is not None else None})

    for dt, e, w in ((2.5e-4, 5e-4, 1.0), (1.6e-4, 8e-5, 1.5), (1e-4, 3e-5, 2.5)):
        add("spacetime-vi", e, w, dt=dt)
    add("spacetime-vi", None, 0.3, dt=1e-3, status="unstable")
    add("symplectic-euler", 9e-5, 6.0, dt=1e-4)
    for rtol, e, w in ((1e-5, 2e-3, 1.0), (1e-7, 5e-5, 4.0), (1e-9, 1e-8, 9.0)):
        add("diffrax-tsit5", e, w, rtol=rtol)
    add("diffrax-heun", 4e-3, 3.0, dt=1e-4)
    add("diffrax-dopri5", None, None, rtol=1e-6, status="failed")
    for dt, e, w in ((1e-4, 2.7e-3, 2.0), (5e-5, 2.6e-3, 4.0)):
        add("pyelastica-verlet", e, w, dt=dt)
    return pd.DataFrame(rows)


def test_the_peer_is_compared_with_the_variational_schemes_at_equal_dt():
    text = _equal_dt_text(_long_time_rows(), "energy_error", "pyelastica-verlet")
    assert ("at dt = 0.0001: `pyelastica-verlet` 0.0027, `spacetime-vi` 3e-05, "
            "`symplectic-euler` 9e-05") in text
    assert "dt = 5e-05" not in text  # no variational run at the peer's smaller dt

def test_energy_measure_of_open_and_closed_cases():
    rows = _long_time_rows()
    assert energy_measure(rows) == "energy_error"
    balance = rows.rename(columns={"energy_error": "energy_balance_error"})
    assert energy_measure(balance) == "energy_balance_error"


def _speed_store(path):
    store = ResultStore(path)
    for scheme in ("spacetime-vi", "diffrax-tsit5"):
        _add(store, _history(1e-9), study="long", case="free-rod-2d", scheme=scheme, nodes=8,
             dt=0.01, steps=1000, status="ok", wall_time_s=0.2, energy_error=1e-9)
    for row in _scaling_rows().to_dict("records"):
        _add(store, study="scaling", case="free-rod-2d", **row)
    for row in _long_time_rows().to_dict("records"):
        _add(store, study="long-time", case="free-rod-2d", **row)
    for row in _long_time_rows().to_dict("records"):
        if row["scheme"] == "pyelastica-verlet":
            continue  # the peer runs the free rod only
        row["energy_balance_error"] = row.pop("energy_error")
        _add(store, study="long-time", case="cantilever-flutter", **row)
    return store


def test_report_scaling_and_long_time_sections(tmp_path):
    written = write_report(_speed_store(tmp_path / "out").out_dir)
    assert {"figures/free-rod-2d-scaling.png", "figures/free-rod-2d-32-long-time.png",
            "figures/cantilever-flutter-32-long-time.png"} <= set(written)
    md = written["report.md"].read_text(encoding="utf-8")
    scaling = md.split("(study `scaling`)\n")[1].split("\n## ")[0]
    long_time = md.split("(study `long-time`)\n")[1].split("\n## ")[0]
    rod = long_time.split("### `free-rod-2d`, 32 nodes")[1]
    cant = long_time.split("### `cantilever-flutter`, 32 nodes")[1].split("### `free-rod")[0]
    summary = md.split("## Summary")[1].split("\n## ")[0]
    assert md.index("(study `long`)") < md.index("(study `scaling`)") < md.index(
        "(study `long-time`)")
    assert "compile time is excluded" in scaling.lower()
    assert "one run of the bench on one machine" in scaling
    assert "| spacetime-vi | 3.2 | 6.4 | 12.8 | 25.6 | 51.2 | 1 |" in scaling
    assert "A timing study" in scaling and "A timing study" in long_time
    assert "The energy of `pyelastica-verlet` is that of its own discretization" in rod
    assert "pyelastica-verlet" not in cant
    assert "| energy balance | `spacetime-vi` |" in cant and "| energy_balance_error |" in cant
    # at 1e-3: spacetime-vi's cheapest run is below it (<= 1 s) and its next coarser rung
    # (dt 1e-3, 4x coarser) diverged, so it needs at least 0.25 s; Tsit5's front crosses
    # it between its runs (1 s, 2e-3) and (4 s, 5e-5): 4^(ln 2 / ln 40) = 1.30 s, less
    # than the timing spread of a rerun (1.5x) above 1 s: undecided
    assert ("| cantilever-flutter, 32 nodes | energy balance (`energy_balance_error`) | "
            "0.001 | `spacetime-vi` 0.25 - 1 s | `diffrax-tsit5` 1.3 s | ~0.771 | undecided "
            "(the margin is within a rerun's timing spread, 1.5x) |" in summary), summary
    assert md.index("## Summary") < md.index("## Provenance")


def test_report_without_new_studies_has_no_sections(tmp_path):
    store = ResultStore(tmp_path)
    _add(store, _history(1e-9), study="long", case="free-rod-2d", scheme="spacetime-vi",
         nodes=8, dt=0.01, steps=1000, status="ok", energy_error=1e-9)
    md = write_report(tmp_path)["report.md"].read_text(encoding="utf-8")
    assert "study `scaling`" not in md and "study `long-time`" not in md
    assert not any(p.name.endswith(("-scaling.png", "-long-time.png"))
                   for p in (tmp_path / "figures").iterdir())


def test_report_new_studies_all_failed_or_partial(tmp_path):
    store = ResultStore(tmp_path)
    for row in _scaling_rows(jacobian=False).to_dict("records"):
        _add(store, study="scaling", case="free-rod-2d", **(row | {"status": "failed"}))
    for row in _long_time_rows().to_dict("records"):
        _add(store, study="long-time", case="free-rod-2d", **(row | {"status": "failed"}))
    store.add({"cell_id": "bare", "case": "cantilever-flutter", "study": "long-time"})
    written = write_report(tmp_path)
    md = written["report.md"].read_text(encoding="utf-8")
    assert "No successful runs with a wall time." in md
    assert "figures/free-rod-2d-scaling.png" not in written
    assert "| 0.001 | not reached | not reached | — | neither |" in md
    assert "figures/cantilever-flutter-long-time.png" in written


def _whirl_history(nodes=4, frames=60):
    """A tip orbit growing to a limit cycle, as ``case_r{k}_{x,y,z}`` columns."""
    t = np.linspace(0.0, 4.0, frames)
    amp = 0.02 * np.exp(t) / (1 + 0.02 * np.exp(t))
    hist = {"t": t}
    for j in range(nodes):
        s = j / (nodes - 1)
        hist.update({f"case_r{j}_x": s + 0 * t, f"case_r{j}_y": amp * s**2 * np.cos(15 * t),
                     f"case_r{j}_z": amp * s**2 * np.sin(15 * t)})
    return pd.DataFrame(hist)


def _spatial_store(path):
    store = ResultStore(path)
    t = np.linspace(0.0, 2.5, 20)
    for scheme, drift in (("spacetime-vi", 1e-14), ("diffrax-tsit5", 1e-10)):
        _add(store, pd.DataFrame({"t": t, "energy_error": 1e-6 * np.sin(t),
                                  "momentum_error": 1e-15 * t,
                                  "angular_momentum_error": 1e-14 * t,
                                  "rotation_drift": drift * t}),
             study="spatial", case="free-rod-3d", scheme=scheme, nodes=16, dt=2.5e-4,
             steps=10000, status="ok", energy_error=1e-6, momentum_error=1e-15,
             angular_momentum_error=1e-14, rotation_drift=drift)
        _add(store, pd.DataFrame({"t": t, "energy_error": 1e-5 * np.sin(t),
                                  "momentum_error": 1e-15 * t,
                                  "angular_momentum_error": 1e-14 * t,
                                  "fluid_momentum_error": 1e-13 * t,
                                  "volume_error": 1e-15 + 0 * t, "rotation_drift": drift * t}),
             study="spatial", case="fluid-ring", scheme=scheme, nodes=12, dt=2.5e-4,
             steps=10000, status="ok", energy_error=1e-5, fluid_momentum_error=1e-13,
             rotation_drift=drift)
        hist = _whirl_history()
        hist["energy_balance_error"] = 1e-6 * hist["t"]
        _add(store, hist, study="whirl", case="garden-hose-3d", scheme=scheme, nodes=16,
             dt=1e-4, steps=40000, status="ok", wall_time_s=8.0, case_u=7.581,
             case_tip_amplitude=0.35, energy_balance_error=1e-6)
        _add(store, pd.DataFrame({"t": t, "volume_error": 1e-15 + drift * t}), study="section",
             case="garden-hose-3d", scheme=scheme, nodes=16, dt=1e-4, steps=5000,
             status="ok", volume_error=1e-15 + drift, params='{"nu": 0.3}')
    # the linear theory: rows of their own (task stability), not fields of the runs
    _add(store, study="whirl", case="garden-hose-3d", scheme=None, nodes=16, task="stability",
         status="ok", case_u_critical=6.3178, case_kind="flutter")
    _add(store, study="in-plane", case="garden-hose-3d", scheme="spacetime-vi", nodes=16,
         dt=1e-5, steps=2000, status="ok", case_out_of_plane=0.0)
    _add(store, study="in-plane", case="cantilever-flutter", scheme="spacetime-vi", nodes=16,
         dt=1e-5, steps=2000, status="ok")
    for case in ("garden-hose-3d", "cantilever-flutter"):
        _add(store, study="in-plane", case=case, scheme=None, nodes=16, task="stability",
             status="ok", case_u_critical=5.6054406, case_kind="flutter")
    return store


def test_report_spatial_studies(tmp_path):
    written = write_report(_spatial_store(tmp_path / "out").out_dir)
    figures = sorted(k for k in written if k.startswith("figures/"))
    for name in ("free-rod-3d-momentum", "free-rod-3d-rotation", "fluid-ring-momentum",
                 "garden-hose-3d-whirl", "garden-hose-3d-whirl-energy-balance",
                 "garden-hose-3d-section-volume"):
        assert f"figures/{name}.png" in figures, name
    md = written["report.md"].read_text(encoding="utf-8")
    for text in ("Long runs on SE(3) (study `spatial`)", "| fluid_momentum_error |",
                 "| rotation_drift |", "The garden hose whirling in space (study `whirl`)",
                 "1.2 times the critical speed u_cf = 6.32",
                 "strain-dependent section (study `section`)",
                 "restricted to a plane (study `in-plane`)",
                 "u_cf(3-D) / u_cf(planar) - 1 = 0.0e+00"):
        assert text in md, text
    # the cross-check is one section, after the whirl
    assert md.count("(study `in-plane`)\n") == 1
    assert md.index("(study `in-plane`)") > md.index("(study `whirl`)")


def test_the_rods_stable_step_follows_its_explicit_limit_as_stiffness_grows():
    # spacetime-vi is Stoermer-Verlet on the rod: stable below 2 / omega_max of the
    # linearization, unstable above it (the motion is mildly nonlinear: 10 % margins)
    from vibench.studies.dt_limit import ROD_CASE, ROD_NODES, STEPS, rod_limits, rod_params

    for stiffness in (1e3, 1e5):
        limit = rod_limits(stiffness)["2 / omega_max"]
        assert abs(limit / rod_limits(stiffness)["h / c_axial"] - 1) < 0.05
        for factor, status in ((0.9, "ok"), (1.1, "unstable")):
            row, _ = run_cell(Cell(ROD_CASE, "spacetime-vi", nodes=ROD_NODES,
                                   dt=factor * limit, steps=STEPS, frames=201,
                                   params=rod_params(stiffness)))
            assert row["status"] == status, (stiffness, factor, row["reason"])


def test_stiffness_table_has_each_scheme_and_the_two_limits():
    from vibench.studies.dt_limit import stiffness_table

    rows = pd.DataFrame([
        {"scheme": "spacetime-vi", "nodes": 16, "dt": dt, "status": st,
         "params": json.dumps({"EA": ea, "GA": ea})}
        for ea in (1e2, 1e4) for dt, st in ((1e-4, "ok"), (2e-4, "ok"), (4e-4, "unstable"))])
    table = stiffness_table(rows)
    assert list(table["scheme"]) == ["spacetime-vi", "(h / c_axial)", "(2 / omega_max)"]
    assert list(table.columns) == ["scheme", "EA=100", "EA=10000"]
    assert table.iloc[0, 1] == 2e-4


def _drive(search, statuses, steps, errors=None):
    """Run a search generator on scripted rows; return the tolerances it asked for."""
    asked = []
    errors = errors or [None] * len(steps)
    try:
        (cell,) = next(search)
        for status, taken, err in zip(statuses, steps, errors, strict=False):
            asked.append(cell.rtol)
            (cell,) = search.send([{"status": status, "num_steps": taken,
                                    "energy_error": err}])
    except StopIteration:
        pass
    return asked


@pytest.mark.parametrize(("statuses", "steps", "errors", "expect"), [
    # a diverged loose rung goes on; the first accurate rungs, then stability-bound: stop
    (["unstable", "ok", "ok", "ok"], [90_000, 100_000, 110_000, 120_000], None,
     [1e-3, 1e-4, 1e-5]),
    # stability-bound rungs that still cut the error at least twofold go on (Dopri8 on
    # the stiff rod: 10 019 -> 10 073 steps, energy error 5.2e-2 -> 3.3e-4), and stop
    # where one does not
    (["ok"] * 5, [10_000, 10_050, 10_100, 10_150, 10_200], [5e-2, 3e-4, 1e-4, 9e-5, 8e-5],
     [1e-3, 1e-4, 1e-5, 1e-6]),
    # a rung at the step cap ends the search: tighter tolerances take more steps
    (["failed", "ok"], [40_000, 10_000], None, [1e-3]),
    # accurate rungs whose steps grow with the tolerance run down the ladder
    (["ok"] * 6, [1000, 2000, 4000, 8000, 16000, 32000], None,
     [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8]),
])
def test_the_tolerance_search_passes_a_diverged_rung_and_stops_at_the_cap(statuses, steps,
                                                                          errors, expect):
    from vibench._bench import make_plan
    from vibench.studies.long_time import TOLERANCES, tolerances

    plan = make_plan(quick=False, schemes=["diffrax-tsit5"])
    (search,) = tolerances(plan, "long-time", "free-rod-2d", 16, (), 1.0, TOLERANCES,
                           max_steps=10**7, min_steps=100)
    assert _drive(search, statuses, steps, errors) == expect
