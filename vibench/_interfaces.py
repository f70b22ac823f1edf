"""Interfaces of the three kinds of plug-in: models, cases and schemes.

A *model* is the physics (a semi-discrete Lagrangian, non-conservative forces,
energy and momentum maps); a *case* picks a model, its parameters, initial data
and references; a *scheme* advances any model it declares it can run.  Schemes
and cases are matched by declared capabilities, never by probing attributes.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

__all__ = [
    "AbstractCase",
    "AbstractModel",
    "AbstractScheme",
    "BadInput",
    "Parameter",
    "Trajectory",
]


#: up to this many unknowns a KKT solve is dense: faster to compile (inside a vmap over
#: frames or a Runge-Kutta stage) than block LU, and here as fast to run or faster (Tsit5
#: on the 12-node cantilever, 59 unknowns: 1.13 s dense against 1.45 s block LU per 3000
#: steps; on the 12-node fluid ring, 96: 1.60 against 1.93 s per 1000).  Above it block
#: LU runs faster (the 16-node garden hose, 127: 3.1 s against 6.5 s per 2000 steps) for
#: 1.4 s more compiling
DENSE_KKT = 100


class BadInput(ValueError):
    """Input that enters at a boundary (CLI, case parameters) and is not allowed.

    The message says what was wrong and what is allowed; the CLI turns it into
    exit code 2.
    """


def did_you_mean(name: str, options) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``options`` to a mistyped ``name``."""
    import difflib

    close = difflib.get_close_matches(str(name), [str(o) for o in options], n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


@dataclasses.dataclass(frozen=True)
class Parameter:
    """A case parameter: default value, meaning with units, and allowed range."""

    default: float | str
    doc: str
    low: float = -np.inf
    high: float = np.inf
    low_inclusive: bool = True
    integer: bool = False
    #: a named choice instead of a number (e.g. the supports of a pipe)
    choices: tuple[str, ...] | None = None

    def check(self, name: str, value: float | str) -> float | str:
        if self.choices is not None:
            if value not in self.choices:
                raise BadInput(f"parameter {name}={value!r} is not allowed; allowed: "
                               f"{', '.join(self.choices)} ({self.doc})"
                               + did_you_mean(value, self.choices))
            return str(value)
        if isinstance(value, str):
            raise BadInput(f"parameter {name}={value!r} must be a number ({self.doc})")
        ok_low = value >= self.low if self.low_inclusive else value > self.low
        if not (np.isfinite(value) and ok_low and value <= self.high):
            lo = "[" if self.low_inclusive else "("
            raise BadInput(
                f"parameter {name}={value!r} is out of range; allowed: "
                f"{lo}{self.low:g}, {self.high:g}] ({self.doc})"
            )
        if self.integer and value != int(value):
            raise BadInput(f"parameter {name}={value!r} must be an integer ({self.doc})")
        return float(value)


@dataclasses.dataclass
class Trajectory:
    """What a scheme returns: saved frames in (q, p) form plus run statistics.

    ``p`` is the scheme's own momentum (the discrete Legendre transform for the
    variational schemes, ``dL/dv`` for the ODE baselines), so momentum maps are
    measured on what each scheme actually conserves or not.
    """

    t: np.ndarray  # (frames,)
    q: np.ndarray  # (frames, n_coords)
    p: np.ndarray  # (frames, n_dof)
    status: str = "ok"  # ok | unstable | failed
    reason: str | None = None
    failed_step: int | None = None
    wall_time_s: float = float("nan")
    compile_time_s: float = float("nan")
    repeats: int = 1
    stats: dict[str, float] = dataclasses.field(default_factory=dict)
    #: work of the non-conservative forces since t = 0, per frame (open models):
    #: the scheme's own discrete quadrature of the power
    work: np.ndarray | None = None
    #: a scheme that runs its own spatial discretization (a peer code) gives its
    #: own invariants per frame, in the runner's layout: {'energy': (frames,),
    #: 'maps': {'linear': (frames, d), 'angular': (frames, ...)}, 'scale': {same
    #: keys: (frames,)}}; None: the runner evaluates the case's model on (q, p)
    invariants: dict | None = None
    #: extremes over every step, accumulated inside the compiled loop (see
    #: ``vibench._loops.extremes_out``) where the saved frames are not every step:
    #: {'energy': max |E - E(0)|, 'balance': max |E - W - E(0)|, 'volume': max |g|,
    #: 'rotation': ..., 'maps': {'linear': max |P - P(0)|, ...}}, the keys the model
    #: has; None: the frames are every step (or the scheme does not report them)
    extremes: dict | None = None


class AbstractModel(abc.ABC):
    """A mechanical system in generalized coordinates ``q`` (flat vector).

    ``lagrangian(q, v, prm)`` is the semi-discrete (space-discretized)
    Lagrangian; ``force(q, v, prm)`` the generalized non-conservative force
    entering by Lagrange-d'Alembert (zero for closed systems).  ``prm`` is a
    dict of scalars passed as traced arrays, so changing a parameter value does
    not recompile.  Everything else (energy, momenta, accelerations) defaults to
    automatic differentiation of these two; subclasses may override with
    structured versions, which the tests compare with the defaults.

    Configuration manifolds.  ``q`` has ``n_coords`` entries (e.g. unit
    quaternions for rotations), velocities, momenta and forces ``n_dof``
    (the left-trivialized Lie algebra, e.g. body angular velocities).  A
    model on a Lie group overrides ``retract`` (``q exp(x)`` to second
    order: Cayley), ``local`` (its inverse), ``q_rate`` (``dq/dt`` from
    ``v``) and ``coadjoint`` (``ad*_v p``); derivatives "in q" are then taken
    along ``retract(q, eps)`` at ``eps = 0`` (docs/physics.md, sec. 3).  The
    defaults are those of a vector space, where all of this is ``q + x``.
    """

    #: short name used in capability declarations
    kind: ClassVar[str]
    #: True when ``force`` is identically zero
    closed: ClassVar[bool] = True
    #: True when the model has linear and angular momentum maps (no supports)
    free: ClassVar[bool] = False
    #: True when the linear momentum is a linear function of ``(q, v)`` (then
    #: every Runge-Kutta method conserves it); a fluid's momentum depends on
    #: the section it fills, so it is not
    momentum_linear: ClassVar[bool] = True

    @property
    @abc.abstractmethod
    def n_dof(self) -> int: ...

    @property
    def n_coords(self) -> int:
        """Entries of ``q`` (``n_dof`` on a vector space)."""
        return self.n_dof

    #: True on a curved configuration space (``retract`` is not ``q + x``)
    lie: ClassVar[bool] = False
    #: True when ``lagrangian(q, v) = 1/2 v . diag(mass_diagonal(prm)) v - potential(q, prm)``
    #: on a vector space, with no constraints and no force: a variational scheme that
    #: declares ``separable_weights`` then steps it explicitly (``vibench.schemes._variational``)
    separable: ClassVar[bool] = False

    def retract(self, q, x):
        """``q`` moved by the tangent vector ``x`` (``q exp(x)`` to second order)."""
        return q + x

    def displace(self, q, x):
        """``retract`` to first order in ``x``: ``q + q_rate(q, x)``.

        Its derivative at ``x = 0`` is the retraction's, so a left-trivialized
        derivative (``q_gradient``, ``q_jvp``, the discrete Legendre transforms)
        is the same function of ``q`` through either, to every order in ``q``; the
        linear map leaves out the normalization of the Cayley map, whose
        derivatives at zero vanish but still enter the compiled graph (3% of
        an SE(3) tube's step).  Never a motion: a step moves by ``retract``.
        """
        return q + self.q_rate(q, x)

    def local(self, q0, q1):
        """The inverse of ``retract``: ``x`` with ``retract(q0, x) = q1``."""
        return q1 - q0

    def midpoint(self, q0, q1):
        """The configuration half-way from ``q0`` to ``q1`` (geodesic on a Lie group)."""
        return 0.5 * (q0 + q1)

    def q_rate(self, q, v):
        """``dq/dt`` for the velocity ``v`` (ODE baselines)."""
        return v

    def coadjoint(self, v, p):
        """``ad*_v p`` of the left-trivialized Euler-Poincare equations (0: abelian)."""
        import jax.numpy as jnp

        return jnp.zeros_like(p)

    def rotation_drift(self, q):
        """``max | |quaternion| - 1 |`` (models with rotations) or None."""
        return None

    def rotation_coordinates(self) -> np.ndarray:
        """Which entries of ``q`` are rotations (angles, quaternions): a bool mask of
        length ``n_coords``.  The configuration error is reported for them apart from
        the positions and fluid labels (``position_error``, ``rotation_error``)."""
        return np.zeros(self.n_coords, dtype=bool)

    def coordinate_size(self, q):
        """Magnitude of the coordinate behind each tangent direction (its round-off scale)."""
        import jax.numpy as jnp

        return jnp.abs(q)

    def tangent_zeros(self):
        import jax.numpy as jnp

        return jnp.zeros(self.n_dof)

    def q_gradient(self, fn, q):
        """Left-trivialized gradient of the scalar ``fn(q)``: d/d eps fn(retract(q, eps))."""
        import jax

        if not self.lie:
            return jax.grad(fn)(q)
        return jax.grad(lambda e: fn(self.displace(q, e)))(self.tangent_zeros())

    def q_jvp(self, fn, q, x):
        """``(fn(q), d/d eps fn(retract(q, eps x)))``: a derivative along ``x``."""
        import jax

        if not self.lie:
            return jax.jvp(fn, (q,), (x,))
        return jax.jvp(lambda e: fn(self.displace(q, e)), (self.tangent_zeros(),), (x,))

    def static_key(self) -> tuple:
        """What fixes the compiled shapes and code (parameters are traced, not here)."""
        return (type(self).__name__, self.n_dof)

    @abc.abstractmethod
    def lagrangian(self, q, v, prm) -> Any: ...

    def force(self, q, v, prm):
        import jax.numpy as jnp

        return jnp.zeros_like(v)

    def potential_gradient(self, q, prm):
        """``grad potential(q)`` of a separable model (``separable``): automatic by default."""
        import jax

        return jax.grad(self.potential)(q, prm)

    # --- derived quantities (automatic differentiation by default) -------
    def momentum(self, q, v, prm):
        import jax

        return jax.grad(self.lagrangian, argnums=1)(q, v, prm)

    def mass_matrix(self, q, prm):
        import jax

        return jax.hessian(self.lagrangian, argnums=1)(q, self.tangent_zeros(), prm)

    @property
    def constrained(self) -> bool:
        """True when ``constraints`` returns constraints (a static fact of the model)."""
        return False

    def constraints(self, q, prm):
        """Holonomic constraints ``g(q) = 0`` (shape (m,)), or None for an unconstrained model.

        The schemes carry their multipliers: the variational ones in the step
        (SHAKE / RATTLE, Marsden & West 2001 sec. 3.5), the ODE baselines at
        acceleration level only, so that their drift is measured.
        """
        return None

    def blocks(self):
        """The coupling structure, or None (dense linear algebra).

        An integer array ``(nodes, b)``: row ``k`` lists the unknowns that
        belong to node ``k``, coordinates by their index ``< n_dof`` and the
        multiplier of constraint ``j`` as ``n_dof + j``, ``-1`` padding.  The
        claim is that in this ordering the Hessians of the Lagrangian and the
        constraint Jacobian couple neighbouring nodes only (block-tridiagonal);
        ``tests/test_structured.py`` checks it against dense derivatives for
        every model that makes it.
        """
        return None

    def pattern(self, size: int):
        """``BlockPattern`` of ``blocks()`` over ``size`` unknowns (cached), or None."""
        cache = self.__dict__.setdefault("_patterns", {})
        if size not in cache:
            from vibench._structured import BlockPattern

            blocks = self.blocks()
            if blocks is not None:
                blocks = [[i for i in row if 0 <= i < size] for row in blocks]
                blocks = [r for r in blocks if r]
                width = max(len(r) for r in blocks)
                blocks = BlockPattern([r + [-1] * (width - len(r)) for r in blocks], size)
            cache[size] = blocks
        return cache[size]

    def _kkt_solve(self, q, prm, rhs, rhs_g, multipliers: bool = False, mass=None):
        """``[M G^T; G 0] [a; lam] = [rhs; rhs_g]`` for ``a`` (``(a, lam)`` with
        ``multipliers``); ``mass``: ``M`` as a linear map, where the caller has it.

        Block-tridiagonal when the model declares ``blocks()`` and the system
        has more than ``DENSE_KKT`` unknowns.
        """
        import jax
        import jax.numpy as jnp

        m, n = rhs_g.shape[0], self.n_dof
        pattern = self.pattern(n + m)
        if pattern is None or n + m <= DENSE_KKT:
            big_g = jax.jacfwd(lambda e: self.constraints(self.displace(q, e), prm))(
                self.tangent_zeros())
            kkt = jnp.block([[self.mass_matrix(q, prm), big_g.T], [big_g, jnp.zeros((m, m))]])
            x = jnp.linalg.solve(kkt, jnp.concatenate([rhs, rhs_g]))
            return (x[:n], x[n:]) if multipliers else x[:n]
        from vibench._structured import solve_linear

        zero = self.tangent_zeros()
        if mass is None:
            _, mass = jax.linearize(lambda v: self.momentum(q, v, prm), zero)
        _, g_of = jax.linearize(lambda e: self.constraints(self.displace(q, e), prm), zero)
        g_t = jax.linear_transpose(g_of, zero)

        def op(x):
            v, lam = x[:n], x[n:]
            return jnp.concatenate([mass(v) + g_t(lam)[0], g_of(v)])

        x = solve_linear(pattern, op, jnp.concatenate([rhs, rhs_g]))
        return (x[:n], x[n:]) if multipliers else x[:n]

    def velocity(self, q, p, prm):
        """Inverse Legendre transform; exact for Lagrangians quadratic in v.

        With constraints, the velocity tangent to them whose momentum differs
        from ``p`` by a constraint force (the RATTLE projection).
        """
        return self.velocity_and_energy(q, p, prm)[0]

    def velocity_and_energy(self, q, p, prm):
        """``(v, E)``: the velocity of ``(q, p)`` (``velocity``) and the energy there.

        For a Lagrangian ``1/2 v.M v + b.v - U`` (quadratic in v) ``E = 1/2 v.M v +
        U = 1/2 (p - b).v - L(q, 0)``, with ``b`` and ``L(q, 0)`` from the
        linearization the solve for ``v`` is made of; with constraints ``(p - b).v``
        adds ``lam . G v``, zero to the solve's round-off since ``v`` is tangent
        to them.  The same value as ``energy(q, velocity(q, p))`` without a second
        gradient of the Lagrangian: that gradient was a fifth of an SE(3) tube
        step's per-step measures to compile.  A model with its own ``velocity``
        takes ``energy`` at it.
        """
        import jax
        import jax.numpy as jnp

        if type(self).velocity is not AbstractModel.velocity:
            v = self.velocity(q, p, prm)
            return v, self.energy(q, v, prm)
        zero = self.tangent_zeros()
        (l0, b), lin = jax.linearize(
            lambda v: jax.value_and_grad(self.lagrangian, argnums=1)(q, v, prm), zero)
        g = self.constraints(q, prm)
        if g is None:
            v = jnp.linalg.solve(self.mass_matrix(q, prm), p - b)
        else:
            v = self._kkt_solve(q, prm, p - b, jnp.zeros_like(g), mass=lambda x: lin(x)[1])
        return v, 0.5 * jnp.dot(p - b, v) - l0

    def generalized_force(self, q, v, prm):
        """``F(q, v) = M(q) a``, the right-hand side of ``acceleration`` (constraints apart):
        ``dL/dq - (d2L/dv dq) v + ad*_v p + f``."""
        dldq = self.q_gradient(lambda qq: self.lagrangian(qq, v, prm), q)
        p, mixed = self.q_jvp(lambda qq: self.momentum(qq, v, prm), q, v)
        return dldq - mixed + self.coadjoint(v, p) + self.force(q, v, prm)

    def acceleration(self, q, v, prm):
        """Solve the Euler-Lagrange equations M(q) a = dL/dq - (d2L/dv dq) v + ad*_v p + f.

        (The Euler-Poincare form on a Lie group, docs/physics.md, sec. 3: ``dL/dq``
        and ``d/dq`` left-trivialized, ``ad*`` zero on a vector space.)

        With constraints: the index-1 form, ``G a = -(d/dq (G v)) v`` with the
        multipliers eliminated (nothing holds ``g`` or ``G v`` at zero).
        """
        return self.acceleration_and_multipliers(q, v, prm)[0]

    def acceleration_and_multipliers(self, q, v, prm):
        """``(a, lam)``: ``acceleration`` and the constraints' multipliers (None without
        constraints), ``M a + G^T lam = F`` (``generalized_force``)."""
        import jax.numpy as jnp

        rhs = self.generalized_force(q, v, prm)
        if self.constraints(q, prm) is None:
            return jnp.linalg.solve(self.mass_matrix(q, prm), rhs), None
        return self._kkt_solve(q, prm, rhs, -self.constraint_curvature(q, v, prm),
                               multipliers=True)

    def constraint_curvature(self, q, v, prm):
        """``(d/dq (G(q) v)) v``: minus the right-hand side of ``G a`` in the index-1 form."""

        def gdot(qq):
            return self.q_jvp(lambda x: self.constraints(x, prm), qq, v)[1]

        return self.q_jvp(gdot, q, v)[1]

    def energy(self, q, v, prm):
        import jax.numpy as jnp

        return jnp.dot(self.momentum(q, v, prm), v) - self.lagrangian(q, v, prm)

    def power(self, q, v, prm):
        """Power of the non-conservative forces: dE/dt = force . v."""
        import jax.numpy as jnp

        return jnp.dot(self.force(q, v, prm), v)

    def momentum_maps(self, q, p, prm) -> dict[str, Any]:
        """Noether momenta (free models only): {'linear': (d,), 'angular': ()}."""
        raise NotImplementedError(f"{type(self).__name__} has no momentum maps")

    def momentum_scale(self, q, p, prm) -> dict[str, Any]:
        """Scales that make momentum errors relative (same keys as momentum_maps)."""
        raise NotImplementedError


class AbstractCase(abc.ABC):
    """A test problem: a model, its parameters, initial data and references.

    Subclasses are final; parameters (with units and meaning) are declared in
    ``parameters``; ``diagnostics`` lists the metrics that apply to it, and a
    scheme says which cases it runs (``AbstractScheme.supports``).
    """

    name: ClassVar[str]
    description: ClassVar[str]
    parameters: ClassVar[Mapping[str, Parameter]] = {}
    default_nodes: ClassVar[int]
    min_nodes: ClassVar[int] = 2
    max_nodes: ClassVar[int] = 4096
    fixed_nodes: ClassVar[int | None] = None  # a case with a fixed node count
    default_dt: ClassVar[float]
    default_steps: ClassVar[int]
    #: setup of the temporal-order measurement: nodes, t_final, params
    convergence: ClassVar[dict] = {}
    #: a small, soft setup for smoke runs (nodes, params); default: ``convergence``
    smoke: ClassVar[dict | None] = None
    #: conformance checks of this case too slow for the default test session (marked
    #: ``slow``: ``nox -s verify`` runs them)
    slow_checks: ClassVar[frozenset[str]] = frozenset()
    #: conformance checks the default test session runs on each family's representative
    #: only (``AbstractScheme.representative``; every member of a family that declares
    #: none): the other members' are marked ``slow`` too
    representative_checks: ClassVar[frozenset[str]] = frozenset()
    #: which diagnostics apply: subset of {'energy', 'energy_balance', 'momentum', 'volume'}
    diagnostics: ClassVar[frozenset[str]] = frozenset({"energy"})

    def __init__(self, nodes: int | None = None, **params: float):
        nodes = self.default_nodes if nodes is None else nodes
        if self.fixed_nodes is not None and nodes != self.fixed_nodes:
            raise BadInput(f"case {self.name} has exactly {self.fixed_nodes} nodes; got {nodes}")
        if not (self.min_nodes <= nodes <= self.max_nodes):
            raise BadInput(
                f"case {self.name} needs {self.min_nodes} <= nodes <= {self.max_nodes}; got {nodes}"
            )
        unknown = sorted(set(params) - set(self.parameters))
        if unknown:
            allowed = ", ".join(sorted(self.parameters)) or "none"
            raise BadInput(f"case {self.name} has no parameter {unknown[0]!r}; allowed: {allowed}"
                           + did_you_mean(unknown[0], self.parameters))
        self.nodes = int(nodes)
        self.params = {k: p.check(k, params.get(k, p.default))
                       for k, p in self.parameters.items()}
        self.model = self.make_model()

    @abc.abstractmethod
    def make_model(self) -> AbstractModel: ...

    def model_params(self) -> dict[str, float]:
        """The model's traced parameters (default: all case parameters)."""
        return dict(self.params)

    @abc.abstractmethod
    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Initial (q, v) as float64 arrays."""

    def energy_scale(self) -> float | None:
        """The positive energy that energy errors are relative to (None: ``|E(0)|``).

        A case whose energy holds more than its motion (a steady flow, a
        circulation, gravity) returns the kinetic plus elastic energy of its
        initial perturbation with those switched off, relative to its base state
        at rest: positive definite about the base, where ``E(0) - E_base`` (with
        the flow's indefinite gyroscopic and centrifugal terms) can pass through
        zero.
        """
        return None

    def _energy(self, q, v, params: dict[str, float]) -> float:
        """The model's energy at ``(q, v)`` and the given parameters (compiled once)."""
        from vibench._compiled import jitted

        prm = {k: np.float64(x) for k, x in params.items()}
        return float(jitted(self.model, "energy")(q, v, prm))

    def evaluate(self, traj: Trajectory) -> dict[str, Any]:
        """Case-specific columns (keys start with 'case_'); default none."""
        return {}

    def history(self, traj: Trajectory) -> dict[str, np.ndarray]:
        """Case-specific history columns, one value per frame (keys start with 'case_')."""
        return {}


class AbstractScheme(abc.ABC):
    """A time integrator for the models it declares.

    Capabilities are class variables: ``family``, ``temporal_order``,
    ``symplectic``, ``implicit``, ``adaptive``, ``conserves`` (subset of
    {'linear_momentum', 'angular_momentum', 'fluid_momentum',
    'energy_bounded'}), ``model_kinds``, ``peer``, and the cost budgets the
    bench's studies respect (``step_budget(case)``, ``node_budget``).
    """

    name: ClassVar[str]
    description: ClassVar[str]
    #: which family it belongs to ("variational", "runge-kutta", "peer", ...): the
    #: report's verdicts compare the best of each family
    family: ClassVar[str]
    #: the family's first choice: studies that compare families rather than members
    #: (the whirling hose, the changing section) take each family's representatives,
    #: or every member of a family that declares none
    representative: ClassVar[bool] = False
    temporal_order: ClassVar[int]
    symplectic: ClassVar[bool] = False
    implicit: ClassVar[bool] = False
    #: stable at any step on a linear oscillator (the implicit midpoint rule, an
    #: A-stable Runge-Kutta method): its step is set by accuracy, not by the stiffest
    #: frequency (tests/test_registry.py checks it on the stiff rod at six times the
    #: explicit limit); the whirling hose's ladder, past that limit, takes only these
    unconditionally_stable: ClassVar[bool] = False
    adaptive: ClassVar[bool] = False
    conserves: ClassVar[frozenset[str]] = frozenset()
    model_kinds: ClassVar[frozenset[str]]
    #: a peer code: it runs its own spatial discretization of the case (and
    #: reports its own invariants, ``Trajectory.invariants``), so the model's
    #: reference solution is not its solution and its order is measured apart
    peer: ClassVar[bool] = False
    #: the most nodes a bench cell of this scheme runs (None: no cap)
    node_budget: ClassVar[int | None] = None
    #: known deviations from the conformance checks, by check name, with the reason
    #: (``vibench.conformance``); the check then asserts what the reason allows
    known_deviations: ClassVar[Mapping[str, str]] = {}

    def step_budget(self, case: AbstractCase, adaptive: bool = False) -> int | None:
        """The most steps a bench cell of this scheme runs on ``case`` (None: no cap),
        at fixed steps or (``adaptive``) with tolerances.

        An expensive scheme declares it; the studies respect it (a shorter run,
        or the scheme left out of a cell that needs more).
        """
        return None

    def within_budget(self, case: AbstractCase, steps: int | None = None,
                      adaptive: bool = False) -> bool:
        """Whether ``steps`` steps on ``case`` are within the declared budgets."""
        budget = self.step_budget(case, adaptive)
        return ((budget is None or steps is None or steps <= budget)
                and (self.node_budget is None or case.nodes <= self.node_budget))

    def supports(self, case: AbstractCase) -> bool:
        return case.model.kind in self.model_kinds

    def unavailable(self) -> str | None:
        """Why the scheme runs nothing on this machine (a missing optional package, and
        how to install it), or None."""
        return None

    def conserved(self, model: AbstractModel) -> frozenset[str]:
        """What the scheme conserves on this model (default: ``conserves``)."""
        return self.conserves

    @abc.abstractmethod
    def solve(
        self,
        case: AbstractCase,
        dt: float,
        steps: int,
        frames: int = 201,
        rtol: float | None = None,
        atol: float | None = None,
        repeats: int = 1,
        max_steps: int | None = None,
    ) -> Trajectory:
        """``steps`` steps of ``dt`` (or, adaptive, to ``dt * steps`` with ``rtol``/``atol``
        and at most ``max_steps`` steps: beyond them the run is failed, not cut short)."""
