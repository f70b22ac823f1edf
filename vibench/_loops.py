"""The compiled time loop shared by the one-step schemes.

Frames are saved at ``frames`` evenly spaced step indices; the steps between
two frames run in a ``while_loop`` whose trip count is traced, so changing dt
or the number of steps does not recompile.  The loop stops stepping at the
first non-finite state or failed implicit solve and records where.

``step_measures`` and the ``extremes_*`` functions accumulate, inside a compiled
loop, the extremes over every step of the quantities a row reports as maxima
(``Trajectory.extremes``): a run saves frames, and a maximum over frames misses
what happens between them.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

#: codes for why stepping stopped
OK, NOT_FINITE, SOLVE_FAILED = 0, 1, 2


def step_measures(model, prm) -> Callable:
    """``(q, v, p, work, energy=None) -> (deviations, magnitudes)`` of one state of ``model``
    (``energy``: its value where the caller has it, ``model.energy(q, v)`` otherwise).

    Deviations are taken from their initial values (the energy, the energy less
    the forces' work on an open model, each momentum map on a free one);
    magnitudes are taken as they are (the constraint residual, the rotations'
    unit-norm drift).  The same quantities, per frame, as the runner's diagnostics.
    """

    def measure(q, v, p, work, energy=None):
        if energy is None:
            energy = model.energy(q, v, prm)
        dev = {"energy": energy}
        if not model.closed:
            dev["balance"] = energy - work
        if model.free:
            for key, val in model.momentum_maps(q, p, prm).items():
                dev[f"maps_{key}"] = jnp.atleast_1d(val)
        mag = {}
        g = model.constraints(q, prm)
        if g is not None:
            mag["volume"] = jnp.max(jnp.abs(g))
        rot = model.rotation_drift(q)
        if rot is not None:
            mag["rotation"] = rot
        return dev, mag

    return measure


def extremes_init(measured):
    """The accumulator at the initial state: its values, zero deviation so far."""
    dev, mag = measured
    return (dev, {k: jnp.zeros(()) for k in dev}, {k: jnp.abs(v) for k, v in mag.items()})


def extremes_update(acc, measured, keep=True):
    """Fold one more state (``keep``: whether it counts, e.g. an accepted step)."""
    dev0, dev_max, mag_max = acc
    dev, mag = measured
    dev_max = {k: jnp.where(keep, jnp.maximum(dev_max[k], jnp.linalg.norm(
        jnp.atleast_1d(dev[k] - dev0[k]))), dev_max[k]) for k in dev_max}
    mag_max = {k: jnp.where(keep, jnp.maximum(mag_max[k], jnp.abs(mag[k])), mag_max[k])
               for k in mag_max}
    return dev0, dev_max, mag_max


def extremes_out(acc) -> dict:
    """``{'energy': max |E - E(0)|, 'balance': ..., 'volume': max |g|, 'rotation': ...,
    'maps': {'linear': max |P - P(0)|, ...}}`` over every state folded in."""
    _, dev_max, mag_max = acc
    out = {k: v for k, v in dev_max.items() if not k.startswith("maps_")}
    out.update(mag_max)
    maps = {k[5:]: v for k, v in dev_max.items() if k.startswith("maps_")}
    if maps:
        out["maps"] = maps
    return out


def frame_loop(
    step: Callable,
    state0,
    steps: jax.Array,
    frames: int,
    save: Callable = lambda state: state,
    measure: Callable | None = None,
    fold=True,
    acc0=None,
):
    """Advance ``state0`` by ``steps`` calls of ``step``.

    ``step(state) -> (state, counts, converged)``, ``counts`` an integer array
    of shape (2,) (Newton iterations, Jacobian updates) summed over the steps.  Returns the saved
    part ``save(state)`` of the states (leading axis ``frames``), the step
    index of each frame, the total iteration count, the failing step (-1 if
    none), the failure code and the extremes over every step (``extremes_out``;
    None without ``measure``, a function of the saved part as ``step_measures``'s
    result of it; ``fold``, traced, switches the accumulation off (the measures are still
    taken) where the frames are every step, without another executable; ``acc0``: the
    accumulator at the initial state, ``extremes_init`` of its measures, where the caller
    has it from elsewhere, so that the executable holds no second copy of ``measure``).
    Only the saved part is tested for finiteness.
    """
    fold_in = measure is not None

    def advance(carry, f):
        target = (f * steps) // (frames - 1)

        def cond(c):
            return (c[1] < target) & (c[3] < 0)

        def body(c):
            state, k, its, bad, code, acc = c
            new, it, conv = step(state)
            finite = jnp.all(jnp.asarray(
                [jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(save(new))]))
            fail = ~finite | ~conv
            code = jnp.where(fail & (bad < 0), jnp.where(finite, SOLVE_FAILED, NOT_FINITE), code)
            bad = jnp.where(fail & (bad < 0), k + 1, bad)
            if fold_in:  # a select, not a ``lax.cond``: the conditional cost more per
                # step than the measures it skipped (2.4 of 8 us on the 64-node rod)
                acc = extremes_update(acc, measure(save(new)), keep=fold)
            return new, k + 1, its + it, bad, code, acc

        carry = jax.lax.while_loop(cond, body, carry)
        return carry, (save(carry[0]), carry[1])

    acc = None if not fold_in else acc0 if acc0 is not None else extremes_init(
        measure(save(state0)))
    init = (state0, jnp.asarray(0), jnp.zeros(2, int), jnp.asarray(-1), jnp.asarray(OK), acc)
    (_, _, its, bad, code, acc), (saved, ks) = jax.lax.scan(advance, init, jnp.arange(frames))
    return saved, ks, its, bad, code, None if acc is None else extremes_out(acc)
