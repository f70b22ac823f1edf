"""Equal-accuracy verdicts: fronts, interpolated costs, and the verdict rows."""

import math

import numpy as np
import pandas as pd

from vibench import _verdict as vd


def test_the_front_keeps_runs_no_cheaper_run_beats():
    wall = np.array([1.0, 2.0, 3.0, 4.0, np.nan])
    err = np.array([1e-2, 3e-2, 1e-4, 1e-3, 1e-9])
    assert list(vd.front(wall, err)) == [0, 2]


def test_cost_is_exact_on_a_power_law_front():
    # error = wall^-2: the wall time for 1e-6 is 1e3, between the rungs 1e2 and 1e4
    wall = np.array([1.0, 1e2, 1e4])
    c = vd.cost_at(wall, wall**-2.0, 1e-6, ["a", "b", "c"])
    assert math.isclose(c.wall, 1e3, rel_tol=1e-12) and not c.bound
    assert c.setting == "between b and c"


def test_cost_is_a_bound_below_the_front_and_none_above_it():
    wall, err = np.array([1.0, 2.0]), np.array([1e-5, 1e-7])
    assert vd.cost_at(wall, err, 1e-3) == vd.Cost(1.0, bound=True, setting="")
    assert vd.cost_at(wall, err, 1e-9).wall is None
    assert vd.cost_at(wall, np.array([0.0, 0.0]), 1e-9).wall == 1.0  # exact zeros reach it


def _rows():
    out = []
    for scheme, family, base in (("vi", "variational", 1e-2), ("rk", "runge-kutta", 1e-1)):
        for k, wall in enumerate((0.1, 1.0, 10.0)):
            out.append({"scheme": scheme, "family": family, "status": "ok", "dt": 10.0**-k,
                        "rtol": None, "wall_time_s": wall, "energy_error": base * wall**-2,
                        "error_vs_reference": None})
    out.append({"scheme": "rk", "family": "runge-kutta", "status": "unstable", "dt": 1.0,
                "rtol": None, "wall_time_s": 0.01, "energy_error": 1e-12,
                "error_vs_reference": None})
    return pd.DataFrame(out)


def test_verdict_rows_interpolate_each_family_and_ignore_runs_not_ok():
    rows = vd.verdict_rows("c", _rows(), targets=(1e-3,))
    assert [r["axis"] for r in rows] == ["energy (`energy_error`)"]  # no configuration values
    (row,) = rows
    # vi: 1e-2 w^-2 = 1e-3 at w = sqrt(10); rk: 1e-1 w^-2 = 1e-3 at w = 10
    assert row["time ratio (var / RK)"] == vd_fmt(math.sqrt(10) / 10)
    assert row["cheaper"] == "variational"


def vd_fmt(x):
    from vibench._report import fmt_value

    return fmt_value(x)


def test_an_upper_bound_decides_only_for_its_own_side():
    exact, bound = vd.Cost(2.0), vd.Cost(1.0, bound=True)
    assert vd.cheaper(bound, exact) == "variational"  # var <= 1 s < 2 s
    assert vd.cheaper(exact, bound) == "runge-kutta"  # RK <= 1 s < 2 s
    assert vd.cheaper(vd.Cost(0.5), bound).startswith("undecided")  # RK <= 1 s, var 0.5 s
    assert vd.cheaper(vd.Cost(3.0), vd.Cost(1.0)) == "runge-kutta"
    assert vd.cheaper(bound, vd.Cost(2.0, bound=True)).startswith("undecided (upper bounds")


def test_a_family_is_cheaper_only_beyond_the_timing_spread_of_a_rerun():
    spread = vd.TIMING_SPREAD
    assert spread > 1
    near = vd.Cost(1.0), vd.Cost(0.99 * spread)
    assert vd.cheaper(*near).startswith("undecided (the margin is within")
    assert vd.cheaper(*near[::-1]).startswith("undecided (the margin is within")
    assert vd.cheaper(vd.Cost(1.0), vd.Cost(1.0)).startswith("undecided (the margin is within")
    far = vd.Cost(1.0), vd.Cost(1.01 * spread)
    assert vd.cheaper(*far) == "variational"
    assert vd.cheaper(*far[::-1]) == "runge-kutta"
    # without the margin the same costs decide
    assert vd.cheaper(*near, spread=1.0) == "variational"


def test_a_bound_at_the_stability_limit_has_a_floor_that_can_decide():
    # fixed step: the next coarser rung diverged, so the scheme needs at least dt / dt_bad
    rows = pd.DataFrame({"scheme": "a", "family": "runge-kutta", "rtol": np.nan,
                         "dt": [4e-3, 1e-3, 5e-4], "status": ["unstable", "ok", "ok"],
                         "wall_time_s": [np.nan, 1.0, 2.0], "num_steps": [np.nan, 1e3, 2e3],
                         "err": [np.nan, 1e-5, 1e-6]})
    assert vd.floor_of(rows.iloc[1], rows) == 0.25
    assert vd.floor_of(rows.iloc[2], rows) is None  # a coarser rung ran: no floor from it
    rk = vd.costs(rows, "err", 1e-3).set_index("scheme").loc["a", "cost"]
    assert rk.bound and rk.floor == 0.25 and rk.least == 0.25
    assert vd.cheaper(vd.Cost(0.1), rk) == "variational"  # 1.5 x 0.1 s < the least RK needs
    assert vd.cheaper(vd.Cost(0.2), rk).startswith("undecided (the margin is within")
    assert vd.cheaper(vd.Cost(0.3), rk).startswith("undecided")
    assert vd.cheaper(vd.Cost(0.3, bound=True, floor=2.0), rk) == "runge-kutta"
    # adaptive: a tenfold tighter tolerance added fewer than STABILITY_BOUND x the steps
    ada = pd.DataFrame({"scheme": "b", "rtol": [1e-3, 1e-4, 1e-5], "dt": 1e-4,
                        "status": "ok", "num_steps": [1000, 1100, 2000]})
    assert vd.floor_of(ada.iloc[0], ada) == 1 / vd.STABILITY_BOUND
    # or a tenfold looser one saved fewer than that factor (1e-3 took 1000 of 1100 steps)
    assert vd.floor_of(ada.iloc[1], ada) == 1 / vd.STABILITY_BOUND
    # 1e-4 saved 45% of 1e-5's steps and nothing tighter ran: tolerance-bound
    assert vd.floor_of(ada.iloc[2], ada) is None
    assert vd.Cost(1.0, bound=True, floor=0.5).text() == "0.5 - 1 s"
