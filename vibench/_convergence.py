"""Observed temporal order: a ladder of fixed steps against a Dopri8 reference.

The ladder refines by a factor sqrt(2) on the case's ``convergence`` setup; the
order is the least-squares slope of log(error) against log(dt) over the
``POINTS`` finest rungs whose error lies in ``WINDOW``: the finest, because they
are the most asymptotic; above 1e-10, to stay clear of the reference's accuracy
(rtol = atol = 1e-12) and of accumulated round-off.
"""

from __future__ import annotations

import numpy as np

from vibench._metrics import ORDER_POINTS as POINTS
from vibench._metrics import ORDER_WINDOW as WINDOW
from vibench._metrics import windowed_order
from vibench._runner import Cell, make_case, run_cell

__all__ = ["POINTS", "WINDOW", "error_ladder"]


def error_ladder(case: str, scheme: str, rungs: int = 24, start: int = 4, frames: int = 2):
    """Errors of ``scheme`` on the ladder; stops once below the window.

    ``frames``: saved per run (only the last is compared); a caller picks the count
    its other runs of the case use, so that they share one executable.

    Returns ``(dts, errors, order)``; failed or unstable rungs have NaN error.
    """
    setup = make_case(case, None, {}).convergence
    t_final = setup["t_final"]
    params = tuple(sorted(setup.get("params", {}).items()))
    dts, errors = [], []
    for j in range(rungs):
        k = int(round(start * 2 ** (j / 2)))
        row, _ = run_cell(Cell(case, scheme, nodes=setup.get("nodes"), dt=t_final / k, steps=k,
                               params=params, reference=True, frames=frames))
        err = row["error_vs_reference"]
        dts.append(t_final / k)
        errors.append(np.nan if err is None else err)
        if err is not None and err < WINDOW[0]:
            break
    dts, errors = np.array(dts), np.array(errors)
    return dts, errors, windowed_order(dts, errors)[0]
