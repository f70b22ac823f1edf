"""The asynchronous variational integrator (``spacetime-avi``) and the graded rod.

What the scheme claims, each checked against something that could fail: the
level rule; the event sequence in time order (against a plain loop over the
events, written apart from the compiled schedule); the coincidence with
``spacetime-vi`` where every level is 1; exact momentum maps over 10^4 macro
steps.  The conformance suite's checks on the graded rod (a well-formed row
without recompiling, the observed order in the macro step, bounded energy and
exact momenta) run with ``nox -s verify`` (the case marks them slow).
"""

import numpy as np
import pytest
from vibench.schemes.spacetime_avi import element_frequencies, expected_gain, levels_of

from vibench import _registry
from vibench._runner import Cell, make_case, run_cell
from vibench.conformance import EPS
from vibench.models.graded_rod import stiff_segments


def test_levels_round_up_to_divisors_of_the_finest():
    assert list(levels_of(np.array([1.0, 1.0, 2.5, 6.0]))) == [1, 1, 3, 6]
    # 5 does not divide 6: its events would fall off the fine grid, so it takes 6
    assert list(levels_of(np.array([2.0, 9.0, 12.0]))) == [1, 6, 6]
    assert list(levels_of(np.array([3.0, 3.0]))) == [1, 1]


@pytest.mark.parametrize("contrast, level", [(1.0, 1), (9.0, 3), (10.0, 4), (100.0, 10)])
def test_levels_follow_the_wave_speed(contrast, level):
    """All stiffnesses times c: the stiff elements' frequencies are sqrt(c) times higher."""
    case = make_case("graded-rod", 32, {"contrast": contrast})
    levels = _registry.scheme("spacetime-avi").levels(case)
    stiff = case.model.stiff
    assert stiff.sum() == 3 and stiff[-3:].all()
    assert set(levels[~stiff]) == {1} and set(levels[stiff]) == {level}
    prm = {k: np.float64(v) for k, v in case.model_params().items()}
    om = element_frequencies(case.model, prm)
    np.testing.assert_allclose(om[stiff] / om[~stiff].max(), np.sqrt(contrast), rtol=1e-9)
    assert expected_gain(levels) == pytest.approx(31 * level / (28 + 3 * level))


def test_stiff_region_has_at_least_one_segment():
    assert stiff_segments(3, 0.9, 0.1).tolist() == [False, True]
    assert stiff_segments(11, 0.0, 0.2).tolist() == [True, True] + [False] * 8


def _event_loop(case, dt, steps):
    """The discrete Euler-Lagrange equations as an event sequence, one event at a time:
    element e kicks its nodes by -(dt / k_e) grad V_e at t = j dt / k_e (half at the run's
    two ends), every node drifting freely in between."""
    import jax
    import jax.numpy as jnp

    model = case.model
    levels = _registry.scheme("spacetime-avi").levels(case)
    prm = {k: jnp.float64(v) for k, v in case.model_params().items()}
    n = model.nodes
    q, v = (np.asarray(a, float) for a in case.initial_state())
    mass = np.asarray(model.mass_diagonal(prm))
    p = mass * v
    grad = jax.jit(jax.grad(lambda qa, qb, e: model.segment_energy(qa[None], qb[None], prm,
                                                                   e[None])[0],
                            argnums=(0, 1)))
    events = sorted((j * dt / k, e, k) for e, k in enumerate(levels)
                    for j in range(steps * k + 1))
    t = 0.0
    for time, e, k in events:
        q = q + (time - t) * p / mass
        t = time
        end = time < 1e-9 * dt or time > (steps - 1e-9) * dt
        weight = dt / k * (0.5 if end else 1.0)
        g = q.reshape(n, 3)
        ga, gb = grad(g[e], g[e + 1], jnp.asarray(e))
        kick = np.zeros((n, 3))
        kick[e] += np.asarray(ga)
        kick[e + 1] += np.asarray(gb)
        p = p - weight * kick.reshape(-1)
    return q, p


def test_compiled_schedule_is_the_event_sequence():
    """Levels 1 and 3 (contrast 9) on 6 nodes: the scan over fine sub-steps with its switch
    of active groups takes the same states as the events processed one by one in time order."""
    case = make_case("graded-rod", 6, {"contrast": 9.0, "start": 0.5, "extent": 0.5})
    assert sorted(set(_registry.scheme("spacetime-avi").levels(case))) == [1, 3]
    dt, steps = 2e-3, 7
    q_ref, p_ref = _event_loop(case, dt, steps)
    traj = _registry.scheme("spacetime-avi").solve(case, dt, steps, frames=steps + 1)
    scale = np.abs(q_ref).max()
    assert np.abs(traj.q[-1] - q_ref).max() <= 1e3 * EPS * scale
    assert np.abs(traj.p[-1] - p_ref).max() <= 1e3 * EPS * np.abs(p_ref).max()


def test_compiled_schedule_is_the_event_sequence_with_apart_stiff_segments():
    """Two stiff segments apart (the first and the fourth of five): the fine sub-steps move
    only their nodes, gathered from two places, and still take the event sequence's states."""
    from vibench.models.graded_rod import GradedRod

    case = make_case("graded-rod", 6, {"contrast": 9.0, "start": 0.5, "extent": 0.5})
    case.model = GradedRod(6, [True, False, False, True, False])
    assert list(_registry.scheme("spacetime-avi").levels(case)) == [3, 1, 1, 3, 1]
    dt, steps = 2e-3, 7
    q_ref, p_ref = _event_loop(case, dt, steps)
    traj = _registry.scheme("spacetime-avi").solve(case, dt, steps, frames=steps + 1)
    assert np.abs(traj.q[-1] - q_ref).max() <= 1e3 * EPS * np.abs(q_ref).max()
    assert np.abs(traj.p[-1] - p_ref).max() <= 1e3 * EPS * np.abs(p_ref).max()


def test_coincides_with_spacetime_vi_where_every_level_is_one():
    """Contrast 1: every element at level 1, the scheme is Stoermer-Verlet, which is what
    the trapezoidal spacetime-vi is on a separable model; the same states to its Newton
    tolerance (1e-13 relative per step) times the steps."""
    case = make_case("graded-rod", 8, {"contrast": 1.0})
    steps = 400
    avi = _registry.scheme("spacetime-avi").solve(case, 5e-4, steps, frames=steps + 1)
    vi = _registry.scheme("spacetime-vi").solve(case, 5e-4, steps, frames=steps + 1)
    assert avi.status == vi.status == "ok"
    err = np.abs(avi.q - vi.q).max() / np.abs(vi.q).max()
    assert err <= 1e-13 * steps
    assert err > 0 or np.array_equal(avi.q, vi.q)


@pytest.mark.parametrize("contrast", [10.0, 100.0])
def test_momentum_maps_exact_over_ten_thousand_macro_steps(contrast):
    steps = 10_000
    row, _ = run_cell(Cell("graded-rod", "spacetime-avi", nodes=16, dt=5e-4, steps=steps,
                           params=(("contrast", contrast),), frames=101))
    assert row["status"] == "ok", row["reason"]
    for col in ("momentum_error", "angular_momentum_error"):
        assert row[col] <= 10 * EPS * steps, (col, row[col])
