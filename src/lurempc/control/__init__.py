"""Controllers implementing the :class:`Controller` protocol."""

from .base import ControlLaw, Controller, sampling_instants
from .linear import LinearFeedback
from .offline_mpc import OfflineMPC

__all__ = ["ControlLaw", "Controller", "LinearFeedback", "OfflineMPC", "sampling_instants"]
