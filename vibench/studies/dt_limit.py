"""Study ``dt-limit``: the largest stable time step per scheme, by bisection.

Each scheme's search doubles dt from 1e-4 until a try is unstable, then
bisects geometrically to a factor 2^(1/4); a try is stable when ``STEPS``
steps stay finite and below the runner's blow-up bound.  Every try is a
stored row with its status; the searches of all schemes run side by side.  A
scheme whose declared step budget is below the search's steps in all is left
out.  Two settings: the cantilever (``TUBE`` setup, half its critical speed),
and, on the default grid, the free rod as its axial and shear stiffness grow
(``EA = GA`` from 1e2 to 1e6 at ``ROD_NODES``), against the two limits of the
linear theory: ``h / c_axial`` (``c_axial = sqrt(EA / rhoA)``) and ``2 /
omega_max``, the explicit (Stoermer-Verlet) limit of the rod's linearization
about the straight state (its highest frequency, from the mass and stiffness
matrices of the model itself).
"""

from __future__ import annotations

import functools
from typing import ClassVar, final

import numpy as np
import pandas as pd

from vibench import _report as rp
from vibench._report import Image, Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan
from vibench.studies._common import TUBE, TUBE_NODES, flutter_speed
from vibench.studies.flutter import FRAMES

CASE = "cantilever-flutter"
STEPS, TRIES, START = 400, 10, 1e-4
#: the bisection stops when the bracket is this narrow (a ratio)
RESOLUTION = 2 ** 0.25
NODES = (TUBE_NODES,)
#: the quick grid: the flutter study's nodes (the same executables)
QUICK_NODES = (6,)


#: the free rod against its stiffness: EA = GA over ``STIFFNESSES`` at ``ROD_NODES``
ROD_CASE, ROD_NODES = "free-rod-2d", 16
STIFFNESSES = (1e2, 1e3, 1e4, 1e5, 1e6)


def rod_params(stiffness: float) -> tuple:
    return (("EA", stiffness), ("GA", stiffness), ("stretch", 0.0))


@functools.cache
def _rod_matrices(nodes: int):
    """Compiled ``(q, prm) -> (K, M)`` of the rod at ``nodes``: one executable for every
    stiffness (the parameters are traced)."""
    from vibench._jax import jit
    from vibench._runner import make_case

    model = make_case(ROD_CASE, nodes, {}).model

    def matrices(q, prm):
        import jax
        import jax.numpy as jnp

        zero = jnp.zeros_like(q)
        stiff = jax.hessian(lambda x: -model.lagrangian(x, zero, prm))(q)
        return stiff, model.mass_matrix(q, prm)

    return jit(matrices)


@functools.cache
def rod_limits(stiffness: float, nodes: int = ROD_NODES) -> dict[str, float]:
    """``h / c_axial`` and ``2 / omega_max`` of the rod's linearization at ``stiffness``."""
    import jax.numpy as jnp
    import scipy.linalg

    from vibench._runner import make_case

    case = make_case(ROD_CASE, nodes, dict(rod_params(stiffness)))
    prm = {k: jnp.float64(v) for k, v in case.model_params().items()}
    h = prm["length"] / (nodes - 1)
    q = jnp.column_stack([jnp.zeros(nodes), jnp.linspace(0.0, prm["length"], nodes),
                          jnp.zeros(nodes)]).reshape(-1)
    stiff, mass = (np.asarray(a) for a in _rod_matrices(nodes)(q, prm))
    omega2 = scipy.linalg.eigh(stiff, mass, eigvals_only=True)
    return {"h / c_axial": float(h / np.sqrt(prm["EA"] / prm["rhoA"])),
            "2 / omega_max": float(2.0 / np.sqrt(np.max(omega2)))}


def stiffness_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Largest stable dt per scheme (rows) and stiffness (columns), and the two limits."""
    from vibench._plotting import dt_tries

    pts = dt_tries(rows)
    pts = pts.assign(EA=[rp.param(p, "EA") for p in rows.loc[pts.index, "params"]])
    if pts.empty:
        return pd.DataFrame(columns=["scheme"])
    best = pts.assign(dt=pts["dt"].where(pts["ok"])).groupby(["scheme", "EA"])["dt"].max()
    wide = best.unstack("EA").map(found_digits)
    out = wide.reset_index()
    for name in ("h / c_axial", "2 / omega_max"):
        out.loc[len(out)] = [f"({name})"] + [rod_limits(float(ea))[name] for ea in wide.columns]
    return out.rename(columns={ea: f"EA={rp.fmt_value(ea)}" for ea in wide.columns})


def largest_stable_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Largest stable dt per scheme (rows) and node count (columns ``N=<nodes>``)."""
    from vibench._plotting import largest_stable_dt

    best = largest_stable_dt(rows)
    if best.empty:
        return pd.DataFrame(columns=["scheme"])
    wide = best.pivot(index="scheme", columns="nodes", values="dt").map(found_digits)
    wide.columns = [f"N={rp.fmt_value(n)}" for n in wide.columns]
    return wide.reset_index()


def found_digits(dt: float) -> float:
    """A bisected dt to the two digits the bracket holds (its factor ``RESOLUTION``,
    19%, leaves the third meaningless)."""
    return float(f"{dt:.2g}") if np.isfinite(dt) else dt


def bisect(cell_at, tries: int = TRIES, start: float = START):
    """The search: ``cell_at(dt) -> Cell``; yields one try at a time, receives its row."""
    lo = hi = None
    dt = start
    for _ in range(tries):
        (row,) = yield [cell_at(dt)]
        if row.get("status") == "ok":
            lo = dt
        else:
            hi = dt
        if hi is None:
            dt *= 2.0
        elif lo is None:
            dt *= 0.5
        elif hi / lo > RESOLUTION * 1.0001:
            dt = (lo * hi) ** 0.5
        else:
            return


@final
class DtLimit(AbstractStudy):
    name: ClassVar[str] = "dt-limit"
    title: ClassVar[str] = "Largest stable time step"
    question: ClassVar[str] = (
        "How large a step does each scheme take on the cantilever before its run blows up?")
    description: ClassVar[str] = "cantilever: largest stable dt per scheme, by bisection"
    order: ClassVar[int] = 60

    def searches(self, plan: Plan):
        if not plan.has_case(CASE):
            return []
        u = round(0.5 * flutter_speed(TUBE_NODES), 6)
        params = TUBE + (("u", u),)
        tries = 2 if plan.quick else TRIES
        out = []
        for nodes in QUICK_NODES if plan.quick else NODES:
            case = plan.case(CASE, nodes, params)
            for s in plan.take(CASE, nodes, params):
                if not s.within_budget(case, STEPS * tries):
                    continue

                def cell_at(dt, s=s, nodes=nodes, params=params):
                    return Cell(CASE, s.name, nodes=nodes, dt=dt, steps=STEPS, frames=FRAMES,
                                params=params, study=self.name)

                out.append(bisect(cell_at, tries))
        if plan.quick or not plan.has_case(ROD_CASE):
            return out
        for stiffness in STIFFNESSES:
            params = rod_params(stiffness)
            case = plan.case(ROD_CASE, ROD_NODES, params)
            for s in plan.supporting(ROD_CASE, ROD_NODES, params):
                if not s.within_budget(case, STEPS * TRIES):
                    continue

                def rod_at(dt, s=s, params=params):
                    return Cell(ROD_CASE, s.name, nodes=ROD_NODES, dt=dt, steps=STEPS,
                                frames=FRAMES, params=params, study=self.name)

                out.append(bisect(rod_at, TRIES))
        return out

    def blocks(self, rows, store):
        from vibench import _plotting as plots

        cant = rows[rows["case"].astype(str).eq(CASE)]
        rod = rows[rows["case"].astype(str).eq(ROD_CASE)]
        out: list = []
        if len(cant):
            out += [
                Image(f"{CASE}-dt-limit", f"{CASE}: dt-stability map",
                      plots.dt_limit_chart(cant, f"{CASE}: dt-stability map "
                                                 f"({STEPS} steps per try)")),
                Para(f"Largest stable dt found by bisection ({STEPS} steps per try, to a "
                     f"factor {RESOLUTION:.3f}: two digits), per scheme and number of nodes "
                     "(unstable and failed tries are part of the bisection, shown hollow "
                     "above)."),
                Table(largest_stable_table(cant)),
            ]
        if len(rod):
            table = stiffness_table(rod)
            title = f"{ROD_CASE}, {ROD_NODES} nodes: largest stable dt against EA = GA"
            out += [
                Image(f"{ROD_CASE}-dt-stiffness", title,
                      plots.dt_stiffness_chart(rod, table, title)),
                Para(f"The free rod ({ROD_NODES} nodes, EA = GA, unstretched start): the "
                     f"largest stable dt by the same bisection ({STEPS} steps per try, to a "
                     f"factor {RESOLUTION:.3f}), against the limits of the linear theory, "
                     "h / c_axial and 2 / omega_max (the explicit limit of the linearization "
                     "about the straight rod; dashed). A scheme that stays stable at every try "
                     "has its largest try shown: a lower bound."),
                Table(table),
            ]
        return out
