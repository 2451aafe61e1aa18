r"""Problem (33) as conic data handed straight to Clarabel, built once (internal).

Clarabel solves ``min qᵀz  s.t.  A z + s = b,  s ∈ K``. For the SDP (33) of Theorem 3
the decision vector is ``z = [svec(X), vec(Y), α]`` and every LMI ``F(z) ⪰ 0`` is affine,
``F(z) = F_0 + Σ_j z_j F_j``, so its cone block is ``s = svec(F(z))`` with
``b = svec(F_0)`` and ``A[:, j] = −svec(F_j)``. The matrices F_j are obtained by
evaluating the very LMI functions of :mod:`lurempc.lmi` (the ones the CVXPY
formulation of :func:`lurempc.design.sdp.build_problem` uses) at the unit vectors of z,
so the data are exact. The measured state x_k enters only (33b), and there only the
constant: ``b(x_k) = b_0 + B_x x_k``.

``svec`` is Clarabel's: the upper triangle stacked by columns, off-diagonal entries
times √2, so that ``⟨svec M, svec N⟩ = tr(MN)``.

Two exact simplifications
-------------------------
* A state row (d_i = 0) of (33d), ``[[1 − ε, c_iᵀX], [X c_i, X]] ⪰ 0``, is by a Schur
  complement the scalar inequality ``c_iᵀ X c_i ≤ 1 − ε`` (X ⪰ εI ≻ 0 holds): a
  nonnegative-cone entry instead of a PSD cone.
* ``α ≥ ε`` is implied by the α I_n block of (33c) ⪰ εI and is left out.

Preconditioning (exact)
-----------------------
The problem is handed to the solver in scaled coordinates: for an invertible T and a
scale σ > 0, ``X = σ T X̂ Tᵀ``, ``Y = σ Ŷ Tᵀ``, ``α = σ α̂``; each LMI F ⪰ 0 is replaced
by ``Γᵀ F Γ / σ ⪰ 0`` with ``Γ = blockdiag(I, T⁻ᵀ, I)`` on the rows that carry X, then
by the congruence ``diag(√σ, I)`` when it has a leading constant entry ((33b), (33d)),
and a scalar row is multiplied by σ. Congruence by an invertible matrix and
multiplication by a positive number map each cone onto itself, so the feasible set and
the minimiser, mapped back, are unchanged, margins included. With T Tᵀ the shape
of an earlier solution and σ the previous α, the scaled unknowns are of order one: the
interior-point method needs fewer iterations, and its relative accuracy follows the
solution as it shrinks towards the origin. T changes rarely (a new solver setup); σ
changes at every solve and only rescales rows of A and b in place.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cache
from typing import Any

import clarabel
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .. import lmi
from .._solver import CLARABEL_STATUS, clarabel_settings
from .._validation import FloatArray, symmetric
from ..certify import SOLVE_MARGIN
from ..constraints import Constraints
from ..system import LureSystem

__all__ = ["ConicSolution", "Problem33", "svec", "smat", "congruence_matrix"]

_SQRT2 = float(np.sqrt(2.0))

_FORCED_SETTINGS = {"presolve_enable": False, "chordal_decomposition_enable": False, "input_sparse_dropzeros": False}
"""Needed for in-place data updates (``solver.update(b=...)``)."""

DEFAULT_SETTINGS = {
    "verbose": False,
    "iterative_refinement_enable": False,
    "tol_gap_abs": 1e-7,
    "tol_gap_rel": 1e-7,
    "max_step_fraction": 0.98,
}
"""Defaults that the caller's settings override (feasibility tolerances stay at 1e-8).

* Iterative refinement of the KKT solves is off: on (33) it changes neither the
  iterations nor the margins the verification sees, and costs about 15 % of the time.
* Duality-gap tolerances 1e-7 instead of 1e-8: α_k is then optimal to 1e-7 relatively.
  At 1e-8 about one solve in ten on the robot arm stalls at a gap of 1–3e-8 and is
  reported "AlmostSolved" (which the controller treats as a failure); at 1e-7 about
  one in seventy.
* Step fraction 0.98 instead of 0.99: about 10 % fewer iterations on the robot arm
  (21 closed-loop runs, 348 solves: 4221 iterations and 1 such fallback, against 4683
  and 5 at 0.99)."""


@cache
def _triu(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of Clarabel's svec order (upper triangle by columns)."""
    r, c = np.tril_indices(k)  # the lower triangle by rows is the upper triangle by columns
    c.setflags(write=False)
    r.setflags(write=False)
    return c, r


def svec(M: FloatArray) -> FloatArray:
    """Clarabel's ``svec`` of a symmetric (k, k) matrix, or of a stack (..., k, k)."""
    k = M.shape[-1]
    i, j = _triu(k)
    return M[..., i, j] * np.where(i == j, 1.0, _SQRT2)


def smat(v: FloatArray, k: int) -> FloatArray:
    """Inverse of :func:`svec` for a vector of length k(k+1)/2."""
    i, j = _triu(k)
    w = v / np.where(i == j, 1.0, _SQRT2)
    M = np.zeros((k, k))
    M[i, j] = w
    M[j, i] = w
    return M


def congruence_matrix(Gamma: FloatArray) -> FloatArray:
    """The matrix S with ``svec(Γᵀ M Γ) = S svec(M)`` for every symmetric M (k, k)."""
    k = Gamma.shape[0]
    d = k * (k + 1) // 2
    basis = np.stack([smat(e, k) for e in np.eye(d)])
    return svec(Gamma.T @ basis @ Gamma).T


@dataclass(frozen=True, eq=False)
class ConicSolution:
    """One solve of (33): status in CVXPY's words, the unknowns, and solver statistics."""

    status: str
    X: FloatArray | None
    Y: FloatArray | None
    alpha: float | None
    solver_time: float
    iterations: int
    K: FloatArray | None = None
    """K = Y X⁻¹ (None if X is singular or missing)."""

    def __post_init__(self) -> None:
        if self.K is None and self.X is not None and self.Y is not None:
            try:
                K = np.linalg.solve(self.X, self.Y.T).T
            except np.linalg.LinAlgError:
                return
            object.__setattr__(self, "K", K)


class Problem33:
    """The SDP (33) for one plant, ready to be re-solved for any measured state.

    Cones, in order: the state rows of (33d) as scalars ``1 − ε − c_iᵀXc_i ≥ 0``; (33c)
    ⪰ εI; the other rows of (33d) with right-hand side 1 − ε; (33b) for x_k/√(1 − ε);
    X ⪰ εI; ε = ``SOLVE_MARGIN``, rows from ``constraints.lmi_rows()``. The feasible set
    is that of :func:`~lurempc.design.sdp.build_problem` with ``objective="min_alpha"``,
    ``with_point=True`` (see the module notes for the two exact simplifications).

    Parameters
    ----------
    settings : dict, optional
        Clarabel settings (``DefaultSettings`` attribute names). Presolve, chordal
        decomposition and dropping structural zeros are always off (in-place updates).
    """

    def __init__(
        self,
        system: LureSystem,
        constraints: Constraints,
        *,
        tau: float,
        Q_half: FloatArray,
        R_half: FloatArray,
        settings: dict[str, Any] | None = None,
    ) -> None:
        n, m, p = system.n, system.m, system.p
        self.n, self.m = n, m
        self._dX = n * (n + 1) // 2
        self.n_vars = self._dX + m * n + 1
        eps = SOLVE_MARGIN
        C, D = constraints.lmi_rows()
        state_rows = [i for i in range(C.shape[0]) if not np.any(D[i])]
        other_rows = [i for i in range(C.shape[0]) if np.any(D[i])]

        def cost(X: Any, Y: Any, a: Any) -> Any:
            return lmi.cost_decrease(system, Q_half, R_half, X, Y, a, tau) - eps * np.eye(2 * n + p + m)

        def state_row(X: Any, Y: Any, a: Any, c: FloatArray) -> Any:
            return np.array([[1.0 - eps - c @ X @ c]])

        # (kind, size, lead, map): "lin" blocks are scalar inequalities (all of them first,
        # as one nonnegative cone), "psd" blocks LMIs whose rows lead..lead+n-1 carry X.
        blocks: list[tuple[str, int, int, Any]] = []
        blocks += [("lin", 1, 0, lambda X, Y, a, c=C[i]: state_row(X, Y, a, c)) for i in state_rows]
        blocks.append(("psd", 2 * n + p + m, 0, cost))
        blocks += [
            ("psd", n + 1, 1, lambda X, Y, a, c=C[i], d=D[i]: lmi.constraint_row(c, d, X, Y, rhs=1.0 - eps))
            for i in other_rows
        ]
        blocks.append(("psd", n + 1, 1, lambda X, Y, a: lmi.point_inclusion(np.zeros(n), X)))
        blocks.append(("psd", n, 0, lambda X, Y, a: X - eps * np.eye(n)))
        self.blocks = [(kind, size, lead) for kind, size, lead, _ in blocks]
        self._n_lin = len(state_rows)
        self._point_block = len(blocks) - 2
        data = [self._affine(f) for *_, f in blocks]
        self.b0 = np.concatenate([b for b, _ in data])
        self.G = np.vstack([g for _, g in data])  # s = b0 + G z
        # (33b): the constant of [[1, x'/r], [x/r, X]], r = sqrt(1 - eps), is linear in x.
        start = sum(self._block_dim(k) for k in range(self._point_block))
        stop = start + self._block_dim(self._point_block)
        zero_X = np.zeros((n, n))
        Bp = np.stack(
            [
                svec(lmi.point_inclusion(e / np.sqrt(1.0 - eps), zero_X))
                - svec(lmi.point_inclusion(np.zeros(n), zero_X))
                for e in np.eye(n)
            ],
            axis=1,
        )
        self.Bx = np.zeros((self.b0.size, n))
        self.Bx[start:stop] = Bp
        # Exponents e of the per-solve row weights σ^e (see solve): σ for the scalar rows,
        # the congruence by diag(√σ, I) for the blocks with a leading constant entry.
        expo = []
        for kind, size, lead in self.blocks:
            if kind == "lin":
                expo.append(np.ones(size))
            else:
                i, j = _triu(size)
                lead_entry = (i < lead).astype(float) + (j < lead).astype(float)
                expo.append(0.5 * lead_entry)
        self._expo = np.concatenate(expo)
        self.q = np.zeros(self.n_vars)
        self.q[-1] = 1.0
        self._settings = dict(settings or {})
        self._solver: Any = None
        self.set_preconditioner(np.eye(n))

    # -- data -------------------------------------------------------------------------
    def _unpack(self, z: FloatArray) -> tuple[FloatArray, FloatArray, float]:
        X = smat(z[: self._dX], self.n)
        Y = z[self._dX : -1].reshape(self.m, self.n)
        return X, Y, float(z[-1])

    def _affine(self, f: Any) -> tuple[FloatArray, FloatArray]:
        F0 = f(*self._unpack(np.zeros(self.n_vars)))
        cols = [svec(f(*self._unpack(e)) - F0) for e in np.eye(self.n_vars)]
        return svec(F0), np.stack(cols, axis=1)

    def _block_dim(self, k: int) -> int:
        kind, size, _ = self.blocks[k]
        return size if kind == "lin" else size * (size + 1) // 2

    def constant(self, x: FloatArray) -> FloatArray:
        """``b(x) = b_0 + B_x x`` in the original coordinates."""
        return self.b0 + self.Bx @ x

    def lmi_values(self, z: FloatArray, x: FloatArray | None = None) -> list[FloatArray]:
        """The matrices F(z) of every cone at the state x (default 0), from ``b(x) + G z``."""
        s = self.constant(np.zeros(self.n) if x is None else x) + self.G @ z
        out, start = [], 0
        for k, (kind, size, _) in enumerate(self.blocks):
            d = self._block_dim(k)
            out.append(s[start : start + d].reshape(1, 1) if kind == "lin" else smat(s[start : start + d], size))
            start += d
        return out

    def pack(self, X: FloatArray, Y: FloatArray, alpha: float) -> FloatArray:
        """z = [svec(X), vec(Y), α] (row-major Y)."""
        return np.concatenate([svec(symmetric(X)), np.asarray(Y, float).reshape(-1), [alpha]])

    # -- preconditioning --------------------------------------------------------------
    def set_preconditioner(self, T: FloatArray) -> None:
        """Use the coordinates X = σ T X̂ Tᵀ, Y = σ Ŷ Tᵀ, α = σ α̂ (see the module notes).

        Rebuilds the Clarabel solver (one setup); σ is chosen per solve.
        """
        n, m = self.n, self.m
        Ti = np.linalg.inv(T)
        self._L = sla.block_diag(congruence_matrix(T.T), np.kron(np.eye(m), T), np.eye(1))
        congr = []
        for kind, size, lead in self.blocks:
            if kind == "lin":
                congr.append(np.eye(1))
            else:
                Gamma = sla.block_diag(np.eye(lead), Ti.T, np.eye(size - lead - n))
                congr.append(congruence_matrix(Gamma))
        Dc = sla.block_diag(*congr)
        self._b0 = Dc @ self.b0
        self._Bx = Dc @ self.Bx
        A = sp.csc_matrix(-(Dc @ self.G @ self._L))
        A.sort_indices()
        self._A_data, self._A_rows = A.data.copy(), A.indices.copy()
        self._weights_for: float | None = None
        cones: list[Any] = [clarabel.NonnegativeConeT(self._n_lin)] if self._n_lin else []
        cones += [clarabel.PSDTriangleConeT(size) for kind, size, _ in self.blocks if kind == "psd"]
        P = sp.csc_matrix((self.n_vars, self.n_vars))
        q = self._L.T @ self.q
        self._solver = clarabel.DefaultSolver(P, q, A, self._b0, cones, self._make_settings())
        if not self._solver.is_data_update_allowed():  # pragma: no cover - guarded by _FORCED_SETTINGS
            raise RuntimeError("Clarabel refuses in-place data updates with these settings")

    def _make_settings(self) -> Any:
        return clarabel_settings(DEFAULT_SETTINGS, self._settings, _FORCED_SETTINGS)

    # -- solve ------------------------------------------------------------------------
    def solve(self, x: FloatArray, *, scale: float = 1.0) -> ConicSolution:
        """Solve (33) for the measured state x (n,), with σ = ``scale`` > 0."""
        w = scale**self._expo
        b = w * (self._b0 + self._Bx @ x) / scale
        if self._weights_for != scale:
            self._solver.update(A=w[self._A_rows] * self._A_data)
            self._weights_for = scale
        self._solver.update(b=b)
        t0 = time.perf_counter()
        sol = self._solver.solve()
        elapsed = time.perf_counter() - t0
        status = CLARABEL_STATUS.get(str(sol.status), "solver_error")
        iters = int(sol.iterations)
        solver_time = float(getattr(sol, "solve_time", elapsed))
        if status not in ("optimal", "optimal_inaccurate"):
            return ConicSolution(status, None, None, None, solver_time, iters)
        z = scale * (self._L @ np.asarray(sol.x, dtype=float))
        if not np.all(np.isfinite(z)):
            return ConicSolution("solver_error", None, None, None, solver_time, iters)
        X, Y, alpha = self._unpack(z)
        return ConicSolution(status, X, Y, alpha, solver_time, iters)
