"""The true nonlinearities of a campaign: families of sector members, drawn from a seed (internal).

A member is described by a JSON-ready mapping ``{"kind": ..., "beta": [...], ...}`` that
holds every parameter (so a run can be replayed from its record) and is rebuilt by
:func:`build_member`. Every member lies in the plant's sector [0, β z] (eq. 1c) — on the
whole line, or, for :class:`~lurempc.IdentityMinusSin`, on the plant's range
``|z_i| ≤ z_max[i]``, which every certificate keeps (the rows of
:meth:`~lurempc.LureSystem.range_rows`).

The family ``worst_case`` is the adversary of the certificate *currently in force*: at
each instant it is :class:`~lurempc.WorstCase` for the ellipsoid that the controller
applies at that moment (Theorem 1's E, the offline table's E_j, the robust NMPC's E_k),
so it maximises d/dt xᵀPx for the very P whose decrease the controller relies on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import ArgumentError
from ..nonlinearities import (
    DeadZone,
    IdentityMinusSin,
    LowerEdge,
    RandomSmooth,
    Saturation,
    SectorNonlinearity,
    SinPlusIdentity,
    Switching,
    Tanh,
    UpperEdge,
    WorstCase,
)
from ..system import LureSystem

__all__ = [
    "FAMILIES",
    "FAMILY_LABELS",
    "SWITCHING_PERIODS",
    "FRACTION_RANGE",
    "InForceAdversary",
    "valid_families",
    "draw_member",
    "build_member",
    "member_label",
]

FAMILIES = (
    "sin_plus_identity",
    "identity_minus_sin",
    "tanh",
    "saturation",
    "dead_zone",
    "lower_edge",
    "upper_edge",
    "random_smooth",
    "switching",
    "worst_case",
)
"""Every family of true nonlinearities a campaign knows, in the order runs cycle through them."""

FAMILY_LABELS = {
    "sin_plus_identity": "sin z + z",
    "identity_minus_sin": "z - sin z",
    "tanh": "beta tanh z",
    "saturation": "saturation",
    "dead_zone": "dead zone",
    "lower_edge": "gamma = 0",
    "upper_edge": "gamma = beta z",
    "random_smooth": "random smooth",
    "switching": "switching",
    "worst_case": "worst case",
}
"""Short names of the families for tables and figures."""

SWITCHING_PERIODS = (0.05, 0.5)
"""Range (s) of the switching member's period, drawn log-uniformly."""

FRACTION_RANGE = (0.05, 1.0)
"""Range of a saturation limit or dead-zone width, as a fraction of the largest |z_i| on the start ellipsoid."""

RANDOM_SMOOTH_GAINS = (1.0, 8.0)
"""Range of :class:`~lurempc.RandomSmooth`'s ``gain`` (larger: closer to the sector's edges)."""

SECTOR_SLACK = 1e-12
"""A catalogue member's β may exceed the plant's by this relative amount (rounding of its formula)."""


def valid_families(system: LureSystem) -> tuple[str, ...]:
    """The families whose members lie in the plant's sector (on its range, where it has one).

    ``sin_plus_identity`` (slope up to 2) needs β ≥ 2; ``identity_minus_sin`` on the range
    z_max needs β ≥ 1 − sin ẑ/ẑ; the other families are scaled to the plant's β.

    Examples
    --------
    >>> narrow = LureSystem([[0.0]], [[1.0]], [[1.0]], [[1.0]], beta=1.5)  # z - sin z needs 1.22, sin z + z 2
    >>> valid_families(narrow)[:3]
    ('identity_minus_sin', 'tanh', 'saturation')
    """
    beta = system.beta
    out = []
    for kind in FAMILIES:
        if kind == "sin_plus_identity" and np.any(2.0 > beta * (1.0 + SECTOR_SLACK)):
            continue
        if kind == "identity_minus_sin" and np.any(_ims(system).beta > beta * (1.0 + SECTOR_SLACK)):
            continue
        out.append(kind)
    return tuple(out)


def _ims(system: LureSystem) -> IdentityMinusSin:
    return IdentityMinusSin(z_max=system.z_max, p=system.p)


def draw_member(kind: str, rng: np.random.Generator, system: LureSystem, z_scale: np.ndarray) -> dict[str, Any]:
    """The description of one member of ``kind``, its parameters drawn from ``rng``.

    Parameters
    ----------
    kind : str
        One of :data:`FAMILIES`.
    rng : numpy.random.Generator
        The run's generator for its nonlinearity (from the campaign seed and the run index).
    system : LureSystem
        Supplies β and the range.
    z_scale : ndarray, shape (p,)
        The largest |z_i| = |(Hx)_i| on the start ellipsoid: the scale of a saturation
        limit and a dead-zone width.
    """
    p = system.p
    beta = [float(b) for b in system.beta]
    desc: dict[str, Any] = {"kind": kind, "beta": beta}
    if kind == "identity_minus_sin":
        desc["z_max"] = [None if math.isinf(z) else float(z) for z in system.z_max]
    elif kind in ("saturation", "dead_zone"):
        frac = rng.uniform(*FRACTION_RANGE, size=p)
        desc["limit" if kind == "saturation" else "width"] = (frac * z_scale).tolist()
    elif kind == "random_smooth":
        desc["seed"] = int(rng.integers(0, 2**31 - 1))
        desc["gain"] = float(rng.uniform(*RANDOM_SMOOTH_GAINS))
    elif kind == "switching":
        lo, hi = SWITCHING_PERIODS
        desc["period"] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        desc["start"] = ["upper" if s else "lower" for s in rng.uniform(size=p) < 0.5]
    elif kind not in FAMILIES:
        raise ArgumentError(f"unknown nonlinearity family {kind!r}; expected one of {FAMILIES}")
    return desc


class InForceAdversary:
    """The worst case of the certificate in force: :class:`~lurempc.WorstCase` of the current P.

    Parameters
    ----------
    system : LureSystem
    current : callable
        Returns the :class:`~lurempc.WorstCase` of the (P, α) that the controller applies
        now, or None before its first law (then γ = 0, a member of the sector).
    """

    static = False

    def __init__(self, system: LureSystem, current: Callable[[], WorstCase | None]) -> None:
        self._p, self._current = system.p, current
        self.beta = system.beta

    def evaluate(self, t: float, x: Any, z: Any) -> np.ndarray:
        """γ maximising d/dt xᵀPx for the P in force at this instant (a vertex of the sector)."""
        adversary = self._current()
        return np.zeros(self._p) if adversary is None else adversary.evaluate(t, x, z)

    def __repr__(self) -> str:
        return "InForceAdversary(WorstCase of the certificate in force)"


def build_member(
    desc: Mapping[str, Any],
    system: LureSystem,
    current: Callable[[], WorstCase | None] | None = None,
) -> SectorNonlinearity | InForceAdversary:
    """The nonlinearity described by ``desc`` (see :func:`draw_member`).

    ``current`` is needed by ``worst_case``: the adversary of the certificate in force
    (see :class:`InForceAdversary`).
    """
    kind, beta = desc["kind"], np.asarray(desc["beta"], dtype=float)
    makers: dict[str, Callable[[], Any]] = {
        "sin_plus_identity": lambda: SinPlusIdentity(system.p),
        "identity_minus_sin": lambda: IdentityMinusSin(
            z_max=[math.inf if z is None else z for z in desc["z_max"]], p=system.p
        ),
        "tanh": lambda: Tanh(beta),
        "saturation": lambda: Saturation(beta, limit=desc["limit"]),
        "dead_zone": lambda: DeadZone(beta, width=desc["width"]),
        "lower_edge": lambda: LowerEdge(beta),
        "upper_edge": lambda: UpperEdge(beta),
        "random_smooth": lambda: RandomSmooth(beta, seed=desc["seed"], gain=desc["gain"]),
        "switching": lambda: Switching(beta, period=desc["period"], start=desc["start"]),
    }
    if kind == "worst_case":
        if current is None:
            raise ArgumentError("the worst_case member needs the controller's certificate in force")
        return InForceAdversary(system, current)
    if kind not in makers:
        raise ArgumentError(f"unknown nonlinearity kind {kind!r}; expected one of {FAMILIES}")
    member: SectorNonlinearity = makers[kind]()
    return member


def member_label(desc: Mapping[str, Any]) -> str:
    """A short human-readable name of a member, e.g. ``switching (period 0.12 s)``."""
    kind = desc["kind"]
    if kind == "switching":
        return f"switching (period {desc['period']:.3g} s)"
    if kind == "saturation":
        return f"saturation (limit {', '.join(f'{v:.3g}' for v in desc['limit'])})"
    if kind == "dead_zone":
        return f"dead zone (width {', '.join(f'{v:.3g}' for v in desc['width'])})"
    if kind == "random_smooth":
        return f"random smooth (seed {desc['seed']})"
    if kind == "worst_case":
        return "worst case of the certificate in force"
    return FAMILY_LABELS.get(str(kind), str(kind))
