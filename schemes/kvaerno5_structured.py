"""Kvaerno 5(4) at fixed steps with structured linear algebra: ``diffrax-kvaerno5``'s
fixed steps on the planar models, an L-stable implicit baseline at any node count.

The same explicit first-order ODE in ``(q, v)`` as the diffrax baselines
(``schemes._diffrax_base``; the forces' work ``W' = f . v`` as a third state on an
open model), stepped by the ESDIRK tableau of diffrax's ``Kvaerno5`` (seven
stages, the first explicit, diagonal ``gamma = 0.26``, stiffly accurate).  Each
implicit stage ``k = f(Y0 + h gamma k)`` is solved by a chord Newton whose
matrix ``I - c J`` (``c = h gamma``, ``J`` the ODE's Jacobian at the step's
start) is never formed: ``J`` holds ``M(q)^-1``, dense, but with

    F(q, v) = M(q) a(q, v),   F~_q x = d/dq [F - M(q) a*] x  (a* = a(q0, v0) fixed)

the velocity block of ``(I - c J) d = r`` is

    (M - c F_v - c^2 F~_q) d_v = M r_v + c F~_q r_q,   d_q = r_q + c d_v,

and ``M - c F_v - c^2 F~_q`` is block-tridiagonal where the model declares its
coupling (``AbstractModel.blocks``): factored once per step by block LU from a
few colored products (``vibench._structured``), O(nodes) per solve.  The stage
iteration stops when its update is below ``NEWTON_TOL`` relative to the state;
the mean number of iterations per step (six implicit stages) is reported as
``newton_iterations``.  diffrax's own Newton (optimistix's chord with a lineax
solve) takes a Jacobian it builds itself from the stage function, dense here
because of ``M^-1``, and does not report its iteration count; the stage loop is
therefore written here, on diffrax's tableau (``diffrax.Kvaerno5.tableau``),
and ``tests/test_structured.py`` checks it against diffrax's own fixed steps.
With constraints (the fluid's volume, in the index-1 form of the ODE) the
multipliers' rows border the same block-tridiagonal system.  Planar
(vector-space) models only: on SE(3) the rate ``q' = q (0, omega) / 2`` is not
``v`` and the reduction above does not hold as written.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from vibench.schemes._variational import initial_measures

from vibench import Trajectory
from vibench._compiled import compiled, timed
from vibench._interfaces import AbstractCase
from vibench._loops import NOT_FINITE, SOLVE_FAILED, frame_loop, step_measures
from vibench._structured import factor
from vibench._structured import solve as block_solve

#: the stage iteration's test: max |h gamma dk| <= NEWTON_TOL times the size of the
#: configuration (for the q part) and of the velocity and its change over the step (v)
NEWTON_TOL = 1e-10
NEWTON_MAXITER = 12
#: an update at least this fraction of the last has stopped contracting: the iteration is
#: at the round-off of the stage's right-hand side (the constrained tube's KKT solve
#: amplifies it), accepted there if below ``FLOOR_TOL``
STALL = 0.5
FLOOR_TOL = 1e-9


def applies(model) -> bool:
    """The structured stages run this model: planar (vector-space), with declared
    blocks, and more unknowns than a dense stage handles at no cost."""
    from vibench.schemes.diffrax_rk import DENSE_CHEAP

    return (not model.lie and model.blocks() is not None and model.n_dof > DENSE_CHEAP)


def solve(case: AbstractCase, dt, steps, frames=201, repeats=1) -> Trajectory:
    """``steps`` fixed steps of Kvaerno5 on ``case`` (``AbstractScheme.solve``'s result)."""
    model = case.model
    prm = {k: jnp.asarray(v, dtype=jnp.float64) for k, v in case.model_params().items()}
    q0, v0 = (jnp.asarray(a, dtype=jnp.float64) for a in case.initial_state())
    # extremes over every step where the frames are not every step (traced: a ladder of
    # step counts shares one executable)
    fold = frames - 1 < steps

    def run(prm, q0, v0, acc0, dt, steps, fold):
        step = _stepper(model, prm, dt)
        base = step_measures(model, prm)

        def save(s):
            q, v, w = s
            return q, model.momentum(q, v, prm), w

        def measure(saved):
            q, p, w = saved
            v, energy = model.velocity_and_energy(q, p, prm)
            return base(q, v, p, w, energy=energy)

        return frame_loop(step, (q0, v0, jnp.zeros(())), steps, frames, save=save,
                          measure=measure, fold=fold, acc0=acc0)

    # the measures at the initial state from the variational schemes' small executable
    # (the same measures: the energy at the velocity of (q, p)), not a copy in this one
    _, acc0 = initial_measures(model)(q0, v0, prm)
    args = (prm, q0, v0, acc0, jnp.asarray(dt, jnp.float64), jnp.asarray(steps),
            jnp.asarray(fold))
    exe, compile_s = compiled(("Kvaerno5Structured", model.static_key(), frames),
                              lambda: run, args)
    ((qs, ps, ws), ks, its, bad, code, extremes), wall = timed(exe, args, repeats)
    bad, code = int(bad), int(code)
    status, reason, failed = "ok", None, None
    if code == NOT_FINITE:
        status, reason, failed = "unstable", f"state not finite at step {bad}", bad
    elif code == SOLVE_FAILED:
        status, reason, failed = "failed", f"Newton did not converge at step {bad}", bad
    taken = int(np.asarray(ks)[-1])
    iters, updates = (int(c) for c in np.asarray(its))
    return Trajectory(
        t=np.asarray(ks) * dt, q=np.asarray(qs), p=np.asarray(ps),
        status=status, reason=reason, failed_step=failed,
        wall_time_s=wall, compile_time_s=compile_s, repeats=repeats,
        stats={"newton_iterations": iters / max(taken, 1),
               "jacobian_updates": updates / max(taken, 1), "num_steps": taken,
               "rhs_evals": None},
        work=None if model.closed else np.asarray(ws),
        extremes=jax.tree_util.tree_map(lambda x: float(np.asarray(x)), extremes)
        if fold else None,
    )


def stage_solver(model, prm, c):
    """``(field, factors, newton_solve)`` of the stages with ``c = h gamma``: the ODE's
    right-hand side ``(q, v) -> (q', v', W')``, the factorization at ``(q, v)`` and the
    solve of ``(I - c J) d = r`` with it."""
    n = model.n_dof
    probe = model.constraints(jnp.zeros(model.n_coords), prm)
    m = 0 if probe is None else probe.shape[0]
    pattern = model.pattern(n + m)
    open_ = not model.closed

    def field(q, v):
        power = model.power(q, v, prm) if open_ else jnp.zeros(())
        return v, model.acceleration(q, v, prm), power

    def factors(q, v):
        """Block LU of the stage matrix at (q, v), and the products the solve needs.

        Without constraints ``S = M - c F_v - c^2 F~_q``; with them the index-1 form's
        linearization borders it: ``[S G^T; T 0]``, ``T = G - c H_v - c^2 H~_q`` with
        ``H(q, v) = -(d/dq (G v)) v - G(q) a*`` and the multipliers' change scaled by c.
        """
        a_star, lam_star = model.acceleration_and_multipliers(q, v, prm)
        zero = model.tangent_zeros()

        def g(qq, vv):  # F - M(q) a* - G(q)^T lam*: its derivatives are F~_q and F_v
            out = model.generalized_force(qq, vv, prm) - (
                model.momentum(qq, a_star, prm) - model.momentum(qq, zero, prm))
            if m:
                out = out - jax.vjp(lambda x: model.constraints(x, prm), qq)[1](lam_star)[0]
            return out

        def h(qq, vv):  # -(d/dq (G v)) v - G(q) a*: the constraint rows' H
            along = jax.jvp(lambda x: model.constraints(x, prm), (qq,), (a_star,))[1]
            return -model.constraint_curvature(qq, vv, prm) - along

        _, g_q = jax.linearize(lambda qq: g(qq, v), q)
        _, g_v = jax.linearize(lambda vv: g(q, vv), v)
        _, mass = jax.linearize(lambda x: model.momentum(q, x, prm), zero)
        if m:
            _, h_q = jax.linearize(lambda qq: h(qq, v), q)
            _, h_v = jax.linearize(lambda vv: h(q, vv), v)
            _, big_g = jax.linearize(lambda x: model.constraints(x, prm), q)
            g_t = jax.linear_transpose(big_g, zero)
        else:
            h_q = big_g = None

        def s_op(x):
            d_v = x[:n]
            top = mass(d_v) - c * g_v(d_v) - c * c * g_q(d_v)
            if not m:
                return top
            mu = x[n:]
            bottom = big_g(d_v) - c * h_v(d_v) - c * c * h_q(d_v)
            return jnp.concatenate([top + g_t(mu)[0], bottom])

        fac = factor(pattern.linear_blocks(pattern.wrap(s_op)))
        power_q = power_v = None
        if open_:
            _, power_q = jax.linearize(lambda qq: model.power(qq, v, prm), q)
            _, power_v = jax.linearize(lambda vv: model.power(q, vv, prm), v)
        return fac, g_q, h_q, mass, big_g, power_q, power_v

    def newton_solve(lin, r):
        """``(I - c J) d = r`` for ``d = (d_q, d_v, d_w)`` by the Schur complement."""
        fac, g_q, h_q, mass, big_g, power_q, power_v = lin
        r_q, r_v, r_w = r
        rhs = mass(r_v) + c * g_q(r_q)
        if m:
            rhs = jnp.concatenate([rhs, big_g(r_v) + c * h_q(r_q)])
        d_v = pattern.from_blocks(block_solve(fac, pattern.to_blocks(rhs)))[:n]
        d_q = r_q + c * d_v
        d_w = r_w + c * (power_q(d_q) + power_v(d_v)) if open_ else r_w
        return d_q, d_v, d_w

    return field, factors, newton_solve


def _tree(op, *xs):
    return jax.tree_util.tree_map(op, *xs)


def _stepper(model, prm, dt):
    """``step(state) -> (state, counts, converged)`` for ``frame_loop``: one Kvaerno5 step."""
    tab = diffrax.Kvaerno5.tableau
    c = dt * float(tab.a_diagonal[1])
    b_sol = jnp.asarray(tab.b_sol)
    field, factors, newton_solve = stage_solver(model, prm, c)
    tree = _tree

    a_full = np.zeros((tab.num_stages, tab.num_stages))
    p_full = np.zeros((tab.num_stages, tab.num_stages))
    for i in range(1, tab.num_stages):
        a_full[i, :i] = tab.a_lower[i - 1]
        p_full[i, :i] = tab.a_predictor[i - 1]
    a_full, p_full = jnp.asarray(a_full), jnp.asarray(p_full)

    def combine(weights, ks):
        return tree(lambda k: jnp.tensordot(weights, k, axes=1), ks)

    def step(state):
        q0, v0, _ = state
        y0 = state
        lin = factors(q0, v0)
        first = field(q0, v0)  # the explicit first stage (f at the step's start)
        ks = tree(lambda f: jnp.zeros((tab.num_stages,) + f.shape).at[0].set(f), first)
        scale_q = jnp.max(jnp.abs(q0))
        scale_v = jnp.max(jnp.abs(v0)) + dt * jnp.max(jnp.abs(first[1]))

        def stage(i, carry):
            # one body for the six implicit stages (one copy of the model's equations to
            # compile): the known part of stage i and the predictor's guess for its k
            ks, its, ok = carry
            known = tree(lambda y, k: y + dt * k, y0, combine(a_full[i], ks))
            guess = combine(p_full[i], ks)

            def stage_y(k):
                return tree(lambda y, kk: y + c * kk, known, k)

            def cond(carry):
                _, n, done, _ = carry
                return (~done) & (n < NEWTON_MAXITER)

            def body(carry):
                k, n, _, prev = carry
                y = stage_y(k)
                r = tree(lambda a, b: b - a, k, field(*y[:2]))  # f(Y) - k
                d = newton_solve(lin, r)
                k = tree(lambda a, b: a + b, k, d)
                # the update of the stage's configuration and velocity, each against its
                # own size (the work follows them: it is a quadrature of their power)
                size = jnp.maximum(jnp.max(jnp.abs(c * d[0])) / scale_q,
                                   jnp.max(jnp.abs(c * d[1])) / scale_v)
                # at the round-off floor the updates stop contracting
                stalled = (n > 0) & (size >= STALL * prev) & (size <= FLOOR_TOL)
                return k, n + 1, (size <= NEWTON_TOL) | stalled, size

            k, n, done, _ = jax.lax.while_loop(
                cond, body, (guess, jnp.asarray(0), jnp.asarray(False), jnp.asarray(jnp.inf)))
            ks = tree(lambda all_, kk: all_.at[i].set(kk), ks, k)
            return ks, its + n, ok & done

        ks, its, ok = jax.lax.fori_loop(1, tab.num_stages, stage,
                                        (ks, jnp.asarray(0), jnp.asarray(True)))
        new = tree(lambda y, k: y + dt * k, y0, combine(b_sol, ks))
        return new, jnp.stack([its, jnp.asarray(1)]), ok

    return step
