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
#: a run has diverged when a closed system's energy changed, or an open system's energy
#: balance (its energy change less the work of its forces) is off, by this many times its
#: energy scale: positions can stay within BLOWUP while the energy explodes
ENERGY_BLOWUP = 1e3


#: what a cell does: integrate in time, linearize the case (its linear theory), solve
#: the reference that runs of the case to ``dt`` (the horizon) are checked against, or
#: warm: a run whose row is dropped, made to compile its executables ahead of a timed run
#: (into the persistent cache) while other cells run beside it
TASKS = ("run", "stability", "extrapolate", "reference", "warm")


@dataclasses.dataclass(frozen=True)
class Cell:
    """One unit of work, as plain data: it travels to workers as JSON (``config``)."""

    case: str
    scheme: str | None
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
    task: str = "run"
    #: the most steps an adaptive run may take (None: unbounded); beyond them it fails
    max_steps: int | None = None

    def config(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["params"] = dict(self.params)
        return out

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> Cell:
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(config) - fields)
        if unknown:
            raise BadInput(f"unknown cell field {unknown[0]!r}; allowed: "
                           f"{', '.join(sorted(fields))}")
        cfg = dict(config)
        cfg["params"] = tuple(sorted(dict(cfg.get("params") or {}).items()))
        return cls(**cfg)

    @property
    def id(self) -> str:
        from vibench._results import cell_id

        return cell_id(self.config())


#: the scheme behind ``error_vs_reference``
REFERENCE_SCHEME = "diffrax-dopri8"


def code_version(cell: Cell) -> str:
    """The version of the code that makes this cell's row (see ``vibench._provenance``)."""
    from vibench._provenance import code_version as version

    case = make_case(cell.case, cell.nodes, dict(cell.params))
    parts: list[Any] = [type(case), type(case.model)]
    if cell.scheme is not None:
        parts.append(_registry.get("scheme", cell.scheme))
    if cell.reference or cell.task == "reference":
        parts.append(_registry.get("scheme", REFERENCE_SCHEME))
    return version(*parts)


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

    from vibench._jax import jit

    key = (type(model).__name__, model.static_key())
    if key in _INVARIANTS:
        return _INVARIANTS[key]

    def one(q, p, prm):
        out = {"energy": model.velocity_and_energy(q, p, prm)[1]}
        if model.constraints(q, prm) is not None:
            out["volume"] = jnp.max(jnp.abs(model.constraints(q, prm)))
        if model.rotation_drift(q) is not None:
            out["rotation"] = model.rotation_drift(q)
        if model.free:
            out["maps"] = model.momentum_maps(q, p, prm)
            out["scale"] = model.momentum_scale(q, p, prm)
        return out

    _INVARIANTS[key] = jit(jax.vmap(one, in_axes=(0, 0, None)))
    return _INVARIANTS[key]


#: frames per call of the compiled invariants: every run of a model, however many frames
#: it saved, uses one executable (the last chunk is padded with its last frame)
CHUNK = 256


def _invariants(case: AbstractCase, traj: Trajectory):
    import jax
    import jax.numpy as jnp

    prm = {k: jnp.asarray(v, jnp.float64) for k, v in case.model_params().items()}
    fn, n = _invariants_fn(case.model), len(traj.t)
    parts = []
    for start in range(0, n, CHUNK):
        idx = np.minimum(np.arange(start, start + CHUNK), n - 1)
        out = fn(jnp.asarray(traj.q[idx]), jnp.asarray(traj.p[idx]), prm)
        keep = min(CHUNK, n - start)
        parts.append(jax.tree_util.tree_map(lambda x, m=keep: np.asarray(x)[:m], out))
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *parts)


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
    # relative to a definite size of the motion (AbstractCase.energy_scale): for a
    # tube, not E(0) - E_base, which the flow's indefinite terms can bring to zero
    scale = case.energy_scale()
    scale = abs(energy[0]) if scale is None else scale
    if dt is None:
        dt = float(traj.t[1] - traj.t[0]) if len(traj.t) > 1 else 1.0
    # maxima over every step where the scheme accumulated them in its loop, else (and
    # never below) over the saved frames; drift and oscillation from the frames, evenly
    # spaced in time as a least-squares slope in time wants
    ext = traj.extremes or {}

    def peak(frames_max, key, scale_=1.0):
        every = ext.get(key)
        return frames_max if every is None else max(frames_max, every / scale_)

    if "energy" in case.diagnostics:
        err = mt.relative_change(energy, scale)
        grown = np.nonzero(~(np.abs(err) <= ENERGY_BLOWUP))[0] if case.model.closed else []
        if len(grown):  # bounded positions, exploded energy: a diverged run all the same
            _mark_unstable(traj, grown[0],
                           f"energy changed by more than {ENERGY_BLOWUP:g} x its scale", dt)
            return {}, pd.DataFrame(hist).iloc[_decimate(len(traj.t))]
        hist["energy_error"] = err
        row.update(energy_error=peak(mt.max_abs(err), "energy", scale),
                   energy_drift=mt.drift(traj.t, err),
                   energy_oscillation=mt.oscillation(traj.t, err))
    if "energy_balance" in case.diagnostics and traj.work is not None:
        res = (energy - energy[0] - traj.work) / scale
        off = np.nonzero(~(np.abs(res) <= ENERGY_BLOWUP))[0]
        if len(off):  # the energy changed by far more than the forces' work: diverged
            _mark_unstable(traj, off[0], f"energy balance off by more than {ENERGY_BLOWUP:g}"
                           " x its scale", dt)
            return {}, pd.DataFrame(hist).iloc[_decimate(len(traj.t))]
        hist["energy_balance_error"] = res
        row["energy_balance_error"] = peak(mt.max_abs(res), "balance", scale)
    if "volume" in case.diagnostics and "volume" in inv:
        hist["volume_error"] = inv["volume"]
        row["volume_error"] = peak(mt.max_abs(inv["volume"]), "volume")
    if "rotation" in inv:
        hist["rotation_drift"] = inv["rotation"]
        row["rotation_drift"] = peak(mt.max_abs(inv["rotation"]), "rotation")
    if "momentum" in case.diagnostics:
        for key, col in (("linear", "momentum_error"), ("angular", "angular_momentum_error"),
                         ("fluid", "fluid_momentum_error")):
            if key not in inv["maps"]:
                continue
            values = inv["maps"][key]
            scale = mt.momentum_scale(values[0], float(inv["scale"][key][0]))
            hist[col] = mt.vector_error(values, scale)
            every = ext.get("maps", {}).get(key)
            row[col] = mt.max_abs(hist[col]) if every is None else max(
                mt.max_abs(hist[col]), every / scale)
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
#: the reference run's tolerances
REFERENCE_TOL = 1e-12


def stored_arrays(kind: str, code: str, key, compute) -> dict[str, np.ndarray]:
    """``compute()`` (a dict of arrays), kept on disk next to the compilation cache.

    Keyed by ``code`` (the version of the code that computes it, see
    ``vibench._provenance``) and ``key`` (JSON): the bench's workers, the tests
    and a second run compute it once between them.  Computed and not kept when
    the cache is off; an unreadable file is computed again.
    """
    import hashlib
    import io
    from pathlib import Path

    from vibench._jax import cache_dir
    from vibench._results import atomic_write_bytes

    where = cache_dir()
    name = hashlib.sha256(json.dumps([code, key], sort_keys=True).encode()).hexdigest()[:24]
    path = None if where is None else Path(where) / f"vibench-{kind}" / f"{name}.npz"
    if path is not None and path.is_file():
        try:
            with np.load(path) as data:
                return {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError):
            pass  # unreadable: compute again
    out = {k: np.asarray(v) for k, v in compute().items()}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez(buf, **out)
        atomic_write_bytes(path, buf.getvalue())
    return out


def reference_solution(case: AbstractCase, t_final: float) -> np.ndarray:
    """Final configuration from diffrax Dopri8, adaptive at rtol = atol = 1e-12.

    Kept in this process and on disk (``stored_arrays``), so that the bench's
    workers solve each reference once between them (the bench computes the
    references of its timing studies beside its other cells, ahead of them).
    """
    from vibench._provenance import code_version as version

    t_final = float(f"{t_final:.12g}")  # dt * steps: the same horizon to round-off
    key = json.dumps([case.name, case.nodes, case.params, repr(t_final)], sort_keys=True)
    if key in _REFERENCES:
        return _REFERENCES[key]

    def solve():
        ref = _registry.scheme(REFERENCE_SCHEME)
        steps = 64
        traj = ref.solve(case, t_final / steps, steps, frames=2, rtol=REFERENCE_TOL,
                         atol=REFERENCE_TOL)
        if traj.status != "ok":
            raise RuntimeError(f"reference run failed: {traj.reason}")
        return {"q": traj.q[-1]}

    code = version(type(case), type(case.model), _registry.get("scheme", REFERENCE_SCHEME))
    _REFERENCES[key] = stored_arrays("references", code, [key, REFERENCE_TOL], solve)["q"]
    return _REFERENCES[key]


def _base_row(cell: Cell, case: AbstractCase | None, dt, steps) -> dict[str, Any]:
    row = {c: None for c in COLUMNS}
    row.update(study=cell.study, task=cell.task, case=cell.case, scheme=cell.scheme,
               nodes=cell.nodes if case is None else case.nodes, dt=dt, steps=steps,
               t_final=None if dt is None or steps is None else dt * steps, rtol=cell.rtol,
               atol=cell.atol, repeats=cell.repeats,
               params=json.dumps(dict(cell.params) if case is None else case.params,
                                 sort_keys=True))
    return row


def _failed(row: dict, err: BaseException, where: str) -> dict:
    row.update(status="failed", reason=f"{where}: {type(err).__name__}: {err}"[:300])
    return row


def run_cell(cell: Cell) -> tuple[dict[str, Any], pd.DataFrame]:
    """Run one cell; return its row (COLUMNS plus case_* fields) and its history.

    Raises ``BadInput`` for a cell that is not allowed (unknown names, bad
    parameters, a scheme that does not run the case), before anything runs.
    Everything after that (the run, the reference solve, the diagnostics, the
    case's own evaluation) that fails makes a failed row with its reason.
    """
    if cell.task not in TASKS:
        raise BadInput(f"unknown task {cell.task!r}; allowed: {', '.join(TASKS)}")
    case = make_case(cell.case, cell.nodes, dict(cell.params))
    if cell.task == "stability":
        return _run_stability(cell, case)
    if cell.task == "extrapolate":
        return _run_extrapolate(cell, case)
    if cell.task == "reference":
        return _run_reference(cell, case)
    if cell.scheme is None:
        raise BadInput("a run needs a scheme")
    scheme: AbstractScheme = _registry.scheme(cell.scheme)
    dt = case.default_dt if cell.dt is None else cell.dt
    steps = case.default_steps if cell.steps is None else cell.steps
    check_step(dt, steps)
    if not scheme.supports(case):
        kind = case.model.kind
        why = scheme.unavailable() or (
            f"it runs model kinds {sorted(scheme.model_kinds)}, the case is {kind!r}"
            if kind not in scheme.model_kinds else f"it runs: {scheme.description}")
        raise BadInput(f"scheme {scheme.name} does not run case {case.name}; {why}")
    frames = choose_frames(steps, case.model.n_dof) if cell.frames is None else cell.frames
    row = _base_row(cell, case, dt, steps)
    row.update(family=scheme.family, temporal_order=scheme.temporal_order,
               symplectic=scheme.symplectic)
    try:
        traj = scheme.solve(case, dt, steps, frames=frames, rtol=cell.rtol, atol=cell.atol,
                            repeats=cell.repeats, max_steps=cell.max_steps)
    except Exception as err:  # a failing run is a result, not a crash of the sweep
        traj = Trajectory(t=np.zeros(1), q=np.zeros((1, case.model.n_coords)),
                          p=np.zeros((1, case.model.n_dof)), status="failed",
                          reason=f"{type(err).__name__}: {err}"[:300])
    traj = _blowup(traj, dt)
    row.update(
        status=traj.status, reason=traj.reason, failed_step=traj.failed_step,
        wall_time_s=traj.wall_time_s, compile_time_s=traj.compile_time_s, repeats=traj.repeats,
        newton_iterations=traj.stats.get("newton_iterations"),
        jacobian_updates=traj.stats.get("jacobian_updates"),
        num_steps=traj.stats.get("num_steps"), rhs_evals=traj.stats.get("rhs_evals"),
    )
    history = pd.DataFrame({"t": traj.t}).iloc[_decimate(len(traj.t))]
    try:
        fields, history = diagnostics(case, traj, dt)
        row.update(fields, status=traj.status, reason=traj.reason, failed_step=traj.failed_step)
    except Exception as err:
        return {k: _plain(v) for k, v in _failed(row, err, "diagnostics").items()}, history
    if cell.reference and traj.status == "ok":
        try:
            row.update(mt.configuration_errors(
                traj.q[-1], reference_solution(case, dt * steps),
                case.model.rotation_coordinates()))
        except Exception as err:
            return {k: _plain(v) for k, v in _failed(row, err, "reference").items()}, history
    try:
        row.update(case.evaluate(traj))
    except Exception as err:
        _failed(row, err, "case evaluation")
    return {k: _plain(v) for k, v in row.items()}, history


def _run_reference(cell: Cell, case: AbstractCase) -> tuple[dict[str, Any], pd.DataFrame]:
    """Solve (or find on disk) the reference of runs of the case to ``cell.dt``."""
    import time

    row = _base_row(cell, case, cell.dt, 1)
    start = time.perf_counter()
    try:
        reference_solution(case, cell.dt)
    except Exception as err:
        _failed(row, err, "reference")
    else:
        row["status"] = "ok"
    row["wall_time_s"] = time.perf_counter() - start
    return {k: _plain(v) for k, v in row.items()}, pd.DataFrame({"t": []})


def _run_stability(cell: Cell, case: AbstractCase) -> tuple[dict[str, Any], pd.DataFrame]:
    """The case's linear theory as a row: critical speed, its frequency and kind."""
    import time

    row = _base_row(cell, case, None, None)
    start = time.perf_counter()
    try:
        out = case.stability()
    except Exception as err:
        _failed(row, err, "stability")
    else:
        row.update(status="ok", case_u_critical=out.get("u_critical"),
                   case_omega_critical=out.get("omega_critical"), case_kind=out.get("kind"))
    row["wall_time_s"] = time.perf_counter() - start
    return {k: _plain(v) for k, v in row.items()}, pd.DataFrame({"t": []})


def _run_extrapolate(cell: Cell, case: AbstractCase) -> tuple[dict[str, Any], pd.DataFrame]:
    """The case's linear theory over a node ladder ending at ``cell.nodes`` (and the
    bench's regularization ladder, ``BENCH_STIFFNESS``) and its Richardson limits
    (``vibench._stability``): per
    quantity ``case_<q>`` (the limit), ``case_<q>_error`` (its error estimate),
    ``case_<q>_order_nodes`` and ``_order_stiffness``; the ladder itself as JSON in
    ``case_ladder``."""
    import time

    from vibench import _stability as st

    row = _base_row(cell, case, None, None)
    start = time.perf_counter()
    try:
        # an SE(3) linearization compiles once per node count (about 13 s): three rungs
        rungs = 3 if case.model.lie else 4
        out = st.stability_ladder(cell.case, dict(cell.params),
                                  st.node_ladder(case.nodes, rungs), st.BENCH_STIFFNESS)
    except Exception as err:
        _failed(row, err, "extrapolate")
    else:
        row.update(status="ok", case_kind=out["ladder"][-1]["kind"],
                   case_ladder=json.dumps(out["ladder"]),
                   case_stiffness=json.dumps(out["stiffness"]))
        for qty, lim in out["extrapolated"].items():
            if lim is None:
                continue
            row.update({f"case_{qty}": lim["value"], f"case_{qty}_error": lim["error"],
                        f"case_{qty}_order_nodes": lim["order_nodes"],
                        f"case_{qty}_order_stiffness": lim["order_stiffness"],
                        f"case_{qty}_finest": lim["finest"]})
    row["wall_time_s"] = time.perf_counter() - start
    return {k: _plain(v) for k, v in row.items()}, pd.DataFrame({"t": []})


def _plain(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else v
    return v
