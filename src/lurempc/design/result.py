"""Frozen result of the ellipsoid designs (Theorems 1 and 2)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._validation import FloatArray
from ..certify import Certificate
from ..ellipsoid import Ellipsoid

if TYPE_CHECKING:
    from ..control.linear import LinearFeedback

__all__ = ["FeedbackDesign"]


@dataclass(frozen=True, eq=False)
class FeedbackDesign:
    """A verified invariant ellipsoid with its linear law u = K x.

    Attributes
    ----------
    K : ndarray, shape (m, n)
        Gain of u = K x (the paper's sign), K = Y X⁻¹.
    P : ndarray, shape (n, n)
        P = α X⁻¹; E = {x : xᵀPx ≤ α}. For Theorem 2, xᵀPx is the terminal penalty.
    alpha : float
    X : ndarray, shape (n, n)
    tau : float
        S-procedure multiplier used.
    ellipsoid : Ellipsoid
    certificate : Certificate
        The verified margins (see :mod:`lurempc.certify`).
    theorem : str
        ``"Theorem 1"`` or ``"Theorem 2"``.
    log_det : float
        log det X, the objective of (16)/(31).
    status : str
        Solver status of the final solve.
    solve_time : float
        Total wall time of the design, seconds (including a τ search).
    tau_search : tuple of (float, float)
        The (τ, log det X) pairs evaluated by a τ search (empty if τ was given).
    """

    K: FloatArray
    P: FloatArray
    alpha: float
    X: FloatArray
    tau: float
    ellipsoid: Ellipsoid
    certificate: Certificate
    theorem: str
    log_det: float
    status: str
    solve_time: float
    tau_search: tuple[tuple[float, float], ...] = ()

    @property
    def margins(self) -> dict[str, float | None]:
        """The verification margins as a dict."""
        return self.certificate.as_dict()

    def __post_init__(self) -> None:
        for name in ("K", "P", "X"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)  # the verified numbers cannot be changed afterwards
            object.__setattr__(self, name, arr)

    def controller(self, *, sample_time: float | None = None, check_region: bool = True) -> LinearFeedback:
        """The law u = K x as a :class:`~lurempc.control.LinearFeedback` controller.

        With ``check_region`` (default) a run that starts outside ``ellipsoid`` raises
        :class:`~lurempc.errors.OutsideRegionError`.
        """
        from ..control.linear import LinearFeedback

        return LinearFeedback(self.K, sample_time=sample_time, region=self.ellipsoid if check_region else None)

    def summary(self) -> dict[str, object]:
        """A JSON-ready dict of the design."""
        return {
            "theorem": self.theorem,
            "tau": self.tau,
            "alpha": self.alpha,
            "log_det_X": self.log_det,
            "volume": self.ellipsoid.volume(),
            "P": np.asarray(self.P).tolist(),
            "K": np.asarray(self.K).tolist(),
            "margins": self.margins,
            "status": self.status,
            "solve_time_s": self.solve_time,
        }
