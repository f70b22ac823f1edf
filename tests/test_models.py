"""Models: hand-structured pieces against automatic differentiation, closed forms,
discrete invariants of the schemes on a harmonic oscillator (docs/physics.md, sec. 8)."""

from typing import ClassVar

import jax.numpy as jnp
import numpy as np
import pytest
from vibench.cases.free_rod_2d import FreeRod2D
from vibench.cases.stretch3 import Stretch3

from vibench import AbstractModel
from vibench._jax import jit
from vibench._stability import equilibrium, linearization
from vibench.models import PlanarRod


def _prm(case):
    return {k: jnp.asarray(v) for k, v in case.model_params().items()}


def test_rod_structured_overrides_match_automatic_differentiation():
    case = FreeRod2D(nodes=6)
    q, v = (jnp.asarray(a) for a in case.initial_state())
    prm, model = _prm(case), case.model
    generic = AbstractModel
    np.testing.assert_allclose(model.mass_matrix(q, prm), generic.mass_matrix(model, q, prm))
    np.testing.assert_allclose(model.momentum(q, v, prm), generic.momentum(model, q, v, prm))
    np.testing.assert_allclose(model.acceleration(q, v, prm),
                               generic.acceleration(model, q, v, prm), rtol=1e-12, atol=1e-9)
    p = model.momentum(q, v, prm)
    np.testing.assert_allclose(model.velocity(q, p, prm), generic.velocity(model, q, p, prm))


def test_rod_initial_arc_has_the_requested_strains_and_nonzero_momenta():
    case = FreeRod2D(nodes=9, curvature=2.0, stretch=0.05)
    q, v = (jnp.asarray(a) for a in case.initial_state())
    om, g1, g2 = case.model.strains(q, _prm(case))
    np.testing.assert_allclose(om, 2.0)
    np.testing.assert_allclose(g1, 1.05)
    np.testing.assert_allclose(g2, 0.0, atol=1e-14)
    maps = case.model.momentum_maps(q, case.model.momentum(q, v, _prm(case)), _prm(case))
    assert np.linalg.norm(maps["linear"]) > 0.1 and abs(maps["angular"]) > 0.05


def test_rod_energy_is_invariant_under_a_rigid_motion():
    case = FreeRod2D(nodes=7)
    q, _ = case.initial_state()
    g = q.reshape(-1, 3).copy()
    c, s = np.cos(0.7), np.sin(0.7)
    moved = np.column_stack([g[:, 0] + 0.7, c * g[:, 1] - s * g[:, 2] + 3.0,
                             s * g[:, 1] + c * g[:, 2] - 1.0]).reshape(-1)
    prm = _prm(case)
    assert case.model.potential(jnp.asarray(moved), prm) == pytest.approx(
        float(case.model.potential(jnp.asarray(q), prm)), rel=1e-12)


def test_rod_small_deflection_frequency_approaches_euler_bernoulli():
    # free-free beam: omega_1 = 4.7300^2 sqrt(EI / rhoA) / L^2 = 22.373 (Thomson, App. D)
    case = FreeRod2D(nodes=41, curvature=0.0, stretch=0.0, EA=1e6, GA=1e6, rhoI=1e-6)
    q, _ = case.initial_state()
    a = linearization(case.model, q, case.model_params())
    omegas = np.sort(np.abs(np.linalg.eigvals(a).imag))
    # the three rigid motions are double zero eigenvalues: round-off of order eps |A|
    # splits them by about sqrt(eps |A|) (here |A| ~ 1e12: 1e-2 to 1), far below 22
    omegas = omegas[omegas > 2.0]
    assert omegas[0] == pytest.approx(22.373, rel=2e-3)


def test_stretch3_equilibria_closed_form_matches_newton_on_the_ad_forces():
    for u0 in (0.05, 0.1, 0.2):
        case = Stretch3(u0=u0)
        for root in case.model.equilibria(case.model_params()):
            x, ok = equilibrium(case.model, [root + 1e-3], case.model_params())
            assert ok and x[0] == pytest.approx(root, abs=1e-12)


def test_stretch3_saddle_node_and_stability_of_the_branches():
    past = Stretch3(u0=0.25)
    assert past.model.equilibria(past.model_params()) == []
    upper, lower = Stretch3(u0=0.1, branch=0), Stretch3(u0=0.1, branch=1)
    lam_u, lam_l = upper.theory(), lower.theory()
    assert lam_u.real > 0 and abs(lam_u.imag) > 0  # growing oscillation (Benjamin force)
    assert lam_l.real > 0 and lam_l.imag == 0  # saddle
    closed = Stretch3(u0=0.1, branch=0, xi=0.0)  # closed principle: a pure centre
    assert abs(closed.theory().real) < 1e-9


class Oscillator(AbstractModel):
    """H = (p^2 + w^2 q^2) / 2 with w = 3."""

    kind: ClassVar[str] = "lagrangian"

    @property
    def n_dof(self):
        return 1

    def lagrangian(self, q, v, prm):
        return 0.5 * jnp.sum(v**2) - 0.5 * prm["w"] ** 2 * jnp.sum(q**2)

    def blocks(self):  # one node: the structured (chord Newton) path
        return np.array([[0]])


@pytest.mark.parametrize("name", ["symplectic-euler", "spacetime-vi", "spacetime-vi-midpoint"])
def test_variational_steps_keep_the_harmonic_oscillator_modified_energy(name):
    # symplectic Euler keeps p^2 + w^2 q^2 - h w^2 q p exactly (docs/physics.md, sec. 8);
    # Stoermer-Verlet keeps p^2 + w^2 (1 - h^2 w^2 / 4) q^2; the midpoint rule keeps
    # the quadratic invariant p^2 + w^2 q^2 itself
    from vibench import _registry

    scheme, model, prm = _registry.scheme(name), Oscillator(), {"w": jnp.asarray(3.0)}
    h = 0.1
    step, start = scheme._step(model, prm, h)
    step = jit(step)
    state = start(jnp.array([1.0]), jnp.array([0.5]))

    def invariant(state):
        q, p = float(state[0][0]), float(state[1][0])
        if name == "symplectic-euler":
            return p**2 + 9 * q**2 - h * 9 * q * p
        if name == "spacetime-vi":
            return p**2 + 9 * (1 - h**2 * 9 / 4) * q**2
        return p**2 + 9 * q**2

    first = invariant(state)
    for _ in range(1000):
        state, counts, ok = step(state)
        assert bool(ok)
    assert invariant(state) == pytest.approx(first, rel=1e-12)
    # a linear residual: one Newton iteration per step once its rate is known
    # (symplectic Euler and the trapezoid; the midpoint's residual is linear too)
    assert int(counts[0]) == 1


def test_planar_rod_requires_two_nodes():
    assert PlanarRod(2).n_dof == 6  # one segment: two nodes of (theta, x, y)
    for bad in (1, 0, 2.5):
        with pytest.raises(ValueError, match=">= 2"):
            PlanarRod(bad)


@pytest.mark.parametrize("name", ["free-rod-2d", "graded-rod"])
def test_rod_potential_gradient_in_closed_form_is_the_automatic_one(name):
    import jax

    from vibench._runner import make_case

    case = make_case(name, 9, {})
    prm, model = _prm(case), case.model
    q, _ = case.initial_state()
    # every strain away from rest, and a rotation of the whole rod
    q = jnp.asarray(q) + 0.05 * jnp.sin(1.7 * jnp.arange(q.size, dtype=jnp.float64) + 0.3)
    got = model.potential_gradient(q, prm)
    want = jax.grad(model.potential)(q, prm)
    assert model.separable
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * float(jnp.max(jnp.abs(want))))
