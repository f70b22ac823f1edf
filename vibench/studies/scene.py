"""Study ``scene``: what a scene needs, the cheapest run whose observables are right.

A viewer or an engineer sees a handful of observables, not a state vector.  Per
scene, each candidate (scheme, nodes, dt or tolerance) is judged on those
observables against a converged reference, with the tolerances stated here, and
the cheapest candidate that meets all of them is named with its cost per
simulated second (wall time, compile excluded).

- **Flutter onset** (``cantilever-flutter``, beta = 0.2): the observable is the
  flutter boundary u_cf, wanted within ``TOL`` (1%) of the limit of the model
  (``task = extrapolate``: Richardson in nodes and stiffness, the verification
  study's rule).  The linear theory over the node ladder ``NODES``, in the tube
  studies' soft setup (``TUBE``: the one the explicit schemes can step at dt ~
  2e-4) and at the cases' own stiffness, gives the spatial error of each setup; the
  chosen nodes are the fewest whose linear theory is within half the tolerance
  there *and* at the next rung (a lucky crossing of a non-monotone ladder does
  not count), soft setup first.  At those nodes each scheme of order at most
  five (the flutter study's rule) runs the flutter study's bracketing search
  (``vibench.studies.flutter.crossing``, to ``SEARCH_TOL``) down the dt ladder
  ``DTS`` from its largest rung, and stops at the first dt whose runs are ok and
  whose apparent u_cf is within the tolerance: its cheapest step.  The 3-D
  model (``garden-hose-3d`` without gravity, started in the plane) at the same
  nodes and parameters: its own linear theory's u_cf, and the cost per simulated
  second of the cheapest planar run's scheme and dt on it.  The costs that decide
  are timed alone (study ``scene-cost``, ``cost_search``): every (scheme, dt) whose
  apparent u_cf was found, and the 3-D run, again one at a time with the machine to
  themselves, the least of ``COST_REPEATS`` runs; the search's own runs ran beside
  the bench's other cells, whose load moved their costs by 0.69x to 3.6x of the
  costs alone (three timing runs on one store).
- **The whirling hose** (``garden-hose-3d`` at its defaults, the ``whirl``
  study's runs): the limit cycle's amplitude (largest tip distance from the
  hanging axis over the last ``WINDOW`` of the run) and frequency (from the tip's
  zero crossings over that window) within ``TOL`` of their Richardson limits in
  nodes, and the tip's orbit over that window within ``TOL`` of the hose's length
  from the finest run's (the symmetric Hausdorff distance between the two
  orbits, resampled on the same instants: the path as a viewer sees it, not its
  timing), the finest orbit's own error estimated by Richardson's rule.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, final

import numpy as np
import pandas as pd

from vibench import _report as rp
from vibench._report import Image, Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan, Search
from vibench._verdict import TIMING_SPREAD
from vibench.studies._common import FLUTTER_BETA, TUBE
from vibench.studies.hose import WHIRL_T

#: the tolerance of every observable: relative, or in units of the hose's length L = 1
TOL = 0.01
ONSET_CASE, SPATIAL_CASE = "cantilever-flutter", "garden-hose-3d"
#: the onset's setups: the tube studies' soft one and the cases' own stiffness
SETUPS = {"soft": TUBE + (("beta", FLUTTER_BETA),), "stiff": (("beta", FLUTTER_BETA),)}
#: the node ladder of the linear theory (33 shows what refining the soft setup does)
NODES = (4, 5, 6, 8, 12, 17, 33)
#: the reference: the verification study's extrapolation ladder, finest node count
REFERENCE_NODES = 129
#: the dt ladder of the time searches (up from the flutter study's finest), the
#: bracketing tolerance (relative to the reference) and its rounds, the horizon
DTS = (1e-4, 2.5e-4, 1e-3, 4e-3, 1.6e-2)
SEARCH_TOL, SEARCH_ROUNDS, HORIZON = 2e-3, 5, 1.0
FRAMES = 201
#: the 3-D model's cost run: below the boundary, over this horizon
SPATIAL_FACTOR, SPATIAL_T = 0.9, 0.25
#: the whirling hose: the window the limit cycle is measured over (the run's last)
WINDOW = 1.0
#: the study that times the onset's runs alone (``cost_search``) and its repeats (the
#: least wall time of them is the cost)
COST_STUDY, COST_REPEATS = "scene-cost", 5

ONSET_COLUMNS = ["setup", "nodes", "u_critical", "rel_error", "omega_critical", "kind"]
CHOICE_COLUMNS = ["scene", "scheme", "model", "nodes", "dt", "observable", "value",
                  "reference", "rel_error", "within", "cost_per_time_s", "note"]
WHIRL_COLUMNS = ["scheme", "nodes", "dt", "amplitude", "amplitude_error", "frequency",
                 "frequency_error", "orbit_error", "within", "decided", "cost_per_time_s"]


def _speed(u: float) -> float:
    return round(u, 6)


def together(searches: list[Search]) -> Search:
    """Several searches run as one, round by round: each round asks for every live
    search's cells at once and hands each its own rows back."""
    live: list[tuple[Search, list[Cell]]] = []
    for s in searches:
        try:
            live.append((s, next(s)))
        except StopIteration:
            pass
    while live:
        rows = yield [c for _, cells in live for c in cells]
        nxt, k = [], 0
        for s, cells in live:
            part, k = rows[k:k + len(cells)], k + len(cells)
            try:
                nxt.append((s, s.send(part)))
            except StopIteration:
                pass
        live = nxt


def reference_of(row: dict | None) -> tuple[float, float] | None:
    """(value, error) of the extrapolated u_cf in an extrapolate row, if it has one."""
    if not row or row.get("status") != "ok":
        return None
    value, error = row.get("case_u_critical"), row.get("case_u_critical_error")
    if value is None or not math.isfinite(float(value)):
        return None
    return float(value), float(error or 0.0)


def chosen_nodes(u_by_nodes: dict[int, float | None], u_ref: float,
                 share: float = 0.5) -> int | None:
    """The fewest nodes whose u_cf is within ``share * TOL`` of ``u_ref`` there and at the
    next rung of the ladder (the finest rung has no next and is never chosen)."""
    ladder = sorted(u_by_nodes)

    def near(n):
        u = u_by_nodes[n]
        return u is not None and math.isfinite(u) and abs(u / u_ref - 1) <= share * TOL

    for a, b in zip(ladder, ladder[1:], strict=False):
        if near(a) and near(b):
            return a
    return None


def _onset_cells(nodes: int, params: tuple, study: str, scheme: str, dt: float,
                 u: float) -> Cell:
    return Cell(ONSET_CASE, scheme, nodes=nodes, dt=dt, steps=int(round(HORIZON / dt)),
                params=params + (("u", _speed(u)),), frames=FRAMES, study=study)


def recording(search: Search, sink: list[dict]) -> Search:
    """``search`` as it is, with every row it receives appended to ``sink``."""
    try:
        cells = next(search)
        while True:
            rows = yield cells
            sink.extend(rows)
            cells = search.send(rows)
    except StopIteration as stop:
        return stop.value


def _dt_ladder(scheme: str, dts, nodes: int, params: tuple, u_ref: float,
               study: str) -> Search:
    """Down the dt ladder from its largest rung (within the scheme's step budget): at
    each dt the bracketing search, until its apparent u_cf is within the tolerance (the
    scheme's cheapest step)."""
    from vibench.studies import flutter

    for dt in sorted(dts, reverse=True):
        seen: list[dict] = []

        def cell_at(u, dt=dt):
            return _onset_cells(nodes, params, study, scheme, dt, u)

        ok = yield from recording(
            flutter.crossing(cell_at, u_ref, SEARCH_ROUNDS, SEARCH_TOL), seen)
        if not ok:
            continue
        found = flutter.apparent_critical_speed(pd.DataFrame(seen), SEARCH_TOL)["u_app"]
        if len(found.dropna()) and abs(float(found.dropna().iloc[0]) / u_ref - 1) <= TOL:
            return


def onset_search(plan: Plan, study: str) -> Search:
    """The flutter-onset scene as one search (see the module docstring).

    Where it gets that far it returns what it chose (``yield from`` hands it on): the
    reference ``u_ref``, the ``params`` and ``nodes`` of the time runs, their rows
    (``runs``) and the 3-D model's cost run (``spatial``, a Cell or None)."""
    setups = list(SETUPS.items())
    first = [Cell(ONSET_CASE, None, nodes=REFERENCE_NODES,
                  params=(("beta", FLUTTER_BETA), ("u", 0.0)), task="extrapolate",
                  study=study)]
    first += [Cell(ONSET_CASE, None, nodes=n, params=params, task="stability", study=study)
              for _, params in setups for n in NODES]
    rows = yield first
    ref = reference_of(rows[0])
    if ref is None:
        return
    u_ref, k, pick = ref[0], 1, None
    for _, params in setups:
        u = {n: r.get("case_u_critical") if r.get("status") == "ok" else None
             for n, r in zip(NODES, rows[k:k + len(NODES)], strict=True)}
        k += len(NODES)
        n = chosen_nodes(u, u_ref)
        if n is not None and pick is None:
            pick = (params, n)
    if pick is None:
        return
    params, nodes = pick
    case = plan.case(ONSET_CASE, nodes, params)
    from vibench.studies.flutter import MAX_ORDER

    # the flutter study's rule: above MAX_ORDER a scheme's time error at these steps is
    # far below the bracket (and it costs the most per step)
    ladders = {s.name: [dt for dt in DTS if s.within_budget(case, int(round(HORIZON / dt)))]
               for s in plan.supporting(ONSET_CASE, nodes, params,
                                        where=lambda s: s.temporal_order <= MAX_ORDER)}
    runs: list[dict] = []
    yield from recording(together([_dt_ladder(name, dts, nodes, params, u_ref, study)
                                   for name, dts in ladders.items() if dts]), runs)
    # the 3-D model at the same nodes and parameters: its linear theory, and a cost run of
    # the cheapest planar run's scheme and dt (the cheapest one that runs the 3-D model)
    spatial = params + (("gravity", 0.0), ("motion", "planar"))
    (lin,) = yield [Cell(SPATIAL_CASE, None, nodes=nodes, params=spatial, task="stability",
                         study=study)]
    chose = {"u_ref": u_ref, "params": params, "nodes": nodes, "runs": runs, "spatial": None}
    app = onset_within(pd.DataFrame(runs), u_ref)
    if lin.get("status") != "ok" or app.empty:
        return chose
    target = plan.case(SPATIAL_CASE, nodes, spatial)
    for _, best in app.sort_values("cost_per_time_s", kind="stable").iterrows():
        scheme = plan.schemes.get(str(best["scheme"]))
        if scheme is not None and scheme.supports(target):
            dt = float(best["dt"])
            chose["spatial"] = Cell(SPATIAL_CASE, scheme.name, nodes=nodes, dt=dt,
                                    steps=int(round(SPATIAL_T / dt)),
                                    params=spatial + (("u", _speed(SPATIAL_FACTOR * u_ref)),),
                                    study=study)
            yield [chose["spatial"]]
            break
    return chose


def cost_search(plan: Plan, study: str) -> Search:
    """The onset's costs timed alone (study ``scene-cost``, a timing study).

    It replays the onset search, whose cells the bench has stored by then (each round
    answers at once), then asks, in one round, for every (scheme, nodes, dt) whose
    apparent u_cf it found: one run at the reference u_cf over the same horizon and
    frames (the same executable, loaded from the persistent cache), ``COST_REPEATS``
    times, and the 3-D model's cost run the same way, over the same horizon as the
    planar runs (its own, ``SPATIAL_T``, is 62 steps at dt 4e-3: a few milliseconds,
    where the call's overhead is a large part of the time)."""
    chose = yield from onset_search(plan, Scene.name)
    if not chose:
        return
    u_ref, app = chose["u_ref"], apparent(pd.DataFrame(chose["runs"]))
    found = app[app["u_app"].notna()]
    cells = [dataclasses.replace(
        _onset_cells(chose["nodes"], chose["params"], study, str(r["scheme"]),
                     float(r["dt"]), u_ref), repeats=COST_REPEATS)
        for _, r in found.iterrows()]
    if chose["spatial"] is not None:
        dt = chose["spatial"].dt
        cells.append(dataclasses.replace(chose["spatial"], study=study, repeats=COST_REPEATS,
                                         steps=int(round(HORIZON / dt))))
    if cells:
        yield cells


def family_of(scheme: str) -> str:
    """A scheme's declared family (its name where it is not registered here)."""
    from vibench import _registry

    try:
        return str(_registry.get("scheme", scheme).family)
    except Exception:
        return scheme


def apparent(rows: pd.DataFrame) -> pd.DataFrame:
    """Per (scheme, nodes, dt) of the onset's time runs: the apparent u_cf and the cost per
    simulated second (the median over the search's runs)."""
    from vibench.studies import flutter

    runs = rows[(rows["case"] == ONSET_CASE) & rows["scheme"].notna()
                & (rows.get("task", "run") == "run")] if len(rows) else rows
    out = []
    for nodes, g in runs.groupby(rp.floats(runs, "nodes")):
        app = flutter.apparent_critical_speed(g, SEARCH_TOL)
        for _, a in app.iterrows():
            mine = g[(g["scheme"].astype(str) == a["scheme"]) & (rp.floats(g, "dt") == a["dt"])
                     & g["status"].astype(object).eq("ok")]  # a diverged run stops early
            wall = rp.floats(mine, "wall_time_s") / rp.floats(mine, "t_final")
            out.append({"scheme": a["scheme"], "nodes": int(nodes), "dt": a["dt"],
                        "u_app": a["u_app"], "runs": a["runs"], "note": a["note"],
                        "cost_per_time_s": float(wall.median()) if wall.notna().any()
                        else math.nan})
    return pd.DataFrame(out, columns=["scheme", "nodes", "dt", "u_app", "runs", "note",
                                      "cost_per_time_s"])


def _key(case, scheme, nodes, dt) -> tuple:
    return (str(case), str(scheme), int(nodes), float(f"{float(dt):.12g}"))


def timed_costs(store) -> dict[tuple, float]:
    """The ``scene-cost`` rows that ran ok: (case, scheme, nodes, dt) -> wall time per
    simulated second, timed alone (the least of the cell's repeats)."""
    rows = rp.rows_of(store.table(), COST_STUDY)
    if rows.empty:
        return {}
    ok = rows[rows["status"].astype(object).eq("ok")]
    cost = rp.floats(ok, "wall_time_s") / rp.floats(ok, "t_final")
    return {_key(r["case"], r["scheme"], r["nodes"], r["dt"]): float(c)
            for (_, r), c in zip(ok.iterrows(), cost, strict=True) if math.isfinite(c)}


def with_timed(app: pd.DataFrame, timed: dict | None) -> tuple[pd.DataFrame, bool]:
    """``apparent``'s rows with the costs timed alone, where every row with a measured
    cost has one (the side-by-side cost kept as ``cost_side_by_side_s``); else as they
    are (a mix of the two would compare unlike measurements).  The flag: timed alone."""
    if not timed or app.empty:
        return app, False
    measured = app["cost_per_time_s"].notna()
    alone = [timed.get(_key(ONSET_CASE, r["scheme"], r["nodes"], r["dt"]))
             for _, r in app.iterrows()]
    if any(a is None for a, m in zip(alone, measured, strict=True) if m):
        return app, False
    out = app.assign(cost_side_by_side_s=app["cost_per_time_s"],
                     cost_per_time_s=[math.nan if a is None else a for a in alone])
    return out, True


def onset_within(rows: pd.DataFrame, u_ref: float, timed: dict | None = None) -> pd.DataFrame:
    """The onset's (scheme, nodes, dt) whose apparent u_cf is within TOL of ``u_ref``
    and whose cost was measured (``apparent``'s rows; costs timed alone where ``timed``,
    ``timed_costs``' answer, has them all)."""
    app = apparent(rows) if len(rows) else apparent(pd.DataFrame(columns=["case", "scheme"]))
    app, _ = with_timed(app, timed)
    return app[app["u_app"].notna() & ((app["u_app"] / u_ref - 1).abs() <= TOL)
               & app["cost_per_time_s"].notna()]


def cheapest_onset(rows: pd.DataFrame, u_ref: float, timed: dict | None = None) -> dict | None:
    """The cheapest (scheme, dt) whose apparent u_cf is within TOL of ``u_ref``."""
    if rows is None or not len(rows):
        return None
    ok = onset_within(rows, u_ref, timed)
    return None if ok.empty else ok.loc[ok["cost_per_time_s"].idxmin()].to_dict()


# --- the whirling hose's observables -----------------------------------------------


def tip_path(hist: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(t, tip positions (frames, 3)) from a history's centreline columns, time-sorted."""
    last = -1
    while f"case_r{last + 1}_x" in hist.columns:
        last += 1
    if last < 0:
        return np.zeros(0), np.zeros((0, 3))
    t = pd.to_numeric(hist["t"], errors="coerce").to_numpy(float)
    tip = np.stack([pd.to_numeric(hist[f"case_r{last}_{c}"], errors="coerce").to_numpy(float)
                    for c in "xyz"], axis=1)
    order = np.argsort(t, kind="stable")
    keep = np.isfinite(t[order]) & np.isfinite(tip[order]).all(axis=1)
    return t[order][keep], tip[order][keep]


def _crossing_frequency(t: np.ndarray, x: np.ndarray) -> float:
    """Frequency from the upward crossings of ``x`` through its mean (interpolated)."""
    x = x - x.mean()
    up = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    if len(up) < 2:
        return math.nan
    tc = t[up] - x[up] * (t[up + 1] - t[up]) / (x[up + 1] - x[up])
    return (len(tc) - 1) / (tc[-1] - tc[0])


def _peak(t: np.ndarray, r: np.ndarray) -> float:
    """The largest value of ``r(t)``, refined by the parabola through the largest sample
    and its neighbours (a sampled maximum is low by up to ``r w^2 dt^2 / 8``)."""
    k = int(np.argmax(r))
    if 0 < k < len(r) - 1:
        x, y = t[k - 1:k + 2] - t[k], r[k - 1:k + 2]
        a, b, c = np.polyfit(x, y, 2)
        if a < 0 and x[0] <= -b / (2 * a) <= x[2]:
            return float(c - b * b / (4 * a))
    return float(r[k])


def limit_cycle(t: np.ndarray, tip: np.ndarray, window: float = WINDOW) -> dict:
    """Amplitude and frequency of the tip's motion over the last ``window`` of time."""
    if len(t) < 4:
        return {"amplitude": math.nan, "frequency": math.nan}
    late = t >= t[-1] - window
    lateral = tip[late, 1:]
    freqs = [_crossing_frequency(t[late], lateral[:, i]) for i in (0, 1)]
    freqs = [f for f in freqs if math.isfinite(f)]
    return {"amplitude": _peak(t[late], np.linalg.norm(lateral, axis=1)),
            "frequency": float(np.mean(freqs)) if freqs else math.nan}


def dense(t: np.ndarray, path: np.ndarray, start: float, stop: float,
          count: int) -> np.ndarray:
    """``path(t)`` at ``count`` instants evenly spaced over ``[start, stop]``, by a cubic
    spline in time (every run is compared on the same instants: a window cut at the
    saved frames would start and end each orbit at different points)."""
    from scipy.interpolate import CubicSpline

    return CubicSpline(t, path, axis=0)(np.linspace(start, stop, count))


def orbit_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance between two point sets (rows of 3-vectors)."""
    from scipy.spatial.distance import directed_hausdorff

    if not len(a) or not len(b):
        return math.nan
    return float(max(directed_hausdorff(a, b)[0], directed_hausdorff(b, a)[0]))


#: instants the orbits are compared on, by cubic splines in time (over the window; every
#: run ends at the same t): 0.0015 L apart along the orbit, where the saved frames
#: lie about 0.05 L apart
ORBIT_SAMPLES = 4001


def _orbit(run: dict) -> np.ndarray:
    stop = float(run["t"][-1])
    return dense(run["t"], run["tip"], stop - WINDOW, stop, ORBIT_SAMPLES)


def whirl_table(rows: pd.DataFrame, store) -> tuple[pd.DataFrame, dict]:
    """The whirl study's runs judged on the scene's observables, and the reference.

    The reference amplitude and frequency are the Richardson limits in the node spacing
    ``1 / (nodes - 1)`` over the three finest node counts of the scheme with the most
    (the rule of ``vibench._extrapolate``, error estimate included); the reference
    orbit is that ladder's finest run's, with its own error estimate (see below)."""
    from vibench._extrapolate import richardson

    rows = rows[rows["status"] == "ok"] if len(rows) else rows
    found = store.histories(rows["cell_id"].dropna()) if len(rows) else {}
    runs = []
    for _, r in rows.iterrows():
        hist = found.get(r["cell_id"])
        if hist is None:
            continue
        t, tip = tip_path(hist)
        if not len(t):
            continue
        runs.append({"scheme": str(r["scheme"]), "nodes": int(r["nodes"]), "dt": r["dt"],
                     "t": t, "tip": tip, **limit_cycle(t, tip),
                     "cost_per_time_s": float(r["wall_time_s"]) / float(r["t_final"])})
    if not runs:
        return pd.DataFrame(columns=WHIRL_COLUMNS), {}
    # the reference ladder: among the (scheme, dt) with three node counts or more (or
    # else all), the one reaching the finest nodes, then the one at the smaller dt
    groups: dict[tuple, list] = {}
    for run in runs:
        groups.setdefault((run["scheme"], run["dt"]), []).append(run)
    rich = {k: g for k, g in groups.items() if len({r["nodes"] for r in g}) >= 3} or groups
    (_, dt_ref), mine = max(rich.items(), key=lambda kv: (
        max(r["nodes"] for r in kv[1]), -kv[0][1], len({r["nodes"] for r in kv[1]})))
    ladder = sorted(mine, key=lambda r: r["nodes"])
    finest = ladder[-1]
    ref: dict = {"scheme": finest["scheme"], "nodes": [r["nodes"] for r in ladder],
                 "dt": dt_ref}
    for q in ("amplitude", "frequency"):
        if len(ladder) >= 3:
            lim = richardson([1.0 / (r["nodes"] - 1) for r in ladder[-3:]],
                             [r[q] for r in ladder[-3:]])
            ref[q], ref[f"{q}_error"], ref[f"{q}_order"] = lim.value, lim.error, lim.order
        else:
            ref[q], ref[f"{q}_error"], ref[f"{q}_order"] = finest[q], math.nan, None
    # the reference orbit: the finest run's; its error estimate is how far it still is
    # from the limit by Richardson's rule, its distance from the rung before over
    # ((h_before / h_finest)^p - 1) with the frequency's observed order p (2 where none)
    ref_orbit = _orbit(finest)
    ref["orbit_error"] = math.nan
    if len(ladder) >= 2:
        prev = ladder[-2]
        order = ref.get("frequency_order") or 2.0
        ratio = ((finest["nodes"] - 1) / (prev["nodes"] - 1)) ** order
        ref["orbit_error"] = orbit_distance(_orbit(prev), ref_orbit) / (ratio - 1.0)
    margin = {"amplitude": ref["amplitude_error"] / abs(ref["amplitude"]),
              "frequency": ref["frequency_error"] / abs(ref["frequency"]),
              "orbit": ref["orbit_error"]}
    out = []
    for run in runs:
        err = {"amplitude": run["amplitude"] / ref["amplitude"] - 1,
               "frequency": run["frequency"] / ref["frequency"] - 1,
               "orbit": orbit_distance(_orbit(run), ref_orbit)}
        within = all(abs(e) <= TOL for e in err.values())
        # within even where the reference is off by its whole error estimate
        decided = all(abs(e) + (margin[q] if math.isfinite(margin[q]) else math.inf) <= TOL
                      for q, e in err.items())
        out.append({"scheme": run["scheme"], "nodes": run["nodes"], "dt": run["dt"],
                    "amplitude": run["amplitude"], "amplitude_error": err["amplitude"],
                    "frequency": run["frequency"], "frequency_error": err["frequency"],
                    "orbit_error": err["orbit"], "within": within, "decided": decided,
                    "cost_per_time_s": run["cost_per_time_s"]})
    table = pd.DataFrame(out, columns=WHIRL_COLUMNS).sort_values(
        ["scheme", "nodes"], kind="stable").reset_index(drop=True)
    return table, ref


# --- the study ------------------------------------------------------------------------


@final
class Scene(AbstractStudy):
    name: ClassVar[str] = "scene"
    title: ClassVar[str] = "What a scene needs"
    question: ClassVar[str] = (
        "For the observables a viewer or an engineer sees (the flutter onset, the whirling "
        "hose's limit cycle and path), what is the cheapest scheme, nodes and step that "
        "get them within 1%, and what does it cost per simulated second?")
    description: ClassVar[str] = (
        "flutter onset and whirling hose: the cheapest run within 1% on what is seen")
    order: ClassVar[int] = 15

    def searches(self, plan: Plan) -> list[Search]:
        if plan.quick or not plan.has_case(ONSET_CASE):
            return []
        return [onset_search(plan, self.name)]

    def blocks(self, rows, store):
        blocks: list = []
        ref = reference_of(_first(rows, task="extrapolate"))
        choice: list[dict] = []
        timed = timed_costs(store)
        alone = False
        if ref is not None:
            alone = with_timed(apparent(rows), timed)[1]
            blocks += self._onset(rows, ref, choice, timed if alone else None)
        whirl = rp.rows_of(store.table(), "whirl")
        table, wref = whirl_table(whirl, store)
        if len(table):
            blocks += _whirl_blocks(table, wref, choice)
        if choice:
            frame = pd.DataFrame(choice, columns=CHOICE_COLUMNS)
            blocks.insert(0, Table(frame))
            blocks.insert(0, Para(
                "The cheapest run per scene and model whose observables are within 1% "
                "(cost: wall time per simulated second, compile excluded; "
                + (f"the flutter onset's timed alone, the least of {COST_REPEATS} runs with "
                   f"the machine to itself (study `{COST_STUDY}`), the whirling hose's "
                   if alone else "")
                + "measured with the bench's two workers side by side):"))
            blocks.append(Image("scene-cost", "scene: cost per simulated second against "
                                "the worst observable error",
                                scene_chart(rows, ref, table, timed if alone else None)))
        # the onset's time runs that were not ok are in its table's notes (a dt past a
        # scheme's stability limit); the rest are listed
        tries = (rows["case"] == ONSET_CASE) & rows["scheme"].notna()
        return blocks + rp.failure_blocks(rows[~tries])

    def summary(self, rows, store):
        """Per scene, the cheapest run within 1% and what the cheapest run of each other
        family costs against it (a lower bound where no run of that family got there)."""
        parts = []
        ref = reference_of(_first(rows, task="extrapolate"))
        if ref is not None:
            app, alone = with_timed(apparent(rows), timed_costs(store))
            app = app[app["u_app"].notna() & ((app["u_app"] / ref[0] - 1).abs() <= TOL)
                      & app["cost_per_time_s"].notna()]
            if len(app):
                parts.append(_family_text(
                    "the flutter onset (u_cf within 1%"
                    + (f"; costs timed alone, study `{COST_STUDY}`)" if alone else ")"),
                    [(r["scheme"], r["nodes"], r["dt"], r["cost_per_time_s"], True)
                     for _, r in app.iterrows()]))
        table, _ = whirl_table(rp.rows_of(store.table(), "whirl"), store)
        if len(table):
            parts.append(_family_text(
                "the whirling hose (amplitude, frequency and orbit within 1%)",
                [(r["scheme"], r["nodes"], r["dt"], r["cost_per_time_s"], bool(r["within"]))
                 for _, r in table.iterrows()]))
        if not parts:
            return []
        return [Para("What a scene needs (study `scene`, cost: wall time per simulated "
                     "second): " + "; ".join(parts) + ".")]

    def _onset(self, rows, ref, choice, timed=None) -> list:
        u_ref, u_err = ref
        lin = rows[rows.get("task") == "stability"] if "task" in rows.columns else rows.iloc[:0]
        table = []
        for _, r in lin[lin["case"] == ONSET_CASE].iterrows():
            u = r.get("case_u_critical")
            table.append({"setup": _setup_of(r), "nodes": int(r["nodes"]), "u_critical": u,
                          "rel_error": (float(u) / u_ref - 1) if u is not None
                          and math.isfinite(float(u)) else math.nan,
                          "omega_critical": r.get("case_omega_critical"),
                          "kind": r.get("case_kind")})
        lin_table = pd.DataFrame(table, columns=ONSET_COLUMNS).sort_values(
            ["setup", "nodes"], kind="stable")
        app, alone = with_timed(apparent(rows), timed)
        blocks: list = [Para(
            f"Flutter onset (`{ONSET_CASE}`, beta = {FLUTTER_BETA:g}): the reference u_cf = "
            f"{u_ref:.7g} +- {u_err:.1g} (Richardson limit in nodes 17-129 and stiffness). "
            "The linear theory per setup and nodes (`soft`: EA = GA = 3e3, rhoI = 1e-4, the "
            "tube studies' time-integration setup; `stiff`: the case's EA = GA = 1e5, rhoI "
            "= 1e-5); rel_error against the reference:"), Table(lin_table)]
        soft33 = lin_table[(lin_table["setup"] == "soft") & (lin_table["nodes"] == max(NODES))]
        if len(soft33) and abs(float(soft33["rel_error"].iloc[0])) > TOL:
            w = soft33["omega_critical"].iloc[0]
            blocks.append(Para(
                f"Refined to {max(NODES)} nodes, the soft setup's first unstable mode is no "
                f"longer the bending flutter (omega_cf = {rp.fmt_value(w)}, u_cf "
                f"{rp.fmt_value(soft33['u_critical'].iloc[0])}): the soft regularization "
                "answers the scene on coarse meshes only; refining it needs the stiffer "
                "setup and its smaller steps."))
        if len(app):
            app = app.assign(rel_error=app["u_app"] / u_ref - 1)
            blocks += [Para("The time runs at the chosen nodes: per scheme and dt, the apparent "
                            "critical speed (the flutter study's bracketing, to "
                            f"{SEARCH_TOL:g}) against the reference, each ladder stopping "
                            "at the first dt that is not ok or leaves the 1%"
                            + (f"; cost_per_time_s timed alone (study `{COST_STUDY}`), "
                               "cost_side_by_side_s the median over the search's runs, "
                               "beside the bench's other cells" if alone else "")
                            + ":"),
                       Table(app)]
            best = cheapest_onset(rows, u_ref, timed)
            if best is not None:
                choice.append({"scene": "flutter onset", "scheme": best["scheme"],
                               "model": "planar", "nodes": best["nodes"], "dt": best["dt"],
                               "observable": "u_cf", "value": best["u_app"],
                               "reference": u_ref, "rel_error": best["u_app"] / u_ref - 1,
                               "within": True, "cost_per_time_s": best["cost_per_time_s"],
                               "note": ""})
                blocks += _spatial_blocks(rows, best, u_ref, choice, timed)
        return blocks


@final
class SceneCost(AbstractStudy):
    """The flutter onset's costs timed alone (``cost_search``): the scene study's
    candidates run again, one at a time, with the machine to themselves."""

    name: ClassVar[str] = COST_STUDY
    title: ClassVar[str] = "What a scene costs, timed alone"
    question: ClassVar[str] = (
        "What does each of the flutter onset's candidate runs cost per simulated second "
        "with the machine to itself, and how far off was the cost measured beside the "
        "bench's other cells?")
    description: ClassVar[str] = "flutter onset: the scene study's candidates timed alone"
    order: ClassVar[int] = 16
    timing: ClassVar[bool] = True

    def searches(self, plan: Plan) -> list[Search]:
        if plan.quick or not plan.has_case(ONSET_CASE):
            return []
        return [cost_search(plan, self.name)]

    def blocks(self, rows, store):
        scene = rp.rows_of(store.table(), Scene.name)
        side = {_key(ONSET_CASE, r["scheme"], r["nodes"], r["dt"]): r["cost_per_time_s"]
                for _, r in apparent(scene).iterrows()} if len(scene) else {}
        runs = scene[(scene["case"] == SPATIAL_CASE) & scene["scheme"].notna()
                     & scene["status"].astype(object).eq("ok")] if len(scene) else scene
        for _, r in runs.iterrows():
            side[_key(r["case"], r["scheme"], r["nodes"], r["dt"])] = (
                float(r["wall_time_s"]) / float(r["t_final"]))
        out = []
        for key, alone in sorted(timed_costs(store).items()):
            other = side.get(key, math.nan)
            out.append({"case": key[0], "scheme": key[1], "nodes": key[2], "dt": key[3],
                        "cost_alone_s": alone, "cost_side_by_side_s": other,
                        "side_by_side_over_alone": other / alone})
        blocks: list = []
        if out:
            frame = pd.DataFrame(out)
            spread = frame["side_by_side_over_alone"].dropna()
            blocks += [Para(
                f"Per candidate of the `{Scene.name}` study: its wall time per simulated "
                f"second alone (the least of {COST_REPEATS} runs, at the reference u_cf; "
                "the 3-D run below it) and the median over its search's runs beside the "
                "bench's other cells"
                + (f" (side by side over alone: {spread.min():.2g} to {spread.max():.2g}, "
                   f"median {spread.median():.2g})" if len(spread) else "")
                + f". The `{Scene.name}` study's verdict uses the costs alone:"),
                Table(frame)]
        return blocks + rp.failure_blocks(rows)


def _family_text(scene_name: str, runs: list[tuple]) -> str:
    """``runs``: (scheme, nodes, dt, cost per simulated second, within)."""
    ok = [r for r in runs if r[4]]
    if not ok:
        return f"for {scene_name} no run got within the tolerance"
    best = min(ok, key=lambda r: r[3])
    text = (f"for {scene_name} the cheapest is `{best[0]}` at {best[1]} nodes and dt = "
            f"{best[2]:g}, {rp.fmt_value(best[3])} s")
    mine = family_of(best[0])
    others = []
    for fam in sorted({family_of(r[0]) for r in runs} - {mine}):
        theirs = [r for r in runs if family_of(r[0]) == fam]
        within = [r for r in theirs if r[4]]
        pick = min(within or theirs, key=lambda r: r[3])
        ratio = pick[3] / best[3]
        others.append(f"the cheapest {fam} run (`{pick[0]}`, {pick[1]} nodes, dt = "
                      f"{pick[2]:g}) costs "
                      + (f"{ratio:.2g} times as much" if within else
                         f"more than {ratio:.2g} times as much (none got within; its cheapest "
                         "run, short of the nodes the scene needs, is a lower bound)")
                      + (f", within a rerun's timing spread ({TIMING_SPREAD:g}x): neither "
                         "family is the cheaper here" if within and ratio < TIMING_SPREAD
                         else ""))
    return text + ("; " + ", ".join(others) if others else "")


def _spatial_blocks(rows, best, u_ref, choice, timed=None) -> list:
    spatial = rows[rows["case"] == SPATIAL_CASE]
    lin = spatial[spatial["scheme"].isna()] if len(spatial) else spatial
    run = spatial[spatial["scheme"].notna()] if len(spatial) else spatial
    if lin.empty:
        return []
    u = rp.floats(lin, "case_u_critical").iloc[0]
    cost, base = math.nan, best["cost_per_time_s"]
    if len(run) and run["status"].iloc[0] == "ok":
        r = run.iloc[0]
        cost = float(r["wall_time_s"]) / float(r["t_final"])
        alone = (timed or {}).get(_key(SPATIAL_CASE, r["scheme"], r["nodes"], r["dt"]))
        if alone is not None:
            cost = alone
        else:  # measured side by side: against the planar run's cost measured so too
            base = best.get("cost_side_by_side_s", base)
    choice.append({"scene": "flutter onset", "scheme": best["scheme"], "model": "3-D (SE(3))",
                   "nodes": best["nodes"], "dt": best["dt"], "observable": "u_cf",
                   "value": u, "reference": u_ref, "rel_error": u / u_ref - 1,
                   "within": bool(abs(u / u_ref - 1) <= TOL), "cost_per_time_s": cost,
                   "note": "u_cf of its linear theory; cost of a run below it"})
    ratio = cost / base if math.isfinite(cost) else math.nan
    return [Para(
        f"The same scene on the 3-D model (`{SPATIAL_CASE}`, gravity 0, started in the plane, "
        f"{best['nodes']} nodes, the soft setup): u_cf = {rp.fmt_value(u)} "
        f"({u / u_ref - 1:+.2g} from the reference); `{best['scheme']}` at dt = "
        f"{rp.fmt_value(best['dt'])} costs {rp.fmt_value(ratio)} times the planar model per "
        "simulated second for the same answer.")]


def _whirl_blocks(table: pd.DataFrame, ref: dict, choice: list) -> list:
    nodes = ", ".join(str(n) for n in ref["nodes"][-3:])
    text = (f"The whirling hose (`{SPATIAL_CASE}` at its defaults, the `whirl` study's runs, "
            f"t = 0 to {WHIRL_T:g}): the limit cycle over its last {WINDOW:g} time unit. "
            f"Reference amplitude {ref['amplitude']:.5g} +- {ref['amplitude_error']:.1g} and "
            f"frequency {ref['frequency']:.5g} +- {ref['frequency_error']:.1g} (Richardson "
            f"limits in the node spacing over `{ref['scheme']}` at dt = {ref['dt']:g}, nodes "
            f"{nodes}); the reference orbit is the finest run's, +- {ref['orbit_error']:.2g} L "
            "(its distance from the rung before, scaled by Richardson's rule to how far it "
            "still is from the limit). "
            "orbit_error: the largest distance between a run's orbit and the reference's "
            "(symmetric Hausdorff, in L, both resampled on the same instants); `within`: "
            "every error at most 1%; `decided`: still so if the reference were off by its "
            "whole error estimate.")
    blocks: list = [Para(text), Table(table)]
    ok = table[table["within"]]
    if len(ok):
        best = ok.loc[ok["cost_per_time_s"].idxmin()]
        worst = max(abs(best["amplitude_error"]), abs(best["frequency_error"]))
        sure = "decided" if best["decided"] else "within 1% but not beyond the reference's error"
        choice.append({"scene": "whirling hose", "scheme": best["scheme"],
                       "model": "3-D (SE(3))", "nodes": best["nodes"], "dt": best["dt"],
                       "observable": "amplitude, frequency, orbit",
                       "value": best["frequency"], "reference": ref["frequency"],
                       "rel_error": worst, "within": True,
                       "cost_per_time_s": best["cost_per_time_s"],
                       "note": f"value: the frequency; orbit {best['orbit_error']:.2g} L; {sure}"})
    else:
        blocks.append(Para("No run meets all three tolerances."))
    for scheme, g in table.groupby("scheme"):
        if g["within"].any():
            continue
        blocks.append(Para(
            f"`{scheme}` meets them at none of the node counts it ran "
            f"({', '.join(str(n) for n in sorted(set(g['nodes'])))}); its cheapest run costs "
            f"{rp.fmt_value(g['cost_per_time_s'].min())} s per simulated second there, a lower "
            "bound on its cost at the nodes the scene needs (the spatial error is the "
            "semi-discrete model's, the same under every scheme at the same nodes)."))
    return blocks


def scene_chart(rows, ref, whirl: pd.DataFrame, timed: dict | None = None):
    """Cost per simulated second against the worst observable error, per scene (the
    onset's costs timed alone where ``timed`` has them all)."""
    from matplotlib.figure import Figure

    from vibench._plotting import scheme_color, scheme_marker

    fig = Figure(figsize=(11.0, 4.2), layout="constrained")
    panels = []
    if ref is not None:
        app, _ = with_timed(apparent(rows), timed)
        if len(app):
            app = app.assign(err=(app["u_app"] / ref[0] - 1).abs())
            panels.append(("flutter onset: |u_app / u_cf - 1|", app, "err"))
    if len(whirl):
        w = whirl.assign(err=np.maximum.reduce([whirl["amplitude_error"].abs(),
                                                whirl["frequency_error"].abs(),
                                                whirl["orbit_error"]]))
        panels.append(("whirling hose: worst of amplitude, frequency, orbit", w, "err"))
    for i, (title, df, col) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1)
        df = df[df[col].notna() & (df[col] > 0) & df["cost_per_time_s"].notna()]
        for scheme, g in df.groupby("scheme"):
            ax.scatter(g[col], g["cost_per_time_s"], color=scheme_color(scheme),
                       marker=scheme_marker(scheme), label=scheme, s=30)
            for _, r in g.iterrows():
                ax.annotate(f"{int(r['nodes'])}, {r['dt']:g}", (r[col], r["cost_per_time_s"]),
                            fontsize="xx-small", xytext=(3, 3), textcoords="offset points")
        ax.axvline(TOL, color="0.5", ls="--", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(title.split(": ")[1] + " (dashed: 1%)")
        ax.set_ylabel("wall time per simulated second (s)")
        ax.set_title(title.split(": ")[0] + " (labels: nodes, dt)", fontsize="medium")
        if len(df):
            ax.legend(fontsize="x-small")
    return fig


def _first(rows: pd.DataFrame, task: str) -> dict | None:
    if "task" not in rows.columns:
        return None
    got = rows[rows["task"] == task]
    return got.iloc[0].to_dict() if len(got) else None


def _setup_of(row) -> str:
    """``soft`` or ``stiff``: which of ``SETUPS`` a row ran (by its axial stiffness)."""
    import json

    p = row.get("params")
    p = json.loads(p) if isinstance(p, str) else (p or {})
    soft = dict(SETUPS["soft"])["EA"]
    return "soft" if math.isclose(float(p.get("EA", math.nan)), soft) else "stiff"
