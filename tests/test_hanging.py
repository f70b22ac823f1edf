"""The independent solver of Paidoussis' hanging pipe (``vibench._hanging``).

Its own checks: the beam modes it is built on, and at zero gravity the
cantilever's exact flutter speeds (Gregory & Paidoussis, the shared reference),
which the Galerkin solution reaches with its mode count; with gravity, the
critical speed rises (tension stabilizes) and converges in the modes.
"""

import numpy as np
import pytest

from vibench._hanging import HangingPipe, beam_roots, limit
from vibench._references import cantilever_flutter


def test_the_beam_modes_are_the_clamped_free_ones_and_orthonormal():
    lam = beam_roots(6)
    assert lam[:3] == pytest.approx([1.8751041, 4.6940911, 7.8547574], rel=1e-7)
    pipe = HangingPipe(0.2, 0.0, 20)
    assert np.max(np.abs(pipe.gram - np.eye(20))) < 1e-10


@pytest.mark.parametrize("beta", [0.2, 0.5, 0.8])
def test_without_gravity_it_gives_the_cantilever_s_exact_flutter_speed(beta):
    ref = cantilever_flutter()
    u_cf = float(ref.loc[(ref["beta"] - beta).abs() < 1e-12, "u_cf"].iloc[0])
    out = limit(beta, 0.0)["u_critical"]
    # the limit in modes within its error estimate (and 1e-5 relative, a Galerkin
    # solution's accuracy on a follower load at 24 modes)
    assert abs(out["value"] - u_cf) <= max(out["error"], 1e-5 * u_cf), (out, u_cf)


def test_gravity_raises_the_critical_speed_and_converges_in_modes():
    u = [limit(0.2, g)["u_critical"] for g in (0.0, 10.0, 100.0)]
    assert u[0]["value"] < u[1]["value"] < u[2]["value"]
    assert all(x["error"] < 1e-4 * x["value"] for x in u), u
