"""What a bench worker runs: cells in as JSON, rows out as JSON, nothing pickled.

``run_batch`` is the one function an executor ships (by reference) to a
process-pool or Dask worker.  A batch is a list of cells that share compiled
executables (same case, scheme and node count), so each is compiled once in
the worker that runs it.  Every row is stamped with the version of the code
that made it and the worker's environment.

Memory: every result carries the worker's resident memory after its batch and
the peak so far (``worker``).  A worker whose resident memory is above
``memory_bound_mb`` after a batch is over its bound: a process-pool worker is
then replaced by a fresh process (``recycle``: only a new process gives the
memory back, the allocator keeps what a process frees), and any other worker
drops what it keeps compiled (the executables of ``vibench._compiled``, the
linear theory's, JAX's own jit caches).  Either way the next batch starts from
what the persistent compilation cache reloads.  The bound is soft: one batch
may exceed it while it runs.
"""

from __future__ import annotations

import gc
import json
import os
import resource
from typing import Any

#: the default bound (MB) on a pool worker's resident memory between batches (0: none);
#: ``VIBENCH_WORKER_MEMORY_MB`` sets another.  Dropping the executables inside a worker
#: did not bound it (on the default grid at 1500 MB the workers dropped them after 543
#: rows' batches and still peaked at 3180 MB: the allocator keeps what it freed);
#: replacing the process does: at 1500 MB the default bench's largest process peaked at
#: 2.5-2.6 GB (4.4 GB unbounded), for about 20-40 s more on two cores
MEMORY_BOUND_MB = 1500


def memory_bound_mb(pooled: bool = True) -> float:
    """The bound on a worker's resident memory between batches (MB; 0: none).

    ``VIBENCH_WORKER_MEMORY_MB`` where set; else ``MEMORY_BOUND_MB`` for a process-pool
    worker, and none for a serial or Dask one (dropping its executables costs their
    retracing and did not bound the memory; Dask's nanny has a memory limit of its own).
    """
    text = os.environ.get("VIBENCH_WORKER_MEMORY_MB")
    if text:
        return float(text)
    return float(MEMORY_BOUND_MB) if pooled else 0.0


def resident_mb() -> float:
    """This process's resident memory now (Linux ``/proc``; its peak elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return peak_mb()


def peak_mb() -> float:
    """This process's peak resident memory so far (``ru_maxrss``: KB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def release() -> None:
    """Drop every executable this process keeps compiled (they reload from the persistent
    cache when next asked for)."""
    import jax

    from vibench import _compiled, _runner, _stability
    from vibench.schemes import _variational

    _compiled._CACHE.clear()
    _variational._INITIAL.clear()
    _compiled._JITTED.clear()
    _runner._INVARIANTS.clear()
    _stability._COMPILED.clear()
    _stability._LINEAR.clear()
    jax.clear_caches()
    gc.collect()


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
    """A JSON list of cell configurations to a JSON list of results (see ``execute``); a
    worker over its memory bound afterwards drops what it keeps compiled."""
    return _batch(payload, recycle=False)[0]


def pooled_batch(payload: str) -> tuple[str, bool]:
    """``run_batch`` in a process-pool worker: its results, and whether it is over its
    memory bound (it then keeps its executables: the pool replaces the process)."""
    return _batch(payload, recycle=True)


def _batch(payload: str, recycle: bool) -> tuple[str, bool]:
    configure()
    from vibench._results import _dumps

    results = [execute(c) for c in json.loads(payload)]
    before, bound = resident_mb(), memory_bound_mb(pooled=recycle)
    over = bool(bound) and before > bound
    released = over and not recycle
    if released:
        release()
    worker = {"pid": os.getpid(), "peak_mb": round(peak_mb(), 1),
              "resident_mb": round(before, 1), "released": released,
              "retired": over and recycle}
    return _dumps([{**r, "worker": worker} for r in results]), over
