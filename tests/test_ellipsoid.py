import numpy as np
import pytest

from lurempc import DimensionError, Ellipsoid


def test_contains_and_value():
    e = Ellipsoid(np.diag([1.0, 4.0]), 4.0)  # semi-axes 2 and 1
    assert e.contains([1.9, 0.0]) and not e.contains([0.0, 1.1])
    np.testing.assert_array_equal(e.contains(np.array([[0.0, 0.0], [3.0, 0.0]])), [True, False])


def test_volume_known_answer():
    e = Ellipsoid(np.diag([1.0, 4.0]), 4.0)
    assert e.volume() == pytest.approx(np.pi * 2.0 * 1.0, rel=1e-12)
    e3 = Ellipsoid(np.eye(3), 1.0)
    assert e3.volume() == pytest.approx(4.0 / 3.0 * np.pi, rel=1e-12)


def test_boundary_point_and_support(rng):
    M = rng.normal(size=(3, 3))
    e = Ellipsoid(M @ M.T + np.eye(3), 2.0)
    d = rng.normal(size=3)
    b = e.boundary_point(d)
    assert e.value(b) == pytest.approx(2.0, rel=1e-12)
    assert np.dot(b, d) > 0
    c = rng.normal(size=3)
    pts = np.array([e.boundary_point(v) for v in rng.normal(size=(4000, 3))])
    assert (pts @ c).max() <= e.support(c) * (1 + 1e-12)
    assert (pts @ c).max() >= 0.95 * e.support(c)


def test_slice_and_projection():
    P = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.3], [0.0, 0.3, 1.5]])
    e = Ellipsoid(P, 1.0)
    s = e.slice_points(0, 2)
    full = np.column_stack([s[:, 0], np.zeros(len(s)), s[:, 1]])
    np.testing.assert_allclose(e.value(full), 1.0, rtol=1e-10)
    proj = e.projection_points(0, 2)
    # the projection contains the slice: its extent along x_0 is the support function
    assert np.abs(proj[:, 0]).max() == pytest.approx(e.support([1.0, 0.0, 0.0]), rel=1e-3)
    assert np.abs(proj[:, 0]).max() >= np.abs(s[:, 0]).max()


def test_bad_input():
    with pytest.raises(ValueError, match="positive definite"):
        Ellipsoid(np.diag([1.0, -1.0]), 1.0)
    with pytest.raises(ValueError, match="alpha"):
        Ellipsoid(np.eye(2), 0.0)
    with pytest.raises(DimensionError):
        Ellipsoid(np.eye(2), 1.0).value([1.0, 2.0, 3.0])
