"""The record of one closed-loop run: states, inputs, cost and the controller's steps."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ._validation import FloatArray

__all__ = ["Trajectory", "SectorExcursion"]


@dataclass(frozen=True)
class SectorExcursion:
    """Where and by how much a run left the sector the certificates assume (1c), or its range.

    Attributes
    ----------
    first_time : float
        The first time it was seen, seconds.
    worst : float
        The largest excess: for the sector, max(−γ_i z_i, γ_i z_i − β_i z_i²)/(β_i z_i²)
        (how far γ_i/z_i left [0, β_i], relative to β_i); for the range, |z_i|/z_max_i − 1.
    worst_time : float
        When the largest excess was seen, seconds.
    component : int
        The i of the largest excess.
    """

    first_time: float
    worst: float
    worst_time: float
    component: int


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A closed-loop run. Time is along axis 0: ``x[k]`` is the state at ``t[k]``.

    At a sampling instant or a switching event the time appears twice: once with the
    input of the old law, once with the new one, so that plots show the steps of u.

    Attributes
    ----------
    t : ndarray, shape (T,)
    x : ndarray, shape (T, n)
    u : ndarray, shape (T, m)
    cost : ndarray, shape (T,)
        Running cost J(t) = ∫_0^t xᵀQx + uᵀRu ds (eq. 51); zero if Q and R were None.
    sample_times : ndarray, shape (k,)
        The sampling instants at which the controller was asked.
    event_times : ndarray, shape (e,)
        The switching events (state events) at which it was asked again.
    law_times : ndarray, shape (k + e,)
        Every instant the controller was asked, in order.
    compute_times : ndarray, shape (k + e,)
        Wall time of each ``controller.law`` call, seconds.
    step_info : tuple of mapping
        The ``info`` of each returned law (solver statistics, index, fallback...).
    max_constraint : float or None
        max over the output points and over the rows of c_iᵀx + d_iᵀu (≤ 1 means
        feasible). The output points are the integrator's steps (pass ``max_step`` to
        simulate for a finer grid); between them the value is not sampled.
    state_names, input_names, state_units, input_units : tuple of str
        From the simulated :class:`~lurempc.LureSystem` (for plots and exports).
    sector_violation : SectorExcursion or None
        Whether the true γ left the system's sector [0, β z] at the integrator's points
        (the certificates assume it does not); None if it stayed inside.
    range_exit : SectorExcursion or None
        Whether the state left the range ``|(Hx)_i| ≤ z_max[i]`` where the sector holds;
        None if it stayed inside (always None for z_max = ∞).
    uncertified_steps : int
        How many laws were issued with ``info['certified']`` False: the certificate in
        force no longer held at the measured state.
    """

    t: FloatArray
    x: FloatArray
    u: FloatArray
    cost: FloatArray
    sample_times: FloatArray
    event_times: FloatArray
    law_times: FloatArray
    compute_times: FloatArray
    step_info: tuple[Mapping[str, Any], ...]
    max_constraint: float | None
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    state_units: tuple[str, ...] = ()
    input_units: tuple[str, ...] = ()
    sector_violation: SectorExcursion | None = None
    range_exit: SectorExcursion | None = None
    uncertified_steps: int = 0

    @property
    def fallbacks(self) -> int:
        """How many laws were a fallback to a previous solution (``info['fallback']``)."""
        return sum(bool(i.get("fallback", False)) for i in self.step_info)

    @property
    def final_state(self) -> FloatArray:
        return self.x[-1]

    @property
    def final_cost(self) -> float:
        return float(self.cost[-1])

    def settling_time(self, threshold: float = 0.02) -> float | None:
        """First time after which ‖x(t)‖∞ ≤ threshold · ‖x(0)‖∞ for the rest of the run.

        Returns None if the state is still above the threshold at the end.
        """
        scale = float(np.abs(self.x[0]).max()) or 1.0
        above = np.flatnonzero(np.abs(self.x).max(axis=1) > threshold * scale)
        if above.size == 0:
            return float(self.t[0])
        if above[-1] == len(self.t) - 1:
            return None
        return float(self.t[above[-1] + 1])

    def sample(self, t: ArrayLike) -> FloatArray:
        """States interpolated linearly at times t (for comparisons on a common grid)."""
        tq = np.asarray(t, dtype=float)
        return np.stack([np.interp(tq, self.t, self.x[:, i]) for i in range(self.x.shape[1])], axis=-1)
