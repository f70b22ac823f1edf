"""What a bench worker runs: cells in as JSON, rows out as JSON, nothing pickled.

``run_batch`` is the one function an executor ships (by reference) to a
process-pool or Dask worker.  A batch is a list of cells that share compiled
executables (same case, scheme and node count), so each is compiled once in
the worker that runs it.  Every row is stamped with the version of the code
that made it and the worker's environment.
"""

from __future__ import annotations

import json
import os
from typing import Any


def configure() -> None:
    """Before JAX is imported in a fresh worker: float64 and the shared persistent cache."""
    os.environ.setdefault("JAX_ENABLE_X64", "1")
    import vibench._jax  # noqa: F401  (float64, persistent compilation cache)


def execute(config: dict[str, Any]) -> dict[str, Any]:
    """One cell (its configuration) to ``{"row": ..., "history": CSV text or None}``."""
    from vibench._interfaces import BadInput
    from vibench._provenance import environment
    from vibench._runner import Cell, _base_row, code_version, run_cell

    cell = Cell.from_config(config)
    try:
        row, history = run_cell(cell)
        version = code_version(cell)
    except BadInput as err:  # a cell no study should have planned: a row that says why
        row, history = _base_row(cell, None, cell.dt, cell.steps), None
        row.update(status="failed", reason=f"bad input: {err}"[:300])
        version = None
    row["cell_id"] = cell.id
    row["code_version"] = version
    row["provenance"] = environment()
    text = None if history is None or not len(history.columns) else history.to_csv(index=False)
    return {"row": row, "history": text}


def run_batch(payload: str) -> str:
    """A JSON list of cell configurations to a JSON list of results (see ``execute``)."""
    configure()
    from vibench._results import _dumps

    return _dumps([execute(c) for c in json.loads(payload)])
