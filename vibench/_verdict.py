"""Equal-accuracy verdicts: the wall time each scheme needs for a target error, on every axis.

A scheme's runs of one case (a ladder of steps or tolerances) are points
``(wall_time_s, error)``.  Its *front* is the set of runs that no cheaper run
beats (each more accurate than every cheaper one).  Its *cost at a target*
is read off the front: the wall time where the front crosses the target,
interpolated linearly in ``log(wall)`` against ``log(error)`` between the two
runs either side of it; a front that is below the target already at its
cheapest run has that run's wall time as an upper bound ("<="); one that never
reaches the target has no cost ("not reached").

An upper bound has a floor where the rows show the scheme cannot run much
cheaper (``floor_of``): a fixed-step scheme whose next coarser rung was
unstable or failed needs at least ``dt / dt_failed`` of its cheapest run's
time (cost in proportion to steps, its stability limit between the two), and
an adaptive run that is stability-bound (a tenfold tighter tolerance added
fewer than ``STABILITY_BOUND`` times the steps, or a tenfold looser one saved
fewer than that factor) needs at least
``1 / STABILITY_BOUND`` of it (a looser tolerance cannot take it past its
stability limit).  A bounded cost is then the range ``floor - wall``.

The verdict compares the cheapest scheme of each family at each target; a
ratio above 1 means the variational family needs more time than the
Runge-Kutta one.  A family is cheaper where its cost (its upper end) is below
the other's least possible cost (its floor, or its exact cost) by more than the
timing spread of a rerun (``TIMING_SPREAD``); otherwise the verdict is left
undecided.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

#: the two accuracy targets of the verdicts
TARGETS = (1e-3, 1e-6)
#: how far a run's wall time, relative to the other runs of its bench, moves between fresh
#: benches on one machine: over the timing studies' cells in the last six regenerations of
#: the default store on the 2-core reference machine (cells of 0.2 s or more; each pair of
#: consecutive benches divided by its median ratio), the 90th percentile of the factor was
#: 1.29-1.52 and the largest 1.53-2.10.  A family is named cheaper only where its cost
#: times this factor is below the other's least: three verdicts with ratios between 0.6 and
#: 2.3 had changed from one bench to the next.  Two fresh benches of one code then gave the
#: same 34 verdicts with this margin, and 4 different ones without it
TIMING_SPREAD = 1.5
#: an adaptive run whose tenfold tighter tolerance added fewer than this factor of steps is
#: stability-bound (its step is set by the stiff modes): looser tolerances cost the same
STABILITY_BOUND = 1.2

#: the accuracy axes, in the order the verdicts list them: (column, what it measures)
AXES = (
    ("energy_error", "energy"),
    ("energy_balance_error", "energy balance"),
    ("error_vs_reference", "configuration"),
    ("position_error", "positions and labels"),
    ("rotation_error", "rotations"),
    ("momentum_error", "linear momentum"),
    ("angular_momentum_error", "angular momentum"),
    ("fluid_momentum_error", "fluid momentum"),
    ("volume_error", "volume"),
    ("rotation_drift", "rotation drift"),
)


@dataclass(frozen=True)
class Cost:
    """The wall time a scheme needs for a target: ``bound`` when its cheapest run already
    beats the target (then the time is an upper bound), ``None`` wall when not reached."""

    wall: float | None
    bound: bool = False
    setting: str = ""
    #: of a bound: the least time the scheme could need (``floor_of``), None if unknown
    floor: float | None = None

    @property
    def least(self) -> float:
        """The least time this cost allows: exact, its floor, or 0 for a bare bound."""
        if self.wall is None:
            return math.inf
        return self.wall if not self.bound else (self.floor or 0.0)

    def text(self) -> str:
        if self.wall is None:
            return "not reached"
        from vibench._report import fmt_value

        if self.bound and self.floor is not None:
            return f"{fmt_value(self.floor)} - {fmt_value(self.wall)} s"
        return ("<= " if self.bound else "") + f"{fmt_value(self.wall)} s"


def front(wall: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the runs on the front, cheapest first (errors strictly falling)."""
    wall, error = np.asarray(wall, float), np.asarray(error, float)
    ok = np.nonzero(np.isfinite(wall) & np.isfinite(error) & (wall > 0))[0]
    out: list[int] = []
    best = math.inf
    for i in ok[np.lexsort((error[ok], wall[ok]))]:
        if error[i] < best:
            out.append(int(i))
            best = error[i]
    return np.asarray(out, int)


def cost_at(wall, error, target: float, settings=None, floors=None) -> Cost:
    """The wall time at which the front of ``(wall, error)`` reaches ``target``.

    ``floors``: per run, the least fraction of its time the scheme could need to run
    cheaper than it (``floor_of``; None where unknown), used when the cheapest run
    already beats the target.
    """
    wall, error = np.asarray(wall, float), np.asarray(error, float)
    idx = front(wall, error)
    names = list(settings) if settings is not None else [""] * len(wall)
    if not len(idx):
        return Cost(None)
    w, e = wall[idx], np.maximum(error[idx], np.finfo(float).tiny)
    hit = np.nonzero(e <= target)[0]
    if not len(hit):
        return Cost(None)
    k = int(hit[0])
    if k == 0:
        frac = None if floors is None else floors[idx[0]]
        return Cost(float(w[0]), bound=True, setting=names[idx[0]],
                    floor=None if frac is None else float(w[0]) * frac)
    # between run k-1 (above the target) and run k (at or below it)
    t = (math.log(target) - math.log(e[k - 1])) / (math.log(e[k]) - math.log(e[k - 1]))
    lw = math.log(w[k - 1]) + t * (math.log(w[k]) - math.log(w[k - 1]))
    return Cost(math.exp(lw), setting=f"between {names[idx[k - 1]]} and {names[idx[k]]}")


def setting_of(row: pd.Series) -> str:
    from vibench._report import fmt_value

    rtol = pd.to_numeric(pd.Series([row.get("rtol")]), errors="coerce").iloc[0]
    if pd.notna(rtol):
        return f"rtol={fmt_value(rtol)}"
    return f"dt={fmt_value(row.get('dt'))}"


def axes_of(rows: pd.DataFrame) -> list[tuple[str, str]]:
    """The accuracy axes on which ``rows`` have values."""
    out = []
    for col, what in AXES:
        if col in rows.columns and pd.to_numeric(rows[col], errors="coerce").notna().any():
            out.append((col, what))
    return out


def floor_of(run: pd.Series, runs: pd.DataFrame) -> float | None:
    """The least fraction of ``run``'s time the scheme could need to run cheaper, from its
    other ``runs`` (every status), or None when they do not show one (module docstring).

    Fixed step: the nearest coarser step that was unstable or failed, ``dt / dt_failed``.
    Adaptive: when a tenfold tighter tolerance than ``run``'s added fewer than
    ``STABILITY_BOUND`` times its steps, or a tenfold looser one (that ran) took more than
    ``1 / STABILITY_BOUND`` of them, ``1 / STABILITY_BOUND``.
    """
    return floors(run.to_frame().T, runs)[0]


def floors(which: pd.DataFrame, runs: pd.DataFrame) -> list[float | None]:
    """``floor_of`` for every row of ``which`` against the same ``runs``, the ladder's
    columns read once."""
    from vibench._report import floats

    rtol, dt = floats(runs, "rtol").to_numpy(), floats(runs, "dt").to_numpy()
    steps = floats(runs, "num_steps").to_numpy()
    status = (runs["status"].astype(str).to_numpy() if "status" in runs
              else np.full(len(runs), "ok"))
    fixed, ran = np.isnan(rtol), status == "ok"
    out: list[float | None] = []
    for mine_rtol, mine_dt, mine_steps in zip(floats(which, "rtol"), floats(which, "dt"),
                                              floats(which, "num_steps"), strict=True):
        if math.isnan(mine_rtol):
            coarser = np.nonzero(fixed & (dt > mine_dt * (1 + 1e-9)))[0]
            if not len(coarser) or not mine_dt > 0:
                out.append(None)
                continue
            nearest = coarser[np.argmin(dt[coarser])]
            # a coarser rung that ran: the scheme is not at its limit here
            out.append(float(mine_dt / dt[nearest])
                       if status[nearest] in ("unstable", "failed") else None)
            continue
        if not mine_steps > 0:
            out.append(None)
            continue
        tighter = steps[ran & np.isclose(rtol, mine_rtol / 10, rtol=1e-6)]
        looser = steps[ran & np.isclose(rtol, mine_rtol * 10, rtol=1e-6)]
        # a tenfold tighter tolerance added few steps, or a tenfold looser one saved few
        bound = ((len(tighter) and tighter[0] < STABILITY_BOUND * mine_steps)
                 or (len(looser) and looser[0] > mine_steps / STABILITY_BOUND))
        out.append(1.0 / STABILITY_BOUND if bound else None)
    return out


def costs(rows: pd.DataFrame, col: str, target: float) -> pd.DataFrame:
    """Per scheme: its family and its cost at ``target`` on axis ``col`` (ok runs; the
    failed ones tell where its cheapest run is near its stability limit)."""
    ok = rows[rows["status"].astype(str).eq("ok")] if "status" in rows.columns else rows
    out = []
    for scheme, g in ok.groupby(ok["scheme"].astype(str), sort=True):
        wall = pd.to_numeric(g["wall_time_s"], errors="coerce").to_numpy()
        err = pd.to_numeric(g[col], errors="coerce").to_numpy()
        every = rows[rows["scheme"].astype(str).eq(scheme)]
        c = cost_at(wall, err, target, [setting_of(r) for _, r in g.iterrows()],
                    floors(g, every))
        out.append({"scheme": scheme, "family": str(g["family"].iloc[0]) if "family" in g
                    else "?", "cost": c})
    return pd.DataFrame(out, columns=["scheme", "family", "cost"])


def _cheapest(table: pd.DataFrame, family: str) -> tuple[str, Cost] | None:
    fam = table[table["family"].eq(family)]
    reached = [(s, c) for s, c in zip(fam["scheme"], fam["cost"], strict=True)
               if c.wall is not None]
    if not reached:
        return None
    return min(reached, key=lambda sc: sc[1].wall)


def cheaper(var: Cost, rk: Cost, spread: float = TIMING_SPREAD) -> str:
    """Which family is cheaper, where the costs decide it: one side's cost (an upper end
    for a bound) times the timing ``spread`` below the least the other side could need
    (``Cost.least``).  Otherwise the two are within the spread of a rerun, or the ladder
    did not reach a run coarse enough to tell."""
    if var.wall * spread < rk.least:
        return "variational"
    if rk.wall * spread < var.least:
        return "runge-kutta"
    if var.wall < rk.least or rk.wall < var.least or not (var.bound or rk.bound):
        return f"undecided (the margin is within a rerun's timing spread, {spread:g}x)"
    return "undecided (upper bounds: the ladders start below the target)"


def verdict_rows(case: str, rows: pd.DataFrame, targets=TARGETS) -> list[dict]:
    """One row per (axis, target): the cheapest variational and Runge-Kutta schemes,
    their costs, the ratio of the two and which family wins."""
    from vibench._report import fmt_value

    out = []
    for col, what in axes_of(rows):
        for target in targets:
            table = costs(rows, col, target)
            var, rk = _cheapest(table, "variational"), _cheapest(table, "runge-kutta")
            row = {"case": case, "axis": f"{what} (`{col}`)", "target": f"{target:g}",
                   "variational": "not reached" if var is None
                   else f"`{var[0]}` {var[1].text()}",
                   "runge-kutta": "not reached" if rk is None
                   else f"`{rk[0]}` {rk[1].text()}"}
            if var is not None and rk is not None:
                row["time ratio (var / RK)"] = (("~" if var[1].bound or rk[1].bound else "")
                                                + fmt_value(var[1].wall / rk[1].wall))
                row["cheaper"] = cheaper(var[1], rk[1])
            else:
                row["time ratio (var / RK)"] = "—"
                row["cheaper"] = ("variational only" if var is not None else
                                  "runge-kutta only" if rk is not None else "neither")
            out.append(row)
    return out


def scheme_cost_table(rows: pd.DataFrame, targets=TARGETS) -> pd.DataFrame:
    """Per scheme and axis: the cost at each target (the detail behind the verdict)."""
    out = []
    for col, what in axes_of(rows):
        per = {t: costs(rows, col, t).set_index("scheme") for t in targets}
        for scheme in per[targets[0]].index:
            entry = {"axis": what, "scheme": f"`{scheme}`",
                     "family": per[targets[0]].loc[scheme, "family"]}
            for t in targets:
                c = per[t].loc[scheme, "cost"]
                entry[f"cost at {t:g}"] = c.text()
                entry[f"runs at {t:g}"] = c.setting or "—"
            out.append(entry)
    return pd.DataFrame(out)
