"""The optimal control problem (19)–(20) of QIH-NMPC as a CasADi NLP (internal).

Multiple shooting on the sampling grid t_k + jδ, j = 0..N (δ = T_p / N): the decision
vector is w = [x_0, u_0, x_1, u_1, ..., x_{N-1}, u_{N-1}, x_N], the input is constant on
each interval, and each interval is integrated by classical Runge–Kutta (RK4) with
``substeps`` steps applied to the ODE augmented with the stage cost,

    x̄' = A x̄ + G γ(H x̄) + B ū,    ℓ' = x̄ᵀQx̄ + ūᵀRū,

so the objective Σ ℓ_j + x_Nᵀ P x_N is the integral of (19) to the integrator's accuracy.
x_0 is fixed to the measured state by its bounds. Rows c_iᵀx + d_iᵀu ≤ 1 with a single
non-zero coefficient become bounds on w; the others are constraints g(w) at every node
(at x_N only the rows without input). The terminal constraint x_NᵀPx_N ≤ α closes g.

CasADi is imported here (by :func:`require_casadi`, on first use) and, for the symbolic
forms of the library's sector functions, in :mod:`lurempc.nonlinearities`.
"""

from __future__ import annotations

import shutil
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import FloatArray
from ..constraints import Constraints
from ..errors import ArgumentError, ArgumentTypeError, MissingDependencyError, SectorError
from ..system import LureSystem

ca: Any = None  # the casadi module, imported on first use by require_casadi()

SECTOR_TOL = 1e-9
"""Slack allowed in the sector check (β z − γ) γ ≥ 0 of the prediction model."""
SYMBOLIC_RTOL = 1e-9
"""Agreement required between a model's symbolic form and its numeric values."""
DUAL_ZERO = 1e-7
"""Multipliers below this (relative) are treated as inactive when warm-starting the SQP."""
INFEASIBLE_STATUSES = frozenset(
    {"Infeasible_Problem_Detected", "Restoration_Failed", "Local_Infeasibility", "NONZERO_INFEASIBLE"}
)


def require_casadi() -> Any:
    """Import casadi on first use, or raise :class:`MissingDependencyError` naming the extra."""
    global ca
    if ca is None:
        try:
            import casadi
        except ImportError as exc:
            raise MissingDependencyError(
                "QIH-NMPC needs CasADi, a dependency of lurempc that is missing here: pip install 'casadi>=3.6.5'"
            ) from exc
        ca = casadi
    return ca


def c_compiler() -> str | None:
    """The first C compiler found on PATH (for CasADi's JIT), or None."""
    for name in ("gcc", "clang", "cc"):
        if shutil.which(name):
            return name
    return None


def symbolic_model(nonlinearity: Any, beta: FloatArray) -> Any:
    """γ as a CasADi function z (p,) ↦ γ(z) (p,), checked against its numeric values.

    Uses ``nonlinearity.symbolic(z)`` if it is implemented, otherwise calls
    ``nonlinearity(z)`` on a CasADi symbol (numpy ufuncs such as ``np.sin``, ``np.tanh``,
    ``np.maximum`` dispatch to CasADi). The result must agree with the numeric γ and
    lie in the sector [0, β z] on a grid of z, because Theorem 2's terminal ingredients
    assume it does.
    """
    require_casadi()
    p = int(beta.shape[0])
    if not getattr(nonlinearity, "static", True):
        raise ArgumentTypeError(
            f"{nonlinearity!r} depends on time or on the state (static=False) and cannot be a "
            "prediction model: QIH-NMPC needs the exact static γ(z); pass that function instead"
        )
    if not callable(nonlinearity):
        raise SectorError(f"nonlinearity must be callable as gamma(z), got {type(nonlinearity).__name__}")
    z = ca.SX.sym("z", p)
    expr = None
    symbolic = getattr(nonlinearity, "symbolic", None)
    if symbolic is not None:
        try:
            expr = symbolic(z)
        except NotImplementedError:
            expr = None
    try:
        if expr is None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)  # casadi's legacy-numpy notice
                expr = nonlinearity(z)
        expr = _as_column(expr, p)
    except (TypeError, ValueError, AttributeError, NotImplementedError, RuntimeError) as exc:
        raise SectorError(
            f"cannot evaluate {nonlinearity!r} on a CasADi symbol ({exc}). QIH-NMPC needs γ as "
            "a formula: write it with numpy ufuncs CasADi supports (np.sin, np.tanh, np.maximum, "
            "np.minimum, np.abs ...) or give the object a symbolic(z) method returning a CasADi "
            "expression, e.g. casadi.sin(z) + z"
        ) from exc
    gamma = ca.Function("gamma", [z], [expr])
    _check_model(nonlinearity, gamma, beta)
    return gamma


def _as_column(expr: Any, p: int) -> Any:
    if isinstance(expr, np.ndarray):
        expr = ca.vertcat(*[ca.SX(e) if not isinstance(e, ca.SX) else e for e in expr.reshape(-1)])
    expr = ca.SX(expr) if not isinstance(expr, ca.SX) else expr
    if expr.numel() == 1 and p > 1:
        raise ArgumentError(f"γ returned a scalar for z of length {p}")
    if expr.numel() != p:
        raise ArgumentError(f"γ returned {expr.numel()} values for z of length {p}")
    return ca.reshape(expr, p, 1)


def _check_model(nonlinearity: Any, gamma: Any, beta: FloatArray) -> None:
    p = beta.shape[0]
    grid = np.linspace(-10.0, 10.0, 41)
    for s in grid:
        zs = np.full(p, s) + 0.1 * np.arange(p)
        sym = np.asarray(gamma(zs), dtype=float).reshape(-1)
        try:
            num = np.asarray(nonlinearity(zs), dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise SectorError(f"{nonlinearity!r} failed on z of shape ({p},): {exc}") from exc
        if num.shape != (p,) or not np.allclose(sym, num, rtol=SYMBOLIC_RTOL, atol=SYMBOLIC_RTOL):
            raise SectorError(
                f"the symbolic form of {nonlinearity!r} disagrees with its numeric values at z={zs.tolist()}: "
                f"{sym.tolist()} vs {num.tolist()}. Fix its symbolic(z) method, or write a plain γ with "
                "numpy functions (math.sin etc. turn a CasADi symbol into NaN)"
            )
        if np.any((beta * zs - num) * num < -SECTOR_TOL * (1.0 + np.abs(beta * zs) ** 2)):
            raise SectorError(
                f"{nonlinearity!r} leaves the sector [0, beta z] (beta={beta.tolist()}) at z={zs.tolist()}; "
                "the terminal region and penalty of Theorem 2 assume it does not"
            )


@dataclass(frozen=True, eq=False)
class Layout:
    """Where each node's variables and constraints sit in w and g (internal).

    w = [x_0, u_0, ..., x_{N-1}, u_{N-1}, x_N]; g = [defects (n per interval),
    general rows (r_path per node j < N), general state rows at x_N, x_NᵀPx_N].
    """

    n: int
    m: int
    N: int
    r_path: int
    r_end: int

    @property
    def block(self) -> int:
        return self.n + self.m

    def split_w(self, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(x (N+1, n), u (N, m)) from w."""
        body = w[: self.N * self.block].reshape(self.N, self.block)
        x = np.vstack([body[:, : self.n], w[self.N * self.block :][None, :]])
        return x, body[:, self.n :].copy()

    def join_w(self, x: FloatArray, u: FloatArray) -> FloatArray:
        return np.concatenate([np.hstack([x[:-1], u]).reshape(-1), x[-1]])

    def shift_lam_x(self, lam: FloatArray, s: int) -> FloatArray:
        """Bound multipliers moved s intervals earlier; new intervals copy the last one."""
        body = lam[: self.N * self.block].reshape(self.N, self.block)
        last = np.concatenate([lam[self.N * self.block :], body[-1, self.n :]])
        body = np.vstack([body[s:], np.tile(last, (s, 1))])
        return np.concatenate([body.reshape(-1), lam[self.N * self.block :]])

    def shift_lam_g(self, lam: FloatArray, s: int) -> FloatArray:
        """Constraint multipliers moved s intervals earlier, the last interval's repeated."""
        N, n, r = self.N, self.n, self.r_path
        dfc = lam[: N * n].reshape(N, n)
        path = lam[N * n : N * (n + r)].reshape(N, r)
        dfc = np.vstack([dfc[s:], np.repeat(dfc[-1:], s, axis=0)])
        path = np.vstack([path[s:], np.repeat(path[-1:], s, axis=0)])
        return np.concatenate([dfc.reshape(-1), path.reshape(-1), lam[N * (n + r) :]])


class ShootingOCP:
    """The NLP of (19)–(20), its bounds and its solvers (internal).

    Parameters
    ----------
    system, gamma : the model x' = A x + G γ(H x) + B u (gamma a CasADi Function)
    constraints : Constraints
    Q, R, P, alpha : stage weights, terminal penalty and level
    N : int, number of intervals of length ``step``
    step : float, interval length δ, seconds
    substeps : int, RK4 steps per interval
    """

    def __init__(
        self,
        system: LureSystem,
        gamma: Any,
        constraints: Constraints,
        Q: FloatArray,
        R: FloatArray,
        P: FloatArray,
        alpha: float,
        *,
        N: int,
        step: float,
        substeps: int,
    ) -> None:
        require_casadi()
        n, m = system.n, system.m
        self.system, self.N, self.step, self.substeps = system, N, step, substeps
        self.P, self.alpha = P, alpha
        self.integrator = _rk4(system, gamma, Q, R, step, substeps)
        bound_rows, general = _classify_rows(constraints)
        Cg, Dg = constraints.C[general], constraints.D[general]
        self._path_state_only = ~np.any(Dg != 0.0, axis=1)
        end_rows = np.flatnonzero(self._path_state_only)
        self.layout = Layout(n, m, N, len(general), len(end_rows) + 1)
        self.lbw, self.ubw = self._bounds(bound_rows)
        # MX with a mapped integrator: the generated code holds RK4 once (fast JIT builds)
        w = ca.MX.sym("w", N * (n + m) + n)
        body = ca.reshape(w[: N * (n + m)], n + m, N)
        X, U, xN = body[:n, :], body[n:, :], w[N * (n + m) :]
        X_end, costs = self.integrator.map(N, "serial")(X, U)
        g = [ca.vec(X_end - ca.horzcat(X[:, 1:], xN))]
        if general:
            g.append(ca.vec(ca.mtimes(ca.DM(Cg), X) + ca.mtimes(ca.DM(Dg), U)))
        if end_rows.size:
            g.append(ca.mtimes(ca.DM(Cg[end_rows]), xN))
        terminal = ca.bilin(ca.DM(P), xN, xN)
        g.append(terminal)
        self.nlp = {"x": w, "f": ca.sum2(costs) + terminal, "g": ca.vertcat(*g)}
        self.lbg, self.ubg = self._g_bounds()
        self._solvers: dict[str, Any] = {}

    # -- bounds -------------------------------------------------------------------------
    def _bounds(self, bound_rows: list[tuple[int, bool, int, float]]) -> tuple[FloatArray, FloatArray]:
        lay = self.layout
        lo_blk, hi_blk = np.full(lay.block, -np.inf), np.full(lay.block, np.inf)
        for _, is_input, idx, coef in bound_rows:
            pos = lay.n + idx if is_input else idx
            if coef > 0:
                hi_blk[pos] = min(hi_blk[pos], 1.0 / coef)
            else:
                lo_blk[pos] = max(lo_blk[pos], 1.0 / coef)
        lbw = np.concatenate([np.tile(lo_blk, lay.N), lo_blk[: lay.n]])
        ubw = np.concatenate([np.tile(hi_blk, lay.N), hi_blk[: lay.n]])
        return lbw, ubw

    def _g_bounds(self) -> tuple[FloatArray, FloatArray]:
        lay = self.layout
        lbg = np.concatenate([np.zeros(lay.N * lay.n), np.full(lay.N * lay.r_path + lay.r_end, -np.inf)])
        ubg = np.concatenate([np.zeros(lay.N * lay.n), np.ones(lay.N * lay.r_path + lay.r_end - 1), [self.alpha]])
        return lbg, ubg

    def bounds_for(self, x0: FloatArray) -> dict[str, FloatArray]:
        """lbx, ubx, lbg, ubg with x_0 fixed to the measured state."""
        lay = self.layout
        lbw, ubw, ubg = self.lbw.copy(), self.ubw.copy(), self.ubg.copy()
        lbw[: lay.n] = x0
        ubw[: lay.n] = x0
        # rows of node 0 without input are constants once x_0 is fixed: not constraints
        first = lay.N * lay.n + np.arange(lay.r_path)  # g is node-major
        ubg[first[self._path_state_only]] = np.inf
        return {"lbx": lbw, "ubx": ubw, "lbg": self.lbg, "ubg": ubg}

    # -- solvers ------------------------------------------------------------------------
    def build_solver(self, kind: str, *, jit: bool, tolerance: float, max_iterations: int) -> Any:
        """An nlpsol for this NLP.

        ``kind`` is ``"ipopt_cold"`` (IPOPT from a primal guess, MX functions: cheap to
        build, used once per run and for retries), ``"ipopt"`` (IPOPT warm-started in
        primal and dual) or ``"sqp"`` (CasADi's sqpmethod with the active-set QP solver
        qrqp). The warm solvers use SX-expanded functions, or JIT-compiled C if ``jit``.
        """
        plugin = "sqpmethod" if kind == "sqp" else "ipopt"
        return ca.nlpsol(f"qih_{kind}", plugin, self.nlp, _options(kind, jit, tolerance, max_iterations))

    def rollout(self, x0: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Predicted nodes x (len(u)+1, n) and interval costs (len(u),) for inputs u (·, m)."""
        xs, costs = [np.asarray(x0, dtype=float)], []
        for uj in u:
            x_next, c = self.integrator(xs[-1], uj)
            xs.append(np.asarray(x_next, dtype=float).reshape(-1))
            costs.append(float(c))
        return np.array(xs), np.array(costs)

    def local_law_tail(self, x_last: FloatArray, K: FloatArray | None, count: int) -> tuple[FloatArray, FloatArray]:
        """``count`` more intervals from x_last under u = K x (zero input without K)."""
        xs, us = [x_last], []
        for _ in range(count):
            u = K @ xs[-1] if K is not None else np.zeros(self.layout.m)
            us.append(u)
            xs.append(np.asarray(self.integrator(xs[-1], u)[0], dtype=float).reshape(-1))
        return np.array(xs[1:]).reshape(count, self.layout.n), np.array(us).reshape(count, self.layout.m)


def _classify_rows(constraints: Constraints) -> tuple[list[tuple[int, bool, int, float]], list[int]]:
    """Split rows into simple bounds (one non-zero coefficient) and general rows."""
    bounds, general = [], []
    for i in range(constraints.r):
        c, d = constraints.C[i], constraints.D[i]
        nz_c, nz_d = np.flatnonzero(c), np.flatnonzero(d)
        if nz_c.size + nz_d.size == 1:
            is_input = nz_d.size == 1
            idx = int(nz_d[0] if is_input else nz_c[0])
            bounds.append((i, is_input, idx, float(d[idx] if is_input else c[idx])))
        else:
            general.append(i)
    return bounds, general


def _rk4(system: LureSystem, gamma: Any, Q: FloatArray, R: FloatArray, step: float, substeps: int) -> Any:
    """F(x, u) -> (x(δ), ∫_0^δ xᵀQx + uᵀRu): RK4 on the cost-augmented ODE."""
    n, m = system.n, system.m
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    A, B, G, H = (ca.DM(M) for M in (system.A, system.B, system.G, system.H))
    Qd, Rd = ca.DM(Q), ca.DM(R)

    def rhs(xx: Any) -> tuple[Any, Any]:
        dx = ca.mtimes(A, xx) + ca.mtimes(G, gamma(ca.mtimes(H, xx))) + ca.mtimes(B, u)
        return dx, ca.bilin(Qd, xx, xx) + ca.bilin(Rd, u, u)

    h = step / substeps
    xk, q = x, 0
    for _ in range(substeps):
        k1, q1 = rhs(xk)
        k2, q2 = rhs(xk + h / 2 * k1)
        k3, q3 = rhs(xk + h / 2 * k2)
        k4, q4 = rhs(xk + h * k3)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q = q + h / 6 * (q1 + 2 * q2 + 2 * q3 + q4)
    return ca.Function("rk4", [x, u], [xk, q])


def _options(kind: str, jit: bool, tolerance: float, max_iterations: int) -> dict[str, Any]:
    opts: dict[str, Any] = {"error_on_fail": False, "print_time": False}
    if jit:
        opts.update(
            {
                "jit": True,
                "compiler": "shell",
                "jit_options": {"compiler": c_compiler() or "gcc", "flags": ["-O1"], "verbose": False},
            }
        )
    elif kind != "ipopt_cold":
        opts["expand"] = True
    if kind == "sqp":
        opts.update(
            {
                "qpsol": "qrqp",
                "qpsol_options": {
                    "print_iter": False,
                    "print_header": False,
                    "print_info": False,
                    "error_on_fail": False,
                },
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
                "tol_pr": tolerance,
                "tol_du": tolerance,
                "max_iter": max_iterations,
                # clip negative eigenvalues of the Lagrangian's Hessian blocks ("regularize"
                # shifts the whole Hessian and stalls at a linear rate on this problem)
                "convexify_strategy": "eigen-clip",
            }
        )
        return opts
    ipopt: dict[str, Any] = {
        "print_level": 0,
        "sb": "yes",
        "tol": tolerance,
        "max_iter": max_iterations,
        "bound_relax_factor": 0.0,
    }  # bounds as given (|u| <= 1.5, not 1.5 + 1e-8)
    if kind == "ipopt":
        push = 1e-9
        ipopt.update(
            {
                "warm_start_init_point": "yes",
                "warm_start_bound_push": push,
                "warm_start_bound_frac": push,
                "warm_start_slack_bound_frac": push,
                "warm_start_slack_bound_push": push,
                "warm_start_mult_bound_push": push,
                "mu_init": 1e-6,
            }
        )
    opts["ipopt"] = ipopt
    return opts


def clean_duals(lam: FloatArray) -> FloatArray:
    """Multipliers with the interior-point residue of inactive constraints set to 0.

    IPOPT leaves ~1e-9 multipliers on inactive constraints; qrqp reads a non-zero
    multiplier as an active constraint and would spend hundreds of active-set changes
    removing them (0.4 s instead of 3 ms on the arm).
    """
    out = lam.copy()
    out[np.abs(out) <= DUAL_ZERO * (1.0 + float(np.max(np.abs(lam), initial=0.0)))] = 0.0
    return out


def solve(
    solver: Any, bounds: dict[str, FloatArray], w0: FloatArray, lam_x0: FloatArray | None, lam_g0: FloatArray | None
) -> tuple[dict[str, FloatArray], dict[str, Any]]:
    """Call an nlpsol; numpy results and its stats."""
    args: dict[str, Any] = dict(bounds, x0=w0)
    if lam_x0 is not None:
        args["lam_x0"] = lam_x0
    if lam_g0 is not None:
        args["lam_g0"] = lam_g0
    res = solver(**args)
    out = {k: np.asarray(res[k], dtype=float).reshape(-1) for k in ("x", "f", "g", "lam_x", "lam_g")}
    return out, dict(solver.stats())


def violation(bounds: dict[str, FloatArray], res: dict[str, FloatArray]) -> float:
    """Largest violation of the bounds and constraints by a solution (absolute)."""
    w, g = res["x"], res["g"]
    return float(
        max(
            np.max(bounds["lbx"] - w, initial=0.0),
            np.max(w - bounds["ubx"], initial=0.0),
            np.max(bounds["lbg"] - g, initial=0.0),
            np.max(g - bounds["ubg"], initial=0.0),
        )
    )
