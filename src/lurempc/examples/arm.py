"""The flexible-link robot arm of the paper's Sec. 8 (eq. 46–47)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import FloatArray, frozen
from ..constraints import Constraints
from ..nonlinearities import SinPlusIdentity
from ..system import LureSystem

__all__ = ["FlexibleLinkArm", "flexible_link_arm"]


@dataclass(frozen=True, eq=False)
class FlexibleLinkArm:
    """The data of the paper's application (SPEC §8).

    Attributes
    ----------
    system : LureSystem
        n = 4 (x1, x3 the angles on each side of the spring, x2, x4 their rates),
        m = 1 (motor torque), p = 1, β = 2.
    gamma : SinPlusIdentity
        The true nonlinearity γ(z) = sin z + z, z = x3.
    constraints : Constraints
        |u| ≤ 1.5, |x1| ≤ π/2, |x3| ≤ π/2.
    Q, R : ndarray
        diag(1, 0.1, 1, 0.1) and [[1]].
    x0 : ndarray
        [1.1, 0, 0, 0].
    tau : float
        2.68 (the paper's line search).
    alpha_max : float
        5 (Remark 3).
    t_final : float
        2.5 s.
    qih_horizon, qih_sample_time : float
        2 s and 0.025 s (QIH-NMPC).
    robust_sample_time : float
        0.125 s (robust NMPC, Theorem 3).
    n_ellipsoids : int
        15 (offline NMPC, Algorithm 1).
    u_max, x_max : float
        1.5 and π/2.
    """

    system: LureSystem
    gamma: SinPlusIdentity
    constraints: Constraints
    Q: FloatArray
    R: FloatArray
    x0: FloatArray
    tau: float = 2.68
    alpha_max: float = 5.0
    t_final: float = 2.5
    qih_horizon: float = 2.0
    qih_sample_time: float = 0.025
    robust_sample_time: float = 0.125
    n_ellipsoids: int = 15
    u_max: float = 1.5
    x_max: float = float(np.pi / 2)


def flexible_link_arm(*, a43: float = -16.7) -> FlexibleLinkArm:
    """The robot arm of Sec. 8 with the paper's settings.

    Parameters
    ----------
    a43 : float
        The entry A[3, 2] (0-based). The paper prints −16.7; splitting −3.33 sin x3
        exactly would give −16.17 (SPEC §8).

    Examples
    --------
    >>> arm = flexible_link_arm()
    >>> arm.system.n, arm.system.m, arm.system.p, arm.constraints.r
    (4, 1, 1, 6)
    """
    A = np.array([[0.0, 1.0, 0.0, 0.0], [-48.6, -1.25, 48.6, 0.0], [0.0, 0.0, 0.0, 1.0], [19.5, 0.0, float(a43), 0.0]])
    B = np.array([[0.0], [21.6], [0.0], [0.0]])
    G = np.array([[0.0], [0.0], [0.0], [-3.33]])
    H = np.array([[0.0, 0.0, 1.0, 0.0]])
    system = LureSystem(A, B, G, H, beta=2.0)
    x_max = float(np.pi / 2)
    constraints = Constraints.box(4, 1, x_max=[x_max, None, x_max, None], u_max=1.5)
    return FlexibleLinkArm(
        system=system,
        gamma=SinPlusIdentity(),
        constraints=constraints,
        Q=frozen(np.diag([1.0, 0.1, 1.0, 0.1])),
        R=frozen(np.eye(1)),
        x0=frozen(np.array([1.1, 0.0, 0.0, 0.0])),
    )
