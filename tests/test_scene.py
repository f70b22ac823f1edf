"""The scene study: its observables, its choice of nodes and its search down the dt ladder."""

import math

import numpy as np
import pytest

from vibench import _registry
from vibench._study import Plan, run_to_end
from vibench.studies import scene


def test_nodes_need_two_rungs_in_a_row():
    u_ref = 10.0
    # 5 nodes crosses the reference by luck, 6 leaves the half-tolerance again
    u = {4: 9.0, 5: 10.001, 6: 10.08, 8: 10.03, 12: 9.98, 17: 9.97}
    assert scene.chosen_nodes(u, u_ref) == 8
    assert scene.chosen_nodes({4: 9.0, 8: 10.0}, u_ref) is None  # the finest has no next
    assert scene.chosen_nodes({4: None, 8: 10.0, 12: 10.0}, u_ref) == 8


def test_together_hands_each_search_its_own_rows():
    def search(tag, rounds):
        seen = []
        for k in range(rounds):
            rows = yield [f"{tag}{k}a", f"{tag}{k}b"]
            seen.append(rows)
        assert seen == [[f"row:{tag}{k}a", f"row:{tag}{k}b"] for k in range(rounds)]

    asked = []

    def run(cells):
        asked.append(list(cells))
        return [f"row:{c}" for c in cells]

    run_to_end(scene.together([search("x", 2), search("y", 3)]), run)
    assert asked == [["x0a", "x0b", "y0a", "y0b"], ["x1a", "x1b", "y1a", "y1b"], ["y2a", "y2b"]]


def test_limit_cycle_of_a_known_ellipse():
    t = np.linspace(0.0, 3.0, 3001)
    f, a = 2.5, 0.3
    tip = np.stack([np.ones_like(t), a * np.cos(2 * np.pi * f * t),
                    0.5 * a * np.sin(2 * np.pi * f * t)], axis=1)
    got = scene.limit_cycle(t, tip, window=1.0)
    assert got["amplitude"] == pytest.approx(a, rel=1e-6)
    assert got["frequency"] == pytest.approx(f, rel=1e-6)


def test_orbit_distance_ignores_timing():
    s = np.linspace(0.0, 2 * np.pi, 2001)
    ring = np.stack([0 * s, np.cos(s), np.sin(s)], axis=1)
    shifted = np.roll(ring, 500, axis=0)  # the same path, a quarter period later
    assert scene.orbit_distance(ring, shifted) == pytest.approx(0.0, abs=1e-12)
    assert scene.orbit_distance(ring, 1.1 * ring) == pytest.approx(0.1, rel=1e-9)


def _fake_rows(u_ref, shift, limit):
    """A runner: linear theory per nodes, and runs whose growth rate changes sign at
    ``u_ref (1 + shift[scheme](dt))``, unstable above ``limit[scheme]``."""
    def run(cells):
        out = []
        for c in cells:
            row = {"case": c.case, "scheme": c.scheme, "nodes": c.nodes, "dt": c.dt,
                   "task": c.task, "study": c.study, "params": dict(c.params),
                   "t_final": None if c.dt is None else c.dt * c.steps}
            if c.task == "extrapolate":
                row.update(status="ok", case_u_critical=u_ref, case_u_critical_error=1e-5)
            elif c.task == "stability":
                n = c.nodes
                row.update(status="ok", case_u_critical=u_ref * (1 + 0.05 / n**2))
            elif c.dt > limit[c.scheme]:
                row.update(status="unstable")
            else:
                u = dict(c.params)["u"]
                row.update(status="ok", wall_time_s=1e-3 / c.dt, case_u_critical=u_ref,
                           case_growth_rate_measured=u - u_ref * (1 + shift[c.scheme](c.dt)))
            out.append(row)
        return out
    return run


def _two_scheme_onset():
    """The onset search's plan of an explicit and an implicit scheme: the apparent u_cf of
    the midpoint moves with dt (3 dt), the explicit one's does not but it is unstable
    above 3e-4."""
    names = ["spacetime-vi", "spacetime-vi-midpoint"]
    plan = Plan(quick=False, schemes={n: _registry.get("scheme", n)() for n in names})
    shift = {"spacetime-vi": lambda dt: 0.0, "spacetime-vi-midpoint": lambda dt: 3.0 * dt}
    limit = {"spacetime-vi": 3e-4, "spacetime-vi-midpoint": 1.0}
    return plan, 5.6, shift, limit


def test_each_scheme_stops_at_its_largest_dt_within_tolerance():
    import pandas as pd

    plan, u_ref, shift, limit = _two_scheme_onset()
    rows = run_to_end(scene.onset_search(plan, "scene"), _fake_rows(u_ref, shift, limit))
    runs = pd.DataFrame([r for r in rows if r["case"] == scene.ONSET_CASE and r["scheme"]])
    found = scene.apparent(runs).dropna(subset=["u_app"])
    within = found[(found["u_app"] / u_ref - 1).abs() <= scene.TOL]
    best = within.groupby("scheme")["dt"].max().to_dict()
    # the search went down from the largest rung and stopped at the first within 1%
    assert found[found["scheme"] == "spacetime-vi-midpoint"]["dt"].min() == 1e-3
    # the explicit one at its last stable rung; the midpoint where 3 dt stays within 1%
    assert best == {"spacetime-vi": 2.5e-4, "spacetime-vi-midpoint": 1e-3}
    for _, r in found.iterrows():
        assert r["u_app"] == pytest.approx(u_ref * (1 + shift[r["scheme"]](r["dt"])),
                                           rel=scene.SEARCH_TOL)
    cheapest = scene.cheapest_onset(runs, u_ref)
    assert cheapest["scheme"] == "spacetime-vi-midpoint" and cheapest["dt"] == 1e-3
    # the 3-D model is asked for last: its linear theory, then the cheapest scheme's run
    spatial = [r for r in rows if r["case"] == scene.SPATIAL_CASE]
    assert [r["task"] for r in spatial] == ["stability", "run"]
    assert spatial[-1]["scheme"] == "spacetime-vi-midpoint"
    assert not math.isnan(spatial[-1]["t_final"])


class _Store:
    def __init__(self, hists):
        self.hists = hists

    def histories(self, ids):
        return {i: self.hists[i] for i in ids if i in self.hists}


def _whirl_rows(ladder, amp, freq, t_final=3.0, frames=401):
    """Rows and histories of a tip on a circle of radius amp(n) at frequency freq(n)."""
    import pandas as pd

    rows, hists = [], {}
    t = np.linspace(0.0, t_final, frames)
    for k, (scheme, n, dt) in enumerate(ladder):
        cid = f"c{k}"
        a, f = amp(n), freq(n)
        hists[cid] = pd.DataFrame({"t": t, "case_r0_x": 0 * t, "case_r0_y": 0 * t,
                                   "case_r0_z": 0 * t, "case_r1_x": 1 + 0 * t,
                                   "case_r1_y": a * np.cos(2 * np.pi * f * t),
                                   "case_r1_z": a * np.sin(2 * np.pi * f * t)})
        rows.append({"cell_id": cid, "scheme": scheme, "nodes": n, "dt": dt, "status": "ok",
                     "wall_time_s": n * 1e-3 / dt, "t_final": t_final})
    return pd.DataFrame(rows), _Store(hists)


def test_whirl_reference_is_the_richardson_limit():
    def amp(n):
        return 0.3 * (1 + 2.0 / (n - 1) ** 2)

    def freq(n):
        return 2.5 * (1 + 4.0 / (n - 1) ** 2)

    # a coarser-step ladder with more node counts (9, 17, 33 and 5) does not displace
    # the finer step's (9, 17, 33): the finest nodes, then the smaller dt
    ladder = ([("a", n, 1e-3) for n in (9, 17, 33)] + [("a", n, 4e-3) for n in (5, 17, 33)]
              + [("b", 9, 1e-4)])
    rows, store = _whirl_rows(ladder, amp, freq)
    table, ref = scene.whirl_table(rows, store)
    assert ref["scheme"] == "a" and ref["dt"] == 1e-3 and ref["nodes"] == [9, 17, 33]
    assert ref["amplitude"] == pytest.approx(0.3, rel=1e-4)
    assert ref["frequency"] == pytest.approx(2.5, rel=1e-4)
    assert ref["frequency_order"] == pytest.approx(2.0, abs=0.05)
    # 9 nodes: 2.5% and 5% off the limits, outside the tolerance; 33 nodes within
    coarse = table[(table["nodes"] == 9) & (table["scheme"] == "a")].iloc[0]
    assert coarse["amplitude_error"] == pytest.approx(2.0 / 64, rel=1e-3)
    assert not coarse["within"]
    fine = table[(table["nodes"] == 33) & (table["dt"] == 1e-3)].iloc[0]
    assert fine["within"] and fine["orbit_error"] == 0.0  # the orbit's reference
    # between circles the Hausdorff distance is the difference of the radii, whatever
    # their phases (to the spacing of the resampled points, 1e-3 here); the reference's
    # own error is that of 17 nodes over (32/16)^2 - 1
    mid = table[(table["nodes"] == 17) & (table["dt"] == 1e-3)].iloc[0]
    assert (table[table["nodes"] == 33]["orbit_error"] == 0.0).all()  # same path at 4e-3
    assert mid["orbit_error"] == pytest.approx(amp(17) - amp(33), rel=0.05)
    assert ref["orbit_error"] == pytest.approx((amp(17) - amp(33)) / 3, rel=0.07)
    # decided: within even if the reference were off by its whole error estimate
    assert fine["decided"] == (abs(fine["frequency_error"])
                               + ref["frequency_error"] / ref["frequency"] <= scene.TOL)


def test_summary_names_the_cheapest_and_what_the_other_family_costs():
    runs = [("spacetime-vi-midpoint", 32, 4e-3, 0.4, True),
            ("spacetime-vi", 16, 1e-4, 6.8, False),
            ("diffrax-tsit5", 16, 1e-4, 32.0, False)]
    text = scene._family_text("the hose", runs)
    assert "the cheapest is `spacetime-vi-midpoint` at 32 nodes" in text
    assert "more than 80 times as much (none got within" in text
    runs[2] = ("diffrax-tsit5", 32, 1e-4, 8.0, True)
    assert "costs 20 times as much" in scene._family_text("the hose", runs)
    assert "timing spread" not in scene._family_text("the hose", runs)
    assert "no run got within" in scene._family_text("the hose", [runs[1]])
    # within a rerun's timing spread neither family is named the cheaper
    runs[2] = ("diffrax-tsit5", 32, 1e-4, 0.5, True)
    near = scene._family_text("the hose", runs)
    assert "costs 1.2 times as much, within a rerun's timing spread (1.5x): neither" in near


def test_cost_search_replays_the_onset_and_times_each_candidate_alone():
    import pandas as pd

    plan, u_ref, shift, limit = _two_scheme_onset()
    runner = _fake_rows(u_ref, shift, limit)
    asked = []

    def run(cells):
        asked.append(list(cells))
        return runner(cells)

    onset = run_to_end(scene.onset_search(plan, "scene"), runner)
    rows = run_to_end(scene.cost_search(plan, scene.COST_STUDY), run)
    # the replay asks for exactly the onset search's cells, in its order, and the timing
    # round comes last, alone: one cell per (scheme, dt) whose apparent u_cf was found
    replay = [c for cells in asked[:-1] for c in cells]
    assert [(r["case"], r["scheme"], r["dt"], r["study"]) for r in onset] == [
        (c.case, c.scheme, c.dt, c.study) for c in replay]
    timed = asked[-1]
    assert {c.study for c in timed} == {scene.COST_STUDY}
    assert {c.repeats for c in timed} == {scene.COST_REPEATS}
    app = scene.apparent(pd.DataFrame([r for r in onset if r["case"] == scene.ONSET_CASE
                                       and r["scheme"]]))
    found = app[app["u_app"].notna()]
    planar = [c for c in timed if c.case == scene.ONSET_CASE]
    assert sorted((c.scheme, c.dt) for c in planar) == sorted(
        zip(found["scheme"], found["dt"], strict=True))
    # at the reference speed, over the search's horizon and frames (its executable)
    assert {dict(c.params)["u"] for c in planar} == {u_ref}
    assert {c.frames for c in planar} == {scene.FRAMES}
    (spatial,) = [c for c in timed if c.case == scene.SPATIAL_CASE]
    assert spatial.scheme == onset[-1]["scheme"] and spatial.dt == onset[-1]["dt"]
    assert spatial.dt * spatial.steps == pytest.approx(scene.HORIZON)
    assert len(rows) == len(replay) + len(timed)


def test_timed_costs_replace_the_side_by_side_ones_only_where_all_are_timed():
    import pandas as pd

    app = pd.DataFrame({"scheme": ["a", "b", "c"], "nodes": [8, 8, 8], "dt": [1e-3, 4e-3, 1e-2],
                        "u_app": [5.6, 5.61, None], "runs": [5, 5, 3], "note": ["", "", "x"],
                        "cost_per_time_s": [1.0, 0.5, None]})
    timed = {scene._key(scene.ONSET_CASE, "a", 8, 1e-3): 0.7,
             scene._key(scene.ONSET_CASE, "b", 8, 4e-3): 0.6}
    got, alone = scene.with_timed(app, timed)
    assert alone
    assert list(got["cost_per_time_s"].iloc[:2]) == [0.7, 0.6]
    assert list(got["cost_side_by_side_s"].iloc[:2]) == [1.0, 0.5]
    # one measured cost without a timed one: none replaced (never a mix of the two)
    del timed[scene._key(scene.ONSET_CASE, "b", 8, 4e-3)]
    got, alone = scene.with_timed(app, timed)
    assert not alone and list(got["cost_per_time_s"].iloc[:2]) == [1.0, 0.5]
    assert scene.with_timed(app, {}) == (app, False)
