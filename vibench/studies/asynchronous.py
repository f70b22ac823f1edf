"""Studies ``asynchronous`` and ``resonance``: what each element at its own step buys, and
where it fails.

``asynchronous`` (a timing study): the graded rod (32 nodes, the last tenth
``CONTRASTS`` times stiffer: 100 on the default grid, 10 and 100 on the full grid,
``vibench bench --full``) over five periods of its lowest bending mode
(hundreds of periods of its stiff modes), every scheme that runs it but
symplectic Euler (first order; on this separable model it takes
``spacetime-vi``'s configurations, tests/test_equivalence.py), which the full
grid adds.  The fixed-step schemes go down the ladder ``DTS``
(a search per scheme: a rung past its stability limit is a row that says so,
and a scheme stops after the first rung whose work is more than ``WORK_CAP`` or
that is below every gain target on both axes; the work is the steps times the Newton
iterations per step, or times the element updates per step in units of the whole
rod: counted, not timed, so that the grid does not depend on how fast a run
happened to be), the adaptive ones down
the tolerance ladder of the ``long-time`` study.  The report gives each
setup's work-precision chart and equal-accuracy table, and a table of what
the asynchronous steps save: ``spacetime-avi`` against ``spacetime-vi`` at the
uniform step the stiff part needs and against the cheapest Runge-Kutta run,
at equal energy and equal configuration error, with the gain the count of
element updates predicts beside the measured one.

``resonance``: ``spacetime-avi`` over ``RESONANCE_STEPS`` macro steps, its
energy error against the macro step at each contrast of the grid (a dense ladder up to
the soft elements' limit), and against the step ratio at a fixed macro step
(contrast ``k^2`` gives ratio ``k``).  Fong, Darve & Lew (2008) predict
resonances where the macro step is near a multiple of half a period of a
stiff mode; the study marks every run whose energy error exceeds
``RESONANT`` times the ladder's second-order trend (or that diverged) and says
where they fall.

The quick grid (a smoke test and the regression gate) runs neither: the
conformance suite and tests/test_avi.py check the scheme and the case.
"""

from __future__ import annotations

import functools
import math
from typing import ClassVar, final

import numpy as np
import pandas as pd

from vibench import _report as rp
from vibench import _verdict as verdict
from vibench._report import Heading, Image, Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan
from vibench.studies.long_time import (
    ADAPTIVE_FACTOR,
    FRAMES,
    LOWEST_PERIOD,
    TOLERANCES,
    long_time_blocks,
    tolerances,
)

CASE = "graded-rod"
NODES = 32
CONTRASTS = (10.0, 100.0)
#: the contrasts of the default grid (the full grid runs every one of ``CONTRASTS``)
DEFAULT_CONTRASTS = (100.0,)
#: macro steps, from the soft elements' limit (about 1e-3 at 32 nodes) down
DTS = (8e-4, 4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5)
#: five periods of the lowest bending mode, a whole number of the largest step
T_FINAL = round(5 * LOWEST_PERIOD / DTS[0]) * DTS[0]
#: a fixed-step ladder stops after the first rung of more work than this (``work``)
WORK_CAP = 100_000
#: the equal-accuracy targets of the gain table (the rungs reach them on both axes)
GAIN_TARGETS = (1e-2, 1e-3, 1e-4)
AXES = (("energy_error", "energy"), ("error_vs_reference", "configuration"))
AVI, UNIFORM = "spacetime-avi", "spacetime-vi"

#: the resonance runs: this many macro steps each
RESONANCE_STEPS = 10_000
#: macro steps of the resonance ladder, as fractions of the soft elements' limit 2/omega
RESONANCE_FRACTIONS = tuple(np.round(np.geomspace(0.1, 0.95, 29), 4))
#: the step-ratio sweep: contrast k^2 (ratio k) at this fraction of the soft limit
RATIOS = tuple(range(1, 17))
RATIO_FRACTION = 0.5
#: a run is resonant where its energy error exceeds this many times the trend C dt^2
#: (C the median of error / dt^2 over its ladder), or where it diverged
RESONANT = 10.0


def _params(contrast: float) -> tuple:
    return (("contrast", float(contrast)),)


@functools.cache
def frequencies(contrast: float, nodes: int = NODES) -> tuple[float, float, np.ndarray]:
    """``(omega_soft, omega_stiff, levels)``: the element frequencies of the level rule."""
    from vibench._runner import make_case
    from vibench.schemes.spacetime_avi import element_frequencies, levels_of

    case = make_case(CASE, nodes, dict(_params(contrast)))
    prm = {k: np.float64(v) for k, v in case.model_params().items()}
    om = element_frequencies(case.model, prm)
    return float(om.min()), float(om.max()), levels_of(om)


def _contrast(rows: pd.DataFrame) -> pd.Series:
    return rows["params"].map(lambda p: rp.param(p, "contrast")) if "params" in rows \
        else pd.Series(math.nan, rows.index)


def work(row: dict, steps: int) -> float:
    """A run's work in whole-rod steps: its steps (those taken, else planned) times its
    Newton iterations per step (an implicit step) or its element updates per step over
    the segments (``rhs_evals`` of ``spacetime-avi``), whichever the row counts."""
    taken = row.get("num_steps") or steps
    per = max(1.0, row.get("newton_iterations") or 1.0,
              (row.get("rhs_evals") or 0.0) / max(taken, 1))
    return taken * per


def fixed_ladder(plan: Plan, study: str, scheme, params, dts=DTS, t_final=T_FINAL):
    """A search down ``dts`` for one fixed-step scheme (module docstring)."""
    inst = plan.case(CASE, NODES, params)
    low = min(GAIN_TARGETS)
    for dt in dts:
        steps = int(round(t_final / dt))
        if not scheme.within_budget(inst, steps):
            return
        (row,) = yield [Cell(CASE, scheme.name, nodes=NODES, dt=dt, steps=steps, params=params,
                             reference=True, frames=FRAMES, study=study)]
        if work(row, steps) > WORK_CAP:
            return
        if row.get("status") != "ok":
            continue  # past its stability limit (or a resonance): the next rung may hold
        if all((row.get(col) or math.inf) < low for col, _ in AXES):
            return


def _cost(rows: pd.DataFrame, scheme: str, col: str, target: float) -> verdict.Cost | None:
    table = verdict.costs(rows, col, target)
    hit = table[table["scheme"].eq(scheme)]
    return None if hit.empty else hit["cost"].iloc[0]


def _per_update(rows: pd.DataFrame, scheme: str, updates_per_step: float) -> float:
    """Median wall time per element update over the scheme's ok runs."""
    g = rows[rows["scheme"].astype(str).eq(scheme) & rows["status"].astype(str).eq("ok")]
    if g.empty:
        return math.nan
    per = rp.floats(g, "wall_time_s") / (rp.floats(g, "num_steps") * updates_per_step)
    return float(per.median())


def gain_rows(rows: pd.DataFrame) -> list[dict]:
    """Per contrast, axis and target: what the asynchronous steps save (module docstring)."""
    from vibench.schemes.spacetime_avi import expected_gain

    out = []
    for contrast, g in rows.groupby(_contrast(rows), sort=True):
        g = g.reset_index(drop=True)
        _, _, levels = frequencies(float(contrast))
        segments = len(levels)
        # the per-update cost of each scheme's own step: AVI updates sum(k) elements per
        # macro step, the uniform scheme every element per step
        cost_ratio = _per_update(g, AVI, float(levels.sum())) / _per_update(g, UNIFORM, segments)
        for col, what in AXES:
            for target in GAIN_TARGETS:
                avi, uni = _cost(g, AVI, col, target), _cost(g, UNIFORM, col, target)
                table = verdict.costs(g, col, target)
                rk = verdict._cheapest(table, "runge-kutta")
                entry = {"contrast": f"{contrast:g}", "levels": f"1, {int(levels.max())}",
                         "axis": what, "target": f"{target:g}",
                         AVI: avi.text() if avi else "—", UNIFORM: uni.text() if uni else "—",
                         "avi / vi": "—", "expected (element updates)":
                         rp.fmt_value(1.0 / expected_gain(levels)),
                         "per-update cost, avi / vi": rp.fmt_value(cost_ratio),
                         "cheapest Runge-Kutta": "not reached" if rk is None
                         else f"`{rk[0]}` {rk[1].text()}", "avi / RK": "—"}
                if avi is not None and avi.wall is not None:
                    if uni is not None and uni.wall is not None:
                        entry["avi / vi"] = (("~" if avi.bound or uni.bound else "")
                                             + rp.fmt_value(avi.wall / uni.wall))
                    if rk is not None:
                        entry["avi / RK"] = (("~" if avi.bound or rk[1].bound else "")
                                             + rp.fmt_value(avi.wall / rk[1].wall))
                out.append(entry)
    return out


GAIN_NOTE = (
    "Time ratios at equal accuracy (below 1: `spacetime-avi` is cheaper), each scheme at "
    "the wall time where its front of runs reaches the target (as in the verdicts: "
    "interpolated between rungs, '<=' where its cheapest run is already below it, '~' a "
    "ratio involving such a bound, '—' where a scheme's ladder never reached it). "
    "'expected' is the count of element updates alone: the uniform scheme at the stiff "
    "elements' step updates every element `K` times per macro step, the asynchronous one "
    "`sum_e k_e` elements, so at the same macro accuracy it needs "
    "`sum_e k_e / (segments K)` of the time. Two things move the measured ratio from it: "
    "the per-update cost of each scheme's own step (the explicit event sequence against "
    "`spacetime-vi`'s step, on this separable model explicit too: a kick, a drift and a "
    "kick; the column 'per-update cost'), and the accuracy each reaches at a given "
    "macro step (the uniform scheme's small step is more accurate on the soft part than "
    "its target needs).")


@final
class Asynchronous(AbstractStudy):
    name: ClassVar[str] = "asynchronous"
    title: ClassVar[str] = "Asynchronous steps on the graded rod"
    question: ClassVar[str] = (
        "When a tenth of a rod is 100 times stiffer (or 10, on the full grid), what does "
        "giving each element its own time step save against a uniform step and against "
        "Runge-Kutta, at equal energy and equal configuration error?")
    description: ClassVar[str] = "graded rod: asynchronous against uniform steps (timing)"
    order: ClassVar[int] = 91
    timing: ClassVar[bool] = True

    def _setups(self, plan: Plan):
        if not plan.has_case(CASE) or plan.quick:
            return []
        return [(_params(c), DTS, TOLERANCES, T_FINAL)
                for c in (CONTRASTS if plan.full else DEFAULT_CONTRASTS)]

    def cells(self, plan: Plan) -> list[Cell]:
        return []

    def searches(self, plan: Plan):
        out = []
        for params, dts, tols, t_final in self._setups(plan):
            out += [fixed_ladder(plan, self.name, s, params, dts, t_final)
                    for s in plan.supporting(CASE, NODES, params, where=lambda s: not s.adaptive
                                             and (plan.full or s.temporal_order >= 2))]
            out += tolerances(plan, self.name, CASE, NODES, params, t_final, tols,
                              ADAPTIVE_FACTOR * int(round(t_final / min(dts))),
                              int(round(t_final / max(dts))), FRAMES)
        return out

    def blocks(self, rows, store):
        blocks: list = []
        table = gain_rows(rows)
        if table:
            blocks += [Heading("What the asynchronous steps save", 3), Table(pd.DataFrame(table)),
                       Para(GAIN_NOTE)]
        for contrast, g in rows.groupby(_contrast(rows), sort=True):
            blocks += long_time_blocks(CASE, g.reset_index(drop=True),
                                       label=f"contrast {contrast:g}")
        return blocks

    def summary(self, rows, store):
        table = gain_rows(rows)
        parts = []
        for e in table:
            if e["target"] != "0.001":
                continue
            if e[AVI] == "—" or e[AVI] == "not reached":
                parts.append(f"contrast {e['contrast']}, {e['axis']} error 1e-3: `{AVI}` "
                             "did not reach it within its ladder")
                continue
            uniform = (f"{e['avi / vi']} of `{UNIFORM}`'s time" if e["avi / vi"] != "—"
                       else f"`{UNIFORM}` did not reach it within its ladder")
            rk = (f"{e['avi / RK']} of the cheapest Runge-Kutta run's "
                  f"({e['cheapest Runge-Kutta']})" if e["avi / RK"] != "—"
                  else "no Runge-Kutta run reached it")
            parts.append(f"contrast {e['contrast']}, {e['axis']} error 1e-3: `{AVI}` "
                         f"{e[AVI]}, {uniform} (element updates alone predict "
                         f"{e['expected (element updates)']}), {rk}")
        if not parts:
            return []
        return [Para("Asynchronous steps (the `asynchronous` study, graded rod at 32 nodes, "
                     "the last tenth stiffer, over five periods of its lowest mode): "
                     + "; ".join(parts) + ".")]


def resonance_cells(plan: Plan, study: str) -> list[Cell]:
    if (plan.quick or not plan.has_case(CASE)
            or not any(s.name == AVI for s in plan.supporting(CASE))):
        return []
    out = []
    for contrast in CONTRASTS if plan.full else DEFAULT_CONTRASTS:
        soft, _, _ = frequencies(contrast)
        out += [Cell(CASE, AVI, nodes=NODES, dt=float(f * 2.0 / soft), steps=RESONANCE_STEPS,
                     params=_params(contrast), frames=101, study=study)
                for f in RESONANCE_FRACTIONS]
    soft, _, _ = frequencies(1.0)
    out += [Cell(CASE, AVI, nodes=NODES, dt=float(RATIO_FRACTION * 2.0 / soft),
                 steps=RESONANCE_STEPS, params=_params(float(k * k)), frames=101, study=study)
            for k in RATIOS]
    return out


def resonance_points(rows: pd.DataFrame) -> pd.DataFrame:
    """Per run: contrast, macro step, its stiff half-periods ``dt omega_stiff / pi``, the step
    ratio, the energy error (NaN where it diverged) and whether it is resonant."""
    c = _contrast(rows)
    pts = pd.DataFrame({"contrast": c, "dt": rp.floats(rows, "dt"),
                        "energy": rp.floats(rows, "energy_error").where(
                            rows["status"].astype(str).eq("ok")),
                        "status": rows["status"].astype(str)}, index=rows.index)
    info = {float(k): frequencies(float(k)) for k in pts["contrast"].dropna().unique()}
    pts["ratio"] = pts["contrast"].map(lambda k: int(info[k][2].max()))
    pts["half_periods"] = pts["dt"] * pts["contrast"].map(lambda k: info[k][1]) / math.pi
    pts["soft_fraction"] = pts["dt"] * pts["contrast"].map(lambda k: info[k][0]) / 2.0
    pts["sweep"] = _sweep(pts)
    trend = (pts["energy"] / pts["dt"] ** 2).groupby(pts["sweep"]).transform("median")
    pts["resonant"] = pts["energy"].isna() | (pts["energy"] > RESONANT * trend * pts["dt"] ** 2)
    return pts.sort_values(["contrast", "dt"])


def _sweep(pts: pd.DataFrame) -> pd.Series:
    """Which sweep a run belongs to: the dt ladder of its contrast (``'10'``, ``'100'``), or
    the ratio sweep (``'ratio'``)."""
    on_ladder = pts["contrast"].isin(CONTRASTS) & pts["soft_fraction"].map(
        lambda f: any(abs(f - x) <= 1e-6 * x for x in RESONANCE_FRACTIONS))
    return pd.Series(np.where(on_ladder, pts["contrast"].map(lambda c: f"{c:g}"), "ratio"),
                     index=pts.index)


@final
class Resonance(AbstractStudy):
    name: ClassVar[str] = "resonance"
    title: ClassVar[str] = "Where asynchronous steps resonate"
    question: ClassVar[str] = (
        "At which macro steps and step ratios does the asynchronous integrator's energy grow "
        "on the graded rod, as Fong, Darve & Lew predict?")
    description: ClassVar[str] = "graded rod: spacetime-avi's energy error against dt and ratio"
    order: ClassVar[int] = 92

    def cells(self, plan: Plan) -> list[Cell]:
        return resonance_cells(plan, self.name)

    def blocks(self, rows, store):
        from vibench import _plotting as plots

        if rows.empty:
            return []
        pts = resonance_points(rows)
        title = f"{CASE}: spacetime-avi over {RESONANCE_STEPS} macro steps, {NODES} nodes"
        found = _resonances_text(pts)
        return [Image("graded-rod-resonance", title, plots.resonance_chart(pts, title)),
                Para("Left: the largest relative energy error over the run against the "
                     "macro step in half-periods of the stiffest element (`dt omega_stiff / "
                     "pi`), one ladder per contrast up to 0.95 of the soft elements' limit (the "
                     "table gives each run's fraction of it, `soft_fraction`); right: against the "
                     "step ratio `k` (contrast `k^2`) at half the soft limit. Hollow markers "
                     f"at the top: runs that diverged. Filled red: resonant (error above "
                     f"{RESONANT:g} times the ladder's dt^2 trend, or diverged). " + found),
                Table(rp.present(pts.assign(scheme=AVI), ["contrast", "ratio", "dt",
                                                          "soft_fraction", "half_periods",
                                                          "status", "energy", "resonant"]))]

    def summary(self, rows, store):
        if rows.empty:
            return []
        return [Para("Resonances of the asynchronous steps (the `resonance` study): "
                     + _resonances_text(resonance_points(rows)))]


def _resonances_text(pts: pd.DataFrame) -> str:
    parts = []
    for key, g in pts.groupby("sweep", sort=True):
        bad = g[g["resonant"]]
        what = "the ratio sweep" if key == "ratio" else f"contrast {float(key):g}"
        if bad.empty:
            parts.append(f"{what}: none of {len(g)} runs")
            continue
        if key == "ratio":
            where = ", ".join(f"k = {int(r)}" for r in bad["ratio"])
        else:
            where = ", ".join(f"{h:.2f}" for h in bad["half_periods"])
            where = f"dt omega_stiff / pi = {where}"
        diverged = int(bad["energy"].isna().sum())
        parts.append(f"{what}: {len(bad)} of {len(g)} runs ({diverged} diverged) at {where}")
    return "Resonant runs, " + "; ".join(parts) + "."
