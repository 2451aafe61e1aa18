r"""Solver-independent verification of the certificates the library returns.

A solver reporting "optimal" is not a proof. Before a design, a table entry or an
online gain is returned, the LMIs are evaluated with NumPy at the returned numbers
(X, K, α, τ, with Y recomputed as K X so that the gain actually returned is the one
checked) and their eigenvalues are tested against the stated margins below.

Margins
-------
``SOLVE_MARGIN``
    Strict LMIs (9), (26), (33c) are imposed in the solver as ``M ⪰ SOLVE_MARGIN · I``
    and the constraint rows (10)/(27) with right-hand side ``1 − SOLVE_MARGIN``; the
    point inclusion (33b) and the nesting (42) with the same back-off. This absorbs
    the interior-point solver's feasibility error (≈ 1e-8 relative for Clarabel).
``STRICT_TOL``
    A strict LMI M ≻ 0 is accepted when ``λ_min(D^{-1/2} M D^{-1/2}) ≥ STRICT_TOL`` with
    D = diag(M) (> 0 is necessary): a margin relative to M's own scale, so that it does
    not depend on the units of the states.
``ROW_TOL``
    A row is accepted when ``(c_i + Kᵀ d_i)ᵀ X (c_i + Kᵀ d_i) ≤ 1 + ROW_TOL``; the same
    tolerance applies to ``x_kᵀ X⁻¹ x_k ≤ 1`` and, relative to ‖X_{j−1}‖, to nesting.
``BOUNDARY_RTOL``
    The membership test of the look-up of Algorithm 2: x counts as in E_j when
    ``xᵀP_jx ≤ α_j (1 + BOUNDARY_RTOL)``.

The rows checked are the constraints given *and* the sector's range ``|(Hx)_i| ≤ z_max[i]``
of the plant (:meth:`~lurempc.LureSystem.range_rows`): a certificate is valid only where
the sector holds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from . import _verify33, lmi
from ._validation import FloatArray, symmetric
from .constraints import Constraints
from .errors import ArgumentError, VerificationError
from .system import LureSystem

__all__ = [
    "Certificate",
    "certify",
    "row_values",
    "scaled_min_eigenvalue",
    "SOLVE_MARGIN",
    "STRICT_TOL",
    "ROW_TOL",
    "BOUNDARY_RTOL",
    "OnlineVerifier",
    "scaled_certificate",
]

SOLVE_MARGIN = 1e-7
"""Back-off of the strict LMIs and the rows in every solve (see the module notes)."""
STRICT_TOL = 1e-10
"""Smallest accepted scaled eigenvalue of a strict LMI at a solution."""
ROW_TOL = 1e-9
"""Largest accepted excess of a row value, a point inclusion or a nesting over 1."""
BOUNDARY_RTOL = 1e-9
"""Relative tolerance of the look-up's membership test. It makes a state located on the
boundary of E_{j+1} by an event detector (to ~1e-12) count as inside, so the switch happens.
The rows are solved with a back-off of ``SOLVE_MARGIN`` = 1e-7 ≫ 1e-9 but verified only to
``ROW_TOL`` (≤ 1 + 1e-9), so a state that much outside E_j keeps every row ≤ 1 + 2e-9."""


@dataclass(frozen=True)
class Certificate:
    """The margins of a verified certificate (all ≥ 0 up to the stated tolerances).

    Attributes
    ----------
    decrease_margin : float
        λ_min of LMI (9) or (26) at the solution, scaled by its diagonal
        (``λ_min(D^{-1/2} M D^{-1/2})``, D = diag(M)); must be ≥ STRICT_TOL.
    row_margin : float
        ``1 − max_i (c_i + Kᵀd_i)ᵀ X (c_i + Kᵀd_i)``; must be ≥ −ROW_TOL.
    shape_margin : float
        λ_min(X); must be > 0.
    inclusion_margin : float or None
        ``1 − x_kᵀ X⁻¹ x_k`` for the point of (33b), if any; must be ≥ −ROW_TOL.
    nesting_margin : float or None
        ``1 − λ_max(L⁻¹ X_j L⁻ᵀ)`` with X_{j−1} = L Lᵀ, for (42), if any; must be
        ≥ −ROW_TOL (then E_j ⊆ E_{j−1} up to that relative tolerance in every direction).
    """

    decrease_margin: float
    row_margin: float
    shape_margin: float
    inclusion_margin: float | None = None
    nesting_margin: float | None = None

    def __post_init__(self) -> None:
        for name in _MARGIN_NAMES:  # not asdict(self): it deep-copies, at every online step
            value = getattr(self, name)
            if value is None and name in ("inclusion_margin", "nesting_margin"):
                continue
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise ArgumentError(f"Certificate: {name} must be a number, got {value!r}")
            object.__setattr__(self, name, float(value))

    @property
    def ok(self) -> bool:
        """Whether every margin meets its tolerance."""
        return not self.failures()

    def failures(self) -> list[str]:
        """Names of the margins that fail their tolerance."""
        bad = []
        if not self.decrease_margin >= STRICT_TOL:
            bad.append("decrease_margin")
        if not self.row_margin >= -ROW_TOL:
            bad.append("row_margin")
        if not self.shape_margin > 0.0:
            bad.append("shape_margin")
        if self.inclusion_margin is not None and not self.inclusion_margin >= -ROW_TOL:
            bad.append("inclusion_margin")
        if self.nesting_margin is not None and not self.nesting_margin >= -ROW_TOL:
            bad.append("nesting_margin")
        return bad

    def as_dict(self) -> dict[str, float | None]:
        return asdict(self)

    def require(self, what: str) -> Certificate:
        """Return self, or raise :class:`VerificationError` naming the failed margins."""
        bad = self.failures()
        if bad:
            raise VerificationError(
                f"{what}: the numerical solution fails verification ({', '.join(bad)}): "
                f"{self.as_dict()}. The solver's answer is not a certificate; "
                "try a different tau or check the problem data.",
                margins={k: v for k, v in self.as_dict().items() if v is not None},
            )
        return self


_MARGIN_NAMES = tuple(f.name for f in fields(Certificate))


def row_values(constraints: Constraints, X: FloatArray, K: FloatArray, system: LureSystem | None = None) -> FloatArray:
    """``(c_i + Kᵀ d_i)ᵀ X (c_i + Kᵀ d_i)`` for every row i: the squared support (Lemma 1, eq. 7).

    With ``system``, the rows of its sector's range follow those of ``constraints``.
    """
    W = constraints.closed_loop_rows(K)
    if system is not None and system.has_range:
        W = np.vstack([W, system.range_rows()])
    return np.einsum("ij,jk,ik->i", W, X, W)


def certify(
    system: LureSystem,
    constraints: Constraints,
    X: FloatArray,
    K: FloatArray,
    alpha: float,
    tau: float,
    *,
    Q_half: FloatArray | None = None,
    R_half: FloatArray | None = None,
    point: FloatArray | None = None,
    X_outer: FloatArray | None = None,
) -> Certificate:
    """Evaluate the LMIs at a numerical solution, independently of the solver.

    Parameters
    ----------
    X : ndarray, shape (n, n)
    K : ndarray, shape (m, n)
        The gain of u = K x that will be returned (Y = K X is recomputed from it).
    alpha, tau : float
    Q_half, R_half : ndarray, optional
        Square roots of Q and R: check (26) instead of (9).
    point : ndarray, shape (n,), optional
        Check (33b) for this state.
    X_outer : ndarray, shape (n, n), optional
        Check the nesting (42) against this outer shape matrix.

    Returns
    -------
    Certificate
        Call :meth:`Certificate.require` to raise on failure.
    """
    X = symmetric(X)
    Y = K @ X
    if Q_half is None:
        M = lmi.sector_decrease(system, X, Y, alpha, tau)
    else:
        if R_half is None:
            raise ArgumentError("certify: Q_half and R_half go together")
        M = lmi.cost_decrease(system, Q_half, R_half, X, Y, alpha, tau)
    decrease = scaled_min_eigenvalue(M)
    shape = float(np.linalg.eigvalsh(X).min())
    rows = row_values(constraints, X, K, system)
    inclusion = None
    if point is not None:
        inclusion = 1.0 - float(point @ np.linalg.solve(X, point)) if shape > 0 else -np.inf
    nest = None
    if X_outer is not None:
        nest = _nesting_margin(X, X_outer)
    return Certificate(
        decrease_margin=decrease,
        row_margin=1.0 - float(rows.max()),
        shape_margin=shape,
        inclusion_margin=inclusion,
        nesting_margin=nest,
    )


def scaled_min_eigenvalue(M: FloatArray) -> float:
    """``λ_min(D^{-1/2} M D^{-1/2})``, D = diag(M); the smallest diagonal entry if one is ≤ 0."""
    d = np.diag(M)
    if not np.all(d > 0.0):
        return float(d.min())
    s = 1.0 / np.sqrt(d)
    return float(np.linalg.eigvalsh(M * s[:, None] * s[None, :]).min())


def _nesting_margin(X: FloatArray, X_outer: FloatArray) -> float:
    """``1 − λ_max(L⁻¹ X L⁻ᵀ)``, X_outer = L Lᵀ; −inf if X_outer is not positive definite."""
    try:
        L = np.linalg.cholesky(symmetric(X_outer))
    except np.linalg.LinAlgError:
        return -np.inf
    Z = np.linalg.solve(L, np.linalg.solve(L, X).T)
    return 1.0 - float(np.linalg.eigvalsh(symmetric(Z)).max())


class OnlineVerifier:
    r"""The margins of :func:`certify` with the cost LMI (26) and a point, for one plant, faster.

    For the online step of Theorem 3. Same formulas, same eigenvalue tests, same
    tolerances, the same :class:`Certificate`; only the assembly of (26) differs. (26) is
    linear in (X, Y, α) with no constant term, so ``M = Φ [vec X; vec Y; α]`` exactly, with
    the columns of Φ evaluated once by :func:`lurempc.lmi.cost_decrease` at the unit
    vectors of the plain unknowns (no solver coordinates are involved). One eigenvalue
    decomposition of X gives λ_min(X), x_kᵀX⁻¹x_k and X⁻¹. The rows are the constraints and
    the sector's range, as in :func:`certify`. The margins equal those of :func:`certify`
    to rounding (≤ 1e-12 on the arm's candidates).

    :meth:`certify_solution` runs in compiled code where a C compiler exists
    (:mod:`lurempc._verify33`: one call, Jacobi eigenvalues, no code shared with any
    solver; ``note`` says which path is used), else, or if its eigenvalue iteration does
    not converge, with NumPy and LAPACK. The compiled path reuses buffers of the verifier:
    one verifier is not to be shared between threads (a controller owns its own).

    Parameters
    ----------
    system, constraints, tau, Q_half, R_half
        As for :func:`certify` with ``Q_half``, ``R_half`` given.
    """

    def __init__(
        self, system: LureSystem, constraints: Constraints, tau: float, *, Q_half: FloatArray, R_half: FloatArray
    ) -> None:
        n, m = system.n, system.m
        self.n, self.m = n, m
        self._k = 2 * n + system.p + m
        cols = []
        for e in np.eye(n * n + m * n + 1):
            Xe, Ye = e[: n * n].reshape(n, n), e[n * n : -1].reshape(m, n)
            cols.append(np.asarray(lmi.cost_decrease(system, Q_half, R_half, Xe, Ye, e[-1], tau)).ravel())
        self._Phi = np.ascontiguousarray(np.stack(cols, axis=1))  # (k², n² + mn + 1)
        C, D = constraints.C, constraints.D
        if system.has_range:
            R = system.range_rows()
            C, D = np.vstack([C, R]), np.vstack([D, np.zeros((R.shape[0], m))])
        self._C, self._D = np.array(C, dtype=float), np.array(D, dtype=float)
        self._compiled: _verify33.CompiledMargins | None = None
        lib, self.note = _verify33.load_library()
        if lib is not None:
            if self._C.shape[0] < 1:
                self.note = "NumPy and LAPACK (no rows: the compiled verifier needs one)"
            elif max(n, self._k) > _verify33.largest_matrix(lib):
                self.note = (f"NumPy and LAPACK ((26) has size {self._k}, the compiled verifier takes at most "
                             f"{_verify33.largest_matrix(lib)})")  # fmt: skip
            else:
                self._compiled = _verify33.CompiledMargins(lib, self._Phi, self._C, self._D, n, m, self._k)

    def certify(self, X: FloatArray, K: FloatArray, alpha: float, point: FloatArray | None = None) -> Certificate:
        """``certify(system, constraints, X, K, α, τ, Q_half=, R_half=, point=)``."""
        Xs = symmetric(np.asarray(X, dtype=float))
        return self._margins(Xs, np.asarray(K, dtype=float), float(alpha), point, np.linalg.eigh(Xs))[0]

    def certify_solution(
        self, X: FloatArray, Y: FloatArray, alpha: float, point: FloatArray | None = None
    ) -> tuple[FloatArray, Certificate, FloatArray] | None:
        """A solver's (X, Y, α): K = Y X⁻¹ and the margins of (X, K, α) (Y recomputed as K X).

        Returns
        -------
        (K, Certificate, X⁻¹), or None
            None if an entry is not finite or X is not positive definite (no gain exists).
        """
        if self._compiled is not None:
            code, K_c, Xinv_c = self._compiled(X, Y, alpha, point)
            if code in (_verify33.NOT_FINITE, _verify33.NOT_DEFINITE):
                return None
            if code == _verify33.OK:
                d, r, sh, inc = self._compiled.margins
                cert = Certificate(
                    decrease_margin=d, row_margin=r, shape_margin=sh, inclusion_margin=None if point is None else inc
                )
                return K_c, cert, Xinv_c
            # FAILED (the Jacobi method did not converge): LAPACK decides below
        X, Y = np.asarray(X, dtype=float), np.asarray(Y, dtype=float)
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y)) and np.isfinite(alpha)):
            return None
        Xs = symmetric(X)
        lam, V = np.linalg.eigh(Xs)
        if not lam[0] > 0.0:
            return None
        Xinv = (V / lam) @ V.T
        K = Y @ Xinv
        cert, _ = self._margins(Xs, K, float(alpha), point, (lam, V), Xinv)
        return K, cert, Xinv

    def _margins(
        self,
        X: FloatArray,
        K: FloatArray,
        alpha: float,
        point: FloatArray | None,
        eig: tuple[FloatArray, FloatArray],
        Xinv: FloatArray | None = None,
    ) -> tuple[Certificate, FloatArray | None]:
        """The margins of (X, K, α); X⁻¹ from ``eig`` unless given (None if X is not ≻ 0)."""
        M = (self._Phi @ np.concatenate((X.ravel(), (K @ X).ravel(), (alpha,)))).reshape(self._k, self._k)
        d = M.diagonal()
        if np.all(d > 0.0):
            s = 1.0 / np.sqrt(d)
            decrease = float(np.linalg.eigvalsh(s[:, None] * M * s[None, :])[0])
        else:
            decrease = float(d.min())
        lam, V = eig
        shape = float(lam[0])
        W = self._C + self._D @ K
        rows = np.einsum("ij,jk,ik->i", W, X, W)
        if Xinv is None and shape > 0:
            Xinv = (V / lam) @ V.T
        inclusion = None
        if point is not None:
            inclusion = 1.0 - float(np.sum((point @ V) ** 2 / lam)) if shape > 0 else -np.inf
        cert = Certificate(
            decrease_margin=decrease, row_margin=1.0 - float(rows.max()), shape_margin=shape, inclusion_margin=inclusion
        )
        return cert, Xinv


def scaled_certificate(cert: Certificate, s: float) -> Certificate:
    r"""The margins of ``(sX, K, sα)`` at a point x with ``s = xᵀX⁻¹x``, from those of (X, K, α).

    By homogeneity, exactly: (26) is homogeneous of degree one in (X, Y, α) with Y = KX, so
    its diagonally scaled smallest eigenvalue is unchanged; every row value
    ``(c_i + Kᵀd_i)ᵀ(sX)(c_i + Kᵀd_i)`` is s times the old one; ``λ_min(sX) = s λ_min(X)``;
    and x lies on the boundary of ``{xᵀ(sX)⁻¹x ≤ 1}``, so the inclusion (33b) holds with
    equality. For 0 < s ≤ 1 a passing certificate gives a passing one: the scaled previous
    certificate is feasible for (33) at x (Theorem 3 (i)).

    Raises
    ------
    ArgumentError
        If s is not a finite number > 0.
    """
    if not (np.isfinite(s) and s > 0.0):
        raise ArgumentError(f"scaled_certificate: s must be a finite number > 0, got {s!r}")
    return Certificate(
        decrease_margin=cert.decrease_margin,
        row_margin=1.0 - s * (1.0 - cert.row_margin),
        shape_margin=s * cert.shape_margin,
        inclusion_margin=0.0,
        nesting_margin=None,
    )
