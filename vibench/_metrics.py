"""Diagnostics of docs/physics.md, sec. 5 as small pure functions on NumPy arrays.

Each has a closed-form test in ``tests/test_metrics.py``.
"""

from __future__ import annotations

import numpy as np


def relative_change(values: np.ndarray, scale: float | None = None) -> np.ndarray:
    """``(E(t) - E(0)) / |scale|`` with ``scale = E(0)`` by default (signed)."""
    values = np.asarray(values, dtype=float)
    scale = abs(values[0]) if scale is None else abs(scale)
    return (values - values[0]) / scale


def max_abs(x: np.ndarray) -> float:
    return float(np.max(np.abs(x)))


def drift(t: np.ndarray, err: np.ndarray) -> float:
    """Slope of the least-squares line through ``err(t)``, times the horizon."""
    t, err = np.asarray(t, float), np.asarray(err, float)
    if len(t) < 2 or t[-1] == t[0]:
        return 0.0
    slope = np.polyfit(t, err, 1)[0]
    return float(slope * (t[-1] - t[0]))


def oscillation(t: np.ndarray, err: np.ndarray) -> float:
    """Spread (max - min) of ``err`` after removing the least-squares line."""
    t, err = np.asarray(t, float), np.asarray(err, float)
    if len(t) < 2 or t[-1] == t[0]:
        return 0.0
    resid = err - np.polyval(np.polyfit(t, err, 1), t)
    return float(resid.max() - resid.min())


def vector_error(values: np.ndarray, scale: float) -> np.ndarray:
    """``|P(t) - P(0)| / scale`` for vector (or scalar) invariants, per time."""
    values = np.asarray(values, float)
    diff = values - values[0]
    norm = np.abs(diff) if diff.ndim == 1 else np.linalg.norm(diff, axis=1)
    return norm / scale


def momentum_scale(value0: np.ndarray, magnitude: float) -> float:
    """Scale of a relative momentum error: ``|P(0)|``, unless it is tiny next to
    the sum of the magnitudes it is made of (then that sum, so that a vanishing
    momentum is not divided by round-off)."""
    size = float(np.linalg.norm(np.atleast_1d(value0)))
    return size if size >= 1e-3 * magnitude else float(magnitude)


def observed_order(dts, errors) -> float:
    """Least-squares slope of log(error) against log(dt)."""
    dts, errors = np.asarray(dts, float), np.asarray(errors, float)
    keep = np.isfinite(errors) & (errors > 0) & np.isfinite(dts) & (dts > 0)
    if keep.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(dts[keep]), np.log(errors[keep]), 1)[0])


#: the asymptotic window of an observed order: errors inside it (clear of the reference's
#: accuracy, rtol = atol = 1e-12, and of accumulated round-off; below the pre-asymptotic
#: regime), and of those the ``ORDER_POINTS`` finest rungs
ORDER_WINDOW = (1e-10, 1e-2)
ORDER_POINTS = 4


def windowed_order(dts, errors) -> tuple[float, int]:
    """``(order, points)``: the least-squares slope of log(error) against log(dt) over the
    ``ORDER_POINTS`` finest rungs whose error lies in ``ORDER_WINDOW`` (the rule of the
    conformance suite and of the report alike)."""
    dts, errors = np.asarray(dts, float), np.asarray(errors, float)
    keep = np.isfinite(errors) & np.isfinite(dts) & (dts > 0)
    keep &= (errors >= ORDER_WINDOW[0]) & (errors <= ORDER_WINDOW[1])
    idx = np.nonzero(keep)[0]
    idx = idx[np.argsort(dts[idx])][:ORDER_POINTS]  # the finest rungs
    return observed_order(dts[idx], errors[idx]), int(len(idx))


def prony_rates(t: np.ndarray, y: np.ndarray, order: int = 2, floor: float = 1e-6) -> np.ndarray:
    """Continuous-time exponents of ``y(t) = sum_k c_k exp(s_k t)`` from uniform samples.

    Fits the linear recurrence ``y_n = sum_j a_j y_{n-j}`` by least squares and
    returns ``log(z_k) / dt`` for the roots ``z_k`` of its characteristic
    polynomial (Prony's method), independent of any linearization so that it
    can check one.  When the data hold fewer than ``order`` modes (a fast
    decaying one has died out), the fit has spurious roots that carry no
    amplitude: roots whose largest contribution over the window is below
    ``floor`` times ``max |y|`` are dropped.  Roots are returned in order of
    decreasing contribution: the first is the mode that dominates the response.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    step = np.diff(t)
    if not np.allclose(step, step[0], rtol=1e-9):
        raise ValueError("prony_rates needs uniformly spaced samples")
    y = y / np.max(np.abs(y))
    rows = np.column_stack([y[order - j - 1 : len(y) - j - 1] for j in range(order)])
    coef, *_ = np.linalg.lstsq(rows, y[order:], rcond=None)
    roots = np.roots(np.concatenate([[1.0], -coef])).astype(complex)
    powers = roots[None, :] ** np.arange(len(y))[:, None]
    amp, *_ = np.linalg.lstsq(powers, y.astype(complex), rcond=None)
    contribution = np.abs(amp) * np.max(np.abs(powers), axis=0)
    order_ = np.argsort(-contribution)
    keep = order_[contribution[order_] >= floor * contribution[order_[0]]]
    return np.log(roots[keep]) / step[0]


def configuration_errors(q: np.ndarray, q_ref: np.ndarray, rotations: np.ndarray) -> dict:
    """Max-norm errors of a final configuration: all of it (``error_vs_reference``), its
    positions and fluid labels (``position_error``) and its rotations (``rotation_error``;
    None where the model has none).  A rod's rotations carry its shear-rotation mode,
    often unresolved at the bench's steps, which the positions do not show."""
    err = np.abs(np.asarray(q, float) - np.asarray(q_ref, float))
    rot = np.asarray(rotations, bool)
    return {"error_vs_reference": float(np.max(err)),
            "position_error": float(np.max(err[~rot])) if (~rot).any() else None,
            "rotation_error": float(np.max(err[rot])) if rot.any() else None}
