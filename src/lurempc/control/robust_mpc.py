r"""Theorem 3: the robust LMI-based NMPC, solved online at each sampling instant.

At each sampling instant t_k the controller solves the SDP (33) for the measured state
x_k = x(t_k),

    minimise α_k over X_k, Y_k, α_k  s.t.  (33b) x_k ∈ E_k,  (33c) = (26),  (33d) = (27),

and applies u(t) = K_k x(t), K_k = Y_k X_k⁻¹, on [t_k, t_{k+1}). α_k bounds the
infinite-horizon cost from x_k (38–39) for every γ in the sector. By Theorem 3 (i) the
previous solution stays feasible at t_{k+1}; hence α_k is non-increasing and a failed,
inaccurate or unverified solve may always fall back to the previous (K, X, α).

Speed: the SDP is built once, as conic data handed straight to Clarabel
(:mod:`lurempc.control._conic`); a step only updates the constant vector, which depends
affinely on x_k, and re-solves in coordinates scaled by the first solution and by
α_{k−1} (an exact change of variables and congruence of the cones). On the robot arm a
step takes about 2 ms, more than ten times less than building the CVXPY problem anew
(``benchmarks/robust_mpc_step.py``).

Near the origin the problem degenerates: the solution scales like |x_k|² until α_k
reaches the solver's margins (``SOLVE_MARGIN``), where K_k is no longer determined. The
controller therefore *freezes* (K, X, α) once α_k ≤ ``alpha_floor``: by Theorem 3 (i)
and the invariance of E_k (Lemma 2) the frozen law keeps every constraint and the
remaining cost is at most α_k, so nothing that matters is lost by no longer solving.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import lmi
from .._problem import check_problem
from .._solver import INFEASIBLE_STATUSES, check_solver_options
from .._validation import FloatArray, as_symmetric, nonnegative_scalar, positive_scalar, symmetric
from ..certify import ROW_TOL, SOLVE_MARGIN, Certificate, certify
from ..constraints import Constraints
from ..ellipsoid import Ellipsoid
from ..errors import InfeasibleStateError, SolverError, VerificationError
from ..system import LureSystem
from ._conic import ConicSolution, Problem33
from .base import ControlLaw, SampleTime, as_state, check_sample_time

__all__ = ["RobustMPC", "ALPHA_FLOOR_RATIO", "ALPHA_FLOOR_MIN"]

ALPHA_FLOOR_RATIO = 1e-4
"""Default freeze level relative to the first cost bound: ``alpha_floor = ratio · α_0``."""

ALPHA_FLOOR_MIN = 1e3 * SOLVE_MARGIN
"""Lowest default freeze level: there the margins ε = SOLVE_MARGIN perturb the solution
by about ε/α ≤ 1e-3 relatively; below it K_k is set by the margins, not by (33)."""


class RobustMPC:
    r"""Robust LMI-based NMPC of Theorem 3: u(t) = K_k x(t) on [t_k, t_{k+1}).

    Parameters
    ----------
    system : LureSystem
    constraints : Constraints
    Q : array_like, shape (n, n)
        Stage-cost weight, symmetric ⪰ 0 (F(x, u) = xᵀQx + uᵀRu).
    R : array_like, shape (m, m)
        Stage-cost weight, symmetric ≻ 0.
    tau : float
        S-procedure multiplier τ > 0 (Remark 1), e.g. 2.68 for the robot arm.
    sample_time : float or sequence of float
        The sampling period, or the sampling instants (increasing from 0, not
        necessarily equidistant).
    alpha_floor : float, optional
        Freeze (K, X, α) once α_k ≤ alpha_floor (see the module notes). Default
        ``max(ALPHA_FLOOR_RATIO · α_0, ALPHA_FLOOR_MIN)`` with α_0 the first solution's.
        Pass 0 to re-solve at every sample.
    solver_options : dict, optional
        Clarabel settings (``clarabel.DefaultSettings`` attribute names, e.g.
        ``{"max_iter": 50}``); they override the defaults of
        ``lurempc.control._conic.DEFAULT_SETTINGS`` (gap tolerances 1e-7, step
        fraction 0.98, no iterative refinement; feasibility tolerance 1e-8).

    Notes
    -----
    ``law(t, x)`` returns ``ControlLaw(gain=K_k, info=...)`` with ``info`` keys
    ``alpha`` (α of the applied solution: the cost bound), ``status`` (solver status,
    or ``"frozen"``), ``fallback`` (True if the previous solution was kept because
    the solve failed, was inaccurate or failed :func:`~lurempc.certify.certify`),
    ``frozen``, ``wall_time`` (the whole call, s), ``solver_time`` (Clarabel's, s),
    ``iterations``, and ``level`` (x_kᵀ X_k⁻¹ x_k of the applied ellipsoid). For a
    plant inside the sector the level is ≤ 1 (invariance); ``certified`` is False when
    it exceeds 1 + ROW_TOL, i.e. a kept law is no longer certified at x_k (possible
    only if the plant leaves the sector). u = K x is the paper's sign. Every newly
    solved (X_k, K_k, α_k) has passed ``certify(..., point=x_k)`` before it is applied;
    a fallback or a frozen step re-applies the last such solution (Theorem 3 (i)).

    Raises
    ------
    InfeasibleStateError
        From the first ``law`` call of a run if (33) is infeasible there: x_0 lies
        outside every ellipsoid that (33c)–(33d) admit (an ``OutsideRegionError`` and an
        ``InfeasibleError``, as for :class:`~lurempc.QIHNMPC`).
    SolverError, VerificationError
        From the first ``law`` call of a run if the solver fails or its answer fails
        verification (later failures fall back instead).
    ValueError
        For a missing or invalid ``sample_time``, Q not ⪰ 0, R not ≻ 0, τ ≤ 0.

    See Also
    --------
    lurempc.design.sdp.build_problem : the same SDP as a CVXPY problem.
    benchmarks/robust_mpc_step.py : the per-step time against a CVXPY rebuild.

    Examples
    --------
    >>> import lurempc as lm
    >>> arm = lm.examples.flexible_link_arm()
    >>> mpc = RobustMPC(arm.system, arm.constraints, arm.Q, arm.R, tau=2.68, sample_time=0.125)
    >>> law = mpc.law(0.0, arm.x0)
    >>> round(law.info["alpha"], 3), law.info["fallback"]
    (2.433, False)
    """

    def __init__(
        self,
        system: LureSystem,
        constraints: Constraints,
        Q: ArrayLike,
        R: ArrayLike,
        *,
        tau: float,
        sample_time: float | Sequence[float],
        alpha_floor: float | None = None,
        solver_options: dict[str, Any] | None = None,
    ) -> None:
        rows = check_problem(system, constraints, what="RobustMPC")
        self.system, self.constraints = system, constraints
        self.certified_for = (system, constraints)
        self.Q = as_symmetric("Q", Q, system.n, definite="psd")
        self.R = as_symmetric("R", R, system.m, definite="pd")
        self.tau = positive_scalar("tau", tau)
        self._sample_time = check_sample_time(sample_time, required=True)
        self.alpha_floor = None if alpha_floor is None else nonnegative_scalar("alpha_floor", alpha_floor)
        self._Qh, self._Rh = lmi.symmetric_sqrt(self.Q), lmi.symmetric_sqrt(self.R)
        self._problem = Problem33(
            system, rows, tau=self.tau, Q_half=self._Qh, R_half=self._Rh, settings=check_solver_options(solver_options)
        )
        self.reset()

    # -- Controller protocol ----------------------------------------------------------
    @property
    def sample_time(self) -> SampleTime:
        return self._sample_time

    def reset(self) -> None:
        """Forget the previous solution, the freeze and the scaling of the last run."""
        self._K: FloatArray | None = None
        self._X: FloatArray | None = None
        self._Xinv: FloatArray | None = None
        self._alpha: float | None = None
        self._ellipsoid: Ellipsoid | None = None
        self._floor: float | None = self.alpha_floor
        self._frozen = False
        self._scaled = False
        self._problem.set_preconditioner(np.eye(self.system.n))

    def law(self, t: float, x: ArrayLike) -> ControlLaw:
        """Solve (33) at x_k = x and return u = K_k x (or keep the previous law).

        Parameters
        ----------
        t : float
            The sampling instant (unused: (33) is time-invariant).
        x : array_like, shape (n,)
            The measured state x(t_k).
        """
        t0 = time.perf_counter()
        xk = as_state("x", x, self.system.n)
        if self._frozen and self._level(xk) <= 1.0 + ROW_TOL:
            return self._issue(xk, t0, status="frozen", fallback=False, solver_time=0.0, iterations=0)
        self._frozen = False
        try:
            scale = self._alpha if self._scaled and self._alpha is not None else 1.0
            sol = self._problem.solve(xk, scale=scale)
        except (RuntimeError, ValueError, FloatingPointError, np.linalg.LinAlgError):
            sol = ConicSolution("solver_error", None, None, None, 0.0, 0)
        cert = self._check(sol, xk)
        first = self._K is None
        # An inaccurate solution is kept only when there is nothing to fall back to.
        if cert is None or not cert.ok or (sol.status != "optimal" and not first):
            if first:
                self._raise_first(sol, cert, xk)
            return self._issue(
                xk, t0, status=sol.status, fallback=True, solver_time=sol.solver_time, iterations=sol.iterations
            )
        self._accept(sol)
        return self._issue(
            xk, t0, status=sol.status, fallback=False, solver_time=sol.solver_time, iterations=sol.iterations
        )

    # -- state of the controller ------------------------------------------------------
    @property
    def ellipsoid(self) -> Ellipsoid | None:
        """E_k = {x : xᵀ P_k x ≤ α_k} of the applied solution (None before the first law)."""
        if self._ellipsoid is None and self._Xinv is not None and self._alpha is not None:
            self._ellipsoid = Ellipsoid(self._alpha * self._Xinv, self._alpha)
        return self._ellipsoid

    @property
    def gain(self) -> FloatArray | None:
        """K_k of the applied solution (None before the first law)."""
        return None if self._K is None else self._K.copy()

    @property
    def frozen(self) -> bool:
        """Whether the law is frozen (α_k ≤ alpha_floor)."""
        return self._frozen

    # -- internals --------------------------------------------------------------------
    def _check(self, sol: ConicSolution, xk: FloatArray) -> Certificate | None:
        if sol.X is None or sol.K is None or sol.alpha is None:
            return None
        try:
            return certify(
                self.system,
                self.constraints,
                sol.X,
                sol.K,
                sol.alpha,
                self.tau,
                Q_half=self._Qh,
                R_half=self._Rh,
                point=xk,
            )
        except (np.linalg.LinAlgError, ValueError):  # singular X, non-finite K
            return None

    def _accept(self, sol: ConicSolution) -> None:
        if sol.X is None or sol.K is None or sol.alpha is None:  # pragma: no cover - checked by _check
            raise SolverError("RobustMPC: internal: accepting an empty solution", status=sol.status)
        X, K, alpha = sol.X, sol.K, float(sol.alpha)
        self._X, self._K, self._alpha = X, K, alpha
        Xinv = np.linalg.inv(X)
        self._Xinv = symmetric(Xinv)
        self._ellipsoid = None  # built when asked for
        if not self._scaled:
            # Exact rescaling of the problem by the first solution (see _conic).
            try:
                self._problem.set_preconditioner(np.asarray(np.linalg.cholesky(X / alpha), dtype=float))
            except np.linalg.LinAlgError:  # pragma: no cover - X is verified positive definite
                pass
            self._scaled = True
        if self._floor is None:
            self._floor = max(ALPHA_FLOOR_RATIO * alpha, ALPHA_FLOOR_MIN)
        self._frozen = alpha <= self._floor

    def _level(self, xk: FloatArray) -> float:
        return float(xk @ self._Xinv @ xk)  # type: ignore[operator]

    def _issue(
        self, xk: FloatArray, t0: float, *, status: str, fallback: bool, solver_time: float, iterations: int
    ) -> ControlLaw:
        level = self._level(xk)
        info = {
            "alpha": self._alpha,
            "status": status,
            "fallback": fallback,
            "frozen": self._frozen,
            "solver_time": solver_time,
            "iterations": iterations,
            "level": level,
            "certified": bool(level <= 1.0 + ROW_TOL),
            "wall_time": time.perf_counter() - t0,
        }
        return ControlLaw(gain=self._K, info=MappingProxyType(info))

    def _raise_first(self, sol: ConicSolution, cert: Certificate | None, xk: FloatArray) -> None:
        where = np.array2string(xk, precision=4)
        if sol.status in INFEASIBLE_STATUSES:
            raise InfeasibleStateError(
                f"RobustMPC: the SDP (33) is infeasible at x = {where}: the state lies outside "
                "every ellipsoid that (33c)-(33d) admit for this tau. Start closer to the origin, "
                "try another tau, or relax the constraints.",
                status=sol.status,
            )
        if cert is not None and not cert.ok:
            raise VerificationError(
                f"RobustMPC: the first solution at x = {where} fails verification "
                f"({', '.join(cert.failures())}) and there is no previous solution to keep.",
                margins={k: v for k, v in cert.as_dict().items() if v is not None},
            )
        raise SolverError(
            f"RobustMPC: Clarabel returned status {sol.status!r} at x = {where} and there is no "
            "previous solution to keep; pass solver_options (e.g. a larger max_iter).",
            status=sol.status,
        )

    def __repr__(self) -> str:
        return f"RobustMPC(n={self.system.n}, m={self.system.m}, tau={self.tau:g}, sample_time={self._sample_time!r})"
