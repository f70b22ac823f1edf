"""Run a grid of cells into a result store, resuming from the cells already there."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from pathlib import Path

import pandas as pd

from vibench._bench import DT_LIMIT_NODES, EXPENSIVE, QUICK_TUBE, SCHEMES, dt_limit, grid
from vibench._results import ResultStore, cell_id
from vibench._runner import run_cell

#: u_cf(beta) of the cantilever for the report's chart, at these nodes and betas
BETAS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
BETA_NODES = 32


def flutter_curve(out: Path, quick: bool = False) -> Path:
    """``stability.csv``: u_cf(beta) from the linear stability tool (kept once computed)."""
    from vibench._runner import make_case

    path = Path(out) / "stability.csv"
    nodes, betas = (6, (0.2,)) if quick else (BETA_NODES, BETAS)
    if path.exists():
        old = pd.read_csv(path)
        if list(old["beta"]) == list(betas) and set(old["nodes"]) == {nodes}:
            return path
    rows = []
    for beta in betas:
        st = make_case("cantilever-flutter", nodes, {"beta": beta}).stability()
        rows.append({"beta": beta, "u_critical": st["u_critical"],
                     "omega_critical": st["omega_critical"], "kind": st["kind"],
                     "nodes": nodes})
    tmp = path.with_suffix(".tmp")
    pd.DataFrame(rows).to_csv(tmp, index=False)
    tmp.replace(path)
    return path


def sweep(out: Path, quick: bool = False, cells=None) -> int:
    """Compute every cell not yet stored, then write the report.  Returns an exit code."""
    store = ResultStore(out)
    default_grid = cells is None
    cells = grid(quick) if cells is None else cells
    store.write_provenance({"grid": "quick" if quick else "default", "cells": len(cells)})
    todo = [c for c in cells if not store.has(cell_id(c.config()))]
    print(f"vibench bench: {len(cells)} cells, {len(cells) - len(todo)} stored, "
          f"{len(todo)} to run -> {out}", file=sys.stderr)
    t0 = time.perf_counter()
    with _interruptible() as interrupted:
        _run_cells(store, todo, t0, interrupted)
        if default_grid:
            t1 = time.perf_counter()
            _dt_limits(store, quick, interrupted)
            flutter_curve(out, quick)
            print(f"vibench bench: dt limits and u_cf(beta) ({time.perf_counter() - t1:.0f} s)",
                  file=sys.stderr)
        if interrupted["set"]:
            raise KeyboardInterrupt
    from vibench._report import write_report

    for path in write_report(out).values():
        print(path)
    return 0


@contextlib.contextmanager
def _interruptible():
    """Ctrl-C between cells always stops the sweep.

    A KeyboardInterrupt that lands in a callback the interpreter runs on its own
    (JAX's garbage-collection hook, for one) is printed and dropped; the handler
    also sets a flag that the loop checks after every cell.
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


def _run_cells(store: ResultStore, todo, t0: float, interrupted) -> None:
    for i, cell in enumerate(todo, 1):
        if interrupted["set"]:
            raise KeyboardInterrupt
        row, history = run_cell(cell)
        row["cell_id"] = cell_id(cell.config())
        store.add(row, history)
        print(f"[{i}/{len(todo)}] {cell.study:11s} {cell.case:12s} {cell.scheme:17s} "
              f"dt={row['dt']:.3g} {row['status']} ({time.perf_counter() - t0:.0f} s)",
              file=sys.stderr)
    if interrupted["set"]:
        raise KeyboardInterrupt


def _dt_limits(store: ResultStore, quick: bool, interrupted) -> None:
    """The adaptive dt-limit study: each try is a stored cell, so it resumes too."""

    def run(cell):
        if interrupted["set"]:
            raise KeyboardInterrupt
        cid = cell_id(cell.config())
        if not store.has(cid):
            row, history = run_cell(cell)
            row["cell_id"] = cid
            store.add(row, history)
        return store._read_cell(store._cell_path(cid))["status"]

    schemes = QUICK_TUBE if quick else [s for s in SCHEMES if s not in EXPENSIVE]
    for nodes in DT_LIMIT_NODES[:1] if quick else DT_LIMIT_NODES:
        for s in schemes:
            dt_limit(run, s, nodes, tries=2 if quick else 10)
