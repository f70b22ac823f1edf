"""The one Newton solve behind every implicit step.

Kept behind a single function so that the linear algebra (dense now;
structured, banded or block-tridiagonal later) changes in one place.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp


def newton_solve(
    residual: Callable[[jax.Array], jax.Array],
    x0: jax.Array,
    *,
    tol: float = 1e-13,
    maxiter: int = 20,
    measured: int | None = None,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Solve ``residual(x) = 0`` by Newton's method from ``x0``.

    Converged when the last update is below ``tol * (1 + |x|_inf)``: for the
    discrete Euler-Lagrange equations this leaves the residual at round-off,
    which is what exact discrete momentum maps need.  Returns ``(x,
    iterations, converged)``.  ``measured``: only the first ``measured`` entries
    enter the test (the positions, not the multipliers of a constrained step,
    which the stiff constraint rows determine only to ``cond(J) eps``).  A
    non-converged solve is reported by the caller
    as a failed run, never hidden.
    """

    def update(x):
        r, jac = residual(x), jax.jacfwd(residual)(x)
        return x - jnp.linalg.solve(jac, r), r

    def cond(carry):
        _, it, done = carry
        return (it < maxiter) & ~done

    def body(carry):
        x, it, _ = carry
        x_new, _ = update(x)
        k = x.size if measured is None else measured
        step = jnp.max(jnp.abs(x_new[:k] - x[:k]))
        done = step <= tol * (1.0 + jnp.max(jnp.abs(x_new[:k])))
        return x_new, it + 1, done | ~jnp.isfinite(step)

    x, it, done = jax.lax.while_loop(cond, body, (x0, jnp.asarray(0), jnp.asarray(False)))
    converged = done & jnp.all(jnp.isfinite(x))
    return x, it, converged
