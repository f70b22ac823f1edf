"""Equilibria and linear stability of a semi-discrete model (docs/physics.md, sec. 6).

Linearize ``M(q) a = dL/dq - (d2L/dv dq) v + f`` at an equilibrium ``(q*, 0)``
into the first-order companion form ``d/dt (dq, dv) = A (dq, dv)``; the
eigenvalues of ``A`` give growth rates (real parts) and frequencies.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from vibench._interfaces import AbstractModel
from vibench._jax import compiler_options, jit
from vibench._newton import newton_solve

_COMPILED: dict = {}


def _once(model: AbstractModel, name: str, build):
    """One compiled function per model shape and purpose (parameters are traced)."""
    key = (model.static_key(), name)
    if key not in _COMPILED:
        _COMPILED[key] = jit(build())
    return _COMPILED[key]


def equilibrium(model: AbstractModel, q_guess, prm) -> tuple[np.ndarray, bool]:
    """Newton solve of ``a(q, 0) = 0``: the equilibrium of the discrete model itself."""

    def build():
        def solve(q0, prm):
            def accel(q):
                return model.acceleration(q, jnp.zeros_like(q), prm)

            q, _, ok = newton_solve(accel, q0, tol=1e-15, maxiter=50)
            return q, ok

        return solve

    prm = {k: jnp.asarray(v, jnp.float64) for k, v in prm.items()}
    q, ok = _once(model, "equilibrium", build)(jnp.asarray(q_guess, jnp.float64), prm)
    return np.asarray(q), bool(ok)


def linearization(model: AbstractModel, q_eq, prm) -> np.ndarray:
    """The companion matrix ``A`` (2n x 2n) at ``(q_eq, 0)``, by automatic differentiation."""
    n = model.n_dof

    def build():
        def companion(y0, prm):
            def rhs(y):
                q, v = y[:n], y[n:]
                return jnp.concatenate([v, model.acceleration(q, v, prm)])

            return jax.jacfwd(rhs)(y0)

        return companion

    prm = {k: jnp.asarray(v, jnp.float64) for k, v in prm.items()}
    y0 = jnp.concatenate([jnp.asarray(q_eq, jnp.float64), jnp.zeros(n)])
    return np.asarray(_once(model, "linearization", build)(y0, prm))


class LocalChart(AbstractModel):
    """A model on a Lie group seen in the chart ``q = retract(q_star, x)`` about ``q_star``.

    A vector-space model in ``x`` (the linearization tools need one): the
    velocity is the left-trivialized ``v = dlocal(q(x), q(x + t x_dot))/dt``
    and forces pull back by the transpose of that map, so the chart's
    Euler-Lagrange equations are the group model's, exactly.
    """

    kind = "lagrangian"

    def __init__(self, model: AbstractModel, q_star):
        self.model, self.q_star = model, jnp.asarray(q_star, jnp.float64)
        self.closed, self.free = model.closed, model.free

    @property
    def n_dof(self) -> int:
        return self.model.n_dof

    def static_key(self) -> tuple:
        return ("LocalChart", self.model.static_key())

    def _point(self, x, xdot):
        m = self.model
        q = m.retract(self.q_star, x)
        v = jax.jvp(lambda y: m.local(q, m.retract(self.q_star, y)), (x,), (xdot,))[1]
        return q, v

    def lagrangian(self, x, xdot, prm):
        return self.model.lagrangian(*self._point(x, xdot), prm)

    def force(self, x, xdot, prm):
        q, v = self._point(x, xdot)
        f = self.model.force(q, v, prm)
        _, back = jax.vjp(lambda w: self._point(x, w)[1], xdot)
        return back(f)[0]


def leading_eigenvalue(a: np.ndarray) -> complex:
    """The eigenvalue with the largest real part (ties: larger imaginary part)."""
    ev = np.linalg.eigvals(a)
    return complex(ev[np.lexsort((-ev.imag, -ev.real))[0]])


# --- fluid-conveying tubes: critical flow speed (docs/physics.md, sec. 6) ---

#: the flow-speed scan: step and upper end of the search for the first crossing
U_STEP, U_MAX = 0.25, 30.0
#: a real part counts as growth above this fraction of the largest |eigenvalue|
#: (the eigenvalue solver's round-off on the stiff axial / shear modes)
GROWTH_TOL = 1e-9


_LINEAR: dict = {}


def _linear_matrices(model: AbstractModel):
    """Compiled ``prm -> (q*, M, C, K)`` of ``M dq'' + C dq' + K dq = 0`` at the equilibrium.

    One compiled function per model shape (parameters are traced).
    """
    key = model.static_key()
    if key not in _LINEAR:
        _LINEAR[key] = _build_linear_matrices(model)
    return _LINEAR[key]


#: XLA optimization level of a Lie-group model's linearization (in its chart): it
#: runs a handful of times per model shape, and its third-order derivatives
#: compile in half the time at 0
LINEAR_OPTIONS = {"xla_backend_optimization_level": 0}


def _build_linear_matrices(model: AbstractModel):
    n = model.n_dof

    def matrices(q, prm):
        """Static forces at ``(q, 0)`` and ``M, C, K`` there: one compiled function.

        From second derivatives of the Lagrangian alone: with the forces
        ``F = L_q - (L_vq) v + f``, at ``v = 0`` the term ``(L_vq) v`` contributes
        ``L_vq`` to the velocity Jacobian and nothing to the position one, so
        ``K = -(L_qq + f_q)``, ``C = -(L_qv - L_vq + f_v)`` and ``M = L_vv``
        (linearizing ``F`` itself would differentiate the Lagrangian three times).
        """
        z = jnp.zeros(n)
        (lqq, lqv), (lvq, lvv) = jax.hessian(model.lagrangian, argnums=(0, 1))(q, z, prm)
        f = jax.grad(model.lagrangian, argnums=0)(q, z, prm) + model.force(q, z, prm)
        fq, fv = jax.jacfwd(model.force, argnums=(0, 1))(q, z, prm)
        return f, lvv, -(lqv - lvq + fv), -(lqq + fq)

    compiled = {}

    def run(prm, q_guess, tol=1e-13, maxiter=20):
        """Newton on the static forces (``M a`` at rest: the zeros of ``a(q, 0)``
        without ``M^-1``), reusing the one compiled function for the Jacobian."""
        q = jnp.asarray(q_guess, jnp.float64)
        if "exe" not in compiled:
            # a chart of a Lie-group model: compile-bound (see LINEAR_OPTIONS); a planar
            # model compiles in seconds and runs its Jacobian at up to 512 nodes
            chart = LINEAR_OPTIONS if isinstance(model, LocalChart) else {}
            options = compiler_options() | chart or None
            compiled["exe"] = jax.jit(matrices).lower(q, prm).compile(compiler_options=options)
        exe = compiled["exe"]
        ok = False
        for _ in range(maxiter):
            f, m, c, k = exe(q, prm)
            # d(forces)/dq = -K; numpy's solve (jnp's would compile once per shape)
            dq = jnp.asarray(np.linalg.solve(np.asarray(k), np.asarray(f)))
            q = q + dq
            if float(jnp.max(jnp.abs(dq))) <= tol * (1.0 + float(jnp.max(jnp.abs(q)))):
                ok = True
                break
        f, m, c, k = exe(q, prm)
        return q, m, c, k, ok

    return run


#: a mode is neutral where its real part is below this fraction of its |eigenvalue|
#: (the eigenvalue solver's round-off, relative to the mode's own size)
NEUTRAL_TOL = 1e-9


def leading_index(ev: np.ndarray) -> int:
    """The index of the leading eigenvalue: the largest real part among the modes that
    are not neutral, or among all where every mode is (a conservative system below its
    boundary).  A neutral mode the flow does not touch (an extensible tube's axial
    modes under the outflow law, a 3-D tube's torsion) would otherwise stand, at round-
    off, for a damped flutter mode below the boundary."""
    live = np.abs(ev.real) > NEUTRAL_TOL * np.abs(ev)
    pool = np.nonzero(live)[0] if live.any() else np.arange(ev.size)
    return int(pool[np.argmax(ev.real[pool])])


#: how many slow modes a refined crossing is looked for among: the bending modes of both
#: planes of a 3-D tube up to the fifth or sixth, far below the shear-rotation modes
SLOW_MODES = 12
#: Arnoldi basis size of ``FlowSpectrum.slow`` for ``k`` eigenvalues: ten more than
#: ARPACK's default ``2 k + 1`` (the cantilever at 129 nodes, 28 eigenvalues: 0.74 s per
#: solve by the default, restarting about 490 times, 0.042 s with this, the same
#: eigenvalues)
def ARNOLDI_NCV(k: int) -> int:  # noqa: N802
    return 2 * k + 10


#: the shift of ``FlowSpectrum.slow``: on the negative real axis, away from a divergence
#: (an eigenvalue through 0) and from the slow modes' frequencies
SLOW_SHIFT = -0.5


class NotExactInFlow(RuntimeError):
    """The equilibrium depends on the flow speed (a section that narrows under the flow's
    axial load): ``FlowSpectrum``'s exact dependence on ``u`` does not hold."""


class FlowSpectrum:
    """Eigenvalues of a tube's linearization as a function of the flow speed ``u``.

    The flow enters the tube model only through ``sqrt(beta) u`` and ``u^2``
    and the straight tube is an equilibrium at every ``u``, so the
    linearization is exactly ``M dq'' + u C1 dq' + (K0 + u^2 K2) dq = 0``:
    two linearizations (``u = 0`` and ``u = 1``) give every ``u`` by one
    eigenvalue solve (tests compare with a direct linearization).
    """

    def __init__(self, model: AbstractModel, prm: dict, q_guess, equilibrium_moves=False):
        """``equilibrium_moves``: the equilibrium is not ``q_guess`` (a hanging tube
        stretches under its weight), but it must not depend on ``u``."""
        run = _linear_matrices(model)
        guess = jnp.asarray(q_guess, jnp.float64)
        out, where = [], []
        for u in (0.0, 1.0):
            p = {k: jnp.asarray(v, jnp.float64) for k, v in prm.items()}
            p["u"] = jnp.asarray(u, jnp.float64)
            q, m, c, k, ok = run(p, guess)
            if equilibrium_moves:
                deviation = float(jnp.max(jnp.abs(q - where[0]))) if where else 0.0
            else:
                deviation = float(jnp.max(jnp.abs(q - guess)))
            if not bool(ok) or deviation > 1e-9:
                what = "the equilibrium moves with u" if equilibrium_moves else (
                    "straight tube is not an equilibrium")
                raise NotExactInFlow(f"{what} at u={u} (deviation {deviation:.2e}): the "
                                     "linearization is not M, u C1, K0 + u^2 K2")
            where.append(q)
            out.append((np.asarray(m), np.asarray(c), np.asarray(k)))
        (m0, _, k0), (_, c1, k1) = out
        self._set(np.asarray(where[0]), m0, c1, k0, k1 - k0)

    def _set(self, q_eq, m0, c1, k0, k2):
        self.q_eq, self.m0 = np.asarray(q_eq), np.asarray(m0)
        self.minv = np.linalg.inv(self.m0)
        self.c1, self.k0, self.k2 = np.asarray(c1), np.asarray(k0), np.asarray(k2)
        self.n = self.m0.shape[0]
        self._critical: dict = {}

    def arrays(self) -> dict[str, np.ndarray]:
        """What the spectrum is made of: ``FlowSpectrum.from_arrays`` rebuilds it."""
        return {"q_eq": self.q_eq, "m0": self.m0, "c1": self.c1, "k0": self.k0, "k2": self.k2}

    @classmethod
    def from_arrays(cls, arrays: dict) -> FlowSpectrum:
        out = cls.__new__(cls)
        out._set(*(arrays[k] for k in ("q_eq", "m0", "c1", "k0", "k2")))
        return out

    @classmethod
    def of_case(cls, case, key, build) -> FlowSpectrum:
        """``build()`` for ``case``, kept on disk by the code of the case and its model and
        by ``key`` (``vibench._runner.stored_arrays``): every process that runs the case
        (test workers, bench workers, a second run) linearizes it once between them."""
        import json

        from vibench._provenance import code_version
        from vibench._runner import stored_arrays

        code = code_version(type(case), type(case.model))
        arrays = stored_arrays("spectra", code, [case.name, json.dumps(key, default=repr)],
                               lambda: build().arrays())
        return cls.from_arrays(arrays)

    def companion(self, u: float) -> np.ndarray:
        """``A(u)`` of ``d/dt (dq, dv) = A (dq, dv)``."""
        n = self.n
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = -self.minv @ (self.k0 + u**2 * self.k2)
        a[n:, n:] = -self.minv @ (u * self.c1)
        return a

    def eigenvalues(self, u: float) -> np.ndarray:
        return np.linalg.eigvals(self.companion(u))

    def growth(self, u: float) -> tuple[float, complex]:
        """Largest real part beyond round-off (0 if none) and its eigenvalue."""
        ev = self.eigenvalues(u)
        lead = ev[np.argmax(ev.real)]
        tol = GROWTH_TOL * np.max(np.abs(ev))
        return (float(lead.real) if lead.real > tol else 0.0), complex(lead)

    def leading(self, u: float, modes: int = 6) -> complex:
        """Leading eigenvalue among the ``modes`` slowest modes (smallest |lambda|).

        What a smooth initial deflection excites and a run's growth rate is
        compared with; the fast axial and shear modes are left out, and so are
        neutral modes that the flow leaves alone (``leading_index``).
        """
        ev = self.eigenvalues(u)
        slow = ev[np.argsort(np.abs(ev))[: 2 * modes]]
        return complex(slow[leading_index(slow)])

    def conservative(self) -> bool:
        """The flow term ``u C1`` has no symmetric part (zero, or gyroscopic)."""
        c1 = self.c1
        return bool(np.max(np.abs(c1 + c1.T)) <= 1e-12 * max(np.max(np.abs(c1)), 1e-300))

    def slow(self, u: float, modes: int = 6) -> np.ndarray:
        """The ``2 modes`` eigenvalues nearest zero, by shift-invert Arnoldi.

        The same set that ``leading`` chooses from, an order of magnitude faster than
        every eigenvalue at 64 nodes and more.  The shift is ``SLOW_SHIFT``, not 0:
        at a divergence an eigenvalue passes through 0, ``A(u)`` turns singular, and
        shift-invert about 0 loses the other eigenvalues' accuracy; two more are
        asked for so that the nearest to 0 are among them.  Falls back to the full
        solve where Arnoldi does not converge.
        """
        import scipy.sparse.linalg as sla

        k = 2 * modes
        if 2 * self.n <= k + 4:
            ev = self.eigenvalues(u)
            return ev[np.argsort(np.abs(ev))[:k]]
        try:
            # a fixed start vector: the same eigenvalues to the last bit on every call
            ev = sla.eigs(self.companion(u), k=k + 2, sigma=SLOW_SHIFT, which="LM",
                          v0=np.ones(2 * self.n), return_eigenvectors=False, tol=0.0,
                          ncv=min(2 * self.n - 1, ARNOLDI_NCV(k + 2)))
        except (RuntimeError, ValueError, sla.ArpackError):
            ev = self.eigenvalues(u)
        return ev[np.argsort(np.abs(ev))[:k]]

    def summary(self, u: float, count: int = 3) -> dict:
        """What ``vibench stability`` prints: critical speed, kind, frequencies, growth at u."""
        u_c, w_c, kind = self.critical()
        return {"u_critical": u_c, "omega_critical": w_c, "kind": kind,
                "frequencies": self.frequencies(u, count),
                "growth_rate": float(self.leading(u).real), "u": u}

    def frequencies(self, u: float, count: int = 3) -> list[float]:
        ev = self.eigenvalues(u)
        tol = GROWTH_TOL * np.max(np.abs(ev))
        return [float(w) for w in np.sort(ev.imag[ev.imag > tol])[:count]]

    def critical(self, u_step: float = U_STEP, u_max: float = U_MAX, rel: float = 1e-7):
        """First flow speed at which an eigenvalue's real part turns positive.

        A scan by ``u_step`` brackets the first crossing; bisection narrows it
        to ``rel``.  A damped system crosses transversally; an undamped one
        (``beta = 0``, Beck's column) has purely imaginary eigenvalues until
        two coalesce and split, so the same test ("a real part beyond
        round-off") finds the coalescence point.  Returns ``(u, omega, kind)``
        or ``(None, None, None)`` if stable up to ``u_max``.  Kept per arguments:
        every run of a case asks for it.
        """
        key = (u_step, u_max, rel)
        if key not in self._critical:
            self._critical[key] = self._find_critical(u_step, u_max, rel)
        return self._critical[key]

    def _find_critical(self, u_step, u_max, rel):
        lo = 0.0
        u = u_step
        while u <= u_max + 1e-12:
            if self.growth(u)[0] > 0:
                break
            lo, u = u, u + u_step
        else:
            return None, None, None
        hi = u
        while hi - lo > rel * hi:
            mid = 0.5 * (lo + hi)
            if self.growth(mid)[0] > 0:
                hi = mid
            else:
                lo = mid
        ev = self.eigenvalues(hi)
        lead, scale = ev[np.argmax(ev.real)], np.max(np.abs(ev))
        kind = "divergence" if abs(lead.imag) <= 1e-6 * scale else "flutter"
        return hi, (0.0 if kind == "divergence" else abs(lead.imag)), kind


# --- the limit in nodes and in the regularization (Richardson) ---------------

#: a refined critical speed is found to this relative tolerance
REFINE_REL = 1e-11
#: relative accuracy of an eigenvalue-derived rung value: its noise in ``richardson``
EIG_NOISE = 1e-10
#: a conservative crossing counts where a slow real part exceeds this fraction of its
#: eigenvalue's size (round-off on a gyroscopic pipe: up to about 1e-6 of it at the
#: stiffest rung of the ladder)
CONSERVATIVE_TOL = 1e-5
#: the default node ladder of ``vibench stability --extrapolate``: doubling the
#: elements (``h = 1 / (nodes - 1)``), planar cases
NODE_LADDER = (17, 33, 65, 129)
#: the regularization ladder: ``EA, GA`` times and ``rhoI`` divided by each factor
#: (toward the inextensible, shear-rigid Euler-Bernoulli limit; compliance ``1 / f``)
STIFFNESS_LADDER = (1.0, 4.0, 16.0, 64.0)
#: the bench's regularization ladder (study ``verification``): three stiffnesses, so
#: the stiffness limit's error estimate is the size of its correction; the fourth
#: rung of ``STIFFNESS_LADDER`` costs a quarter of the study, which the bench's
#: 15-minute budget does not hold
BENCH_STIFFNESS = (1.0, 4.0, 16.0)
#: the case parameters a stiffness factor scales (multiplied; ``rhoI`` divided)
REGULARIZATION = {"EA": 1, "GA": 1, "rhoI": -1}


def node_ladder(finest: int, rungs: int = 4) -> list[int]:
    """``rungs`` node counts halving the elements down from ``finest`` (``129``: 17, 33,
    65, 129); ``finest - 1`` must divide by ``2^(rungs - 1)``."""
    step = 2 ** (rungs - 1)
    if finest < 1 + step or (finest - 1) % step:
        raise ValueError(f"a ladder of {rungs} node counts halving down from {finest} needs "
                         f"{finest} - 1 divisible by {step} (for example {8 * step + 1})")
    return [(finest - 1) // 2**k + 1 for k in range(rungs - 1, -1, -1)]


def refine_critical(fs: FlowSpectrum, guess: float | None, u_max: float = U_MAX,
                    rel: float = REFINE_REL) -> tuple[float | None, float | None, str | None]:
    """The first crossing of the slow modes near ``guess`` (a coarser rung's), to ``rel``;
    with no guess, the first one above 0 (a scan by ``U_STEP``).

    The slow modes' crossing, not the full spectrum's: on a soft or coarse tube a
    shear-rotation mode (thousands of rad/s) can cross first (``garden-hose-3d`` at
    beta = 0.5, gravity 100, 17 nodes: at u = 13.9, before the slow flutter at 14.7),
    an artefact of the regularization that the extrapolation toward the
    inextensible limit removes; the classical boundary is the slow modes'.

    On the slow modes (``FlowSpectrum.slow``: the crossing mode is one of them, the
    fast axial and shear modes stay damped or neutral).  The bracket widens from
    ``guess (1 -+ 2%)`` until it holds the crossing and the lower end is stable (no
    crossing is looked for below it: a node ladder moves the boundary by far less).
    A damped crossing (a flow term with a symmetric part: the leading real part
    negative below it) is refined by Brent's method on that real part, which is
    smooth there; a conservative one (Beck's column, divergence of a supported
    pipe: real parts zero to round-off below) by bisection on growth beyond
    ``CONSERVATIVE_TOL`` of the slow modes' size, a threshold that moves a
    square-root crossing ``lambda ~ c sqrt(u - u_c)`` only by its square
    (``(tol / c)^2``: below 1e-8 relative for ``c >= 1`` at the slow sizes here).
    """
    # a flow term without a symmetric part (none, or gyroscopic): the spectrum is
    # symmetric under lambda -> -lambda, real parts are zero to round-off until the
    # crossing and grow as a square root beyond it
    conservative = fs.conservative()

    def growth(u):  # the slow modes' largest real part beyond their round-off
        ev = fs.slow(u, SLOW_MODES)
        if conservative:  # each eigenvalue against its own size
            grow = ev.real - CONSERVATIVE_TOL * np.abs(ev)
            lead = ev[np.argmax(grow)]
            return (float(lead.real) if grow.max() > 0 else 0.0), lead
        lead = ev[np.argmax(ev.real)]
        return (float(lead.real) if lead.real > GROWTH_TOL * np.max(np.abs(ev)) else 0.0), lead

    if guess is None:  # scan from rest for the first crossing
        lo, hi = 0.0, U_STEP
        while growth(hi)[0] == 0:
            lo, hi = hi, hi + U_STEP
            if hi > u_max:
                return None, None, None
        lo = max(lo, 1e-6)
    else:
        lo, hi = guess * 0.98, guess * 1.02
    while growth(lo)[0] > 0 and lo > 1e-6:
        lo *= 0.9
    while growth(hi)[0] == 0:
        hi *= 1.1
        if hi > u_max:
            return None, None, None
    if not conservative:
        # the real part of the mode that grows at hi, followed to lo as the slow
        # eigenvalue nearest it (a neutral mode the flow leaves alone, as a 3-D tube's
        # torsion, has real part 0 to round-off and must not stand in for it)
        target = growth(hi)[1]

        def mode(u):
            ev = fs.slow(u, SLOW_MODES)
            return ev[np.argmin(np.abs(ev - target))]

        if mode(lo).real < 0 < mode(hi).real:
            from scipy.optimize import brentq

            u_c = float(brentq(lambda u: mode(u).real, lo, hi, xtol=1e-14,
                               rtol=max(rel, 4 * np.finfo(float).eps)))
            return u_c, abs(mode(u_c).imag), "flutter"
    if abs(growth(hi)[1].imag) <= 1e-6 * abs(growth(hi)[1]):
        # a divergence: the slowest pair +-i omega meets at 0 and turns real, so the
        # square of the eigenvalue nearest 0 (-omega^2, then lambda^2) crosses zero
        # smoothly; Brent's method on it
        def square(u):
            ev = fs.slow(u, SLOW_MODES)
            return float((ev[np.argmin(np.abs(ev))] ** 2).real)

        if square(lo) < 0 < square(hi):
            from scipy.optimize import brentq

            u_c = float(brentq(square, lo, hi, xtol=1e-14,
                               rtol=max(rel, 4 * np.finfo(float).eps)))
            return u_c, 0.0, "divergence"
    elif conservative:
        # a coalescence (Beck's column): two pairs +-i omega_1, +-i omega_2 meet and split
        # into +-a +-i b.  With mu = lambda^2 of the upper half plane's eigenvalues, the
        # pair's discriminant (mu_1 - mu_2)^2 is real, positive below ((omega_2^2 -
        # omega_1^2)^2), negative above ((2 i Im mu)^2), smooth through the crossing and
        # well conditioned there (the eigenvalues of a perturbed Jordan block are not,
        # their discriminant is): Brent's method on it
        target = growth(hi)[1] ** 2

        def discriminant(u):
            ev = fs.slow(u, SLOW_MODES)
            mu = ev[ev.imag > 0] ** 2
            near = mu[np.argsort(np.abs(mu - target))[:2]]
            return float(((near[0] - near[1]) ** 2).real)

        if discriminant(lo) > 0 > discriminant(hi):
            from scipy.optimize import brentq

            u_c = float(brentq(discriminant, lo, hi, xtol=1e-14,
                               rtol=max(rel, 4 * np.finfo(float).eps)))
            ev = fs.slow(u_c, SLOW_MODES)
            mu = ev[ev.imag > 0] ** 2
            near = mu[np.argsort(np.abs(mu - target))[:2]]
            return u_c, float(np.sqrt(-np.mean(near).real)), "flutter"
    while hi - lo > rel * hi:
        mid = 0.5 * (lo + hi)
        if growth(mid)[0] > 0:
            hi = mid
        else:
            lo = mid
    lead = growth(hi)[1]
    kind = "divergence" if abs(lead.imag) <= 1e-6 * abs(lead) else "flutter"
    return hi, (0.0 if kind == "divergence" else abs(lead.imag)), kind


def stability_ladder(case_name: str, params: dict, nodes=NODE_LADDER,
                     stiffness=STIFFNESS_LADDER, count: int = 3, progress=None) -> dict:
    """The case's linear theory over a node ladder and a regularization ladder, and
    its limit by Richardson (``vibench._extrapolate``): in the compliance ``1 / factor``
    first, at each node count (the differences between stiffnesses at one node count
    are free of the discretization error, which the node counts share), then the
    stiffness limits in the node spacing ``1 / (nodes - 1)``.

    Returns the ladder (one entry per rung) and, per quantity (``u_critical``,
    ``omega_critical``, ``frequency_1..count`` at the case's ``u``), the limit with its
    error estimate: the node extrapolation's plus the largest of the stiffness
    extrapolations' (each is an error of an input to the next).  A case without the
    Cosserat regularization's parameters takes the node ladder only.
    """
    import time

    from vibench._runner import make_case

    nodes = sorted(int(n) for n in nodes)
    base = make_case(case_name, nodes[0], params)
    has_reg = all(k in base.parameters for k in REGULARIZATION)
    factors = sorted(float(f) for f in stiffness) if has_reg else [1.0]
    if len(nodes) < 3 or len(set(nodes)) != len(nodes):
        raise ValueError(f"a node ladder needs three distinct node counts or more; got {nodes}")
    rungs, guesses = [], {}
    for f in factors:
        scaled = dict(params)
        if has_reg:
            for k, sign in REGULARIZATION.items():
                scaled[k] = base.params[k] * f**sign
        for n in nodes:
            start = time.perf_counter()
            case = make_case(case_name, n, scaled)
            fs = case.spectrum
            u = case.params["u"]
            guess = guesses.get(f, guesses.get("any"))
            u_c, w_c, kind = refine_critical(fs, guess)
            if u_c is not None:
                guesses[f] = guesses["any"] = u_c
            ev = fs.slow(u, max(6, count))  # the slow modes: no full eigenvalue solve
            freqs = np.sort(ev.imag[ev.imag > GROWTH_TOL * np.max(np.abs(ev))])[:count]
            rung = {"nodes": n, "factor": f, "u_critical": u_c, "omega_critical": w_c,
                    "kind": kind, "time_s": time.perf_counter() - start,
                    **{k: case.params[k] for k in REGULARIZATION if has_reg},
                    **{f"frequency_{i + 1}": float(w) for i, w in enumerate(freqs)}}
            rungs.append(rung)
            if progress is not None:
                progress(rung)
    quantities = ["u_critical", "omega_critical", *(f"frequency_{i + 1}" for i in range(count))]
    out = {qty: _limit(rungs, qty, nodes, factors) for qty in quantities}
    return {"case": case_name, "params": params, "nodes": nodes, "stiffness": factors,
            "ladder": rungs, "extrapolated": out}


def _limit(rungs: list[dict], qty: str, nodes: list[int], factors: list[float]) -> dict | None:
    """One quantity's limit: stiffness first at each node count, then nodes."""
    from vibench._extrapolate import Extrapolated, richardson

    table = {(r["nodes"], r["factor"]): r.get(qty) for r in rungs}
    if any(v is None for v in table.values()):
        return None
    per_nodes = []
    for n in nodes:
        vals = [table[n, f] for f in factors]
        if len(factors) >= 3:
            noise = EIG_NOISE * max(abs(v) for v in vals)
            per_nodes.append(richardson([1.0 / f for f in factors], vals, noise))
        else:  # no stiffness ladder: the value at the (one) stiffness
            per_nodes.append(Extrapolated(vals[-1], 0.0, None, True, vals[-1]))
    stiff_error = max(e.error for e in per_nodes) if len(factors) >= 3 else 0.0
    limit = richardson([1.0 / (n - 1) for n in nodes], [e.value for e in per_nodes],
                       EIG_NOISE * abs(per_nodes[-1].value) + stiff_error)
    return {"value": limit.value, "error": limit.error + stiff_error,
            "order_nodes": limit.order,
            "order_stiffness": per_nodes[-1].order if len(factors) >= 3 else None,
            "asymptotic": limit.asymptotic and (len(factors) < 3 or all(
                e.asymptotic for e in per_nodes)),
            "finest": table[nodes[-1], factors[-1]],
            "stiffness_limits": [{"nodes": n, **e.as_dict()} for n, e in
                                 zip(nodes, per_nodes, strict=True)]}
