"""The plant of a campaign: system, constraints, weights, horizon and controller settings (internal).

:func:`load_campaign_plant` is the one call that turns the campaign's ``FILE`` into a
:class:`CampaignPlant`: the name of a shipped example (``arm``: the robot arm of Sec. 8)
or, through :func:`plant_from_file`, a plant file. The plant is stored in the
campaign's folder as a JSON document (:meth:`CampaignPlant.document`), from which the
workers and :func:`~lurempc.campaign.replay` rebuild it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import _documents as docs
from .._schema import Where
from .._validation import FloatArray, as_symmetric, as_vector, frozen, positive_scalar, require_type
from ..constraints import Constraints
from ..errors import ArgumentError, FileFormatError, PlantFileError
from ..examples.arm import FlexibleLinkArm, flexible_link_arm
from ..system import LureSystem
from ._members import FAMILIES, build_member

__all__ = [
    "ControllerSettings",
    "CampaignPlant",
    "EXAMPLES",
    "load_campaign_plant",
    "plant_from_file",
    "plant_from_arm",
    "check_plant_values",
]

EXAMPLES = ("arm",)
"""Names of shipped plants that ``lurempc campaign`` accepts in place of a file."""


@dataclass(frozen=True)
class ControllerSettings:
    """How the four controllers are designed and run for a campaign.

    Attributes
    ----------
    tau : float
        S-procedure multiplier of Theorems 1–3 and Algorithm 1.
    alpha_max : float or None
        Bound α ≤ α_max of Theorem 2's ellipsoid and the table's E_0 (Remark 3).
    n_ellipsoids : int
        N of the offline table (Algorithm 1).
    robust_sample_time : float
        Sampling period (s) of the robust NMPC (Theorem 3).
    qih_horizon, qih_sample_time : float
        Horizon and sampling period (s) of the QIH-NMPC.
    """

    tau: float
    alpha_max: float | None
    n_ellipsoids: int
    robust_sample_time: float
    qih_horizon: float
    qih_sample_time: float

    def document(self) -> dict[str, Any]:
        return {
            "tau": self.tau,
            "alpha_max": self.alpha_max,
            "n_ellipsoids": self.n_ellipsoids,
            "robust_sample_time": self.robust_sample_time,
            "qih_horizon": self.qih_horizon,
            "qih_sample_time": self.qih_sample_time,
        }


@dataclass(frozen=True, eq=False)
class CampaignPlant:
    """A plant with everything a campaign needs to design, run and judge its controllers.

    Attributes
    ----------
    name : str
    system : LureSystem
    constraints : Constraints
    Q, R : ndarray
        Weights of the cost J = ∫ xᵀQx + uᵀRu (eq. 51) and of Theorems 2–3.
    x0 : ndarray, shape (n,)
        The plant's nominal initial state (a default direction of the ``directions`` starts).
    t_final : float
        Length of each closed loop, seconds.
    model : dict or None
        Description of the static γ that the QIH-NMPC predicts with (a member of
        :data:`~lurempc.campaign.FAMILIES` other than ``switching`` and ``worst_case``).
    settings : ControllerSettings
    """

    name: str
    system: LureSystem
    constraints: Constraints
    Q: FloatArray
    R: FloatArray
    x0: FloatArray
    t_final: float
    model: dict[str, Any] | None
    settings: ControllerSettings

    def document(self) -> dict[str, Any]:
        """The JSON-ready description (stored in the campaign's folder)."""
        return {
            "name": self.name,
            "system": docs.system_document(self.system),
            "constraints": docs.constraints_document(self.constraints),
            "Q": docs.array(self.Q),
            "R": docs.array(self.R),
            "x0": docs.array(self.x0),
            "t_final": docs.number(self.t_final),
            "model": self.model,
            "settings": self.settings.document(),
        }

    @classmethod
    def from_document(cls, doc: Any, *, source: str = "the campaign plant") -> CampaignPlant:
        """Rebuild the plant from :meth:`document`, every key checked (:class:`FileFormatError`)."""
        where = Where(source, "", FileFormatError)
        keys = ("name", "system", "constraints", "Q", "R", "x0", "t_final", "model", "settings")
        d = where.mapping(doc, required=keys)
        system = docs.parse_system(where.at("system"), d["system"])
        n, m = system.n, system.m
        s = where.at("settings").mapping(d["settings"], required=tuple(ControllerSettings.__dataclass_fields__))
        at = where.at("settings").at
        settings = ControllerSettings(
            tau=at("tau").number(s["tau"], positive=True),
            alpha_max=None if s["alpha_max"] is None else at("alpha_max").number(s["alpha_max"], positive=True),
            n_ellipsoids=at("n_ellipsoids").integer(s["n_ellipsoids"], minimum=1, maximum=1000),
            robust_sample_time=at("robust_sample_time").number(s["robust_sample_time"], positive=True),
            qih_horizon=at("qih_horizon").number(s["qih_horizon"], positive=True),
            qih_sample_time=at("qih_sample_time").number(s["qih_sample_time"], positive=True),
        )
        model = (
            None
            if d["model"] is None
            else dict(where.at("model").mapping(d["model"], required=("kind", "beta"), optional=("z_max",)))
        )
        if model is not None:
            where.at("model").at("kind").string(model["kind"], choices=FAMILIES)
        return cls(
            name=where.at("name").string(d["name"]),
            system=system,
            constraints=docs.parse_constraints(where.at("constraints"), d["constraints"], n, m),
            Q=frozen(where.at("Q").matrix(d["Q"], (n, n))),
            R=frozen(where.at("R").matrix(d["R"], (m, m))),
            x0=frozen(where.at("x0").vector(d["x0"], n)),
            t_final=where.at("t_final").number(d["t_final"], positive=True),
            model=model,
            settings=settings,
        )

    def model_member(self) -> Any:
        """The QIH-NMPC's prediction model γ, or None if the plant has none."""
        return None if self.model is None else build_member(self.model, self.system)


def plant_from_arm(arm: FlexibleLinkArm, name: str = "arm") -> CampaignPlant:
    """The robot arm of Sec. 8 with the paper's settings as a campaign plant."""
    return CampaignPlant(
        name=name,
        system=arm.system,
        constraints=arm.constraints,
        Q=frozen(np.array(arm.Q)),
        R=frozen(np.array(arm.R)),
        x0=frozen(np.array(arm.x0)),
        t_final=float(arm.t_final),
        model={"kind": "sin_plus_identity", "beta": [2.0] * arm.system.p},
        settings=ControllerSettings(
            tau=float(arm.tau),
            alpha_max=float(arm.alpha_max),
            n_ellipsoids=int(arm.n_ellipsoids),
            robust_sample_time=float(arm.robust_sample_time),
            qih_horizon=float(arm.qih_horizon),
            qih_sample_time=float(arm.qih_sample_time),
        ),
    )


def plant_from_file(path: str | os.PathLike[str]) -> CampaignPlant:
    """A campaign plant from a plant file: the seam to ``lurempc.io.load_plant``.

    The plant-file reader (system, constraints, Q, R, x0, t_final and the controller
    settings of a TOML file) is not part of this version; until it is, this raises.

    Raises
    ------
    PlantFileError
        Always, naming the shipped examples that can be used instead.
    """
    raise PlantFileError(
        f"{path}: reading plant files needs lurempc.io.load_plant, which this version does not have; "
        f"name a shipped plant instead ({', '.join(EXAMPLES)})"
    )


def load_campaign_plant(source: Any) -> CampaignPlant:
    """The plant of a campaign from what the user gave.

    Parameters
    ----------
    source : CampaignPlant, FlexibleLinkArm, str or path
        A plant (returned as it is), the robot arm's data
        (:func:`lurempc.examples.flexible_link_arm`), the name of a shipped plant
        (:data:`EXAMPLES`), or a plant file (:func:`plant_from_file`).

    Raises
    ------
    PlantFileError
        For a file that cannot be read.
    ArgumentTypeError
        For anything else.
    """
    if isinstance(source, CampaignPlant):
        return source
    if isinstance(source, FlexibleLinkArm):
        return plant_from_arm(source)
    require_type("plant", source, (str, os.PathLike), " (a plant file, 'arm', or lurempc.examples.flexible_link_arm())")
    if isinstance(source, str) and source in EXAMPLES:
        return plant_from_arm(flexible_link_arm(), name=source)
    path = Path(source)
    if not path.is_file():
        raise PlantFileError(f"{path}: no such plant file (or name a shipped plant: {', '.join(EXAMPLES)})")
    return plant_from_file(path)


def check_plant_values(plant: CampaignPlant) -> None:
    """Weights and horizon of a plant built by hand: Q ⪰ 0, R ≻ 0, t_final > 0, x0 of length n."""
    n, m = plant.system.n, plant.system.m
    as_symmetric("Q", plant.Q, n, definite="psd")
    as_symmetric("R", plant.R, m, definite="pd")
    as_vector("x0", plant.x0, n)
    positive_scalar("t_final", plant.t_final)
    if plant.model is not None and plant.model.get("kind") in ("switching", "worst_case"):
        raise ArgumentError("the plant's model must be a static member (not switching or worst_case)")
