"""JAX settings every compiled path relies on: float64 throughout, a persistent cache.

Imported (for its side effect) by every module that builds JAX arrays, so
importing ``vibench`` itself stays free of JAX.

The persistent compilation cache is vibench's own setting, so that a bench's
workers, a second run and the tests share compiled executables however they
are started: ``$JAX_COMPILATION_CACHE_DIR`` when set (JAX's own variable wins),
else ``$VIBENCH_JAX_CACHE``, else ``$XDG_CACHE_HOME/vibench/jax`` (by default
``~/.cache/vibench/jax``); ``VIBENCH_JAX_CACHE=off`` turns it off.  An
executable is written to it when its compilation took ``MIN_COMPILE_S`` or
more (``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` overrides): every step
of a scheme, not the hundreds of primitives a model's set-up runs op by op.
JAX's bounded cache scans its directory on every write: a write took 27 ms
into an empty cache and 118 ms into one of 2500 entries, against about 60 ms
to compile such a primitive, so writing them all cost more than it saved
once the cache had filled (300 such compiles: 19 s unwritten, 55 s written
into the 2500 entries the test suite leaves).  The cache is bounded to ``CACHE_BYTES``
(least recently used evicted).

Every executable vibench compiles takes ``compiler_options()``: on the CPU
backend XLA's legacy loop emitter (``xla_cpu_use_fusion_emitters=False``).
The models' derivative-heavy steps are thousands of small fusions, which the
MLIR fusion emitters take about 30% longer to compile (a garden-hose
spacetime-vi-midpoint step 13.0 s -> 9.5 s, a Tsit5 step 7.4 s -> 4.7 s),
for run times 0 to 11% longer (measured best of 7: free-rod-2d spacetime-vi
+2 to 5%, the 12-node cantilever's spacetime-vi 40 -> 44 ms per 1000 steps,
Tsit5 there within its run-to-run spread of 340-440 ms).  A jaxlib that no
longer knows the option compiles without it.

Equinox's run-time checks (``EQX_ON_ERROR``, read when equinox is first
imported) default here to ``nan``: a failed check turns the output into NaN,
which the baselines report as a failed or unstable run (they run with
``throw=False`` and read ``sol.result`` anyway).  Its default, ``raise``, puts a
host callback into every diffrax executable, and an executable with a host
callback is never written to the persistent cache.
"""

import functools
import os
from pathlib import Path

os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

#: bound of the persistent cache; JAX evicts the least recently used entries beyond it
CACHE_BYTES = 4 * 2**30
#: compilations shorter than this (seconds) are not written to the persistent cache
MIN_COMPILE_S = 0.2


def cache_dir() -> str | None:
    """Where compiled executables are kept, or None when the cache is off."""
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return os.environ["JAX_COMPILATION_CACHE_DIR"]
    own = os.environ.get("VIBENCH_JAX_CACHE")
    if own is not None:
        return None if own.lower() in ("", "0", "off", "none", "false") else own
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "vibench" / "jax")


def configure() -> None:
    jax.config.update("jax_enable_x64", True)
    where = cache_dir()
    if where is None:
        return
    if jax.config.jax_compilation_cache_dir is None:
        jax.config.update("jax_compilation_cache_dir", where)
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    if jax.config.jax_compilation_cache_max_size == -1:
        jax.config.update("jax_compilation_cache_max_size", CACHE_BYTES)


#: XLA options of every compiled executable on the CPU backend (see the module docstring)
CPU_OPTIONS = {"xla_cpu_use_fusion_emitters": False}


@functools.cache
def compiler_options() -> dict:
    """The XLA options vibench compiles with here: ``CPU_OPTIONS`` on a CPU backend that
    accepts them (tried once on a trivial function), else none."""
    if jax.default_backend() != "cpu":
        return {}
    try:
        jax.jit(lambda x: x + 1.0).lower(1.0).compile(compiler_options=CPU_OPTIONS)
    except Exception:  # an option this jaxlib does not know: its defaults
        return {}
    return dict(CPU_OPTIONS)


def jit(fn, **kwargs):
    """``jax.jit`` with vibench's ``compiler_options()``: for a function called at top
    level only (JAX takes compiler options on no jit nested inside another's trace)."""
    return jax.jit(fn, compiler_options=compiler_options() or None, **kwargs)


configure()
