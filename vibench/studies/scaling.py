"""Study ``scaling``: wall time per step against the number of nodes (a timing study).

The free rod at a step stable for every explicit scheme up to the largest node
count, compile excluded, one cell at a time with the machine to itself.  A
scheme runs up to its declared node budget (the implicit baseline's dense
Newton is O(n^3)) and step budget.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, final

import pandas as pd

from vibench import _report as rp
from vibench._report import Heading, Image, Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan
from vibench.studies._common import budget_steps, quick_rod

CASE = "free-rod-2d"
NODES = (32, 128, 512)
DT, STEPS = 1e-5, 1000
#: the table's cost ratios are to this scheme's time per step at this node count
SCALING_REF_SCHEME, SCALING_REF_NODES = "diffrax-tsit5", 128
SCALING_NOTE = (
    "Compile time is excluded from the per-step times (its mean is the last column), and "
    "all times come from one run of the bench on one machine (see Provenance), so they "
    "compare schemes with one another, not with other machines."
)


def scaling_table(rows: pd.DataFrame, ref_scheme: str = SCALING_REF_SCHEME,
                  ref_nodes: int = SCALING_REF_NODES) -> pd.DataFrame:
    """Cost per step against nodes, one row per scheme (study ``scaling``).

    Columns ``N=<nodes>``: wall time per step in microseconds (``wall_time_s`` over
    ``num_steps``, else ``steps``; ok rows, the fastest of repeated rows); ``slope``:
    least-squares slope of log time against log N over the node counts the scheme
    ran; the ratio of its time at ``ref_nodes`` to ``ref_scheme``'s; ns per
    node-step at its largest N; mean Newton iterations and Jacobian updates per step
    (implicit schemes) and mean compile time.
    """
    from vibench._plotting import ls_slope, scaling_points

    pts = scaling_points(rows)
    best = pts.groupby(["scheme", "nodes"], sort=True)["per_step"].min()
    nodes = sorted(pts["nodes"].unique())
    ref = best.get((ref_scheme, float(ref_nodes)), math.nan)
    ratio_col = f"vs {ref_scheme} at N={ref_nodes}"
    ok = rows["status"].astype(object).eq("ok") if "status" in rows.columns else \
        pd.Series(False, index=rows.index)
    schemes = sorted(str(x) for x in rows["scheme"].dropna().unique()) \
        if "scheme" in rows.columns else []
    out = []
    for scheme in schemes:
        mine = rows["scheme"].astype(object).eq(scheme)
        b = best[scheme] if scheme in best.index.get_level_values(0) else pd.Series(dtype=float)
        row: dict[str, Any] = {"scheme": scheme}
        row |= {f"N={rp.fmt_value(n)}": b.get(n, math.nan) * 1e6 for n in nodes}
        row["slope"] = ls_slope(b.index, b.to_numpy()) if len(b) else math.nan
        row[ratio_col] = b.get(float(ref_nodes), math.nan) / ref if ref > 0 else math.nan
        n_max = b.index.max() if len(b) else math.nan
        row["largest N"] = n_max
        row["ns/node-step at largest N"] = b[n_max] / n_max * 1e9 if len(b) else math.nan
        row["Newton its/step"] = rp.floats(rows[mine & ok], "newton_iterations").mean()
        row["Jacobian updates/step"] = rp.floats(rows[mine & ok], "jacobian_updates").mean()
        row["compile (mean) [s]"] = rp.floats(rows[mine], "compile_time_s").mean()
        out.append(row)
    cols = (["scheme"] + [f"N={rp.fmt_value(n)}" for n in nodes]
            + ["slope", ratio_col, "largest N", "ns/node-step at largest N", "Newton its/step",
               "Jacobian updates/step", "compile (mean) [s]"])
    return pd.DataFrame(out, columns=cols)


def scaling_blocks(case: str, rows: pd.DataFrame) -> list:
    """Study `scaling`: wall time per step against the number of nodes, per scheme."""
    from vibench import _plotting as plots

    blocks: list = [Heading(f"`{case}`", 3)]
    if plots.scaling_points(rows).empty:
        return blocks + [Para("No successful runs with a wall time.")]
    dt, steps = rp.unique_text(rows, "dt"), rp.unique_text(rows, "steps")
    setup = ", ".join(x for x in (dt and f"dt = {dt}", steps and f"{steps} steps") if x)
    table = scaling_table(rows)
    ratio_col = f"vs {SCALING_REF_SCHEME} at N={SCALING_REF_NODES}"
    return blocks + [
        Image(f"{rp.slug(case)}-scaling", f"{case}: wall time per step against nodes",
              plots.scaling_chart(rows, f"{case}: cost per step"
                                  + (f" ({setup})" if setup else ""))),
        Para("Wall time per step (`wall_time_s / num_steps`) in microseconds"
             + (f" ({setup})" if setup else "") + "; `slope`: least-squares slope of log time "
             "against log N between the smallest and largest N the scheme ran (1: linear in "
             f"N); `{ratio_col}`: ratio of per-step times in the same run; ns/node-step: the "
             "time per step over N at the scheme's largest N; Newton iterations and Jacobian "
             "updates (evaluations + factorizations): means per step, implicit schemes only."),
        Table(table),
        Para(SCALING_NOTE),
    ]


@final
class Scaling(AbstractStudy):
    name: ClassVar[str] = "scaling"
    title: ClassVar[str] = "Cost per step against nodes"
    question: ClassVar[str] = (
        "How does the cost of one step grow with the number of nodes, scheme by scheme?")
    description: ClassVar[str] = "free rod: wall time per step at 32 to 512 nodes (timing)"
    order: ClassVar[int] = 80
    timing: ClassVar[bool] = True

    def cells(self, plan: Plan) -> list[Cell]:
        if plan.quick:  # the convergence study's rod (the same executables)
            rod, frames = quick_rod()
            nodes = (rod,)
        else:
            nodes, frames = NODES, 2
        steps = 100 if plan.quick else STEPS
        out = []
        for n in nodes:
            case = plan.case(CASE, n) if plan.has_case(CASE) else None
            for s in plan.supporting(CASE, n):
                k = budget_steps(s, case, steps)
                if s.within_budget(case, k):
                    out.append(Cell(CASE, s.name, nodes=n, dt=DT, steps=k, frames=frames,
                                    study=self.name))
        return out

    def blocks(self, rows, store):
        return scaling_blocks(CASE, rows)[1:]
