"""Study ``convergence``: error against the time step, and against cost, on the free rod.

A ladder of fixed steps for every scheme (up to its declared step budget) and,
for the adaptive baselines, a ladder of tolerances, each run against a Dopri8
reference at rtol = atol = 1e-12: the work-precision and order charts.  The
tolerance ladder is a search: it stops where the next rung would take more
steps than ``ADAPTIVE_STEPS`` (or the scheme's budget), predicted from the last
rung by the scheme's declared order (steps ~ tol^(-1 / (p + 1))), so a
low-order pair is not run to a million steps.
"""

from __future__ import annotations

from typing import ClassVar, final

import pandas as pd

from vibench import _report as rp
from vibench._report import Heading, Image, Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan
from vibench.studies._common import quick_rod

CONVERGENCE_COLUMNS = [
    "scheme", "nodes", "dt", "rtol", "status", "error_vs_reference", "wall_time_s", "num_steps",
]
CASE = "free-rod-2d"
NODES, HORIZON = 32, 0.5
LADDER = (500, 1000, 2000, 4000, 8000)
TOLERANCES = (1e-4, 1e-6, 1e-8, 1e-10)
#: the study reads the final state only: every rung shares one executable per scheme
FRAMES = 2
#: the most steps the tolerance search predicts for a rung before it stops
ADAPTIVE_STEPS = 20_000


def order_table(df: pd.DataFrame) -> pd.DataFrame:
    """Declared and observed order per scheme (ok, fixed-step rows), the observed order over
    the asymptotic window (``vibench._metrics.windowed_order``)."""
    from vibench._metrics import windowed_order
    from vibench._plotting import convergence_points

    pts = convergence_points(df)
    out = []
    for s, g in pts.groupby("scheme", sort=True):
        order, used = windowed_order(g["dt"], g["error_vs_reference"])
        out.append({"scheme": s, "declared order": g["temporal_order"].iloc[0],
                    "observed order": order, "rungs in window": used, "rungs": len(g)})
    return pd.DataFrame(out, columns=["scheme", "declared order", "observed order",
                                      "rungs in window", "rungs"])


@final
class Convergence(AbstractStudy):
    name: ClassVar[str] = "convergence"
    title: ClassVar[str] = "Convergence and cost on the free rod"
    question: ClassVar[str] = (
        "Does each scheme converge at its declared order, and what does an error level cost?")
    description: ClassVar[str] = "free rod: error against dt and tolerance, observed order"
    order: ClassVar[int] = 30
    timing: ClassVar[bool] = True

    def _setup(self, plan: Plan):
        """``(nodes, horizon, ladder, tolerances, frames)``."""
        if plan.quick:
            nodes, frames = quick_rod()
            return nodes, 0.05, LADDER[:2], (1e-4, 1e-8), frames
        return NODES, HORIZON, LADDER, TOLERANCES, FRAMES

    def cells(self, plan: Plan) -> list[Cell]:
        nodes, horizon, ladder, _, frames = self._setup(plan)
        repeats = 1 if plan.quick else 2
        return [Cell(CASE, s.name, nodes=nodes, dt=horizon / k, steps=k, reference=True,
                     repeats=repeats, study=self.name, frames=frames)
                for s in plan.supporting(CASE, nodes) for k in ladder
                if s.within_budget(plan.case(CASE, nodes), k)]

    def searches(self, plan: Plan):
        nodes, horizon, _, tols, frames = self._setup(plan)
        case = plan.case(CASE, nodes)
        return [self._tolerances(s, case, horizon, tols, 1 if plan.quick else 2, frames)
                for s in plan.supporting(CASE, nodes, where=lambda s: s.adaptive)]

    def _tolerances(self, scheme, case, horizon, tols, repeats, frames):
        nodes = case.nodes
        cap = min(ADAPTIVE_STEPS, scheme.step_budget(case, adaptive=True) or ADAPTIVE_STEPS)
        for k, tol in enumerate(tols):
            (row,) = yield [Cell(CASE, scheme.name, nodes=nodes, dt=horizon / 500, steps=500,
                                 rtol=tol, atol=tol, reference=True, repeats=repeats,
                                 study=self.name, frames=frames, max_steps=2 * cap)]
            taken = row.get("num_steps")
            if row.get("status") != "ok" or not taken or k + 1 == len(tols):
                return
            predicted = taken * (tol / tols[k + 1]) ** (1.0 / (scheme.temporal_order + 1))
            if predicted > cap:
                return

    def blocks(self, rows, store):
        from vibench import _plotting as plots

        nodes, horizon = rp.unique_text(rows, "nodes"), rp.unique_text(rows, "t_final")
        setup = f"{nodes} nodes, t = {horizon}, against Dopri8 (rtol = atol = 1e-12)"
        return [
            Heading(f"`{CASE}`", 3),
            Table(rp.present(rows, CONVERGENCE_COLUMNS)),
            Image(f"{CASE}-work-precision", f"{CASE}, {setup}: work-precision",
                  plots.work_precision(rows, f"{CASE}: work-precision\n{setup}")),
            *([Image(f"{CASE}-order", f"{CASE}, {setup}: error against time step",
                     plots.order_chart(rows, f"{CASE}: observed order\n{setup}"))]
              if not plots.convergence_points(rows).empty else []),  # no fixed-step run ok
            Para("Observed order: least-squares slope of log error against log dt over "
                 "the asymptotic window, the four finest successful fixed-step rungs whose "
                 "error lies in [1e-10, 1e-2] (clear of the reference's accuracy and of "
                 "round-off; the conformance suite's rule). The tolerance ladder of an adaptive "
                 f"scheme stops where its next rung would take more than {ADAPTIVE_STEPS} "
                 "steps (predicted from its declared order) or its declared step budget."),
            Table(order_table(rows)),
            *rp.failure_blocks(rows),
        ]
