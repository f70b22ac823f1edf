"""Paidoussis' hanging pipe, solved independently of the models: Galerkin on beam modes.

The check of ``garden-hose-3d`` against theory.  A cantilevered pipe hanging under
gravity and discharging fluid downward obeys (Paidoussis 1998, sec. 3.5,
dimensionless as docs/physics.md, sec. 8, with ``xi`` from the clamped top)::

    eta'''' + [u^2 - gamma (1 - xi)] eta'' + 2 sqrt(beta) u eta_t' + gamma eta' + eta_tt = 0,

``eta(0) = eta'(0) = 0``, ``eta''(1) = eta'''(1) = 0``, where ``gamma = (m + M) g
L^3 / EI`` is the case's ``gravity`` parameter and ``-gamma (1 - xi) eta'' + gamma
eta'`` is ``-(T eta')'`` with the weight below ``xi`` as tension ``T = gamma (1 -
xi)``.  With ``eta = sum_r q_r phi_r`` on the clamped-free beam modes (``phi''''
= lambda^4 phi``, orthonormal on [0, 1]) the equation becomes ``q'' + 2 sqrt(beta)
u B q' + (Lambda^4 + u^2 B2 - gamma D + gamma B) q = 0`` with ``B = <phi_s,
phi_r'>``, ``B2 = <phi_s, phi_r''>``, ``D = <phi_s, (1 - xi) phi_r''>`` by
Gauss-Legendre quadrature.  The critical speed is where the leading eigenvalue's
real part crosses zero (Brent's method on it); convergence is shown over the
number of modes.  Nothing here uses the rod models.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial.legendre import leggauss
from scipy.optimize import brentq

#: quadrature points on [0, 1]: exact to round-off for the modes used (<= 24)
QUADRATURE = 400


def beam_roots(n: int) -> np.ndarray:
    """The first ``n`` roots of ``1 + cos(l) cosh(l) = 0`` (clamped-free)."""
    def f(lam):  # divided by cosh: bounded
        return math.cos(lam) + 1.0 / math.cosh(lam)

    return np.array([brentq(f, (r + 0.5) * math.pi - 1.0, (r + 0.5) * math.pi + 1.0,
                            xtol=1e-15) for r in range(n)])


def _modes(lam: float, x: np.ndarray):
    """``phi, phi', phi''`` of one clamped-free mode, free of the cosh / sinh cancellation."""
    e = math.exp(-lam)
    sigma = (math.sinh(lam) - math.sin(lam)) / (math.cosh(lam) + math.cos(lam)) if lam < 30 \
        else (1 - 2 * math.sin(lam) * e) / (1 + 2 * math.cos(lam) * e)
    a = (e + math.cos(lam) + math.sin(lam)) / (1.0 + e * e + 2.0 * math.cos(lam) * e)
    b = 0.5 * (1.0 + sigma)
    up, down = a * np.exp(lam * (x - 1.0)), b * np.exp(-lam * x)
    c, s = np.cos(lam * x), np.sin(lam * x)
    phi = up + down - c + sigma * s
    d1 = lam * (up - down + s + sigma * c)
    d2 = lam**2 * (up + down + c - sigma * s)
    return phi, d1, d2


class HangingPipe:
    """The Galerkin model with ``modes`` beam modes at ``beta`` and ``gamma``."""

    def __init__(self, beta: float, gamma: float, modes: int = 16):
        self.beta, self.gamma, self.modes = beta, gamma, modes
        xg, wg = leggauss(QUADRATURE)
        x, w = 0.5 * (xg + 1.0), 0.5 * wg
        lam = beam_roots(modes)
        phi, d1, d2 = (np.array(v) for v in zip(*(_modes(lmb, x) for lmb in lam),
                                                 strict=True))
        inner = lambda f, g: (f * w) @ g.T  # noqa: E731  (<f_s, g_r>)
        self.gram = inner(phi, phi)
        self.b, self.b2 = inner(phi, d1), inner(phi, d2)
        self.d = inner(phi, (1.0 - x) * d2)
        self.lam4 = np.diag(lam**4)

    def companion(self, u: float) -> np.ndarray:
        n = self.modes
        k = self.lam4 + u**2 * self.b2 - self.gamma * self.d + self.gamma * self.b
        c = 2.0 * math.sqrt(self.beta) * u * self.b
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n], a[n:, n:] = -k, -c
        return a

    def leading(self, u: float) -> complex:
        ev = np.linalg.eigvals(self.companion(u))
        return complex(ev[np.argmax(ev.real)])

    def critical(self, u_step: float = 0.1, u_max: float = 40.0) -> tuple[float, float]:
        """``(u_cf, omega_cf)``: the first crossing, scanned by ``u_step`` then by Brent."""
        lo, u = 0.0, u_step
        while self.leading(u).real <= 0.0:
            lo, u = u, u + u_step
            if u > u_max:
                raise ValueError(f"no flutter below u = {u_max}")
        u_c = brentq(lambda v: self.leading(v).real, lo, u, xtol=1e-13, rtol=1e-14)
        return float(u_c), abs(self.leading(u_c).imag)


def converged(beta: float, gamma: float, modes=(8, 12, 16, 20)) -> list[dict]:
    """``u_cf, omega_cf`` over a ladder of mode counts: the convergence to show."""
    out = []
    for n in modes:
        u_c, w_c = HangingPipe(beta, gamma, n).critical()
        out.append({"modes": n, "u_critical": u_c, "omega_critical": w_c})
    return out


#: the mode ladder of ``limit``
MODES = (12, 16, 20, 24)


def limit(beta: float, gamma: float, modes=MODES) -> dict:
    """``u_critical`` and ``omega_critical`` extrapolated in the number of modes
    (Richardson in ``1 / modes``; ``vibench._extrapolate``), with the ladder."""
    from vibench._extrapolate import richardson

    ladder = converged(beta, gamma, modes)
    h = [1.0 / r["modes"] for r in ladder]
    out = {"beta": beta, "gamma": gamma, "ladder": ladder}
    for qty in ("u_critical", "omega_critical"):
        vals = [r[qty] for r in ladder]
        out[qty] = richardson(h, vals, 1e-12 * abs(vals[-1])).as_dict()
    return out
