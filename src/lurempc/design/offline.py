r"""Algorithm 1: a look-up table of nested, invariant ellipsoids (Sec. 7).

Offline, for j = 0..N−1:

* j = 0: problem (31), maximise log det X s.t. (26), (27) (and α ≤ α_max, Remark 3),
  giving the largest ellipsoid E_0 = {xᵀP_0x ≤ α_0} and the gain K_0;
* j ≥ 1: problem (33) at a state x_j in the interior of E_{j−1}, minimise α s.t.
  (33b) x_j ∈ E_j, (33c) = (26), (33d) = (27), with the nesting LMI (42)
  X_j ⪯ X_{j−1}, so E_j ⊆ E_{j−1}.

One CVXPY problem (:func:`lurempc.design.sdp.build_problem`, DPP) is built for all
j ≥ 1 and re-solved with its parameters ``point`` = x_j and ``X_outer`` = X_{j−1}.
Every entry is verified independently (:func:`lurempc.certify.certify`: the decrease
LMI (26), the constraint rows, x_j ∈ E_j, and E_j ⊆ E_{j−1}) before the table is
returned. Algorithm 2 (the online look-up) is :class:`lurempc.control.OfflineMPC`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .. import lmi
from .._validation import FloatArray, as_float_array, as_matrix, as_symmetric, as_vector, frozen, positive_scalar
from ..certify import Certificate, certify
from ..constraints import Constraints
from ..ellipsoid import Ellipsoid
from ..errors import ArgumentError, DimensionError, OutsideRegionError
from ..system import LureSystem
from . import sdp
from .ellipsoid_design import check_problem, max_volume_design

if TYPE_CHECKING:  # no runtime import of lurempc.control: it imports this module
    from ..control.base import SampleTime
    from ..control.offline_mpc import OfflineMPC

__all__ = ["LookupTable", "design_offline_table", "bisect_index", "BOUNDARY_RTOL", "FIRST_POINT_FRACTION"]

BOUNDARY_RTOL = 1e-9
"""Relative tolerance of the membership test of the look-up: x counts as in E_j when
``xᵀP_jx ≤ α_j (1 + BOUNDARY_RTOL)``. It makes a state located on the boundary of
E_{j+1} by an event detector (to ~1e-12) count as inside, so the switch happens. The
rows are solved with a back-off of ``SOLVE_MARGIN`` = 1e-7 ≫ 1e-9 but verified only to
``ROW_TOL`` (≤ 1 + 1e-9), so a state that much outside E_j keeps every row ≤ 1 + 2e-9."""

FIRST_POINT_FRACTION = 0.999
"""Default x_1 = FIRST_POINT_FRACTION × (the boundary point of E_0 along ``direction``).
The paper puts x_1 on the boundary; with the solver's back-off on (33b) and (42) a point
exactly on ∂E_0 is infeasible, so it is moved just inside."""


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
    def load(cls, path: str | PathLike[str]) -> LookupTable:
        """Read and re-verify a table written by :meth:`save` (see :mod:`lurempc.table_io`).

        Raises
        ------
        TableFormatError
            If the file is malformed, of an unknown version, or fails re-verification.
        """
        from ..table_io import load_table

        return load_table(path)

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


def _default_points(E0: Ellipsoid, N: int, direction: ArrayLike | None) -> FloatArray:
    """The paper's schedule x_j = ((N − j + 1)/N) x_1, x_1 near ∂E_0 along ``direction``."""
    if direction is None:
        d = np.linalg.eigh(E0.shape_matrix)[1][:, -1]  # the major axis of E_0
    else:
        d = as_vector("direction", direction, E0.n)
    if not np.any(d != 0.0):
        raise ArgumentError("direction must be a nonzero vector of length n")
    x1 = FIRST_POINT_FRACTION * E0.boundary_point(d)
    j = np.arange(1, N)
    return ((N - j + 1) / N)[:, None] * x1[None, :]


def design_offline_table(
    system: LureSystem,
    constraints: Constraints,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    tau: float,
    n_ellipsoids: int = 15,
    points: ArrayLike | None = None,
    direction: ArrayLike | None = None,
    alpha_max: float | None = None,
    solver_options: dict[str, Any] | None = None,
) -> LookupTable:
    r"""Nested invariant ellipsoids and gains for offline robust NMPC (Algorithm 1).

    E_0 solves (31) (maximal volume, α ≤ α_max if given); for j = 1..N−1, E_j solves
    (33) at x_j with the nesting (42) X_j ⪯ X_{j−1}. On E_j the law u = K_j x keeps
    every constraint, E_j is invariant, and xᵀP_jx bounds the cost from x for every γ
    in the sector (Theorem 4). The table is verified entry by entry before it is
    returned.

    Parameters
    ----------
    system : LureSystem
    constraints : Constraints
    Q : array_like, shape (n, n)
        Stage-cost weight, symmetric ⪰ 0.
    R : array_like, shape (m, m)
        Stage-cost weight, symmetric ≻ 0.
    tau : float
        S-procedure multiplier of (26) (e.g. from Theorem 2's τ search).
    n_ellipsoids : int
        N ≥ 1, default 15 (the paper's example).
    points : array_like, shape (N − 1, n), optional
        The states x_1..x_{N−1} of step 2; x_j must lie in the interior of E_{j−1}.
        Default: the paper's schedule x_j = ((N − j + 1)/N) x_1 with x_1 =
        ``FIRST_POINT_FRACTION`` (0.999) times the boundary point of E_0 along
        ``direction``.
    direction : array_like, shape (n,), optional
        Direction of x_1 for the default schedule (its sign is immaterial: every
        ellipsoid is centred). Default: the major axis of E_0 (the eigenvector of X_0
        for its largest eigenvalue), so that x_1 is the point of E_0 farthest from the
        origin and the x_j span E_0's longest extent; this choice does not depend on
        how the states are ordered or scaled by hand. Pass the direction of the
        initial states you expect (e.g. ``x0``) to tailor the table to them. Not with
        ``points``.
    alpha_max : float, optional
        Bound α_0 ≤ α_max for E_0 (Remark 3).
    solver_options : dict, optional
        Passed to Clarabel.

    Returns
    -------
    LookupTable

    Raises
    ------
    InfeasibleError
        If (31) or (33) at step j has no solution (the message names j).
    OutsideRegionError
        If a given x_j is not in the interior of E_{j−1} (the message names j).
    VerificationError
        If a solution fails the independent check (the message names j).
    DimensionError, ValueError
        For bad arguments (shapes, N < 1, both ``points`` and ``direction``).

    See Also
    --------
    lurempc.control.OfflineMPC : Algorithm 2, the online look-up.
    design_terminal_region : problem (31) alone (Theorem 2).

    Examples
    --------
    >>> import lurempc as lm
    >>> arm = lm.examples.flexible_link_arm()
    >>> table = design_offline_table(arm.system, arm.constraints, arm.Q, arm.R,
    ...                              tau=2.68, n_ellipsoids=15, alpha_max=5.0)
    >>> table.n_ellipsoids, table.index(arm.x0), bool(table.alpha[-1] < 0.05)
    (15, 0, True)
    """
    t0 = time.perf_counter()
    check_problem(system, constraints)
    n = system.n
    if isinstance(n_ellipsoids, bool) or not isinstance(n_ellipsoids, (int, np.integer)) or n_ellipsoids < 1:
        raise ArgumentError(f"n_ellipsoids must be an integer >= 1, got {n_ellipsoids!r}")
    N = int(n_ellipsoids)
    if points is not None and direction is not None:
        raise ArgumentError("pass either points= (all x_j) or direction= (the default schedule), not both")
    user_points = None
    if points is not None:
        user_points = as_matrix("points", points, (None, n))
        if user_points.shape[0] != N - 1:
            raise DimensionError(
                f"points must have N - 1 = {N - 1} rows (x_1..x_{N - 1}) for n_ellipsoids={N}, "
                f"got {user_points.shape[0]}; pass n_ellipsoids={user_points.shape[0] + 1}"
            )
    tau_ = positive_scalar("tau", tau)
    Q_ = as_symmetric("Q", Q, n, definite="psd")
    R_ = as_symmetric("R", R, system.m, definite="pd")
    amax = None if alpha_max is None else positive_scalar("alpha_max", alpha_max)
    Qh, Rh = lmi.symmetric_sqrt(Q_), lmi.symmetric_sqrt(R_)

    outer = max_volume_design(system, constraints, tau=tau_, theorem="Algorithm 1, j=0 (problem 31)",
                              Q_half=Qh, R_half=Rh, alpha_max=amax, solver_options=solver_options)
    pts = _default_points(outer.ellipsoid, N, direction) if user_points is None else user_points
    Ps, Ks, alphas = [outer.P], [outer.K], [outer.alpha]
    X_prev = _alpha_shape(outer.P, outer.alpha)
    if N > 1:
        lp = sdp.build_problem(system, constraints, tau=tau_, objective="min_alpha", Q_half=Qh,
                               R_half=Rh, with_point=True, with_nesting=True)
        for j in range(1, N):
            xj = pts[j - 1]
            s = float(xj @ np.linalg.solve(X_prev, xj))
            if not s < 1.0:
                raise OutsideRegionError(
                    f"Algorithm 1, step j={j}: x_{j} = {xj.tolist()} is not in the interior of "
                    f"E_{j - 1} (x_jᵀX_{j - 1}⁻¹x_j = {s:.6g} >= 1); choose points closer to the origin"
                )
            lp.point.value = xj  # type: ignore[union-attr]
            lp.X_outer.value = X_prev  # type: ignore[union-attr]
            what = f"Algorithm 1, j={j} (problem 33 with nesting 42, x_j={np.round(xj, 6).tolist()})"
            sdp.solve(lp, what=what, solver_options=solver_options)
            X, K, a = sdp.values(lp)
            P = a * np.linalg.inv(X)
            P = 0.5 * (P + P.T)
            X = _alpha_shape(P, a)
            certify(system, constraints, X, K, a, tau_, Q_half=Qh, R_half=Rh, point=xj,
                    X_outer=X_prev).require(what)
            Ps.append(P)
            Ks.append(K)
            alphas.append(a)
            X_prev = X
    return LookupTable(
        system, constraints, P=np.array(Ps), K=np.array(Ks), alpha=np.array(alphas), points=pts,
        tau=tau_, Q=Q_, R=R_, alpha_max=amax, solve_time=time.perf_counter() - t0,
    )


def _alpha_shape(P: FloatArray, alpha: float) -> FloatArray:
    """X = α P⁻¹ (symmetrised), as the table recomputes it from the stored P and α."""
    X = alpha * np.linalg.inv(P)
    return 0.5 * (X + X.T)
