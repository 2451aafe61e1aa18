"""Shared machinery of the maximal-volume designs (16) and (31) (internal)."""

from __future__ import annotations

import dataclasses
import time
import warnings
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg as sla
from scipy.optimize import minimize_scalar

from .._validation import FloatArray, positive_scalar
from ..certify import SOLVE_MARGIN, Certificate, certify, row_values
from ..constraints import Constraints
from ..ellipsoid import Ellipsoid
from ..errors import ArgumentError, ArgumentTypeError, InfeasibleError, SolverError, VerificationError
from ..system import LureSystem
from . import sdp
from .result import FeedbackDesign

__all__ = ["max_volume_design", "search_tau", "check_problem", "check_alpha_max", "DEFAULT_TAU_BRACKET"]

DEFAULT_TAU_BRACKET = (1e-2, 1e2)
"""Default bracket of the τ search (searched on a log scale)."""

TAU_GRID_POINTS = 9
TAU_XATOL = 1e-3  # in log10(τ)


ROW_SAFETY = 1.0 - SOLVE_MARGIN
"""Rows above this after a solve are restored exactly by the homogeneity of (9)/(26)."""


def max_volume_design(
    system: LureSystem,
    constraints: Constraints,
    *,
    tau: float,
    theorem: str,
    Q_half: FloatArray | None = None,
    R_half: FloatArray | None = None,
    alpha_max: float | None = None,
    solver_options: dict[str, Any] | None = None,
) -> FeedbackDesign:
    """Solve (16) or (31) for a fixed τ, verify, and return the design.

    The SDP is solved twice: first in coordinates scaled by the constraint rows and a
    balancing of A (:func:`_initial_scaling`), then in the coordinates x = T x̃ with T the Cholesky factor
    of the first solution, where X̃ ≈ I is well conditioned whatever the units of the
    states. Each solution is mapped back, its rows are restored if the solver's error
    left them above 1 − SOLVE_MARGIN (:func:`_restore_rows`), and it is verified in the
    original coordinates; the verified one of larger volume is returned.
    """
    t0 = time.perf_counter()
    what = f"{theorem} (tau={tau:g})"

    def attempt(T: FloatArray) -> _Candidate:
        X, K, alpha, info = _solve_in(system, constraints, T, tau=tau, Q_half=Q_half, R_half=R_half,
                                      alpha_max=alpha_max, solver_options=solver_options, what=what)
        X, alpha = _restore_rows(constraints, X, K, alpha)
        P = _symmetric(alpha * np.linalg.inv(X))
        X = _symmetric(alpha * np.linalg.inv(P))  # verify exactly the numbers returned
        cert = certify(system, constraints, X, K, alpha, tau, Q_half=Q_half, R_half=R_half)
        return _Candidate(X, K, alpha, P, cert, info.status)

    first: _Candidate | None = None
    failure: SolverError | None = None
    for T0 in (_initial_scaling(system, constraints), np.eye(system.n)):
        try:
            first = attempt(T0)
            break
        except SolverError as exc:  # InfeasibleError propagates: the change of variables is exact
            failure = exc
    if first is None:
        raise failure  # type: ignore[misc]
    try:
        second: _Candidate | None = attempt(np.linalg.cholesky(first.X))
    except (SolverError, InfeasibleError, np.linalg.LinAlgError):
        second = None
    verified = [c for c in (first, second) if c is not None and c.certificate.ok]
    if not verified:
        first.certificate.require(what)
    best = max(verified, key=lambda c: float(np.linalg.slogdet(c.X)[1]))
    return FeedbackDesign(
        K=best.K, P=best.P, alpha=best.alpha, X=best.X, tau=float(tau), ellipsoid=Ellipsoid(best.P, best.alpha),
        certificate=best.certificate, theorem=theorem, log_det=float(np.linalg.slogdet(best.X)[1]),
        status=best.status, solve_time=time.perf_counter() - t0,
    )


class _Candidate(NamedTuple):
    X: FloatArray
    K: FloatArray
    alpha: float
    P: FloatArray
    certificate: Certificate
    status: str


def check_problem(system: object, constraints: object) -> None:
    """Raise unless ``system`` is a LureSystem and ``constraints`` fit it."""
    if not isinstance(system, LureSystem):
        raise ArgumentTypeError(f"system must be a LureSystem, got {type(system).__name__}")
    if not isinstance(constraints, Constraints):
        raise ArgumentTypeError(
            f"constraints must be a Constraints object (e.g. Constraints.box(...)), got {type(constraints).__name__}"
        )
    constraints.check_dimensions(system.n, system.m)


def check_alpha_max(alpha_max: float | None) -> float | None:
    """``alpha_max`` as a float (None stays None), above the solver's margin on α."""
    if alpha_max is None:
        return None
    amax = positive_scalar("alpha_max", alpha_max)
    if amax <= 10.0 * SOLVE_MARGIN:
        raise ArgumentError(f"alpha_max must exceed the solver margin 10 * {SOLVE_MARGIN:g}, got {alpha_max!r}")
    return amax


def _symmetric(M: FloatArray) -> FloatArray:
    return 0.5 * (M + M.T)


def _initial_scaling(system: LureSystem, constraints: Constraints) -> FloatArray:
    """A diagonal T that undoes a change of units of the states, for the first solve.

    A constrained state j gets T_jj = 1 / max_i |c_ij| (its bound); the others get the
    diagonal balancing scale of A (SciPy's ``matrix_balance``), expressed relative to
    the constrained states' (geometric mean of the ratios). Without constrained states
    the balancing scales alone are used.
    """
    _, (balance, _) = sla.matrix_balance(system.A, permute=False, separate=True)
    w = np.abs(constraints.C).max(axis=0)
    bounded = w > 0.0
    if not np.any(bounded):
        return np.diag(balance)
    bound_scale = 1.0 / w[bounded]
    ratio = float(np.exp(np.mean(np.log(bound_scale / balance[bounded]))))
    return np.diag(np.where(bounded, 1.0 / np.where(bounded, w, 1.0), balance * ratio))


def _solve_in(system: LureSystem, constraints: Constraints, T: FloatArray, *, tau: float,
              Q_half: FloatArray | None, R_half: FloatArray | None, alpha_max: float | None,
              solver_options: dict[str, Any] | None, what: str) -> tuple[FloatArray, FloatArray, float, Any]:
    """Solve in the coordinates x = T x̃ and map (X, K, α) back: X = T X̃ Tᵀ, K = K̃ T⁻¹.

    The change of variables is exact: the transformed plant is (T⁻¹AT, T⁻¹B, T⁻¹G, HT),
    the rows c_iᵀT, and Q's factor Tᵀ Q^{1/2} (any F with F Fᵀ = TᵀQT serves in (26)).
    """
    Ti = np.linalg.inv(T)
    s = LureSystem(Ti @ system.A @ T, Ti @ system.B, Ti @ system.G, system.H @ T, system.beta)
    c = Constraints(constraints.C @ T, constraints.D)
    Qh = None if Q_half is None else T.T @ Q_half
    lp = sdp.build_problem(s, c, tau=tau, objective="max_volume", Q_half=Qh, R_half=R_half, alpha_max=alpha_max)
    info = sdp.solve(lp, what=what, solver_options=solver_options)
    Xt, Kt, alpha = sdp.values(lp)
    return _symmetric(T @ Xt @ T.T), Kt @ Ti, alpha, info


def _restore_rows(constraints: Constraints, X: FloatArray, K: FloatArray, alpha: float
                  ) -> tuple[FloatArray, float]:
    """Scale (X, α) by θ ≤ 1 so that every row value is ≤ 1 − SOLVE_MARGIN.

    (9) and (26) are homogeneous of degree 1 in (X, Y, α): with Y = K X, θ(X, Y, α)
    keeps them (M ↦ θM), keeps K and P = αX⁻¹, and scales every row value by θ.
    The ellipsoid shrinks by at most the solver's error on the rows.
    """
    worst = float(row_values(constraints, X, K).max())
    if worst <= ROW_SAFETY:
        return X, alpha
    theta = ROW_SAFETY / worst
    return theta * X, theta * alpha


def search_tau(
    design_at: Any, *, bracket: tuple[float, float], what: str
) -> FeedbackDesign:
    """Maximise log det X over τ > 0 (Remark 1's line search).

    Method: evaluate the design on ``TAU_GRID_POINTS`` log-spaced τ in ``bracket``;
    around the best grid point, refine with SciPy's bounded Brent search on log10 τ
    (tolerance ``TAU_XATOL``). A τ that is infeasible, or whose solution fails
    verification, counts as −inf. A maximiser at an edge
    of the bracket triggers a warning: widen the bracket.
    """
    if len(bracket) != 2:
        raise ArgumentError(f"tau_bracket must be a pair (low, high), got {bracket!r}")
    lo, hi = (positive_scalar("tau_bracket[0]", bracket[0]), positive_scalar("tau_bracket[1]", bracket[1]))
    if not lo < hi:
        raise ArgumentError(f"tau_bracket must be (low, high) with low < high, got {bracket}")
    t0 = time.perf_counter()
    cache: dict[float, FeedbackDesign | None] = {}

    def evaluate(log_tau: float) -> float:
        if log_tau not in cache:
            try:
                cache[log_tau] = design_at(10.0**log_tau)
            except (InfeasibleError, SolverError, VerificationError, np.linalg.LinAlgError, ValueError):
                cache[log_tau] = None
        d = cache[log_tau]
        return -np.inf if d is None else d.log_det

    grid = np.linspace(np.log10(lo), np.log10(hi), TAU_GRID_POINTS)
    vals = np.array([evaluate(g) for g in grid])
    if not np.any(np.isfinite(vals)):
        raise InfeasibleError(f"{what}: infeasible for every tau in {bracket}", status="infeasible")
    i = int(np.argmax(vals))
    if i in (0, len(grid) - 1):
        warnings.warn(
            f"{what}: the best tau lies at the edge of the bracket {bracket}; widen tau_bracket",
            RuntimeWarning, stacklevel=3,
        )
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    minimize_scalar(lambda s: -evaluate(s) if np.isfinite(evaluate(s)) else 1e300,
                    bounds=(a, b), method="bounded", options={"xatol": TAU_XATOL})
    feasible = {k: v for k, v in cache.items() if v is not None}
    best = feasible[max(feasible, key=lambda k: feasible[k].log_det)]
    history = tuple(sorted((10.0**k, v.log_det) for k, v in feasible.items()))
    return dataclasses.replace(best, solve_time=time.perf_counter() - t0, tau_search=history)
