"""Study ``horizon``: energy over 100 periods of each tube's slowest mode.

The supported pipe (``TUBE`` setup, its default flow speed, closed: energy)
at ``NODES`` nodes over ``PERIODS`` periods of the slowest mode of its own
linearization at its flow speed (the case's spectrum), and the fluid ring (its
defaults) over ``PERIODS`` periods of its lowest flexural mode: from the
linearization of the dry ring about its circle with the fluid's mass added to
the wall's, flow and spin off (an estimate of the slowest period, which flow
and spin change).  Each scheme runs at the largest step of ``DTS`` it takes
stably: a search tries the larger first and the smaller only where that run
is not ok.  Each run saves as many frames as the ``long`` (tubes) and
``spatial`` (ring) studies' runs of its case, so that it uses their
executables.

The question is the symplectic schemes' (is their energy error bounded or
does it drift?), so the default grid runs the second-order ones, on the supported
pipe.  The full grid (``vibench bench --full``) adds symplectic Euler and
``spacetime-vi4`` (three trapezoidal steps a step: 68 s over the pipe's 331 000
steps at dt 2.5e-4, a tenth of the default grid's budget), the fluid
ring (SE(3): about 70 s of the default grid's 15 minutes in compiles and runs),
the Runge-Kutta baselines, which cost about 0.5 ms per step on the planar tubes
and 1.7 ms on the ring (0.05 to 0.25 ms for a variational step), 1 to 5 minutes
a run over these horizons, and the cantilever below flutter (``TUBE``, 0.8 u_cf,
open: energy balance), whose slowest period (1.45 s at 12 nodes) makes its
horizon 145 s, 580 000 steps at the explicit schemes' step (about 60 s of the
default grid's budget for its three symplectic runs).
"""

from __future__ import annotations

import functools
import math
from typing import ClassVar, final

import pandas as pd

from vibench import _report as rp
from vibench._report import Heading, Image, Para, Table
from vibench._runner import Cell, choose_frames
from vibench._study import AbstractStudy, Plan
from vibench.studies._common import TUBE, TUBE_NODES, flutter_speed
from vibench.studies.long import TUBE_FRAMES
from vibench.studies.long_time import energy_measure

PERIODS = 100
NODES = TUBE_NODES
#: larger first: each scheme runs the first it takes stably
DTS = (2.5e-3, 2.5e-4)
CANTILEVER_FACTOR = 0.8
#: a run whose energy-error trend over the horizon is at least this fraction of its
#: largest error is called drifting, else bounded (``drift_rows``)
DRIFTING = 0.5
RING = "fluid-ring"
COLUMNS = ["scheme", "dt", "steps", "t_final", "status", "wall_time_s",
           "energy_error", "energy_balance_error", "energy_drift", "volume_error",
           "newton_iterations"]


def slowest_period(case) -> float:
    """The period of the slowest mode of a tube case's linearization at its flow speed."""
    (omega,) = case.spectrum.frequencies(case.params["u"], 1)
    return 2.0 * math.pi / omega


@functools.cache
def ring_period(nodes: int) -> float:
    """The lowest flexural period of the dry ring about its circle, the fluid's mass in
    the wall's (``rhoA = 1``), flow and spin off: the linearization's lowest nonzero
    frequency (the six rigid modes left out).  Kept on disk by the code of the case and
    the model (``vibench._runner.stored_arrays``), as the tubes' spectra are."""
    import numpy as np

    from vibench._provenance import code_version
    from vibench._runner import make_case, stored_arrays
    from vibench._stability import GROWTH_TOL, FlowSpectrum, LocalChart
    from vibench.models.tube3d import SpatialTube

    case = make_case(RING, nodes, {"amplitude": 0.0})
    prm = {**case.model_params(), "u": 0.0, "rhoA": 1.0}

    def compute():
        dry = SpatialTube(nodes, "ring", fluid=False)
        quat, r = case._shape()
        zero = np.zeros((nodes, 3))
        q_star, _ = dry.state(quat, r, zero, zero, prm)
        chart = LocalChart(dry, q_star)
        ev = FlowSpectrum(chart, prm, np.zeros(chart.n_dof)).eigenvalues(0.0)
        omega = np.sort(ev.imag[ev.imag > 1e3 * GROWTH_TOL * np.max(np.abs(ev))])
        return {"period": 2.0 * math.pi / omega[0]}

    code = code_version(type(case), SpatialTube)
    return float(stored_arrays("ring-period", code, [nodes], compute)["period"])


def _periods(plan: Plan, case: str, params) -> float:
    if case == RING:
        return ring_period(NODES)
    return slowest_period(plan.case(case, NODES, params))


def setups(plan: Plan) -> list[tuple[str, tuple, int]]:
    """``(case, params, frames)``: the frames of the ``long`` and ``spatial`` studies' runs
    of the case (their executables)."""
    out = []
    if plan.has_case("supported-pipe"):
        out.append(("supported-pipe", TUBE + (("amplitude", 0.05),)))
    if plan.full and plan.has_case("cantilever-flutter"):
        u = round(CANTILEVER_FACTOR * flutter_speed(NODES), 6)
        out.append(("cantilever-flutter", TUBE + (("amplitude", 0.05), ("u", u))))
    if plan.full and plan.has_case(RING):  # SE(3): about 70 s of compiles and runs
        out.append((RING, ()))
    setups = []
    for case, params in out:
        inst = plan.case(case, NODES, params)
        frames = (choose_frames(inst.default_steps, inst.model.n_dof) if case == RING
                  else TUBE_FRAMES)
        setups.append((case, params, frames))
    return setups


def largest_stable(cell_at, dts=DTS):
    """The search: ``cell_at(dt)`` for each dt in turn until a run is ok."""
    for dt in dts:
        (row,) = yield [cell_at(dt)]
        if row.get("status") == "ok":
            return


def horizon_table(rows: pd.DataFrame) -> pd.DataFrame:
    """The runs, with their horizon ``t_final = dt * steps``."""
    out = rows.assign(t_final=rp.floats(rows, "dt") * rp.floats(rows, "steps"))
    return rp.present(out.sort_values(["scheme", "dt"], kind="stable"), COLUMNS)


def _finite(value) -> float | None:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def drift_rows(rows: pd.DataFrame, store) -> pd.DataFrame:
    """Per ok run, the largest |error| of its energy measure (energy error, or the energy
    balance of an open case), its least-squares trend over the horizon and the verdict,
    bounded or drifting.  Both from the row (over every saved frame) where it has them
    (``energy_error``, ``energy_drift``), else from the stored history (a decimated copy
    of the frames: the energy balance has no drift column)."""
    from vibench import _metrics as mt

    col = energy_measure(rows)
    ok = rows[rows["status"].astype(object).eq("ok")] if "status" in rows else rows.iloc[0:0]
    found = store.histories(ok["cell_id"].dropna()) if "cell_id" in ok else {}
    out = []
    for r in ok.sort_values("scheme", kind="stable").to_dict("records"):
        largest = _finite(r.get(col))
        trend = _finite(r.get("energy_drift")) if col == "energy_error" else None
        if largest is None or trend is None:
            hist = found.get(r.get("cell_id"))
            if hist is None or col not in hist or "t" not in hist:
                continue
            t, err = rp.floats(hist, "t").to_numpy(), rp.floats(hist, col).to_numpy()
            keep = [math.isfinite(x) for x in err]
            t, err = t[keep], err[keep]
            if len(err) < 2:
                continue
            largest = mt.max_abs(err) if largest is None else largest
            trend = mt.drift(t, err) if trend is None else trend
        kind = "drifting" if largest > 0 and abs(trend) >= DRIFTING * largest else "bounded"
        out.append({"scheme": r["scheme"], "dt": r["dt"], "measure": col, "largest": largest,
                    "trend": trend, "verdict": kind})
    return pd.DataFrame(out, columns=["scheme", "dt", "measure", "largest", "trend",
                                      "verdict"])


def drift_text(table: pd.DataFrame) -> str:
    if table.empty:
        return "No run over this horizon finished."
    parts = [f"`{r.scheme}` (dt = {rp.fmt_value(r.dt)}) {r.verdict}: largest "
             f"{rp.fmt_value(r.largest)}, trend {rp.fmt_value(r.trend)}"
             for r in table.itertuples()]
    return "; ".join(parts) + "."


DRIFT_RULE = (
    "A run is called drifting where the least-squares trend of its energy error over the "
    f"horizon (slope times horizon) is at least {DRIFTING} of its largest |error|, bounded "
    "otherwise: over every saved frame (the row's energy_error and energy_drift), or for "
    "the energy balance from the stored history.")


@final
class Horizon(AbstractStudy):
    name: ClassVar[str] = "horizon"
    title: ClassVar[str] = "Energy over 100 slow periods"
    question: ClassVar[str] = (
        "Over a hundred periods of each tube's slowest mode, does each scheme's energy error "
        "stay bounded or drift?")
    description: ClassVar[str] = (
        "supported pipe and fluid ring over 100 slow periods: energy histories (the "
        "baselines and the cantilever on --full)")
    order: ClassVar[int] = 25
    histories: ClassVar[bool] = True

    def searches(self, plan: Plan):
        if plan.quick:
            return []
        out = []
        for case, params, frames in setups(plan):
            inst = plan.case(case, NODES, params)
            t_final = PERIODS * _periods(plan, case, params)
            # the default grid: the second-order symplectic schemes (symplectic Euler, of
            # order one, and the fourth-order composition, three steps a step, on the full
            # grid with the baselines)
            for s in plan.supporting(case, NODES, params, where=lambda s: plan.full or (
                    s.symplectic and s.temporal_order == 2)):
                dts = [dt for dt in DTS if s.within_budget(inst, math.ceil(t_final / dt))]
                if not dts:
                    continue

                def cell_at(dt, s=s, case=case, params=params, t_final=t_final, f=frames):
                    return Cell(case, s.name, nodes=NODES, dt=dt,
                                steps=math.ceil(t_final / dt), params=params,
                                frames=f, study=self.name)

                out.append(largest_stable(cell_at, dts))
        return out

    def blocks(self, rows, store):
        from vibench import _plotting as plots

        blocks: list = [Para(DRIFT_RULE)]
        for case, g in rows.groupby(rows["case"].astype(str), sort=True):
            g = g.reset_index(drop=True)
            col = energy_measure(g)
            t = (rp.floats(g, "dt") * rp.floats(g, "steps")).max()
            where = f"{case}, {NODES} nodes, t = {rp.fmt_value(t)} ({PERIODS} slow periods)"
            drifts = drift_rows(g, store)
            blocks += [Heading(f"`{case}`", 3), Para(drift_text(drifts)), Table(drifts),
                       Table(horizon_table(g))]
            # the runs over the whole horizon (not a try past the stability limit)
            hist = rp.history_frame(store, g[g["status"].astype(object).eq("ok")])
            if not hist.empty and rp.has_values(hist, col):
                blocks.append(Image(f"{rp.slug(case)}-horizon-energy",
                                    f"{where}: energy error over time",
                                    plots.energy_history(hist, where, column=col,
                                                         log_time=True)))
            blocks += rp.failure_blocks(g, "a step past the scheme's stability limit, "
                                           "followed by the smaller one")
        return blocks

    def summary(self, rows, store):
        parts = [f"{case}: {drift_text(drift_rows(g.reset_index(drop=True), store))}"
                 for case, g in rows.groupby(rows["case"].astype(str), sort=True)]
        return [Para(f"Energy over {PERIODS} periods of the slowest mode (study `horizon`): "
                     + " ".join(parts) + " " + DRIFT_RULE)] if parts else []
