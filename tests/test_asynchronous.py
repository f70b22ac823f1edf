"""The ``asynchronous`` and ``resonance`` studies: their plans, searches and tables, from
hand-made rows."""

import json

import numpy as np
import pandas as pd
import pytest

from vibench._bench import make_plan
from vibench._study import run_to_end
from vibench.studies import asynchronous as asy


def test_plans_default_full_and_quick():
    study, plan = asy.Asynchronous(), make_plan()
    case = plan.case(asy.CASE, asy.NODES, asy._params(10.0))
    runs = [s for s in plan.schemes.values() if s.supports(case)]
    fixed = {s.name for s in runs if not s.adaptive and s.temporal_order >= 2}
    assert {"spacetime-avi", "spacetime-vi", "spacetime-vi-midpoint"} <= fixed
    assert "symplectic-euler" not in fixed
    # the adaptive ones within their declared budgets (diffrax's dense Newton of Kvaerno5
    # declares none at 32 nodes)
    coarsest = round(asy.T_FINAL / max(asy.DTS))
    adaptive = [s for s in runs if s.adaptive
                and (s.step_budget(case, adaptive=True) or np.inf) >= 2 * coarsest]
    # one explicit 5(4) pair on the default grid: the family's representative
    default_adaptive = [s for s in adaptive if s.name != "diffrax-dopri5"]
    assert "diffrax-tsit5" in {s.name for s in default_adaptive}
    searches = study.searches(plan)
    assert study.cells(plan) == []
    assert len(searches) == len(asy.DEFAULT_CONTRASTS) * (len(fixed) + len(default_adaptive))
    # the full grid: every contrast, symplectic Euler (order 1) and Dopri5
    assert len(study.searches(make_plan(full=True))) == len(asy.CONTRASTS) * (
        len(fixed) + 1 + len(adaptive))
    assert not study.searches(make_plan(quick=True))
    (first,) = next(searches[0])
    assert (first.case, first.nodes, first.reference, first.study) == (
        asy.CASE, asy.NODES, True, "asynchronous")
    assert first.steps * first.dt == pytest.approx(asy.T_FINAL)
    res = asy.Resonance().cells(plan)
    assert len(res) == (len(asy.DEFAULT_CONTRASTS) * len(asy.RESONANCE_FRACTIONS)
                        + len(asy.RATIOS))
    assert len(asy.Resonance().cells(make_plan(full=True))) == (
        len(asy.CONTRASTS) * len(asy.RESONANCE_FRACTIONS) + len(asy.RATIOS))
    assert {c.scheme for c in res} == {"spacetime-avi"}
    assert all(c.steps == asy.RESONANCE_STEPS for c in res)
    assert not asy.Resonance().cells(make_plan(quick=True))


class _Scheme:
    name = "s"

    def within_budget(self, case, steps):
        return True


@pytest.mark.parametrize("rows, rungs", [
    # unstable rungs go on; the first rung over the work cap is the last
    ([("unstable", None, None, 1.0), ("ok", 1e-2, None, 1.0), ("ok", 1e-3, None, 4.0),
      ("ok", 1e-3, None, 8.0), ("ok", 1e-5, None, 1.0)], 4),
    # the element updates of the asynchronous scheme count as its work
    ([("ok", 1e-2, 20.0, None), ("ok", 1e-3, 20.0, None), ("ok", 1e-3, 20.0, None)], 3),
    # below every gain target on both axes: no finer rung is needed
    ([("ok", 1e-2, None, 1.0), ("ok", 5e-5, None, 1.0)], 2),
])
def test_fixed_ladder_stops_at_the_work_cap_or_below_the_targets(rows, rungs):
    plan = make_plan()
    seen = []

    def run(cells):
        (cell,) = cells
        status, err, updates, newton = rows[len(seen)]
        seen.append(cell.dt)
        return [{"status": status, "energy_error": err, "error_vs_reference": err,
                 "num_steps": cell.steps, "newton_iterations": newton,
                 "rhs_evals": None if updates is None else updates * cell.steps}]

    run_to_end(asy.fixed_ladder(plan, "asynchronous", _Scheme(), asy._params(10.0)), run)
    assert seen == list(asy.DTS[:rungs])
    steps = [round(asy.T_FINAL / dt) for dt in seen]
    assert all(asy.work({"num_steps": n, "newton_iterations": r[3],
                         "rhs_evals": None if r[2] is None else r[2] * n}, n) <= asy.WORK_CAP
               for n, r in zip(steps[:-1], rows, strict=False))


def _row(scheme, family, dt, wall, energy, config, steps, contrast=10.0, status="ok"):
    return {"scheme": scheme, "family": family, "dt": dt, "rtol": np.nan, "status": status,
            "wall_time_s": wall, "energy_error": energy, "error_vs_reference": config,
            "num_steps": steps, "params": json.dumps({"contrast": contrast}),
            "case": asy.CASE, "nodes": asy.NODES}


def test_gain_rows_read_each_scheme_at_equal_accuracy():
    """Errors 1e3 dt^2 for both, spacetime-vi three times the cost per step: at equal
    accuracy the asynchronous scheme needs a third of the time."""
    rows = []
    for dt in (4e-4, 2e-4, 1e-4, 5e-5):
        steps = 1.0 / dt
        rows.append(_row("spacetime-avi", "variational", dt, 1e-5 * steps, 1e3 * dt**2,
                         1e3 * dt**2, steps))
        rows.append(_row("spacetime-vi", "variational", dt, 3e-5 * steps, 1e3 * dt**2,
                         1e3 * dt**2, steps))
    out = pd.DataFrame(asy.gain_rows(pd.DataFrame(rows)))
    hit = out[(out["axis"] == "energy") & (out["target"] == "1e-05")]
    assert hit.empty  # not a gain target
    row = out[(out["axis"] == "configuration") & (out["target"] == "0.0001")].iloc[0]
    assert float(row["avi / vi"]) == pytest.approx(1 / 3, rel=1e-3)
    assert row["levels"] == "1, 4"
    # 28 soft segments at level 1, 3 stiff at 4: 40 updates per step against 31 x 4
    assert float(row["expected (element updates)"]) == pytest.approx(40 / 124, rel=1e-2)
    # per update: 1e-5 / 40 against 3e-5 / 31
    assert float(row["per-update cost, avi / vi"]) == pytest.approx(31 / 120, rel=1e-2)
    assert row["cheapest Runge-Kutta"] == "not reached"


def _res(contrast, dt, energy, status="ok"):
    return {"scheme": "spacetime-avi", "dt": dt, "status": status, "energy_error": energy,
            "params": json.dumps({"contrast": contrast})}


def test_resonant_runs_are_those_far_above_the_trend_or_diverged():
    soft, stiff, _ = asy.frequencies(100.0)
    fr = asy.RESONANCE_FRACTIONS
    dts = [f * 2.0 / soft for f in fr]
    rows = [_res(100.0, dt, 5.0 * dt**2) for dt in dts]
    rows[5]["energy_error"] = 100.0 * 5.0 * dts[5] ** 2  # a spike
    rows[7].update(status="unstable", energy_error=None)
    rows.append(_res(9.0, asy.RATIO_FRACTION * 2.0 / soft, 1e-3))
    pts = asy.resonance_points(pd.DataFrame(rows))
    flagged = pts[pts["resonant"]]
    assert sorted(flagged["dt"]) == sorted([dts[5], dts[7]])
    assert set(pts.loc[pts["contrast"] == 9.0, "sweep"]) == {"ratio"}
    assert int(pts.loc[pts["contrast"] == 9.0, "ratio"].iloc[0]) == 3
    np.testing.assert_allclose(pts.loc[pts["sweep"] == "100", "half_periods"].to_numpy(),
                               np.sort(dts) * stiff / np.pi)
    text = asy._resonances_text(pts)
    assert "contrast 100: 2 of 29 runs (1 diverged)" in text
    assert "the ratio sweep: none of 1 runs" in text
