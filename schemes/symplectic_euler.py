"""Semi-discrete variational scheme stepped with symplectic Euler.

The spatially discrete equations of the seed ("Variational discretization in
space, continuous time") in continuous time, stepped with the discrete
Lagrangian ``L_d(q0, q1) = dt L(q0, (q1 - q0)/dt)`` and the force ``f- = dt
f(q0, v)``: symplectic Euler in the variant that updates momentum first (Hairer,
Lubich & Wanner, Geometric Numerical Integration, VI.6).  First order.  It is
implicit where the Lagrangian is not separable (the fluid's gyroscopic term
``rho Q u gamma . Gamma``); ``diffrax.SemiImplicitEuler`` would be symplectic
only for separable systems, so it is not used.
"""

from __future__ import annotations

from typing import ClassVar, final

from vibench.schemes._variational import VariationalScheme


@final
class SymplecticEuler(VariationalScheme):
    name: ClassVar[str] = "symplectic-euler"
    description: ClassVar[str] = (
        "semi-discrete variational equations stepped by symplectic Euler (1st order, symplectic)"
    )
    temporal_order: ClassVar[int] = 1
    conserves: ClassVar[frozenset[str]] = frozenset(
        {"linear_momentum", "angular_momentum", "fluid_momentum", "energy_bounded"}
    )

    #: the potential at the start: on a separable model a kick, then a drift
    separable_weights: ClassVar[tuple[float, float]] = (1.0, 0.0)

    def discrete_lagrangian(self, model, q0, q1, v, dt, prm):
        return dt * model.lagrangian(q0, v, prm)

    def discrete_forces(self, model, q0, q1, v, dt, prm):
        return dt * model.force(q0, v, prm), 0.0 * v
