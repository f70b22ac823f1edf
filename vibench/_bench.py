"""The bench: the studies plan cells, an executor runs them, the store keeps the rows.

``bench()`` asks every selected study (entry-point group ``vibench.studies``)
for its cells and searches, drops the cells already stored by the current
code, groups the rest into batches that share compiled executables (same
task, case, scheme and nodes: a dt ladder is one batch, compiled once), and
runs them on an executor (``vibench._executors``), searches first and the
costliest batches next.  Studies marked ``timing`` run after all others, one
batch at a time, with the machine to themselves (on the quick grid, a smoke test
whose timings mean nothing, beside the others).  Run two at a time, one per core,
the long-time study's times came out 11% slower in the median and up to 1.9x on
the 64-node rod, unevenly across schemes (two serial runs differ by 0.5x to 1.4x,
median 0.98).  Their references are solved,
and their executables (those of their cells and of their searches' first
rounds) compiled into the persistent cache by one-step ``warm`` runs whose rows
are dropped, beside the other cells, so that a timed batch loads its
executables instead of compiling them.  Rows are appended to the
store as they arrive; a row for a cell already stored by the same code in this
run (a task run twice) is skipped.  At the end the store is compacted, its
views are written and the report is rebuilt.

A whole run (no ``--study``, ``--scheme`` or ``--case`` subset) retires the rows
of cells that are no longer in the grid into ``retired.jsonl``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from vibench import _registry
from vibench._executors import Executor, Handle, SerialExecutor
from vibench._interfaces import BadInput
from vibench._results import ResultStore, _from_json, cell_id
from vibench._runner import Cell, code_version
from vibench._study import AbstractStudy, Plan, check_names
from vibench._worker import memory_bound_mb, peak_mb


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def make_plan(quick: bool = False, schemes=None, cases=None, full: bool = False) -> Plan:
    if quick and full:
        raise BadInput("--quick and --full are two grids; choose one (or neither: the default)")
    chosen = check_names("scheme", schemes)
    check_names("case", cases)
    loaded = _registry.available("scheme")
    return Plan(quick, {n: cls() for n, cls in loaded.items() if chosen is None or n in chosen},
                None if cases is None else frozenset(cases), full=full)


def grid_name(quick: bool = False, full: bool = False) -> str:
    return "quick" if quick else "full" if full else "default"


def studies(names=None) -> list[AbstractStudy]:
    chosen = check_names("study", names)
    found = _registry.available("study")
    return [cls() for n, cls in sorted(found.items(), key=lambda kv: (kv[1].order, kv[0]))
            if chosen is None or n in chosen]


#: with nothing finished for this long, the bench says what is still running
HEARTBEAT_S = 60.0


def _batch_key(cell: Cell) -> tuple:
    return (cell.task, cell.case, cell.scheme or "", cell.nodes or 0)


#: the tasks whose cost the step count does not tell and which can take a minute: a timing
#: study's reference (a Dopri8 solve at rtol 1e-12 to its horizon, 5 to 45 s) and the
#: linear theory's scans and extrapolations in nodes (the 3-D hose's took 72 s)
LEADING_TASKS = frozenset({"reference", "extrapolate", "stability"})


def _leads(cells: list[Cell]) -> bool:
    """Whether a batch starts before the searches and the other batches (``LEADING_TASKS``):
    one such cell started last is the bench's tail, while two workers share everything else."""
    return any(c.task in LEADING_TASKS for c in cells)


def _cost(cells: list[Cell]) -> float:
    """A rough size of a batch, to start the longest first (the leading ones by their nodes)."""
    return sum((c.steps or 10_000) * (c.nodes or 16) * max(c.repeats, 1) for c in cells)


def batches(cells: list[Cell]) -> list[list[Cell]]:
    """Cells grouped by the executable they share: the leading ones (``_leads``) first, then
    the costliest."""
    groups: dict[tuple, list[Cell]] = {}
    for c in cells:
        groups.setdefault(_batch_key(c), []).append(c)
    return sorted(groups.values(), key=lambda b: (not _leads(b), -_cost(b), _batch_key(b[0])))


@dataclasses.dataclass
class Tally:
    ran: int = 0
    skipped_duplicates: int = 0
    failed: int = 0
    #: rows by status (ok, unstable, failed)
    statuses: Counter = dataclasses.field(default_factory=Counter)
    compile_s: float = 0.0
    run_s: float = 0.0
    #: compile time of the warm runs (their rows are dropped)
    warm_s: float = 0.0
    #: per worker process (pid): its peak resident memory (MB) and how many times it
    #: dropped its compiled executables at the memory bound, or was replaced by a fresh
    #: process there (``vibench._worker``): batches that ended over the bound
    worker_peak_mb: dict = dataclasses.field(default_factory=dict)
    releases: int = 0
    recycles: int = 0


class _Engine:
    """Runs batches and searches on an executor, storing rows as they arrive."""

    def __init__(self, store: ResultStore, executor: Executor, keep_history: set[str],
                 version: Callable[[Cell], str], total: int, log=_log):
        self.store, self.executor, self.keep_history = store, executor, keep_history
        self.version, self.total, self.log = version, total, log
        self.tally = Tally()
        self.searched = 0
        self.done_here: set[str] = set()
        self.asked: set[str] = set()  # every cell a search asked for
        self.warned = False
        self.t0 = time.perf_counter()
        self.interrupted = {"set": False}

    # --- one phase -----------------------------------------------------------------

    def run(self, todo: list[Cell], searches: list, width: int) -> None:
        queue = batches(todo)
        flying: list[Handle] = []
        rounds: dict[int, dict] = {}  # search index -> its round: cells and rows

        def ask(k: int, rows: list[dict] | None) -> None:
            """Advance search ``k``; submit what it asks for (stored cells answer at once)."""
            gen = searches[k]
            while True:
                try:
                    cells = next(gen) if rows is None else gen.send(rows)
                except StopIteration:
                    rounds.pop(k, None)
                    return
                ids = [c.id for c in cells]
                self.asked.update(ids)
                missing = [c for c, i in zip(cells, ids, strict=True)
                           if not self.store.has(i, self.version(c))]
                if not missing:
                    rows = [self.store.get(i) for i in ids]
                    continue
                rounds[k] = {"ids": ids}
                self.searched += len(missing)  # cells a search adds to the plan as it goes
                for batch in batches(missing):
                    flying.append(self._submit(batch, tag=k))
                return

        # the leading batches, then the searches' first rounds (their later rounds are
        # submitted as the rows they wait for arrive), then the other batches, costliest first
        lead = sum(1 for b in queue if _leads(b))
        queue[lead:lead] = [("search", k) for k in range(len(searches))]
        while queue or flying:
            while queue and len(flying) < width:
                item = queue.pop(0)
                if isinstance(item, tuple) and item[0] == "search":
                    ask(item[1], None)
                else:
                    flying.append(self._submit(item))
            if not flying:
                continue
            done = self.executor.wait(flying, timeout=HEARTBEAT_S)
            if not done:  # a long cell or search round: say what is still running
                names = sorted({f"{c.study}/{c.case}/{c.scheme or 'linear theory'}"
                                for h in flying for c in h.cells})  # type: ignore[attr-defined]
                self.log(f"vibench bench: still running after "
                         f"{time.perf_counter() - self.t0:.0f} s: " + ", ".join(names[:4])
                         + (f" and {len(names) - 4} more" if len(names) > 4 else ""))
            for h in done:
                flying.remove(h)
                self._receive(h)
                k = h.tag
                if k is None or k not in rounds:
                    continue
                ids = rounds[k]["ids"]
                if all(self.store.has(i) for i in ids) and not any(
                        f.tag == k for f in flying):
                    ask(k, [self.store.get(i) for i in ids])
            if self.interrupted["set"]:
                raise KeyboardInterrupt

    def _submit(self, batch: list[Cell], tag=None) -> Handle:
        payload = json.dumps([c.config() for c in batch], allow_nan=False)
        h = self.executor.submit(payload, tag)
        h.cells = batch  # type: ignore[attr-defined]
        return h

    def _receive(self, h: Handle) -> None:
        cells: list[Cell] = h.cells  # type: ignore[attr-defined]
        if h.error is not None:  # the batch never produced rows: each cell says why
            results = [self._failed_result(c, h.error) for c in cells]
        else:
            results = _from_json(json.loads(h.result))
        worker = results[0].get("worker") if results else None
        if worker:  # one batch, one worker
            peaks = self.tally.worker_peak_mb
            peaks[worker["pid"]] = max(peaks.get(worker["pid"], 0.0), worker["peak_mb"])
            self.tally.releases += bool(worker["released"])
            self.tally.recycles += bool(worker.get("retired"))
            if worker.get("retired") or worker["released"]:
                c = cells[0]
                self.log(f"vibench bench: worker {worker['pid']} at {worker['resident_mb']:.0f}"
                         f" MB after {c.study}/{c.case}/{c.scheme or 'linear theory'} "
                         f"(peak {worker['peak_mb']:.0f} MB): "
                         + ("replaced by a fresh process" if worker.get("retired")
                            else "its executables dropped"))
        for cell, res in zip(cells, results, strict=True):
            self._store(cell, res)

    def _failed_result(self, cell: Cell, err: BaseException) -> dict:
        from vibench._runner import _base_row

        row = _base_row(cell, None, cell.dt, cell.steps)
        row.update(status="failed", reason=f"worker: {type(err).__name__}: {err}"[:300],
                   cell_id=cell.id, code_version=self.version(cell))
        return {"row": row, "history": None}

    def _store(self, cell: Cell, res: dict) -> None:
        row, text = res["row"], res.get("history")
        cid = row["cell_id"]
        if cell.task == "reference":  # solved ahead for a timing study: kept on disk only
            self.log(f"[ref] {cell.study:14s} {cell.case:18s} reference to t = {cell.dt:g} "
                     f"{row.get('status')} ({row.get('wall_time_s') or 0:.1f} s)")
            return
        if cell.task == "warm":  # compiled ahead for a timing study: the row is dropped
            self.tally.warm_s += row.get("compile_time_s") or 0.0
            return
        if cid in self.done_here and self.store.has(cid, row.get("code_version")):
            self.tally.skipped_duplicates += 1
            return
        made_by = row.get("code_version")
        if made_by is not None and made_by != self.version(cell) and not self.warned:
            self.warned = True
            self.log(f"vibench bench: a worker ran other code than this driver (cell {cid}: "
                     f"{made_by} against {self.version(cell)}); its rows are stored as made, "
                     "and the next run recomputes them")
        history = None
        if text and cell.study in self.keep_history:
            import io

            history = pd.read_csv(io.StringIO(text))
        self.store.add(row, history)
        self.done_here.add(cid)
        t = self.tally
        t.ran += 1
        t.failed += row.get("status") != "ok"
        t.statuses[str(row.get("status"))] += 1
        t.compile_s += row.get("compile_time_s") or 0.0
        t.run_s += row.get("wall_time_s") or 0.0
        elapsed = time.perf_counter() - self.t0
        eta, total = "", self.total + self.searched
        if t.ran < total:
            eta = f", ~{elapsed / t.ran * (total - t.ran):.0f} s left for the planned cells"
        # searches (a bisection) plan their cells as they go: the total grows with them
        more = "+" if self.searched else ""
        dt = "" if row.get("dt") is None else f" dt={row['dt']:.3g}"
        self.log(f"[{t.ran}/{total}{more}] {cell.study:14s} {cell.case:18s} "
                 f"{cell.scheme or '(linear theory)':22s}{dt} {row.get('status')} "
                 f"({elapsed:.0f} s{eta})")


@contextlib.contextmanager
def _interruptible():
    """Ctrl-C between batches always stops the bench.

    A KeyboardInterrupt that lands in a callback the interpreter runs on its own
    (JAX's garbage-collection hook, for one) is printed and dropped; the handler
    also sets a flag that the loop checks after every batch.
    """
    flag = {"set": False}
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield flag  # SIGINT ignored or handled elsewhere: leave it alone
        return

    def handler(signum, frame):
        flag["set"] = True
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def bench(out: str | Path, *, quick: bool = False, study_names=None, schemes=None, cases=None,
          executor: Executor | None = None, log=_log, report: bool = True,
          full: bool = False) -> int:
    """Run every planned cell not yet stored by the current code; write views and report."""
    plan = make_plan(quick, schemes, cases, full)
    chosen = studies(study_names)
    whole = study_names is None and schemes is None and cases is None
    executor = executor or SerialExecutor()
    store = ResultStore(out)
    if store.rejected:
        log(f"vibench bench: {len(store.rejected)} unreadable line(s) of {store.rows_path} set "
            "aside into rejected.jsonl; their cells are recomputed")
    t_start = time.perf_counter()
    static: dict[str, Cell] = {}
    searches: dict[bool, list] = {False: [], True: []}
    for study in chosen:
        for c in study.cells(plan):
            static.setdefault(c.id, c)
        searches[study.timing and not quick] += study.searches(plan)

    versions: dict[tuple, str] = {}

    def version(cell: Cell) -> str:
        key = (cell.task, cell.case, cell.nodes, cell.params, cell.scheme, cell.reference)
        if key not in versions:
            versions[key] = code_version(cell)
        return versions[key]

    # the quick grid is a smoke test and CI's regression gate: its timings mean nothing,
    # so its timing studies run beside the other cells
    timing = set() if quick else {s.name for s in chosen if s.timing}
    # and their searches' first rounds (a later round changes dt or the tolerance only)
    first = [c for c in _first_rounds([s for s in chosen if s.name in timing], plan)
             if not store.has(c.id, version(c))]
    # the references of the timing studies' runs (their cells' and their searches' first
    # rounds', whose later rounds end at the same time) are solved beside the other cells,
    # so that a timed batch never waits on one (they are kept on disk, not as rows)
    refs = {}
    for c in list(static.values()) + first:
        if c.study in timing and c.reference and c.task == "run":
            case = plan.case(c.case, c.nodes, c.params)
            dt = case.default_dt if c.dt is None else c.dt
            steps = case.default_steps if c.steps is None else c.steps
            ref = Cell(c.case, None, nodes=c.nodes, dt=float(f"{dt * steps:.12g}"),
                       params=c.params, task="reference", study=c.study)
            refs.setdefault(ref.id, ref)
    todo, stale = [], Counter()
    for cid, c in static.items():
        row = store.get(cid)
        if row is not None and row.get("code_version") == version(c):
            continue
        if row is not None:
            stale[c.scheme or f"{c.case} (linear theory)"] += 1
        todo.append(c)
    warm = _warm_cells([c for c in todo if c.study in timing] + first, plan)
    n_search = len(searches[False]) + len(searches[True])
    log(f"vibench bench: {len(chosen)} studies, {len(static)} cells and {n_search} searches "
        f"({grid_name(quick, full)} grid); {len(static) - len(todo)} stored, "
        f"{len(todo)} to run -> {out}")
    if stale:
        log(f"vibench bench: {sum(stale.values())} stored cells were made by code that has "
            "changed since and are recomputed: "
            + ", ".join(f"{k} {v}" for k, v in sorted(stale.items())))
    keep = {s.name for s in chosen if s.histories}
    engine = _Engine(store, executor, keep, version, len(todo), log)
    phases: dict[str, float] = {}
    completed = False
    try:
        with _interruptible() as flag, executor:
            engine.interrupted = flag
            t = time.perf_counter()
            engine.run([c for c in todo if c.study not in timing] + list(refs.values())
                       + warm, searches[False], executor.width)
            phases["parallel_s"] = time.perf_counter() - t
            t = time.perf_counter()
            engine.run([c for c in todo if c.study in timing], searches[True], 1)
            phases["timing_s"] = time.perf_counter() - t
        completed = True
    finally:
        # only a complete whole run knows which cells the grid has: retire the others then
        retired = store.compact(keep=_planned_ids(static, engine) if whole and completed
                                else None)
        if retired:
            log(f"vibench bench: {retired} stored rows are no longer in the grid: moved to "
                f"{ResultStore.RETIRED}")
    tally = engine.tally
    counts = ", ".join(f"{n} {k}" for k, n in sorted(tally.statuses.items())) or "none"
    log(f"vibench bench: {tally.ran} cells run ({counts}; "
        f"{tally.skipped_duplicates} duplicates skipped) in {time.perf_counter() - t_start:.0f} s"
        f": compile {tally.compile_s:.0f} s, run {tally.run_s:.0f} s"
        + (f" (and {tally.warm_s:.0f} s compiling the timing studies' executables ahead)"
           if tally.warm_s else ""))
    if tally.worker_peak_mb:
        log(f"vibench bench: {len(tally.worker_peak_mb)} worker processes, peak "
            f"{max(tally.worker_peak_mb.values()):.0f} MB resident"
            + (f"; {tally.recycles} replaced at the "
               f"{memory_bound_mb(executor.name == 'pool'):.0f} MB bound"
               if tally.recycles else "")
            + (f"; {tally.releases} dropped their executables there" if tally.releases else ""))
    this = {"executor": executor.name, "workers": executor.width,
            "warm_compile_s": round(tally.warm_s, 1),
            "worker_peak_mb": max(tally.worker_peak_mb.values(), default=None),
            "driver_peak_mb": round(peak_mb(), 1),
            "worker_memory_bound_mb": memory_bound_mb(executor.name == "pool"),
            "worker_releases": tally.releases,
            "worker_recycles": tally.recycles,
            "worker_processes": len(tally.worker_peak_mb),
            **{k: round(v, 1) for k, v in phases.items()}}
    # a whole run over an empty store made every row; any other run added to them
    store.write_views(_run_record(store.read_provenance(), this,
                                  whole and len(todo) == len(static), grid_name(quick, full),
                                  {"studies": study_names, "schemes": schemes, "cases": cases,
                                   "cells_run": tally.ran}))
    if report:
        from vibench._report import write_report

        for path in write_report(out).values():
            print(path)
    return 0


def _run_record(previous: dict, this: dict, complete: bool, grid: str, subset: dict) -> dict:
    """The provenance's record of the runs that made the store.

    ``bench``: the figures (phases, memory, workers) of the last ``complete`` run, one
    that ran the whole grid with nothing stored.  A later run that adds rows (a subset,
    ``--study``, ``--scheme`` or ``--case``, or a whole run that recomputes the cells
    whose code changed) adds its own, with what it chose, to ``subset_runs`` and keeps
    ``bench`` as it was, so that adding a few rows to a store does not pass their
    seconds off as the whole bench's; a run that ran nothing (a fresh clone of a
    current store) leaves the record as it was."""
    if complete or not previous.get("bench") or previous.get("grid") != grid:
        return {"grid": grid, "bench": this}
    keep = {k: previous[k] for k in ("grid", "bench", "subset_runs") if k in previous}
    if not subset.get("cells_run"):
        return keep
    chosen = {k: list(v) for k, v in subset.items() if k != "cells_run" and v is not None}
    runs = list(previous.get("subset_runs") or [])
    runs.append({**chosen, "cells_run": subset.get("cells_run"), **this})
    return {**keep, "subset_runs": runs}


def _warm_cells(timed: list[Cell], plan: Plan) -> list[Cell]:
    """One-step runs that compile the executables of ``timed`` (one per executable).

    An executable is fixed by the case's shape and parameters, the scheme, the saved
    frames and whether the run is adaptive; dt and the step count are traced.  None
    without a persistent cache (nothing would carry them to the timed run's process), and
    none for a peer code (nothing compiled).
    """
    from vibench._jax import cache_dir
    from vibench._runner import choose_frames

    if cache_dir() is None:
        return []
    out: dict[tuple, Cell] = {}
    for c in timed:
        if c.task != "run" or c.scheme is None or _registry.scheme(c.scheme).peer:
            continue
        case = plan.case(c.case, c.nodes, c.params)
        steps = case.default_steps if c.steps is None else c.steps
        frames = choose_frames(steps, case.model.n_dof) if c.frames is None else c.frames
        key = (c.case, c.scheme, c.nodes, c.params, frames, c.rtol is not None,
               c.atol is not None, c.max_steps)
        out.setdefault(key, dataclasses.replace(c, steps=1, frames=frames, reference=False,
                                                repeats=1, task="warm"))
    return list(out.values())


def _first_rounds(chosen: list[AbstractStudy], plan: Plan) -> list[Cell]:
    """The cells each search of the studies asks for first (fresh generators, closed after)."""
    out: list[Cell] = []
    for study in chosen:
        for gen in study.searches(plan):
            try:
                out += list(next(gen))
            except StopIteration:
                pass
            finally:
                gen.close()
    return out


def _planned_ids(static: dict, engine: _Engine) -> set[str]:
    """The cells of this grid: the static ones and every search try asked for now."""
    return set(static) | engine.asked


__all__ = ["bench", "batches", "cell_id", "make_plan", "studies"]
