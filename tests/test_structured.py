"""Block-tridiagonal Jacobians: the models' structure claims and the solver.

A model that declares ``blocks()`` claims that, node by node, its Lagrangian
Hessians, forces and constraint Jacobian couple neighbouring nodes only.  The
claim is checked here against dense automatic differentiation on a generic
state; a wrong claim would make the colored products mix columns silently.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vibench import _interfaces
from vibench._jax import jit
from vibench._newton import newton_solve
from vibench._runner import make_case
from vibench._structured import (
    BlockPattern,
    chord_newton,
    empty_factors,
    factor,
    solve,
    solve_linear,
)
from vibench.conformance import CHECK_FRAMES, smoke_setup

EPS = float(np.finfo(float).eps)

MODELS = [
    ("free-rod-2d", 6, {}),
    ("cantilever-flutter", 6, {}),
    ("collapsible-tube", 6, {}),
    ("supported-pipe", 6, {"ends": "pinned-pinned"}),
    ("supported-pipe", 6, {"ends": "clamped-clamped"}),
    ("supported-pipe", 6, {"ends": "clamped-pinned"}),
    ("free-rod-3d", 5, {}),
    # the SE(3) tubes' colored Jacobians compile for about 20 s each: nox -s verify
    pytest.param("garden-hose-3d", 5, {"nu": 0.3, "chi": 0.5}, marks=pytest.mark.slow),
    pytest.param("fluid-ring", 7, {"chi": 0.5},  # odd: the folded ring's middle block
                 marks=pytest.mark.slow),
]


def _coupled(model, prm, m, base):
    """z = [x; lam] -> every derivative a step or a KKT solve differentiates.

    ``q = retract(base, x)``: on a vector space ``base + x``; on a Lie group
    the derivatives are the left-trivialized ones the schemes take.
    """
    n = model.n_dof

    def f(z):
        x, lam = z[:n], z[n:]
        q = model.retract(base, x)
        v = 0.7 * x + 0.1
        out = (model.q_gradient(lambda qq: model.lagrangian(qq, v, prm), q)
               + jax.grad(model.lagrangian, argnums=1)(q, v, prm) + model.force(q, v, prm))
        if not m:
            return out
        _, vjp = jax.vjp(lambda e: model.constraints(model.retract(q, e), prm),
                         model.tangent_zeros())
        return jnp.concatenate([out + vjp(lam)[0], model.constraints(q, prm)])

    return f


def _state(case):
    """``(base, x)``: the case's initial state and a generic tangent offset from it."""
    q, v = case.initial_state()
    rng = np.random.default_rng(3)
    x = 1e-2 * rng.standard_normal(case.model.n_dof)
    if case.model.lie:
        return jnp.asarray(q), jnp.asarray(x)
    return jnp.zeros(q.size), jnp.asarray(q + x)


@pytest.mark.parametrize("name, nodes, params", MODELS)
def test_declared_blocks_hold_and_colored_products_recover_the_jacobian(name, nodes, params):
    case = make_case(name, nodes, params)
    model = case.model
    prm = {k: jnp.asarray(v, jnp.float64) for k, v in case.model_params().items()}
    base, x = _state(case)
    g = jit(lambda b, x: model.constraints(model.retract(b, x), prm))(base, x)
    m = 0 if g is None else g.shape[0]
    pattern = model.pattern(model.n_dof + m)
    assert pattern is not None
    z = jnp.concatenate([x, 0.3 + 0.01 * jnp.arange(m, dtype=jnp.float64)])
    f = _coupled(model, prm, m, base)
    blocked = pattern.wrap(f)
    y = pattern.to_blocks(z)
    # one compiled executable gives both: the Jacobian's products with a batch of 3 b
    # seeds (what ``pattern.jacobian`` takes), fed the colored seeds and then the
    # identity's columns, 3 b at a time (the dense Jacobian, by forward mode)
    products = jit(lambda y, seeds: jax.vmap(jax.linearize(blocked, y)[1])(seeds))
    eye = np.eye(y.size).reshape(y.size, *y.shape)
    batch = pattern.seeds.shape[0]
    eye = np.concatenate([eye, np.zeros((-y.size % batch, *y.shape))])
    cols = np.concatenate([np.asarray(products(y, eye[k:k + batch]))
                           for k in range(0, len(eye), batch)])[: y.size]
    dense = cols.reshape(y.size, y.size).T
    band = np.zeros_like(dense, dtype=bool)
    b = pattern.b
    for k in range(pattern.nb):
        lo, hi = max(0, (k - 1) * b), min(y.size, (k + 2) * b)
        band[k * b:(k + 1) * b, lo:hi] = True
    scale = np.abs(dense).max()
    assert np.abs(dense[~band]).max(initial=0.0) <= 1e-14 * scale, "coupling beyond neighbours"
    recovered = pattern.dense(pattern._split(products(y, jnp.asarray(pattern.seeds))))
    if not model.lie:  # the schemes' own call gives the same blocks (a planar model compiles
        # in about a second; the SE(3) ones run it in every implicit conformance row)
        own = pattern.dense(jit(lambda y: pattern.jacobian(blocked, y))(y))
        np.testing.assert_allclose(own, recovered, rtol=0, atol=1e-14 * scale)
    np.testing.assert_allclose(recovered, dense, rtol=0, atol=1e-12 * scale)
    if not model.lie:  # the steps difference on Lie groups only (a compile per model)
        return
    # the Newton matrix of a step on a Lie group: forward differences along the same
    # seeds, the multipliers (which enter linearly) by a step of their own size.  Its
    # error is O(sqrt(eps)) times the residual's curvature against its slope; a column
    # divided by the wrong step or read from the wrong block is off by O(1)
    linear = ~pattern.mask(model.n_dof)
    differenced = pattern.dense(jit(
        lambda y: pattern.difference_jacobian(blocked, y, blocked(y), linear))(y))
    np.testing.assert_allclose(differenced, dense, rtol=0, atol=1e3 * EPS**0.5 * scale)


def _random_blocks(nb, b, saddle, seed=0):
    rng = np.random.default_rng(seed)
    diag = rng.standard_normal((nb, b, b)) + 4.0 * np.eye(b)
    if saddle:  # a zero diagonal entry, as a multiplier's row has
        diag[:, -1, -1] = 0.0
    lower = 0.5 * rng.standard_normal((nb, b, b))
    upper = 0.5 * rng.standard_normal((nb, b, b))
    lower[-1] = upper[-1] = 0.0
    return tuple(jnp.asarray(a) for a in (diag, lower, upper)), rng.standard_normal((nb, b))


@pytest.mark.parametrize("saddle", [False, True])
def test_block_thomas_solves_like_a_dense_solve(saddle):
    nb, b = 7, 5
    blocks, rhs = _random_blocks(nb, b, saddle)
    pattern = BlockPattern(np.arange(nb * b).reshape(nb, b), nb * b)
    x = np.asarray(solve(factor(blocks), jnp.asarray(rhs))).reshape(-1)
    dense = pattern.dense(blocks)
    expect = np.linalg.solve(dense, rhs.reshape(-1))
    np.testing.assert_allclose(x, expect, rtol=1e-12, atol=1e-12 * np.abs(expect).max())


def test_solve_linear_with_padding_matches_dense():
    # 8 unknowns in blocks of 3 with one short block
    blocks = np.array([[0, 1, -1], [2, 3, 4], [5, 6, 7]])
    pattern = BlockPattern(blocks, 8)
    rng = np.random.default_rng(1)
    a = rng.standard_normal((8, 8)) + 5 * np.eye(8)
    node = np.array([0, 0, 1, 1, 1, 2, 2, 2])
    a[np.abs(node[:, None] - node[None, :]) > 1] = 0.0
    rhs = rng.standard_normal(8)
    x = solve_linear(pattern, lambda v: jnp.asarray(a) @ v, jnp.asarray(rhs))
    np.testing.assert_allclose(np.asarray(x), np.linalg.solve(a, rhs), rtol=1e-12)


def test_chord_newton_reaches_the_dense_newton_root():
    n = 12
    pattern = BlockPattern(np.arange(n).reshape(4, 3), n)
    c = jnp.linspace(0.5, 1.5, n)

    def residual(x):  # nearest-neighbour nonlinear chain
        lap = jnp.concatenate([x[:3], x[3:] - x[:-3]])
        return 3.0 * x + jnp.sin(lap) + 0.2 * x**3 - c

    x_dense, _, ok_dense = newton_solve(residual, jnp.zeros(n), tol=1e-14)
    y, its, ok, _, refreshed, _ = chord_newton(
        pattern.wrap(residual), pattern, jnp.zeros((4, 3)), empty_factors(pattern),
        jnp.asarray(False), 1.0, tol=1e-14, maxiter=50, measured=n)
    assert bool(ok_dense) and bool(ok)
    np.testing.assert_allclose(np.asarray(pattern.from_blocks(y)), np.asarray(x_dense),
                               rtol=0, atol=1e-13)
    assert 1 <= int(refreshed) <= int(its)


@pytest.mark.parametrize("blocks, size", [([[0, 1], [1, 2]], 3), ([[0, 1], [2, -1]], 4),
                                          ([0, 1, 2], 3)])
def test_pattern_rejects_a_layout_that_is_not_a_partition(blocks, size):
    with pytest.raises(ValueError):
        BlockPattern(blocks, size)


@pytest.mark.parametrize("name, nodes, params", MODELS[1:3])
def test_structured_kkt_solve_matches_the_dense_one(name, nodes, params, monkeypatch):
    case = make_case(name, nodes, params)
    model = case.model
    prm = {k: jnp.asarray(v, jnp.float64) for k, v in case.model_params().items()}
    base, x = _state(case)
    q = model.retract(base, x)
    v = jnp.asarray(np.random.default_rng(2).standard_normal(model.n_dof))
    monkeypatch.setattr(_interfaces, "DENSE_KKT", 0)  # the structured path at any size
    a = jit(model.acceleration)(q, v, prm)
    m = model.constraints(q, prm).shape[0]
    model._patterns[model.n_dof + m] = None  # the dense path
    a_dense = jit(model.acceleration)(q, v, prm)
    del model._patterns[model.n_dof + m]
    np.testing.assert_allclose(np.asarray(a), np.asarray(a_dense), rtol=1e-10,
                               atol=1e-10 * float(np.abs(a_dense).max()))


@pytest.mark.xdist_group("cantilever-flutter")
def test_structured_kvaerno5_stage_solve_is_the_dense_newton_solve():
    # (I - c J) d = r by the Schur complement and block LU against a dense solve with
    # the ODE's Jacobian J = d(q', v', W') / d(q, v, W) from automatic differentiation,
    # at a state off equilibrium (a direct solve: round-off times its conditioning), on
    # the open cantilever with its volume constraint (index-1): every block of the solve
    from vibench.schemes.kvaerno5_structured import stage_solver

    case = make_case("cantilever-flutter", 6, {"u": 5.0})
    model = case.model
    prm = {k: jnp.asarray(v, jnp.float64) for k, v in case.model_params().items()}
    q, v = (jnp.asarray(a) for a in case.initial_state())
    rng = np.random.default_rng(5)
    v = v + 0.1 * jnp.asarray(rng.standard_normal(v.shape))
    n, c = model.n_dof, 2.6e-3
    field, factors, newton_solve = stage_solver(model, prm, c)

    def flat(y):
        out = field(y[:n], y[n:2 * n])
        return jnp.concatenate([out[0], out[1], jnp.atleast_1d(out[2])])

    y = jnp.concatenate([q, v, jnp.zeros(1)])
    dense = jnp.eye(2 * n + 1) - c * jax.jit(jax.jacfwd(flat))(y)
    r = jnp.asarray(rng.standard_normal(2 * n + 1))
    want = np.linalg.solve(np.asarray(dense), np.asarray(r))
    got = jax.jit(lambda q, v, r: newton_solve(factors(q, v), (r[:n], r[n:2 * n], r[2 * n])))(
        q, v, r)
    got = np.concatenate([np.asarray(got[0]), np.asarray(got[1]), np.atleast_1d(got[2])])
    cond = np.linalg.cond(np.asarray(dense))
    assert np.max(np.abs(got - want)) <= 10 * EPS * cond * np.max(np.abs(want))


@pytest.mark.slow  # diffrax's dense Kvaerno5 compiles for about 25 s: nox -s verify
@pytest.mark.xdist_group("cantilever-flutter")
def test_structured_kvaerno5_takes_diffrax_kvaerno5_steps():
    # diffrax-kvaerno5 at fixed steps (the structured stages) against diffrax's own
    # Kvaerno5 at the same steps: the same tableau and stage equations, solved by each
    # Newton to its tolerance (diffrax's chord to 1e-8 of the stage's size), so the two
    # agree to that tolerance per step; the conformance suite's nodes and frames (its
    # executables) at a step past the explicit limit
    from vibench.schemes._diffrax_base import DiffraxScheme

    from vibench import _registry

    scheme, steps = _registry.scheme("diffrax-kvaerno5"), 20
    nodes, params = smoke_setup("cantilever-flutter")
    case = make_case("cantilever-flutter", nodes, dict(params))
    ours = scheme.solve(case, 1e-2, steps, frames=CHECK_FRAMES)
    theirs = DiffraxScheme.solve(scheme, case, 1e-2, steps, frames=CHECK_FRAMES)
    assert ours.status == theirs.status == "ok", (ours.reason, theirs.reason)
    assert ours.stats["newton_iterations"] >= 6  # six implicit stages, one iteration each
    # the last frame (diffrax saves its other frames by dense interpolation between steps)
    q, p = theirs.q[-1], theirs.p[-1]
    assert np.max(np.abs(ours.q[-1] - q)) <= 1e-8 * steps * np.max(np.abs(q))
    assert np.max(np.abs(ours.p[-1] - p)) <= 1e-8 * steps * np.max(np.abs(p))
