"""Study ``flutter``: the cantilever either side of its critical speed, per scheme and dt.

The planar cantilever (``TUBE`` setup, beta = 0.2) at 0.9 and 1.1 times the
critical speed of its own linearization: the growth rate each scheme measures
(the run projected on the theory's left eigenvector) and the apparent
critical speed it reports at each dt.  Schemes of declared order 4 and above
run the finer step only: their growth-rate error is far below the
second-order schemes' at both.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, final

import pandas as pd

from vibench import _report as rp
from vibench._report import Image, Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan
from vibench.studies._common import FLUTTER_BETA, TUBE, TUBE_NODES, flutter_speed

CASE = "cantilever-flutter"
APPARENT_COLUMNS = ["scheme", "dt", "u_app", "u_critical", "rel_shift", "sign_ok", "note"]
DTS = (1e-4, 2.5e-4)
HORIZON = 1.0
FACTORS = (0.9, 1.1)
#: declared order from which one step suffices (the growth-rate error is negligible)
HIGH_ORDER = 4
#: saved frames: the growth rate is a least-squares fit over them; the dt-limit and
#: long-time studies save as many, so that their cantilever runs share one executable
FRAMES = 201


def _status(value: Any) -> str:
    return value if isinstance(value, str) else "no status"


def _crossing(scheme: str, dt: float, g: pd.DataFrame) -> dict:
    """The apparent critical speed of one (scheme, dt) from its lowest and highest u."""
    crit = g["u_critical"].dropna()
    row = {"scheme": scheme, "dt": dt, "u_app": math.nan,
           "u_critical": crit.iloc[0] if len(crit) else math.nan, "rel_shift": math.nan,
           "sign_ok": None, "note": ""}
    g = g.sort_values("u", kind="stable")
    bad = [f"u={rp.fmt_value(u)}: {_status(st)}" for u, st in zip(g["u"], g["status"], strict=True)
           if st != "ok"]
    if bad:
        return row | {"note": "; ".join(bad)}
    g = g[g["u"].notna()]
    if g["u"].nunique() < 2:
        return row | {"note": "needs runs at two flow speeds"}
    lo, hi = g.iloc[0], g.iloc[-1]
    (u1, s1), (u2, s2) = (lo["u"], lo["s"]), (hi["u"], hi["s"])
    if not (math.isfinite(s1) and math.isfinite(s2)):
        return row | {"note": "growth rate not measured"}
    row["sign_ok"] = bool(s1 < 0 < s2)
    if s1 == s2:
        return row | {"note": "equal growth rates"}
    th1, th2, u_c = lo.get("th", math.nan), hi.get("th", math.nan), row["u_critical"]
    if all(math.isfinite(x) for x in (th1, th2, u_c)) and th1 != th2:
        # the scheme's growth-rate error at u_c moves the crossing by -error / slope
        # (first order; the theory's own curvature in u cancels)
        error = (s1 - th1) + ((s2 - th2) - (s1 - th1)) * (u_c - u1) / (u2 - u1)
        row["u_app"] = u_c - error * (u2 - u1) / (th2 - th1)
    else:
        row["u_app"] = u1 - s1 * (u2 - u1) / (s2 - s1)
    if math.isfinite(row["u_critical"]) and row["u_critical"] != 0:
        row["rel_shift"] = row["u_app"] / row["u_critical"] - 1
    return row


def apparent_critical_speed(rows: pd.DataFrame) -> pd.DataFrame:
    """Apparent critical speed per (scheme, dt): the zero in u of the measured growth rate.

    With the theory's growth rates at both speeds (``case_growth_rate_theory``): the
    crossing ``u_critical`` moved by the scheme's growth-rate error, interpolated to
    ``u_critical``, over the theory's slope in u.  Without them: linear interpolation
    between the lowest (u1) and highest (u2) flow speed run with that scheme and dt,
    ``u_app = u1 - s1 (u2 - u1) / (s2 - s1)`` (which also carries the curvature of
    the growth rate in u).  ``rel_shift`` is
    ``u_app / u_critical - 1`` against the linear theory, ``sign_ok`` whether the
    measured growth is negative at u1 and positive at u2.  A pair with a run that is
    not ok keeps its row, with u_app NaN and the status in ``note``.
    """
    if rows.empty or "scheme" not in rows.columns:
        return pd.DataFrame(columns=APPARENT_COLUMNS)
    pts = pd.DataFrame({
        "scheme": rows["scheme"].astype(str), "dt": rp.floats(rows, "dt"), "u": rp.flow_speed(rows),
        "s": rp.floats(rows, "case_growth_rate_measured"),
        "th": rp.floats(rows, "case_growth_rate_theory"),
        "u_critical": rp.floats(rows, "case_u_critical"),
        "status": rows["status"] if "status" in rows.columns else None,
    }, index=rows.index)
    out = [_crossing(scheme, dt, g)
           for (scheme, dt), g in pts.groupby(["scheme", "dt"], sort=True, dropna=False)]
    return pd.DataFrame(out, columns=APPARENT_COLUMNS)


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


@final
class Flutter(AbstractStudy):
    name: ClassVar[str] = "flutter"
    title: ClassVar[str] = "Flutter onset on the cantilever"
    question: ClassVar[str] = (
        "Just below and just above the critical flow speed, does each scheme damp and grow "
        "the flutter mode at the linear theory's rate, and where does it put the boundary?")
    description: ClassVar[str] = "cantilever at 0.9 and 1.1 u_cf: growth rates, apparent u_cf"
    order: ClassVar[int] = 50

    def cells(self, plan: Plan) -> list[Cell]:
        nodes = 6 if plan.quick else TUBE_NODES
        if not plan.has_case(CASE):
            return []
        u_c = flutter_speed(nodes)
        dts, horizon = (DTS[:1], 0.1) if plan.quick else (DTS, HORIZON)
        case = plan.case(CASE, nodes, TUBE)
        out = []
        for s in plan.take(CASE, nodes, TUBE):
            for dt in dts[:1] if s.temporal_order >= HIGH_ORDER else dts:
                steps = int(round(horizon / dt))
                if not s.within_budget(case, steps):
                    continue
                for factor in FACTORS:
                    params = TUBE + (("beta", FLUTTER_BETA), ("u", round(factor * u_c, 6)))
                    out.append(Cell(CASE, s.name, nodes=nodes, dt=dt, steps=steps,
                                    study=self.name, params=params, frames=FRAMES))
        return out

    def blocks(self, rows, store):
        from vibench import _plotting as plots

        app = apparent_critical_speed(rows)
        return [
            Image(f"{CASE}-flutter-speed", f"{CASE}: apparent u_cf against dt",
                  plots.apparent_speed_chart(app, f"{CASE}: apparent u_cf vs dt")),
            Para("Apparent critical speed: the linear theory's u_critical moved by the "
                 "scheme's growth-rate error (measured minus theory, interpolated to "
                 "u_critical between the runs at 0.9 and 1.1 u_critical) over the theory's "
                 "slope d(growth)/du; rel_shift = u_app / u_critical - 1 (charted as its "
                 "magnitude); sign_ok: decay below and growth above."),
            Table(app),
            Table(growth_rate_table(rows)),
            *rp.failure_blocks(rows),
        ]
