r"""The batch closed-loop simulator: many runs advanced together by one vectorised Dormand–Prince 5(4).

Each run r integrates x' = A x + G γ_r(t, x, Hx) + B u, u = K_r x + v_r from its own
controller, and the running cost J' = xᵀQx + uᵀRu (eq. 51) as an extra state, with its own
step size. Every arithmetic decision of one run is that of SciPy's ``RK45`` as
:func:`lurempc.simulate` uses it (tableau, error norm over (x, J), step-size controller,
initial step after each restart, event location on the quartic dense output), so a run
takes the same steps and agrees with ``simulate`` to rounding for a smooth γ.

Modules (layer "simulation", below io and campaigns):

- :mod:`.dopri` — the numerics, row by row (no lurempc objects);
- :mod:`.gamma` — the true γ of every run, through the members' stack API
  (:meth:`lurempc.SectorNonlinearity.stack`);
- :mod:`.state`, :mod:`.engine`, :mod:`.records` — the per-run state, the loop (stops,
  events, controller calls) and the continuous-time records;
- :mod:`.checks`, :mod:`.monitor` — argument checks, limits and the sector monitor,
  shared with :func:`lurempc.simulate`;
- :mod:`.api` — :func:`simulate_batch` and :class:`RunRecord`.

A campaign calls :func:`simulate_batch` once per batch of runs of one controller kind and
one kind of γ (B ≈ 200–1000; below ``BATCH_BREAK_EVEN`` ≈ 8 runs ``simulate`` is faster)
and turns each :meth:`RunRecord.as_dict` into a table row.
"""

from .api import BATCH_BREAK_EVEN, EXIT_TOL, RunRecord, simulate_batch
from .checks import MAX_EVALUATIONS, MAX_EVENTS_PER_SEGMENT
from .monitor import RANGE_RTOL, SECTOR_RTOL
from .records import LYAPUNOV_ATOL, LYAPUNOV_RTOL

__all__ = [
    "BATCH_BREAK_EVEN",
    "EXIT_TOL",
    "LYAPUNOV_ATOL",
    "LYAPUNOV_RTOL",
    "MAX_EVALUATIONS",
    "MAX_EVENTS_PER_SEGMENT",
    "RANGE_RTOL",
    "SECTOR_RTOL",
    "RunRecord",
    "simulate_batch",
]
