r"""Continuous-time closed-loop simulation of sampled-data controllers (paper eq. 1, 51).

The plant x' = A x + G γ(t, x, Hx) + B u is integrated with SciPy's ``solve_ivp``,
augmented with the running cost J' = xᵀQx + uᵀRu (eq. 51) as an extra state, so J(t)
has the integrator's accuracy. Integration restarts at every sampling instant, which
makes the zero-order hold exact; a law's ``switch`` function becomes a terminal state
event, located to the integrator's tolerance, after which the controller is asked again.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from ._problem import check_problem, check_same_plant
from ._validation import FloatArray, as_float_array, as_symmetric, frozen, positive_scalar
from .constraints import Constraints
from .control.base import ControlLaw, Controller, certified_plant, sampling_instants
from .errors import ArgumentError, ArgumentTypeError, DimensionError, SimulationError
from .system import LureSystem
from .trajectory import Trajectory

__all__ = ["Trajectory", "simulate"]

INTEGRATORS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")
"""The methods of :func:`scipy.integrate.solve_ivp` that ``simulate`` accepts."""

MAX_EVENTS_PER_SEGMENT = 1000
"""Guard against a controller that keeps switching at the same instant."""


def _nonlinearity_evaluator(nonlinearity: Any, p: int) -> Callable[[float, FloatArray, FloatArray], FloatArray]:
    if not callable(nonlinearity) and not hasattr(nonlinearity, "evaluate"):
        raise ArgumentTypeError("nonlinearity must be callable gamma(z) or have evaluate(t, x, z)")
    evaluate = getattr(nonlinearity, "evaluate", None)
    if evaluate is not None:
        return evaluate  # type: ignore[no-any-return]
    return lambda t, x, z: nonlinearity(z)


def _check_law(law: object, n: int, m: int, t: float) -> ControlLaw:
    if not isinstance(law, ControlLaw):
        raise SimulationError(f"controller.law returned {type(law).__name__} at t={t:.6g}; expected a ControlLaw")
    if law.gain is not None and law.gain.shape != (m, n):
        raise SimulationError(
            f"controller returned a gain of shape {law.gain.shape} at t={t:.6g}; the system needs ({m}, {n})"
        )
    if law.input is not None and law.input.shape != (m,):
        raise SimulationError(
            f"controller returned an input of shape {law.input.shape} at t={t:.6g}; the system needs ({m},)"
        )
    return law


def simulate(
    system: LureSystem,
    controller: Controller,
    x0: ArrayLike,
    t_final: float,
    *,
    nonlinearity: Any,
    Q: ArrayLike | None = None,
    R: ArrayLike | None = None,
    constraints: Constraints | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_step: float = np.inf,
    method: str = "RK45",
) -> Trajectory:
    r"""Simulate the continuous-time closed loop of a plant and a controller.

    Parameters
    ----------
    system : LureSystem
        The plant's linear part and its sector.
    controller : Controller
        Asked at each sampling instant of ``controller.sample_time`` (and at switching
        events); it is ``reset()`` first.
    x0 : array_like, shape (n,)
        Initial state.
    t_final : float
        Final time > 0, seconds.
    nonlinearity : callable
        The plant's true γ: ``gamma(z)`` with z = H x of shape (p,), or an object with
        ``evaluate(t, x, z)`` (time-varying and state-dependent members, e.g.
        :class:`~lurempc.nonlinearities.WorstCase`). It need not be the controller's model.
    Q, R : array_like, optional
        Weights of the running cost (eq. 51); default zero.
    constraints : Constraints, optional
        ``max_constraint`` reports the worst row value over the run. Default: the
        constraints a certified controller is bound to (none for an uncertified one).
    rtol, atol, max_step, method :
        Passed to :func:`scipy.integrate.solve_ivp` on each segment.

    Returns
    -------
    Trajectory

    Raises
    ------
    PlantMismatchError
        If the controller is certified (built from a design, a table, or solving (33)
        for a plant) for another plant or other constraints than ``system`` and
        ``constraints``: its guarantees do not transfer.
    DimensionError
        If x0, Q, R or the constraints do not match the system, or γ returns the wrong shape.
    ValueError
        If t_final ≤ 0 or x0 is not finite.
    SimulationError
        If the state becomes non-finite (the time is reported), the integrator fails,
        or the controller returns a law of the wrong shape.
    """
    if not isinstance(system, LureSystem):
        raise ArgumentTypeError(f"system must be a LureSystem, got {type(system).__name__}")
    if not isinstance(controller, Controller):
        hint = " (for a design, pass LinearFeedback.from_design(design))" if hasattr(controller, "K") else ""
        raise ArgumentTypeError(
            f"controller must implement the Controller protocol (sample_time, reset, law), "
            f"got {type(controller).__name__}{hint}"
        )
    bound = certified_plant(controller)
    if bound is not None:
        check_same_plant(f"the controller {type(controller).__name__}", bound, (system, constraints))
        constraints = bound[1] if constraints is None else constraints
    n, m, p = system.n, system.m, system.p
    x_init = as_float_array("x0", x0).reshape(-1) if np.ndim(x0) <= 1 else None
    if x_init is None or x_init.shape != (n,):
        raise DimensionError(f"x0 must have shape ({n},), got {np.shape(x0)}")
    T = positive_scalar("t_final", t_final)
    Qm = np.zeros((n, n)) if Q is None else as_symmetric("Q", Q, n, definite="psd")
    Rm = np.zeros((m, m)) if R is None else as_symmetric("R", R, m, definite="psd")
    if constraints is not None:
        check_problem(system, constraints, what="simulate")
    positive_scalar("rtol", rtol)
    positive_scalar("atol", atol)
    if not (
        isinstance(max_step, int | float)
        and not isinstance(max_step, bool)
        and (max_step == np.inf or (np.isfinite(max_step) and max_step > 0))
    ):
        raise ArgumentError(f"max_step must be a number > 0 or inf, got {max_step!r}")
    if method not in INTEGRATORS:
        raise ArgumentError(f"method must be one of {INTEGRATORS}, got {method!r}")
    gamma = _nonlinearity_evaluator(nonlinearity, p)
    g0 = np.asarray(gamma(0.0, x_init, system.H @ x_init), dtype=float)
    if g0.shape != (p,):
        raise DimensionError(f"nonlinearity returned shape {g0.shape} for z of shape ({p},); expected ({p},)")
    if not np.all(np.isfinite(g0)):
        raise SimulationError(f"nonlinearity returned {g0} at t=0 for z={system.H @ x_init}: not finite")
    A, B, G, H = system.A, system.B, system.G, system.H

    def rhs(law: ControlLaw) -> Callable[[float, FloatArray], FloatArray]:
        K, u_const = law.gain, law.input

        def f(t: float, y: FloatArray) -> FloatArray:
            x = y[:n]
            u = K @ x if K is not None else u_const
            dx = A @ x + G @ gamma(t, x, H @ x) + B @ u
            if not np.all(np.isfinite(dx)):
                raise SimulationError(
                    f"the state derivative is not finite at t={t:.6g} s (x = {x}, gamma(Hx) = "
                    f"{gamma(t, x, H @ x)}): the state diverged or the nonlinearity returned NaN/inf"
                )
            return np.concatenate([dx, [x @ Qm @ x + u @ Rm @ u]])

        return f

    controller.reset()
    instants = sampling_instants(controller.sample_time, T)
    bounds = np.append(instants, T)
    ts: list[FloatArray] = []
    ys: list[FloatArray] = []
    us: list[FloatArray] = []
    law_times: list[float] = []
    compute: list[float] = []
    infos: list[Mapping[str, Any]] = []
    events: list[float] = []
    y = np.append(x_init, 0.0)

    def ask(t: float, x: FloatArray) -> ControlLaw:
        t0 = time.perf_counter()
        law = controller.law(t, x.copy())
        compute.append(time.perf_counter() - t0)
        law_times.append(t)
        law = _check_law(law, n, m, t)
        infos.append(law.info)
        return law

    for k in range(len(instants)):
        t_start, t_end = float(bounds[k]), float(bounds[k + 1])
        law = ask(t_start, y[:n])
        for _ in range(MAX_EVENTS_PER_SEGMENT):
            ev = None
            if law.switch is not None:
                sw = law.switch

                def ev(t: float, yy: FloatArray, sw: Callable[[FloatArray], float] = sw) -> float:
                    return float(sw(yy[:n]))

                ev.terminal = True  # type: ignore[attr-defined]
                ev.direction = -1.0  # type: ignore[attr-defined]
            sol = solve_ivp(
                rhs(law), (t_start, t_end), y, method=method, rtol=rtol, atol=atol, max_step=max_step, events=ev
            )
            if not np.all(np.isfinite(sol.y)) or sol.status == -1:
                bad = sol.t[-1] if sol.t.size else t_start
                raise SimulationError(
                    f"integration failed near t={bad:.6g} s ({sol.message}); the state may have diverged"
                )
            seg_x = sol.y[:n].T
            ts.append(sol.t)
            ys.append(sol.y.T)
            us.append(law.input_at(seg_x))
            y = sol.y[:, -1].copy()
            if sol.status == 1 and sol.t_events[0].size and sol.t[-1] < t_end:
                t_start = float(sol.t[-1])
                events.append(t_start)
                law = ask(t_start, y[:n])
                continue
            break
        else:
            raise SimulationError(
                f"more than {MAX_EVENTS_PER_SEGMENT} switching events in [{bounds[k]:.6g}, {t_end:.6g}] s: "
                "the controller keeps switching (check its switch functions)"
            )

    t_all = np.concatenate(ts)
    y_all = np.vstack(ys)
    x_all, u_all = y_all[:, :n], np.vstack(us)
    max_c = None if constraints is None else constraints.max_value(x_all, u_all)
    return Trajectory(
        t=frozen(t_all),
        x=frozen(x_all),
        u=frozen(u_all),
        cost=frozen(y_all[:, n].copy()),
        sample_times=frozen(instants.copy()),
        event_times=frozen(np.array(events)),
        law_times=frozen(np.array(law_times)),
        compute_times=frozen(np.array(compute)),
        step_info=tuple(infos),
        max_constraint=max_c,
        state_names=system.state_names,
        input_names=system.input_names,
        state_units=system.state_units,
        input_units=system.input_units,
    )
