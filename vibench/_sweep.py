"""Run a grid of cells into a result store, resuming from the cells already there."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from vibench._bench import grid
from vibench._results import ResultStore, cell_id
from vibench._runner import run_cell


def sweep(out: Path, quick: bool = False, cells=None) -> int:
    """Compute every cell not yet stored, then write the report.  Returns an exit code."""
    store = ResultStore(out)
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
    from vibench._report import write_report

    for path in write_report(out).values():
        print(path)
    return 0
