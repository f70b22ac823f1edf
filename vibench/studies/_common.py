"""Set-ups shared by several studies, and the budget rule every study applies.

The tube studies run the time-integration setup ``TUBE``: stiffness and rotary
inertia softer than the cases' verification defaults (whose shear-rotation
frequency, 1e5, would need dt ~ 1e-5 from every scheme explicit in the
strains), so the runs are comparable with their own linear theory (the same
parameters and nodes), not with the Euler-Bernoulli limit.
"""

from __future__ import annotations

import functools

from vibench._interfaces import AbstractCase, AbstractScheme

#: time-integration setup of the tube studies (see the module docstring)
TUBE = (("EA", 3e3), ("GA", 3e3), ("rhoI", 1e-4))
TUBE_NODES = 12
FLUTTER_BETA = 0.2


def quick_rod() -> tuple[int, int]:
    """``(nodes, frames)`` of the quick grid's free-rod runs: the conformance suite's smoke
    nodes and frames, so that the regression gate's rod cells load the executables the
    tests compiled (the persistent cache) instead of compiling their own."""
    from vibench.conformance import CHECK_FRAMES, smoke_setup

    return smoke_setup("free-rod-2d")[0], CHECK_FRAMES


@functools.cache
def flutter_speed(nodes: int = TUBE_NODES, beta: float = FLUTTER_BETA) -> float:
    """Critical speed of the cantilever's own linearization in the ``TUBE`` setup."""
    from vibench._runner import make_case

    case = make_case("cantilever-flutter", nodes, {**dict(TUBE), "beta": beta})
    u_c, _, _ = case.spectrum.critical()
    return float(u_c)


def budget_steps(scheme: AbstractScheme, case: AbstractCase, steps: int) -> int:
    """``steps``, or the scheme's declared step budget on ``case`` when smaller (a shorter run)."""
    budget = scheme.step_budget(case)
    return steps if budget is None else min(steps, budget)
