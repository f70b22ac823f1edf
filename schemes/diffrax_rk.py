"""The diffrax Runge-Kutta baselines: each is a solver choice plus its declared order.

Orders and stage counts from the diffrax documentation; Kvaerno5 is the
implicit (ESDIRK) member: adaptive with diffrax's default Newton root finder,
at fixed steps on the planar models by ``kvaerno5_structured`` (diffrax's
tableau, structured stage solves that diffrax's Newton cannot take).
"""

from __future__ import annotations

from typing import ClassVar, final

import diffrax
import optimistix
from vibench.schemes import kvaerno5_structured
from vibench.schemes._diffrax_base import DiffraxScheme

#: unknowns up to which a dense implicit stage is cheap enough for any bench cell
DENSE_CHEAP = 12
#: Kvaerno5's step budgets: fixed steps with structured stages (node-steps: the cost of
#: a step grows as the nodes), diffrax's dense stages (adaptive, or a model without
#: declared blocks) up to DENSE_NODES nodes
STRUCTURED_WORK, DENSE_BUDGET, DENSE_NODES = 64_000, 500, 32


@final
class DiffraxHeun(DiffraxScheme):
    name: ClassVar[str] = "diffrax-heun"
    description: ClassVar[str] = (
        "diffrax Heun (explicit trapezoid RK, 2nd order), fixed or adaptive")
    temporal_order: ClassVar[int] = 2
    stages: ClassVar[int] = 2

    def make_solver(self, adaptive):
        return diffrax.Heun()


@final
class DiffraxTsit5(DiffraxScheme):
    name: ClassVar[str] = "diffrax-tsit5"
    description: ClassVar[str] = "diffrax Tsitouras 5(4) explicit RK, fixed or adaptive"
    #: diffrax's recommended explicit solver for non-stiff problems
    representative: ClassVar[bool] = True
    temporal_order: ClassVar[int] = 5
    stages: ClassVar[int] = 6

    def make_solver(self, adaptive):
        return diffrax.Tsit5()


@final
class DiffraxDopri5(DiffraxScheme):
    name: ClassVar[str] = "diffrax-dopri5"
    description: ClassVar[str] = "diffrax Dormand-Prince 5(4) explicit RK, fixed or adaptive"
    temporal_order: ClassVar[int] = 5
    stages: ClassVar[int] = 6

    def make_solver(self, adaptive):
        return diffrax.Dopri5()


@final
class DiffraxDopri8(DiffraxScheme):
    name: ClassVar[str] = "diffrax-dopri8"
    description: ClassVar[str] = "diffrax Dormand-Prince 8(7) explicit RK, fixed or adaptive"
    temporal_order: ClassVar[int] = 8
    stages: ClassVar[int] = 12
    known_deviations: ClassVar[dict[str, str]] = {
        "temporal_order": "above round-off the observed slope on the rod is 9-10: the error is "
                          "pre-asymptotic (superconvergent on the nearly linear stiff modes) and "
                          "the 8th-order regime lies below double precision; only the lower "
                          "bound (the declared order) is asserted",
    }

    def make_solver(self, adaptive):
        return diffrax.Dopri8()


@final
class DiffraxKvaerno5(DiffraxScheme):
    name: ClassVar[str] = "diffrax-kvaerno5"
    description: ClassVar[str] = (
        "Kvaerno 5(4) implicit ESDIRK (L-stable): adaptive by diffrax; at fixed steps "
        "diffrax's tableau with each stage's Newton on a block-tridiagonal Schur complement "
        "(planar models); not the SE(3) cases")
    temporal_order: ClassVar[int] = 5
    implicit: ClassVar[bool] = True
    unconditionally_stable: ClassVar[bool] = True
    stages: ClassVar[int] = 7

    def step_budget(self, case, adaptive=False):
        # a handful of unknowns (the seed's stretching tube) costs next to nothing
        if case.model.n_dof <= DENSE_CHEAP:
            return None
        if not adaptive and kvaerno5_structured.applies(case.model):
            # O(nodes) per Newton iteration: ~1.2 ms per step at 12 nodes, ~4 at 32,
            # ~9 at 64 on the planar cantilever (a cell of at most ~8 s)
            return STRUCTURED_WORK // case.nodes
        # diffrax's Newton solves are dense (O(n^3) in the unknowns) inside six implicit
        # stages: ~14 ms per step at 12 nodes and ~97 at 32 on the cantilever, ~20 s to
        # compile on the constrained tube; none above DENSE_NODES
        return DENSE_BUDGET if case.nodes <= DENSE_NODES else 0

    def supports(self, case):
        # its Newton Jacobian differentiates the Euler-Poincare right-hand side once
        # more: on the SE(3) models 21 s to compile at 4 nodes and 0.13 s per step at
        # 16 (free-rod-3d), 97 s to compile at 4 nodes with the fluid's constraints
        # (garden-hose-3d): the SE(3) models are left to the explicit baselines
        return super().supports(case) and not case.model.lie

    def solve(self, case, dt, steps, frames=201, rtol=None, atol=None, repeats=1,
              max_steps=None):
        if rtol is None and atol is None and kvaerno5_structured.applies(case.model):
            return kvaerno5_structured.solve(case, dt, steps, frames, repeats)
        return super().solve(case, dt, steps, frames, rtol, atol, repeats, max_steps)

    def make_solver(self, adaptive):
        if adaptive:  # the PID controller's tolerances drive the Newton solves too
            return diffrax.Kvaerno5()
        # fixed steps (where the structured stages do not apply, and for the test that
        # compares the two): Chord (Jacobian once per step), not diffrax's default
        # VeryChord, whose divergence test misfires on nearly linear stages.
        # 1e-8 is the tightest tolerance the stiff rod's stages reach reliably
        # in the max norm (1e-10 stalls at round-off and fails the step).
        return diffrax.Kvaerno5(root_finder=optimistix.Chord(rtol=1e-8, atol=1e-8,
                                                             norm=optimistix.max_norm))
