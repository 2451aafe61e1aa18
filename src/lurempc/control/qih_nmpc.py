r"""Quasi-infinite-horizon NMPC on the exact model (paper Sec. 4–5, eq. 19–21).

At each sampling instant t_k the controller solves, with γ known exactly,

    min_ū ∫_{t_k}^{t_k+T_p} x̄ᵀQx̄ + ūᵀRū ds + x̄(t_k+T_p)ᵀ P x̄(t_k+T_p)
    s.t. x̄' = A x̄ + G γ(H x̄) + B ū,  x̄(t_k) = x(t_k),  C x̄ + D ū ≤ 1,
         x̄(t_k+T_p)ᵀ P x̄(t_k+T_p) ≤ α                                   (19)–(20)

with ū piecewise constant on the sampling grid, and applies the first piece on
[t_k, t_{k+1}) (21). P and α are Theorem 2's terminal penalty and region
(:func:`~lurempc.design_terminal_region`). Only this scheme needs γ exactly; on a plant
whose γ differs from the model the guarantees of Sec. 5 are lost.

CasADi (a dependency of lurempc) is imported when a controller is built. The
transcription (multiple shooting, RK4 with cost quadrature) is in
:mod:`lurempc.control._qih_ocp`.
"""

from __future__ import annotations

import time
import warnings
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from .._problem import check_problem
from .._validation import FloatArray, as_matrix, as_symmetric, frozen, positive_scalar
from ..constraints import Constraints
from ..errors import ArgumentError, InfeasibleStateError, SolverError
from ..system import LureSystem
from . import _qih_ocp as ocp_
from ._qih_terminal import terminal_data, verify_terminal
from .base import ControlLaw, as_state
from .qih_plan import QIHPlan

__all__ = ["QIHNMPC", "QIHPlan"]

SolverChoice = Literal["auto", "sqp", "ipopt"]
SOLVER_NAMES = {"sqp": "sqpmethod+qrqp", "ipopt": "ipopt", "ipopt_cold": "ipopt (cold start)"}
FEASIBILITY_TOL = 1e-6
"""Largest violation of a defect, a bound or a row (all scaled to 1) accepted in a solution."""
GRID_TOL = 1e-9
"""Relative tolerance for ``horizon`` being an integer multiple of ``sample_time``."""


class QIHNMPC:
    r"""Quasi-infinite-horizon NMPC with Theorem 2's terminal ingredients (Sec. 4–5).

    Parameters
    ----------
    system : LureSystem
        The plant's linear part x' = A x + G γ(H x) + B u.
    nonlinearity : callable
        The exact, static γ(z) (z of shape (p,)) used as the prediction model. It needs a
        symbolic form: a ``symbolic(z)`` method returning a CasADi expression (the
        library's sector functions have one), or a plain function written with numpy
        ufuncs that CasADi supports, e.g. ``lambda z: np.sin(z) + z``. It must lie in
        the sector [0, β z] of ``system``.
    constraints : Constraints
        Rows C x + D u ≤ 1, imposed at every node of the prediction grid (at the last
        node only the rows without input).
    Q, R : array_like, shapes (n, n), (m, m)
        Stage cost xᵀQx + uᵀRu, Q ⪰ 0, R ≻ 0 (the weights of Theorem 2's design).
    terminal : FeedbackDesign
        Theorem 2's result (anything with ``P``, ``alpha``, ``K`` and ``tau``): terminal
        penalty xᵀPx and constraint xᵀPx ≤ α. ``K`` (u = K x) extends the shifted plan
        that warm-starts the next solve. It is verified for *this* system, constraints,
        Q and R (LMIs (26)–(27) at X = αP⁻¹, :func:`~lurempc.certify.certify`), since
        Lemma 2 (iii) needs exactly these; a terminal designed for other data raises
        :class:`~lurempc.errors.VerificationError`.
    horizon : float
        Prediction horizon T_p, seconds; an integer multiple N of ``sample_time``.
    sample_time : float
        Sampling period, seconds; also the length of the N prediction intervals.
    solver : {"auto", "sqp", "ipopt"}
        ``"sqp"``: CasADi's SQP method with the active-set QP solver qrqp, warm-started
        from the shifted previous solution (on the arm, N = 80: a median of about 1.4–2 ms
        per solve with JIT, 3 ms without). ``"ipopt"``: IPOPT warm-started in primal and
        dual (about 8.5 ms; 4–7 ms with JIT; see ``benchmarks/qih_step.py``). ``"auto"``
        (default): the first problem by IPOPT from a cold start, then SQP; a step whose
        SQP solve fails is retried with IPOPT. Failing solves after the first fall back to
        the shifted previous plan (``info['fallback']``).
    jit : bool, optional
        Compile the NLP's functions to C (needs a C compiler; the build takes a few
        seconds once). None (default) compiles when a compiler is found. A failed build
        falls back to uncompiled functions with a ``RuntimeWarning``.
    substeps : int
        RK4 steps per interval (default 4: on the arm the predicted states agree with an
        accurate integration of the same input to ~1e-6 over T_p = 2 s).
    tolerance : float
        Optimality and feasibility tolerance of the solvers (default 1e-8).
    check_terminal : bool
        Verify the terminal ingredients (default). ``False`` accepts any P, α (no
        stability guarantee then); useful to study the problem without (20).
    max_iterations : int
        Iteration limit of each solve (default 100).

    Raises
    ------
    MissingDependencyError
        If CasADi is not installed.
    SectorError
        If the nonlinearity is not static, has no usable symbolic form, or leaves the
        sector [0, β z].
    DimensionError, ValueError
        If an argument has the wrong shape or value.

    Notes
    -----
    ``law(t, x)`` returns ``ControlLaw(input=u_0)`` with ``info`` holding ``wall_time``
    and ``solve_time`` (s), ``iterations``, ``status``, ``solver``, ``fallback``,
    ``retried``, ``cost``, ``terminal_value`` (x_NᵀPx_N), ``alpha`` and ``input_clipped`` (how much of
    u_0 was clipped to its bounds: a solver-tolerance excursion). An infeasible
    first problem raises :class:`~lurempc.errors.InfeasibleStateError` (as for :class:`~lurempc.RobustMPC`).

    Examples
    --------
    >>> import lurempc as lm
    >>> from lurempc.control.qih_nmpc import QIHNMPC
    >>> arm = lm.examples.flexible_link_arm()
    >>> term = lm.design_terminal_region(arm.system, arm.constraints, arm.Q, arm.R,
    ...                                  tau=2.68, alpha_max=5.0)
    >>> mpc = QIHNMPC(arm.system, arm.gamma, arm.constraints, arm.Q, arm.R, term,
    ...               horizon=0.5, sample_time=0.025, jit=False)
    >>> law = mpc.law(0.0, arm.x0)
    >>> bool(abs(law.input[0]) <= 1.5), law.info["terminal_value"] <= law.info["alpha"] + 1e-6
    (True, True)
    """

    def __init__(
        self,
        system: LureSystem,
        nonlinearity: Any,
        constraints: Constraints,
        Q: ArrayLike,
        R: ArrayLike,
        terminal: Any,
        *,
        horizon: float,
        sample_time: float,
        solver: SolverChoice = "auto",
        jit: bool | None = None,
        substeps: int = 4,
        tolerance: float = 1e-8,
        max_iterations: int = 100,
        check_terminal: bool = True,
    ) -> None:
        ocp_.require_casadi()
        check_problem(system, constraints, what="QIHNMPC")
        n, m = system.n, system.m
        self.system, self.constraints = system, constraints
        self.certified_for = (system, constraints)
        Q_ = as_symmetric("Q", Q, n, definite="psd")
        R_ = as_symmetric("R", R, m, definite="pd")
        self.P, self.alpha, self.K = terminal_data(terminal, n, m)
        if check_terminal:
            verify_terminal(system, constraints, Q_, R_, terminal, self.P, self.alpha, self.K)
        self._sample_time = positive_scalar("sample_time", sample_time)
        self.horizon = positive_scalar("horizon", horizon)
        N = int(round(self.horizon / self._sample_time))
        if N < 1 or abs(N * self._sample_time - self.horizon) > GRID_TOL * self.horizon:
            raise ArgumentError(
                f"horizon={horizon} must be an integer multiple (>= 1) of sample_time={sample_time}: "
                f"the prediction grid is the sampling grid; use e.g. horizon={max(N, 1) * self._sample_time:g}"
            )
        if solver not in ("auto", "sqp", "ipopt"):
            raise ArgumentError(f"solver must be 'auto', 'sqp' or 'ipopt', got {solver!r}")
        self.solver: SolverChoice = solver
        if not isinstance(substeps, int | np.integer) or substeps < 1:
            raise ArgumentError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not isinstance(max_iterations, int | np.integer) or max_iterations < 1:
            raise ArgumentError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
        tol = positive_scalar("tolerance", tolerance)
        gamma = ocp_.symbolic_model(nonlinearity, system.beta)
        self._ocp = ocp_.ShootingOCP(
            system, gamma, constraints, Q_, R_, self.P, self.alpha, N=N, step=self._sample_time, substeps=int(substeps)
        )
        self._settings = {"tolerance": tol, "max_iterations": int(max_iterations)}
        self._cold = self._ocp.build_solver("ipopt_cold", jit=False, **self._settings)
        self._primary_kind = "ipopt" if solver == "ipopt" else "sqp"
        self.jit = self._build_primary(jit)
        self.reset()

    # -- construction helpers --------------------------------------------------------------
    def _build_primary(self, jit: bool | None) -> bool:
        compiler = ocp_.c_compiler()
        want = compiler is not None if jit is None else bool(jit)
        if want and compiler is None:
            warnings.warn(
                "jit=True but no C compiler (gcc, clang, cc) was found: using uncompiled functions",
                RuntimeWarning,
                stacklevel=3,
            )
            want = False
        if want:
            try:
                self._primary = self._ocp.build_solver(self._primary_kind, jit=True, **self._settings)
                return True
            except RuntimeError as exc:
                warnings.warn(
                    f"JIT compilation failed ({str(exc).splitlines()[0]}): using uncompiled functions",
                    RuntimeWarning,
                    stacklevel=3,
                )
        self._primary = self._ocp.build_solver(self._primary_kind, jit=False, **self._settings)
        return False

    # -- the Controller protocol -----------------------------------------------------------
    @property
    def sample_time(self) -> float:
        """Sampling period, seconds (= the prediction interval)."""
        return self._sample_time

    @property
    def intervals(self) -> int:
        """N, the number of prediction intervals."""
        return self._ocp.N

    @property
    def plan(self) -> QIHPlan | None:
        """The plan of the last ``law`` call (None after ``reset``)."""
        return self._plan

    def reset(self) -> None:
        """Forget the previous solution (the next solve is a cold start)."""
        self._prev: tuple[dict[str, FloatArray], float] | None = None
        self._plan: QIHPlan | None = None

    def law(self, t: float, x: FloatArray) -> ControlLaw:
        """Solve (19)–(20) from x(t) and return the first input piece (21).

        Parameters
        ----------
        t : float
            Sampling instant t_k, seconds (used to shift the previous plan).
        x : ndarray, shape (n,)
            Measured state x(t_k).

        Returns
        -------
        ControlLaw
            ``input`` u_0 of shape (m,) and the per-solve ``info`` (see the class Notes).

        Raises
        ------
        InfeasibleStateError
            If the first problem after ``reset`` is infeasible (x0 may lie outside the
            feasible region of the horizon and terminal constraint).
        SolverError
            If the first problem fails for another reason.
        """
        start = time.perf_counter()
        x_ = as_state("x", x, self._ocp.layout.n)
        bounds = self._ocp.bounds_for(x_)
        if self._prev is None:
            w0, lam_x, lam_g = self._initial_guess(x_), None, None
            attempts = [("sqp", self._primary)] if self.solver == "sqp" else [("ipopt_cold", self._cold)]
        else:
            w0, lam_x, lam_g = self._shifted(t, x_)
            attempts = [(self._primary_kind, self._primary)]
            if self.solver != "sqp":
                attempts.append(("ipopt_cold", self._cold))
        iterations, solve_time, tried = 0, 0.0, []
        for kind, nlpsol in attempts:
            warm = kind != "ipopt_cold" and lam_x is not None
            t_solve = time.perf_counter()
            res, stats = ocp_.solve(nlpsol, bounds, w0, lam_x if warm else None, lam_g if warm else None)
            solve_time += time.perf_counter() - t_solve
            iterations += int(stats.get("iter_count", 0))
            status = str(stats.get("return_status", "unknown"))
            tried.append(kind)
            if bool(stats.get("success", False)) and ocp_.violation(bounds, res) <= FEASIBILITY_TOL:
                return self._accept(t, res, start, solve_time, iterations, status, tried)
        if self._prev is None:
            self._raise_first(x_, status)
        return self._fall_back(t, w0, lam_x, lam_g, start, solve_time, iterations, status, tried)

    # -- plans -----------------------------------------------------------------------------
    def predict(self, x0: ArrayLike, u: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The model's prediction (RK4, ``substeps`` per interval) for a piecewise-constant input.

        Parameters
        ----------
        x0 : array_like, shape (n,)
        u : array_like, shape (k, m)
            u[j] on [j δ, (j+1) δ), δ = ``sample_time``.

        Returns
        -------
        x : ndarray, shape (k + 1, n)
            The states at the nodes.
        cost : ndarray, shape (k,)
            ∫ xᵀQx + uᵀRu over each interval.
        """
        lay = self._ocp.layout
        u_arr = np.asarray(u, dtype=float)
        u_ = as_matrix("u", u_arr.reshape(-1, 1) if u_arr.ndim == 1 and lay.m == 1 else u_arr, (None, lay.m))
        return self._ocp.rollout(as_state("x0", x0, lay.n), u_)

    def _initial_guess(self, x: FloatArray) -> FloatArray:
        """Roll the model out under the local law, clipped to the input bounds."""
        lay, ocp = self._ocp.layout, self._ocp
        lo, hi = ocp.lbw[lay.n : lay.block], ocp.ubw[lay.n : lay.block]
        xs, us = [x], []
        for _ in range(lay.N):
            u = np.clip(self.K @ xs[-1], lo, hi) if self.K is not None else np.zeros(lay.m)
            us.append(u)
            xs.append(np.asarray(ocp.integrator(xs[-1], u)[0], dtype=float).reshape(-1))
        X, U = np.array(xs), np.array(us)
        if not np.all(np.isfinite(X)) or np.abs(X).max() > 1e6 * (1.0 + np.abs(x).max()):
            X, U = np.tile(x, (lay.N + 1, 1)), np.zeros((lay.N, lay.m))
        return lay.join_w(X, U)

    def _shifted(self, t: float, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The previous plan moved to t and extended by the local law (warm start, fallback)."""
        prev, t_prev = self._prev  # type: ignore[misc]  # only called with a previous solution
        lay = self._ocp.layout
        s = int(np.clip(round((t - t_prev) / self._sample_time), 0, lay.N))
        X, U = lay.split_w(prev["x"])
        lam_x, lam_g = prev["lam_x"], prev["lam_g"]
        if s:
            xt, ut = self._ocp.local_law_tail(X[-1], self.K, s)
            X, U = np.vstack([X[s:], xt]), np.vstack([U[s:], ut])
            lam_x, lam_g = lay.shift_lam_x(lam_x, s), lay.shift_lam_g(lam_g, s)
        X[0] = x
        return lay.join_w(X, U), ocp_.clean_duals(lam_x), ocp_.clean_duals(lam_g)

    def _make_plan(self, t: float, w: FloatArray, cost: float, fallback: bool) -> QIHPlan:
        X, U = self._ocp.layout.split_w(w)
        tv = float(X[-1] @ self.P @ X[-1])
        times = t + self._sample_time * np.arange(self._ocp.N + 1)
        return QIHPlan(
            t=frozen(times), x=frozen(X), u=frozen(U), cost=cost, terminal_value=tv, alpha=self.alpha, fallback=fallback
        )

    def _info(
        self, start: float, solve_time: float, iterations: int, status: str, tried: list[str], plan: QIHPlan
    ) -> dict[str, Any]:
        return {
            "wall_time": time.perf_counter() - start,
            "solve_time": solve_time,
            "iterations": iterations,
            "status": status,
            "solver": self._solver_label(tried[-1]),
            "fallback": plan.fallback,
            "retried": len(tried) > 1,
            "cost": plan.cost,
            "terminal_value": plan.terminal_value,
            "alpha": self.alpha,
        }

    def _solver_label(self, kind: str) -> str:
        return SOLVER_NAMES[kind] + (" (jit)" if kind == self._primary_kind and self.jit else "")

    def _accept(
        self,
        t: float,
        res: dict[str, FloatArray],
        start: float,
        solve_time: float,
        iterations: int,
        status: str,
        tried: list[str],
    ) -> ControlLaw:
        plan = self._make_plan(t, res["x"], float(res["f"][0]), fallback=False)
        info = self._info(start, solve_time, iterations, status, tried, plan)
        self._prev, self._plan = (res, t), plan
        return self._issue(plan, info)

    def _fall_back(
        self,
        t: float,
        w0: FloatArray,
        lam_x: Any,
        lam_g: Any,
        start: float,
        solve_time: float,
        iterations: int,
        status: str,
        tried: list[str],
    ) -> ControlLaw:
        plan = self._make_plan(t, w0, float("nan"), fallback=True)
        info = self._info(start, solve_time, iterations, status, tried, plan)
        self._prev, self._plan = ({"x": w0, "lam_x": lam_x, "lam_g": lam_g}, t), plan
        return self._issue(plan, info)

    def _issue(self, plan: QIHPlan, info: dict[str, Any]) -> ControlLaw:
        """The first input of the plan, inside its simple bounds; the amount removed (a
        solver-tolerance excursion, ~1e-9) is recorded as ``info['input_clipped']``."""
        lay, ocp = self._ocp.layout, self._ocp
        u = np.clip(plan.u[0], ocp.lbw[lay.n : lay.block], ocp.ubw[lay.n : lay.block])
        info["input_clipped"] = float(np.abs(u - plan.u[0]).max())
        return ControlLaw(input=u, info=info)

    def _raise_first(self, x: FloatArray, status: str) -> None:
        where = f"from x0={np.round(x, 6).tolist()}"
        if status in ocp_.INFEASIBLE_STATUSES:
            raise InfeasibleStateError(
                f"QIH-NMPC: the first optimal control problem {where} is infeasible ({status}): x0 may be "
                f"outside the feasible region (states that can reach x'Px <= alpha={self.alpha:g} within "
                f"horizon={self.horizon:g} s under the constraints); start closer to the origin or use a "
                "longer horizon",
                status=status,
            )
        raise SolverError(
            f"QIH-NMPC: the first optimal control problem {where} was not solved ({status}); try "
            "solver='ipopt' or a larger max_iterations",
            status=status,
        )

    def __repr__(self) -> str:
        return (
            f"QIHNMPC(horizon={self.horizon:g}, sample_time={self._sample_time:g}, N={self._ocp.N}, "
            f"solver={self.solver!r}, jit={self.jit})"
        )
