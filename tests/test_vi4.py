"""The fourth-order composition ``spacetime-vi4``: its coefficients, its sub-steps, its invariants.

Its declared order 4, momentum maps and bounded energy are the conformance
suite's checks on every case it runs (tests/test_conformance.py).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from vibench.schemes.spacetime_vi import SpacetimeVI
from vibench.schemes.spacetime_vi4 import TRIPLE_JUMP

from vibench import _registry
from vibench._runner import Cell, make_case, run_cell
from vibench.conformance import smoke_setup

EPS = np.finfo(float).eps


def test_the_triple_jump_satisfies_the_order_four_conditions():
    g = np.asarray(TRIPLE_JUMP)
    assert abs(g.sum() - 1.0) <= 4 * EPS  # consistency
    assert abs((g**3).sum()) <= 16 * EPS  # the third-order error terms cancel
    assert g[0] == g[2] and g[1] < 0  # symmetric, so order 4 (not only 3)


@pytest.mark.parametrize("case", [
    "free-rod-2d",
    # forces and volume constraints in every sub-step; about 10 s: nox -s verify
    pytest.param("cantilever-flutter", marks=pytest.mark.slow)])
def test_a_step_is_three_trapezoidal_steps_of_the_jump_fractions(case):
    """The compiled composition equals ``spacetime-vi``'s step taken at g1 dt, g2 dt, g1 dt
    one after the other (each solve to round-off, so the two agree to round-off)."""
    nodes, params = smoke_setup(case)
    inst = make_case(case, nodes, dict(params))
    model = inst.model
    prm = {k: jnp.asarray(v, jnp.float64) for k, v in inst.model_params().items()}
    q0, v0 = (jnp.asarray(a, jnp.float64) for a in inst.initial_state())
    p0 = model.momentum(q0, v0, prm)
    dt, steps = 1e-3, 20

    def composed(q, p):
        step, start = _registry.scheme("spacetime-vi4")._step(model, prm, dt)
        state = jax.lax.fori_loop(0, steps, lambda _, s: step(s)[0], start(q, p, v0))
        return state[0], state[1]

    def separate(q, p):
        subs = [SpacetimeVI()._step(model, prm, g * dt) for g in TRIPLE_JUMP]
        # an explicit step's state carries the gradient at its configuration: each
        # sub-step takes the one before's; a Newton step's own guesses are its own
        explicit = SpacetimeVI().explicit_on(model)

        def macro(_, states):
            chain = states[-1]
            out = []
            for (step, _), state in zip(subs, states, strict=True):
                new, _, _ = step(chain if explicit else chain[:2] + state[2:])
                chain = new
                out.append(new)
            return tuple(out)

        states = tuple((q, p) + start(q, p, v0)[2:] for _, start in subs)
        return jax.lax.fori_loop(0, steps, macro, states)[-1][:2]

    q4, p4 = jax.jit(composed)(q0, p0)
    q2, p2 = jax.jit(separate)(q0, p0)
    assert np.all(np.isfinite(q4)) and np.all(np.isfinite(q2))
    assert np.max(np.abs(q4 - q2)) <= 1e-12 * (1.0 + np.max(np.abs(q2)))
    assert np.max(np.abs(p4 - p2)) <= 1e-12 * (1.0 + np.max(np.abs(p2)))


def test_momentum_maps_hold_over_ten_thousand_steps():
    """Exact discrete momentum maps: round-off per sub-step, three sub-steps a step."""
    steps = 10_000
    row, _ = run_cell(Cell("free-rod-2d", "spacetime-vi4", nodes=16, dt=2.5e-4, steps=steps))
    assert row["status"] == "ok", row["reason"]
    bound = 10 * EPS * 3 * steps
    assert row["momentum_error"] <= bound
    assert row["angular_momentum_error"] <= bound
