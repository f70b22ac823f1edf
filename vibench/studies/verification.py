"""Study ``verification``: every reference value of the tubes against the model's limit.

Each cell runs the linear theory of one case over a node ladder (17, 33, 65, 129
nodes: ``vibench._stability.node_ladder``) and a regularization ladder (``EA``,
``GA`` times and ``rhoI`` divided by 1, 4, 16: toward the inextensible,
shear-rigid limit that the classical equation describes), and extrapolates each
value by Richardson (``vibench._extrapolate``: the observed orders and the error
rule are stated there).  The table sets each limit, with its error estimate,
against the reference of docs/physics.md, sec. 8 and says whether the reference lies
within the error bar (plus the reference's own rounding).  The hanging hose
(``garden-hose-3d``, 9, 17, 33 nodes, stiffness from its ``EA = GA = 1e4``,
``rhoI = 1e-4``) is set against the independent Galerkin solution of
Paidoussis' hanging-pipe equation (``vibench._hanging``), whose own
mode-count error stands as the reference's rounding.  References are checks:
nothing is fitted to them.
"""

from __future__ import annotations

import json
import math
from typing import ClassVar, final

import pandas as pd

from vibench import _references as refs
from vibench import _report as rp
from vibench._report import Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan

FINEST = 129
QUICK_FINEST = 33
#: the hanging hose (``garden-hose-3d``): an SE(3) linearization compiles once per node
#: count (about 13 s cold), so its ladder is 9, 17, 33 nodes
HOSE_FINEST = 33
#: the hanging hose's setup in the bench, the case's own gravity and mass ratio (the
#: tests check gamma = 100, beta = 0.5; ``vibench stability --extrapolate`` runs any)
HANGING = (("beta", 0.2), ("gravity", 10.0), ("u", 0.0))
BETAS = (0.0, 0.1, 0.2, 0.5, 0.8)
#: the mass ratio whose row also carries the cantilever's frequencies at u = 0
FREQUENCY_BETA = 0.2


def _setups() -> list[tuple[str, tuple]]:
    out = [("cantilever-flutter", (("beta", b), ("u", 0.0))) for b in BETAS]
    out += [("supported-pipe", (("ends", e), ("u", 0.0))) for e in refs.DIVERGENCE]
    return out


def _checks(case: str, params: dict) -> list[tuple[str, str, float, float, str]]:
    """``(what, quantity, reference, its rounding, source)`` for one cell's setup."""
    if case == "garden-hose-3d":
        from vibench._hanging import limit

        beta, gamma = float(params["beta"]), float(params["gravity"])
        theory = limit(beta, gamma)
        what = f"hanging hose, gamma = {gamma:g}, beta = {beta:g}"
        source = ("Paidoussis' hanging-pipe equation, Galerkin on 12-24 clamped-free beam "
                  "modes (vibench/_hanging.py), its mode-count error as the rounding")
        return [(what, q, theory[q]["value"], theory[q]["error"], source)
                for q in ("u_critical", "omega_critical")]
    if case == "cantilever-flutter":
        beta = float(params["beta"])
        ref = refs.cantilever_flutter()
        hit = ref[(ref["beta"] - beta).abs() < 1e-12]
        out = []
        for _, r in hit.iterrows():
            out += [(f"cantilever flutter, beta = {beta:g}", "u_critical", r["u_cf"],
                     refs.half_unit(r["u_cf"], source=r["source"]), r["source"]),
                    (f"cantilever flutter, beta = {beta:g}", "omega_critical", r["omega_cf"],
                     refs.half_unit(r["omega_cf"], source=r["source"]), r["source"])]
        if abs(beta - FREQUENCY_BETA) < 1e-12:
            out += [(f"cantilever, u = 0, mode {i + 1}", f"frequency_{i + 1}", w, 5e-9,
                     "Thomson, App. D (lambda L = 1.8751, 4.6941, 7.8548)")
                    for i, w in enumerate(refs.CANTILEVER_OMEGA_U0)]
        return out
    ends = params["ends"]
    out = [(f"{ends} pipe divergence", "u_critical", refs.DIVERGENCE[ends], 0.0,
            "Paidoussis & Issid 1974 (pi, 2 pi; independent of beta)")]
    if ends == "pinned-pinned":
        out += [(f"pinned-pinned, u = 0, mode {i + 1}", f"frequency_{i + 1}", w, 0.0,
                 "(n pi)^2") for i, w in enumerate(refs.PINNED_OMEGA_U0)]
    return out


def _digits(v) -> str:
    """A value to the digits the verification is about (not the report's three)."""
    return "" if v is None or not math.isfinite(v) else f"{v:.10g}"


def verification_table(rows: pd.DataFrame) -> pd.DataFrame:
    """One line per reference value: the limit, its error estimate, the difference.

    ``rel. difference = (limit - reference) / reference``; ``within`` is
    ``|limit - reference| <= error + the reference's rounding``.
    """
    out = []
    for _, row in rows.iterrows():
        if row.get("task") != "extrapolate":
            continue
        params = json.loads(row["params"]) if isinstance(row["params"], str) else row["params"]
        for what, qty, ref, rounding, source in _checks(row["case"], params):
            value, err = row.get(f"case_{qty}"), row.get(f"case_{qty}_error")
            ok = row.get("status") == "ok" and value is not None and math.isfinite(value)
            diff = value - ref if ok else math.nan
            out.append({
                "value": what, "reference": _digits(ref), "limit": _digits(value) if ok else "",
                "error estimate": err if ok else math.nan,
                "rel. difference": diff / ref if ok else math.nan,
                "rel. error estimate": err / abs(ref) if ok and err is not None else math.nan,
                "within": bool(ok and err is not None and abs(diff) <= err + rounding),
                "order in nodes": row.get(f"case_{qty}_order_nodes"),
                "order in stiffness": row.get(f"case_{qty}_order_stiffness"),
                "finest rung": _digits(row.get(f"case_{qty}_finest")), "source": source})
    return pd.DataFrame(out)


@final
class Verification(AbstractStudy):
    name: ClassVar[str] = "verification"
    title: ClassVar[str] = "Verification: the model's limits against the published values"
    question: ClassVar[str] = (
        "Extrapolated in nodes and toward the inextensible limit, does the model reproduce "
        "every published critical speed and frequency of the planar pipe, and to how many "
        "digits?")
    description: ClassVar[str] = ("planar tubes: Richardson limits in nodes and stiffness "
                                  "against the references, with error estimates")
    order: ClassVar[int] = 11

    def cells(self, plan: Plan) -> list[Cell]:
        finest = QUICK_FINEST if plan.quick else FINEST
        out = [Cell(case, None, nodes=finest, params=params, task="extrapolate",
                    study=self.name) for case, params in _setups() if plan.has_case(case)]
        # the quick grid (the test session's gate) leaves the SE(3) ladder to the tests
        if not plan.quick and plan.has_case("garden-hose-3d"):
            out.append(Cell("garden-hose-3d", None, nodes=HOSE_FINEST, params=HANGING,
                            task="extrapolate", study=self.name))
        return out

    def blocks(self, rows, store):
        table = verification_table(rows)
        if table.empty:
            return [*rp.failure_blocks(rows)]
        planar = rows[rows["case"] != "garden-hose-3d"]
        ladder = "17, 33, 65, 129" if (rp.floats(planar, "nodes") == FINEST).all() else (
            ", ".join(str(int(n)) for n in sorted(set(rp.floats(planar, "nodes")))) + " (finest)")
        held = int(table["within"].sum())
        worst = table["rel. difference"].abs().max()
        text = (f"Richardson limits over nodes {ladder} and stiffness factors 1, 4, 16 "
                f"(EA, GA times, rhoI divided by the factor, from the cases' EA = GA = 1e5, "
                f"rhoI = 1e-5): {held} of {len(table)} references within the error estimate "
                f"(plus their own rounding); the largest relative difference is {worst:.2g}. "
                "The hanging hose: nodes 9, 17, 33 from its EA = GA = 1e4, rhoI = 1e-4, "
                "against the Galerkin solution of the hanging-pipe equation. "
                "Error rule (vibench/_extrapolate.py): the change of the limit when the "
                "finest node count is added, plus the stiffness extrapolation's (with three "
                "stiffnesses, the size of its correction). `vibench stability --extrapolate` "
                "adds a fourth stiffness, 64, and its error estimates are tighter.")
        return [Para(text), Table(table), *rp.failure_blocks(rows)]

    def summary(self, rows, store):
        table = verification_table(rows)
        if table.empty:
            return []
        held = int(table["within"].sum())
        rel = table["rel. difference"].abs()
        return [Para(
            f"Verification (study `verification`): {held} of {len(table)} reference values "
            "(the planar pipe's published flutter speeds and frequencies, divergence and "
            "frequencies at u = 0; the hanging hose's Galerkin solution) "
            "lie within the error estimate of the model's Richardson limit in nodes and "
            f"stiffness; relative differences from {rel.min():.1g} to {rel.max():.2g}.")]
