"""Study ``critical-speed``: the cantilever's flutter boundary u_cf(beta) from its linear theory.

Each cell linearizes the planar cantilever at one mass ratio (the cases'
verification stiffness, ``NODES`` nodes) and finds the first flow speed at
which an eigenvalue crosses into the right half-plane; the report sets the
curve against the published values of Gregory & Paidoussis (1966), read from
``vibench._references`` (a copy of the shared reference file).  References are
checks: nothing here is fitted to them.
"""

from __future__ import annotations

import math
from typing import ClassVar, final

import pandas as pd

from vibench import _report as rp
from vibench._report import Image, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan

CASE = "cantilever-flutter"
BETAS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
NODES = 32
BETA_MATCH = 1e-9  # a computed beta stands for a reference beta within this distance


def curve(rows: pd.DataFrame) -> pd.DataFrame:
    """The computed u_cf(beta): one row per stability cell."""
    beta = pd.Series([rp.param(p, "beta") for p in rows.get("params", [None] * len(rows))],
                     index=rows.index, dtype=float)
    return pd.DataFrame({"beta": beta, "nodes": rp.floats(rows, "nodes"),
                         "u_critical": rp.floats(rows, "case_u_critical"),
                         "omega_critical": rp.floats(rows, "case_omega_critical"),
                         "kind": rows.get("case_kind", pd.Series(None, index=rows.index))}
                        ).sort_values(["nodes", "beta"], kind="stable").reset_index(drop=True)


def _at_beta(curve: pd.DataFrame, beta: float) -> pd.Series | None:
    """The computed row at ``beta`` (nearest, within BETA_MATCH), else None."""
    if curve.empty or not math.isfinite(beta):
        return None
    dist = (curve["beta"] - beta).abs()
    return curve.loc[dist.idxmin()] if dist.min() <= BETA_MATCH else None


def critical_speed_table(computed: pd.DataFrame, reference: pd.DataFrame) -> pd.DataFrame:
    """Reference u_cf and omega_cf against the computed values, per reference beta and nodes.

    Computed values are taken at the nearest beta of ``stability.csv`` when it matches
    within BETA_MATCH, else left blank; rel. error = (computed - reference) / reference.
    """
    curve = pd.DataFrame({"beta": rp.floats(computed, "beta"),
                          "nodes": rp.floats(computed, "nodes"),
                          "u": rp.floats(computed, "u_critical"),
                          "w": rp.floats(computed, "omega_critical"),
                          "kind": computed.get("kind", pd.Series(None, index=computed.index))})
    curve = curve[curve["beta"].notna()]
    groups = list(curve.groupby("nodes", sort=True, dropna=False)) or [(math.nan, curve)]
    out = []
    for _, ref in reference.iterrows():
        beta, u_ref, w_ref = (rp.param(ref.to_dict(), k) for k in ("beta", "u_cf", "omega_cf"))
        for nodes, g in groups:
            hit = _at_beta(g, beta)
            u, w = (math.nan, math.nan) if hit is None else (hit["u"], hit["w"])
            out.append({"beta": beta, "nodes": nodes,
                        "kind": None if hit is None else hit["kind"],
                        "u_cf reference": u_ref, "u_cf computed": u,
                        "u_cf rel. error": rp.rel_error(u, u_ref), "omega_cf reference": w_ref,
                        "omega_cf computed": w, "omega_cf rel. error": rp.rel_error(w, w_ref),
                        "source": ref.get("source")})
    return pd.DataFrame(out)


@final
class CriticalSpeed(AbstractStudy):
    name: ClassVar[str] = "critical-speed"
    title: ClassVar[str] = "Critical flow speed against mass ratio"
    question: ClassVar[str] = (
        "Does the model's linear theory put the cantilever's flutter boundary u_cf(beta) "
        "where the classical theory does?")
    description: ClassVar[str] = "cantilever: u_cf(beta) of the linear theory against references"
    order: ClassVar[int] = 10

    def cells(self, plan: Plan) -> list[Cell]:
        if not plan.has_case(CASE):
            return []
        nodes, betas = (6, (0.2,)) if plan.quick else (NODES, BETAS)
        return [Cell(CASE, None, nodes=nodes, params=(("beta", b),), task="stability",
                     study=self.name) for b in betas]

    def blocks(self, rows, store):
        from vibench import _plotting as plots
        from vibench._references import cantilever_flutter

        computed = curve(rows)
        reference = cantilever_flutter()
        return [
            Image("critical-speed-beta", "critical flow speed u_cf(beta)",
                  plots.critical_speed_chart(computed, reference,
                                             f"{CASE}: u_cf(beta)")),
            Table(critical_speed_table(computed, reference)),
            *rp.failure_blocks(rows),
        ]
