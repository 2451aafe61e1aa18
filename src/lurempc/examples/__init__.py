"""Ready-made plants, shipped as plant files (``examples/*.toml``): the paper's robot arm (Sec. 8).

:func:`names` lists them, :func:`plant_file` reads one as a :class:`~lurempc.io.PlantFile`,
:func:`text` gives its TOML (what ``lurempc examples NAME --out FILE`` writes), and
:func:`flexible_link_arm` is the arm with the paper's settings as Python objects.
"""

from .arm import FlexibleLinkArm, flexible_link_arm
from .shipped import names, plant_file, text

__all__ = ["FlexibleLinkArm", "flexible_link_arm", "names", "plant_file", "text"]
