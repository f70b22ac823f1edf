"""The public conformance suite: every registered scheme x every case it supports.

A new scheme or case plug-in gets these checks for free: a well-formed row,
no recompilation on a second call, observed temporal order against the
declared one, and each declared conservation property as measured.
"""

import numpy as np
import pytest

from vibench import COLUMNS, _registry
from vibench._compiled import TRACES
from vibench._convergence import error_ladder
from vibench._runner import Cell, make_case, run_cell

EPS = np.finfo(float).eps
SCHEMES = _registry.available("scheme")
CASES = _registry.available("case")
PAIRS = [(s, c) for s in SCHEMES for c in CASES if SCHEMES[s]().supports(make_case(c, None, {}))]

#: known deviations, declared with their reason (as a conformance suite should)
ORDER_EXCEPTIONS = {
    "diffrax-dopri8": "above round-off the observed slope on the rod is 9-10: the error is "
                      "pre-asymptotic (superconvergent on the nearly linear stiff modes) and "
                      "the 8th-order regime lies below double precision; only the lower bound "
                      "is asserted",
}


def _smoke(case):
    cls = CASES[case]
    setup = cls.smoke if cls.smoke is not None else cls.convergence
    nodes, params = setup.get("nodes"), tuple(sorted(setup.get("params", {}).items()))
    return nodes, params


def _pairs(pairs):
    """Each pair's tests on one worker of a parallel run, with its case's other pairs
    (``--dist loadgroup``): a case's reference, invariants and linear theory compile
    once per worker."""
    return [pytest.param(s, c, marks=pytest.mark.xdist_group(c)) for s, c in pairs]


#: frames of the smoke runs: those of the order ladder's runs, so that a case whose
#: smoke setup is its convergence setup compiles once for both
SMOKE_FRAMES = 2


@pytest.mark.parametrize("scheme, case", _pairs(PAIRS))
def test_runs_returns_a_well_formed_row_and_does_not_recompile(scheme, case):
    nodes, params = _smoke(case)
    first, hist = run_cell(Cell(case, scheme, nodes=nodes, dt=1e-3, steps=40, params=params,
                                frames=SMOKE_FRAMES))
    assert list(first)[: len(COLUMNS)] == list(COLUMNS)
    assert all(k in COLUMNS or k.startswith("case_") for k in first)
    assert first["status"] == "ok", first["reason"]
    assert first["wall_time_s"] > 0 and first["compile_time_s"] >= 0
    assert first["temporal_order"] == SCHEMES[scheme].temporal_order
    assert len(hist) >= 2 and "t" in hist
    traces = dict(TRACES)
    second, _ = run_cell(Cell(case, scheme, nodes=nodes, dt=5e-4, steps=80, params=params,
                              frames=SMOKE_FRAMES))
    assert second["status"] == "ok" and second["compile_time_s"] == 0.0
    assert dict(TRACES) == traces, "a second call with another dt and step count recompiled"


#: a peer's trajectory is its own discretization's, not the model's reference
#: (tests/test_peer.py measures its order against its own runs)
ORDER_PAIRS = [(s, c) for s, c in PAIRS if CASES[c].convergence and not SCHEMES[s].peer]


@pytest.mark.parametrize("scheme, case", _pairs(ORDER_PAIRS))
def test_observed_temporal_order_matches_the_declared_order(scheme, case):
    dts, errors, order = error_ladder(case, scheme)
    declared = SCHEMES[scheme].temporal_order
    assert np.isfinite(order), f"no rung in the window: errors {errors}"
    if scheme in ORDER_EXCEPTIONS:
        assert order >= declared - 0.3, ORDER_EXCEPTIONS[scheme]
        pytest.xfail(f"observed {order:.2f} vs {declared}: {ORDER_EXCEPTIONS[scheme]}")
    assert abs(order - declared) <= 0.3, f"observed order {order:.2f}, declared {declared}"


#: pairs with a conservation claim to check (a Runge-Kutta method on a fluid model has none)
MOMENTUM_PAIRS = [(s, c) for s, c in PAIRS if "momentum" in CASES[c].diagnostics
                  and SCHEMES[s]().conserved(make_case(c, None, {}).model)]


@pytest.mark.parametrize("scheme, case", _pairs(MOMENTUM_PAIRS))
def test_declared_conservation_properties_hold(scheme, case):
    conserved = SCHEMES[scheme]().conserved(make_case(case, None, {}).model)
    # a momentum claim alone needs no long run; the energy test compares 1e3 and 1e4 steps
    steps = 1000 if "energy_bounded" in conserved else 200
    row, _ = run_cell(Cell(case, scheme, steps=steps, dt=1e-4, frames=101))
    assert row["status"] == "ok", row["reason"]
    # exact momentum maps: round-off per step, accumulated over the steps
    bound = 10 * EPS * steps
    for prop, col in (("linear_momentum", "momentum_error"),
                      ("angular_momentum", "angular_momentum_error"),
                      ("fluid_momentum", "fluid_momentum_error")):
        if prop in conserved and row.get(col) is not None:
            assert row[col] <= bound, f"{col} = {row[col]:.2e} > {bound:.1e}"
    if "energy_bounded" in conserved:
        # bounded, not drifting.  Ten times longer, a drift grows the error ten
        # times; a symplectic scheme's error is dt^p times the change of its
        # modified energy's correction along the orbit, which on this
        # large-amplitude (multi-mode) motion is explored slowly, at most
        # diffusively: below sqrt(10) (measured: 1.1x trapezoidal, 2.3x midpoint)
        long, _ = run_cell(Cell(case, scheme, steps=10 * steps, dt=1e-4, frames=101))
        assert long["energy_error"] <= np.sqrt(10.0) * row["energy_error"]
        assert abs(long["energy_drift"]) <= long["energy_oscillation"]
