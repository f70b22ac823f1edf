"""Closed-form checks of the quaternion maps behind the SE(3) models (``vibench._lie``)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vibench import _lie

RNG = np.random.default_rng(7)


def _hat(x):
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def _rodrigues(x):
    th = np.linalg.norm(x)
    k = _hat(x / th)
    return np.eye(3) + np.sin(th) * k + (1.0 - np.cos(th)) * k @ k


def _unit(n=5):
    q = RNG.standard_normal((n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_exp_is_rodrigues_and_products_compose_rotations():
    x = RNG.standard_normal((5, 3))
    q = np.asarray(_lie.exp(jnp.asarray(x)))
    for k in range(5):
        np.testing.assert_allclose(np.asarray(_lie.directors(q[k])), _rodrigues(x[k]),
                                   atol=1e-14)
    a, b = _unit(), _unit()
    ab = np.asarray(_lie.multiply(a, b))
    for k in range(5):
        np.testing.assert_allclose(
            np.asarray(_lie.directors(ab[k])),
            np.asarray(_lie.directors(a[k])) @ np.asarray(_lie.directors(b[k])), atol=1e-14)
    conj = np.asarray(_lie.multiply(a, _lie.conjugate(a)))
    np.testing.assert_allclose(conj, np.tile([1.0, 0, 0, 0], (5, 1)), atol=1e-15)


def test_rotate_scales_by_the_squared_norm_of_a_drifted_quaternion():
    q, v = _unit(1)[0], RNG.standard_normal(3)
    np.testing.assert_allclose(np.asarray(_lie.rotate(1.01 * q, v)),
                               1.01**2 * np.asarray(_lie.rotate(q, v)), rtol=1e-14)


def test_cayley_is_the_cayley_transform_and_its_inverse_inverts_it():
    for x in RNG.standard_normal((5, 3)):
        cay = np.linalg.solve(np.eye(3) - 0.5 * _hat(x), np.eye(3) + 0.5 * _hat(x))
        q = _lie.cayley(jnp.asarray(x))
        np.testing.assert_allclose(np.asarray(_lie.directors(q)), cay, atol=1e-14)
        np.testing.assert_allclose(np.asarray(_lie.cayley_inverse(q)), x, rtol=1e-13)
        np.testing.assert_allclose(np.asarray(_lie.cayley_inverse(-q)), x, rtol=1e-13)
    # agrees with exp to second order: the difference is O(|x|^3)
    for eps in (1e-2, 1e-3):
        x = eps * np.array([0.3, -0.5, 0.8])
        d = np.asarray(_lie.cayley(jnp.asarray(x)) - _lie.exp(jnp.asarray(x)))
        assert np.abs(d).max() < 0.1 * eps**3


def _log_exp(y):
    return _lie.log(_lie.exp(y))


#: compiled once for every angle (op by op, each primitive of each derivative would be)
_ROUND_TRIPS = jax.jit(lambda y: (_log_exp(y), _lie.log(-_lie.exp(y)), jax.jacfwd(_log_exp)(y),
                                  jax.jacfwd(jax.jacfwd(_log_exp))(y)))


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.5, 2.0, 3.1])
def test_log_inverts_exp_with_exact_derivatives_down_to_the_identity(angle):
    axis = np.array([0.2, -0.6, 0.77])
    axis /= np.linalg.norm(axis)
    x = jnp.asarray(angle * axis)
    back, back_negated, jac, hess = (np.asarray(a) for a in _ROUND_TRIPS(x))
    np.testing.assert_allclose(back, np.asarray(x), atol=1e-15, rtol=1e-13)
    np.testing.assert_allclose(back_negated, np.asarray(x), atol=1e-15, rtol=1e-13)
    # d log(exp(x)) / dx = I, and its second derivative vanishes (also on the series branch)
    np.testing.assert_allclose(jac, np.eye(3), atol=1e-12)
    assert np.abs(hess).max() < 1e-9


def test_midpoint_is_the_half_rotation_for_either_sign():
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    a = _lie.exp(jnp.asarray(0.3 * axis))
    b = _lie.exp(jnp.asarray(1.9 * axis))
    half = np.asarray(_lie.exp(jnp.asarray(1.1 * axis)))
    np.testing.assert_allclose(np.asarray(_lie.midpoint(a, b)), half, atol=1e-15)
    np.testing.assert_allclose(np.asarray(_lie.midpoint(a, -b)), half, atol=1e-15)
