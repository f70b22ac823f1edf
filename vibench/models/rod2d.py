"""Planar geometrically exact (Cosserat / Simo-Reissner) rod on SE(2).

Nodes ``s_0 .. s_{N-1}`` with spacing ``h = L / (N - 1)``; node ``i`` carries
``(theta_i, x_i, y_i)``: the rotation ``Lambda_i = R(theta_i)`` about ``E3`` and
the position ``r_i``.  Spatial strains of segment ``i`` (docs/physics.md, sec. 3,
planar restriction):

    Omega_i = (theta_i+1 - theta_i) / h
    Gamma_i = R(theta_i+1/2)^T (r_i+1 - r_i) / h,   theta_i+1/2 = (theta_i + theta_i+1)/2

The rotation at the segment's geodesic midpoint (rather than the seed's
``Lambda_i``) makes the strains centred, so the spatial discretization is
second order.  Both are invariant under a global SE(2) motion, which gives
the linear and angular momentum maps below.  Mass and rotary inertia are
lumped at the nodes (half weight at the ends).

Semi-discrete Lagrangian (no fluid):

    L = sum_i w_i h [ 1/2 rhoA |r_dot_i|^2 + 1/2 rhoI theta_dot_i^2 ]
      - sum_i h/2 [ EI Omega_i^2 + EA (Gamma_i,1 - 1)^2 + GA Gamma_i,2^2 ]
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from vibench._interfaces import AbstractModel


class PlanarRod(AbstractModel):
    kind: ClassVar[str] = "lagrangian"
    closed: ClassVar[bool] = True
    free: ClassVar[bool] = True
    #: ``kinetic - potential`` with the lumped (diagonal, constant) mass
    separable: ClassVar[bool] = True

    def __init__(self, nodes: int):
        if int(nodes) != nodes or nodes < 2:
            raise ValueError(f"a rod needs an integer number of nodes >= 2 (one segment); "
                             f"got {nodes!r}")
        self.nodes = int(nodes)

    @property
    def n_dof(self) -> int:
        return 3 * self.nodes

    # --- geometry ---------------------------------------------------------
    def h(self, prm):
        return prm["length"] / (self.nodes - 1)

    def weights(self):
        w = np.ones(self.nodes)  # a constant: numpy, not a traced scatter
        w[[0, -1]] = 0.5
        return jnp.asarray(w)

    def _segments(self, q, prm):
        """``(Omega, Gamma_1, Gamma_2, cos phi, sin phi)`` per segment (``segment_strains``)."""
        g = q.reshape(self.nodes, 3)
        return segment_strains(g[:-1], g[1:], self.h(prm))

    def strains(self, q, prm):
        return self._segments(q, prm)[:3]

    # --- Lagrangian pieces -------------------------------------------------
    def mass_diagonal(self, prm):
        w = self.weights() * self.h(prm)
        per_node = jnp.stack([prm["rhoI"] * w, prm["rhoA"] * w, prm["rhoA"] * w], axis=1)
        return per_node.reshape(-1)

    def potential(self, q, prm):
        om, g1, g2 = self.strains(q, prm)
        dens = prm["EI"] * om**2 + prm["EA"] * (g1 - 1.0) ** 2 + prm["GA"] * g2**2
        return 0.5 * self.h(prm) * jnp.sum(dens)

    def segment_factors(self, prm):
        """Each segment's stiffness as a multiple of the rod's (1: a uniform rod)."""
        return 1.0

    def potential_gradient(self, q, prm):
        """``grad potential`` in closed form: each segment's stress resultants (the axial
        and shear forces ``n, m`` and the moment ``M``, per unit of its strains) acting on
        its two nodes.  With ``phi`` the rotation at the segment's midpoint and ``d`` its
        chord, ``dGamma_1 / dphi = Gamma_2`` and ``dGamma_2 / dphi = -Gamma_1``.  The
        automatic derivative is the same (tests/test_models.py); this one made the
        explicit trapezoidal step on the stiff 64-node rod about 10% faster (three
        interleaved pairs of runs), while Dopri8 there showed no change beyond its
        run-to-run spread.  Every scheme on the rod takes it: the variational steps and
        the Runge-Kutta baselines' ``acceleration``."""
        h = self.h(prm)
        k = self.segment_factors(prm)
        om, g1, g2, c, s = self._segments(q, prm)
        # dV / d(strain) per segment, times h (the segment's length)
        n, m, mom = k * prm["EA"] * (g1 - 1.0) * h, k * prm["GA"] * g2 * h, k * prm["EI"] * om * h
        fx, fy = (n * c - m * s) / h, (n * s + m * c) / h  # dV / dd
        fphi = n * g2 - m * g1  # dV / dphi
        t_seg = 0.5 * fphi
        zero = jnp.zeros(1)
        gth = (jnp.concatenate([-mom / h + t_seg, zero])
               + jnp.concatenate([zero, mom / h + t_seg]))
        gx = jnp.concatenate([-fx, zero]) + jnp.concatenate([zero, fx])
        gy = jnp.concatenate([-fy, zero]) + jnp.concatenate([zero, fy])
        return jnp.stack([gth, gx, gy], axis=1).reshape(-1)

    def kinetic(self, v, prm):
        return 0.5 * jnp.sum(self.mass_diagonal(prm) * v**2)

    def lagrangian(self, q, v, prm):
        return self.kinetic(v, prm) - self.potential(q, prm)

    def blocks(self):
        return np.arange(self.n_dof).reshape(self.nodes, 3)

    def rotation_coordinates(self) -> np.ndarray:
        return np.arange(self.n_dof) % 3 == 0  # (theta, x, y) per node

    # --- structured overrides (tests compare them with the AD defaults) ---
    def mass_matrix(self, q, prm):
        return jnp.diag(self.mass_diagonal(prm))

    def momentum(self, q, v, prm):
        return self.mass_diagonal(prm) * v

    def velocity(self, q, p, prm):
        return p / self.mass_diagonal(prm)

    def acceleration(self, q, v, prm):
        return -self.potential_gradient(q, prm) / self.mass_diagonal(prm)

    # --- Noether momenta of the SE(2) symmetry ----------------------------
    def momentum_maps(self, q, p, prm):
        g, m = q.reshape(self.nodes, 3), p.reshape(self.nodes, 3)
        linear = jnp.sum(m[:, 1:], axis=0)
        angular = jnp.sum(g[:, 1] * m[:, 2] - g[:, 2] * m[:, 1] + m[:, 0])
        return {"linear": linear, "angular": angular}

    def momentum_scale(self, q, p, prm):
        g, m = q.reshape(self.nodes, 3), p.reshape(self.nodes, 3)
        lin = jnp.sum(jnp.linalg.norm(m[:, 1:], axis=1))
        ang = jnp.sum(jnp.abs(g[:, 1] * m[:, 2] - g[:, 2] * m[:, 1]) + jnp.abs(m[:, 0]))
        return {"linear": lin, "angular": ang}


def segment_strains(qa, qb, h):
    """``(Omega, Gamma_1, Gamma_2, cos phi, sin phi)`` of segments from their end nodes
    ``qa``, ``qb`` (rows ``(theta, x, y)``), ``phi`` the rotation at the midpoint.

    The rotation is the unit complex number ``exp(i phi)``, from ``phi`` converted to
    complex and multiplied by ``i``: XLA evaluates it once per segment, where it
    evaluated ``cos`` and ``sin`` again in every fusion that used them (and
    ``lax.complex(0, phi)``, which it rewrites into them).  Measured on the 64-node rod:
    the gradient 8.4 -> 3.6-3.9 us; with the measures' select (``vibench._loops``), the
    explicit step and Dopri8 about 1.6x faster."""
    mid = 0.5 * (qa[:, 0] + qb[:, 0])
    d = qb[:, 1:] - qa[:, 1:]
    cdtype = jnp.complex128 if mid.dtype == jnp.float64 else jnp.complex64
    rot = jnp.exp(mid.astype(cdtype) * 1j)
    c, s = rot.real, rot.imag
    return ((qb[:, 0] - qa[:, 0]) / h, (c * d[:, 0] + s * d[:, 1]) / h,
            (-s * d[:, 0] + c * d[:, 1]) / h, c, s)
