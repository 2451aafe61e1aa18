"""Numerical check that a function lies in a sector [0, β] (eq. 1c)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._validation import FloatArray, as_float_array, as_integer, frozen
from .errors import ArgumentError, ArgumentTypeError, DimensionError, SectorError
from .nonlinearities import SectorNonlinearity

__all__ = ["SECTOR_TOL", "SectorCheck", "check_sector"]

SECTOR_TOL = 1e-9
"""Default tolerance of :func:`check_sector`, relative to ``1 + β_i |z_i|``."""


@dataclass(frozen=True, eq=False)
class SectorCheck:
    """Result of :func:`check_sector`.

    Attributes
    ----------
    ok : bool
        True if every point has 0 ≤ γ_i(z)/z_i ≤ β_i (and γ_i = 0 where z_i = 0), up to tol.
    margin : float
        ``min(sign(z_i) γ_i, β_i |z_i| − sign(z_i) γ_i)`` (−|γ_i| if z_i = 0) at the worst
        point; negative where γ leaves the sector.
    z, gamma : ndarray, shape (p,)
        The worst point (smallest margin relative to its tolerance) and γ there.
    component : int
        The component i of the worst margin.
    n_points : int
        Number of points evaluated.
    message : str
        Empty if ok, else which inequality fails where.
    """

    ok: bool
    margin: float
    z: FloatArray
    gamma: FloatArray
    component: int
    n_points: int
    message: str


def _failure_message(z: FloatArray, g: FloatArray, i: int, beta: FloatArray) -> str:
    zi, gi, bi, p = float(z[i]), float(g[i]), float(beta[i]), z.shape[0]
    sub = "" if p == 1 else f"[{i}]"
    if zi == 0.0:
        what = "is not 0"
    elif zi * (bi * zi - gi) < 0.0:
        what = f"is {'above' if zi > 0 else 'below'} beta{sub}*z{sub} = {bi * zi:.4g}"
    else:
        what = f"is {'below' if zi > 0 else 'above'} 0"
    text = f"gamma(z){sub} = {gi:.4g} at z{sub} = {zi:.4g} {what}"
    if p == 1:
        return f"{text}: the function leaves the sector [0, {bi:g}]"
    at = np.array2string(z, precision=4, separator=", ")
    return f"{text} (z = {at}): the function leaves the sector [0, {bi:g}] of component {i}"


def check_sector(
    gamma: Callable[[FloatArray], ArrayLike],
    beta: ArrayLike | None = None,
    *,
    z_range: tuple[float, float] = (-10.0, 10.0),
    n_points: int = 1001,
    p: int | None = None,
    seed: int = 0,
    tol: float = SECTOR_TOL,
    check: bool = True,
) -> SectorCheck:
    """Check numerically that γ lies in the sector [0, β] on a box of z (eq. 1c).

    γ is called one point at a time with z of shape (p,): on ``n_points`` values of
    ``z_range`` taken by all components at once (plus z = 0) and, if p > 1, on
    ``n_points`` random points of the box ``z_range^p``. A point passes when
    ``sign(z_i) γ_i ∈ [0, β_i |z_i|]`` (γ_i = 0 at z_i = 0) within ``tol (1 + β_i |z_i|)``.

    Parameters
    ----------
    gamma : callable
        ``gamma(z)`` for z of shape (p,), returning shape (p,).
    beta : float or array_like, shape (p,), optional
        The sector; defaults to ``gamma.beta`` for a :class:`SectorNonlinearity`.
    z_range : (float, float), default (−10, 10)
    n_points : int, default 1001
    p : int, optional
        Number of components; taken from gamma or beta, else 1.
    seed : int, default 0
        Seed of the random points.
    tol : float, default SECTOR_TOL
    check : bool, default True
        Raise SectorError if γ leaves the sector; with False, return the failed result.

    Returns
    -------
    SectorCheck

    Raises
    ------
    SectorError
        If γ leaves the sector (with ``check=True``), is not finite, or if β ≤ 0.
    DimensionError
        If γ(z) does not have z's shape (p,), or p and β disagree.

    Examples
    --------
    >>> check_sector(lambda z: np.sin(z) + z, beta=2.0).ok
    True
    >>> bad = check_sector(lambda z: 3.0 * z, beta=2.0, check=False)
    >>> bad.ok, bad.z.tolist(), bad.message[:32]
    (False, [-10.0], 'gamma(z) = -30 at z = -10 is bel')
    """
    if beta is None:
        if not isinstance(gamma, SectorNonlinearity):
            raise ArgumentError("pass beta, the sector [0, beta] to check gamma against")
        beta = gamma.beta
    b = np.atleast_1d(as_float_array("beta", beta))
    if p is None:
        p = gamma.p if isinstance(gamma, SectorNonlinearity) else b.shape[0]
    p = as_integer("p", p, 1)
    if b.ndim != 1 or b.shape[0] not in (1, p):
        raise DimensionError(f"beta must be a scalar or a vector of length p={p}, got shape {b.shape}")
    b = np.broadcast_to(b, (p,)).astype(float)
    if np.any(b <= 0.0):
        raise SectorError(f"beta must be > 0 componentwise (sector [0, beta z]), got {b}")
    if not callable(gamma) or (isinstance(gamma, SectorNonlinearity) and not gamma.static):
        raise ArgumentTypeError(f"gamma must be a function of z alone, got {gamma!r}")
    zr = as_float_array("z_range", z_range)
    if zr.shape != (2,) or not zr[0] < zr[1]:
        raise ArgumentError(f"z_range must be (low, high) with low < high, got {z_range!r}")
    lo, hi = float(zr[0]), float(zr[1])
    grid = np.linspace(lo, hi, as_integer("n_points", n_points, 2))
    grid = np.union1d(grid, [0.0]) if lo < 0.0 < hi else grid
    Z = np.repeat(grid[:, None], p, axis=1)
    if p > 1:
        Z = np.vstack([Z, np.random.default_rng(seed).uniform(lo, hi, size=(int(n_points), p))])
    if isinstance(gamma, SectorNonlinearity):
        Gam = np.asarray(gamma(Z), dtype=float)
    else:
        rows = [np.asarray(gamma(z.copy()), dtype=float) for z in Z]
        bad = next((g.shape for g in rows if g.shape != (p,)), None)
        if bad is not None:
            raise DimensionError(f"gamma must return shape ({p},) for z of shape ({p},), got shape {bad}")
        Gam = np.array(rows)
    if not np.all(np.isfinite(Gam)):
        k = int(np.argmin(np.all(np.isfinite(Gam), axis=1)))
        raise SectorError(f"gamma(z) is not finite at z = {Z[k].tolist()}: it cannot lie in a sector")
    s, zero = np.sign(Z), Z == 0.0
    margin = np.where(zero, -np.abs(Gam), np.minimum(s * Gam, b * np.abs(Z) - s * Gam))
    allowed = tol * (1.0 + b * np.abs(Z))
    k, i = np.unravel_index(int(np.argmin(margin / allowed)), margin.shape)
    ok = bool(np.all(margin >= -allowed))
    message = "" if ok else _failure_message(Z[k], Gam[k], int(i), b)
    worst = (float(margin[k, i]), frozen(Z[k].copy()), frozen(Gam[k].copy()), int(i))
    result = SectorCheck(ok, *worst, n_points=len(Z), message=message)
    if check and not ok:
        raise SectorError(message)
    return result
