"""Controllers implementing the :class:`Controller` protocol."""

from .base import ControlLaw, Controller, QuadraticSwitch, certificate_in_force, sampling_instants
from .linear import LinearFeedback
from .offline_mpc import OfflineMPC
from .qih_nmpc import QIHNMPC, QIHPlan
from .robust_mpc import RobustMPC

__all__ = [
    "ControlLaw",
    "Controller",
    "LinearFeedback",
    "OfflineMPC",
    "QIHNMPC",
    "QIHPlan",
    "QuadraticSwitch",
    "RobustMPC",
    "certificate_in_force",
    "sampling_instants",
]
