"""Compilation apart from run time, and a cache so a second call never recompiles.

Schemes build a pure function of traced inputs (parameters, initial state, dt,
steps); it is lowered and compiled ahead of time once per static signature,
and the compile time is reported separately from the run time.
"""

from __future__ import annotations

import time
from collections import Counter, OrderedDict
from collections.abc import Callable, Hashable
from typing import Any

import jax

from vibench._jax import compiler_options

#: number of times each cache key was traced (the conformance suite checks it)
TRACES: Counter = Counter()

#: compiled executables kept, least recently used dropped first: each holds
#: mapped code pages, and a long sweep compiles hundreds
CACHE_SIZE = 48
_CACHE: OrderedDict[Hashable, Any] = OrderedDict()


def _signature(args) -> tuple:
    leaves, treedef = jax.tree_util.tree_flatten(args)
    return (treedef, tuple((jax.numpy.shape(x), jax.numpy.result_type(x)) for x in leaves))


def compiled(key: Hashable, build: Callable[[], Callable], args: tuple) -> tuple[Callable, float]:
    """Return the compiled function for ``key`` and the seconds spent compiling it now.

    ``build`` makes the pure function; it is called only on a cache miss.
    The time is 0.0 when the cache already held it.
    """
    full_key = (key, _signature(args))
    if full_key in _CACHE:
        _CACHE.move_to_end(full_key)
        return _CACHE[full_key], 0.0
    fn = build()

    def counted(*a):
        TRACES[key] += 1
        return fn(*a)

    t0 = time.perf_counter()
    exe = jax.jit(counted).lower(*args).compile(compiler_options=compiler_options() or None)
    _CACHE[full_key] = exe
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return exe, time.perf_counter() - t0


def timed(exe: Callable, args: tuple, repeats: int = 1) -> tuple[Any, float]:
    """Run ``exe(*args)`` ``repeats`` times; return the output and the minimum wall time."""
    best, out = float("inf"), None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        out = jax.block_until_ready(exe(*args))
        best = min(best, time.perf_counter() - t0)
    return out, best


_JITTED: dict[Hashable, Callable] = {}


def jitted(model, method: str) -> Callable:
    """``jax.jit`` of a model's method, one per model shape.

    For the few model evaluations outside a scheme's loop (a base state's
    energy): evaluated eagerly, each primitive would be compiled on its own.
    """
    key = (type(model).__name__, model.static_key(), method)
    if key not in _JITTED:
        _JITTED[key] = jax.jit(getattr(model, method))
    return _JITTED[key]
