"""Where two variational schemes are one (docs/schemes.md, "How the families relate").

For a separable Lagrangian ``L(q, v) = T(v) - V(q)`` the trapezoidal
(spacetime-vi) and symplectic-Euler discrete Lagrangians differ by
``N(q0, q1) = dt/2 (V(q0) - V(q1))``, a discrete null Lagrangian: the discrete
Euler-Lagrange equations are the same, the Legendre maps differ by
``dt/2 grad V(q0)``.  Symplectic Euler started from the momentum
``p0 - dt/2 dL/dq(q0)`` (with ``p0`` the trapezoidal scheme's) therefore walks
through the trapezoidal scheme's configurations; only round-off tells them
apart.  Where the Lagrangian is not separable (the fluid's gyroscopic term of
the tubes) the two are different schemes, and the same construction gives
configurations that differ at the size of the step's own error.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from vibench import _registry
from vibench._runner import make_case
from vibench.conformance import CHECK_FRAMES, CONSERVATION_DT, CONSERVATION_STEPS, smoke_setup

EPS = float(np.finfo(float).eps)


def _paired_runs(name, nodes, dt, params=None, steps=CONSERVATION_STEPS, frames=CHECK_FRAMES):
    """spacetime-vi from the case's state, symplectic-euler from the shifted momentum
    (by default the conformance suite's conservation runs: its executables, compiled once)."""
    case = make_case(name, nodes, params or {})
    model = case.model
    prm = {k: jnp.asarray(v, jnp.float64) for k, v in case.model_params().items()}
    q0, v0 = (jnp.asarray(a, jnp.float64) for a in case.initial_state())
    p0 = model.momentum(q0, v0, prm)
    dldq = model.q_gradient(lambda q: model.lagrangian(q, v0, prm), q0)
    p_se = p0 - 0.5 * dt * dldq
    v_se = np.asarray(model.velocity(q0, p_se, prm))
    shifted = make_case(name, nodes, params or {})
    shifted.initial_state = lambda: (np.asarray(q0), v_se)
    trap = _registry.scheme("spacetime-vi").solve(case, dt, steps, frames=frames)
    euler = _registry.scheme("symplectic-euler").solve(shifted, dt, steps, frames=frames)
    assert trap.status == euler.status == "ok", (trap.reason, euler.reason)
    size = np.max(np.abs(trap.q))
    return np.max(np.abs(trap.q - euler.q)) / size


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xdist_group(n))
                                  for n in ("free-rod-2d", "free-rod-3d")])
def test_symplectic_euler_is_the_trapezoidal_scheme_on_a_separable_rod(name):
    # the same map up to round-off, accumulated over the steps: four eps per step
    # (the bound of an identity, not of a run), on the conformance suite's
    # conservation runs (the case's own motion on its smoke nodes)
    diff = _paired_runs(name, smoke_setup(name)[0], CONSERVATION_DT)
    assert diff <= 4 * EPS * CONSERVATION_STEPS, diff


@pytest.mark.xdist_group("cantilever-flutter")
def test_symplectic_euler_differs_from_the_trapezoidal_scheme_with_a_fluid():
    # the cantilever: the fluid's gyroscopic term rho Q u gamma . Gamma is not
    # separable, the two discrete Lagrangians do not differ by a null Lagrangian
    nodes, params = smoke_setup("cantilever-flutter")
    diff = _paired_runs("cantilever-flutter", nodes, 1e-3, dict(params), steps=40)
    assert diff >= 1e-8, diff


def _by_newton(name):
    """A variational scheme's class with its explicit step switched off (Newton always),
    under a name of its own (executables are cached by the scheme's class name)."""
    cls = _registry.scheme(name).__class__
    return type(f"{cls.__name__}ByNewton", (cls,), {"separable_weights": None})()


@pytest.mark.parametrize("name,case", [
    pytest.param(s, c, marks=pytest.mark.xdist_group(c))
    for s in ("spacetime-vi", "symplectic-euler", "spacetime-vi4")
    for c in ("free-rod-2d", "graded-rod")])
def test_the_explicit_step_is_the_newton_step_on_a_separable_model(name, case):
    scheme = _registry.scheme(name)
    inst = make_case(case, smoke_setup(case)[0], dict(smoke_setup(case)[1]))
    assert scheme.explicit_on(inst.model)
    # the tubes (a gyroscopic fluid), the constrained tube and the rod in space are not
    for other in ("cantilever-flutter", "collapsible-tube", "free-rod-3d"):
        assert not scheme.explicit_on(make_case(other, smoke_setup(other)[0], {}).model)
    fast = scheme.solve(inst, CONSERVATION_DT, CONSERVATION_STEPS, frames=CHECK_FRAMES)
    slow = _by_newton(name).solve(inst, CONSERVATION_DT, CONSERVATION_STEPS,
                                  frames=CHECK_FRAMES)
    assert fast.status == slow.status == "ok", (fast.reason, slow.reason)
    assert fast.stats["newton_iterations"] == 0 and slow.stats["newton_iterations"] >= 1
    # one map, two ways of evaluating it: round-off per step (the Newton step forms the
    # same update from a linear residual with exact factors), accumulated over the run
    size = np.max(np.abs(slow.q))
    assert np.max(np.abs(fast.q - slow.q)) / size <= 4 * EPS * CONSERVATION_STEPS
    assert np.max(np.abs(fast.p - slow.p)) / np.max(np.abs(slow.p)) <= (
        4 * EPS * CONSERVATION_STEPS)
