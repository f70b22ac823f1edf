"""One cell (case x scheme x nodes x dt x steps x parameters) to one tidy row.

``run_cell`` never raises for a run that diverges or fails: that is a row
with its status and reason.  It raises ``BadInput`` only for input that is
not allowed, before anything runs.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np
import pandas as pd

from vibench import _metrics as mt
from vibench import _registry
from vibench._interfaces import AbstractCase, AbstractScheme, BadInput, Trajectory
from vibench._schema import COLUMNS

#: cap on saved floats per run (frames x dof): every step is saved up to this
FRAME_BUDGET = 4_000_000
MAX_HISTORY = 400
#: states larger than this (relative to the initial scale) count as diverged
BLOWUP = 1e6
#: a closed system whose energy changed by this many times its scale has diverged
ENERGY_BLOWUP = 1e3


@dataclasses.dataclass(frozen=True)
class Cell:
    case: str
    scheme: str
    nodes: int | None = None
    dt: float | None = None
    steps: int | None = None
    params: tuple[tuple[str, float], ...] = ()
    rtol: float | None = None
    atol: float | None = None
    reference: bool = False
    repeats: int = 1
    study: str = "run"
    #: saved frames (None: every step, within FRAME_BUDGET); fixing it lets a
    #: ladder of step counts share one compiled loop
    frames: int | None = None

    def config(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["params"] = dict(self.params)
        return out


def make_case(name: str, nodes: int | None, params: dict[str, float]) -> AbstractCase:
    return _registry.case_class(name)(nodes, **params)


def check_step(dt: float | None, steps: int | None) -> None:
    if dt is not None and not (math.isfinite(dt) and dt > 0):
        raise BadInput(f"--dt must be a finite number > 0; got {dt!r}")
    if steps is not None and steps < 1:
        raise BadInput(f"--steps must be an integer >= 1; got {steps!r}")


def choose_frames(steps: int, n_dof: int) -> int:
    """Frames evenly spaced in steps: the largest divisor of ``steps`` in budget, plus one."""
    cap = max(2, min(steps, FRAME_BUDGET // (2 * n_dof)))
    best = 1
    for d in range(1, int(math.isqrt(steps)) + 1):
        if steps % d == 0:
            for c in (d, steps // d):
                if c <= cap:
                    best = max(best, c)
    return best + 1


_INVARIANTS: dict[tuple, object] = {}


def _invariants_fn(model):
    """Compiled ``(q, p, prm) -> invariants per frame``, one per model shape."""
    import jax
    import jax.numpy as jnp

    key = (type(model).__name__, model.static_key())
    if key in _INVARIANTS:
        return _INVARIANTS[key]

    def one(q, p, prm):
        out = {"energy": model.energy(q, model.velocity(q, p, prm), prm)}
        if model.constraints(q, prm) is not None:
            out["volume"] = jnp.max(jnp.abs(model.constraints(q, prm)))
        if model.rotation_drift(q) is not None:
            out["rotation"] = model.rotation_drift(q)
        if model.free:
            out["maps"] = model.momentum_maps(q, p, prm)
            out["scale"] = model.momentum_scale(q, p, prm)
        return out

    _INVARIANTS[key] = jax.jit(jax.vmap(one, in_axes=(0, 0, None)))
    return _INVARIANTS[key]


def _invariants(case: AbstractCase, traj: Trajectory):
    import jax
    import jax.numpy as jnp

    prm = {k: jnp.asarray(v, jnp.float64) for k, v in case.model_params().items()}
    q, p = jnp.asarray(traj.q), jnp.asarray(traj.p)
    return jax.tree_util.tree_map(np.asarray, _invariants_fn(case.model)(q, p, prm))


def _decimate(n: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, MAX_HISTORY)).round().astype(int))


def diagnostics(case: AbstractCase, traj: Trajectory,
                dt: float | None = None) -> tuple[dict, pd.DataFrame]:
    """Row fields and the history of the diagnostics that apply to the case.

    ``dt``: the run's step, for the failed step of a run whose energy exploded
    (default: the frame spacing).
    """
    row: dict[str, Any] = {}
    hist = {"t": traj.t}
    if traj.status != "ok" or not case.diagnostics:
        return row, pd.DataFrame(hist).iloc[_decimate(len(traj.t))]
    hist.update(case.history(traj))
    inv = traj.invariants if traj.invariants is not None else _invariants(case, traj)
    energy = inv["energy"]
    base = case.energy_reference()
    # relative to the energy the run adds to its base state (for a tube: the
    # steady flow's energy is a constant that would make any error look small)
    scale = abs(energy[0] - base) if base is not None else abs(energy[0])
    if dt is None:
        dt = float(traj.t[1] - traj.t[0]) if len(traj.t) > 1 else 1.0
    if "energy" in case.diagnostics:
        err = mt.relative_change(energy, scale)
        grown = np.nonzero(~(np.abs(err) <= ENERGY_BLOWUP))[0] if case.model.closed else []
        if len(grown):  # bounded positions, exploded energy: a diverged run all the same
            _mark_unstable(traj, grown[0],
                           f"energy changed by more than {ENERGY_BLOWUP:g} x its scale", dt)
            return {}, pd.DataFrame(hist).iloc[_decimate(len(traj.t))]
        hist["energy_error"] = err
        row.update(energy_error=mt.max_abs(err), energy_drift=mt.drift(traj.t, err),
                   energy_oscillation=mt.oscillation(traj.t, err))
    if "energy_balance" in case.diagnostics and traj.work is not None:
        res = (energy - energy[0] - traj.work) / scale
        hist["energy_balance_error"] = res
        row["energy_balance_error"] = mt.max_abs(res)
    if "volume" in case.diagnostics and "volume" in inv:
        hist["volume_error"] = inv["volume"]
        row["volume_error"] = mt.max_abs(inv["volume"])
    if "rotation" in inv:
        hist["rotation_drift"] = inv["rotation"]
        row["rotation_drift"] = mt.max_abs(inv["rotation"])
    if "momentum" in case.diagnostics:
        for key, col in (("linear", "momentum_error"), ("angular", "angular_momentum_error"),
                         ("fluid", "fluid_momentum_error")):
            if key not in inv["maps"]:
                continue
            values = inv["maps"][key]
            scale = mt.momentum_scale(values[0], float(inv["scale"][key][0]))
            hist[col] = mt.vector_error(values, scale)
            row[col] = mt.max_abs(hist[col])
    return row, pd.DataFrame(hist).iloc[_decimate(len(traj.t))]


def _mark_unstable(traj: Trajectory, frame: int, reason: str, dt: float) -> None:
    """A finite run that diverged by ``frame``: status, reason and the step (t / dt)."""
    traj.status, traj.reason = "unstable", reason
    traj.failed_step = int(round(traj.t[frame] / dt))


def _blowup(traj: Trajectory, dt: float) -> Trajectory:
    """Mark a finite but exploding run as unstable (states past BLOWUP x initial)."""
    if traj.status != "ok":
        return traj
    size = np.max(np.abs(traj.q), axis=1)
    over = np.nonzero(size > BLOWUP * max(1.0, size[0]))[0]
    if over.size:
        _mark_unstable(traj, over[0], f"state grew past {BLOWUP:g} x its initial size", dt)
    return traj


_REFERENCES: dict[str, np.ndarray] = {}


def reference_solution(case: AbstractCase, t_final: float) -> np.ndarray:
    """Final configuration from diffrax Dopri8, adaptive at rtol = atol = 1e-12."""
    key = json.dumps([case.name, case.nodes, case.params, repr(t_final)], sort_keys=True)
    if key not in _REFERENCES:
        ref = _registry.scheme("diffrax-dopri8")
        steps = 64
        traj = ref.solve(case, t_final / steps, steps, frames=2, rtol=1e-12, atol=1e-12)
        if traj.status != "ok":
            raise RuntimeError(f"reference run failed: {traj.reason}")
        _REFERENCES[key] = traj.q[-1]
    return _REFERENCES[key]


def run_cell(cell: Cell) -> tuple[dict[str, Any], pd.DataFrame]:
    """Run one cell; return its row (COLUMNS plus case_* fields) and its history."""
    scheme: AbstractScheme = _registry.scheme(cell.scheme)
    case = make_case(cell.case, cell.nodes, dict(cell.params))
    dt = case.default_dt if cell.dt is None else cell.dt
    steps = case.default_steps if cell.steps is None else cell.steps
    check_step(dt, steps)
    if not scheme.supports(case):
        kind = case.model.kind
        why = (f"it runs model kinds {sorted(scheme.model_kinds)}, the case is {kind!r}"
               if kind not in scheme.model_kinds else f"it runs: {scheme.description}")
        raise BadInput(f"scheme {scheme.name} does not run case {case.name}; {why}")
    frames = choose_frames(steps, case.model.n_dof) if cell.frames is None else cell.frames
    try:
        traj = scheme.solve(case, dt, steps, frames=frames, rtol=cell.rtol, atol=cell.atol,
                            repeats=cell.repeats)
    except BadInput:
        raise
    except Exception as err:  # a failing run is a result, not a crash of the sweep
        traj = Trajectory(t=np.zeros(1), q=np.zeros((1, case.model.n_coords)),
                          p=np.zeros((1, case.model.n_dof)), status="failed",
                          reason=f"{type(err).__name__}: {err}"[:300])
    traj = _blowup(traj, dt)
    row = {c: None for c in COLUMNS}
    row.update(
        study=cell.study, case=case.name, scheme=scheme.name, nodes=case.nodes, dt=dt,
        steps=steps, t_final=dt * steps, rtol=cell.rtol, atol=cell.atol,
        params=json.dumps(case.params, sort_keys=True), status=traj.status,
        reason=traj.reason, failed_step=traj.failed_step, wall_time_s=traj.wall_time_s,
        compile_time_s=traj.compile_time_s, repeats=traj.repeats,
        newton_iterations=traj.stats.get("newton_iterations"),
        jacobian_updates=traj.stats.get("jacobian_updates"),
        num_steps=traj.stats.get("num_steps"), rhs_evals=traj.stats.get("rhs_evals"),
        temporal_order=scheme.temporal_order, symplectic=scheme.symplectic,
    )
    fields, history = diagnostics(case, traj, dt)
    row.update(fields, status=traj.status, reason=traj.reason, failed_step=traj.failed_step)
    if cell.reference and traj.status == "ok":
        row["error_vs_reference"] = mt.max_norm_error(traj.q[-1], reference_solution(
            case, dt * steps))
    row.update(case.evaluate(traj))
    return {k: _plain(v) for k, v in row.items()}, history


def _plain(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else v
    return v
