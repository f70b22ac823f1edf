"""Study ``stability``: the seed's stretching tube started next to each equilibrium.

Both equilibrium branches ``x*(u0)`` over inflow speeds up to the saddle-node,
started ``1e-9`` off the equilibrium: the growth rate each scheme measures in
the run, against the 2x2 linearization.
"""

from __future__ import annotations

from typing import ClassVar, final

import pandas as pd

from vibench import _report as rp
from vibench._report import Image, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan
from vibench.studies._common import budget_steps

CASE = "stretch3"
SPEEDS = (0.05, 0.2)


def stability_table(df: pd.DataFrame) -> pd.DataFrame:
    """Theory against measured growth rate per equilibrium and scheme."""
    cols = {"case_u0": "u0", "case_branch": "branch", "case_x_star": "x_star",
            "case_growth_rate_theory": "growth_rate_theory", "scheme": "scheme",
            "case_growth_rate_measured": "growth_rate_measured"}
    out = df.reindex(columns=list(cols)).rename(columns=cols)
    theory = pd.to_numeric(out["growth_rate_theory"], errors="coerce")
    measured = pd.to_numeric(out["growth_rate_measured"], errors="coerce")
    # Relative to |theory|; where theory is 0 (a neutral mode) the ratio is undefined.
    out["relative difference"] = ((measured - theory).abs() / theory.abs()).where(theory != 0)
    out["branch"] = out["branch"].astype(object).where(out["branch"].notna(), None)
    return out.sort_values(["branch", "u0", "scheme"], kind="stable").reset_index(drop=True)


@final
class Equilibria(AbstractStudy):
    name: ClassVar[str] = "stability"
    title: ClassVar[str] = "Stability of the stretching tube's equilibria"
    question: ClassVar[str] = (
        "Started next to each equilibrium of the seed's three-node tube, does each scheme grow "
        "or damp the perturbation at the rate of the linear theory?")
    description: ClassVar[str] = "stretch3: measured growth rates against the 2x2 linearization"
    order: ClassVar[int] = 40

    def cells(self, plan: Plan) -> list[Cell]:
        speeds = (0.1,) if plan.quick else SPEEDS
        out = []
        case = plan.case(CASE)
        for s in plan.supporting(CASE):
            steps = budget_steps(s, case, 500 if plan.quick else case.default_steps)
            for u0 in speeds:
                for branch in (0, 1):
                    out.append(Cell(CASE, s.name, steps=steps, study=self.name,
                                    params=(("branch", branch), ("perturb", 1e-9), ("u0", u0))))
        return out

    def blocks(self, rows, store):
        from vibench import _plotting as plots

        return [Image(f"{CASE}-equilibria", f"{CASE}: equilibria and growth rates",
                      plots.equilibria_chart(rows, f"{CASE}: equilibria")),
                Table(stability_table(rows)), *rp.failure_blocks(rows)]
