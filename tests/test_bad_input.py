"""Guarantees that hold only from inside the certified region, and read-only certificates.

The bad-argument cases of every public callable are in tests/test_error_contract.py.
"""

import pytest

import lurempc as lm


@pytest.fixture(scope="module")
def small():
    s = lm.LureSystem([[0.0, 1.0], [-1.0, -0.1]], [[0.0], [1.0]], [[0.0], [-1.0]], [[1.0, 0.0]], beta=2.0)
    c = lm.Constraints.box(2, 1, x_max=[1.0, None], u_max=2.0)
    return s, c


def test_start_outside_the_certified_ellipsoid(small):
    s, c = small
    d = lm.design_linear_feedback(s, c)
    outside = 1.01 * d.ellipsoid.boundary_point([1.0, 0.0])
    with pytest.raises(lm.OutsideRegionError, match="outside"):
        lm.simulate(s, lm.LinearFeedback.from_design(d), outside, 1.0, nonlinearity=lm.SinPlusIdentity())
    lm.simulate(
        s, lm.LinearFeedback.from_design(d, check_region=False), outside, 0.1, nonlinearity=lm.SinPlusIdentity()
    )


def test_design_arrays_are_read_only(small):
    d = lm.design_linear_feedback(*small)
    with pytest.raises(ValueError):
        d.K[0, 0] = 1.0
