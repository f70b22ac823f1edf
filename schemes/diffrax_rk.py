"""The diffrax Runge-Kutta baselines: each is a solver choice plus its declared order.

Orders and stage counts from the diffrax documentation; Kvaerno5 is the
implicit (ESDIRK) member, with diffrax's default Newton root finder.
"""

from __future__ import annotations

from typing import ClassVar, final

import diffrax
import optimistix
from vibench.schemes._diffrax_base import DiffraxScheme

#: unknowns up to which a dense implicit stage is cheap enough for any bench cell
DENSE_CHEAP = 12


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
        "diffrax Kvaerno 5(4) implicit ESDIRK (L-stable), fixed or adaptive; planar and "
        "line models only (not the SE(3) cases)")
    temporal_order: ClassVar[int] = 5
    implicit: ClassVar[bool] = True
    stages: ClassVar[int] = 7
    #: its Newton solves are dense (O(n^3) in the unknowns) inside five implicit
    #: stages: ~15 ms per step on the 32-node rod, ~25 ms and ~20 s to compile on
    #: the constrained tube; the bench runs it up to these budgets
    node_budget: ClassVar[int] = 32

    def step_budget(self, case):
        # a handful of unknowns (the seed's stretching tube) costs next to nothing
        return None if case.model.n_dof <= DENSE_CHEAP else 500

    def supports(self, case):
        # its Newton Jacobian differentiates the Euler-Poincare right-hand side once
        # more: on the SE(3) models 21 s to compile at 4 nodes and 0.13 s per step at
        # 16 (free-rod-3d), 97 s to compile at 4 nodes with the fluid's constraints
        # (garden-hose-3d): the SE(3) models are left to the explicit baselines
        return super().supports(case) and not case.model.lie

    def make_solver(self, adaptive):
        if adaptive:  # the PID controller's tolerances drive the Newton solves too
            return diffrax.Kvaerno5()
        # fixed steps: Chord (Jacobian once per step), not diffrax's default
        # VeryChord, whose divergence test misfires on nearly linear stages.
        # 1e-8 is the tightest tolerance the stiff rod's stages reach reliably
        # in the max norm (1e-10 stalls at round-off and fails the step).
        return diffrax.Kvaerno5(root_finder=optimistix.Chord(rtol=1e-8, atol=1e-8,
                                                             norm=optimistix.max_norm))
