"""The default benchmark grid (and its quick variant for smoke tests).

Studies (the ``study`` column; the report groups by it):

- ``long``: every scheme on each case at the case's default dt and steps;
  energy and momentum histories come from these rows.
- ``convergence``: free-rod-2d over a ladder of fixed steps (and, for the
  diffrax baselines, adaptive tolerances) with the error against a Dopri8
  reference at rtol = atol = 1e-12: the work-precision and order charts.
- ``stability``: stretch3 on both equilibrium branches over a range of inflow
  speeds, started ``1e-9`` off the equilibrium: growth rate measured from the
  run against the 2x2 linearization.
"""

from __future__ import annotations

from vibench._runner import Cell

#: the implicit baseline costs ~15 ms per step on the 32-node rod (dense Newton
#: on 192 unknowns, five stages): its fixed-step runs stop at 2000 steps
EXPENSIVE = {"diffrax-kvaerno5": 2000}

SCHEMES = ("spacetime-vi", "symplectic-euler", "diffrax-heun", "diffrax-tsit5",
           "diffrax-dopri5", "diffrax-dopri8", "diffrax-kvaerno5")
DIFFRAX = tuple(s for s in SCHEMES if s.startswith("diffrax-"))


def grid(quick: bool = False, schemes: tuple[str, ...] = SCHEMES) -> list[Cell]:
    cells: list[Cell] = []
    diffrax = [s for s in schemes if s in DIFFRAX]
    # long runs at the cases' defaults
    rod_long = dict(nodes=8, steps=400) if quick else {}
    for s in schemes:
        long = rod_long or ({"steps": EXPENSIVE[s]} if s in EXPENSIVE else {})
        cells.append(Cell("free-rod-2d", s, study="long", **long))
        cells.append(Cell("stretch3", s, study="long", steps=500 if quick else None))
    # work-precision: a fixed horizon t = 0.5, fixed steps and adaptive tolerances
    nodes, horizon = (8, 0.05) if quick else (32, 0.5)
    ladders = [500, 1000, 2000, 4000] if quick else [500, 1000, 2000, 4000, 8000, 16000]
    for s in schemes:
        for k in ladders[:2] if quick else ladders:
            if k > EXPENSIVE.get(s, k):
                continue
            repeats = 1 if quick or s in EXPENSIVE else 3
            cells.append(Cell("free-rod-2d", s, nodes=nodes, dt=horizon / k, steps=k,
                              reference=True, repeats=repeats, study="convergence"))
    for s in diffrax:
        tols = (1e-4, 1e-8) if quick else (1e-4, 1e-6, 1e-8, 1e-10)
        # a 2nd-order pair needs ~1e6 steps at 1e-10, and the implicit baseline
        # ~2 minutes per point below 1e-6: minutes for one point either way
        cut = {"diffrax-heun": 3, "diffrax-kvaerno5": 2}.get(s, len(tols))
        for tol in tols if quick else tols[:cut]:
            repeats = 1 if quick or s in EXPENSIVE else 3
            cells.append(Cell("free-rod-2d", s, nodes=nodes, dt=horizon / 500, steps=500,
                              rtol=tol, atol=tol, reference=True, repeats=repeats,
                              study="convergence"))
    # stretch3 linear stability: both branches, inflow speeds up to the saddle-node
    speeds = (0.1,) if quick else (0.05, 0.1, 0.15, 0.2)
    for s in schemes:
        for u0 in speeds:
            for branch in (0, 1):
                cells.append(Cell("stretch3", s, steps=500 if quick else None,
                                  params=(("branch", branch), ("perturb", 1e-9), ("u0", u0)),
                                  study="stability"))
    return cells
