"""Asynchronous space-time variational integrator: each element at its own time step.

Lew, Marsden, Ortiz & West (2003), secs. 4-5.  The space-time mesh is not a
product: element ``e`` (a segment) has its own instants ``t = j dt / k_e``, an
integer fraction of the macro step ``dt``.  The discrete action sums, per
element, its potential at its own instants times its step, and per node the
kinetic energy of free flight between its consecutive updates,

    S_d = sum_nodes sum_updates 1/2 m_a |x_a^{i+1} - x_a^i|^2 / (t^{i+1} - t^i)
          - sum_e sum_j (dt / k_e) V_e(x(t_e^j)),

whose stationarity is the event sequence in time order: between events the
nodes drift at constant velocity, and at each of its instants an element kicks
its two nodes by ``-(dt / k_e) grad V_e``.  The first and last instants of a
run carry half weight (the discrete Legendre transforms at the two ends), so
that with every ``k_e = 1`` this is Stoermer-Verlet, the trapezoidal scheme
``spacetime-vi`` takes on a separable model (tests/test_avi.py checks the two
coincide to round-off).  With the events on the macro step's fine grid it is
also the impulse multiple-time-step method (r-RESPA) of the element split.

Properties as the paper gives them, each measured: symplectic in the
space-time (multisymplectic) sense; linear and angular momentum exact, since
each element's potential is invariant under rigid motions of its two nodes and
a drift conserves both (the conformance suite: round-off per step); energy not
exactly conserved but near-conserved, except at resonant steps (Fong, Darve &
Lew 2008: when the macro step is near a multiple of the half-period of a stiff
mode; the ``asynchronous`` study charts them).

The level rule.  Each element's local limit is ``2 / omega_e``, with
``omega_e^2`` the largest eigenvalue of its stiffness (the Hessian of ``V_e`` at
the stress-free configuration) over its share of its nodes' masses (a node's mass
split equally among its elements): by Irons' element eigenvalue theorem the
mesh's highest frequency is at most the largest ``omega_e``.  The softest
element has level 1; element ``e`` takes ``k_e = ceil(limit_max / limit_e)``,
rounded up to a divisor of the largest level, so that every element's events
lie on the fine grid ``dt / K`` and every element steps within its own limit
whenever ``dt`` is within the softest one's.  The levels depend on the mesh and
the material only, not on ``dt``: a ladder of macro steps refines every element
by the same factor, and the observed order in ``dt`` is the scheme's.

It runs the models that are sums of segment energies with a lumped mass
(``SegmentedModel``).  The tubes are not: their fluid's kinetic energy couples
neighbouring nodes and labels, and each segment's volume constraint holds
their positions at one instant, which neighbours kicked at their own instants
would make one implicit system per macro step (docs/studies.md, "Why the tubes
are not stepped asynchronously").

Compiled: the elements are grouped by level; one macro step is a half kick of
all, then ``K - 1`` fine sub-steps in a ``lax.scan`` over the nodes of the elements
above level 1 only (drift them, kick the groups whose instants fall there, a
``lax.switch`` over the distinct patterns of active groups; the other nodes' drifts
are taken as one), then a drift and a half kick of all (whose gradients the next
macro step reuses).  No Python loop over events; one executable per mesh and
level pattern, ``dt`` and the step count traced.
"""

from __future__ import annotations

from typing import ClassVar, final

import jax
import jax.numpy as jnp
import numpy as np

from vibench import Trajectory
from vibench._compiled import compiled, timed
from vibench._interfaces import AbstractCase, AbstractScheme
from vibench._loops import NOT_FINITE, frame_loop, step_measures
from vibench.models.graded_rod import SegmentedModel

#: the levels of each (mesh, parameters) seen in this process
_LEVELS: dict[tuple, np.ndarray] = {}
#: a level ratio within this relative margin of an integer rounds down to it (the
#: contrast 100 rod's ratio is 10 up to round-off)
RATIO_SLACK = 1e-9


#: the compiled segment Hessians, one per mesh (the parameters are traced)
_HESSIANS: dict[tuple, object] = {}


def _segment_hessians(model: SegmentedModel):
    key = (type(model).__name__, model.static_key())
    if key not in _HESSIANS:
        d = model.dof_per_node

        def hessians(pairs, seg, prm):
            def energy(x, e):
                return model.segment_energy(x[None, :d], x[None, d:], prm, e[None])[0]

            return jax.vmap(jax.hessian(energy))(pairs, seg)

        _HESSIANS[key] = jax.jit(hessians)
    return _HESSIANS[key]


def element_frequencies(model: SegmentedModel, prm) -> np.ndarray:
    """``omega_e`` of every segment: its stiffness at the stress-free configuration over its
    share of its nodes' masses (Irons' element eigenvalue bound)."""
    n, d = model.nodes, model.dof_per_node
    seg = np.arange(n - 1)
    q = jnp.asarray(model.reference_configuration(prm)).reshape(n, d)
    hess = _segment_hessians(model)(jnp.concatenate([q[:-1], q[1:]], axis=1),
                                    jnp.asarray(seg), {k: jnp.asarray(v) for k, v in prm.items()})
    count = np.bincount(np.concatenate([seg, seg + 1]), minlength=n)
    mass = np.asarray(model.mass_diagonal(prm)).reshape(n, d) / count[:, None]
    share = np.concatenate([mass[:-1], mass[1:]], axis=1)  # (segments, 2 d)
    scale = 1.0 / np.sqrt(share)
    scaled = np.asarray(hess) * scale[:, :, None] * scale[:, None, :]
    return np.sqrt(np.maximum(np.linalg.eigvalsh(scaled)[:, -1], 0.0))


def levels_of(omega: np.ndarray) -> np.ndarray:
    """The level rule (module docstring): ``k_e`` from each element's local limit ``2/omega_e``."""
    ratio = omega / omega.min()
    k = np.ceil(ratio * (1.0 - RATIO_SLACK)).astype(int)
    top = int(k.max())
    divisors = np.array([j for j in range(1, top + 1) if top % j == 0])
    return divisors[np.searchsorted(divisors, k)]


def _group_gradient(model: SegmentedModel, prm, idx: np.ndarray, nodes: np.ndarray | None = None):
    """``q -> grad sum_{e in idx} V_e`` (flat), gathering only the group's nodes, on the state
    of ``nodes`` (sorted, holding both ends of every segment in ``idx``; default: all)."""
    d = model.dof_per_node
    nodes = np.arange(model.nodes) if nodes is None else nodes
    pos_a, pos_b = np.searchsorted(nodes, idx), np.searchsorted(nodes, idx + 1)
    contiguous = bool(np.all(np.diff(pos_a) == 1) and np.all(pos_b == pos_a + 1))
    lo, hi = int(pos_a[0]), int(pos_a[-1]) + 1

    def energy(qa, qb):
        return jnp.sum(model.segment_energy(qa, qb, prm, idx))

    def grad(q):
        g = q.reshape(len(nodes), d)
        if contiguous:
            ga, gb = jax.grad(energy, argnums=(0, 1))(g[lo:hi], g[lo + 1:hi + 1])
            out = jnp.zeros_like(g).at[lo:hi].add(ga).at[lo + 1:hi + 1].add(gb)
        else:
            ga, gb = jax.grad(energy, argnums=(0, 1))(g[pos_a], g[pos_b])
            out = jnp.zeros_like(g).at[pos_a].add(ga).at[pos_b].add(gb)
        return out.reshape(-1)

    return grad


def macro_step(model: SegmentedModel, prm, dt, levels: np.ndarray):
    """``((q, p, g_half)) -> (state, counts, converged)``: one macro step of ``dt``.

    ``g_half`` is ``sum_e grad V_e(q) / (2 k_e)`` at the current ``q``: the half kick's
    gradient, computed at the end of each macro step and reused at the start of the next.
    The fine sub-steps move only the nodes of the elements above level 1 (the others
    drift at constant velocity between the macro step's two kicks, in one drift), so a
    sub-step costs the fine elements' share of the rod, not the whole rod.
    """
    d = model.dof_per_node
    top = int(levels.max())
    by_level = {int(k): _group_gradient(model, prm, np.flatnonzero(levels == k))
                for k in np.unique(levels)}
    inv_m = 1.0 / model.mass_diagonal(prm)
    tau = dt / top

    def half(q):
        return sum(0.5 / k * by_level[k](q) for k in by_level)

    fine_segments = np.flatnonzero(levels > 1)
    # the fine nodes, as flat coordinates (node-major), and the fine levels' gradients on them
    nodes = np.unique(np.concatenate([fine_segments, fine_segments + 1]))
    coords = (nodes[:, None] * d + np.arange(d)).reshape(-1)
    fine = {int(k): _group_gradient(model, prm, np.flatnonzero(levels == k), nodes)
            for k in np.unique(levels) if k > 1}
    # the levels whose instants fall on fine sub-step j (1 .. top - 1), and the distinct
    # patterns among them: the branches of the scan's switch
    active = [tuple(k for k in fine if j % (top // k) == 0) for j in range(1, top)]
    patterns = sorted(set(active))
    index = np.array([patterns.index(a) for a in active], dtype=np.int32)
    branches = [(lambda q, pat=pat: sum(1.0 / k * fine[k](q) for k in pat)) for pat in patterns]

    inv_mf = inv_m[coords]

    def sub(carry, branch):
        q, p = carry
        q = q + tau * inv_mf * p
        kick = branches[0](q) if len(branches) == 1 else jax.lax.switch(branch, branches, q)
        return (q, p - dt * kick), None

    def step(state):
        q, p, g_half = state
        p = p - dt * g_half
        if top > 1:
            (qf, pf), _ = jax.lax.scan(sub, (q[coords], p[coords]), jnp.asarray(index))
            # the other nodes drift the same top - 1 sub-steps at once
            q = (q + (top - 1) * tau * inv_m * p).at[coords].set(qf)
            p = p.at[coords].set(pf)
        q = q + tau * inv_m * p
        g_half = half(q)
        return (q, p - dt * g_half, g_half), jnp.zeros(2, int), jnp.asarray(True)

    return step, half


@final
class SpacetimeAVI(AbstractScheme):
    name: ClassVar[str] = "spacetime-avi"
    description: ClassVar[str] = (
        "asynchronous space-time variational integrator: each element at its own integer "
        "fraction of the step (2nd order, symplectic, explicit)")
    family: ClassVar[str] = "variational"
    temporal_order: ClassVar[int] = 2
    symplectic: ClassVar[bool] = True
    implicit: ClassVar[bool] = False
    model_kinds: ClassVar[frozenset[str]] = frozenset({"lagrangian"})
    conserves: ClassVar[frozenset[str]] = frozenset(
        {"linear_momentum", "angular_momentum", "energy_bounded"})

    def supports(self, case: AbstractCase) -> bool:
        model = case.model
        return (isinstance(model, SegmentedModel) and model.kind in self.model_kinds
                and model.closed and not model.lie)

    def levels(self, case: AbstractCase) -> np.ndarray:
        """Each segment's level ``k_e`` on ``case`` (its step is ``dt / k_e``); computed once
        per mesh and parameters (a Hessian per element, about 0.2 s)."""
        prm = {k: np.float64(v) for k, v in case.model_params().items()}
        key = (case.model.static_key(), tuple(sorted(prm.items())))
        if key not in _LEVELS:
            _LEVELS[key] = levels_of(element_frequencies(case.model, prm))
        return _LEVELS[key]

    def solve(self, case: AbstractCase, dt, steps, frames=201, rtol=None, atol=None, repeats=1,
              max_steps=None):
        model = case.model
        levels = self.levels(case)
        prm = {k: jnp.asarray(v, dtype=jnp.float64) for k, v in case.model_params().items()}
        q0, v0 = (jnp.asarray(a, dtype=jnp.float64) for a in case.initial_state())

        def run(prm, q0, v0, dt, steps, fold):
            step, half = macro_step(model, prm, dt, levels)
            mass = model.mass_diagonal(prm)
            base = step_measures(model, prm)

            def measure(s):  # (q, p): the velocity of a diagonal mass
                return base(s[0], s[1] / mass, s[1], jnp.zeros(()))

            return frame_loop(step, (q0, mass * v0, half(q0)), steps, frames,
                              save=lambda s: s[:2], measure=measure, fold=fold)

        fold = frames - 1 < steps
        args = (prm, q0, v0, jnp.asarray(dt, jnp.float64), jnp.asarray(steps),
                jnp.asarray(fold))
        key = (type(self).__name__, model.static_key(), frames, tuple(int(k) for k in levels))
        exe, compile_s = compiled(key, lambda: run, args)
        ((qs, ps), ks, _, bad, code, extremes), wall = timed(exe, args, repeats)
        bad, code = int(bad), int(code)
        status, reason, failed = "ok", None, None
        if code == NOT_FINITE:
            status, reason, failed = "unstable", f"state not finite at step {bad}", bad
        taken = int(np.asarray(ks)[-1])
        return Trajectory(
            t=np.asarray(ks) * dt, q=np.asarray(qs), p=np.asarray(ps),
            status=status, reason=reason, failed_step=failed,
            wall_time_s=wall, compile_time_s=compile_s, repeats=repeats,
            # element updates in units of a whole-rod force evaluation
            stats={"num_steps": taken, "newton_iterations": None, "jacobian_updates": None,
                   "rhs_evals": taken * float(levels.sum()) / len(levels)},
            extremes=(jax.tree_util.tree_map(lambda x: float(np.asarray(x)), extremes)
                      if fold else None),
        )


def expected_gain(levels: np.ndarray) -> float:
    """Element updates per macro step of a uniform step at the finest level over the
    asynchronous scheme's: ``segments * K / sum_e k_e``."""
    return len(levels) * int(levels.max()) / float(levels.sum())

