"""Run a grid of cells into a result store, resuming from the cells already there."""

from __future__ import annotations

import sys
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
    for i, cell in enumerate(todo, 1):
        row, history = run_cell(cell)
        row["cell_id"] = cell_id(cell.config())
        store.add(row, history)
        print(f"[{i}/{len(todo)}] {cell.study:11s} {cell.case:12s} {cell.scheme:17s} "
              f"dt={row['dt']:.3g} {row['status']} ({time.perf_counter() - t0:.0f} s)",
              file=sys.stderr)
    if default_grid:
        t1 = time.perf_counter()
        _dt_limits(store, quick)
        flutter_curve(out, quick)
        print(f"vibench bench: dt limits and u_cf(beta) ({time.perf_counter() - t1:.0f} s)",
              file=sys.stderr)
    from vibench._report import write_report

    for path in write_report(out).values():
        print(path)
    return 0


def _dt_limits(store: ResultStore, quick: bool) -> None:
    """The adaptive dt-limit study: each try is a stored cell, so it resumes too."""

    def run(cell):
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
