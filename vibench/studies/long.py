"""Study ``long``: every scheme on each planar case over a long run at the case's step.

Energy, momentum and volume histories come from these rows.  The rod and the
seed's stretching tube run at their defaults; the tubes (the supported pipe,
closed: energy; the cantilever, open: energy balance; the collapsible tube:
volume) run the ``TUBE`` setup; on the pipe and the cantilever, whose long
runs are the ``horizon`` study's, the variational schemes and the other
families' representatives.  A scheme whose declared step budget is below a
rod's horizon runs that budget (a shorter run); below a tube's, it is left out
of that tube.
"""

from __future__ import annotations

from typing import ClassVar, final

import pandas as pd

from vibench import _report as rp
from vibench._report import Heading, Image, Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan
from vibench.studies._common import TUBE, TUBE_NODES, budget_steps, quick_rod
from vibench.studies.flutter import FRAMES as FLUTTER_FRAMES

LONG_COLUMNS = [
    "scheme", "nodes", "dt", "steps", "status", "wall_time_s", "compile_time_s", "energy_error",
    "energy_drift", "momentum_error", "angular_momentum_error", "volume_error",
    "newton_iterations",
]
ROD_CASES = ("free-rod-2d", "stretch3")
TUBE_CASES = ("supported-pipe", "cantilever-flutter", "collapsible-tube")
#: the tubes' long runs: this many steps of dt 1e-4
TUBE_STEPS = 3000
#: their saved frames: the flutter study's (``flutter.FRAMES``), so that the tubes' runs
#: of every study at the tube setup's nodes share one executable per scheme and model
#: (extremes over every step are taken inside the loop all the same)
TUBE_FRAMES = FLUTTER_FRAMES
ROTATION_NOTE = (
    "Rotation drift: `max_i | |quaternion_i| - 1 |`. The variational schemes move each "
    "node's rotation by a Cayley step (a unit quaternion times a unit quaternion), so "
    "their drift is round-off; the Runge-Kutta baselines integrate `q' = q (0, omega) / 2` "
    "and nothing projects it back.")


def case_cells(plan: Plan, study: str, case: str, nodes=None, dt=None, steps=None, params=(),
               truncate: bool = True, frames=None, costly: bool = False,
               where=None) -> list[Cell]:
    """Every scheme on offer that runs ``case`` at one setup (``steps=None``: the default)
    and satisfies ``where(scheme)``; on a ``costly`` case, ``plan.take``'s choice."""
    if not plan.has_case(case):
        return []
    inst = plan.case(case, nodes, params)
    want = inst.default_steps if steps is None else steps
    out = []
    for s in (plan.take if costly else plan.supporting)(case, nodes, params, where):
        n = budget_steps(s, inst, want) if truncate else want
        if s.within_budget(inst, n):
            out.append(Cell(case, s.name, nodes=nodes, dt=dt, steps=steps if n == want else n,
                            params=tuple(params), study=study, frames=frames))
    return out


def _short_run(scheme) -> bool:
    """The schemes of the pipe's and the cantilever's short runs: the variational ones and
    each other family's representatives."""
    return scheme.family == "variational" or scheme.representative


def history_blocks(store, case: str, rows: pd.DataFrame) -> list:
    """Energy (or energy balance), volume, momentum and rotation histories of the rows."""
    hist = rp.history_frame(store, rows)
    if hist.empty:
        return [Para("No histories stored for these runs.")]
    from vibench import _plotting as plots

    name = rp.slug(case)
    nodes, horizon = rp.unique_text(rows, "nodes"), rp.unique_text(rows, "t_final")
    where = case + (f", {nodes} nodes" if nodes else "") + (f", t = {horizon}" if horizon else "")
    blocks: list = []
    energy_col = "energy_error"
    if not rp.has_values(hist, energy_col) and rp.has_values(hist, "energy_balance_error"):
        energy_col = "energy_balance_error"  # open systems: the balance is what is conserved
    if rp.has_values(hist, energy_col):
        blocks.append(Image(f"{name}-energy", f"{case}: energy error over time",
                            plots.energy_history(hist, f"{where}: energy", column=energy_col)))
    if energy_col != "energy_balance_error" and rp.has_values(hist, "energy_balance_error"):
        blocks.append(Image(f"{name}-energy-balance", f"{case}: energy balance over time",
                            plots.energy_history(hist, f"{where}: energy balance",
                                                 column="energy_balance_error")))
    if rp.has_values(hist, "volume_error"):
        blocks.append(Image(f"{name}-volume", f"{case}: volume error over time",
                            plots.volume_history(hist, f"{where}: volume")))
    if rp.has_values(hist, "momentum_error") or rp.has_values(hist, "angular_momentum_error"):
        blocks.append(Image(f"{name}-momentum", f"{case}: momentum errors over time",
                            plots.momentum_history(hist, f"{where}: momenta")))
    if rp.has_values(hist, "rotation_drift"):
        blocks.append(Image(f"{name}-rotation", f"{case}: quaternion norm drift over time",
                            plots.rotation_history(hist, f"{where}: rotation drift")))
        blocks.append(Para(ROTATION_NOTE))
    return blocks


def per_case_blocks(store, rows: pd.DataFrame) -> list:
    blocks: list = []
    for case, g in rows.groupby(rows["case"].astype(str), sort=True):
        extra = [c for c in ("energy_balance_error", "fluid_momentum_error", "rotation_drift")
                 if rp.has_values(g, c)]
        blocks += [Heading(f"`{case}`", 3), Table(rp.present(g, LONG_COLUMNS + extra))]
        blocks += history_blocks(store, case, g)
        blocks += rp.failure_blocks(g)
    return blocks


@final
class Long(AbstractStudy):
    name: ClassVar[str] = "long"
    title: ClassVar[str] = "Long runs on the planar cases"
    question: ClassVar[str] = (
        "Over a long run at each case's own step, which schemes keep energy, momentum and "
        "volume bounded, and which let them drift?")
    description: ClassVar[str] = "every scheme on the planar cases: energy, momentum, volume"
    order: ClassVar[int] = 20
    histories: ClassVar[bool] = True

    def cells(self, plan: Plan) -> list[Cell]:
        rod, stretch3 = {}, {}
        if plan.quick:  # the rods at the conformance suite's nodes and frames
            nodes, frames = quick_rod()
            rod = {"nodes": nodes, "steps": 400, "frames": frames}
            stretch3 = {"steps": 500, "frames": frames}
        cells = case_cells(plan, self.name, "free-rod-2d", **rod)
        cells += case_cells(plan, self.name, "stretch3", **stretch3)
        nodes, steps = (6, 200) if plan.quick else (TUBE_NODES, TUBE_STEPS)
        for case in TUBE_CASES:
            if plan.quick and case != "cantilever-flutter":
                continue
            if case == "collapsible-tube":
                cells += case_cells(plan, self.name, case, nodes=nodes, steps=steps,
                                    truncate=False, costly=True,
                                    frames=None if plan.quick else TUBE_FRAMES)
            else:
                # the horizon study runs these tubes 300 to 600 times longer (the
                # cantilever on the full grid); here every variational scheme and the other
                # families' representatives, at one dt
                cells += case_cells(plan, self.name, case, nodes=nodes, dt=1e-4, steps=steps,
                                    params=TUBE + (("amplitude", 0.05),), truncate=False,
                                    costly=True, where=_short_run,
                                    frames=None if plan.quick else TUBE_FRAMES)
        return cells

    def blocks(self, rows, store):
        return per_case_blocks(store, rows)
