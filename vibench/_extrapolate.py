"""Richardson extrapolation of computed values toward a limit, with an error estimate.

A value computed at a resolution ``h`` (a node spacing, a compliance ``1 / EA``)
is modelled as ``f(h) = F + C h^p`` near the limit.  Three rungs fix ``F``, ``C``
and the observed order ``p``; the rule, stated once and used everywhere:

- **order**: ``p`` solves ``(f1 - f2) / (f2 - f3) = (h1^p - h2^p) / (h2^p - h3^p)``
  for the last three rungs (``h1 > h2 > h3``); the rungs are *asymptotic* when the
  two differences have the same sign, shrink, and stand above the rungs' own noise.
- **value**: ``F = f3 - (f2 - f3) h3^p / (h2^p - h3^p)`` from the last three rungs.
- **error**: with four rungs or more and both of the last two triples asymptotic,
  ``|F - F'|`` where ``F'`` is the extrapolation from the triple before (how much
  the limit still moves when the finest rung is added); with three rungs, the size
  of the correction ``|F - f3|`` (no better estimate is honest); never below the
  noise of the rungs amplified by the extrapolation.  Rungs that are not asymptotic
  give no extrapolation: the finest value, with the last difference as its error
  (or the noise, where the rungs agree to it).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from scipy.optimize import brentq

#: observed orders are looked for in this range
ORDERS = (0.2, 12.0)


@dataclasses.dataclass(frozen=True)
class Extrapolated:
    """A limit estimate: ``value`` with error estimate ``error`` (absolute)."""

    value: float
    error: float
    order: float | None
    asymptotic: bool
    finest: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _order(h, f) -> float | None:
    (h1, h2, h3), (f1, f2, f3) = h, f
    d1, d2 = f1 - f2, f2 - f3
    if d1 == 0 or d2 == 0 or (d1 > 0) != (d2 > 0) or abs(d2) >= abs(d1):
        return None
    ratio = d1 / d2

    def g(p):
        return (h1**p - h2**p) / (h2**p - h3**p) - ratio

    lo, hi = ORDERS
    if g(lo) * g(hi) > 0:
        return None
    return float(brentq(g, lo, hi, xtol=1e-12))


def _limit(h, f, p) -> float:
    (_, h2, h3), (_, f2, f3) = h, f
    return f3 - (f2 - f3) * h3**p / (h2**p - h3**p)


def richardson(h: Sequence[float], f: Sequence[float], noise: float = 0.0) -> Extrapolated:
    """The limit ``h -> 0`` of the values ``f`` at resolutions ``h`` (decreasing).

    ``noise``: the absolute accuracy of each value (a bisection's tolerance);
    differences below it do not count as convergence evidence.
    """
    h, f = [float(x) for x in h], [float(x) for x in f]
    if len(h) != len(f) or len(h) < 2:
        raise ValueError("richardson needs as many values as resolutions, at least two")
    if any(a <= b for a, b in zip(h, h[1:], strict=False)) or h[-1] <= 0:
        raise ValueError(f"resolutions must decrease and stay positive; got {h}")
    if not all(math.isfinite(x) for x in f):
        return Extrapolated(math.nan, math.nan, None, False, f[-1])
    last = abs(f[-1] - f[-2])
    if len(h) < 3 or last <= 2 * noise:
        return Extrapolated(f[-1], max(last, noise), None, False, f[-1])

    def triple(k):  # the extrapolation from rungs k-2, k-1, k
        hh, ff = h[k - 2:k + 1], f[k - 2:k + 1]
        if abs(ff[0] - ff[1]) <= 2 * noise:
            return None, None
        p = _order(hh, ff)
        return (None, None) if p is None else (p, _limit(hh, ff, p))

    n = len(h) - 1
    p, value = triple(n)
    if p is None:
        return Extrapolated(f[-1], last, None, False, f[-1])
    r = (h[-2] / h[-1]) ** p
    floor = noise * (1.0 + 2.0 / (r - 1.0))
    before = triple(n - 1)[1] if n >= 3 else None
    error = abs(value - before) if before is not None else abs(value - f[-1])
    return Extrapolated(value, max(error, floor), p, True, f[-1])
