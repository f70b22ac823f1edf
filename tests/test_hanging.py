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


@pytest.mark.slow  # about 50 s: nox -s verify (the bench's verification study runs gamma 10)
@pytest.mark.xdist_group("garden-hose-3d")
def test_the_3d_hose_extrapolates_to_the_hanging_pipe(capsys):
    # the hardest of gamma = 10, 100 and beta = 0.2, 0.5 (all four agree, see the issue
    # notes): a coarse rung's first crossing is a shear-rotation mode, and a 3-D tube's
    # torsion is neutral; the ladder must follow the slow flutter mode
    import json

    from vibench import cli

    args = ["stability", "--case", "garden-hose-3d", "--set", "gravity=100", "--set",
            "beta=0.5", "--extrapolate", "--nodes", "9,17,33", "--stiffness", "1,4,16",
            "--json"]
    assert cli.main(args) == 0
    model = json.loads(capsys.readouterr().out)["extrapolated"]
    theory = limit(0.5, 100.0)
    for qty in ("u_critical", "omega_critical"):
        got, want = model[qty], theory[qty]
        assert got["asymptotic"], got
        assert abs(got["value"] - want["value"]) <= got["error"] + want["error"], (got, want)
        # an error bar that says something: a few parts per thousand on this ladder
        assert got["error"] <= 0.03 * want["value"], got
