"""The conformance suite, public: the checks every registered scheme passes on every case.

A scheme's own CI runs them the way scikit-learn's ``parametrize_with_checks``
runs an estimator's::

    from vibench.conformance import parametrize_with_checks

    @parametrize_with_checks(schemes=["my-scheme"])
    def test_vibench_conformance(check):
        check()

or, outside pytest, ``check_scheme("my-scheme")``, which runs them all and
raises on the first failure.  The checks, per pair of a scheme and a case it
supports:

- ``row``: a well-formed row on the case's smoke setup, and no recompilation
  on a second call with another dt and step count;
- ``temporal_order``: the observed order (least-squares slope over the finest
  rungs of a dt ladder against a Dopri8 reference) within 0.3 of the declared
  ``temporal_order``, on cases that declare a ``convergence`` setup (peers,
  which run their own spatial discretization, are left out);
- ``conservation``: each conservation property the scheme declares for the
  model (``conserved(model)``), on the case's own motion at the smoke nodes
  (the row check's executable): exact momentum maps to ``10 eps`` per step,
  and a bounded, non-drifting energy (no secular change over ten times the
  horizon, see ``check_conservation``).

A deviation known to the scheme is declared on it, with its reason
(``AbstractScheme.known_deviations``, keyed by check name); the check then
asserts what the reason allows and ends in ``KnownDeviation`` (an expected
failure under pytest) instead of passing.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable

import numpy as np

__all__ = ["CHECKS", "Check", "KnownDeviation", "check_scheme", "checks",
           "parametrize_with_checks"]

EPS = float(np.finfo(float).eps)
#: frames of every check's runs (smoke, order ladder, conservation): on the smoke nodes a
#: scheme compiles one executable per case for all three, and the quick grid's SE(3)
#: cells take the same executables
CHECK_FRAMES = 101
#: the conservation runs: the case's own motion and parameters on its smoke nodes, at a
#: step inside every smoke setup's explicit limits; the energy check compares
#: ``CONSERVATION_STEPS`` steps (t = 2, seven periods of free-rod-2d's lowest bending
#: mode) with ten times as many
CONSERVATION_DT, CONSERVATION_STEPS = 1e-3, 2000
ORDER_TOLERANCE = 0.3


class KnownDeviation(Exception):
    """A check that the scheme declares it does not fully pass (the reason is the message)."""


@dataclasses.dataclass(frozen=True)
class Check:
    name: str
    scheme: str
    case: str
    run: Callable[[str, str], None] = dataclasses.field(repr=False, compare=False)

    @property
    def id(self) -> str:
        return f"{self.name}[{self.scheme}-{self.case}]"

    def __call__(self) -> None:
        self.run(self.scheme, self.case)


def smoke_setup(case: str):
    from vibench import _registry

    cls = _registry.case_class(case)
    setup = cls.smoke if cls.smoke is not None else cls.convergence
    return setup.get("nodes"), tuple(sorted(setup.get("params", {}).items()))


def check_row(scheme: str, case: str) -> None:
    """A well-formed ok row, and a second call with another dt and steps does not recompile."""
    from vibench import COLUMNS, _registry
    from vibench._compiled import TRACES
    from vibench._runner import Cell, run_cell

    nodes, params = smoke_setup(case)
    first, hist = run_cell(Cell(case, scheme, nodes=nodes, dt=1e-3, steps=40, params=params,
                                frames=CHECK_FRAMES))
    assert list(first)[: len(COLUMNS)] == list(COLUMNS)
    assert all(k in COLUMNS or k.startswith("case_") for k in first)
    assert first["status"] == "ok", first["reason"]
    assert first["wall_time_s"] > 0 and first["compile_time_s"] >= 0
    assert first["temporal_order"] == _registry.get("scheme", scheme).temporal_order
    assert len(hist) >= 2 and "t" in hist
    traces = dict(TRACES)
    second, _ = run_cell(Cell(case, scheme, nodes=nodes, dt=5e-4, steps=80, params=params,
                              frames=CHECK_FRAMES))
    assert second["status"] == "ok" and second["compile_time_s"] == 0.0
    assert dict(TRACES) == traces, "a second call with another dt and step count recompiled"


def check_temporal_order(scheme: str, case: str) -> None:
    from vibench import _registry
    from vibench._convergence import error_ladder

    cls = _registry.get("scheme", scheme)
    dts, errors, order = error_ladder(case, scheme, frames=CHECK_FRAMES)
    assert np.isfinite(order), f"no rung in the window: errors {errors}"
    declared = cls.temporal_order
    reason = cls.known_deviations.get("temporal_order")
    if reason is not None:
        assert order >= declared - ORDER_TOLERANCE, reason
        raise KnownDeviation(f"observed {order:.2f} vs {declared}: {reason}")
    assert abs(order - declared) <= ORDER_TOLERANCE, (
        f"observed order {order:.2f}, declared {declared}")


def check_conservation(scheme: str, case: str) -> None:
    from vibench import _registry
    from vibench._runner import Cell, make_case, run_cell

    conserved = _registry.scheme(scheme).conserved(make_case(case, None, {}).model)
    nodes, _ = smoke_setup(case)
    # a momentum claim alone needs no long run
    steps = CONSERVATION_STEPS if "energy_bounded" in conserved else 200
    row, _ = run_cell(Cell(case, scheme, nodes=nodes, steps=steps, dt=CONSERVATION_DT,
                           frames=CHECK_FRAMES))
    assert row["status"] == "ok", row["reason"]
    # exact momentum maps: round-off per step, accumulated over the steps
    bound = 10 * EPS * steps
    for prop, col in (("linear_momentum", "momentum_error"),
                      ("angular_momentum", "angular_momentum_error"),
                      ("fluid_momentum", "fluid_momentum_error")):
        if prop in conserved and row.get(col) is not None:
            assert row[col] <= bound, f"{col} = {row[col]:.2e} > {bound:.1e}"
    if "energy_bounded" in conserved:
        # bounded, not drifting: a symplectic scheme's energy error has no secular
        # term (it is dt^p times the change of its modified energy's correction
        # along the orbit), so over ten times the horizon the least-squares trend is
        # below the error already seen in the first and below the oscillation about
        # it.  A drifting scheme's trend grows with the horizon and fails both.  The
        # maximum itself may still grow as a multi-mode motion explores its torus.
        long, _ = run_cell(Cell(case, scheme, nodes=nodes, steps=10 * steps,
                                dt=CONSERVATION_DT, frames=CHECK_FRAMES))
        assert long["status"] == "ok", long["reason"]
        trend = abs(long["energy_drift"])
        assert trend <= row["energy_error"], (
            f"energy trend {trend:.2e} over {10 * steps} steps > error {row['energy_error']:.2e}"
            f" over {steps}")
        assert trend <= long["energy_oscillation"], (
            f"energy trend {trend:.2e} > oscillation {long['energy_oscillation']:.2e}")


#: the checks by name, in the order they run
CHECKS: dict[str, Callable[[str, str], None]] = {
    "row": check_row, "temporal_order": check_temporal_order,
    "conservation": check_conservation,
}


def _applies(name: str, scheme, case_cls, model) -> bool:
    if name == "temporal_order":
        return bool(case_cls.convergence) and not scheme.peer
    if name == "conservation":
        return "momentum" in case_cls.diagnostics and bool(scheme.conserved(model))
    return True


def checks(schemes: Iterable[str] | None = None, cases: Iterable[str] | None = None,
           names: Iterable[str] | None = None) -> list[Check]:
    """Every check of every (scheme, case) pair the scheme supports, grouped by case."""
    from vibench import _registry
    from vibench._runner import make_case

    scheme_cls = _registry.available("scheme")
    case_cls = _registry.available("case")
    schemes = sorted(scheme_cls) if schemes is None else list(schemes)
    cases = sorted(case_cls) if cases is None else list(cases)
    wanted = list(CHECKS) if names is None else list(names)
    out = []
    for name in wanted:
        for c in cases:
            inst = make_case(c, None, {})
            for s in schemes:
                scheme = _registry.scheme(s)
                if scheme.supports(inst) and _applies(name, scheme, case_cls[c], inst.model):
                    out.append(Check(name, s, c, CHECKS[name]))
    return out


def parametrize_with_checks(schemes: Iterable[str] | None = None,
                            cases: Iterable[str] | None = None,
                            names: Iterable[str] | None = None):
    """A pytest ``parametrize`` mark over ``checks(...)``: the test receives one ``check``.

    A check that ends in ``KnownDeviation`` becomes an expected failure, one a case
    declares slow (``AbstractCase.slow_checks``, or ``representative_checks`` for a
    scheme that is not its family's representative) is marked ``slow``; each
    case's checks share an xdist group (``--dist loadgroup``), so a case's
    reference, invariants and linear theory compile once per worker, and the
    other tests of a case (marked with its group) reuse its schemes' executables.
    (One group per scheme and case measured no faster: those tests then compiled
    their executables beside the conformance checks' on the other worker.)
    """
    import pytest

    from vibench import _registry

    found = checks(schemes, cases, names)
    first = _first_choices(found)

    def marks(c: Check) -> list:
        case = _registry.case_class(c.case)
        slow = c.name in case.slow_checks or (
            c.name in case.representative_checks and c.scheme not in first[c.case])
        return [pytest.mark.xdist_group(c.case), *([pytest.mark.slow] if slow else [])]

    params = [pytest.param(_xfailing(c), id=c.id, marks=marks(c)) for c in found]
    return pytest.mark.parametrize("check", params)


def _first_choices(found: list[Check]) -> dict[str, set[str]]:
    """Per case, each family's representatives among the schemes checked on it
    (``Plan.representatives`` over those schemes)."""
    from vibench import _registry
    from vibench._study import Plan

    plan = Plan(quick=False, schemes={s: _registry.scheme(s) for s in {c.scheme for c in found}})
    return {case: {s.name for s in plan.representatives(case)} for case in {c.case for c in found}}


def _xfailing(check: Check) -> Check:
    def run(scheme: str, case: str) -> None:
        import pytest

        try:
            check.run(scheme, case)
        except KnownDeviation as dev:
            pytest.xfail(str(dev))

    return dataclasses.replace(check, run=run)


def check_scheme(scheme: str, cases: Iterable[str] | None = None) -> list[str]:
    """Run every check of ``scheme``; raise on the first failure, return the known deviations."""
    deviations = []
    for check in checks([scheme], cases):
        try:
            check()
        except KnownDeviation as dev:
            deviations.append(f"{check.id}: {dev}")
    return deviations
