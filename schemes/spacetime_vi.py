"""Space-time (multisymplectic) Lie-group variational integrator.

Demoures, Gay-Balmaz, Kobilarov & Ratiu (2014); the seed's "Time and space
discretization".  The discrete action is a sum over space-time cells
``[s_i, s_i+1] x [t_j, t_j+1]``.  Quadrature of each cell (our choice, stated
because the talk leaves it open): kinetic densities on the temporal edges, with
the temporal relative shifts ``gamma_ij / dt`` and orientations ``q_ij`` as
velocities; strain densities on the spatial edges at ``t_j`` and ``t_j+1`` with
weight 1/2 each (trapezoidal rule in time).  Summed over ``i`` this is the
trapezoidal discrete Lagrangian of the semi-discrete model,

    L_d(q0, q1) = dt/2 [ L(q0, (q1 - q0)/dt) + L(q1, (q1 - q0)/dt) ],

symmetric, hence second order in time (Marsden & West 2001, sec. 2.6).  The
model's coordinates are its group coordinates: in the plane the rotation
group is abelian and ``log(q_ij) = theta_i,j+1 - theta_ij``.  Forces (the open
outlet) enter by the matching trapezoidal discrete Lagrange-d'Alembert
forces.  Global rotations and translations are symmetries of ``L_d``, so
linear and angular momentum are exact discrete invariants.

For a separable model with constant mass (the free rod) the step is explicit
in the strains (it is Stoermer-Verlet), and so bound by the same CFL-type
limit as explicit methods; it is then taken in closed form, a kick, a drift
and a kick, with no Newton solve (``VariationalScheme._explicit_step``; the
same configurations as the Newton step to round-off, tests/test_equivalence.py).
"""

from __future__ import annotations

from typing import ClassVar, final

from vibench.schemes._variational import VariationalScheme


@final
class SpacetimeVI(VariationalScheme):
    name: ClassVar[str] = "spacetime-vi"
    description: ClassVar[str] = (
        "space-time Lie-group variational integrator, trapezoidal in time (2nd order, symplectic)"
    )
    representative: ClassVar[bool] = True
    temporal_order: ClassVar[int] = 2
    conserves: ClassVar[frozenset[str]] = frozenset(
        {"linear_momentum", "angular_momentum", "fluid_momentum", "energy_bounded"}
    )

    #: trapezoidal: on a separable model, Stoermer-Verlet, stepped explicitly
    separable_weights: ClassVar[tuple[float, float]] = (0.5, 0.5)

    def discrete_lagrangian(self, model, q0, q1, v, dt, prm):
        return 0.5 * dt * (model.lagrangian(q0, v, prm) + model.lagrangian(q1, v, prm))

    def discrete_forces(self, model, q0, q1, v, dt, prm):
        return 0.5 * dt * model.force(q0, v, prm), 0.5 * dt * model.force(q1, v, prm)
