"""Per-solve time of QIH-NMPC on the robot arm for each solver option (SPEC §5, §8).

Runs the paper's closed loop (T_p = 2 s, 80 intervals of 0.025 s, 2.5 s from
x0 = [1.1, 0, 0, 0], γ = sin z + z) once per option and prints, from the same run, the
median / 90th percentile / maximum of the solver call's wall time over the warm-started
solves of ``--repeat`` runs (the first, cold solve of each run is reported apart), the build time, and the ratio of the
medians to IPOPT without JIT. Also checks that every option gives the same closed loop.

    python benchmarks/qih_step.py            # all options (JIT needs a C compiler)
    python benchmarks/qih_step.py --no-jit   # skip the compiled variants
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import lurempc as lm
from lurempc.control._qih_ocp import c_compiler
from lurempc.control.qih_nmpc import QIHNMPC
from lurempc.simulate import simulate


def run_option(arm, terminal, solver: str, jit: bool | None, repeat: int) -> dict[str, object]:
    t0 = time.perf_counter()
    mpc = QIHNMPC(
        arm.system,
        arm.gamma,
        arm.constraints,
        arm.Q,
        arm.R,
        terminal,
        horizon=arm.qih_horizon,
        sample_time=arm.qih_sample_time,
        solver=solver,
        jit=jit,
    )
    build = time.perf_counter() - t0
    first, warm, law, iters = [], [], [], []
    for _ in range(repeat):  # simulate() resets the controller: each run starts cold
        traj = simulate(
            arm.system, mpc, arm.x0, arm.t_final, nonlinearity=arm.gamma, Q=arm.Q, R=arm.R, constraints=arm.constraints
        )
        solve = [i["solve_time"] for i in traj.step_info]
        first.append(solve[0])
        warm += solve[1:]
        law += list(traj.compute_times[1:])
        iters += [i["iterations"] for i in traj.step_info[1:]]
    return {
        "label": f"{solver}{' + jit' if mpc.jit else ''}",
        "build": build,
        "first": float(np.median(first)),
        "median": float(np.median(warm)),
        "p90": float(np.percentile(warm, 90)),
        "max": float(np.max(warm)),
        "law": float(np.median(law)),
        "iters": float(np.median(iters)),
        "fallbacks": traj.fallbacks,
        "retried": sum(bool(i["retried"]) for i in traj.step_info),
        "J": traj.final_cost,
        "u_max": float(np.abs(traj.u).max()),
        "traj": traj,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-jit", action="store_true", help="skip the JIT-compiled variants")
    parser.add_argument("--repeat", type=int, default=3, help="closed-loop runs per option (default 3)")
    args = parser.parse_args()
    arm = lm.examples.flexible_link_arm()
    terminal = lm.design_terminal_region(
        arm.system, arm.constraints, arm.Q, arm.R, tau=arm.tau, alpha_max=arm.alpha_max
    )
    jit_ok = c_compiler() is not None and not args.no_jit
    options = [("ipopt", False), ("sqp", False), ("auto", False)]
    if jit_ok:
        options += [("ipopt", True), ("sqp", True), ("auto", True)]
    results = [run_option(arm, terminal, solver, jit, args.repeat) for solver, jit in options]
    base = results[0]
    grid = np.linspace(0.0, arm.t_final, 251)
    ref = base["traj"].sample(grid)  # type: ignore[union-attr]
    print(
        f"QIH-NMPC on the robot arm: {args.repeat} x {len(base['traj'].step_info)} solves, "  # type: ignore[union-attr]
        f"N = 80, C compiler: {c_compiler() or 'none'}"
    )
    head = (
        f"{'option':<14}{'build s':>9}{'cold ms':>9}{'median ms':>11}{'p90 ms':>9}{'max ms':>9}"
        f"{'law ms':>9}{'iters':>7}{'fb':>4}{'retry':>6}{'J(2.5)':>9}{'max|dx|':>10}{'ratio':>7}"
    )
    print(head)
    print("-" * len(head))
    for r in results:
        dx = float(np.abs(r["traj"].sample(grid) - ref).max())  # type: ignore[union-attr]
        print(
            f"{r['label']:<14}{r['build']:>9.2f}{1e3 * r['first']:>9.2f}{1e3 * r['median']:>11.3f}"
            f"{1e3 * r['p90']:>9.3f}{1e3 * r['max']:>9.3f}{1e3 * r['law']:>9.3f}{r['iters']:>7.0f}"
            f"{r['fallbacks']:>4}{r['retried']:>6}{r['J']:>9.5f}{dx:>10.1e}"
            f"{base['median'] / r['median']:>7.1f}"
        )  # type: ignore[operator]
    print(
        "ratio = median of ipopt (no JIT) / median of the option, same run; "
        "max|dx| = largest state difference from the ipopt closed loop"
    )
    print(f"max |u| = {results[0]['u_max']:.4f} (bound {arm.u_max})")


if __name__ == "__main__":
    main()
