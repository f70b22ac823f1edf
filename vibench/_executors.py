"""Where a bench's batches run: in this process, on a local process pool, on Dask.

Every executor ships the same thing, ``vibench._worker.run_batch`` applied to a
JSON string, and gets a JSON string back: cells travel as data, never as
pickled state.  ``submit`` returns a handle; ``wait`` returns the handles
that finished, each with its result text or the exception that ended it.

- ``serial``: in the driver's own process (compiled code stays in memory
  between batches; the tests use it).
- ``pool``: ``--jobs N`` spawned worker processes (``spawn``: JAX is configured
  before it is imported, nothing is inherited).  A worker that dies (killed,
  out of memory) is replaced and its batch resubmitted, up to ``RETRIES``
  times; a worker over its memory bound after a batch is replaced by a fresh
  process.
- ``dask``: a Dask distributed scheduler (``--scheduler ADDR``; dask-jobqueue's
  Slurm or PBS clusters work unchanged).  The scheduler reschedules a task
  whose worker died; the task keys are unique per submission.
"""

from __future__ import annotations

import abc
import concurrent.futures as cf
import itertools
import multiprocessing
import os
from dataclasses import dataclass, field
from typing import Any

from vibench._interfaces import BadInput

#: resubmissions of a batch whose worker died, before it is reported as failed
RETRIES = 2
EXECUTORS = ("serial", "pool", "dask")


@dataclass(eq=False)
class Handle:
    payload: str
    tag: Any = None
    result: str | None = None
    error: BaseException | None = None
    tries: int = 0
    future: Any = field(default=None, repr=False)

    @property
    def done(self) -> bool:
        return self.result is not None or self.error is not None


class Executor(abc.ABC):
    name: str
    #: workers that run batches side by side
    width: int = 1

    @abc.abstractmethod
    def submit(self, payload: str, tag: Any = None) -> Handle: ...

    @abc.abstractmethod
    def wait(self, handles: list[Handle], timeout: float | None = None) -> list[Handle]:
        """Block until at least one of ``handles`` is done, or ``timeout`` seconds have
        passed; return the done ones (none after a timeout)."""

    def close(self) -> None:  # noqa: B027  (most executors hold nothing to close)
        return None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class SerialExecutor(Executor):
    name = "serial"

    def submit(self, payload, tag=None):
        from vibench._worker import run_batch

        h = Handle(payload, tag)
        try:
            h.result = run_batch(payload)
        except Exception as err:
            h.error = err
        return h

    def wait(self, handles, timeout=None):
        return [h for h in handles if h.done]


def _pool_init() -> None:
    from vibench._worker import configure

    configure()


class PoolExecutor(Executor):
    """``jobs`` worker processes, each its own one-process pool (a slot), so that one
    worker can be replaced alone: when it dies, and when it ends a batch over its memory
    bound (``vibench._worker.memory_bound_mb``).  A slot runs one batch at a time; the
    others wait here and go to the first slot that frees up."""

    name = "pool"

    def __init__(self, jobs: int):
        self.width = jobs
        # the workers share the machine's cores: their BLAS thread pools too (numpy reads
        # these when a worker imports it; a variable already set is left alone)
        per = str(max(1, (os.cpu_count() or 1) // jobs))
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(name, per)
        self._slots = [self._new_pool() for _ in range(jobs)]
        self._busy: dict[int, Handle] = {}  # slot -> the batch it runs
        self._queue: list[Handle] = []
        #: slots replaced and not used since: their process starts (imports, reloads its
        #: executables) only when a batch goes there, so a free slot with a process of
        #: its own takes the next batch first (one batch at a time in a timing phase)
        self._fresh: set[int] = set()

    @staticmethod
    def _new_pool():
        return cf.ProcessPoolExecutor(max_workers=1, initializer=_pool_init,
                                      mp_context=multiprocessing.get_context("spawn"))

    def submit(self, payload, tag=None):
        h = Handle(payload, tag)
        self._queue.append(h)
        self._dispatch()
        return h

    def _dispatch(self) -> None:
        from vibench._worker import pooled_batch

        for slot in sorted(range(self.width), key=lambda k: (k in self._fresh, k)):
            if not self._queue:
                return
            if slot not in self._busy:
                self._fresh.discard(slot)
                h = self._queue.pop(0)
                h.tries += 1
                h.future = self._slots[slot].submit(pooled_batch, h.payload)
                self._busy[slot] = h

    def _replace(self, slot: int) -> None:
        self._slots[slot].shutdown(wait=False, cancel_futures=True)
        self._slots[slot] = self._new_pool()
        self._fresh.add(slot)

    def wait(self, handles, timeout=None):
        self._dispatch()
        mine = {id(h) for h in handles}
        running = {h.future: slot for slot, h in self._busy.items() if id(h) in mine}
        if running:
            done, _ = cf.wait(running, timeout=timeout, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                slot = running[fut]
                h = self._busy.pop(slot)
                try:
                    h.result, over = fut.result()
                    if over:  # a fresh process gives the memory back
                        self._replace(slot)
                except cf.process.BrokenProcessPool:  # the worker died with the batch
                    self._replace(slot)
                    if h.tries > RETRIES:
                        h.error = RuntimeError(f"worker died {h.tries} times running this "
                                               "batch (killed, or out of memory)")
                    else:
                        self._queue.insert(0, h)
                except Exception as err:
                    h.error = err
            self._dispatch()
        return [h for h in handles if h.done]

    def close(self):
        self._queue.clear()
        for pool in self._slots:
            pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor(Executor):
    name = "dask"
    _ids = itertools.count()

    def __init__(self, scheduler: str):
        try:
            from distributed import Client
        except ImportError as err:
            raise BadInput("--executor dask needs the 'distributed' package "
                           "(pip install 'vibench[dask]')") from err
        try:
            self._client = Client(scheduler, timeout=30)
        except OSError as err:
            raise BadInput(f"cannot reach the Dask scheduler at {scheduler!r}: {err}") from err
        self.width = max(1, sum(w.get("nthreads", 1) for w in
                                self._client.scheduler_info()["workers"].values()))

    def submit(self, payload, tag=None):
        from vibench._worker import run_batch

        h = Handle(payload, tag)
        h.tries = 1
        h.future = self._client.submit(run_batch, payload, pure=False,
                                       key=f"vibench-batch-{next(self._ids)}-{id(h):x}",
                                       retries=RETRIES)
        return h

    def wait(self, handles, timeout=None):
        from distributed import wait

        pending = {h.future: h for h in handles if not h.done}
        if pending:
            try:
                done = wait(list(pending), timeout=timeout, return_when="FIRST_COMPLETED").done
            except TimeoutError:
                done = set()
            for fut in done:
                h = pending[fut]
                try:
                    h.result = fut.result()
                except Exception as err:
                    h.error = err
        return [h for h in handles if h.done]

    def close(self):
        self._client.close()


def make_executor(kind: str = "serial", jobs: int = 1, scheduler: str | None = None) -> Executor:
    if kind not in EXECUTORS:
        raise BadInput(f"unknown executor {kind!r}; allowed: {', '.join(EXECUTORS)}")
    if jobs < 1:
        raise BadInput(f"--jobs must be >= 1; got {jobs}")
    if kind == "dask":
        if not scheduler:
            raise BadInput("--executor dask needs --scheduler ADDR (e.g. tcp://127.0.0.1:8786)")
        return DaskExecutor(scheduler)
    if kind == "pool" or jobs > 1:
        return PoolExecutor(jobs)
    return SerialExecutor()
