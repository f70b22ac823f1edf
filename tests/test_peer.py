"""The optional peer code (PyElastica's position Verlet) on the free rod.

Skipped unless ``pyelastica`` is installed (``nox -s peer`` installs it and runs
these, and CI runs that session).  What is asserted follows from the two
discretizations, not from a run: how its energy of the same initial state
differs from the model's, which invariants it keeps, its declared temporal
order, and that a diverging run is a row.
"""

import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("elastica")

from vibench.schemes import pyelastica_verlet as pv  # noqa: E402

from vibench import _registry  # noqa: E402
from vibench._runner import Cell, make_case, run_cell  # noqa: E402

EPS = np.finfo(float).eps
CASE = "free-rod-2d"
SCHEME = "pyelastica-verlet"


def _model_parts(case):
    prm = {k: jnp.asarray(v, jnp.float64) for k, v in case.model_params().items()}
    q0, v0 = (jnp.asarray(a, jnp.float64) for a in case.initial_state())
    m = case.model
    mass = m.mass_diagonal(prm)
    return {"translational": float(0.5 * jnp.sum(mass[1::3] * v0[1::3] ** 2)
                                   + 0.5 * jnp.sum(mass[2::3] * v0[2::3] ** 2)),
            "rotational": float(0.5 * jnp.sum(mass[0::3] * v0[0::3] ** 2)),
            "potential": float(m.potential(q0, prm)),
            "energy": float(m.energy(q0, v0, prm))}


def _peer_parts(case):
    rod = pv._Rod(case)
    inv = rod.invariants(rod.snapshot())
    r = rod.rod
    return {"translational": r.compute_translational_energy(),
            "rotational": r.compute_rotational_energy(),
            "potential": r.compute_bending_energy() + r.compute_shear_energy(),
            "energy": inv["energy"]}


def test_registered_and_supports_the_free_rod_only():
    scheme = _registry.scheme(SCHEME)
    assert scheme.supports(make_case(CASE, 8, {}))
    assert not scheme.supports(make_case("stretch3", None, {}))


def test_same_initial_state_energy_differs_by_the_end_half_elements_and_the_dilatation():
    residuals = []
    for nodes in (16, 32):
        case = make_case(CASE, nodes, {})
        ours, peer = _model_parts(case), _peer_parts(case)
        h = case.params["length"] / (nodes - 1)
        e = 1.0 + case.params["stretch"]
        # curvature lives on the interior Voronoi points: the two end half-elements
        # carry no bending energy (exactly, for the uniform initial curvature)
        bend_ends = 0.5 * case.params["EI"] * case.params["curvature"] ** 2 * h
        assert ours["potential"] - peer["potential"] == pytest.approx(bend_ends, rel=1e-10)
        assert ours["translational"] == pytest.approx(peer["translational"], rel=1e-13)
        # rotary inertia J / e of a stretched element, then the lumping, O(h^2)
        residuals.append(ours["rotational"] - peer["rotational"]
                         - (1.0 - 1.0 / e) * ours["rotational"])
    # what is left is the lumping's: second order in h, of one sign
    assert 0 < residuals[1] < residuals[0]
    order = np.log(residuals[0] / residuals[1]) / np.log(31 / 15)  # h = L / (nodes - 1)
    assert abs(order - 2.0) <= 0.3, order


def test_mapped_state_starts_at_the_case_initial_state():
    case = make_case(CASE, 16, {})
    traj = pv.PyElasticaVerlet().solve(case, 1e-4, 10, frames=3)
    q0, v0 = case.initial_state()
    g, g0 = traj.q[0].reshape(-1, 3), q0.reshape(-1, 3)
    np.testing.assert_allclose(g[:, 1:], g0[:, 1:], rtol=0, atol=1e-15)
    # interior node angles are exact for the arc; the ends take the end element's
    np.testing.assert_allclose(g[1:-1, 0], g0[1:-1, 0], rtol=0, atol=1e-14)
    h = case.params["length"] / (case.nodes - 1)
    assert g[-1, 0] - g0[-1, 0] == pytest.approx(-0.5 * case.params["curvature"] * h)
    mass = np.asarray(case.model.mass_diagonal(
        {k: jnp.asarray(v, jnp.float64) for k, v in case.model_params().items()}))
    p, p0 = traj.p[0].reshape(-1, 3), (mass * v0).reshape(-1, 3)
    np.testing.assert_allclose(p[:, 1:], p0[:, 1:], rtol=0, atol=1e-15)
    assert traj.invariants["energy"].shape == (3,)
    assert traj.invariants["maps"]["linear"].shape == (3, 2)


def test_linear_momentum_exact_energy_error_the_models_angular_momentum_first_order():
    steps = 2000
    row, _ = run_cell(Cell(CASE, SCHEME, nodes=32, dt=1e-4, steps=steps))
    half, _ = run_cell(Cell(CASE, SCHEME, nodes=32, dt=5e-5, steps=2 * steps))
    for r in (row, half):
        assert r["status"] == "ok", r["reason"]
        assert r["wall_time_s"] > 0 and r["compile_time_s"] >= 0
    # a linear invariant of the update: round-off per step
    assert row["momentum_error"] <= 10 * EPS * steps
    assert half["momentum_error"] <= 10 * EPS * 2 * steps
    # the energy error is the semi-discrete model's (a stretching rod of PyElastica is not
    # Hamiltonian), not the stepper's: a first-order stepper's error would halve with dt,
    # this one changes by less than the stepper's own share of it
    assert row["energy_error"] > 1e3 * EPS * steps
    assert abs(half["energy_error"] / row["energy_error"] - 1.0) < 0.25
    # the model's angular momentum, not an invariant of the peer's dilatation terms: far
    # above round-off, and kept to first order in dt (the declared temporal order)
    assert row["angular_momentum_error"] > 1e3 * EPS * steps
    ratio = row["angular_momentum_error"] / half["angular_momentum_error"]
    assert abs(np.log2(ratio) - pv.PyElasticaVerlet.temporal_order) <= 0.3, ratio


def test_observed_temporal_order_is_the_declared_first_order():
    case = make_case(CASE, 32, {})
    t_final = 0.2

    def final(dt):
        traj = pv.PyElasticaVerlet().solve(case, dt, int(round(t_final / dt)), frames=2)
        assert traj.status == "ok", traj.reason
        return traj.q[-1].reshape(-1, 3)[:, 1:]

    # successive differences: no reference solution whose own error would bias the ratio
    finals = [final(dt) for dt in (2e-4, 1e-4, 5e-5, 2.5e-5)]
    diffs = np.array([np.abs(a - b).max() for a, b in zip(finals[:-1], finals[1:], strict=True)])
    orders = np.log2(diffs[:-1] / diffs[1:])
    assert np.all(np.abs(orders - pv.PyElasticaVerlet.temporal_order) <= 0.3), orders


def test_a_diverging_run_is_an_unstable_row_and_a_second_call_does_not_recompile():
    row, _ = run_cell(Cell(CASE, SCHEME, nodes=32, dt=5e-3, steps=400, frames=5))
    assert row["status"] == "unstable" and row["reason"] and row["failed_step"] > 0
    again, _ = run_cell(Cell(CASE, SCHEME, nodes=8, dt=1e-4, steps=20, frames=3))
    assert again["status"] == "ok" and again["compile_time_s"] == 0.0
