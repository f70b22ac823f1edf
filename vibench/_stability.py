"""Equilibria and linear stability of a semi-discrete model (physics.md sec. 6).

Linearize ``M(q) a = dL/dq - (d2L/dv dq) v + f`` at an equilibrium ``(q*, 0)``
into the first-order companion form ``d/dt (dq, dv) = A (dq, dv)``; the
eigenvalues of ``A`` give growth rates (real parts) and frequencies.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import vibench._jax  # noqa: F401  (float64)
from vibench._interfaces import AbstractModel
from vibench._newton import newton_solve


def equilibrium(model: AbstractModel, q_guess, prm) -> tuple[np.ndarray, bool]:
    """Newton solve of ``a(q, 0) = 0``: the equilibrium of the discrete model itself."""
    prm = {k: jnp.asarray(v, jnp.float64) for k, v in prm.items()}

    def accel(q):
        return model.acceleration(q, jnp.zeros_like(q), prm)

    q, _, ok = newton_solve(accel, jnp.asarray(q_guess, jnp.float64), tol=1e-15, maxiter=50)
    return np.asarray(q), bool(ok)


def linearization(model: AbstractModel, q_eq, prm) -> np.ndarray:
    """The companion matrix ``A`` (2n x 2n) at ``(q_eq, 0)``, by automatic differentiation."""
    prm = {k: jnp.asarray(v, jnp.float64) for k, v in prm.items()}
    n = model.n_dof

    def rhs(y):
        q, v = y[:n], y[n:]
        return jnp.concatenate([v, model.acceleration(q, v, prm)])

    y0 = jnp.concatenate([jnp.asarray(q_eq, jnp.float64), jnp.zeros(n)])
    return np.asarray(jax.jacfwd(rhs)(y0))


def leading_eigenvalue(a: np.ndarray) -> complex:
    """The eigenvalue with the largest real part (ties: larger imaginary part)."""
    ev = np.linalg.eigvals(a)
    return complex(ev[np.lexsort((-ev.imag, -ev.real))[0]])
