"""Maxima over every step, accumulated inside the compiled loop (``vibench._loops``).

A run saves frames; the row's maxima (energy error, energy balance, volume,
momentum maps) are over every step all the same.  Saving every step needs no
accumulation (the frames are the steps), so a run with few frames must report
the maxima of the same run saved at every step, to round-off, and a maximum
over its own few frames must fall below them where the motion peaks between
frames.  One folded run per test is the conformance suite's (its frames, its
executable).
"""

import jax.numpy as jnp
import numpy as np
import pytest

from vibench._loops import extremes_init, extremes_out, extremes_update
from vibench._runner import Cell, run_cell
from vibench.conformance import CHECK_FRAMES, smoke_setup

#: the same quantity from the loop and from the frames, evaluated by two executables:
#: round-off of E - E(0) relative to its size
RTOL = 1e-8


def _pair(case, scheme, steps, dt=None, columns=()):
    nodes, params = smoke_setup(case)
    common = dict(nodes=nodes, params=params, dt=dt, steps=steps)
    folded, hist = run_cell(Cell(case, scheme, frames=CHECK_FRAMES, **common))
    every, _ = run_cell(Cell(case, scheme, frames=steps + 1, **common))
    assert folded["status"] == every["status"] == "ok", (folded["reason"], every["reason"])
    for col in columns:
        assert folded[col] == pytest.approx(every[col], rel=RTOL, abs=1e-15), col
    return folded, hist


@pytest.mark.xdist_group("collapsible-tube")
@pytest.mark.parametrize(("scheme", "oscillating"), [
    ("spacetime-vi", "energy_balance_error"),
    ("diffrax-tsit5", "volume_error"),
])
def test_a_run_reports_the_maxima_of_every_step(scheme, oscillating):
    # an open, constrained tube: the energy balance and the volume residual; diffrax's
    # extremes come from its wrapped step-size controller, the variational ones from
    # the frame loop
    row, hist = _pair("collapsible-tube", scheme, 3000,
                      columns=("energy_balance_error", "volume_error"))
    # where the quantity oscillates (the variational scheme's bounded energy balance,
    # the baseline's round-off volume residual; the baseline's balance drifts and
    # peaks at the last frame) the frames alone miss the peak: the accumulation finds it
    assert np.max(np.abs(hist[oscillating])) < row[oscillating]


def test_a_rejected_step_is_not_folded_in():
    measured = ({"energy": jnp.asarray(1.0), "maps_linear": jnp.zeros(2)},
                {"volume": jnp.asarray(1e-3)})
    acc = extremes_init(measured)
    big = ({"energy": jnp.asarray(5.0), "maps_linear": jnp.asarray([3.0, 4.0])},
           {"volume": jnp.asarray(-1.0)})
    small = ({"energy": jnp.asarray(0.5), "maps_linear": jnp.asarray([0.0, 1.0])},
             {"volume": jnp.asarray(2e-3)})
    acc = extremes_update(acc, big, keep=jnp.asarray(False))
    acc = extremes_update(acc, small, keep=jnp.asarray(True))
    out = extremes_out(acc)
    assert float(out["energy"]) == 0.5 and float(out["volume"]) == 2e-3
    assert float(out["maps"]["linear"]) == 1.0
    acc = extremes_update(acc, big)
    out = extremes_out(acc)
    assert float(out["energy"]) == 4.0 and float(out["volume"]) == 1.0
    assert float(out["maps"]["linear"]) == 5.0
