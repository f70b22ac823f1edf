"""Study ``dt-limit``: the largest stable time step per scheme, by bisection.

Each scheme's search doubles dt from 1e-4 until a try is unstable, then
bisects geometrically to a factor 2^(1/4); a try is stable when ``STEPS``
steps of the cantilever (``TUBE`` setup, half its critical speed) stay finite
and below the runner's blow-up bound.  Every try is a stored row with its
status; the searches of all schemes run side by side.  A scheme whose declared
step budget is below the search's steps in all is left out.
"""

from __future__ import annotations

from typing import ClassVar, final

import pandas as pd

from vibench import _report as rp
from vibench._report import Image, Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan
from vibench.studies._common import TUBE, TUBE_NODES, flutter_speed
from vibench.studies.flutter import FRAMES

CASE = "cantilever-flutter"
STEPS, TRIES, START = 400, 10, 1e-4
#: the bisection stops when the bracket is this narrow (a ratio)
RESOLUTION = 2 ** 0.25
NODES = (TUBE_NODES,)
#: the quick grid: the flutter study's nodes (the same executables)
QUICK_NODES = (6,)


def largest_stable_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Largest stable dt per scheme (rows) and node count (columns ``N=<nodes>``)."""
    from vibench._plotting import largest_stable_dt

    best = largest_stable_dt(rows)
    if best.empty:
        return pd.DataFrame(columns=["scheme"])
    wide = best.pivot(index="scheme", columns="nodes", values="dt")
    wide.columns = [f"N={rp.fmt_value(n)}" for n in wide.columns]
    return wide.reset_index()


def bisect(cell_at, tries: int = TRIES, start: float = START):
    """The search: ``cell_at(dt) -> Cell``; yields one try at a time, receives its row."""
    lo = hi = None
    dt = start
    for _ in range(tries):
        (row,) = yield [cell_at(dt)]
        if row.get("status") == "ok":
            lo = dt
        else:
            hi = dt
        if hi is None:
            dt *= 2.0
        elif lo is None:
            dt *= 0.5
        elif hi / lo > RESOLUTION * 1.0001:
            dt = (lo * hi) ** 0.5
        else:
            return


@final
class DtLimit(AbstractStudy):
    name: ClassVar[str] = "dt-limit"
    title: ClassVar[str] = "Largest stable time step"
    question: ClassVar[str] = (
        "How large a step does each scheme take on the cantilever before its run blows up?")
    description: ClassVar[str] = "cantilever: largest stable dt per scheme, by bisection"
    order: ClassVar[int] = 60

    def searches(self, plan: Plan):
        if not plan.has_case(CASE):
            return []
        u = round(0.5 * flutter_speed(TUBE_NODES), 6)
        params = TUBE + (("u", u),)
        tries = 2 if plan.quick else TRIES
        out = []
        for nodes in QUICK_NODES if plan.quick else NODES:
            case = plan.case(CASE, nodes, params)
            for s in plan.take(CASE, nodes, params):
                if not s.within_budget(case, STEPS * tries):
                    continue

                def cell_at(dt, s=s, nodes=nodes):
                    return Cell(CASE, s.name, nodes=nodes, dt=dt, steps=STEPS, frames=FRAMES,
                                params=params, study=self.name)

                out.append(bisect(cell_at, tries))
        return out

    def blocks(self, rows, store):
        from vibench import _plotting as plots

        return [
            Image(f"{CASE}-dt-limit", f"{CASE}: dt-stability map",
                  plots.dt_limit_chart(rows, f"{CASE}: dt-stability map")),
            Para(f"Largest stable dt found by bisection ({STEPS} steps per try, to a factor "
                 f"{RESOLUTION:.3f}), per scheme and number of nodes (unstable and failed tries "
                 "are part of the bisection, shown hollow above)."),
            Table(largest_stable_table(rows)),
        ]
