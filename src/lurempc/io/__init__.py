"""Plant files (TOML) in and out, the catalogue of nonlinearities by name, and runs from a file.

- :func:`load_plant` / :func:`write_plant`: a :class:`PlantFile` (schema ``lurempc.plant/1``,
  every key in docs/plant-file.md);
- :data:`NONLINEARITIES`: the members a file may name (``nonlinearity = { kind = ... }``);
- :func:`design_plant`, :func:`plant_controller`, :func:`simulate_plant`: what ``lurempc
  design`` and ``lurempc simulate`` do, with the file's settings.
"""

from .catalogue import NONLINEARITIES, Member, build_nonlinearity, parse_choice
from .plant_file import (
    MAX_PLANT_BYTES,
    SCHEMA,
    ControllerSettings,
    LinearSettings,
    NonlinearitySpec,
    OfflineSettings,
    PlantFile,
    QIHSettings,
    RobustSettings,
    SimulationSettings,
    TerminalSettings,
    dumps_plant,
    load_plant,
    loads_plant,
    plant_document,
    write_plant,
)
from .workflow import CONTROLLERS, DESIGNS, certificate_P, design_plant, plant_controller, simulate_plant

__all__ = [
    "CONTROLLERS", "DESIGNS", "MAX_PLANT_BYTES", "NONLINEARITIES", "SCHEMA", "ControllerSettings", "LinearSettings",
    "Member", "NonlinearitySpec", "OfflineSettings", "PlantFile", "QIHSettings", "RobustSettings",
    "SimulationSettings", "TerminalSettings", "build_nonlinearity", "certificate_P", "design_plant", "dumps_plant",
    "load_plant", "loads_plant", "parse_choice", "plant_controller", "plant_document", "simulate_plant",
    "write_plant",
]  # fmt: skip
