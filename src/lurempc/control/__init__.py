"""Controllers implementing the :class:`Controller` protocol."""

from .base import ControlLaw, Controller, sampling_instants
from .linear import LinearFeedback
from .offline_mpc import OfflineMPC
from .robust_mpc import RobustMPC

__all__ = ["ControlLaw", "Controller", "LinearFeedback", "OfflineMPC", "RobustMPC", "sampling_instants"]
