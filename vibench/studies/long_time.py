"""Study ``long-time``: energy and configuration error against wall time over long runs.

A timing study (one cell at a time, the machine to itself).  The stiff free rod
(EA/EI = GA/EI = 1e4, unstretched start) at 64 nodes over 10 periods of its
lowest free-free bending mode (and on the full grid, ``vibench bench --full``,
at 16 nodes over 100 periods and at 256 nodes over the same ten), and the
cantilever below flutter (0.8 u_cf, ``TUBE`` setup) over three periods of its
slow mode, each run against a Dopri8 reference.  Every scheme that runs a case
enters: the fixed-step ones over the ladder ``STIFF_DTS`` or ``CANTILEVER_DTS``
(rungs past a scheme's stability limit are rows that say so), the adaptive ones
down the tolerance ladder ``TOLERANCES`` (a search; each run takes at most
``ADAPTIVE_FACTOR`` times the steps of the finest fixed rung); both stop at the
scheme's declared step budget.  Of the adaptive schemes of one family, order and
implicitness the default grid takes the family's representative
(``one_per_kind``: Tsit5, not Dopri5, for the explicit 5(4) pairs); the full
grid takes them all.
"""

from __future__ import annotations

import math
from typing import ClassVar, final

import pandas as pd

from vibench import _report as rp
from vibench import _verdict as verdict
from vibench._report import Heading, Image, Para, Table
from vibench._runner import Cell, choose_frames
from vibench._study import AbstractStudy, Plan
from vibench.studies._common import TUBE, TUBE_NODES, flutter_speed, quick_rod

#: the lowest free-free bending mode of the unit beam: omega = x1^2 with x1 the first
#: positive root of cos(x) cosh(x) = 1 (EI = rhoA = L = 1)
LOWEST_PERIOD = 2 * math.pi / 4.730040744862704**2
#: the stiff rod: over 100 periods of that mode
STIFF = (("EA", 1e4), ("GA", 1e4), ("stretch", 0.0))
STIFF_NODES = 16
STIFF_DTS = (2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4)
#: a whole number of the largest step, so that every rung ends at the same time and
#: shares one reference solution
STIFF_T = round(100 * LOWEST_PERIOD / STIFF_DTS[0]) * STIFF_DTS[0]
#: the stiff rod at 64 nodes, where the axial CFL limit binds (``_cfl``): over ten
#: periods of its lowest mode
STIFF64_NODES = 64
STIFF64_T = round(10 * LOWEST_PERIOD / 1e-3) * 1e-3


def _cfl(nodes: int) -> float:
    """The axial CFL limit ``h / c_axial`` of the stiff rod at ``nodes`` (its length and
    ``rhoA`` are 1, so ``c_axial = sqrt(EA)``): 1.6e-4 at 64 nodes."""
    return 1.0 / (nodes - 1) / math.sqrt(dict(STIFF)["EA"])


def _inside_cfl(nodes: int, t_final: float, fraction: float = 0.9) -> float:
    """The largest step dividing ``t_final`` at most ``fraction`` of the axial CFL limit:
    the explicit schemes' cheapest stable step, which the halving ladder brackets only
    to a factor of two (at 64 nodes 2.5e-4 is past the limit and 1.25e-4 is 0.78 of it)."""
    return t_final / math.ceil(t_final / (fraction * _cfl(nodes)))


#: halving from 1e-3, with a rung just inside the axial limit; every rung divides STIFF64_T
STIFF64_DTS = (1e-3, 5e-4, 2.5e-4, _inside_cfl(STIFF64_NODES, STIFF64_T), 1.25e-4, 6.25e-5)
#: at 256 nodes (full grid) over the same horizon, the axial limit four times smaller:
#: the ladder goes two rungs further down
STIFF256_NODES = 256
STIFF256_DTS = (5e-4, 2.5e-4, 1.25e-4, 6.25e-5, _inside_cfl(STIFF256_NODES, STIFF64_T),
                3.125e-5, 1.5625e-5)
#: the cantilever below flutter (0.8 u_cf): 3 periods of its slow mode
CANTILEVER_FACTOR, CANTILEVER_T = 0.8, 2.0
CANTILEVER_DTS = (4e-3, 1e-3, 2.5e-4, 1e-4)
#: loose to tight, from above the verdicts' loosest target (1e-3) so that each front can
#: bracket it; a search stops where tightening no longer adds steps nor accuracy
TOLERANCES = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
#: the initial step of the adaptive runs
ADAPTIVE_DT0 = 1e-4
#: a tenfold tighter tolerance that adds fewer steps than this factor: the run is
#: stability-bound (its step is set by the stiff modes), and tighter rungs cost the same
STABILITY_BOUND = verdict.STABILITY_BOUND
#: a stability-bound rung still goes on to the next where it made any error axis at
#: least this many times smaller than its predecessor: at the same step count the
#: controller's steps still follow the tolerance (Dopri8 on the stiff 64-node rod:
#: rtol 1e-3 -> 1e-4 took 10 019 -> 10 073 steps, its energy error 5.2e-2 -> 3.3e-4)
STILL_IMPROVING = 2.0
#: the error axes that decide whether a rung improved on its predecessor
ERROR_AXES = ("energy_error", "energy_balance_error", "error_vs_reference")
#: an adaptive run takes at most this many times the steps of the finest fixed rung
#: (the same budget for both kinds of run)
ADAPTIVE_FACTOR = 2
#: saved frames of a run whose every step the frame budget cannot hold, or whose model
#: has a cheap velocity (``every_step``): its maxima are taken over every step inside
#: the loop (as many as the flutter study's, so that the runs share one executable)
FRAMES = 201
EQUIVALENCE_NOTE = (
    "Where two schemes coincide: on the free rods (a separable Lagrangian) "
    "`symplectic-euler` and `spacetime-vi` have the same discrete Euler-Lagrange "
    "equations (their discrete Lagrangians differ by a null Lagrangian); started from "
    "the momentum p0 - dt/2 dL/dq(q0), `symplectic-euler` takes `spacetime-vi`'s "
    "configurations to 1e-12 (tests/test_equivalence.py), so its first order and "
    "larger energy error on the rods are those of its start-up and staggered momentum. "
    "On the tubes (the fluid's gyroscopic term) they are different schemes. "
    "`spacetime-avi` with every element at level 1 (a uniform rod, or `graded-rod` at "
    "contrast 1) is Stoermer-Verlet, which is what `spacetime-vi` is on a separable "
    "model: the two take the same configurations to 1e-15 (tests/test_avi.py); on the "
    "graded rod its stiff elements step 4 or 10 times per macro step and it is a "
    "different scheme.")
PEER_ENERGY_NOTE = (
    "The energy of `{peer}` is that of its own discretization (its own rod energy, "
    "not the model's; see the scheme's docstring), so its energy error measures its "
    "semi-discrete model as much as its time stepper."
)


def energy_measure(rows: pd.DataFrame) -> str:
    """The column that measures energy conservation: the balance where the energy is open."""
    if not rp.has_values(rows, "energy_error") and rp.has_values(rows, "energy_balance_error"):
        return "energy_balance_error"
    return "energy_error"


def _long_time_points(rows: pd.DataFrame, energy_col: str) -> pd.DataFrame:
    steps = rp.floats(rows, "num_steps")
    pts = pd.DataFrame({
        "scheme": rows["scheme"].astype(str) if "scheme" in rows.columns else "?",
        "dt": rp.floats(rows, "dt"), "rtol": rp.floats(rows, "rtol"),
        "num_steps": steps.where(steps.notna(), rp.floats(rows, "steps")),
        "wall_time_s": rp.floats(rows, "wall_time_s"), "energy": rp.floats(rows, energy_col),
        "error_vs_reference": rp.floats(rows, "error_vs_reference"),
        "family": rows["family"].astype(str) if "family" in rows.columns else "?",
        "ok": rows["status"].astype(object).eq("ok") if "status" in rows.columns else False,
    }, index=rows.index)
    return pts[pts["scheme"] != "nan"]


def _equal_dt_text(rows: pd.DataFrame, energy_col: str, peer: str) -> str:
    """The peer's and the variational schemes' energy measures at the fixed dt they share."""
    pts = _long_time_points(rows, energy_col)
    pts = pts[pts["ok"] & pts["rtol"].isna() & pts["energy"].notna() & (pts["dt"] > 0)]
    mine = pts[pts["scheme"] == peer]
    var = pts[pts["family"].eq("variational")]
    parts = []
    for dt in sorted(mine["dt"].unique(), reverse=True):
        same = var[(var["dt"] - dt).abs() <= 1e-9 * dt]
        if same.empty:
            continue
        items = [(peer, mine.loc[mine["dt"] == dt, "energy"].min())]
        items += [(s, g["energy"].min()) for s, g in same.groupby("scheme", sort=True)]
        parts.append(f"at dt = {rp.fmt_value(dt)}: "
                     + ", ".join(f"`{s}` {rp.fmt_value(e)}" for s, e in items))
    if not parts:
        return "No variational run shares a time step with it."
    return f"{energy_col} at equal dt, " + "; ".join(parts) + "."


def long_time_blocks(case: str, rows: pd.DataFrame, label: str = "") -> list:
    """Study `long-time`: energy and trajectory error against wall time, at equal accuracy.

    ``label``: what tells this setup from others of the same case and nodes (a parameter).
    """
    from vibench import _plotting as plots

    energy_col = energy_measure(rows)
    horizon = rp.unique_text(rows, "t_final")
    what = ("energy-balance error (`energy_balance_error`; an open system, whose "
            "`energy_error` does not apply)" if energy_col == "energy_balance_error"
            else "energy error (`energy_error`)")
    # per scheme: fixed steps (largest dt first), then adaptive runs (loosest first)
    runs = rows.assign(_a=rp.floats(rows, "rtol").notna(),
                       _k=-rp.floats(rows, "rtol").fillna(rp.floats(rows, "dt")))
    runs = runs.sort_values([c for c in ("scheme", "_a", "_k") if c in runs.columns],
                            kind="stable")
    cols = ["scheme", "nodes", "dt", "rtol", "status", "num_steps", "wall_time_s", energy_col,
            "error_vs_reference"]
    axes = verdict.axes_of(rows)
    nodes = rp.unique_text(rows, "nodes")
    title = f"{case}: work-precision" + (f", {label}" if label else "") + (
        f", {nodes} nodes" if nodes else "") + (f", t = {horizon}" if horizon else "")
    blocks: list = [
        Heading(f"`{case}`" + (f", {label}" if label else "")
                + (f", {nodes} nodes" if nodes else ""), 3),
        Image(rp.slug(case + (f" {label}" if label else "")) + (f"-{nodes}" if nodes else "")
              + "-long-time", title,
              plots.axes_chart(rows, axes, title, verdict.TARGETS)),
        Para("Every scheme" + (f" to t = {horizon}" if horizon else "") + ": each accuracy "
             "axis the case has (the " + what + ", the error of the configuration at "
             "t_final against a Dopri8 reference at rtol = atol = 1e-12, all of it and "
             "its positions and fluid labels and its rotations apart, and the "
             "invariants) against wall time, compile excluded; fixed steps solid, adaptive "
             "tolerances dashed, the targets "
             + " and ".join(f"{t:g}" for t in verdict.TARGETS) + " dotted."),
        Para("Equal accuracy, per axis and target: the wall time at which each scheme's "
             "front (its runs that no cheaper run beats) reaches the target, interpolated "
             "in log-log between the two runs either side of it; '<=' where its cheapest "
             "run is already below the target, 'not reached' where no run is."),
        Table(verdict.scheme_cost_table(rows)),
    ]
    peers = sorted(set(rows.loc[rows["family"].astype(str).eq("peer"), "scheme"].astype(str))) \
        if "family" in rows.columns else []
    blocks += [Para(PEER_ENERGY_NOTE.format(peer=p) + " " + _equal_dt_text(rows, energy_col, p))
               for p in peers]
    return blocks + [Table(rp.present(runs, cols))]


def ladder(plan: Plan, study: str, case: str, nodes: int, params, t_final: float,
           dts, frames: int = FRAMES) -> list[Cell]:
    """Every supporting fixed-step scheme over the steps ``dts``, within its budget."""
    if not plan.has_case(case):
        return []
    inst = plan.case(case, nodes, params)
    out = []
    for s in plan.supporting(case, nodes, params, where=lambda s: not s.adaptive):
        for dt in dts:
            steps = int(round(t_final / dt))
            if s.within_budget(inst, steps):
                out.append(Cell(case, s.name, nodes=nodes, dt=dt, steps=steps, params=params,
                                reference=True, frames=every_step(steps, inst, frames, s),
                                study=study))
    return out


def every_step(steps: int, case, frames: int, scheme) -> int:
    """Every step as a frame where the frame budget holds them, else ``frames``.

    Saved at every step, a run's maxima are over every step without the per-step
    energy evaluation its loop otherwise makes (``vibench._loops``), whose cost (a
    mass-matrix solve per step where the model has no cheaper velocity, as the tubes)
    would enter the timed wall time of a variational scheme, whose step is cheap; beyond
    the budget (or for a model with its own velocity, a rod's diagonal mass, or a
    Runge-Kutta scheme) the loop takes them.
    """
    from vibench._interfaces import AbstractModel

    if type(case.model).velocity is not AbstractModel.velocity or scheme.family != "variational":
        # the model's own (cheap) velocity, or a Runge-Kutta step of several evaluations of
        # the acceleration (each a mass-matrix solve): the loop's extremes cost little
        return frames
    every = steps + 1
    return every if every == choose_frames(steps, case.model.n_dof) else frames


def _improved(row: dict, previous: dict) -> bool:
    """Whether ``row`` made any error axis ``STILL_IMPROVING`` times smaller than
    ``previous`` did (an axis either lacks counts as no improvement)."""
    for key in ERROR_AXES:
        now, before = row.get(key), previous.get(key)
        if (now is not None and before is not None and math.isfinite(now)
                and math.isfinite(before) and now * STILL_IMPROVING <= before):
            return True
    return False


def tolerances(plan: Plan, study: str, case: str, nodes: int, params, t_final: float, tols,
               max_steps: int, min_steps: int, frames: int = FRAMES):
    """Per adaptive scheme, a search down ``tols``: each run takes at most ``max_steps``
    steps (or the scheme's budget; beyond it the run fails), and the search stops where
    the next rung would take more, predicted from the last one by the declared order
    (steps ~ tol^(-1 / (p + 1))).  A rung that diverged goes on to the next: a loose
    tolerance lets an explicit pair's step sit at its stability limit on the stiff modes
    and their energy grow, a tighter one may hold them; a rung that failed (the step
    cap) or is the last ends the search, and so does a stability-bound rung (fewer than
    ``STABILITY_BOUND`` times its predecessor's steps) that is no more accurate than its
    predecessor (``STILL_IMPROVING``)."""
    if not plan.has_case(case):
        return []
    inst = plan.case(case, nodes, params)

    def search(s):
        budget = s.step_budget(inst, adaptive=True)
        cap = max_steps if budget is None else min(max_steps, budget)
        last, previous = 0, {}
        for k, tol in enumerate(tols):
            (row,) = yield [Cell(case, s.name, nodes=nodes, dt=ADAPTIVE_DT0,
                                 steps=int(round(t_final / ADAPTIVE_DT0)), params=params,
                                 rtol=tol, atol=tol, reference=True, frames=frames,
                                 study=study, max_steps=cap)]
            taken = row.get("num_steps")
            if k + 1 == len(tols) or not taken or row.get("status") not in ("ok", "unstable"):
                return
            if taken * (tol / tols[k + 1]) ** (1.0 / (s.temporal_order + 1)) > cap:
                return
            if row.get("status") == "unstable":
                continue  # no step count of an accurate run to compare the next with
            if last and taken < STABILITY_BOUND * last and not _improved(row, previous):
                return  # the step is set by stability and the errors repeat: so would rungs
            last, previous = taken, row

    # a scheme whose declared budget is below ADAPTIVE_FACTOR times the coarsest fixed
    # rung's steps is left out: its runs would stop at the budget, short of any tolerance
    adaptive = one_per_kind(plan, plan.supporting(case, nodes, params,
                                                  where=lambda s: s.adaptive))
    return [search(s) for s in adaptive
            if (s.step_budget(inst, adaptive=True) or math.inf) >= ADAPTIVE_FACTOR * min_steps]


def one_per_kind(plan: Plan, schemes: list) -> list:
    """On the default grid, of the schemes of one family, order and implicitness, the
    family's representative where it is one of them, else all: Tsit5 for the explicit
    5(4) pairs (Dopri5 is the other, the same order and stages, and with its own
    stability region in the ``dt-limit`` study).  The full grid takes every scheme."""
    if plan.full:
        return list(schemes)
    kinds: dict[tuple, list] = {}
    for s in schemes:
        kinds.setdefault((s.family, s.temporal_order, s.implicit), []).append(s)
    keep = {s.name for group in kinds.values()
            for s in ([m for m in group if m.representative] or group)}
    return [s for s in schemes if s.name in keep]


def _by_setup(rows: pd.DataFrame):
    """The rows per (case, nodes): one work-precision set each."""
    return rows.groupby([rows["case"].astype(str), rp.floats(rows, "nodes").astype("Int64")],
                        sort=True, dropna=False)


@final
class LongTime(AbstractStudy):
    name: ClassVar[str] = "long-time"
    title: ClassVar[str] = "Long-time work-precision"
    question: ClassVar[str] = (
        "Over long horizons, what does each scheme pay in wall time for a given energy "
        "error and a given configuration error?")
    description: ClassVar[str] = "stiff rod and cantilever: error against wall time (timing)"
    order: ClassVar[int] = 90
    timing: ClassVar[bool] = True

    def _frames(self, plan: Plan) -> int:
        return quick_rod()[1] if plan.quick else FRAMES

    def _cases(self, plan: Plan):
        if plan.quick:  # the rod only, one rung each, at the conformance suite's nodes
            return [("free-rod-2d", quick_rod()[0], STIFF, STIFF_T / 100, STIFF_DTS[2:3],
                     TOLERANCES[2:3])]
        # tolerances from loose to tight: the first rung of the search is its cheapest; the
        # 16-node rod over 100 periods (about 90 s of the bench's 15 minutes, its reference
        # and compiles included) on the full grid
        out = [("free-rod-2d", STIFF64_NODES, STIFF, STIFF64_T, STIFF64_DTS, TOLERANCES)]
        if plan.full:
            out.insert(0, ("free-rod-2d", STIFF_NODES, STIFF, STIFF_T, STIFF_DTS, TOLERANCES))
            out.insert(2, ("free-rod-2d", STIFF256_NODES, STIFF, STIFF64_T, STIFF256_DTS,
                           TOLERANCES))
        if plan.has_case("cantilever-flutter"):
            u = round(CANTILEVER_FACTOR * flutter_speed(TUBE_NODES), 6)
            out.append(("cantilever-flutter", TUBE_NODES, TUBE + (("amplitude", 0.05), ("u", u)),
                        CANTILEVER_T, CANTILEVER_DTS, TOLERANCES[:4]))
        return out

    def cells(self, plan: Plan) -> list[Cell]:
        return [c for case, nodes, params, t, dts, _ in self._cases(plan)
                for c in ladder(plan, self.name, case, nodes, params, t, dts,
                                self._frames(plan))]

    def searches(self, plan: Plan):
        return [s for case, nodes, params, t, dts, tols in self._cases(plan)
                for s in tolerances(plan, self.name, case, nodes, params, t, tols,
                                    ADAPTIVE_FACTOR * int(round(t / min(dts))),
                                    int(round(t / max(dts))), self._frames(plan))]

    def blocks(self, rows, store):
        blocks: list = []
        for (case, _), g in _by_setup(rows):
            blocks += long_time_blocks(case, g.reset_index(drop=True))
        return blocks

    def summary(self, rows, store):
        table = [r for (case, nodes), g in _by_setup(rows)
                 for r in verdict.verdict_rows(case + ("" if pd.isna(nodes) else
                                                      f", {nodes} nodes"),
                                               g.reset_index(drop=True))]
        # the graded rod's work-precision runs (the `asynchronous` study), per contrast
        graded = rp.rows_of(store.table(), "asynchronous")
        if not graded.empty:
            contrast = graded["params"].map(lambda p: rp.param(p, "contrast"))
            for (case, nodes), g in _by_setup(graded):
                for c, gc in g.groupby(contrast.loc[g.index], sort=True):
                    table += verdict.verdict_rows(f"{case}, contrast {c:g}, {nodes} nodes",
                                                  gc.reset_index(drop=True))
        if not table:
            return []
        return [
            Para("Which family is cheaper at equal accuracy, per case, accuracy axis and "
                 "target, from the long-time work-precision runs (the `long-time` study, and "
                 "the graded rod's of the `asynchronous` study): the "
                 "cheapest variational and the cheapest Runge-Kutta scheme, each at the wall "
                 "time where its front of runs reaches the target (interpolated between "
                 "rungs; '<=' where its cheapest run is already below it; 'a - b' where "
                 "that run is also at the scheme's stability limit, its next coarser rung "
                 "unstable or its adaptive steps stability-bound, so that no run costs much "
                 "less than a), and the ratio of the two (below 1: the variational scheme "
                 "is cheaper; '~': a ratio involving an upper bound). A family is named "
                 "cheaper only where its cost is below the least the other could need by "
                 f"more than {verdict.TIMING_SPREAD:g} times, the spread of a run's "
                 "relative wall time between fresh benches measured on the 2-core "
                 "reference machine (`vibench/_verdict.py`): closer costs are undecided, "
                 "however the ratio falls in this run."),
            Table(pd.DataFrame(table)),
            Para(EQUIVALENCE_NOTE),
        ]
