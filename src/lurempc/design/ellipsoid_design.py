"""Shared machinery of the maximal-volume designs (16) and (31) (internal)."""

from __future__ import annotations

import dataclasses
import time
import warnings
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from .._validation import FloatArray, positive_scalar
from ..certify import certify
from ..constraints import Constraints
from ..ellipsoid import Ellipsoid
from ..errors import InfeasibleError, SolverError, VerificationError
from ..system import LureSystem
from . import sdp
from .result import FeedbackDesign

__all__ = ["max_volume_design", "search_tau", "DEFAULT_TAU_BRACKET"]

DEFAULT_TAU_BRACKET = (1e-2, 1e2)
"""Default bracket of the τ search (searched on a log scale)."""

TAU_GRID_POINTS = 9
TAU_XATOL = 1e-3  # in log10(τ)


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
    """Solve (16) or (31) for a fixed τ, verify, and return the design."""
    t0 = time.perf_counter()
    lp = sdp.build_problem(
        system, constraints, tau=tau, objective="max_volume",
        Q_half=Q_half, R_half=R_half, alpha_max=alpha_max,
    )
    info = sdp.solve(lp, what=f"{theorem} (tau={tau:g})", solver_options=solver_options)
    X, K, alpha = sdp.values(lp)
    cert = certify(system, constraints, X, K, alpha, tau, Q_half=Q_half, R_half=R_half)
    cert.require(f"{theorem} (tau={tau:g})")
    P = alpha * np.linalg.inv(X)
    P = 0.5 * (P + P.T)
    return FeedbackDesign(
        K=K, P=P, alpha=alpha, X=X, tau=float(tau), ellipsoid=Ellipsoid(P, alpha),
        certificate=cert, theorem=theorem, log_det=float(np.linalg.slogdet(X)[1]),
        status=info.status, solve_time=time.perf_counter() - t0,
    )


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
    lo, hi = (positive_scalar("tau_bracket[0]", bracket[0]), positive_scalar("tau_bracket[1]", bracket[1]))
    if not lo < hi:
        raise ValueError(f"tau_bracket must be (low, high) with low < high, got {bracket}")
    t0 = time.perf_counter()
    cache: dict[float, FeedbackDesign | None] = {}

    def evaluate(log_tau: float) -> float:
        if log_tau not in cache:
            try:
                cache[log_tau] = design_at(10.0**log_tau)
            except (InfeasibleError, SolverError, VerificationError):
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
