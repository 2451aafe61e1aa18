"""The linear law u = K x (paper eq. 5) as a controller."""

from __future__ import annotations

from numpy.typing import ArrayLike

from .._validation import FloatArray, as_matrix, frozen
from ..ellipsoid import Ellipsoid
from ..errors import ArgumentTypeError, DimensionError, OutsideRegionError
from .base import ControlLaw, SampleTime, sampling_instants

__all__ = ["LinearFeedback", "REGION_RTOL"]

REGION_RTOL = 1e-9
"""x(0) counts as inside the certified ellipsoid when x(0)ᵀPx(0) ≤ α (1 + REGION_RTOL)."""


class LinearFeedback:
    """Static state feedback u = K x (eq. 5), e.g. the law of Theorem 1.

    Parameters
    ----------
    K : array_like, shape (m, n)
        Gain, the paper's sign (u = K x, not u = −K x).
    sample_time : float or sequence, optional
        With a sample time the gain is still applied continuously (u = K x(t)); the
        instants only mark when the law is (re)issued. None (default) is continuous.
    region : Ellipsoid, optional
        The ellipsoid on which the law is certified (a design's ``ellipsoid``). The
        first state of a run outside it raises :class:`OutsideRegionError`: the
        guarantees of Theorem 1 hold only from inside.

    Examples
    --------
    >>> LinearFeedback([[-1.0, -2.0]]).law(0.0, None).gain.tolist()
    [[-1.0, -2.0]]
    """

    def __init__(self, K: ArrayLike, *, sample_time: SampleTime = None, region: Ellipsoid | None = None) -> None:
        self.K: FloatArray = frozen(as_matrix("K", K, (None, None)))
        if sample_time is not None:
            sampling_instants(sample_time, 1.0)  # validates a period or a sequence
        if region is not None:
            if not isinstance(region, Ellipsoid):
                raise ArgumentTypeError(f"region must be an Ellipsoid, got {type(region).__name__}")
            if region.n != self.K.shape[1]:
                raise DimensionError(f"region is {region.n}-dimensional but K has {self.K.shape[1]} columns")
        self._sample_time = sample_time
        self.region = region
        self._law = ControlLaw(gain=self.K, info={"fallback": False})
        self._started = False

    @property
    def sample_time(self) -> SampleTime:
        """The sampling period or instants (None: continuous)."""
        return self._sample_time

    def reset(self) -> None:
        """Start a new run: the next state is checked against ``region``."""
        self._started = False

    def law(self, t: float, x: FloatArray | None) -> ControlLaw:
        """Always u = K x (after checking the first state of a run against ``region``)."""
        if not self._started and self.region is not None and x is not None:
            if not self.region.contains(x, rtol=REGION_RTOL):
                raise OutsideRegionError(
                    f"x = {x} lies outside the law's certified ellipsoid (xᵀPx = {self.region.value(x):.6g} "
                    f"> alpha = {self.region.alpha:.6g}): Theorem 1's guarantees do not hold from there. "
                    "Start inside, or use LinearFeedback(K) without region to simulate anyway."
                )
        self._started = True
        return self._law

    def __repr__(self) -> str:
        return f"LinearFeedback(K={self.K.tolist()}, sample_time={self._sample_time})"
