"""Bad input raises a typed lurempc error (never a bare numpy/SciPy/CVXPY one)."""

import numpy as np
import pytest

import lurempc as lm
from lurempc.errors import LurempcError


@pytest.fixture(scope="module")
def small():
    s = lm.LureSystem([[0.0, 1.0], [-1.0, -0.1]], [[0.0], [1.0]], [[0.0], [-1.0]], [[1.0, 0.0]], beta=2.0)
    c = lm.Constraints.box(2, 1, x_max=[1.0, None], u_max=2.0)
    return s, c


CASES = {
    "box n not an integer": lambda s, c: lm.Constraints.box(2.5, 1, u_max=1.0),
    "box bound a string": lambda s, c: lm.Constraints.box(2, 1, x_max=["a", None]),
    "values of the wrong shape": lambda s, c: c.values(np.zeros(3), np.zeros(1)),
    "from_sector slopes of the wrong length": lambda s, c: lm.LureSystem.from_sector(
        s.A, s.B, s.G, s.H, beta_lo=[0.0, 0.1], beta_hi=1.0
    ),
    "slice with equal indices": lambda s, c: lm.Ellipsoid(np.eye(2), 1.0).slice_points(0, 0),
    "projection index out of range": lambda s, c: lm.Ellipsoid(np.eye(2), 1.0).projection_points(0, 5),
    "unknown solver option": lambda s, c: lm.design_linear_feedback(s, c, solver_options={"bogus": 1}),
    "solver option of the wrong type": lambda s, c: lm.design_linear_feedback(s, c, solver_options={"max_iter": "x"}),
    "tau bracket not a pair": lambda s, c: lm.design_terminal_region(
        s, c, np.eye(2), np.eye(1), alpha_max=1.0, tau_bracket=(1.0,)
    ),
    "alpha_max below the margin": lambda s, c: lm.design_terminal_region(
        s, c, np.eye(2), np.eye(1), tau=1.0, alpha_max=1e-12
    ),
    "system not a LureSystem": lambda s, c: lm.design_linear_feedback("plant", c),
    "constraints missing": lambda s, c: lm.design_linear_feedback(s, None),
    "sample time negative": lambda s, c: lm.LinearFeedback([[-1.0, -1.0]], sample_time=-1.0),
    "robust MPC alpha_floor not a number": lambda s, c: lm.RobustMPC(
        s, c, np.eye(2), np.eye(1), tau=1.0, sample_time=0.1, alpha_floor="x"
    ),
    "table of strings": lambda s, c: lm.LookupTable(
        s, c, P="x", K="x", alpha="x", points="x", tau=1.0, Q=np.eye(2), R=np.eye(1)
    ),
    "Q not symmetric": lambda s, c: lm.design_terminal_region(s, c, [[1.0, 1.0], [0.0, 1.0]], np.eye(1), tau=1.0),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_typed_error(small, case):
    with pytest.raises(LurempcError) as info:
        CASES[case](*small)
    assert str(info.value)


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
