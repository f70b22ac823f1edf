"""Space-time Lie-group variational integrator with the strains at the temporal midpoint.

The same space-time cells as ``spacetime-vi`` with the other natural
quadrature in time: every density of a cell, the strain densities included,
evaluated at the cell's temporal midpoint configuration.  Summed over the
cells this is the midpoint discrete Lagrangian of the semi-discrete model,

    L_d(q0, q1) = dt L((q0 + q1)/2, (q1 - q0)/dt),

with the midpoint discrete forces ``f- = f+ = dt/2 f((q0 + q1)/2, v)``; on
rotations ``(q0 + q1)/2`` is the geodesic midpoint (``model.midpoint``) and
``q1 - q0`` the Cayley coordinates of ``q0^-1 q1``.  It is symmetric, hence
second order (Marsden & West 2001, sec. 2.6), symplectic, and invariant under
global rotations and translations (the midpoint is equivariant), so linear and angular
momentum are exact discrete invariants.  Unlike the trapezoidal variant it
is implicit in the strains: on a linear system it is the implicit midpoint
rule, unconditionally stable, so the step is bounded by accuracy rather than by
the stiffest (axial or shear) frequency.  Each step is a Newton solve with the
block-tridiagonal Jacobian of the rod (``vibench._structured``).
"""

from __future__ import annotations

from typing import ClassVar, final

from vibench.schemes._variational import VariationalScheme


@final
class SpacetimeVIMidpoint(VariationalScheme):
    name: ClassVar[str] = "spacetime-vi-midpoint"
    description: ClassVar[str] = (
        "space-time Lie-group variational integrator, strains at the temporal midpoint "
        "(2nd order, symplectic, implicit)"
    )
    temporal_order: ClassVar[int] = 2
    unconditionally_stable: ClassVar[bool] = True
    conserves: ClassVar[frozenset[str]] = frozenset(
        {"linear_momentum", "angular_momentum", "fluid_momentum", "energy_bounded"}
    )

    def discrete_lagrangian(self, model, q0, q1, v, dt, prm):
        return dt * model.lagrangian(model.midpoint(q0, q1), v, prm)

    def discrete_forces(self, model, q0, q1, v, dt, prm):
        f = 0.5 * dt * model.force(model.midpoint(q0, q1), v, prm)
        return f, f
