"""Per-step cost of the robust NMPC of Theorem 3 on the robot arm (paper Sec. 8).

Along the closed-loop trajectory from x0 (sampling 0.125 s, 2.5 s, true γ = sin z + z)
the SDP (33) is solved at every sampling instant x_k by

(a) the naive approach: build the CVXPY problem anew at each step and solve it with
    Clarabel (what a YALMIP-style script does);
(b) the library's controller, ``RobustMPC.law`` (conic data built once, handed to
    Clarabel directly; the time includes the independent verification);
(c) for reference, one CVXPY problem with the state as a DPP parameter, re-solved.

The three are timed interleaved, step by step, in the same run, so that machine load
affects them alike. Steps at which the controller is frozen (α_k below its floor, no
solve) are left out of the comparison and counted separately.

Run:  python benchmarks/robust_mpc_step.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import cvxpy as cp
import numpy as np

import lurempc as lm
from lurempc import lmi
from lurempc.certify import SOLVE_MARGIN
from lurempc.control.robust_mpc import RobustMPC
from lurempc.design import sdp
from lurempc.simulate import simulate


def naive_step(arm: lm.examples.FlexibleLinkArm, tau: float, x: np.ndarray) -> float:
    """Build (33) from scratch with CVXPY and solve it with Clarabel; return α."""
    s, c = arm.system, arm.constraints
    n, m, p = s.n, s.m, s.p
    Qh, Rh = lmi.symmetric_sqrt(arm.Q), lmi.symmetric_sqrt(arm.R)
    eps = SOLVE_MARGIN
    X = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    a = cp.Variable()
    beta = np.diag(s.beta)
    S = -(s.A @ X + X @ s.A.T + s.B @ Y + Y.T @ s.B.T)
    N = -(a * s.G + (tau / 2) * X @ s.H.T @ beta.T)
    M = cp.bmat(
        [
            [S, N, X @ Qh, Y.T @ Rh],
            [N.T, a * tau * np.eye(p), np.zeros((p, n)), np.zeros((p, m))],
            [Qh @ X, np.zeros((n, p)), a * np.eye(n), np.zeros((n, m))],
            [Rh @ Y, np.zeros((m, p)), np.zeros((m, n)), a * np.eye(m)],
        ]
    )
    cons = [0.5 * (M + M.T) >> eps * np.eye(2 * n + p + m), a >= eps, X >> eps * np.eye(n)]
    for ci, di in zip(*c.lmi_rows(), strict=True):
        v = cp.reshape(ci @ X + di @ Y, (1, n), order="C")
        R = cp.bmat([[np.array([[1.0 - eps]]), v], [v.T, X]])
        cons.append(0.5 * (R + R.T) >> 0)
    xr = (x / np.sqrt(1.0 - eps)).reshape(-1, 1)
    Pm = cp.bmat([[np.ones((1, 1)), xr.T], [xr, X]])
    cons.append(0.5 * (Pm + Pm.T) >> 0)
    prob = cp.Problem(cp.Minimize(a), cons)
    prob.solve(solver=cp.CLARABEL)
    np.linalg.solve(X.value, Y.value.T)  # K, as a user would
    return float(a.value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5, help="sweeps over the trajectory (default 5)")
    args = parser.parse_args()

    arm = lm.examples.flexible_link_arm()
    tau, T = arm.tau, arm.robust_sample_time
    mpc = RobustMPC(arm.system, arm.constraints, arm.Q, arm.R, tau=tau, sample_time=T)
    tr = simulate(
        arm.system, mpc, arm.x0, arm.t_final, nonlinearity=arm.gamma, Q=arm.Q, R=arm.R, constraints=arm.constraints
    )
    states = [tr.x[np.flatnonzero(tr.t == t)[-1]] for t in tr.law_times]
    solved = [i["status"] != "frozen" for i in tr.step_info]
    print(
        f"closed loop: {len(states)} samples, {sum(solved)} solves, {len(states) - sum(solved)} frozen, "
        f"{tr.fallbacks} fallbacks, J(2.5) = {tr.final_cost:.4f}, max row value = {tr.max_constraint:.4f}"
    )

    Qh, Rh = lmi.symmetric_sqrt(arm.Q), lmi.symmetric_sqrt(arm.R)
    lp = sdp.build_problem(
        arm.system, arm.constraints, tau=tau, objective="min_alpha", Q_half=Qh, R_half=Rh, with_point=True
    )
    times: dict[str, list[float]] = {"naive": [], "param": [], "library": []}
    worst_alpha_gap = 0.0
    for _ in range(args.repeats):
        mpc.reset()
        for t, x, keep in zip(tr.law_times, states, solved, strict=True):
            t0 = time.perf_counter()
            law = mpc.law(t, x)
            t_lib = time.perf_counter() - t0
            if not keep:
                continue
            t0 = time.perf_counter()
            a_naive = naive_step(arm, tau, x)
            t_naive = time.perf_counter() - t0
            t0 = time.perf_counter()
            lp.point.value = x
            sdp.solve(lp, what="benchmark")
            sdp.values(lp)
            t_param = time.perf_counter() - t0
            times["naive"].append(t_naive)
            times["param"].append(t_param)
            times["library"].append(t_lib)
            if not law.info["fallback"]:
                worst_alpha_gap = max(worst_alpha_gap, abs(law.info["alpha"] - a_naive) / a_naive)

    print(f"\nper-step time over {len(times['naive'])} solves ({args.repeats} sweeps), milliseconds")
    print(f"{'approach':<44}{'median':>9}{'p90':>9}{'ratio':>9}")
    lib_med = np.median(times["library"])
    labels = {
        "naive": "(a) naive: rebuild CVXPY problem, Clarabel",
        "param": "(c) CVXPY parameter re-solve",
        "library": "(b) RobustMPC.law (direct Clarabel)",
    }
    for key in ("naive", "param", "library"):
        v = 1e3 * np.array(times[key])
        print(f"{labels[key]:<44}{np.median(v):9.2f}{np.percentile(v, 90):9.2f}{np.median(times[key]) / lib_med:9.1f}x")
    ratio = np.median(times["naive"]) / lib_med
    p90_ratio = np.percentile(times["naive"], 90) / np.percentile(times["library"], 90)
    print(
        f"\nnaive / library: {ratio:.1f}x at the median, {p90_ratio:.1f}x at p90; "
        f"largest relative difference of alpha_k: {worst_alpha_gap:.1e}"
    )


if __name__ == "__main__":
    main()
