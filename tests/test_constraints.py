import numpy as np
import pytest

from lurempc import Constraints, DimensionError


def test_box_with_unconstrained_components():
    c = Constraints.box(4, 1, x_max=[np.pi / 2, None, np.pi / 2, np.inf], u_max=1.5)
    assert c.r == 6
    x = np.array([np.pi / 2, 100.0, -np.pi / 2, 100.0])
    np.testing.assert_allclose(c.values(x, [1.5]).max(), 1.0)
    assert c.max_value(np.zeros(4), [-1.5]) == pytest.approx(1.0)


def test_lmi_rows_keep_each_sign_pair_once():
    c = Constraints.box(2, 1, x_max=1.0, u_max=2.0)
    C, D = c.lmi_rows()
    assert C.shape == (3, 2) and D.shape == (3, 1)


def test_from_polytope_normalises():
    c = Constraints.from_polytope([[2.0, 0.0]], [[1.0]], [4.0])
    np.testing.assert_allclose(c.C, [[0.5, 0.0]])
    np.testing.assert_allclose(c.D, [[0.25]])


@pytest.mark.parametrize("b", [[0.0], [-1.0]])
def test_from_polytope_origin_must_be_interior(b):
    with pytest.raises(ValueError, match="origin"):
        Constraints.from_polytope([[1.0, 0.0]], [[0.0]], b)


def test_bad_rows():
    with pytest.raises(DimensionError, match="D"):
        Constraints(np.ones((2, 3)), np.ones((3, 1)))
    with pytest.raises(DimensionError, match="zero"):
        Constraints(np.zeros((1, 2)), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="x_max"):
        Constraints.box(2, 1, x_max=[1.0, -1.0])
    with pytest.raises(DimensionError, match="x_max"):
        Constraints.box(2, 1, x_max=[1.0, 1.0, 1.0])


def test_check_dimensions():
    c = Constraints.box(2, 1, u_max=1.0)
    with pytest.raises(DimensionError, match="n=2"):
        c.check_dimensions(3, 1)


def test_closed_loop_rows():
    c = Constraints.box(2, 1, x_max=[1.0, None], u_max=2.0)
    K = np.array([[-1.0, -3.0]])
    W = c.closed_loop_rows(K)
    x = np.array([0.2, -0.1])
    np.testing.assert_allclose(W @ x, c.values(x, K @ x))
