"""Ready-made plants: the paper's flexible-link robot arm (Sec. 8)."""

from .arm import FlexibleLinkArm, flexible_link_arm

__all__ = ["FlexibleLinkArm", "flexible_link_arm"]
