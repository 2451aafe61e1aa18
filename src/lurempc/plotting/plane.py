"""Ellipsoids and trajectories in a coordinate plane."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D

from ..constraints import Constraints
from ..ellipsoid import Ellipsoid
from ..errors import ArgumentError, DimensionError
from ..simulate import Trajectory
from ._common import (
    BOUND_STYLE,
    FigureArtists,
    Styles,
    axis_label,
    check_index,
    check_runs,
    new_axes,
    place_legend,
    state_symbol,
    style_map,
)


def _plane_rows(constraints: Constraints | None, i: int, j: int) -> np.ndarray:
    """(c_i, c_j) of the state rows (d = 0) that involve only x_i and x_j."""
    if constraints is None:
        return np.zeros((0, 2))
    others = np.delete(constraints.C, [i, j], axis=1)
    mask = ~np.any(constraints.D != 0.0, axis=1) & ~np.any(others != 0.0, axis=1)
    rows = constraints.C[mask][:, [i, j]]
    return rows[np.any(rows != 0.0, axis=1)]


def plot_ellipsoids(
    ellipsoids: Mapping[str, Ellipsoid | Sequence[Ellipsoid]],
    *,
    i: int = 0,
    j: int = 2,
    kind: str = "projection",
    constraints: Constraints | None = None,
    trajectories: Mapping[str, Trajectory] | None = None,
    ax: Axes | None = None,
    styles: Styles = None,
    x_unit: str | None = "rad",
    equal_aspect: bool = True,
    n_points: int = 400,
    legend: bool = True,
) -> FigureArtists:
    r"""Ellipsoids E = {xᵀPx ≤ α} (eq. 25) in the (x_i, x_j) plane, with constraints and runs.

    Parameters
    ----------
    ellipsoids : mapping of str to Ellipsoid or sequence of Ellipsoid
        E.g. the terminal region (Theorem 2), the linear law's domain of attraction
        (Theorem 1), the offline table's nest (Algorithm 1): a sequence is drawn in thin
        solid lines of one colour, labelled once.
    i, j : int
        0-based components on the horizontal and vertical axes (default x1, x3).
    kind : {"projection", "slice"}
        ``"projection"`` (default): the shadow of E on the plane. A run that stays in the
        n-dimensional E stays inside its projection, but in general not inside the
        ``"slice"`` (E cut by the plane where the other states are 0).
    constraints : Constraints, optional
        Its state rows involving only x_i and x_j (d = 0) are drawn dashed, as the lines
        c_i x_i + c_j x_j = 1 across the whole axes.
    trajectories : mapping of str to Trajectory, optional
        Runs drawn as (x_i(t), x_j(t)), with a dot at x(0).
    ax : Axes, optional
        A new figure (legend below) if None.
    styles, legend :
        As in :func:`plot_cost`, per ellipsoid or trajectory name.
    x_unit : str or None
        Unit of both axes.
    equal_aspect : bool
        One unit is as long on both axes (true shapes).
    n_points : int
        Points per ellipse.

    Returns
    -------
    FigureArtists
        ``regions[name]`` the outlines, ``lines[name]`` the runs, ``bounds`` the constraints.

    Raises
    ------
    DimensionError
        If i or j is out of range, i == j, or the inputs have different state sizes.
    ValueError
        If kind is not "projection" or "slice", or there is nothing to draw.
    """
    if kind not in ("projection", "slice"):
        raise ArgumentError(f"kind must be 'projection' or 'slice', got {kind!r}")
    runs = dict(trajectories or {})
    if not ellipsoids and not runs:
        raise ArgumentError("nothing to draw: pass at least one ellipsoid or trajectory")
    if runs:
        check_runs(runs)
    sets = {name: (e,) if isinstance(e, Ellipsoid) else tuple(e) for name, e in ellipsoids.items()}
    dims = {e.n for es in sets.values() for e in es} | {tr.x.shape[1] for tr in runs.values()}
    dims |= {constraints.n} if constraints is not None else set()
    if len(dims) != 1:
        raise DimensionError(f"ellipsoids, runs and constraints have different state sizes {sorted(dims)}")
    n = dims.pop()
    i, j = check_index("i", i, n), check_index("j", j, n)
    if i == j:
        raise DimensionError(f"i and j must be different components, got i = j = {i}")
    made = ax is None
    ax = new_axes(ax, (5.2, 5.6))
    st = style_map(list(sets) + list(runs), styles)
    regions: dict[str, tuple[Line2D, ...]] = {}
    for name, es in sets.items():
        style = dict(st[name], linewidth=0.7, linestyle="-") if len(es) > 1 else st[name]
        pts = [
            e.projection_points(i, j, n_points) if kind == "projection" else e.slice_points(i, j, n_points) for e in es
        ]
        regions[name] = tuple(
            ax.plot(p[:, 0], p[:, 1], label=name if k == 0 else "_nolegend_", **style)[0] for k, p in enumerate(pts)
        )
    lines: dict[str, tuple[Line2D, ...]] = {}
    for name, tr in runs.items():
        lines[name] = (ax.plot(tr.x[:, i], tr.x[:, j], label=name, **st[name])[0],)
        ax.plot(tr.x[0, i], tr.x[0, j], marker="o", markersize=4, color=st[name]["color"], linestyle="none")
    rows = _plane_rows(constraints, i, j)
    feet = rows / np.sum(rows**2, axis=1, keepdims=True)  # each line's point nearest to 0: keep it in view
    if feet.size:
        ax.update_datalim(feet)
    ax.autoscale_view()
    ax.margins(0.05)
    bounds = [
        ax.axline(
            tuple(f), tuple(f + np.array([-c[1], c[0]])), **BOUND_STYLE, label="_nolegend_" if k else "state constraint"
        )
        for k, (f, c) in enumerate(zip(feet, rows, strict=True))
    ]
    if equal_aspect:
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(axis_label(state_symbol(i), x_unit))
    ax.set_ylabel(axis_label(state_symbol(j), x_unit))
    what = "projection on" if kind == "projection" else "slice by"
    ax.set_title(f"{what} the ({state_symbol(i)}, {state_symbol(j)}) plane", fontsize="medium")
    handles = [r[0] for r in regions.values()] + [ln[0] for ln in lines.values()] + bounds
    legends = (place_legend(ax, handles, outside=made, ncol=2),) if legend else ()
    return FigureArtists(axes=(ax,), lines=lines, regions=regions, bounds=tuple(bounds), legends=legends)
