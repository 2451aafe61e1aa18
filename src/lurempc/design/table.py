r"""The look-up table of offline robust NMPC (Algorithm 1's result, Algorithm 2's data).

A :class:`LookupTable` holds N nested ellipsoids E_j = {xᵀP_jx ≤ α_j} with their gains
K_j; constructing one verifies every entry (its LMI (26), its rows, x_j ∈ E_j and the
nesting E_j ⊆ E_{j−1}), so a table that exists is a certificate.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .. import lmi
from .._validation import FloatArray, as_float_array, as_matrix, as_symmetric, as_vector, frozen, positive_scalar
from ..certify import Certificate, certify
from ..constraints import Constraints
from ..ellipsoid import Ellipsoid
from ..errors import ArgumentError, DimensionError, OutsideRegionError
from ..system import LureSystem

if TYPE_CHECKING:  # no runtime import of lurempc.control: it imports this module
    from ..control.base import SampleTime
    from ..control.offline_mpc import OfflineMPC

__all__ = ["LookupTable", "bisect_index", "BOUNDARY_RTOL"]

BOUNDARY_RTOL = 1e-9
"""Relative tolerance of the membership test of the look-up: x counts as in E_j when
``xᵀP_jx ≤ α_j (1 + BOUNDARY_RTOL)``. It makes a state located on the boundary of
E_{j+1} by an event detector (to ~1e-12) count as inside, so the switch happens. The
rows are solved with a back-off of ``SOLVE_MARGIN`` = 1e-7 ≫ 1e-9 but verified only to
``ROW_TOL`` (≤ 1 + 1e-9), so a state that much outside E_j keeps every row ≤ 1 + 2e-9."""


def bisect_index(values: list[float], levels: list[float], lo: int = 0) -> int:
    """Bisection of Algorithm 2 (eq. 43) over precomputed ``values[j] = xᵀP_jx``.

    Given ``values[lo] ≤ levels[lo]``, returns j ≥ lo with ``values[j] ≤ levels[j]``
    and (j = N−1 or ``values[j+1] > levels[j+1]``): eq. (43) holds whatever the data;
    with nested ellipsoids j is the innermost one containing x.
    """
    hi = len(levels) - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if values[mid] <= levels[mid]:
            lo = mid
        else:
            hi = mid - 1
    return lo


@dataclass(frozen=True, eq=False, init=False)
class LookupTable:
    r"""N nested invariant ellipsoids E_j = {xᵀP_jx ≤ α_j} with gains K_j (Algorithm 1).

    The constructor verifies every entry (so every table in memory is certified):
    for j = 0..N−1 the LMI (26) with the stored τ, Q, R, every constraint row (27),
    and for j ≥ 1 the point inclusion x_j ∈ E_j (33b) and the nesting X_j ⪯ X_{j−1}
    (42), with X_j = α_j P_j⁻¹ recomputed from the stored P_j and α_j (the numbers the
    online look-up uses). Normally built by :func:`design_offline_table` or
    :meth:`load`.

    Parameters
    ----------
    system : LureSystem
    constraints : Constraints
    P : array_like, shape (N, n, n)
    K : array_like, shape (N, m, n)
        Gains of u = K_j x (the paper's sign).
    alpha : array_like, shape (N,)
    points : array_like, shape (N − 1, n)
        The states x_1..x_{N−1} of step 2 (E_0 has none).
    tau : float
        The S-procedure multiplier of (26).
    Q, R : array_like
        Stage-cost weights, (n, n) ⪰ 0 and (m, m) ≻ 0.
    alpha_max : float, optional
        The bound used for E_0 (Remark 3), kept as metadata.
    solve_time : float
        Wall time of the design, seconds (metadata).

    Attributes
    ----------
    X : ndarray, shape (N, n, n)
        α_j P_j⁻¹, so E_j = {xᵀX_j⁻¹x ≤ 1}.
    certificates : tuple of Certificate
        The verified margins of each entry.

    Raises
    ------
    DimensionError
        If the arrays do not match the system or each other.
    VerificationError
        If an entry fails verification (the message names j).
    """

    system: LureSystem
    constraints: Constraints
    P: FloatArray
    K: FloatArray
    alpha: FloatArray
    X: FloatArray
    points: FloatArray
    tau: float
    Q: FloatArray
    R: FloatArray
    certificates: tuple[Certificate, ...]
    alpha_max: float | None
    solve_time: float

    def __init__(
        self,
        system: LureSystem,
        constraints: Constraints,
        *,
        P: ArrayLike,
        K: ArrayLike,
        alpha: ArrayLike,
        points: ArrayLike,
        tau: float,
        Q: ArrayLike,
        R: ArrayLike,
        alpha_max: float | None = None,
        solve_time: float = 0.0,
    ) -> None:
        n, m = system.n, system.m
        constraints.check_dimensions(n, m)
        alpha_ = as_vector("alpha", alpha, None)
        N = alpha_.shape[0]
        if N < 1:
            raise DimensionError("a look-up table needs at least one ellipsoid (alpha of length >= 1)")
        P_ = _stack("P", P, (N, n, n))
        K_ = _stack("K", K, (N, m, n))
        pts = np.zeros((0, n)) if N == 1 else as_matrix("points", points, (N - 1, n))
        if np.any(alpha_ <= 0.0):
            raise ArgumentError(f"alpha must be > 0 in every entry, got {alpha_.tolist()}")
        P_ = np.array([as_symmetric(f"P[{j}]", P_[j], n, definite="pd") for j in range(N)])
        X_ = alpha_[:, None, None] * np.linalg.inv(P_)
        X_ = 0.5 * (X_ + np.swapaxes(X_, 1, 2))
        tau_ = positive_scalar("tau", tau)
        Q_ = as_symmetric("Q", Q, n, definite="psd")
        R_ = as_symmetric("R", R, m, definite="pd")
        Qh, Rh = lmi.symmetric_sqrt(Q_), lmi.symmetric_sqrt(R_)
        certs = []
        for j in range(N):
            cert = certify(
                system, constraints, X_[j], K_[j], float(alpha_[j]), tau_, Q_half=Qh, R_half=Rh,
                point=None if j == 0 else pts[j - 1], X_outer=None if j == 0 else X_[j - 1],
            )
            certs.append(cert.require(f"look-up table entry j={j}"))
        amax = None if alpha_max is None else positive_scalar("alpha_max", alpha_max)
        arrays = {"P": P_, "K": K_, "alpha": alpha_, "X": X_, "points": pts, "Q": Q_, "R": R_}
        fields = {"system": system, "constraints": constraints, "tau": tau_, "alpha_max": amax,
                  "certificates": tuple(certs), "solve_time": float(solve_time)}
        fields.update({k: frozen(np.ascontiguousarray(v)) for k, v in arrays.items()})
        for name, val in fields.items():
            object.__setattr__(self, name, val)

    # -- queries ----------------------------------------------------------------------
    @property
    def n_ellipsoids(self) -> int:
        """N, the number of entries."""
        return int(self.alpha.shape[0])

    @property
    def levels(self) -> FloatArray:
        """``α_j (1 + BOUNDARY_RTOL)``: the thresholds of the membership test of the look-up."""
        return self.alpha * (1.0 + BOUNDARY_RTOL)

    @property
    def margins(self) -> list[dict[str, float | None]]:
        """The verification margins of each entry."""
        return [c.as_dict() for c in self.certificates]

    def ellipsoid(self, j: int) -> Ellipsoid:
        """E_j as an :class:`~lurempc.Ellipsoid`."""
        return Ellipsoid(self.P[j], float(self.alpha[j]))

    @property
    def ellipsoids(self) -> tuple[Ellipsoid, ...]:
        """E_0..E_{N−1}."""
        return tuple(self.ellipsoid(j) for j in range(self.n_ellipsoids))

    def index(self, x: ArrayLike) -> int:
        """The index j of eq. (43) for state x (n,), found by bisection (Algorithm 2, step 1).

        Raises
        ------
        OutsideRegionError
            If x is not in E_0 (no entry of the table is certified there).
        """
        x_ = as_vector("x", x, self.system.n)
        N, n = self.n_ellipsoids, self.system.n
        values = ((self.P.reshape(N * n, n) @ x_).reshape(N, n) @ x_).tolist()  # as OfflineMPC.law
        levels = self.levels.tolist()
        if not values[0] <= levels[0]:
            raise OutsideRegionError(
                f"state {x_.tolist()} lies outside the outer ellipsoid E_0 "
                f"(xᵀP_0x = {values[0]:.6g} > α_0 = {levels[0]:.6g}); the table certifies nothing there"
            )
        return bisect_index(values, levels)

    def input(self, x: ArrayLike) -> FloatArray:
        """u = K_j x with j = :meth:`index` (x), shape (m,)."""
        x_ = as_vector("x", x, self.system.n)
        return self.K[self.index(x_)] @ x_

    def controller(self, *, sample_time: SampleTime = None) -> OfflineMPC:
        """Algorithm 2 on this table, see :class:`~lurempc.control.OfflineMPC`."""
        from ..control.offline_mpc import OfflineMPC

        return OfflineMPC(self, sample_time=sample_time)

    # -- storage ----------------------------------------------------------------------
    def save(self, path: str | PathLike[str]) -> Path:
        """Write the table as versioned JSON (see :mod:`lurempc.table_io`); returns the path."""
        from ..table_io import save_table

        return save_table(self, path)

    @classmethod
    def load(cls, path: str | PathLike[str], *, system: LureSystem | None = None,
             constraints: Constraints | None = None) -> LookupTable:
        """Read and re-verify a table written by :meth:`save` (see :mod:`lurempc.table_io`).

        ``system`` and ``constraints``, if given, must equal the ones stored in the file.

        Raises
        ------
        TableFormatError
            If the file is malformed, of an unknown version, or fails re-verification.
        """
        from ..table_io import load_table

        return load_table(path, system=system, constraints=constraints)

    def to_c(self, path: str | PathLike[str], *, prefix: str = "lurempc") -> tuple[Path, Path]:
        """Write a dependency-free C99 source/header pair (see :mod:`lurempc.export_c`)."""
        from ..export_c import export_c

        return export_c(self, path, prefix=prefix)

    def __repr__(self) -> str:
        return (f"LookupTable(N={self.n_ellipsoids}, n={self.system.n}, m={self.system.m}, "
                f"tau={self.tau:g}, alpha=[{self.alpha[0]:.4g} .. {self.alpha[-1]:.4g}])")


def _stack(name: str, value: ArrayLike, shape: tuple[int, int, int]) -> FloatArray:
    arr = as_float_array(name, value)
    if arr.shape != shape:
        raise DimensionError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def _alpha_shape(P: FloatArray, alpha: float) -> FloatArray:
    """X = α P⁻¹ (symmetrised), as the table recomputes it from the stored P and α."""
    X = alpha * np.linalg.inv(P)
    return 0.5 * (X + X.T)
