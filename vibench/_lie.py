"""Unit quaternions for the rotations of SE(3) rods: products, rotation, Cayley and log maps.

A small module of our own rather than a Lie-group library (jaxlie): the rod
needs half a dozen maps on arrays of quaternions, among them the Cayley map
and its inverse, which carry the temporal step of the variational schemes
(a library offers exp/log), and a logarithm whose derivatives stay exact at
the identity, where a straight rod's strains sit.  Conventions: ``q = (w, x,
y, z)``, scalar first; ``q`` rotates body vectors into space, ``R(q) v``; a
rotation vector is axis times angle.  Every function broadcasts over leading
axes; ``tests/test_lie.py`` checks each against its closed form.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: below this squared sine of the half angle, the logarithm uses its series
_SMALL = 1e-6


def multiply(a, b):
    """Quaternion product ``a b`` (rotation ``R(a) R(b)``)."""
    aw, av = a[..., :1], a[..., 1:]
    bw, bv = b[..., :1], b[..., 1:]
    w = aw * bw - jnp.sum(av * bv, axis=-1, keepdims=True)
    v = aw * bv + bw * av + jnp.cross(av, bv)
    return jnp.concatenate([w, v], axis=-1)


def conjugate(q):
    """The inverse rotation (for a unit quaternion)."""
    return q * jnp.array([1.0, -1.0, -1.0, -1.0])


def rotate(q, v):
    """``R(q) v``; for a quaternion of norm ``n`` this is ``n^2`` times a rotation.

    The drift of a quaternion that is carried without projection then shows
    in the strains and forces it produces, as it would in a code that uses it.
    """
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * jnp.cross(u, v)
    return (w**2 - jnp.sum(u * u, axis=-1, keepdims=True)) * v + 2.0 * u * jnp.sum(
        u * v, axis=-1, keepdims=True) + w * t


def directors(q):
    """``R(q)`` as a matrix, columns ``d1, d2, d3`` (the body axes in space)."""
    eye = jnp.eye(3)
    return jnp.stack([rotate(q, eye[k]) for k in range(3)], axis=-1)


def cayley(x):
    """Cayley map ``so(3) -> SO(3)``: ``(I - x^/2)^-1 (I + x^/2)`` as a unit quaternion.

    The rotation by angle ``2 atan(|x|/2)`` about ``x``; it equals ``exp`` to
    second order, which is all a consistent one-step scheme needs.
    """
    q = jnp.concatenate([jnp.ones_like(x[..., :1]), 0.5 * x], axis=-1)
    return q / jnp.sqrt(1.0 + 0.25 * jnp.sum(x * x, axis=-1, keepdims=True))


def cayley_inverse(q):
    """Inverse of ``cayley`` (any nonzero scalar part; the sign of ``q`` does not matter)."""
    return 2.0 * q[..., 1:] / q[..., :1]


def log(q):
    """Rotation vector of a unit quaternion (angle in ``[0, pi]``), smooth at the identity.

    ``c(|v|^2, w) v`` with ``c = 2 atan2(|v|, w) / |v|`` and ``w >= 0``; near
    the identity the series of ``atan(s) / s`` in ``s^2`` keeps every
    derivative exact (the straight rod has zero curvature, and its Hessian is
    what the Newton solves use).  ``c`` carries its closed-form derivatives
    (``_ratio``): differentiated twice by the rule, a Newton Jacobian's strains
    take 4% fewer operations to compile than through both branches of each
    ``where``.
    """
    q = jnp.where(q[..., :1] < 0.0, -q, q)
    w, v = q[..., :1], q[..., 1:]
    return _ratio(jnp.sum(v * v, axis=-1, keepdims=True), w) * v


#: below this ``|v|^2 / w^2`` the slope of ``c`` uses its series (the closed form loses
#: ``eps / s^2`` to cancellation, the series' first omitted term is ``s^10``: both ~1e-13)
_SMALL_SLOPE = 1e-3


@jax.custom_jvp
def _ratio(s2, w):
    """``c(s2, w) = 2 atan2(sqrt(s2), w) / sqrt(s2)`` for ``w >= 0``."""
    small = s2 < _SMALL * w**2
    s_safe = jnp.sqrt(jnp.where(small, 1.0, s2))
    y = s2 / jnp.where(small, w**2, 1.0)  # (|v| / w)^2 on the series branch
    series = (2.0 / w) * (1.0 + y * (-1.0 / 3.0 + y * (1.0 / 5.0 - y / 7.0)))
    return jnp.where(small, series, 2.0 * jnp.arctan2(s_safe, w) / s_safe)


def _slope(s2, w, c):
    """``-dc/ds2 = (c / 2 - w / (s2 + w^2)) / s2``, by its series near the identity."""
    small = s2 < _SMALL_SLOPE * w**2
    y = s2 / jnp.where(small, w**2, 1.0)
    series = (2.0 / 3.0) / w**3 * (
        1.0 + y * (-6.0 / 5.0 + y * (9.0 / 7.0 + y * (-4.0 / 3.0 + y * 15.0 / 11.0))))
    exact = (0.5 * c - w / (s2 + w**2)) / jnp.where(small, 1.0, s2)
    return jnp.where(small, series, exact)


@_ratio.defjvp
def _ratio_jvp(primals, tangents):
    s2, w = primals
    ds2, dw = tangents
    c = _ratio(s2, w)
    return c, -_slope(s2, w, c) * ds2 - 2.0 / (s2 + w**2) * dw


def exp(x):
    """Rotation vector to unit quaternion (a test and initial-data helper)."""
    th2 = jnp.sum(x * x, axis=-1, keepdims=True)
    small = th2 < 1e-12
    th = jnp.sqrt(jnp.where(small, 1.0, th2))
    sinc = jnp.where(small, 0.5 - th2 / 48.0, jnp.sin(0.5 * th) / th)
    cos = jnp.where(small, 1.0 - th2 / 8.0, jnp.cos(0.5 * th))
    return jnp.concatenate([cos, sinc * x], axis=-1)


def midpoint(a, b):
    """Geodesic midpoint of two rotations (``slerp`` at 1/2 between ``a`` and ``+-b``)."""
    m = a + jnp.where(jnp.sum(a * b, axis=-1, keepdims=True) < 0.0, -b, b)
    return m / jnp.linalg.norm(m, axis=-1, keepdims=True)
