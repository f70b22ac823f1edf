"""Closed-form checks of the diagnostics (docs/metrics.md; docs/physics.md, sec. 5)."""

import numpy as np
import pytest

from vibench import _metrics as mt


def test_relative_change_and_max():
    err = mt.relative_change(np.array([2.0, 2.2, 1.9]))
    np.testing.assert_allclose(err, [0.0, 0.1, -0.05])
    assert mt.max_abs(err) == pytest.approx(0.1)


def test_drift_of_a_line_is_slope_times_horizon_and_no_oscillation():
    t = np.linspace(0.0, 4.0, 50)
    err = 1e-3 + 2e-4 * t
    assert mt.drift(t, err) == pytest.approx(8e-4)
    assert mt.oscillation(t, err) == pytest.approx(0.0, abs=1e-15)


def test_drift_and_oscillation_of_a_sine():
    # least-squares line through A sin(t) on [0, T = 2 pi n]: slope -12 A / T^2
    t = np.linspace(0.0, 20 * np.pi, 4001)
    err = 1e-5 * np.sin(t)
    assert mt.drift(t, err) == pytest.approx(-12e-5 / t[-1], rel=1e-3)
    # the spread is the sine's 2 A plus at most the removed line's rise
    assert 2e-5 <= mt.oscillation(t, err) <= 2e-5 + abs(mt.drift(t, err))


def test_vector_error_and_momentum_scale():
    values = np.array([[3.0, 4.0], [3.0, 4.0 + 1e-9], [3.0 - 1e-9, 4.0]])
    np.testing.assert_allclose(mt.vector_error(values, 5.0), [0.0, 2e-10, 2e-10])
    assert mt.momentum_scale(np.array([3.0, 4.0]), 10.0) == 5.0
    assert mt.momentum_scale(np.array([1e-9, 0.0]), 10.0) == 10.0  # vanishing momentum


def test_observed_order_recovers_slope_and_ignores_bad_points():
    dts = np.array([0.1, 0.05, 0.025, 0.0125])
    errs = 3.0 * dts**2
    assert mt.observed_order(dts, errs) == pytest.approx(2.0)
    assert mt.observed_order(np.append(dts, 1.0), np.append(errs, np.nan)) == pytest.approx(2.0)
    assert np.isnan(mt.observed_order([0.1], [1e-3]))


def test_prony_recovers_a_damped_oscillation_and_a_saddle():
    t = np.linspace(0.0, 2.0, 801)
    rates = mt.prony_rates(t, np.exp(0.7 * t) * np.cos(5.0 * t + 0.3))
    np.testing.assert_allclose(sorted(rates.imag), [-5.0, 5.0], rtol=1e-8)
    np.testing.assert_allclose(rates.real, [0.7, 0.7], rtol=1e-8)
    saddle = mt.prony_rates(t, np.exp(3.0 * t) + 0.5 * np.exp(-2.0 * t))
    assert saddle[0].real == pytest.approx(3.0, rel=1e-8)  # the dominant mode first


def test_prony_drops_a_root_that_carries_no_amplitude():
    t = np.linspace(0.0, 1.0, 1001)
    rates = mt.prony_rates(t, np.exp(-1.5 * t), order=2)
    assert rates[0].real == pytest.approx(-1.5, rel=1e-6)


def test_prony_rejects_nonuniform_samples():
    with pytest.raises(ValueError, match="uniform"):
        mt.prony_rates(np.array([0.0, 1.0, 3.0, 4.0]), np.ones(4))


def test_a_blown_up_run_reports_the_step_not_the_frame():
    from vibench._interfaces import Trajectory
    from vibench._runner import _blowup

    # frames every 10 steps of dt = 0.01; the state explodes by the third frame
    q = np.array([[1.0], [2.0], [1e9]])
    traj = _blowup(Trajectory(t=np.array([0.0, 0.1, 0.2]), q=q, p=q), dt=0.01)
    assert traj.status == "unstable" and traj.failed_step == 20


def test_configuration_errors_split_rotations_from_positions():
    q_ref = np.zeros(6)
    q = np.array([3e-3, 1e-6, -2e-6, -4e-3, 5e-7, 0.0])  # (theta, x, y) x 2
    rot = np.arange(6) % 3 == 0
    out = mt.configuration_errors(q, q_ref, rot)
    assert out == {"error_vs_reference": 4e-3, "position_error": 2e-6, "rotation_error": 4e-3}
    # a model without rotations has no rotation error, one of rotations only no position error
    assert mt.configuration_errors(q, q_ref, np.zeros(6, bool))["rotation_error"] is None
    assert mt.configuration_errors(q, q_ref, np.ones(6, bool))["position_error"] is None


@pytest.mark.parametrize(("name", "nodes", "params", "per_node"), [
    ("free-rod-2d", 5, {}, 1), ("cantilever-flutter", 5, {}, 1), ("stretch3", None, {}, 0),
    ("free-rod-3d", 4, {}, 4), ("garden-hose-3d", 4, {}, 4), ("fluid-ring", 6, {}, 4)])
def test_rotation_coordinates_are_the_angles_and_quaternions(name, nodes, params, per_node):
    from vibench._runner import make_case

    case = make_case(name, nodes, params)
    mask = case.model.rotation_coordinates()
    q, _ = case.initial_state()
    assert mask.shape == (case.model.n_coords,) == q.shape
    if per_node == 4:  # unit quaternions: the masked entries have norm 1 per node
        quats = q[mask].reshape(-1, 4)
        np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, rtol=1e-12)
    elif per_node == 1:  # one angle per moving node, the rest positions (and labels)
        assert 0 < mask.sum() < (~mask).sum()
    else:
        assert not mask.any()


@pytest.mark.parametrize(("name", "open_"), [("free-rod-2d", False), ("cantilever-flutter", True)])
def test_an_exploded_energy_or_energy_balance_is_an_unstable_run(name, open_):
    """Positions within bounds, energy (closed) or energy balance (open) past ENERGY_BLOWUP
    times the energy scale: unstable from that frame; the same change matched by the work of
    the forces (open) is an ok run."""
    from vibench._interfaces import Trajectory
    from vibench._runner import ENERGY_BLOWUP, diagnostics, make_case

    case = make_case(name, 5, {})
    q0, v0 = case.initial_state()
    p0 = np.asarray(case.model.momentum(q0, v0, {k: np.float64(v) for k, v in
                                                 case.model_params().items()}))
    scale = case.energy_scale() or 1.0
    e0 = 1.0 if case.energy_scale() is None else 0.3
    rise = np.array([0.0, 0.5, 2.0, 3.0]) * ENERGY_BLOWUP * scale
    # frames every 10 steps of dt = 0.01
    t, q, p = np.arange(4) * 0.1, np.tile(q0, (4, 1)), np.tile(p0, (4, 1))
    zeros = np.zeros((4, 2))
    inv = {"energy": e0 + rise, "maps": {"linear": zeros, "angular": zeros[:, 0]},
           "scale": {"linear": np.ones(4), "angular": np.ones(4)}}

    def run(work):
        traj = Trajectory(t=t, q=q, p=p, work=work, invariants=inv)
        return traj, diagnostics(case, traj, dt=0.01)[0]

    traj, row = run(np.zeros(4) if open_ else None)
    assert traj.status == "unstable" and traj.failed_step == 20, traj.reason
    assert ("energy balance" if open_ else "energy changed") in traj.reason and not row
    if open_:  # the forces did that work: a balanced run, however much its energy grew
        traj, row = run(rise)
        assert traj.status == "ok" and row["energy_balance_error"] <= 1e-9
