"""The linear law u = K x (paper eq. 5) as a controller."""

from __future__ import annotations

from numpy.typing import ArrayLike

from .._validation import FloatArray, as_matrix, frozen
from .base import ControlLaw, SampleTime

__all__ = ["LinearFeedback"]


class LinearFeedback:
    """Static state feedback u = K x (eq. 5), e.g. the law of Theorem 1.

    Parameters
    ----------
    K : array_like, shape (m, n)
        Gain, the paper's sign (u = K x, not u = −K x).
    sample_time : float or sequence, optional
        With a sample time the gain is still applied continuously (u = K x(t)); the
        instants only mark when the law is (re)issued. None (default) is continuous.

    Examples
    --------
    >>> LinearFeedback([[-1.0, -2.0]]).law(0.0, None).gain.tolist()
    [[-1.0, -2.0]]
    """

    def __init__(self, K: ArrayLike, *, sample_time: SampleTime = None) -> None:
        self.K: FloatArray = frozen(as_matrix("K", K, (None, None)))
        self._sample_time = sample_time
        self._law = ControlLaw(gain=self.K, info={"fallback": False})

    @property
    def sample_time(self) -> SampleTime:
        return self._sample_time

    def reset(self) -> None:
        """Nothing to reset: the law is static."""

    def law(self, t: float, x: FloatArray | None) -> ControlLaw:
        """Always u = K x."""
        return self._law

    def __repr__(self) -> str:
        return f"LinearFeedback(K={self.K.tolist()}, sample_time={self._sample_time})"
