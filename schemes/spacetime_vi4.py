"""Fourth-order space-time variational integrator: the trapezoidal step composed by the triple jump.

Three steps of ``spacetime-vi`` (the trapezoidal discrete Lagrangian, a
symmetric second-order method) of sizes ``g1 dt, g2 dt, g1 dt`` with

    g1 = 1 / (2 - 2^(1/3)),    g2 = -2^(1/3) / (2 - 2^(1/3))

make one step of order four (Yoshida 1990; Hairer, Lubich & Wanner,
Geometric Numerical Integration, II.4).  Each sub-step solves its own discrete
Euler-Lagrange equations, so the composition is the flow of a discrete
Lagrangian on the macro step: symplectic, and every momentum map the
trapezoidal step conserves (a global translation or rotation of the rod, the
fluid's relabelling) is conserved exactly by each sub-step and so by the
step.  The middle sub-step runs backwards in time (``g2 < 0``); on the separable
rods each sub-step is Stoermer-Verlet, explicit in the strains, and the
largest sub-step ``|g2| dt = 1.70 dt`` sets a stability limit below the
trapezoidal scheme's at the same ``dt``.

The three sub-steps are one ``lax.scan`` over their coefficients, so the step
is compiled once (not three times); each sub-step keeps its own Newton
predictor and factors across macro steps (sub-step ``i`` of the next step has the
same size as sub-step ``i`` of this one).  ``newton_iterations`` per step counts
all three sub-steps' iterations.  On a separable model (the rods) each sub-step is
taken explicitly (``VariationalScheme._explicit_step``), each handing the gradient
at its new configuration to the next.
"""

from __future__ import annotations

from typing import ClassVar, final

import jax
import jax.numpy as jnp
from vibench.schemes._variational import VariationalScheme
from vibench.schemes.spacetime_vi import SpacetimeVI

#: Yoshida's triple jump: the sub-steps' fractions of the step (they sum to one)
_CUBE = 2.0 ** (1.0 / 3.0)
TRIPLE_JUMP = (1.0 / (2.0 - _CUBE), -_CUBE / (2.0 - _CUBE), 1.0 / (2.0 - _CUBE))


@final
class SpacetimeVI4(VariationalScheme):
    name: ClassVar[str] = "spacetime-vi4"
    description: ClassVar[str] = (
        "space-time Lie-group variational integrator, three trapezoidal steps composed "
        "by the triple jump (4th order, symplectic)"
    )
    temporal_order: ClassVar[int] = 4
    conserves: ClassVar[frozenset[str]] = SpacetimeVI.conserves
    #: the sub-steps' fractions of the macro step
    fractions: ClassVar[tuple[float, ...]] = TRIPLE_JUMP

    discrete_lagrangian = SpacetimeVI.discrete_lagrangian
    discrete_forces = SpacetimeVI.discrete_forces
    separable_weights = SpacetimeVI.separable_weights

    def _step(self, model, prm, dt):
        base = super()._step
        gammas = jnp.asarray(self.fractions, jnp.float64)
        if self.explicit_on(model):
            # three explicit trapezoidal steps, each handing its gradient to the next
            def explicit(state):
                def sub(carry, gamma):
                    return self._explicit_step(model, prm, gamma * dt)[0](carry)[0], None

                new, _ = jax.lax.scan(sub, state, gammas)
                return new, jnp.zeros(2, int), jnp.asarray(True)

            return explicit, self._explicit_step(model, prm, dt)[1]

        def step(state):
            q, p, work, extras = state

            def sub(carry, x):
                gamma, extra = x
                base_step, _ = base(model, prm, gamma * dt)
                new, counts, ok = base_step(carry[:3] + tuple(extra))
                return (*new[:3], carry[3] + counts, carry[4] & ok), new[3:]

            init = (q, p, work, jnp.zeros(2, int), jnp.asarray(True))
            (q, p, work, counts, ok), extras = jax.lax.scan(sub, init, (gammas, extras))
            return (q, p, work, extras), counts, ok

        def start(q0, p0, v0=None):
            """Each sub-step's own initial guess and empty factors, stacked."""
            extras = [base(model, prm, g * dt)[1](q0, p0, v0)[3:] for g in self.fractions]
            stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *extras)
            return q0, p0, jnp.zeros(()), stacked

        return step, start

