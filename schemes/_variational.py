"""Shared base of the variational (Lagrange-d'Alembert) one-step schemes.

A member is mostly data: its discrete Lagrangian and discrete forces, written
as functions ``L3(q0, q1, v)`` and ``f(q0, q1, v)`` of both end points and the
discrete velocity ``v = (q1 - q0) / dt``.  The chain rule gives

    D1 L_d = dL3/dq0 - dL3/dv / dt,     D2 L_d = dL3/dq1 + dL3/dv / dt,

and the step passes ``q1 = q0 + delta`` and ``v = delta / dt`` separately: the
velocity is formed without the cancellation of ``q1 - q0`` (which would put
round-off of order ``|q| eps / dt`` into every momentum update), and a term
of ``L3`` that depends on one end point only stays out of the other's
derivative, which keeps the Newton Jacobian cheap.

With no forces the discrete Noether theorem makes every momentum map of a
symmetry of ``L_d`` an exact invariant; the Newton tolerance sits at round-off
so that this holds to machine precision times the number of steps.
"""

from __future__ import annotations

import abc
import functools
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from vibench import Trajectory
from vibench._compiled import compiled, timed
from vibench._interfaces import AbstractCase, AbstractModel, AbstractScheme
from vibench._jax import jit
from vibench._loops import NOT_FINITE, SOLVE_FAILED, extremes_init, frame_loop, step_measures
from vibench._newton import newton_solve
from vibench._structured import chord_newton, empty_factors

#: the Newton test is on ``delta / dt`` (``floor = dt``), down to the round-off of
#: ``q1 = q0 + delta`` itself: this many ``eps |q0|``
ROUNDOFF = 8.0 * np.finfo(float).eps


class VariationalScheme(AbstractScheme):
    family: ClassVar[str] = "variational"
    symplectic: ClassVar[bool] = True
    implicit: ClassVar[bool] = True
    model_kinds: ClassVar[frozenset[str]] = frozenset({"lagrangian"})
    newton_tol: ClassVar[float] = 1e-13
    newton_maxiter: ClassVar[int] = 20
    #: ``(a, b)`` where on a separable model (``AbstractModel.separable``) the discrete
    #: Lagrangian is ``dt [1/2 v.M v - a V(q0) - b V(q1)]``: its Euler-Lagrange equations
    #: are then explicit, a kick, a drift and a kick (``_explicit_step``), and are taken
    #: so rather than by Newton; None: always by Newton
    separable_weights: ClassVar[tuple[float, float] | None] = None

    @abc.abstractmethod
    def discrete_lagrangian(self, model: AbstractModel, q0, q1, v, dt, prm):
        """``L3(q0, q1, v)``, the discrete Lagrangian with ``v = (q1 - q0) / dt``."""

    @abc.abstractmethod
    def discrete_forces(self, model: AbstractModel, q0, q1, v, dt, prm):
        """``(f-, f+)``, the discrete Lagrange-d'Alembert forces at ``(q0, q1)``."""

    def _legendre(self, model, prm, dt):
        """``(D1 L_d, D2 L_d)`` at ``(q0, q1 = retract(q0, delta), v = delta / dt)``.

        On a vector space ``D1 = dL3/dq0 - dL3/dv / dt``: two gradients, so that
        neither differentiates a term it does not use.  On a Lie group the
        derivatives are left-trivialized (along ``retract(q, eps)``) and
        ``v = local(q0, q1) / dt`` contributes through the derivative of
        ``local``; its value is ``delta / dt``, formed without cancellation.
        """
        lag = self.discrete_lagrangian
        if not model.lie:
            grads_0 = jax.grad(lag, argnums=(1, 3))
            grads_1 = jax.grad(lag, argnums=(2, 3))

            def d1(q0, q1, v):
                g0, gv = grads_0(model, q0, q1, v, dt, prm)
                return g0 - gv / dt

            def d2(q0, q1, v):
                g1, gv = grads_1(model, q0, q1, v, dt, prm)
                return g1 + gv / dt

            return d1, d2

        zero = model.tangent_zeros()

        def d1(q0, q1, v):
            g0, gv = jax.grad(lambda e, w: lag(model, model.displace(q0, e), q1, w, dt, prm),
                              argnums=(0, 1))(zero, v)
            _, back = jax.vjp(lambda e: model.local(model.displace(q0, e), q1), zero)
            return g0 + back(gv)[0] / dt

        def d2(q0, q1, v):
            g1, gv = jax.grad(lambda e, w: lag(model, q0, model.displace(q1, e), w, dt, prm),
                              argnums=(0, 1))(zero, v)
            _, back = jax.vjp(lambda e: model.local(q0, model.displace(q1, e)), zero)
            return g1 + back(gv)[0] / dt

        return d1, d2

    def explicit_on(self, model: AbstractModel) -> bool:
        """Whether this scheme's step on ``model`` is explicit (``_explicit_step``)."""
        return (self.separable_weights is not None and model.separable and not model.lie
                and model.closed and not model.constrained)

    def _explicit_step(self, model, prm, dt):
        """The step on a separable model, in closed form.

        With ``L_d = dt [1/2 v.M v - a V(q0) - b V(q1)]`` (``separable_weights``) and
        ``M`` diagonal and constant, ``p0 + D1 L_d = 0`` and ``p1 = D2 L_d`` are

            v = M^-1 (p0 - a dt grad V(q0)),   q1 = q0 + dt v,   p1 = M v - b dt grad V(q1):

        the discrete Euler-Lagrange equations, whose residual is linear in ``q1`` with the
        constant Jacobian ``-M / dt`` (so Newton with exact factors takes them in one
        iteration, at the cost of a residual, a block-tridiagonal solve and a second
        residual for its stopping test).  Trapezoidal (``a = b = 1/2``) it is
        Stoermer-Verlet; ``grad V`` at the new configuration is carried to the next step.
        The state is ``(q, p, work, grad V(q))``; no Newton iterations are counted.
        """
        a, b = self.separable_weights
        grad = model.potential_gradient
        mass = model.mass_diagonal(prm)

        def step(state):
            q0, p0, work, g0 = state
            v = (p0 - a * dt * g0) / mass
            q1 = q0 + dt * v
            g1 = grad(q1, prm)
            return (q1, mass * v - b * dt * g1, work, g1), jnp.zeros(2, int), jnp.asarray(True)

        def start(q0, p0, v0=None):
            return q0, p0, jnp.zeros(()), grad(q0, prm)

        return step, start

    def _step(self, model, prm, dt):
        if self.explicit_on(model):
            return self._explicit_step(model, prm, dt)
        d1, d2 = self._legendre(model, prm, dt)
        n = model.n_dof
        g_probe = model.constraints(jnp.zeros(model.n_coords), prm)
        m = 0 if g_probe is None else g_probe.shape[0]
        pattern = model.pattern(n + m)

        def residual(x, q0, p0, g_t):
            # SHAKE (Marsden & West 2001, sec. 3.5): p0 + D1 L_d + f- + G(q0)^T lam = 0
            # and g(q1) = 0; the constraint force is scaled by dt so lam is a pressure
            delta = x[:n]
            q1, v = model.retract(q0, delta), delta / dt
            fm, _ = self.discrete_forces(model, q0, q1, v, dt, prm)
            r = p0 + d1(q0, q1, v) + fm
            if not m:
                return r
            return jnp.concatenate([r + dt * g_t(x[n:])[0], model.constraints(q1, prm)])

        def floor(q0):
            # the test is on delta / dt, down to the round-off of q1 = q0 + delta
            size = jnp.concatenate([model.coordinate_size(q0), jnp.zeros(m)])
            return dt + ROUNDOFF / self.newton_tol * size

        def step(state):
            q0, p0, work, (x_prev, x_prev2), fac, have, theta = state
            # the next step extrapolated linearly from the last two (a first
            # step repeats its guess): an O(dt^3) start for a smooth motion
            guess = jnp.where(have, 2.0 * x_prev - x_prev2, x_prev)
            g_t = None
            if m:
                zero = model.tangent_zeros()
                _, g_of = jax.linearize(
                    lambda e: model.constraints(model.displace(q0, e), prm), zero)
                g_t = jax.linear_transpose(g_of, zero)
            fn = functools.partial(residual, q0=q0, p0=p0, g_t=g_t)
            opts = dict(tol=self.newton_tol, maxiter=self.newton_maxiter, measured=n)
            if pattern is None:
                x, its, ok = newton_solve(fn, guess, **opts)
                refreshed = its
            else:
                # on a Lie group the Newton matrix by differences: the products through
                # the residual's derivative were a quarter of an SE(3) tube step's
                # operations (garden hose, midpoint: 12 096 -> 9 193); a vector-space
                # step keeps the exact Jacobian, with which a residual linear in delta
                # (the trapezoid's and symplectic Euler's on a rod) converges in one
                # iteration
                y, its, ok, fac, refreshed, theta = chord_newton(
                    pattern.wrap(fn), pattern, pattern.to_blocks(guess), fac, have, theta,
                    floor=pattern.to_blocks(floor(q0)), differences=model.lie, **opts)
                x = pattern.from_blocks(y)
            delta = x[:n]
            q1, v = model.retract(q0, delta), delta / dt
            fm, fp = self.discrete_forces(model, q0, q1, v, dt, prm)
            # discrete work of the Lagrange-d'Alembert forces: (f- + f+) . v
            new = (q1, d2(q0, q1, v) + fp, work + jnp.dot(fm + fp, v), (x, x_prev), fac,
                   jnp.asarray(True), theta)
            return new, jnp.stack([its, refreshed]), ok

        def start(q0, p0, v0=None):
            """Initial guess (the free motion's step, zero multipliers) and empty factors.

            ``v0``: the velocity ``p0`` was made from, when known (the guess then takes no
            inverse Legendre transform, whose mass matrix is a second derivative to compile).
            """
            v = model.velocity(q0, p0, prm) if v0 is None else v0
            guess = jnp.concatenate([dt * v, jnp.zeros(m)])
            fac = empty_factors(pattern) if pattern is not None else jnp.zeros(())
            return (q0, p0, jnp.zeros(()), (guess, guess), fac, jnp.asarray(False),
                    jnp.asarray(1.0))

        return step, start

    def solve(self, case: AbstractCase, dt, steps, frames=201, rtol=None, atol=None, repeats=1,
              max_steps=None):
        model = case.model
        prm = {k: jnp.asarray(v, dtype=jnp.float64) for k, v in case.model_params().items()}
        q0, v0 = (jnp.asarray(a, dtype=jnp.float64) for a in case.initial_state())

        def run(prm, q0, v0, p0, acc0, dt, steps, fold):
            step, start = self._step(model, prm, dt)
            state0 = start(q0, p0, v0)
            base = step_measures(model, prm)

            def measure(s):  # (q, p, work): the energy at the velocity of (q, p)
                v, energy = model.velocity_and_energy(s[0], s[1], prm)
                return base(s[0], v, s[1], s[2], energy=energy)

            return frame_loop(step, state0, steps, frames, save=lambda s: s[:3],
                              measure=measure, fold=fold, acc0=acc0)

        # extremes over every step where the frames are not every step (the loop then
        # evaluates the energy, and its velocity, at each step: a mass-matrix solve on a
        # tube); traced, so that a ladder of step counts shares one executable.  The
        # initial momentum and measures come from one small executable per model shape
        # (``initial_measures``), shared by every variational scheme: a second copy of
        # the measures in the step's executable took 17% of its compile on SE(3)
        fold = frames - 1 < steps
        p0, acc0 = initial_measures(model)(q0, v0, prm)
        args = (prm, q0, v0, p0, acc0, jnp.asarray(dt, jnp.float64), jnp.asarray(steps),
                jnp.asarray(fold))
        key = (type(self).__name__, model.static_key(), frames)
        exe, compile_s = compiled(key, lambda: run, args)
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
            extremes=_numpy(extremes) if fold else None,
        )


#: ``initial_measures`` compiled, one per model shape
_INITIAL: dict = {}


def initial_measures(model: AbstractModel):
    """Compiled ``(q0, v0, prm) -> (p0, acc0)``: the momentum of the initial state and the
    extremes accumulator at it (``vibench._loops.extremes_init``), its measures taken as
    the step loop takes them (the energy at the velocity of ``(q0, p0)``)."""
    key = (type(model).__name__, model.static_key())
    if key not in _INITIAL:
        def first(q0, v0, prm):
            p0 = model.momentum(q0, v0, prm)
            v, energy = model.velocity_and_energy(q0, p0, prm)
            measured = step_measures(model, prm)(q0, v, p0, jnp.zeros(()), energy=energy)
            return p0, extremes_init(measured)

        _INITIAL[key] = jit(first)
    return _INITIAL[key]


def _numpy(tree):
    return jax.tree_util.tree_map(lambda x: float(np.asarray(x)), tree)
