"""The compiled time loop shared by the one-step schemes.

Frames are saved at ``frames`` evenly spaced step indices; the steps between
two frames run in a ``while_loop`` whose trip count is traced, so changing dt
or the number of steps does not recompile.  The loop stops stepping at the
first non-finite state or failed implicit solve and records where.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

#: codes for why stepping stopped
OK, NOT_FINITE, SOLVE_FAILED = 0, 1, 2


def frame_loop(
    step: Callable,
    state0,
    steps: jax.Array,
    frames: int,
    save: Callable = lambda state: state,
):
    """Advance ``state0`` by ``steps`` calls of ``step``.

    ``step(state) -> (state, counts, converged)``, ``counts`` an integer array
    of shape (2,) (Newton iterations, Jacobian updates) summed over the steps.  Returns the saved
    part ``save(state)`` of the states (leading axis ``frames``), the step
    index of each frame, the total iteration count, the failing step (-1 if
    none) and the failure code.  Only the saved part is tested for finiteness.
    """

    def advance(carry, f):
        target = (f * steps) // (frames - 1)

        def cond(c):
            return (c[1] < target) & (c[3] < 0)

        def body(c):
            state, k, its, bad, code = c
            new, it, conv = step(state)
            finite = jnp.all(jnp.asarray(
                [jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(save(new))]))
            fail = ~finite | ~conv
            code = jnp.where(fail & (bad < 0), jnp.where(finite, SOLVE_FAILED, NOT_FINITE), code)
            bad = jnp.where(fail & (bad < 0), k + 1, bad)
            return new, k + 1, its + it, bad, code

        carry = jax.lax.while_loop(cond, body, carry)
        return carry, (save(carry[0]), carry[1])

    init = (state0, jnp.asarray(0), jnp.zeros(2, int), jnp.asarray(-1), jnp.asarray(OK))
    (_, _, its, bad, code), (saved, ks) = jax.lax.scan(advance, init, jnp.arange(frames))
    return saved, ks, its, bad, code
