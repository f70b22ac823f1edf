"""Shared base of the diffrax Runge-Kutta baselines.

The semi-discrete equations as an explicit first-order ODE in ``(q, v)``
(multipliers, where a model has them, eliminated at acceleration level;
rotations, where a model has them, as unit quaternions with ``q' = q (0,
omega) / 2``), so nothing the baseline does not conserve by itself is
projected back: the constraint residual and the quaternions' norm drift.  Fixed
steps by default; adaptive (PID controller) when ``rtol``/``atol`` are given.
``throw=False``: a solver failure is data (``sol.result``), not an exception.
A run that diverges stops there (a terminating event: a state that is not finite
or has grown past ``BLOWUP`` times its initial size) instead of stepping its
overflowed state to the horizon or to the step cap; it is an ``unstable`` row.
The step-size controller is wrapped (``_Tracking``) so that the extremes over
every accepted step are accumulated inside diffrax's loop, in its state.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vibench import Trajectory
from vibench._compiled import compiled, timed
from vibench._interfaces import AbstractCase, AbstractScheme
from vibench._loops import extremes_init, extremes_out, extremes_update, step_measures
from vibench._runner import BLOWUP

#: diffrax's code for a solve its event terminated (the run diverged)
_EVENT = next(i for i, m in enumerate(diffrax.RESULTS._index_to_message)
              if "because an event occurred" in m)

MAX_STEPS = 2**31 - 1  # unbounded: ForwardMode runs a plain while_loop


class DiffraxScheme(AbstractScheme):
    family: ClassVar[str] = "runge-kutta"
    symplectic: ClassVar[bool] = False
    adaptive: ClassVar[bool] = True
    model_kinds: ClassVar[frozenset[str]] = frozenset({"lagrangian"})
    #: Runge-Kutta methods conserve linear invariants exactly (Hairer et al. IV.1)
    conserves: ClassVar[frozenset[str]] = frozenset({"linear_momentum"})
    stages: ClassVar[int]

    def conserved(self, model):
        # a linear invariant of the ODE in (q, v) only where the momentum is linear in it
        return self.conserves if model.momentum_linear else frozenset()

    def make_solver(self, adaptive: bool) -> diffrax.AbstractSolver:
        raise NotImplementedError

    def solve(self, case: AbstractCase, dt, steps, frames=201, rtol=None, atol=None, repeats=1,
              max_steps=None):
        model = case.model
        adaptive = rtol is not None or atol is not None
        prm = {k: jnp.asarray(v, dtype=jnp.float64) for k, v in case.model_params().items()}
        q0, v0 = (jnp.asarray(a, dtype=jnp.float64) for a in case.initial_state())
        solver = self.make_solver(adaptive)
        # open models carry the work of their forces, W' = f . v, as a third state
        def field(t, y, prm):
            q, v, w = y
            power = jnp.zeros_like(w) if model.closed else model.power(q, v, prm)
            return model.q_rate(q, v), model.acceleration(q, v, prm), power

        # jitted: each stage, and each Jacobian an implicit solver takes, reuses one trace
        # of the model's equations instead of tracing them again
        term = diffrax.ODETerm(jax.jit(field))
        cap = MAX_STEPS if max_steps is None or not adaptive else int(max_steps)

        def run(prm, q0, v0, dt, steps, tols, fold):
            # the tolerances are traced: a ladder of them shares one executable
            inner = (diffrax.PIDController(rtol=tols[0], atol=tols[1]) if adaptive
                     else diffrax.ConstantStepSize())
            measure = step_measures(model, prm)

            def at(y):  # (q, v, work)
                return measure(y[0], y[1], model.momentum(y[0], y[1], prm), y[2])

            controller = (_TrackingAdaptive(inner=inner, measure=at, fold=fold, rtol=inner.rtol,
                                            atol=inner.atol, norm=inner.norm)
                          if adaptive else _Tracking(inner=inner, measure=at, fold=fold))
            t1 = dt * steps.astype(dt.dtype)
            ts = jnp.linspace(0.0, t1, frames)
            limit = BLOWUP * jnp.maximum(1.0, jnp.max(jnp.abs(q0)))

            def diverged(t, y, args, **kwargs):
                q, v, _ = y
                finite = jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(v))
                return ~finite | (jnp.max(jnp.abs(q)) > limit)

            sol = diffrax.diffeqsolve(
                term, solver, t0=0.0, t1=t1, dt0=dt, y0=(q0, v0, jnp.zeros(())), args=prm,
                saveat=diffrax.SaveAt(ts=ts, controller_state=True),
                stepsize_controller=controller, event=diffrax.Event(diverged),
                max_steps=cap, adjoint=diffrax.ForwardMode(), throw=False,
            )
            qs, vs, ws = sol.ys
            ps = jax.vmap(model.momentum, in_axes=(0, 0, None))(qs, vs, prm)
            return (sol.ts, qs, ps, ws, sol.result._value, sol.stats["num_steps"],
                    sol.stats.get("num_rejected_steps", jnp.asarray(0)),
                    extremes_out(sol.controller_state[1]))

        # extremes over every accepted step, unless the frames are every step (fixed steps);
        # traced, so that a ladder of step counts shares one executable
        fold = adaptive or frames - 1 < steps
        tols = jnp.asarray([rtol or 0.0, atol or 0.0], jnp.float64)
        args = (prm, q0, v0, jnp.asarray(dt, jnp.float64), jnp.asarray(steps), tols,
                jnp.asarray(fold))
        key = (type(self).__name__, model.static_key(), frames, adaptive, cap)
        exe, compile_s = compiled(key, lambda: run, args)
        (ts, qs, ps, ws, result, nsteps, nrej, extremes), wall = timed(exe, args, repeats)
        qs, ps = np.array(qs), np.array(ps)
        status, reason, failed = "ok", None, None
        finite = np.all(np.isfinite(qs), axis=1) & np.all(np.isfinite(ps), axis=1)
        if int(result) == _EVENT:  # diverged: the frames after it are not filled in
            first = int(np.argmin(finite)) if not finite.all() else len(finite) - 1
            qs[first:], ps[first:] = np.nan, np.nan
            finite[first:] = False
            failed = int(round(first * steps / (frames - 1)))
            status, reason = "unstable", (f"state not finite or past {BLOWUP:g} x its initial "
                                          f"size by step {failed} (frame {first})")
        elif int(result) != 0:
            status, reason = "failed", f"diffrax: {_result_message(int(result))}"
        if not finite.all() and status == "ok":
            first = int(np.argmin(finite))
            failed = int(round(first * steps / (frames - 1)))
            status, reason = "unstable", f"state not finite by step {failed} (frame {first})"
        nsteps = int(nsteps)
        return Trajectory(
            t=np.asarray(ts), q=qs, p=ps, status=status, reason=reason, failed_step=failed,
            wall_time_s=wall, compile_time_s=compile_s, repeats=repeats,
            stats={"newton_iterations": None, "num_steps": nsteps,
                   "rhs_evals": nsteps * self.stages, "rejected_steps": int(nrej)},
            work=None if model.closed else np.asarray(ws),
            extremes=jax.tree_util.tree_map(lambda x: float(np.asarray(x)), extremes)
            if fold else None,
        )


class _Tracking(diffrax.AbstractStepSizeController):
    """A step-size controller that also folds every accepted step's state into the
    extremes accumulator (``vibench._loops``), carried in its own state."""

    inner: diffrax.AbstractStepSizeController
    measure: Callable = eqx.field(static=True)
    #: traced: whether to fold (off where the frames are every step, in one executable)
    fold: jax.Array

    def wrap(self, direction):
        return eqx.tree_at(lambda c: c.inner, self, self.inner.wrap(direction))

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        tnext, state = self.inner.init(terms, t0, t1, y0, dt0, args, func, error_order)
        return tnext, (state, extremes_init(self.measure(y0)))

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order,
                        controller_state):
        state, acc = controller_state
        keep, tprev, tnext, jump, state, result = self.inner.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, state)
        # a select, not a ``lax.cond`` (as in ``vibench._loops.frame_loop``)
        acc = extremes_update(acc, self.measure(y1_candidate), keep=self.fold & keep)
        return keep, tprev, tnext, jump, (state, acc), result


class _TrackingAdaptive(_Tracking, diffrax.AbstractAdaptiveStepSizeController):
    """``_Tracking`` of an adaptive controller: diffrax hands its tolerances on to an
    implicit solver's root finder only when the controller is adaptive."""

    rtol: jax.Array
    atol: jax.Array
    norm: Callable = eqx.field(static=True)


def _result_message(code: int) -> str:
    """The first line of the text diffrax attaches to a ``RESULTS`` code."""
    messages = diffrax.RESULTS._index_to_message
    return messages[code].splitlines()[0] if 0 <= code < len(messages) else f"code {code}"
