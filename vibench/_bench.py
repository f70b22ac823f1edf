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
- ``long`` on the tubes: supported-pipe (closed: energy), cantilever-flutter
  (open: energy balance) and collapsible-tube (volume) for every scheme.
- ``flutter``: the cantilever (beta = 0.2) at 0.9 and 1.1 times the critical
  speed of its own linearization, per scheme and dt: measured growth rates and
  the apparent critical speed each scheme reports at each dt.
- ``dt-limit``: the largest stable dt per scheme and node count, by bisection
  (every try is a row with its status); see ``dt_limit``.
- ``spatial``: free-rod-3d and fluid-ring at their defaults (energy, linear,
  angular and fluid momentum, rotation drift); ``whirl``: garden-hose-3d at
  1.2 u_cf to its limit cycle (centreline histories for the 3-D picture);
  ``section``: its collapsible variant (volume constraint); ``in-plane``: the
  planar cantilever on both models (critical speeds, out-of-plane motion).

The tube studies run the time-integration setup ``TUBE``: stiffness and rotary
inertia softer than the cases' verification defaults (whose shear-rotation
frequency, 1e5, would need dt ~ 1e-5 from every scheme explicit in the
strains), so the runs are comparable with their own linear theory (the same
parameters and nodes), not with the Euler-Bernoulli limit.
"""

from __future__ import annotations

from vibench._runner import Cell

#: the implicit baseline costs ~15 ms per step on the 32-node rod (dense Newton
#: on 192 unknowns, five stages): its fixed-step runs stop at 500 steps
EXPENSIVE = {"diffrax-kvaerno5": 500}

SCHEMES = ("spacetime-vi", "spacetime-vi-midpoint", "symplectic-euler", "diffrax-heun",
           "diffrax-tsit5", "diffrax-dopri5", "diffrax-dopri8", "diffrax-kvaerno5")
DIFFRAX = tuple(s for s in SCHEMES if s.startswith("diffrax-"))
#: peer codes (optional plug-ins): in the free-rod studies when installed
PEERS = ("pyelastica-verlet",)


def installed_peers() -> tuple[str, ...]:
    """The peers whose plug-in is registered and whose package imports."""
    from vibench import _registry
    from vibench._runner import make_case

    case = make_case("free-rod-2d", 8, {})
    return tuple(p for p in PEERS if p in _registry.names("scheme")
                 and _registry.scheme(p).supports(case))


#: per-step cost against nodes: free-rod-2d at a dt stable for every explicit
#: scheme up to 512 nodes, compile excluded (the implicit baseline's dense Newton
#: is O(n^3): 32 nodes only)
SCALING_NODES = (32, 128, 512)
SCALING_DT, SCALING_STEPS = 1e-5, 1000
SCALING_CAP = {"diffrax-kvaerno5": 32}
#: the implicit baseline's steps in the scaling study (~15 ms per step at 32 nodes)
SCALING_STEPS_CAP = {"diffrax-kvaerno5": 100}

#: the stiff rod of the long-time study: EA/EI = GA/EI = 1e4, unstretched start,
#: over 100 periods of the lowest free-free bending mode (omega = 4.7300^2)
STIFF = (("EA", 1e4), ("GA", 1e4), ("stretch", 0.0))
STIFF_NODES = 16
STIFF_T = 100 * 2 * 3.141592653589793 / 4.730040744862704**2
#: fixed steps per scheme (largest first) and tolerances of the adaptive baselines
STIFF_DTS = {
    "spacetime-vi": (5e-4, 3.2e-4, 2e-4),
    "spacetime-vi-midpoint": (2e-3, 1e-3, 5e-4),
    "symplectic-euler": (2e-4, 1e-4),
    "diffrax-heun": (1e-4,),
    "pyelastica-verlet": (2e-4, 1e-4),
}
STIFF_TOLS = {"diffrax-tsit5": (1e-6, 1e-7), "diffrax-dopri5": (1e-6,),
              "diffrax-dopri8": (1e-8,)}
#: the cantilever below flutter (0.8 u_cf, TUBE setup): 3 periods of its slow mode
CANTILEVER_FACTOR, CANTILEVER_T = 0.8, 2.0
CANTILEVER_DTS = {
    "spacetime-vi": (2.5e-4, 1e-4),
    "spacetime-vi-midpoint": (4e-3, 1e-3, 2.5e-4),
    "symplectic-euler": (1e-4,),
}
CANTILEVER_TOLS = {"diffrax-tsit5": (1e-6,)}


def scaling_cells(schemes, quick: bool = False) -> list[Cell]:
    nodes = SCALING_NODES[:2] if quick else SCALING_NODES
    steps = 100 if quick else SCALING_STEPS
    return [Cell("free-rod-2d", s, nodes=n, dt=SCALING_DT,
                 steps=min(steps, SCALING_STEPS_CAP.get(s, steps)), frames=2, study="scaling")
            for s in schemes for n in nodes if n <= SCALING_CAP.get(s, n)]


def long_time_cells(schemes, quick: bool = False) -> list[Cell]:
    """Long-time work-precision: stiff rod and cantilever, each run against a reference."""
    cells = []
    stiff_t = STIFF_T / 100 if quick else STIFF_T

    def add(case, s, dts, tols, t_final, nodes, params):
        for dt in dts.get(s, ())[:1] if quick else dts.get(s, ()):
            cells.append(Cell(case, s, nodes=nodes, dt=dt, steps=int(round(t_final / dt)),
                              params=params, reference=True, frames=201, study="long-time"))
        for tol in tols.get(s, ())[:1] if quick else tols.get(s, ()):
            cells.append(Cell(case, s, nodes=nodes, dt=1e-4, steps=int(round(t_final / 1e-4)),
                              params=params, rtol=tol, atol=tol, reference=True, frames=201,
                              study="long-time"))

    nodes = 8 if quick else STIFF_NODES
    for s in schemes:
        add("free-rod-2d", s, STIFF_DTS, STIFF_TOLS, stiff_t, nodes, STIFF)
    if quick:  # the quick grid: the rod only
        return cells
    u = round(CANTILEVER_FACTOR * flutter_speed(TUBE_NODES), 6)
    params = TUBE + (("amplitude", 0.05), ("u", u))
    for s in schemes:
        if s not in PEERS:
            add("cantilever-flutter", s, CANTILEVER_DTS, CANTILEVER_TOLS, CANTILEVER_T, TUBE_NODES,
                params)
    return cells


#: time-integration setup of the tube studies (see the module docstring)
TUBE = (("EA", 3e3), ("GA", 3e3), ("rhoI", 1e-4))
TUBE_NODES = 12
FLUTTER_BETA = 0.2
FLUTTER_DTS = (1e-4, 2.5e-4)
FLUTTER_T = 1.0
DT_LIMIT_NODES = (12,)
#: the quick grid's tube cells: one scheme
QUICK_TUBE = ("spacetime-vi",)


def flutter_speed(nodes: int = TUBE_NODES, beta: float = FLUTTER_BETA) -> float:
    """Critical speed of the cantilever's own linearization in the ``TUBE`` setup."""
    from vibench._runner import make_case

    u_c, _, _ = make_case("cantilever-flutter", nodes, {**dict(TUBE), "beta": beta}).spectrum \
        .critical()
    return float(u_c)


def tube_cells(quick: bool = False, schemes: tuple[str, ...] = SCHEMES) -> list[Cell]:
    cells: list[Cell] = []
    if quick:
        schemes = tuple(s for s in schemes if s in QUICK_TUBE)
    nodes = 6 if quick else TUBE_NODES
    steps = 200 if quick else 3_000
    for s in schemes:
        if s in EXPENSIVE:
            # ~25 ms per step and ~20 s to compile on the constrained tube (dense
            # Newton inside five implicit stages): left to the conformance suite
            continue
        for case in ("supported-pipe", "cantilever-flutter"):
            if quick and case == "supported-pipe":
                continue
            cells.append(Cell(case, s, nodes=nodes, dt=1e-4, steps=steps, study="long",
                              params=TUBE + (("amplitude", 0.05),)))
        if not quick:
            cells.append(Cell("collapsible-tube", s, nodes=nodes, steps=steps, study="long"))
    u_c = flutter_speed(nodes)
    flutter_schemes = schemes[:1] if quick else schemes
    dts = FLUTTER_DTS[:1] if quick else FLUTTER_DTS
    horizon = 0.1 if quick else FLUTTER_T
    for s in flutter_schemes:
        if s in EXPENSIVE:
            continue
        # the Runge-Kutta baselines' growth rates do not move between the two steps
        # (their error is far below the variational schemes'): the finer step only
        for dt in dts[:1] if s in DIFFRAX else dts:
            for factor in (0.9, 1.1):
                u = round(factor * u_c, 6)
                cells.append(Cell("cantilever-flutter", s, nodes=nodes, dt=dt,
                                  steps=int(round(horizon / dt)), study="flutter",
                                  params=TUBE + (("beta", FLUTTER_BETA), ("u", u))))
    return cells


def dt_limit(run, scheme: str, nodes: int, steps: int = 400, tries: int = 10) -> list[Cell]:
    """Bisection for the largest stable dt; ``run(cell) -> status``.  Returns every try.

    Doubling from dt = 1e-4 brackets the limit, then geometric bisection to a
    factor 2^(1/4).  A try is stable when ``steps`` steps stay finite and below
    the runner's blow-up bound, at half the critical flow speed.
    """
    u = round(0.5 * flutter_speed(TUBE_NODES), 6)
    out, lo, hi, dt = [], None, None, 1e-4
    for _ in range(tries):
        cell = Cell("cantilever-flutter", scheme, nodes=nodes, dt=dt, steps=steps,
                    study="dt-limit", frames=11, params=TUBE + (("u", u),))
        out.append(cell)
        if run(cell) == "ok":
            lo = dt
        else:
            hi = dt
        if hi is None:
            dt *= 2.0
        elif lo is None:
            dt *= 0.5
        elif hi / lo > 2 ** 0.25 * 1.0001:
            dt = (lo * hi) ** 0.5
        else:
            break
    return out


#: the SE(3) studies (``spatial``, ``whirl``, ``section``, ``in-plane``): which
#: schemes run each scene (the implicit baseline and Dopri8 cost minutes on the
#: 3-D models and add nothing the other baselines do not show)
SPATIAL_SCHEMES = {
    "free-rod-3d": ("spacetime-vi", "spacetime-vi-midpoint", "symplectic-euler",
                    "diffrax-tsit5", "diffrax-dopri5"),
    "fluid-ring": ("spacetime-vi", "spacetime-vi-midpoint", "symplectic-euler",
                   "diffrax-tsit5"),
}
#: the hanging hose at 1.2 u_cf: the growth to the limit cycle (t ~ 2) and after;
#: Tsit5 is unstable at dt = 2e-4 (the shear-rotation frequency is 1e4)
WHIRL_T = 3.5
WHIRL_DTS = {"spacetime-vi": 1e-4, "spacetime-vi-midpoint": 4e-4, "diffrax-tsit5": 1e-4}
#: the collapsible variant: a soft hose whose section narrows as it stretches and
#: flattens as it bends (collapsible-tube's flow, beta = 0.5, u = 2), 8 nodes.  With
#: EA = 3e2 at 16 nodes, or EA = 1e2 (collapsible-tube's) with gravity, the hose
#: diverges by t ~ 0.15-0.4 under every scheme (measured): an instability of the
#: narrowing section, not a numerical one
SECTION = (("nu", 0.3), ("chi", 0.5), ("EA", 1e3), ("GA", 1e3), ("rhoI", 1e-3),
           ("beta", 0.5), ("u", 2.0), ("amplitude", 0.05))
SECTION_NODES = 8
SECTION_SCHEMES = ("spacetime-vi", "diffrax-tsit5", "diffrax-dopri5")
#: the in-plane cross-check: the planar cantilever and the 3-D model at the same
#: nodes and parameters (the cases' verification stiffness, no gravity)
IN_PLANE = (("beta", 0.2), ("u", 5.0), ("EA", 1e5), ("GA", 1e5), ("rhoI", 1e-5),
            ("amplitude", 1e-3))
IN_PLANE_NODES = 16


def spatial_cells(quick: bool = False, schemes: tuple[str, ...] = SCHEMES) -> list[Cell]:
    """The SE(3) scenes: momentum maps, the whirling hose, the changing section."""
    if quick:  # the pipeline's smoke: one small SE(3) run (each 3-D model compiles for ~15 s)
        return [Cell("free-rod-3d", s, nodes=4, steps=200, study="spatial")
                for s in schemes[:1]]
    cells: list[Cell] = []
    for case, members in SPATIAL_SCHEMES.items():
        cells += [Cell(case, s, study="spatial") for s in members if s in schemes]
    for s, dt in WHIRL_DTS.items():
        if s in schemes:
            cells.append(Cell("garden-hose-3d", s, dt=dt, steps=int(round(WHIRL_T / dt)),
                              frames=401, study="whirl"))
    cells += [Cell("garden-hose-3d", s, nodes=SECTION_NODES, dt=1e-4, steps=5000,
                   params=SECTION, study="section") for s in SECTION_SCHEMES if s in schemes]
    planar = IN_PLANE + (("gravity", 0.0), ("motion", "planar"))
    cells.append(Cell("garden-hose-3d", "spacetime-vi", nodes=IN_PLANE_NODES, dt=1e-5,
                      steps=2000, params=planar, study="in-plane"))
    cells.append(Cell("cantilever-flutter", "spacetime-vi", nodes=IN_PLANE_NODES, dt=1e-5,
                      steps=2000, params=IN_PLANE, study="in-plane"))
    return cells


#: the quick grid (a smoke test of the pipeline): one variational scheme, one baseline
QUICK_SCHEMES = ("spacetime-vi", "diffrax-tsit5")


def grid(quick: bool = False, schemes: tuple[str, ...] | None = None) -> list[Cell]:
    if schemes is None:
        schemes = QUICK_SCHEMES if quick else SCHEMES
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
    ladders = [500, 1000, 2000, 4000] if quick else [500, 1000, 2000, 4000, 8000]
    for s in schemes:
        for k in ladders[:2] if quick else ladders:
            if k > EXPENSIVE.get(s, k):
                continue
            repeats = 1 if quick or s in EXPENSIVE else 2
            cells.append(Cell("free-rod-2d", s, nodes=nodes, dt=horizon / k, steps=k,
                              reference=True, repeats=repeats, study="convergence"))
    for s in diffrax:
        tols = (1e-4, 1e-8) if quick else (1e-4, 1e-6, 1e-8, 1e-10)
        # a 2nd-order pair needs ~1e6 steps at 1e-10, and the implicit baseline
        # ~2 minutes per point below 1e-6, and Heun ~20 s at 1e-8: minutes for a point
        cut = {"diffrax-heun": 2, "diffrax-kvaerno5": 1}.get(s, len(tols))
        for tol in tols if quick else tols[:cut]:
            repeats = 1 if quick or s in EXPENSIVE else 2
            cells.append(Cell("free-rod-2d", s, nodes=nodes, dt=horizon / 500, steps=500,
                              rtol=tol, atol=tol, reference=True, repeats=repeats,
                              study="convergence"))
    # stretch3 linear stability: both branches, inflow speeds up to the saddle-node
    speeds = (0.1,) if quick else (0.05, 0.2)
    for s in schemes:
        for u0 in speeds:
            for branch in (0, 1):
                cells.append(Cell("stretch3", s, steps=500 if quick else None,
                                  params=(("branch", branch), ("perturb", 1e-9), ("u0", u0)),
                                  study="stability"))
    peers = installed_peers()
    for p in peers:
        cells.append(Cell("free-rod-2d", p, study="long", **rod_long))
    # the quick grid smokes the speed studies with the first scheme only
    speed = tuple(schemes[:1]) if quick else tuple(schemes) + peers
    return (cells + tube_cells(quick, schemes) + spatial_cells(quick, schemes)
            + scaling_cells(speed, quick) + long_time_cells(speed, quick))
