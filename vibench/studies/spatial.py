"""Study ``spatial``: the closed SE(3) scenes at their defaults.

The free rod in space (energy, linear and angular momentum vectors) and the
closed ring of fluid (energy, angular momentum, the fluid's momentum), with
the rotation drift of schemes that integrate the quaternions as they are.  It
takes every scheme that claims exact angular momentum on the model, and each
other family's representative (``claimants``).
"""

from __future__ import annotations

from typing import ClassVar, final

from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan
from vibench.conformance import CHECK_FRAMES, smoke_setup
from vibench.studies.long import per_case_blocks

CASES = ("free-rod-3d", "fluid-ring")
#: every Runge-Kutta method conserves linear invariants; angular momentum (quadratic) is
#: the invariant that tells the families apart (docs/physics.md, sec. 5)
DISCRIMINATING = "angular_momentum"


def claimants(plan: Plan, case: str, nodes=None) -> list:
    """The schemes that claim the discriminating invariant on the case's model, and each
    other family's representatives (the members of one family that claims nothing more
    behave alike: one stands for them)."""
    if not plan.has_case(case):
        return []
    model = plan.case(case, nodes).model
    found = plan.take(case, nodes)
    claim = [s for s in found if DISCRIMINATING in s.conserved(model)]
    claiming = {s.family for s in claim}
    rest = [s for s in plan.representatives(case, nodes) if s.family not in claiming
            and s.name in {f.name for f in found}]
    return sorted(claim + rest, key=lambda s: s.name)


@final
class Spatial(AbstractStudy):
    name: ClassVar[str] = "spatial"
    title: ClassVar[str] = "Long runs on SE(3)"
    question: ClassVar[str] = (
        "On the closed scenes in space, which schemes hold the momentum maps at round-off, "
        "keep energy bounded and the rotations unit?")
    description: ClassVar[str] = "free rod in space and fluid ring: momentum maps, rotation drift"
    order: ClassVar[int] = 21
    histories: ClassVar[bool] = True

    def cells(self, plan: Plan) -> list[Cell]:
        if plan.quick:  # one small run on the free rod (each SE(3) model compiles for ~5-15 s),
            # on the conformance suite's nodes and frames: the tests' executables serve it
            nodes = smoke_setup("free-rod-3d")[0]
            return [Cell("free-rod-3d", s.name, nodes=nodes, steps=200, frames=CHECK_FRAMES,
                         study=self.name) for s in claimants(plan, "free-rod-3d", nodes)]
        # the default grid: the ring (closed and free, it carries the momentum maps too);
        # the free rod in space (about 25 s of SE(3) compiles) on the full grid, and in
        # the test suite's conformance checks
        cases = CASES if plan.full else tuple(c for c in CASES if c != "free-rod-3d")
        return [Cell(case, s.name, study=self.name) for case in cases
                for s in claimants(plan, case)]

    def blocks(self, rows, store):
        return per_case_blocks(store, rows)
