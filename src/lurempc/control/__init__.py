"""Controllers implementing the :class:`Controller` protocol."""

from .base import ControlLaw, Controller, sampling_instants
from .linear import LinearFeedback

__all__ = ["ControlLaw", "Controller", "LinearFeedback", "sampling_instants"]
