"""One run of a campaign, and the task that runs a batch of them on a worker (internal).

:func:`run_batch` is the Dask task: a pure function of the campaign's payload (the plant
and the designs as documents, scattered once) and a list of run specifications, so a
retried task gives the same records. Each run goes through :func:`run_recorded`, which
calls the engine of the run (:data:`RUNNERS`, the seam where a faster simulator plugs
in: a function of one run specification and the worker's :class:`Context` that returns
the run's record) and turns any exception into a record that carries its type and message.

The record's checks (:func:`measure`), with the certificate *in force* on each segment
between two controller calls (Theorem 1's E; the table's E_j; the robust NMPC's E_k):

* ``worst_constraint``: max over the output grid (``max_step``) and the rows of
  c_iᵀx + d_iᵀu; ``worst_constraint_events`` the same at the controller's instants;
* ``max_level``: max of xᵀP x/α over the grid (> 1: the state left the certified ellipsoid);
* ``lyapunov_increase``: the largest increase of xᵀP x/α between consecutive grid points
  inside one segment (Lemma 2: for γ in the sector it decreases along every segment).
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import FloatArray
from ..constraints import Constraints
from ..control.base import ControlLaw, Controller
from ..control.linear import LinearFeedback
from ..control.offline_mpc import OfflineMPC
from ..control.robust_mpc import RobustMPC
from ..errors import SimulationError
from ..nonlinearities import WorstCase
from ..simulate import simulate
from ..trajectory import Trajectory
from ._designs import CampaignDesigns
from ._members import build_member
from ._plant import CampaignPlant
from ._spec import CERTIFIED

__all__ = [
    "VIOLATION_TOL",
    "EXIT_TOL",
    "LYAPUNOV_RTOL",
    "LYAPUNOV_ATOL",
    "RUNNERS",
    "TIMING_COLUMNS",
    "Certificate",
    "RunOutput",
    "Context",
    "Witness",
    "run_batch",
    "run_recorded",
    "simulate_run",
    "measure",
    "level_series",
    "base_record",
    "run_with_simulate",
    "failed_record",
    "context",
]

VIOLATION_TOL = 1e-6
"""A row value above 1 + VIOLATION_TOL is a violation. The integrator's tolerances
(rtol 1e-8, atol 1e-10) place the state to ~1e-8 relatively; the margin is 100 times that."""

EXIT_TOL = 1e-7
"""A level xᵀPx/α above 1 + EXIT_TOL is an exit from the certified ellipsoid. It lies above
the certification's point tolerance (``certify.ROW_TOL`` = 1e-9) and the integrator's
relative error (~1e-8), and below the offline NMPC's exit event (``OfflineMPC.EXIT_RTOL``
= 1e-6), so a state that leaves E_j is counted before the look-up restarts."""

LYAPUNOV_RTOL = 1e-6
LYAPUNOV_ATOL = 1e-9
"""An increase of xᵀPx/α between two grid points larger than LYAPUNOV_RTOL times the level
plus LYAPUNOV_ATOL counts (the integrator's rtol 1e-8 and atol 1e-10 with a margin of 100)."""

TIMING_COLUMNS = ("compute_median_ms", "compute_max_ms", "wall_time_s")
"""The columns that measure this machine, not the closed loop: they differ between two runs of a record."""

Certificate = tuple[FloatArray, float] | None


class Witness:
    """A controller wrapped so that the certificate in force is known at every instant.

    After each ``law`` call it records the (P, α) the controller applies (None for the
    QIH-NMPC's steps, which certify nothing against another γ) and the time of the
    controller's own call (without this bookkeeping); :meth:`adversary` is the
    :class:`~lurempc.WorstCase` of the P in force, built when first asked.
    """

    def __init__(self, controller: Controller, kind: str, terminal: Certificate = None) -> None:
        self.inner, self.kind, self._terminal = controller, kind, terminal
        self.certified_for = getattr(controller, "certified_for", None)
        self._system = None if self.certified_for is None else self.certified_for[0]
        self.reset_records()

    def reset_records(self) -> None:
        self.certificates: list[Certificate] = []
        self.compute_times: list[float] = []
        self._in_force: Certificate = None
        self._adversary: WorstCase | None = None

    @property
    def sample_time(self) -> Any:
        return self.inner.sample_time

    def reset(self) -> None:
        self.inner.reset()
        self.reset_records()

    def law(self, t: float, x: FloatArray) -> ControlLaw:
        t0 = time.perf_counter()
        law = self.inner.law(t, x)
        self.compute_times.append(time.perf_counter() - t0)
        cert = self._certificate()
        self.certificates.append(cert if self.kind in CERTIFIED else None)
        if cert is None or self._in_force is None or cert[0] is not self._in_force[0]:
            self._in_force, self._adversary = cert, None
        return law

    def adversary(self) -> WorstCase | None:
        """The worst case of the certificate in force (None before the first law)."""
        if self._adversary is None and self._in_force is not None and self._system is not None:
            self._adversary = WorstCase(self._system, self._in_force[0])
        return self._adversary

    def _certificate(self) -> Certificate:
        c = self.inner
        if isinstance(c, LinearFeedback):
            return None if c.region is None else (c.region.P, c.region.alpha)
        if isinstance(c, OfflineMPC):
            j = c.index
            return c.table.P[j], float(c.table.alpha[j])
        if isinstance(c, RobustMPC):
            E = c.ellipsoid
            return None if E is None else (E.P, E.alpha)
        return self._terminal  # QIH-NMPC: its terminal region, attacked but not judged


@dataclass(frozen=True, eq=False)
class RunOutput:
    """What an engine returns for one run: the trajectory, the certificate in force and the
    controller's own compute time at each controller call."""

    trajectory: Trajectory
    certificates: list[Certificate]
    compute_times: list[float]


@dataclass(eq=False)
class Context:
    """What a worker keeps between the runs of a campaign: the plant, the designs, built controllers."""

    plant: CampaignPlant
    designs: CampaignDesigns
    controllers: dict[Any, Controller] = field(default_factory=dict)

    def controller(self, kind: str, sample_times: list[float] | None) -> Controller:
        """The controller of a run (built once per worker thread and reset before each run)."""
        key = (kind, None if sample_times is None else tuple(sample_times))
        if key not in self.controllers:
            if sample_times is not None:  # jittered instants: one controller per run
                self.controllers = {k: v for k, v in self.controllers.items() if k[1] is None}
            self.controllers[key] = self._build(kind, sample_times)
        return self.controllers[key]

    def _build(self, kind: str, sample_times: list[float] | None) -> Controller:
        p, d, cfg = self.plant, self.designs, self.plant.settings
        if kind == "linear" and d.linear is not None:
            return LinearFeedback.from_design(d.linear)
        if kind == "offline" and d.table is not None:
            return OfflineMPC(d.table)
        if kind == "robust":
            T = cfg.robust_sample_time if sample_times is None else sample_times
            return RobustMPC(p.system, p.constraints, p.Q, p.R, tau=cfg.tau, sample_time=T)
        if kind == "qih" and d.terminal is not None:
            from ..control.qih_nmpc import QIHNMPC

            return QIHNMPC(
                p.system,
                p.model_member(),
                p.constraints,
                p.Q,
                p.R,
                d.terminal,
                horizon=cfg.qih_horizon,
                sample_time=cfg.qih_sample_time,
            )
        raise SimulationError(f"the campaign has no design for the controller {kind!r}")

    def terminal(self) -> Certificate:
        t = self.designs.terminal
        return None if t is None else (t.P, t.alpha)


_LOCAL = threading.local()


def context(payload: Mapping[str, Any]) -> Context:
    """The worker's context for a campaign's payload, rebuilt (and verified) once per thread."""
    cache: dict[str, Context] = getattr(_LOCAL, "contexts", {})
    key = payload["key"]
    if key not in cache:
        plant = CampaignPlant.from_document(payload["plant"])
        cache = {key: Context(plant, CampaignDesigns.from_documents(payload["designs"]))}
        _LOCAL.contexts = cache
    return cache[key]


def simulate_run(spec: Mapping[str, Any], ctx: Context) -> RunOutput:
    """The closed loop of one run with :func:`~lurempc.simulate`."""
    p = ctx.plant
    witness = Witness(ctx.controller(spec["controller"], spec["sample_times"]), spec["controller"], ctx.terminal())
    gamma = build_member(spec["nonlinearity"], p.system, witness.adversary)
    traj = simulate(
        p.system,
        witness,
        np.array(spec["x0"], dtype=float),
        spec["t_final"],
        nonlinearity=gamma,
        Q=p.Q,
        R=p.R,
        constraints=p.constraints,
        rtol=spec["rtol"],
        atol=spec["atol"],
        max_step=spec["max_step"],
    )
    return RunOutput(traj, witness.certificates, witness.compute_times)


def run_with_simulate(spec: Mapping[str, Any], ctx: Context) -> dict[str, Any]:
    """The record of one run simulated by :func:`~lurempc.simulate` (the engine ``"simulate"``)."""
    return measure(spec, simulate_run(spec, ctx), ctx.plant.constraints)


RUNNERS: dict[str, Callable[[Mapping[str, Any], Context], dict[str, Any]]] = {"simulate": run_with_simulate}
"""Engine name → the function that runs one specification and returns its record (the seam)."""


def base_record(spec: Mapping[str, Any]) -> dict[str, Any]:
    """The columns that describe the run (everything needed to replay it)."""
    rec: dict[str, Any] = {
        "run": spec["run"],
        "controller": spec["controller"],
        "index": spec["index"],
        "seed": spec["seed"],
        "family": spec["family"],
        "nonlinearity": json.dumps(spec["nonlinearity"], sort_keys=True),
        "start": spec["start"],
        "engine": spec["engine"],
    }
    for k, v in enumerate(spec["x0"]):
        rec[f"x0_{k}"] = float(v)
    rec["spec"] = json.dumps(spec, sort_keys=True, allow_nan=False)
    return rec


def _segments(traj: Trajectory) -> list[slice]:
    """The output points of each controller call: the time repeats where a new law starts."""
    t = traj.t
    cuts = [0, *(np.flatnonzero(t[1:] == t[:-1]) + 1).tolist(), len(t)]
    return [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]


def level_series(traj: Trajectory, certs: list[Certificate]) -> tuple[list[slice], list[FloatArray]] | None:
    """The segments of a run and xᵀPx/α of its points for the certificate in force (None: uncertified)."""
    segs = _segments(traj)
    if len(segs) != len(certs):  # a zero-length segment: attribute by time instead
        idx = np.searchsorted(traj.law_times, [traj.t[s.start] for s in segs], side="right") - 1
        certs = [certs[max(int(i), 0)] for i in idx]
    levels = []
    for seg, cert in zip(segs, certs, strict=True):
        if cert is None:
            return None
        x = traj.x[seg]
        levels.append(np.einsum("ij,jk,ik->i", x, cert[0], x) / cert[1])
    return segs, levels


def _levels(traj: Trajectory, certs: list[Certificate]) -> tuple[float, float, int]:
    """(max level, largest increase of the level inside a segment, segments with an increase)."""
    series = level_series(traj, certs)
    if series is None:
        return math.nan, math.nan, 0
    worst, rise, count = -math.inf, -math.inf, 0
    for level in series[1]:
        worst = max(worst, float(level.max()))
        if level.size > 1:
            d = np.diff(level)
            rise = max(rise, float(d.max()))
            count += int(np.any(d > LYAPUNOV_RTOL * level[:-1] + LYAPUNOV_ATOL))
    return worst, (rise if math.isfinite(rise) else 0.0), count


def _step_counts(traj: Trajectory, kind: str) -> int | None:
    """Steps applied without a certificate at the measured state (None: the scheme certifies none)."""
    if kind == "robust":
        return sum(not bool(i.get("certified", True)) for i in traj.step_info)
    if kind == "offline":
        return sum(bool(i.get("restarted", False)) for i in traj.step_info)
    if kind == "linear":
        return 0
    return None


def measure(spec: Mapping[str, Any], output: RunOutput, constraints: Constraints) -> dict[str, Any]:
    """The record of a finished run (see the module notes for the checks)."""
    rec = base_record(spec)
    traj, certs = output.trajectory, output.certificates
    values = constraints.values(traj.x, traj.u)  # (T, r)
    per_row = values.max(axis=0)
    segs = _segments(traj)
    ends = sorted({s.start for s in segs} | {s.stop - 1 for s in segs})
    finite = bool(np.all(np.isfinite(traj.x)))
    level, rise, rises = _levels(traj, certs)
    kind = spec["controller"]
    certified = kind in CERTIFIED
    ms = 1e3 * np.asarray(output.compute_times)
    rec |= {
        "outcome": "ok" if finite else "nan",
        "error_type": "",
        "error": "",
        "worst_constraint": float(per_row.max()),
        "worst_row": int(per_row.argmax()),
        "worst_constraint_events": float(values[ends].max()),
        "violated": bool(per_row.max() > 1.0 + VIOLATION_TOL),
        "max_level": level,
        "exited": bool(level > 1.0 + EXIT_TOL) if certified else None,
        "lyapunov_increase": rise,
        "lyapunov_increases": rises if certified else None,
        "final_state_norm": float(np.linalg.norm(traj.final_state)),
        "J_final": traj.final_cost,
        "steps": len(traj.law_times),
        "events": len(traj.event_times),
        "fallbacks": traj.fallbacks,
        "uncertified_steps": _step_counts(traj, kind),
        "compute_median_ms": float(np.median(ms)) if ms.size else math.nan,
        "compute_max_ms": float(ms.max()) if ms.size else math.nan,
    }
    return rec


def failed_record(spec: Mapping[str, Any], exc: BaseException) -> dict[str, Any]:
    """The record of a run that raised: its type and message, no measurements."""
    rec = base_record(spec)
    message = " ".join(str(exc).split())[:2000]
    diverged = isinstance(exc, SimulationError) and ("not finite" in message or "diverged" in message)
    rec |= {"outcome": "nan" if diverged else "error", "error_type": type(exc).__name__, "error": message}
    return rec


def run_recorded(spec: Mapping[str, Any], ctx: Context) -> dict[str, Any]:
    """The record of one run; an exception of the run becomes a record (it never stops the batch)."""
    t0 = time.perf_counter()
    try:
        runner = RUNNERS.get(spec["engine"])
        if runner is None:
            raise SimulationError(f"unknown engine {spec['engine']!r}; this worker has {sorted(RUNNERS)}")
        rec = runner(spec, ctx)
    except Exception as exc:  # noqa: BLE001 - every failure of a run is data of the campaign
        rec = failed_record(spec, exc)
    rec["wall_time_s"] = time.perf_counter() - t0
    return rec


def run_batch(payload: Mapping[str, Any], runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The Dask task: the records of a batch of runs (a pure function of its arguments).

    Parameters
    ----------
    payload : mapping
        ``{"key": content hash, "plant": plant document, "designs": design documents}``,
        scattered to the workers once.
    runs : list of dict
        Run specifications (:func:`~lurempc.campaign._spec.run_specs`).
    """
    ctx = context(payload)
    return [run_recorded(spec, ctx) for spec in runs]
