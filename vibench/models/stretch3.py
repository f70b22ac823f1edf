"""The seed's 1-D stretching tube: three nodes on a line, fluid inflow, one ODE.

Seed, "An example: 1D stretching motion": ``r_k = h (k + x_k) E1``,
``Lambda = Id``, ``k = 0, 1, 2``, ``x_0 = 0`` (clamped inlet), ``x_2 = x_1 = x``
(free end), section not deformed.  The slide lists ``h = 0.1, T = 1, mu0 = 1,
rho = 11, F1 = 2, alpha = 1, beta = 3, xi = 1`` without defining all of them;
our closure (what each one is):

- ``h``: reference segment length.
- ``T``: horizon of the seed's trajectory figure (the case's default t_final).
- ``mu0``: the reference label density ``Q0`` of the constraint
  ``Q0 D_i psi = F_i``.  Once the labels are eliminated it only rescales
  them and drops out of the ODE for ``x``.
- ``rho``: fluid density.  ``F1``: the constant cross-section ``A`` (the
  volume per reference length ``F_1`` of the undeformed outlet segment).
- ``alpha``: tube mass per reference length.  ``beta``: stretching stiffness
  (the talk's ``lambda``).
- ``xi``: weight of Benjamin's open-end force (1: on, 0: closed principle).
- ``u0`` (ours): inflow speed at the inlet, reference units.

Segments ``i = 0`` (node 0 to 1) and ``1`` (node 1 to 2) have ``Gamma_0 = 1 + x``,
``Gamma_1 = 1``, segment velocities ``gamma_0 = h v / 2`` (mean of its nodes)
and ``gamma_1 = h v``, volumes ``F_i = A Gamma_i``.  The backward discrete
conservation law ``F_dot_i + D_i(u F) = 0`` with inflow flux ``A u0`` gives

    u_0 = (u0 - h v) / (1 + x),      u_1 = u0 - h v,

and the talk's Lagrangian (with its overall ``|Gamma|`` factor, which for the
fluid term is docs/physics.md's ``rho Q |gamma + u Gamma|^2``, ``Q = A |Gamma|``):

    L = sum_i h |Gamma_i| [ 1/2 alpha gamma_i^2 + 1/2 rho A (gamma_i + u_i Gamma_i)^2
                            - 1/2 beta (Gamma_i - 1)^2 ]

The outlet is open: Benjamin's force ``-xi rho A U (r_dot_L + U) dr_L/dx`` with
the exit speed ``U = u_1`` enters by Lagrange-d'Alembert (docs/physics.md, sec. 1).
Equilibria solve ``beta (x + 3 x^2 / 2) = rho A u0^2 (1/2 - xi)``: two branches
that meet in a saddle-node at ``u0^2 = beta / (6 rho A (xi - 1/2))``.
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp

from vibench._interfaces import AbstractModel


class StretchingTube3(AbstractModel):
    kind: ClassVar[str] = "lagrangian"
    closed: ClassVar[bool] = False
    free: ClassVar[bool] = False

    @property
    def n_dof(self) -> int:
        return 1

    def fluid_speeds(self, x, v, prm):
        flux = prm["u0"] - prm["h"] * v
        return flux / (1.0 + x), flux

    def lagrangian(self, q, v, prm):
        x, vx = q[0], v[0]
        h, a = prm["h"], prm["F1"]
        u_0, u_1 = self.fluid_speeds(x, vx, prm)
        gam = jnp.stack([0.5 * h * vx, h * vx])
        big = jnp.stack([1.0 + x, jnp.ones_like(x)])
        u = jnp.stack([u_0, u_1])
        dens = (0.5 * prm["alpha"] * gam**2 + 0.5 * prm["rho"] * a * (gam + u * big) ** 2
                - 0.5 * prm["beta"] * (big - 1.0) ** 2)
        return h * jnp.sum(jnp.abs(big) * dens)

    def force(self, q, v, prm):
        h = prm["h"]
        _, exit_speed = self.fluid_speeds(q[0], v[0], prm)
        tip_velocity = h * v[0]
        f = -prm["xi"] * prm["rho"] * prm["F1"] * exit_speed * (tip_velocity + exit_speed) * h
        return jnp.reshape(f, (1,))

    def equilibria(self, prm) -> list[float]:
        """Closed-form roots (the tests check them against a Newton solve of the AD forces)."""
        c = prm["rho"] * prm["F1"] * prm["u0"] ** 2 * (0.5 - prm["xi"]) / prm["beta"]
        disc = 1.0 + 6.0 * c
        if disc < 0:
            return []
        root = float(jnp.sqrt(disc))
        return [(-1.0 + root) / 3.0, (-1.0 - root) / 3.0]
