"""The sector-bounded Lur'e plant (paper eq. 1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._validation import FloatArray, as_float_array, as_matrix, frozen
from .errors import DimensionError, SectorError

__all__ = ["LureSystem"]


@dataclass(frozen=True, eq=False)
class LureSystem:
    r"""Continuous-time Lur'e system ``x' = A x + G γ(H x) + B u`` (paper eq. 1).

    The nonlinearity γ: R^p → R^p acts componentwise and is only known to lie in the
    sector [0, β], ``(β z − γ(z))ᵀ γ(z) ≥ 0`` for all z (1c). It is not part of this
    object: the controllers of Theorems 1 and 3 and Algorithm 2 need only β, and the
    simulator takes the true γ separately.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    G : array_like, shape (n, p)
    H : array_like, shape (p, n)
    beta : float or array_like, shape (p,)
        Upper sector slopes β_i > 0 (a scalar is used for every component).

    Raises
    ------
    DimensionError
        If the shapes are inconsistent (the message names the argument).
    ValueError
        If an entry is not finite.
    SectorError
        If some β_i ≤ 0.

    See Also
    --------
    LureSystem.from_sector : a general sector [β_lo, β_hi] by loop transformation.

    Examples
    --------
    >>> import numpy as np
    >>> sys = LureSystem(A=[[0.0, 1.0], [-1.0, 0.0]], B=[[0.0], [1.0]],
    ...                  G=[[0.0], [1.0]], H=[[1.0, 0.0]], beta=2.0)
    >>> sys.n, sys.m, sys.p
    (2, 1, 1)
    """

    A: FloatArray
    B: FloatArray
    G: FloatArray
    H: FloatArray
    beta: FloatArray

    def __init__(
        self, A: ArrayLike, B: ArrayLike, G: ArrayLike, H: ArrayLike, beta: ArrayLike
    ) -> None:
        A_ = as_matrix("A", A, (None, None))
        n = A_.shape[0]
        if A_.shape[1] != n:
            raise DimensionError(f"A must be square (n x n), got shape {A_.shape}")
        B_ = as_matrix("B", B, (n, None))
        G_ = as_matrix("G", G, (n, None))
        p = G_.shape[1]
        H_ = as_matrix("H", H, (p, n))
        beta_ = as_float_array("beta", beta)
        if beta_.ndim == 0:
            beta_ = np.full(p, float(beta_))
        if beta_.shape != (p,):
            raise DimensionError(
                f"beta must be a scalar or a vector of length p={p}, got shape {beta_.shape}"
            )
        if np.any(beta_ <= 0.0):
            raise SectorError(f"beta must be > 0 componentwise (sector [0, beta z]), got {beta_}")
        if B_.shape[1] == 0:
            raise DimensionError("B must have at least one column (m >= 1)")
        if p == 0:
            raise DimensionError("G must have at least one column (p >= 1); use G with zeros for a linear plant")
        for name, arr in (("A", A_), ("B", B_), ("G", G_), ("H", H_), ("beta", beta_)):
            object.__setattr__(self, name, frozen(arr))

    @classmethod
    def from_sector(
        cls,
        A: ArrayLike,
        B: ArrayLike,
        G: ArrayLike,
        H: ArrayLike,
        *,
        beta_lo: ArrayLike,
        beta_hi: ArrayLike,
    ) -> LureSystem:
        r"""A plant whose γ lies in a general sector [β_lo z, β_hi z] (library extension).

        The loop transformation γ̃(z) = γ(z) − β_lo z puts γ̃ in the sector
        [0, (β_hi − β_lo) z] and moves the linear part into the plant,
        ``A ← A + G diag(β_lo) H`` (SPEC §1). The returned system is the transformed
        one: design with it, and simulate it with γ̃, e.g.
        ``lambda z: gamma(z) - beta_lo * z``.

        Raises
        ------
        SectorError
            If β_hi ≤ β_lo for some component.
        """
        A_ = as_matrix("A", A, (None, None))
        G_ = as_matrix("G", G, (A_.shape[0], None))
        p = G_.shape[1]
        lo, hi = (_sector_bound(name, value, p) for name, value in (("beta_lo", beta_lo), ("beta_hi", beta_hi)))
        if np.any(hi <= lo):
            raise SectorError(f"beta_hi must exceed beta_lo componentwise, got {lo} and {hi}")
        H_ = as_matrix("H", H, (p, A_.shape[0]))
        return cls(A_ + G_ @ np.diag(lo) @ H_, B, G_, H_, hi - lo)

    @property
    def n(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    @property
    def m(self) -> int:
        """Number of inputs."""
        return int(self.B.shape[1])

    @property
    def p(self) -> int:
        """Number of nonlinearities."""
        return int(self.G.shape[1])

    def vector_field(self, x: FloatArray, u: FloatArray, gamma_value: FloatArray) -> FloatArray:
        """``A x + G γ + B u`` for given x (n,), u (m,) and γ(Hx) (p,)."""
        return self.A @ x + self.G @ gamma_value + self.B @ u

    def __repr__(self) -> str:
        return f"LureSystem(n={self.n}, m={self.m}, p={self.p}, beta={self.beta.tolist()})"


def _sector_bound(name: str, value: ArrayLike, p: int) -> FloatArray:
    """A scalar or (p,) sector slope as a (p,) array."""
    arr = np.atleast_1d(as_float_array(name, value)).astype(float)
    if arr.shape == (1,):
        return np.full(p, float(arr[0]))
    if arr.shape != (p,):
        raise DimensionError(f"{name} must be a scalar or a vector of length p={p}, got shape {arr.shape}")
    return arr
