"""Richardson extrapolation (``vibench._extrapolate``) on sequences with a known limit."""

import math

import numpy as np
import pytest

from vibench._extrapolate import richardson

H = [1 / 16, 1 / 32, 1 / 64, 1 / 128]


@pytest.mark.parametrize("p", [1.0, 2.0, 4.0])
def test_the_limit_and_order_of_a_power_law_with_a_higher_term(p):
    # f = F + C h^p + D h^(p+1): the observed order tends to p, the limit to F, and
    # the error estimate covers the true error of the extrapolated value
    f = [math.pi + 0.7 * h**p - 0.5 * h ** (p + 1) for h in H]
    out = richardson(H, f)
    assert out.asymptotic
    assert out.order == pytest.approx(p, abs=0.1)
    true = abs(out.value - math.pi)
    assert true <= out.error
    # the estimate is an estimate, not a wide bound: within 100x of the true error,
    # and the limit far closer than the finest rung
    assert out.error <= 100 * true + 1e-15
    assert true < 0.1 * abs(f[-1] - math.pi)


def test_three_rungs_give_the_correction_as_the_error():
    f = [1.0 + h**2 + h**3 for h in H[:3]]
    out = richardson(H[:3], f)
    assert out.asymptotic and out.error == pytest.approx(abs(out.value - f[-1]))
    assert abs(out.value - 1.0) <= out.error


def test_rungs_that_do_not_converge_give_no_extrapolation():
    # alternating differences: no power law; the finest value with the last difference
    f = [1.0, 1.1, 0.95, 1.02]
    out = richardson(H, f)
    assert not out.asymptotic and out.order is None
    assert out.value == 1.02 and out.error == pytest.approx(0.07)


def test_rungs_equal_to_their_noise_are_converged_not_extrapolated():
    f = [2.0 + 1e-13 * s for s in (1, -1, 1, -1)]
    out = richardson(H, f, noise=1e-12)
    assert not out.asymptotic and out.value == f[-1] and out.error == 1e-12


def test_bad_resolutions_are_refused():
    with pytest.raises(ValueError, match="decrease"):
        richardson([1, 2, 3], [0, 0, 0])
    assert np.isnan(richardson(H[:3], [1.0, math.nan, 1.0]).value)
