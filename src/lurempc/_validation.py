"""Argument checks shared by the public constructors (internal)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ArgumentError, DimensionError

FloatArray = NDArray[np.float64]


def as_float_array(name: str, value: ArrayLike) -> FloatArray:
    """Convert to a float array, raising a typed error on non-numeric or non-finite data."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DimensionError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(f"{name} must have finite entries (no NaN or inf); got {arr!r}")
    return arr


def as_matrix(name: str, value: ArrayLike, shape: tuple[int | None, int | None]) -> FloatArray:
    """A finite 2-D float array of the given shape (``None`` matches any size)."""
    arr = as_float_array(name, value)
    if arr.ndim != 2 or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
        want = "x".join("?" if s is None else str(s) for s in shape)
        raise DimensionError(f"{name} must have shape ({want}), got shape {arr.shape}")
    return arr


def as_vector(name: str, value: ArrayLike, size: int | None) -> FloatArray:
    """A finite 1-D float array of the given length (a column or row matrix is accepted)."""
    arr = as_float_array(name, value)
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        want = "?" if size is None else str(size)
        raise DimensionError(f"{name} must be a vector of length {want}, got shape {arr.shape}")
    return arr


def as_symmetric(name: str, value: ArrayLike, size: int, *, definite: str) -> FloatArray:
    """A symmetric matrix that is positive semidefinite (``"psd"``) or definite (``"pd"``)."""
    arr = as_matrix(name, value, (size, size))
    scale = max(1.0, float(np.abs(arr).max()))
    if not np.allclose(arr, arr.T, atol=1e-10 * scale, rtol=0.0):
        raise ArgumentError(f"{name} must be symmetric")
    arr = 0.5 * (arr + arr.T)
    lam = float(np.linalg.eigvalsh(arr).min())
    if definite == "pd" and lam <= 0.0:
        raise ArgumentError(f"{name} must be positive definite; its smallest eigenvalue is {lam:.3g}")
    if definite == "psd" and lam < -1e-12 * scale:
        raise ArgumentError(f"{name} must be positive semidefinite; its smallest eigenvalue is {lam:.3g}")
    return arr


def positive_scalar(name: str, value: Any) -> float:
    """A finite scalar > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ArgumentError(f"{name} must be a positive number, got {value!r}") from exc
    if not np.isfinite(v) or v <= 0.0:
        raise ArgumentError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def as_integer(name: str, value: Any, minimum: int) -> int:
    """An integer (not a bool) ≥ ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ArgumentError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def frozen(arr: FloatArray) -> FloatArray:
    """Mark an array read-only so a frozen dataclass holding it stays immutable."""
    arr.setflags(write=False)
    return arr
