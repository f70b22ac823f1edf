"""The planar garden hose against pipe-flow theory (docs/physics.md, sec. 8), its invariants."""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest
from vibench.cases.tubes import CantileverFlutter, CollapsibleTube, SupportedPipe

from vibench import cli
from vibench._jax import jit
from vibench._references import cantilever_flutter
from vibench._runner import Cell, run_cell
from vibench.conformance import CHECK_FRAMES, smoke_setup

CANTILEVER_OMEGA = np.array([3.51601527, 22.03449156, 61.69721441])


def _flutter_reference():
    ref = cantilever_flutter()  # shared/reference/cantilever_flutter.csv, or its copy
    return list(zip(ref["beta"], ref["u_cf"], strict=True))


def _stability(capsys, *args):
    assert cli.main(["stability", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


#: the tests' ladders: three node counts and three stiffnesses (the bench's
#: verification study runs four of each, to 129 nodes, for error estimates of the
#: limit itself); with three rungs the error estimate is the size of the correction
#: (vibench/_extrapolate.py), so the test also asks that the extrapolation gain:
#: the limit GAIN times closer to the reference than the finest rung
TEST_NODES, TEST_STIFFNESS = "17,33,65", "1,4,16"
GAIN = 20


def _extrapolated(capsys, case, *sets):
    args = ["--case", case, "--extrapolate", "--nodes", TEST_NODES, "--stiffness",
            TEST_STIFFNESS, *(a for kv in sets for a in ("--set", kv))]
    return _stability(capsys, *args)["extrapolated"]


def _within(lim, reference, rounding=0.0):
    assert lim["asymptotic"], lim
    off = abs(lim["value"] - reference)
    assert off <= lim["error"] + rounding, (lim, reference)
    assert off <= abs(lim["finest"] - reference) / GAIN + rounding, (lim, reference)


@pytest.mark.parametrize(("beta", "u_cf"), _flutter_reference())
def test_cantilever_flutter_speed_extrapolates_to_gregory_paidoussis(capsys, beta, u_cf):
    from vibench._references import half_unit

    ref = cantilever_flutter()
    source = ref.loc[(ref["beta"] - beta).abs() < 1e-12, "source"].iloc[0]
    out = _extrapolated(capsys, "cantilever-flutter", f"beta={beta}", "u=0")
    # u_cf and, where the crossing is damped, its frequency (at Beck's coalescence the
    # frequency is a square-root point: u_cf alone)
    _within(out["u_critical"], u_cf, half_unit(u_cf, source=source))
    # the frequencies at u = 0 do not depend on beta: Thomson's, every beta
    for i, w in enumerate(CANTILEVER_OMEGA[:2]):
        _within(out[f"frequency_{i + 1}"], w, 5e-9)


@pytest.mark.parametrize(("ends", "u_div"), [("pinned-pinned", np.pi),
                                              ("clamped-clamped", 2 * np.pi)])
def test_supported_pipe_divergence_extrapolates_to_theory(capsys, ends, u_div):
    out = _extrapolated(capsys, "supported-pipe", f"ends={ends}", "u=0")
    _within(out["u_critical"], u_div)
    assert out["omega_critical"]["value"] == 0.0  # a divergence: a real eigenvalue


def test_one_stability_run_is_a_divergence(capsys):
    out = _stability(capsys, "--case", "supported-pipe", "--nodes", "33")
    assert out["kind"] == "divergence" and out["omega_critical"] == 0.0


def test_pinned_pipe_frequencies_follow_theory():
    case = SupportedPipe(64, beta=0.0, ends="pinned-pinned")
    n = np.arange(1, 4)
    for u in (0.0, 1.0, 2.0, 3.0):
        exact = n * np.pi * np.sqrt(n**2 * np.pi**2 - u**2)
        got = np.array(case.spectrum.frequencies(u, 3))
        assert np.max(np.abs(got / exact - 1)) < 5e-3, (u, got, exact)


def test_cantilever_frequencies_converge_at_second_order():
    errors = []
    nodes = (9, 17, 33)
    for n in nodes:
        case = CantileverFlutter(n, EA=1e7, GA=1e7, rhoI=1e-9)
        errors.append(np.abs(np.array(case.spectrum.frequencies(0.0, 3)) / CANTILEVER_OMEGA - 1))
    errors = np.array(errors)
    slopes = np.log(errors[:-1] / errors[1:]) / np.log(2.0)
    assert np.all(slopes > 1.7), (errors, slopes)
    assert np.all(errors[-1] < 2e-3)


def test_flow_spectrum_polynomial_in_u_matches_direct_linearization():
    from vibench._stability import _linear_matrices

    case = CantileverFlutter(8)
    red = case.model.reduced()
    q0 = jnp.asarray(red.straight().reshape(-1)[red.free_index])
    prm = {k: jnp.asarray(v) for k, v in {**case.model_params(), "u": 3.0}.items()}
    _, m, c, k, ok = _linear_matrices(red)(prm, q0)
    assert bool(ok)
    n = red.n_dof
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -np.linalg.solve(m, k)
    a[n:, n:] = -np.linalg.solve(m, c)
    direct = np.linalg.eigvals(a)
    poly = case.spectrum.eigenvalues(3.0)
    # matched by distance, not by sorting: the neutral axial modes' real parts are
    # round-off of either sign, which orders them differently in the two sets
    from scipy.optimize import linear_sum_assignment

    dist = np.abs(poly[:, None] - direct[None, :])
    rows, cols = linear_sum_assignment(dist)
    assert np.all(dist[rows, cols] <= 1e-7 * np.abs(direct[cols])
                  + 1e-7 * np.max(np.abs(direct)))


def test_labelled_and_reduced_models_agree():
    case = CollapsibleTube(6)
    m, red = case.model, case.model.reduced()
    prm = {k: jnp.asarray(v) for k, v in case.model_params().items()}
    q, v = case.initial_state()
    v = v + 0.1 * np.sin(np.arange(v.size))  # any velocity; project it onto the constraints
    # compiled, not op by op: each primitive run eagerly is compiled on its own
    v = np.asarray(jit(m.velocity)(q, jit(m.momentum)(q, v, prm), prm))
    n = red.n_dof
    lag, lag_red = jit(m.lagrangian), jit(red.lagrangian)
    assert np.isclose(float(lag(q, v, prm)), float(lag_red(q[:n], v[:n], prm)), rtol=1e-12)
    a_full = np.asarray(jit(m.acceleration)(q, v, prm))[:n]
    a_red = np.asarray(jit(red.acceleration)(q[:n], v[:n], prm))
    assert np.allclose(a_full, a_red, rtol=1e-8, atol=1e-8 * np.max(np.abs(a_red)))


@pytest.mark.xdist_group("collapsible-tube")
def test_collapsible_tube_volume_constraint_held_by_spacetime_vi(drift_converges):
    # the conformance suite's nodes and frames (its executable), the case's own parameters
    nodes, _ = smoke_setup("collapsible-tube")
    row, _ = run_cell(Cell("collapsible-tube", "spacetime-vi", nodes=nodes, steps=10_000,
                           frames=CHECK_FRAMES))
    assert row["status"] == "ok"
    assert row["volume_error"] <= 1e-10
    # the baseline keeps the constraint only through its index-1 form: the drift is its
    # truncation error, converging at the method's order as dt halves (a constraint
    # eliminated wrongly would leave an O(1) drift that does not shrink with dt)
    drift_converges("collapsible-tube", "diffrax-tsit5", "volume_error", dt=5e-4, steps=200)


@pytest.mark.xdist_group("supported-pipe")
@pytest.mark.parametrize("scheme", ["spacetime-vi", "symplectic-euler"])
def test_supported_pipe_energy_bounded(scheme):
    # at the conformance suite's nodes and frames: its executables (the parameters are
    # traced), 101 frames over 10 000 steps
    nodes, _ = smoke_setup("supported-pipe")
    row, hist = run_cell(Cell("supported-pipe", scheme, nodes=nodes, dt=1e-4, steps=10_000,
                              params=(("EA", 1e4), ("GA", 1e4), ("rhoI", 1e-3),
                                      ("amplitude", 0.05)), frames=CHECK_FRAMES))
    assert row["status"] == "ok"
    # dt * omega_max ~ 0.3 here: a few percent of the perturbation energy for the
    # 1st-order scheme, a few 1e-3 for the 2nd-order one; bounded, not drifting
    assert row["energy_error"] < (0.1 if scheme == "symplectic-euler" else 1e-2)
    assert abs(row["energy_drift"]) < max(row["energy_oscillation"], 1e-12)
    err = np.abs(hist["energy_error"].to_numpy())
    half = len(err) // 2
    assert err[half:].max() < 2.0 * err[:half].max()


@pytest.mark.parametrize(("scheme", "order"), [("spacetime-vi", 2), ("symplectic-euler", 1),
                                               ("diffrax-heun", 2)])
def test_cantilever_energy_balance_shrinks_at_the_scheme_order(scheme, order):
    res = []
    dts = (4e-4, 2e-4, 1e-4)
    for dt in dts:
        row, _ = run_cell(Cell("cantilever-flutter", scheme, nodes=6, dt=dt,
                               steps=int(round(0.2 / dt)),
                               params=(("EA", 1e3), ("GA", 1e3), ("rhoI", 1e-2),
                                       ("amplitude", 0.05)), frames=51))
        assert row["status"] == "ok"
        res.append(row["energy_balance_error"])
    slope = np.polyfit(np.log(dts), np.log(res), 1)[0]
    assert slope > order - 0.3, (res, slope)


@pytest.mark.parametrize("scheme", ["spacetime-vi", "diffrax-tsit5"])
def test_growth_rate_has_the_right_sign_either_side_of_flutter(scheme):
    from vibench.studies._common import TUBE

    setup = dict(TUBE, beta=0.2)
    u_c = CantileverFlutter(8, **setup).spectrum.critical()[0]
    for factor, sign in ((0.9, -1), (1.1, 1)):
        row, _ = run_cell(Cell("cantilever-flutter", scheme, nodes=8, dt=2.5e-4, steps=2000,
                               params=tuple(sorted({**setup, "u": factor * u_c}.items()))))
        assert row["status"] == "ok"
        measured, theory = row["case_growth_rate_measured"], row["case_growth_rate_theory"]
        assert np.sign(measured) == sign == np.sign(theory)
        assert abs(measured / theory - 1) < 1e-2


def test_the_energy_scale_is_definite_and_independent_of_the_flow():
    # E(0) - E_base, with the flow's indefinite terms, vanishes near u = 2.731 at
    # this setup; the perturbation's energy with the flow stopped does not
    from vibench.studies._common import TUBE

    scales = [CantileverFlutter(12, **dict(TUBE), amplitude=0.05, u=u).energy_scale()
              for u in (0.0, 2.0, 2.5, 2.731, 3.0, 3.5)]
    assert scales[0] > 0
    assert np.allclose(scales, scales[0], rtol=1e-12, atol=0)
    # at rest, deflected (y = a s^2 over x = s, so also stretched): the scale is the
    # elastic energy 1/2 int (EI kappa^2 + EA eps^2) ds, to the 12 nodes' accuracy
    a, s = 0.05, np.linspace(0.0, 1.0, 20_001)
    kappa, eps = 2 * a / (1 + 4 * a**2 * s**2), np.sqrt(1 + 4 * a**2 * s**2) - 1
    elastic = np.trapezoid(0.5 * kappa**2 + 0.5 * dict(TUBE)["EA"] * eps**2, s)
    assert abs(scales[0] / elastic - 1) < 0.02


def test_the_copied_references_equal_the_shared_file():
    import pandas as pd

    from vibench._references import SHARED

    path = SHARED / "cantilever_flutter.csv"
    if not path.is_file():
        pytest.skip("no shared/reference folder next to this checkout")
    pd.testing.assert_frame_equal(cantilever_flutter(), pd.read_csv(path))


def _lowest_axial_mode(case, u):
    """The eigenvalue of the slowest mode whose motion is mostly axial (x of the nodes)."""
    import scipy.linalg

    fs = case.spectrum
    ev, vec = scipy.linalg.eig(fs.companion(u))
    model = case.model.reduced()
    axial = model.free_index % 3 == 1
    share = np.array([np.sum(np.abs(vec[: fs.n][axial, k]) ** 2)
                      / np.sum(np.abs(vec[: fs.n, k]) ** 2) for k in range(ev.size)])
    pick = [k for k in np.argsort(np.abs(ev)) if ev[k].imag > 0 and share[k] > 0.9]
    return ev[pick[0]]


@pytest.mark.parametrize("law", ["outflow", "prescribed"])
def test_outlet_laws_share_the_flutter_boundary_and_differ_on_the_axial_modes(law):
    """The laws coincide on the lateral dynamics (no outflow change at first order in a
    lateral motion): the same u_cf at one node count to the refinement's noise.  On the
    axial modes the outflow's thrust fall (2 rho U phi_dot), the velocity term and the
    outlet pressure's fall cancel: neutral to round-off under ``outflow``; under
    ``prescribed`` the velocity term alone damps them at a rate of order sqrt(beta) u.
    A law without its pressure term makes the mode grow (+0.56 u): it fails the first."""
    from vibench._stability import refine_critical

    beta, u = 0.2, 1.0
    case = CantileverFlutter(17, beta=beta, outlet_law=law)
    other = CantileverFlutter(17, beta=beta, outlet_law="prescribed")
    u_c = refine_critical(case.spectrum, None)[0]
    assert abs(u_c / refine_critical(other.spectrum, None)[0] - 1.0) <= 1e-9
    lam = _lowest_axial_mode(case, u)
    if law == "outflow":
        assert abs(lam.real) <= 1e-9 * abs(lam), lam
    else:
        assert lam.real < -0.1 * np.sqrt(beta) * u, lam
