"""The SE(3) model and its scenes: exact momentum maps, the in-plane restriction, the ring.

The numbers asserted here are the claims of docs/physics.md, secs. 3-5, on the
spatial model: the variational schemes' momentum maps are exact to round-off
per step, the model restricted to a plane is the planar model, a closed loop
of fluid keeps its fluid momentum, and the volume constraint holds under a
strain-dependent section.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from vibench import _lie
from vibench._jax import jit
from vibench._runner import Cell, make_case, run_cell
from vibench.conformance import CHECK_FRAMES, smoke_setup
from vibench.models import PlanarRod, SpatialTube

EPS = np.finfo(float).eps
#: the in-plane cross-check: cantilever-flutter's verification stiffness, no gravity
IN_PLANE = {"beta": 0.2, "EA": 1e5, "GA": 1e5, "rhoI": 1e-5}
#: runs at the conformance suite's node counts and frames reuse its compiled code
#: (on the worker of the case's group in a parallel run)
ROD, HOSE, RING = (pytest.mark.xdist_group(c) for c in ("free-rod-3d", "garden-hose-3d",
                                                        "fluid-ring"))
SMOKE = {"nodes": smoke_setup("garden-hose-3d")[0], "frames": CHECK_FRAMES}
#: the conformance suite's conservation runs: the smoke nodes, the case's own motion
ROD_RUN, RING_RUN = ({"nodes": smoke_setup(c)[0], "frames": CHECK_FRAMES}
                     for c in ("free-rod-3d", "fluid-ring"))


@ROD
@pytest.mark.parametrize("scheme", ["spacetime-vi", "symplectic-euler"])
def test_free_rod_3d_momentum_vectors_are_exact_over_ten_thousand_steps(scheme):
    row, hist = run_cell(Cell("free-rod-3d", scheme, steps=10_000, **ROD_RUN))
    assert row["status"] == "ok", row["reason"]
    assert row["momentum_error"] <= 1e-12
    assert row["angular_momentum_error"] <= 1e-10
    # the Cayley update keeps unit quaternions to round-off (nothing projects them)
    assert row["rotation_drift"] <= 1e-12
    assert {"momentum_error", "angular_momentum_error", "rotation_drift"} <= set(hist)


@ROD
def test_free_rod_3d_runge_kutta_drift_is_its_truncation_error(drift_converges):
    # a quadratic invariant and the quaternions' norm are not conserved: their drifts are
    # the truncation error, converging at the method's order (at twice the case's step,
    # so that the finer run's drift stays well above round-off)
    dt = 2 * make_case("free-rod-3d", None, {}).default_dt
    rows = drift_converges("free-rod-3d", "diffrax-tsit5",
                           ("angular_momentum_error", "rotation_drift"), dt=dt, steps=5_000,
                           **ROD_RUN)
    # linear in (q, v): a linear invariant of RK, to round-off per step
    assert all(r["momentum_error"] <= 10 * EPS * r["steps"] for r in rows)


def test_the_spatial_rod_restricted_to_a_plane_is_the_planar_rod():
    """Strain energies, kinetic energies and forces of an in-plane state agree."""
    n = 7
    rng = np.random.default_rng(0)
    theta = 0.4 * rng.standard_normal(n)
    r = np.cumsum(0.17 * np.ones((n, 2)) + 0.02 * rng.standard_normal((n, 2)), axis=0)
    theta_dot, r_dot = rng.standard_normal(n), rng.standard_normal((n, 2))
    prm2 = {"length": 1.0, "EI": 1.3, "EA": 50.0, "GA": 30.0, "rhoA": 1.1, "rhoI": 0.05}
    prm3 = {**prm2, "GJ": 0.7, "gravity": 0.0, "beta": 0.0, "u": 0.0, "nu": 0.0, "chi": 0.0,
            "volume": 0.0}
    planar = PlanarRod(n)
    q2 = jnp.asarray(np.column_stack([theta, r]).reshape(-1))
    v2 = jnp.asarray(np.column_stack([theta_dot, r_dot]).reshape(-1))
    spatial = SpatialTube(n, "free-free", fluid=False)
    quat = np.asarray(_lie.exp(jnp.asarray(np.column_stack([0 * theta, 0 * theta, theta]))))
    zero = np.zeros((n, 1))
    q3, v3 = spatial.state(quat, np.hstack([r, zero]),
                           np.column_stack([0 * theta, 0 * theta, theta_dot]),
                           np.hstack([r_dot, zero]), prm3)
    q3, v3 = jnp.asarray(q3), jnp.asarray(v3)
    l2, l3 = jit(planar.lagrangian)(q2, v2, prm2), jit(spatial.lagrangian)(q3, v3, prm3)
    assert abs(float(l3 - l2)) <= 1e-13 * abs(float(l2))
    a2 = np.asarray(jit(planar.acceleration)(q2, v2, prm2)).reshape(n, 3)
    a3 = np.asarray(jit(spatial.acceleration)(q3, v3, prm3)).reshape(n, 6)
    scale = np.abs(a2).max()
    np.testing.assert_allclose(a3[:, 2], a2[:, 0], atol=1e-11 * scale)  # rotation about E3
    np.testing.assert_allclose(a3[:, 3:5], a2[:, 1:], atol=1e-11 * scale)
    assert np.abs(a3[:, [0, 1, 5]]).max() == 0.0  # nothing leaves the plane


@pytest.mark.slow  # an SE(3) linearization at 16 nodes, about 25 s: nox -s verify
@HOSE
def test_in_plane_cantilever_on_the_3d_model_matches_the_planar_critical_speed():
    planar = make_case("cantilever-flutter", 16, IN_PLANE).stability()
    spatial = make_case("garden-hose-3d", 16,
                        {**IN_PLANE, "gravity": 0.0, "motion": "planar"}).stability()
    assert planar["kind"] == spatial["kind"] == "flutter"
    # the bound is 0.5%; the in-plane linearizations are the same operator
    rel = abs(spatial["u_critical"] / planar["u_critical"] - 1.0)
    assert rel <= 1e-6, (spatial["u_critical"], planar["u_critical"])
    assert abs(spatial["omega_critical"] / planar["omega_critical"] - 1.0) <= 1e-6


@HOSE
def test_in_plane_data_stay_in_plane_on_the_3d_model():
    row, _ = run_cell(Cell("garden-hose-3d", "spacetime-vi", dt=1e-4, steps=300, **SMOKE,
                           params=(("gravity", 0.0), ("motion", "planar"))))
    assert row["status"] == "ok", row["reason"]
    assert row["case_tip_amplitude"] > 1e-3
    assert row["case_out_of_plane"] <= 1e-15


@HOSE
@pytest.mark.slow  # an SE(3) linearization at the case's 16 nodes, about 17 s: nox -s verify
def test_garden_hose_default_flow_is_1_2_times_its_critical_speed():
    st = make_case("garden-hose-3d", None, {}).stability()
    assert st["kind"] == "flutter" and st["growth_rate"] > 0
    assert abs(st["u"] / st["u_critical"] - 1.2) <= 1e-3


@RING
def test_fluid_ring_keeps_its_fluid_momentum_and_volume_without_energy_drift():
    row, _ = run_cell(Cell("fluid-ring", "spacetime-vi", steps=10_000, **RING_RUN))
    assert row["status"] == "ok", row["reason"]
    assert row["fluid_momentum_error"] <= 1e-10
    assert row["momentum_error"] <= 1e-10 and row["angular_momentum_error"] <= 1e-10
    assert row["volume_error"] <= 1e-12
    # bounded, not drifting: the least-squares drift is below the oscillation
    assert abs(row["energy_drift"]) <= row["energy_oscillation"]


#: the collapsible variant (the bench's ``section`` study): a soft hose whose section
#: narrows as it stretches and flattens as it bends
SECTION = (("nu", 0.3), ("chi", 0.5), ("EA", 1e3), ("GA", 1e3), ("rhoI", 1e-3),
           ("beta", 0.5), ("u", 2.0), ("amplitude", 0.05))


@HOSE
def test_collapsible_3d_volume_constraint_is_held_by_the_variational_scheme(drift_converges):
    row, _ = run_cell(Cell("garden-hose-3d", "spacetime-vi", dt=1e-4, steps=1000, **SMOKE,
                           params=SECTION))
    assert row["status"] == "ok", row["reason"]
    assert row["volume_error"] <= 1e-10
    # the baseline's drift is its truncation error: it converges at the method's order
    drift_converges("garden-hose-3d", "diffrax-tsit5", "volume_error", dt=2e-4,
                           steps=500, params=SECTION, **SMOKE)


@ROD
def test_local_chart_gives_the_group_model_s_accelerations():
    """The chart about a state, at x = 0, has the Euler-Poincare accelerations of the model."""
    from vibench._stability import LocalChart

    case = make_case("free-rod-3d", 5, {})
    model = case.model
    prm = {k: jnp.asarray(v, jnp.float64) for k, v in case.model_params().items()}
    q, v = (jnp.asarray(a) for a in case.initial_state())
    chart = LocalChart(model, q)
    a_chart = jit(chart.acceleration)(jnp.zeros(model.n_dof), v, prm)
    a_model = jit(model.acceleration)(q, v, prm)
    # x_ddot = a - (d/dt of the chart's tangent map) v: at x = 0 for Cayley, the
    # rotation part of that correction is (omega x omega)/2 = 0
    np.testing.assert_allclose(np.asarray(a_chart), np.asarray(a_model), rtol=1e-10,
                               atol=1e-10 * float(np.abs(a_model).max()))


def _moved_state(name: str, nodes: int = 6):
    """A state of ``name`` off its initial one: rotated nodes, a velocity everywhere."""
    case = make_case(name, nodes, {})
    model = case.model
    prm = {k: jnp.asarray(v, dtype=jnp.float64) for k, v in case.model_params().items()}
    q0, v0 = (jnp.asarray(a, dtype=jnp.float64) for a in case.initial_state())
    rng = np.random.default_rng(7)
    q = model.retract(q0, jnp.asarray(0.05 * rng.standard_normal(model.n_dof)))
    v = v0 + jnp.asarray(0.3 * rng.standard_normal(model.n_dof))
    return model, prm, q, v


@pytest.mark.parametrize("name", ["free-rod-3d", "garden-hose-3d", "fluid-ring"])
def test_derivatives_along_the_first_order_displacement_are_the_retraction_s(name):
    """``displace`` has the Cayley retraction's derivative at zero, so the left-trivialized
    gradient through it is the same function of q: its value and its derivative in q."""
    import jax

    model, prm, q, v = _moved_state(name)
    zero = model.tangent_zeros()
    along = jnp.asarray(np.random.default_rng(3).standard_normal(model.n_dof))

    def gradient(move, qq):
        return jax.grad(lambda e: model.lagrangian(move(qq, e), v, prm))(zero)

    def value_and_slope(move):
        return jax.jvp(lambda e: gradient(move, model.retract(q, e)), (zero,), (along,))

    exact = jit(lambda: value_and_slope(model.retract))()
    first = jit(lambda: value_and_slope(model.displace))()
    for a, b in zip(first, exact, strict=True):
        b = np.asarray(b)
        np.testing.assert_allclose(np.asarray(a), b, rtol=1e-12, atol=1e-12 * np.abs(b).max())


@pytest.mark.parametrize("name", ["free-rod-3d", "garden-hose-3d", "cantilever-flutter"])
def test_the_energy_from_the_legendre_solve_is_the_energy_at_its_velocity(name):
    """``velocity_and_energy``: ``1/2 (p - b).v - L(q, 0)`` is ``energy(q, velocity(q, p))``
    to the round-off of the energy's largest term (``L(q, 0)``: a flow's or gravity's)."""
    model, prm, q, v = _moved_state(name)

    def both():
        p = model.momentum(q, v, prm)
        velocity, energy = model.velocity_and_energy(q, p, prm)
        return (velocity, energy, model.energy(q, velocity, prm), model.velocity(q, p, prm),
                model.lagrangian(q, model.tangent_zeros(), prm))

    velocity, energy, direct, plain, l0 = (np.asarray(a) for a in jit(both)())
    assert abs(energy - direct) <= 100 * EPS * (abs(l0) + abs(direct))
    # the velocity is the plain inverse Legendre transform's (tangent to any constraint)
    np.testing.assert_allclose(velocity, plain, rtol=1e-12, atol=1e-12)
