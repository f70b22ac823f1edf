"""Case references: stretch3 equilibria and growth rates (docs/physics.md, sec. 7),
free-rod-2d long-time conservation (the figures the issue asks for)."""

import pytest

from vibench import _registry
from vibench._runner import Cell, make_case, run_cell
from vibench.conformance import CHECK_FRAMES

# every scheme that runs the seed's case (a peer code may run one case only)
SCHEMES = [s for s in _registry.names("scheme")
           if _registry.scheme(s).supports(make_case("stretch3", None, {}))]


#: the conformance suite's frames: its executables (on the case's worker) serve these runs
STRETCH3 = pytest.mark.xdist_group("stretch3")


@STRETCH3
@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("branch", [0, 1])
def test_stretch3_stays_at_equilibrium_for_1e4_steps(scheme, branch):
    row, _ = run_cell(Cell("stretch3", scheme, steps=10_000, params=(("branch", branch),),
                           frames=CHECK_FRAMES))
    assert row["status"] == "ok", row["reason"]
    assert row["case_equilibrium_deviation"] <= 1e-10


@STRETCH3
def test_the_equilibrium_check_fails_for_forces_weighted_wrongly():
    """The outlet force is not zero at the equilibrium (it balances the Lagrangian's force),
    so a scheme whose discrete forces do not sum to ``dt f`` moves off it: the check above
    is not one that only round-off can fail."""
    from vibench.schemes._variational import VariationalScheme
    from vibench.schemes.spacetime_vi import SpacetimeVI

    class Overweighted(VariationalScheme):  # the trapezoid, forces weighted 0.6 + 0.6
        name = "overweighted"
        temporal_order = 2

        def discrete_lagrangian(self, model, q0, q1, v, dt, prm):
            return SpacetimeVI.discrete_lagrangian(self, model, q0, q1, v, dt, prm)

        def discrete_forces(self, model, q0, q1, v, dt, prm):
            return 0.6 * dt * model.force(q0, v, prm), 0.6 * dt * model.force(q1, v, prm)

    case = make_case("stretch3", None, {})
    right = case.evaluate(SpacetimeVI().solve(case, case.default_dt, 10_000, frames=CHECK_FRAMES))
    wrong = case.evaluate(Overweighted().solve(case, case.default_dt, 10_000,
                                               frames=CHECK_FRAMES))
    assert right["case_equilibrium_deviation"] <= 1e-10
    assert wrong["case_equilibrium_deviation"] > 1e3 * right["case_equilibrium_deviation"]
    assert wrong["case_equilibrium_deviation"] > 1e-6


@STRETCH3
@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("branch, u0", [(0, 0.05), (0, 0.2), (1, 0.1)])
def test_stretch3_growth_rate_matches_the_linearization(scheme, branch, u0):
    row, _ = run_cell(Cell("stretch3", scheme, steps=10_000, frames=CHECK_FRAMES,
                           params=(("branch", branch), ("perturb", 1e-9), ("u0", u0))))
    assert row["status"] == "ok", row["reason"]
    assert row["case_growth_rate_rel_error"] <= 0.02
