"""Block-tridiagonal linear algebra for the implicit steps and constrained solves.

A rod couples neighbouring nodes only, so in a node-by-node ordering of the
unknowns (a node's coordinates, then the multipliers of the constraints it
owns) every Jacobian the schemes need is block-tridiagonal.  A model declares
that ordering (``AbstractModel.blocks``); here it becomes a ``BlockPattern``:

- the Jacobian is built from ``3 b`` products (block size ``b``), one per
  colour: columns of blocks ``k = c mod 3`` at one offset never share a row,
  so each product reads off one column of every third block column (Curtis,
  Powell & Reid 1974): Jacobian-vector products with the seeds, or (a Lie
  group's Newton matrix) forward differences along them, which compile
  without differentiating the residual, itself a gradient, again;
- it is factored by block LU without inter-block pivoting (the block Thomas
  algorithm, pivoted Gauss-Jordan inside each small block) in a ``lax.scan``
  over the blocks, O(nb b^3) work and O(nb b^2) memory;
- the factors are reused across Newton iterations and across time steps for as
  long as the iteration contracts fast (``chord_newton``).

Padding entries (blocks shorter than ``b``) are decoupled unknowns with the
residual ``y`` itself, so their Jacobian rows are the identity.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

#: refresh the Jacobian when the Newton update shrinks by less than this factor
CONTRACTION = 0.05
EPS = float(np.finfo(np.float64).eps)
#: relative step of ``BlockPattern.difference_jacobian``: ``sqrt(eps)`` balances the
#: forward difference's truncation (``h``) against its round-off (``eps / h``)
DIFFERENCE_STEP = EPS ** 0.5


class BlockPattern:
    """A node-by-node ordering of ``size`` unknowns: ``blocks[k]`` lists block k's indices.

    ``-1`` pads a short block.  Every unknown must appear exactly once.
    """

    def __init__(self, blocks, size: int):
        blocks = np.asarray(blocks, dtype=int)
        if blocks.ndim != 2:
            raise ValueError(f"blocks must be a 2-d index array; got shape {blocks.shape}")
        used = np.sort(blocks[blocks >= 0])
        if not np.array_equal(used, np.arange(size)):
            raise ValueError(f"blocks must list each of the {size} unknowns exactly once")
        self.nb, self.b = blocks.shape
        self.size = size
        # numpy, not jax arrays: a pattern is cached and may first be built while tracing
        self.valid = blocks >= 0
        self.gather = np.where(blocks >= 0, blocks, size)
        colour = np.arange(self.nb) % 3
        seeds = np.zeros((3, self.b, self.nb, self.b))
        for c in range(3):
            for j in range(self.b):
                seeds[c, j, colour == c, j] = 1.0
        self.seeds = seeds.reshape(3 * self.b, self.nb, self.b)
        self._colour = colour

    # --- layout --------------------------------------------------------------
    def to_blocks(self, x):
        return jnp.concatenate([x, jnp.zeros(1, x.dtype)])[self.gather]

    def from_blocks(self, y):
        # a scatter: as a gather (inverse permutation) it compiled from 2% fewer operations
        # on a tube but the rod's explicit step ran 20% slower (0.55-0.60 s against 0.46 s)
        return jnp.zeros(self.size + 1, y.dtype).at[self.gather].set(y)[: self.size]

    def mask(self, first: int):
        """Block-layout mask of the unknowns with index < ``first``."""
        return self.gather < first

    def wrap(self, fn: Callable):
        """``fn`` on flat vectors as a function on the block layout (padding: identity)."""

        def blocked(y):
            return jnp.where(self.valid, self.to_blocks(fn(self.from_blocks(y))), y)

        return blocked

    # --- Jacobian by colored products --------------------------------------
    def _split(self, cols):
        """(3b, nb, b) products -> diagonal, lower and upper blocks (nb, b, b), row-major."""
        cols = cols.reshape(3, self.b, self.nb, self.b)
        k = np.arange(self.nb)
        diag = cols[self._colour, :, k, :]  # [k, col j, row i]
        lower = cols[self._colour[:-1], :, k[1:], :]  # block (k+1, k)
        upper = cols[self._colour[1:], :, k[:-1], :]  # block (k, k+1)
        pad = jnp.zeros((1, self.b, self.b))
        t = (0, 2, 1)
        return (jnp.transpose(diag, t), jnp.concatenate([jnp.transpose(lower, t), pad]),
                jnp.concatenate([jnp.transpose(upper, t), pad]))

    def jacobian(self, blocked_fn: Callable, y):
        """Blocks of the Jacobian of a block-layout function at ``y``."""
        _, lin = jax.linearize(blocked_fn, y)
        return self._split(jax.vmap(lin)(self.seeds))

    def difference_jacobian(self, blocked_fn: Callable, y, fy, linear=False):
        """Blocks of the Jacobian of a block-layout function at ``y`` by forward differences.

        The same coloured columns as ``jacobian``, each from ``(f(y + h s) - f(y)) / h``
        (``fy = f(y)``; ``3 b`` evaluations of ``f`` in one batch) rather than from a
        Jacobian-vector product through ``f``: differencing a residual that is itself
        a gradient compiles without a second derivative.  The step is ``h =
        DIFFERENCE_STEP max(|y|, 1)`` (the models' units, in which a configuration is
        of order one), which leaves an error of about ``sqrt(eps)`` relative: a Newton
        matrix that good contracts the iteration by that factor, far below what reusing
        factors across steps costs.  ``linear``: a mask (block layout) of unknowns that
        ``f`` is linear in (a constrained step's multipliers), differenced with a step
        of their own size, so that their columns are exact to round-off.
        """
        size = jnp.maximum(jnp.abs(y), 1.0)
        step = (y + jnp.where(linear, size, DIFFERENCE_STEP * size)) - y  # as represented
        seeds = self.seeds > 0.0
        vals = jax.vmap(blocked_fn)(jnp.where(seeds, y + step, y))
        diag, lower, upper = self._split(vals - fy)
        # columns of block k in diag[k] and lower[k] (block (k+1, k)), of block k+1 in upper[k]
        after = jnp.concatenate([step[1:], jnp.ones((1, self.b), step.dtype)])
        return diag / step[:, None, :], lower / step[:, None, :], upper / after[:, None, :]

    def linear_blocks(self, blocked_op: Callable):
        """Blocks of a linear block-layout operator."""
        return self._split(jax.vmap(blocked_op)(self.seeds))

    def dense(self, blocks):
        """The full matrix in block layout (tests and diagnostics only)."""
        diag, lower, upper = (np.asarray(a) for a in blocks)
        nb, b = self.nb, self.b
        out = np.zeros((nb * b, nb * b))
        for k in range(nb):
            out[k * b:(k + 1) * b, k * b:(k + 1) * b] = diag[k]
            if k + 1 < nb:
                out[(k + 1) * b:(k + 2) * b, k * b:(k + 1) * b] = lower[k]
                out[k * b:(k + 1) * b, (k + 1) * b:(k + 2) * b] = upper[k]
        return out


def small_inverse(a):
    """Inverse of a small matrix by Gauss-Jordan with partial pivoting, unrolled.

    Faster than a LAPACK call per block inside a scan over blocks of size 3-5.
    """
    b = a.shape[-1]
    m = jnp.concatenate([a, jnp.eye(b, dtype=a.dtype)], axis=1)
    rows = jnp.arange(b)
    for j in range(b):
        p = jnp.argmax(jnp.where(rows >= j, jnp.abs(m[:, j]), -1.0))
        rj, rp = m[j], m[p]
        m = m.at[j].set(rp).at[p].set(rj)
        m = m.at[j].set(m[j] / m[j, j])
        m = m - m[:, j].at[j].set(0.0)[:, None] * m[j][None, :]
    return m[:, b:]


def factor(blocks):
    """Block LU (Thomas): returns (lower blocks shifted, S_k^-1, S_k^-1 U_k)."""
    diag, lower, upper = blocks
    b = diag.shape[-1]
    shifted = jnp.concatenate([jnp.zeros_like(lower[:1]), lower[:-1]])

    def step(c_prev, x):
        lk, dk, uk = x
        s_inv = small_inverse(dk - lk @ c_prev)
        c = s_inv @ uk
        return c, (s_inv, c)

    _, (s_inv, c) = jax.lax.scan(step, jnp.zeros((b, b), diag.dtype), (shifted, diag, upper))
    return shifted, s_inv, c


def solve(fac, r):
    """Solve with the factors of ``factor`` for a right-hand side in block layout."""
    shifted, s_inv, c = fac

    def forward(z, x):
        lk, sk, rk = x
        z = sk @ (rk - lk @ z)
        return z, z

    _, z = jax.lax.scan(forward, jnp.zeros(r.shape[1], r.dtype), (shifted, s_inv, r))

    def backward(x_next, x):
        ck, zk = x
        xk = zk - ck @ x_next
        return xk, xk

    _, x = jax.lax.scan(backward, jnp.zeros(r.shape[1], r.dtype), (c, z), reverse=True)
    return x


def solve_linear(pattern: BlockPattern, op: Callable, rhs):
    """Solve ``op(x) = rhs`` for a linear flat-vector operator with the pattern's structure."""
    blocked = pattern.wrap(op)
    fac = factor(pattern.linear_blocks(blocked))
    return pattern.from_blocks(solve(fac, pattern.to_blocks(rhs)))


def empty_factors(pattern: BlockPattern):
    nb, b = pattern.nb, pattern.b
    z = jnp.zeros((nb, b, b))
    return z, z, z


#: an update this large a fraction of the last, with freshly factored Jacobian, is at
#: the round-off floor of the residual (Newton contracts quadratically above it)
STALL = 0.5


def chord_newton(
    blocked_residual: Callable,
    pattern: BlockPattern,
    y0,
    fac0,
    have_factors,
    theta0,
    *,
    tol: float,
    maxiter: int,
    measured: int,
    floor=1.0,
    differences: bool = False,
):
    """Newton on a block-layout residual, reusing the factored Jacobian while it contracts.

    Iterates ``y <- y - J^-1 r(y)`` with the factors ``fac0`` (computed at an
    earlier iterate, possibly an earlier time step) and refreshes them at the
    current iterate when an update shrinks by less than ``CONTRACTION`` (or
    grows: then the update is discarded).  Once refreshed at every iteration it
    is Newton's method.  ``differences``: the Jacobian from forward differences
    (``BlockPattern.difference_jacobian``; the unknowns past ``measured``, a
    constrained step's multipliers, must enter the residual linearly), exact to
    ``sqrt(eps)``, instead of from Jacobian-vector products: a graph without
    the residual's derivative to compile, for one more iteration where the
    residual is linear (whose exact Jacobian converges in one).

    The error left after an update of size ``|dx|`` is estimated as ``theta /
    (1 - theta) |dx|`` with the contraction ``theta`` of the iteration (Hairer
    & Wanner, Solving ODEs II, IV.8); on a step's first iteration ``theta0``,
    the chord rate of the carried factors measured on an earlier step that did
    not refresh them (1: unknown).  Converged
    when the update is below ``tol * (1 + |y|)`` on the first ``measured``
    unknowns, or when the estimated error left is below their round-off
    ``eps |y|``: a linear residual with exact factors (rate at round-off) thus
    converges in one iteration.  ``floor`` (a scalar or per unknown, in the
    block layout): the absolute part of the test ``|dx| <= tol (floor +
    |y|)``; a step passes ``dt`` plus the round-off of its coordinates, so the
    test is on the velocity ``delta / dt`` (an absolute test on ``delta``
    would leave ``theta tol / dt`` in every momentum update).  Returns ``(y,
    iterations, converged, factors, refreshes, chord rate)``.
    """
    keep = pattern.mask(measured)

    def cond(c):
        return (c[3] < maxiter) & ~c[4]

    def body(c):
        y, fac, prev, it, _, refresh, n_ref, theta_chord = c
        r = blocked_residual(y)
        def jacobian():
            if differences:
                return pattern.difference_jacobian(blocked_residual, y, r, ~keep)
            return pattern.jacobian(blocked_residual, y)

        fac = jax.lax.cond(refresh, lambda: factor(jacobian()), lambda: fac)
        n_ref = n_ref + refresh.astype(n_ref.dtype)
        dx = solve(fac, r)
        y_new = y - dx
        size = jnp.max(jnp.where(keep, jnp.abs(dx), 0.0))
        top = jnp.max(jnp.where(keep, jnp.abs(y_new), 0.0))
        relative = jnp.max(jnp.where(keep, jnp.abs(dx) / (floor + top), 0.0))
        # contraction of this iteration; on a step's first, the chord rate of the
        # carried factors measured on an earlier step
        theta = jnp.where(it > 0, size / prev, theta_chord)
        # an update that grows under factors from an earlier iterate is discarded
        grew = (theta > 1.0) & ~refresh & (it > 0)
        y_next = jnp.where(grew, y, y_new)
        eta = theta / jnp.maximum(1.0 - theta, 1e-300)
        # the estimate may stop early only when the error left is below the
        # round-off of the unknowns themselves (a momentum update divides it by dt)
        # at the residual's round-off with fresh factors an update stops contracting;
        # below the absolute test it is converged as far as arithmetic allows
        stalled = refresh & (it > 0) & (theta > STALL) & (size <= tol * (1.0 + top))
        small = (relative <= tol) | ((theta < 1.0) & (eta * size <= EPS * top)) | stalled
        done = (small & ~grew) | ~jnp.isfinite(size)
        # only a rate seen with no refresh on this step describes carried factors
        chord = jnp.where(n_ref > 0, 1.0, jnp.where(it > 0, theta, theta_chord))
        return (y_next, fac, jnp.where(grew, prev, size), it + 1, done,
                (theta > CONTRACTION) & (it > 0), n_ref, chord)

    init = (y0, fac0, jnp.asarray(jnp.inf), jnp.asarray(0), jnp.asarray(False),
            ~have_factors, jnp.asarray(0), jnp.asarray(theta0, jnp.float64))
    y, fac, _, it, done, _, n_ref, theta = jax.lax.while_loop(cond, body, init)
    return y, it, done & jnp.all(jnp.isfinite(y)), fac, n_ref, theta
