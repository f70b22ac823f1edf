"""Study ``flutter``: the flutter boundary each scheme reports, per dt.

The planar cantilever (``TUBE`` setup, beta = 0.2, amplitude as the case
sets it) over ``HORIZON``: each run's growth rate is the least-squares slope
of its projection on the linear theory's left flutter eigenvector (the
case's ``growth_rate_measured``).  Per scheme and dt a search finds the flow
speed where that measured rate changes sign, by bracketing: it starts at
``FIRST`` times the linearization's critical speed (widening the bracket by
``WIDEN`` where all decay or all grow, up to ``WIDEST``), then runs two
speeds ``U_TOL * u_critical`` apart about the zero of the quadratic through
the three runs nearest the crossing, until the bracket is at most ``U_TOL *
u_critical`` wide.  The apparent critical speed is the crossing interpolated
inside that bracket.  The dt ladder ``DTS`` runs upward from each scheme's
first rung and stops at the first rung where a run is not ok (its stability
limit); rungs beyond a scheme's declared step budget are left out.  Schemes of
declared order ``HIGH_ORDER`` and above start at the second rung, and above
``MAX_ORDER`` they are left out: their error there is far below the bracket; an
implicit Runge-Kutta baseline starts at ``IMPLICIT_FIRST``, the explicit
schemes' limit, past which it alone of the baselines runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar, final

import pandas as pd

from vibench import _report as rp
from vibench._report import Image, Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan, Search
from vibench.studies._common import FLUTTER_BETA, TUBE, TUBE_NODES, flutter_speed

CASE = "cantilever-flutter"
APPARENT_COLUMNS = ["scheme", "dt", "u_app", "bracket", "u_critical", "rel_shift", "runs",
                    "note"]
#: the dt ladder, up to the largest step any scheme here is stable at (the midpoint VI's
#: bisected limit on the cantilever is 2.6e-2)
DTS = (1e-4, 2.5e-4, 1e-3, 1e-2, 2e-2)
HORIZON = 1.0
#: the first bracket, in units of the linear theory's critical speed, and the first
#: round's speeds (its ends and its middle: a quadratic through them starts the search)
FACTORS = (0.9, 1.1)
FIRST = (0.9, 1.0, 1.1)
#: a bracket without a sign change is widened by this factor, within these bounds
WIDEN, WIDEST = 1.25, (0.5, 2.0)
#: the search stops when the bracket is at most this wide (relative to u_critical)
U_TOL = 1e-4
#: rounds of one search at one dt (each runs one or two flow speeds)
ROUNDS = 8
#: a shift within this factor of the table's smallest is not called a move (see boundary_text)
FLOOR_FACTOR = 10
#: declared order from which the first rung is left out
HIGH_ORDER = 4
#: the implicit schemes' cost per step is also measured at this many nodes, at this step
#: and this fraction of the critical speed
COST_NODES, COST_DT, COST_FACTOR = 32, 1e-2, 0.9
#: the schemes that step past the explicit limit here (the implicit Runge-Kutta baseline
#: and the implicit midpoint VI; the other variational ones stop below 1e-3): every
#: scheme's cost per step at the searches' nodes is in the same table
COST_SCHEMES = ("diffrax-kvaerno5", "spacetime-vi-midpoint")
#: the first rung of an implicit Runge-Kutta baseline: the explicit schemes' last
IMPLICIT_FIRST = 1e-3
#: declared order above which a scheme is left out: at the second rung the fifth-order
#: pairs' boundary already lies within the measurement's floor (see boundary_text)
MAX_ORDER = 5
#: saved frames: the growth rate is a least-squares fit over them; the dt-limit and
#: long-time studies save as many, so that their cantilever runs share one executable
FRAMES = 201


def _speed(u: float) -> float:
    # the flow speed as a cell parameter: six decimals (1e-6 against a tolerance of 5e-4)
    return round(u, 6)


def _growth(row: dict) -> float | None:
    """The measured growth rate of an ok run, else None."""
    s = row.get("case_growth_rate_measured")
    if row.get("status") != "ok" or s is None or not math.isfinite(float(s)):
        return None
    return float(s)


def bracket(seen: dict[float, float]) -> tuple[float | None, float | None]:
    """``(lo, hi)``: the lowest speed that grows and the highest below it that does not."""
    grows = [u for u, s in seen.items() if s > 0]
    hi = min(grows) if grows else None
    below = [u for u, s in seen.items() if s <= 0 and (hi is None or u < hi)]
    return (max(below) if below else None), hi


def _chord_zero(seen: dict[float, float], lo: float, hi: float) -> float:
    """The zero of the chord through the bracket's ends."""
    return lo - seen[lo] * (hi - lo) / (seen[hi] - seen[lo])


def _nearest_zero(seen: dict[float, float], lo: float, hi: float) -> float:
    """The zero inside the bracket of the polynomial (up to quadratic) through the three
    runs nearest the crossing (smallest |s|), or, where it has none there, of the chord
    through the bracket's ends."""
    import numpy as np

    near = sorted(seen, key=lambda u: abs(seen[u]))[:3]
    if len(near) >= 2:
        # the speeds mapped onto [0, 1] over the bracket, so that the fit is well conditioned
        x = (np.asarray(near) - lo) / (hi - lo)
        coef = np.polyfit(x, [seen[u] for u in near], len(near) - 1)
        roots = [lo + float(r.real) * (hi - lo) for r in np.roots(coef)
                 if abs(r.imag) <= 1e-12 and 0.0 < r.real < 1.0]
        if roots:
            chord = _chord_zero(seen, lo, hi)
            return min(roots, key=lambda g: abs(g - chord))
    return _chord_zero(seen, lo, hi)


def next_speeds(seen: dict[float, float], u_c: float, tol: float = U_TOL) -> list[float]:
    """The flow speeds to run next, or [] when the bracket is ``tol * u_c`` narrow or no
    sign change lies within ``WIDEST``."""
    lo, hi = bracket(seen)
    if hi is None:  # decays at every speed tried: look higher
        u = max(seen) * WIDEN
        return [_speed(u)] if u <= WIDEST[1] * u_c else []
    if lo is None:  # grows at every speed tried: look lower
        u = min(seen) / WIDEN
        return [_speed(u)] if u >= WIDEST[0] * u_c else []
    if hi - lo <= tol * u_c:
        return []
    g, half = _nearest_zero(seen, lo, hi), 0.45 * tol * u_c
    return sorted({_speed(u) for u in (g - half, g + half) if lo < _speed(u) < hi})


def crossing(cell_at: Callable[[float], Cell], u_c: float, rounds: int = ROUNDS,
             tol: float = U_TOL):
    """Search one dt: yields the cells of each round, receives their rows; returns False
    where a run was not ok (or measured no growth rate), True otherwise."""
    seen: dict[float, float] = {}
    speeds = [_speed(f * u_c) for f in FIRST]
    for _ in range(rounds):
        rows = yield [cell_at(u) for u in speeds]
        for u, row in zip(speeds, rows, strict=True):
            s = _growth(row)
            if s is None:
                return False
            seen[u] = s
        speeds = next_speeds(seen, u_c, tol)
        if not speeds:
            break
    return True


def boundary_search(cell_at: Callable[[float, float], Cell], dts, u_c: float,
                    rounds: int = ROUNDS) -> Search:
    """The crossing at each dt of ``dts`` in turn, up to the first dt where a run fails."""
    for dt in dts:
        ok = yield from crossing(lambda u, dt=dt: cell_at(dt, u), u_c, rounds)
        if not ok:
            return


def _status(value: Any) -> str:
    return value if isinstance(value, str) else "no status"


def _apparent(scheme: str, dt: float, g: pd.DataFrame, tol: float) -> dict:
    crit = g["u_critical"].dropna()
    u_c = float(crit.iloc[0]) if len(crit) else math.nan
    row = {"scheme": scheme, "dt": dt, "u_app": math.nan, "bracket": math.nan,
           "u_critical": u_c, "rel_shift": math.nan, "runs": len(g), "note": ""}
    g = g.sort_values("u", kind="stable")
    bad = [f"u={rp.fmt_value(u)}: {_status(st)}" for u, st in zip(g["u"], g["status"], strict=True)
           if st != "ok"]
    if bad:
        return row | {"note": "; ".join(bad)}
    seen = {float(u): float(s) for u, s in zip(g["u"], g["s"], strict=True)
            if math.isfinite(u) and math.isfinite(s)}
    if not seen:
        return row | {"note": "growth rate not measured"}
    lo, hi = bracket(seen)
    if hi is None:
        return row | {"note": f"decays at every speed run, up to u={rp.fmt_value(max(seen))}"}
    if lo is None:
        return row | {"note": f"grows at every speed run, down to u={rp.fmt_value(min(seen))}"}
    row["u_app"] = _chord_zero(seen, lo, hi)
    scale = u_c if math.isfinite(u_c) and u_c != 0 else row["u_app"]
    row["bracket"] = (hi - lo) / scale
    if math.isfinite(u_c) and u_c != 0:
        row["rel_shift"] = row["u_app"] / u_c - 1
    if row["bracket"] > tol * (1 + 1e-9):
        row["note"] = f"bracket wider than {rp.fmt_value(tol)}"
    return row


def apparent_critical_speed(rows: pd.DataFrame, tol: float = U_TOL) -> pd.DataFrame:
    """Apparent critical speed per (scheme, dt): where the measured growth rate changes sign.

    Over the runs of one scheme and dt: the bracket ``[lo, hi]`` (``hi`` the lowest
    flow speed whose run grows, ``lo`` the highest below it that does not), and
    ``u_app`` the zero of the chord through them; ``bracket`` is ``(hi - lo) /
    u_critical``, ``rel_shift`` is ``u_app / u_critical - 1`` against the linear theory
    (``case_u_critical``), ``runs`` the runs it rests on.  A scheme and dt with a run
    that is not ok keeps its row, with u_app NaN and the status in ``note``.
    """
    if rows.empty or "scheme" not in rows.columns:
        return pd.DataFrame(columns=APPARENT_COLUMNS)
    pts = pd.DataFrame({
        "scheme": rows["scheme"].astype(str), "dt": rp.floats(rows, "dt"), "u": rp.flow_speed(rows),
        "s": rp.floats(rows, "case_growth_rate_measured"),
        "u_critical": rp.floats(rows, "case_u_critical"),
        "status": rows["status"] if "status" in rows.columns else None,
    }, index=rows.index)
    out = [_apparent(scheme, dt, g, tol)
           for (scheme, dt), g in pts.groupby(["scheme", "dt"], sort=True, dropna=False)]
    return pd.DataFrame(out, columns=APPARENT_COLUMNS)


def _signed(x: float) -> str:
    return ("+" if x > 0 else "") + rp.fmt_value(x)


def boundary_text(app: pd.DataFrame) -> str:
    """What the apparent-speed table shows, per scheme: how far its boundary moves at the
    largest dt it ran, which way, and where its ladder stopped.

    The floor is the smallest |rel_shift| in the table: the measured growth rate's own
    bias against the linear theory (finite amplitude and horizon), common to every
    scheme; a shift within ``FLOOR_FACTOR`` times it is not called a move."""
    found = app[app["u_app"].notna() & app["rel_shift"].notna()]
    if found.empty:
        return "No scheme has an apparent critical speed."
    floor = float(found["rel_shift"].abs().min())
    parts = []
    for scheme, g in found.groupby("scheme", sort=True):
        top = g.loc[g["dt"].idxmax()]
        shift = float(top["rel_shift"])
        if abs(shift) <= FLOOR_FACTOR * floor:
            way = "within the floor"
        elif shift > 0:
            way = "up: false stability between u_critical and u_app"
        else:
            way = "down: false flutter between u_app and u_critical"
        stop = app[(app["scheme"] == scheme) & app["u_app"].isna() & (app["dt"] > top["dt"])]
        limit = (f"; not ok at dt = {rp.fmt_value(stop['dt'].min())}" if len(stop)
                 else "")
        parts.append(f"`{scheme}` {_signed(shift)} at dt = {rp.fmt_value(top['dt'])} "
                     f"({way}{limit})")
    return ("Apparent critical speed at each scheme's largest dt run, u_app / u_critical - 1: "
            + "; ".join(parts) + f". The floor, the smallest |u_app / u_critical - 1| of any "
            f"scheme and dt, is {rp.fmt_value(floor)}: the measured growth rate's own bias "
            "against the linear theory (finite amplitude and horizon), shared by every scheme.")


def growth_rate_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Theory against measured growth rate per run; sign ok: both have the same sign."""
    out = pd.DataFrame({
        "scheme": rows["scheme"] if "scheme" in rows.columns else None,
        "dt": rp.floats(rows, "dt"), "u": rp.flow_speed(rows),
        "theory": rp.floats(rows, "case_growth_rate_theory"),
        "measured": rp.floats(rows, "case_growth_rate_measured"),
        "status": rows["status"] if "status" in rows.columns else None,
    }, index=rows.index)
    both = out["theory"].notna() & out["measured"].notna()
    same = pd.Series(out["theory"].to_numpy() * out["measured"].to_numpy() > 0, index=out.index)
    out["sign ok"] = same.astype(object).where(both, None)
    return out.sort_values(["scheme", "dt", "u"], kind="stable").reset_index(drop=True)


def cost_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per implicit scheme, nodes and dt: ms per step and Newton iterations per step."""
    cols = ["scheme", "nodes", "dt", "ms_per_step", "newton_per_step", "runs"]
    if rows.empty or "newton_iterations" not in rows.columns:
        return pd.DataFrame(columns=cols)
    ok = rows[(rows["status"] == "ok") & rows["newton_iterations"].notna()
              & (rows["task"] == "run")].copy()
    if ok.empty:
        return pd.DataFrame(columns=cols)
    ok["ms_per_step"] = 1e3 * rp.floats(ok, "wall_time_s") / rp.floats(ok, "steps")
    ok["newton_per_step"] = rp.floats(ok, "newton_iterations")
    out = (ok.groupby(["scheme", "nodes", "dt"])
             .agg(ms_per_step=("ms_per_step", "median"),
                  newton_per_step=("newton_per_step", "mean"),
                  runs=("ms_per_step", "size"))
             .reset_index())
    return out[cols].sort_values(["scheme", "nodes", "dt"]).reset_index(drop=True)


def first_bracket(rows: pd.DataFrame) -> pd.DataFrame:
    """The runs at ``FACTORS`` times the linear theory's critical speed (each search's first
    round), where the theory's growth rate is known to be well away from zero."""
    u, u_c = rp.flow_speed(rows), rp.floats(rows, "case_u_critical")
    keep = pd.Series(False, index=rows.index)
    for f in FACTORS:
        keep |= ((u - f * u_c).abs() <= 1e-5 * u_c.abs()).fillna(False)
    return rows[keep]


@final
class Flutter(AbstractStudy):
    name: ClassVar[str] = "flutter"
    title: ClassVar[str] = "Flutter boundary on the cantilever"
    question: ClassVar[str] = (
        "Where does each scheme put the flutter boundary, and how does it move as dt grows "
        "toward the scheme's stability limit?")
    description: ClassVar[str] = (
        "cantilever: the flow speed where each scheme's measured growth rate changes sign, "
        "per dt")
    order: ClassVar[int] = 50

    def cells(self, plan: Plan) -> list[Cell]:
        """The implicit schemes' cost per step at ``COST_NODES`` nodes, below the boundary
        at a step past the explicit limit (the searches run at the bench's 12)."""
        if plan.quick or not plan.has_case(CASE):
            return []
        u = round(COST_FACTOR * flutter_speed(COST_NODES), 6)
        params = TUBE + (("beta", FLUTTER_BETA), ("u", u))
        case = plan.case(CASE, COST_NODES, params)
        steps = int(round(HORIZON / COST_DT))
        return [Cell(CASE, s.name, nodes=COST_NODES, dt=COST_DT, steps=steps, params=params,
                     frames=FRAMES, study=self.name)
                for s in plan.take(CASE, COST_NODES, params, where=lambda s: s.name in COST_SCHEMES)
                if s.within_budget(case, steps)]

    def searches(self, plan: Plan) -> list[Search]:
        if not plan.has_case(CASE):
            return []
        nodes = 6 if plan.quick else TUBE_NODES
        u_c = flutter_speed(nodes)
        # the quick grid (a smoke test): one rung, the first round only
        dts, horizon, rounds = (DTS[:1], 0.1, 1) if plan.quick else (DTS, HORIZON, ROUNDS)
        case = plan.case(CASE, nodes, TUBE)
        out = []
        for s in plan.take(CASE, nodes, TUBE, where=lambda s: s.temporal_order <= MAX_ORDER):
            ladder = [dt for dt in dts if s.within_budget(case, int(round(horizon / dt)))]
            if s.temporal_order >= HIGH_ORDER and not plan.quick:
                ladder = [dt for dt in ladder if dt > DTS[0]]
            if s.implicit and s.family != "variational" and not plan.quick:
                # an implicit baseline's point is the steps past the explicit ones' limit
                ladder = [dt for dt in ladder if dt >= IMPLICIT_FIRST]
            if not ladder:
                continue

            def cell_at(dt, u, s=s):
                params = TUBE + (("beta", FLUTTER_BETA), ("u", u))
                return Cell(CASE, s.name, nodes=nodes, dt=dt, steps=int(round(horizon / dt)),
                            study=self.name, params=params, frames=FRAMES)

            out.append(boundary_search(cell_at, ladder, u_c, rounds))
        return out

    def blocks(self, rows, store):
        from vibench import _plotting as plots

        rows, costs = _searched(rows), rows
        app = apparent_critical_speed(rows)
        nodes = sorted({int(n) for n in rp.floats(rows, "nodes").dropna()})
        where = f"{CASE}, {', '.join(map(str, nodes))} nodes, beta = {FLUTTER_BETA}"
        title = f"{where}: apparent u_cf against dt (t = {rp.fmt_value(HORIZON)})"
        missing = app[app["u_app"].isna()]
        gone = "; ".join(f"`{r.scheme}` at dt = {rp.fmt_value(r.dt)}: {r.note}"
                         for r in missing.itertuples())
        return [
            # no scheme with an apparent speed: no chart of nothing
            *([Image(f"{CASE}-flutter-speed", title, plots.apparent_speed_chart(app, title, U_TOL))]
              if rp.has_values(app, "u_app") else []),
            Para("Apparent critical speed u_app: the flow speed where the growth rate each "
                 "scheme measures (its run projected on the linear theory's left flutter "
                 "eigenvector) changes sign, bracketed per scheme and dt to "
                 f"{rp.fmt_value(U_TOL)} of u_critical and interpolated inside the bracket; "
                 "u_critical is the linearization's own critical speed (same model, nodes "
                 "and stiffness), drawn as the line. rel_shift = u_app / u_critical - 1; "
                 "bracket is the final bracket's width over u_critical. Each scheme's "
                 "ladder stops at its first dt with a run that is not ok."
                 + (f" Without an apparent speed: {gone}." if gone else "")),
            Para(boundary_text(app)),
            Table(app),
            Para(f"Growth rates of the first bracket ({' and '.join(map(str, FACTORS))} "
                 "u_critical), theory against measured:"),
            Table(growth_rate_table(first_bracket(rows))),
            Para("Cost of the implicit schemes per step (median over the runs at that dt), "
                 "with their mean Newton iterations per step: the searches' runs at "
                 f"{', '.join(map(str, nodes))} nodes and one run at {COST_NODES} nodes "
                 f"({rp.fmt_value(COST_FACTOR)} u_critical). `diffrax-kvaerno5` at fixed steps "
                 "solves its six implicit stages through a block-tridiagonal Schur complement "
                 "(the same steps as diffrax's own dense stages, tests/test_structured.py); "
                 "`spacetime-vi-midpoint` solves one implicit step by a chord Newton."),
            Table(cost_table(costs)),
            *rp.failure_blocks(rows, "the first dt past a scheme's stability limit"),
        ]

    def summary(self, rows, store):
        return [Para("The flutter boundary each scheme reports (study `flutter`, "
                     f"{CASE}, beta = {FLUTTER_BETA}): "
                     + boundary_text(apparent_critical_speed(_searched(rows))))]


def _searched(rows: pd.DataFrame) -> pd.DataFrame:
    """The searches' runs: not the cost runs at ``COST_NODES`` nodes."""
    if rows.empty or "nodes" not in rows.columns:
        return rows
    return rows[rp.floats(rows, "nodes") != COST_NODES]
