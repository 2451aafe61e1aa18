r"""Figures of closed-loop runs and invariant ellipsoids (the paper's Fig. 4–7 and more).

Each ``plot_*`` draws on the axes (or figure) given, else on a new figure, returns a
:class:`FigureArtists` and never calls ``plt.show()``; the backend is the caller's choice
(``MPLBACKEND=Agg`` for files). Default styles are greyscale like the paper's (black and
grey; solid, dashed, dotted, dash-dot); constraint lines are thin, black, long-dashed.
Units default to the robot arm of Sec. 8 (s, rad, N m); pass None for no unit.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure, SubFigure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from .constraints import Constraints
from .ellipsoid import Ellipsoid
from .errors import DimensionError
from .simulate import Trajectory

__all__ = [
    "BOUND_STYLE", "DEFAULT_STYLES", "FigureArtists", "plot_constraint_values", "plot_cost",
    "plot_ellipsoids", "plot_robustness", "plot_state_and_input", "save_figure",
]

DEFAULT_STYLES: tuple[Mapping[str, Any], ...] = tuple(
    {"color": c, "linestyle": ls, "linewidth": 1.6} for ls in ("-", "--", ":", "-.") for c in ("0.0", "0.6")
)
"""Black solid, grey solid, black dashed, grey dashed, black dotted, ... (as in Fig. 4)."""

BOUND_STYLE: Mapping[str, Any] = {"color": "0.0", "linestyle": (0, (7, 4)), "linewidth": 0.9}
"""Constraint lines: thin, black, long dashes (unlike the curves' thicker ``--``)."""

MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<")
SUPPORTED_FORMATS = ("png", "svg", "pdf")
Styles = Mapping[str, Mapping[str, Any]] | None
Interval = float | tuple[float, float] | None
Results = Mapping[str, Mapping[str, Trajectory]]


@dataclass(frozen=True, eq=False)
class FigureArtists:
    """What a ``plot_*`` function drew.

    Attributes
    ----------
    axes : tuple of Axes
        The axes drawn on, in order (e.g. (state axis, input axis)).
    lines : mapping of str to tuple of Line2D
        The curves of each trajectory (of each nonlinearity in :func:`plot_robustness`).
    regions : mapping of str to tuple of Line2D
        The outlines of each ellipsoid (several for a nested sequence).
    bounds : tuple of Line2D
        The constraint lines (dashed).
    legends : tuple of Legend
    """

    axes: tuple[Axes, ...]
    lines: Mapping[str, tuple[Line2D, ...]] = field(default_factory=dict)
    regions: Mapping[str, tuple[Line2D, ...]] = field(default_factory=dict)
    bounds: tuple[Line2D, ...] = ()
    legends: tuple[Legend, ...] = ()

    @property
    def figure(self) -> Figure:
        """The top-level figure (pass it to :func:`save_figure`)."""
        fig = self.axes[0].figure
        while isinstance(fig, SubFigure):
            fig = fig.figure
        return fig  # type: ignore[return-value]


# -- helpers ------------------------------------------------------------------------------
def _label(name: str, unit: str | None) -> str:
    return f"{name} [{unit}]" if unit else name


def _x_name(i: int) -> str:
    return f"$x_{{{i + 1}}}$"


def _style_map(names: Sequence[str], styles: Styles) -> dict[str, dict[str, Any]]:
    """``styles[name]`` where given, else the next of :data:`DEFAULT_STYLES`, in order."""
    out, k = {}, 0
    for name in names:
        if styles is not None and name in styles:
            out[name] = dict(styles[name])
        else:
            out[name], k = dict(DEFAULT_STYLES[k % len(DEFAULT_STYLES)]), k + 1
    return out


def _new_axes(ax: Axes | None, figsize: tuple[float, float]) -> Axes:
    return ax if ax is not None else plt.subplots(figsize=figsize, layout="constrained")[1]


def _check_runs(runs: Mapping[str, Trajectory], what: str = "trajectories") -> Trajectory:
    """Check ``{name: Trajectory}`` (non-empty) and return its first run."""
    if not isinstance(runs, Mapping) or not runs:
        raise ValueError(f"pass {what} as a non-empty mapping {{name: Trajectory}}, e.g. {{'linear': traj}}")
    for name, tr in runs.items():
        if not isinstance(tr, Trajectory):
            raise TypeError(f"{what}[{name!r}] is a {type(tr).__name__}, not a Trajectory from simulate()")
    return next(iter(runs.values()))


def _check_index(what: str, index: int, size: int) -> int:
    if not 0 <= int(index) < size:
        raise DimensionError(f"{what}={index} is out of range for {size} components (indices are 0-based)")
    return int(index)


def _interval(name: str, bounds: Interval) -> tuple[float, float] | None:
    """A scalar b means [−b, b]."""
    if bounds is None:
        return None
    if np.ndim(bounds) == 0:
        return (-abs(float(bounds)), abs(float(bounds)))  # type: ignore[arg-type]
    lo, hi = (float(v) for v in bounds)  # type: ignore[union-attr]
    if not lo < hi:
        raise ValueError(f"{name} must be b (for ±b) or (lower, upper) with lower < upper, got {bounds!r}")
    return (lo, hi)


def _box(constraints: Constraints | None, index: int, *, state: bool) -> tuple[float, float] | None:
    """The interval of one component implied by the rows (eq. 4) that involve only it."""
    if constraints is None:
        return None
    own, other = (constraints.C, constraints.D) if state else (constraints.D, constraints.C)
    mask = ~np.any(np.delete(own, index, axis=1) != 0.0, axis=1) & ~np.any(other != 0.0, axis=1)
    a = own[mask, index]
    return (float(np.max(1.0 / a[a < 0])) if np.any(a < 0) else -np.inf,
            float(np.min(1.0 / a[a > 0])) if np.any(a > 0) else np.inf)


def _resolve(first: Trajectory, state_index: int, input_index: int, x_bounds: Interval, u_bounds: Interval,
             constraints: Constraints | None) -> tuple[int, int, int, Any, Any]:
    """Checked (i, j, m, x interval, u interval); a bound not given comes from the constraints."""
    n, m = first.x.shape[1], first.u.shape[1]
    i, j = _check_index("state_index", state_index, n), _check_index("input_index", input_index, m)
    if constraints is not None:
        constraints.check_dimensions(n, m)
    xb = _interval("x_bounds", x_bounds) or _box(constraints, i, state=True)
    return i, j, m, xb, _interval("u_bounds", u_bounds) or _box(constraints, j, state=False)


def _draw_bounds(ax: Axes, interval: tuple[float, float] | None, label: str) -> list[Line2D]:
    lines: list[Line2D] = []
    for v in interval or ():
        if np.isfinite(v):
            lines.append(ax.axhline(v, **BOUND_STYLE, label="_nolegend_" if lines else label))
    return lines


def _time_axis(ax: Axes, runs: Mapping[str, Trajectory], time_unit: str | None) -> None:
    t0, t1 = min(float(r.t[0]) for r in runs.values()), max(float(r.t[-1]) for r in runs.values())
    if t1 > t0:
        ax.set_xlim(t0, t1)
    ax.set_xlabel(_label("$t$", time_unit))


def _state_input(ax_x: Axes, ax_u: Axes, runs: Mapping[str, Trajectory], st: dict[str, dict[str, Any]],
                 resolved: tuple[int, int, int, Any, Any], units: tuple[str | None, str | None, str | None],
                 bound_label: str) -> tuple[dict[str, tuple[Line2D, ...]], list[Line2D]]:
    """Draw x_i(t) on ax_x and u_j(t) on ax_u (as stored: steps at the sampling instants)."""
    i, j, m, xb, ub = resolved
    lines = {name: (ax_x.plot(tr.t, tr.x[:, i], label=name, **st[name])[0],
                    ax_u.plot(tr.t, tr.u[:, j], label=name, **st[name])[0]) for name, tr in runs.items()}
    bounds = _draw_bounds(ax_x, xb, bound_label)
    bounds += _draw_bounds(ax_u, ub, "_nolegend_" if bounds else bound_label)
    ax_x.set_ylabel(_label(_x_name(i), units[1]))
    ax_u.set_ylabel(_label("$u$" if m == 1 else f"$u_{{{j + 1}}}$", units[2]))
    for ax in (ax_x, ax_u):
        _time_axis(ax, runs, units[0])
    return lines, bounds


def _legend(ax: Axes, handles: Sequence[Line2D], outside: bool, ncol: int) -> Legend:
    """Below the axes of a figure made here (so no data is hidden), else inside ``ax``."""
    handles = [h for h in handles if not str(h.get_label()).startswith("_")]
    if outside:
        return ax.get_figure().legend(handles=handles, loc="outside lower center",  # type: ignore[union-attr]
                                      ncol=min(len(handles), ncol), frameon=False)
    return ax.legend(handles=handles, loc="best", fontsize="small")


# -- time plots -----------------------------------------------------------------------------
def plot_cost(trajectories: Mapping[str, Trajectory], *, ax: Axes | None = None, styles: Styles = None,
              time_unit: str | None = "s", cost_unit: str | None = None,
              legend: bool = True) -> FigureArtists:
    r"""The running cost J(t) = ∫₀ᵗ xᵀQx + uᵀRu ds (eq. 51) of several runs on one axis (Fig. 4).

    Parameters
    ----------
    trajectories : mapping of str to Trajectory
        ``{controller name: run}``; simulate with ``Q=`` and ``R=`` (else J ≡ 0).
    ax : Axes, optional
        A new figure if None.
    styles : mapping of str to dict, optional
        Line2D keywords per name (e.g. ``{"linear": {"color": "0.6"}}``); other names
        take :data:`DEFAULT_STYLES` in order. Reuse one mapping to keep styles across figures.
    time_unit, cost_unit : str or None
        Units of the axis labels (None: no unit).
    legend : bool

    Returns
    -------
    FigureArtists
        ``lines[name]`` is the curve of each run.

    Examples
    --------
    >>> import pathlib, tempfile, numpy as np, lurempc as lm
    >>> from lurempc.simulate import simulate
    >>> from lurempc.plotting import plot_cost, save_figure
    >>> s = lm.LureSystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[0.0], [1.0]], [[1.0, 0.0]], beta=1.0)
    >>> tr = simulate(s, lm.LinearFeedback([[-1.0, -2.0]]), [1.0, 0.0], 1.0,
    ...               nonlinearity=np.tanh, Q=np.eye(2), R=np.eye(1))
    >>> art = plot_cost({"linear": tr})
    >>> art.axes[0].get_ylabel(), art.axes[0].get_xlabel()
    ('$J$', '$t$ [s]')
    >>> save_figure(art.figure, pathlib.Path(tempfile.mkdtemp()) / "cost.png").name
    'cost.png'
    """
    _check_runs(trajectories)
    ax = _new_axes(ax, (5.0, 3.4))
    st = _style_map(list(trajectories), styles)
    lines = {name: tuple(ax.plot(tr.t, tr.cost, label=name, **st[name])) for name, tr in trajectories.items()}
    _time_axis(ax, trajectories, time_unit)
    ax.set_ylabel(_label("$J$", cost_unit))
    ax.set_ylim(bottom=0.0)
    legends = (ax.legend(loc="lower right"),) if legend else ()  # J is nondecreasing: that corner is free
    return FigureArtists(axes=(ax,), lines=lines, legends=legends)


def plot_state_and_input(
    trajectories: Mapping[str, Trajectory], *, state_index: int = 0, input_index: int = 0,
    x_bounds: Interval = None, u_bounds: Interval = None, constraints: Constraints | None = None,
    axes: Sequence[Axes] | None = None, styles: Styles = None, time_unit: str | None = "s",
    x_unit: str | None = "rad", u_unit: str | None = "N m", legend: bool = True,
) -> FigureArtists:
    r"""x_i(t) and u_j(t) of several runs side by side, with the bounds dashed (Fig. 5–7).

    The input is drawn as stored: a Trajectory repeats each sampling instant (old and
    new input), so a zero-order-hold input shows its steps.

    Parameters
    ----------
    trajectories : mapping of str to Trajectory
        ``{controller name: run}``.
    state_index, input_index : int
        0-based components i and j (x1 is ``state_index=0``).
    x_bounds, u_bounds : float or (float, float), optional
        Bounds drawn dashed; a scalar b means ±b.
    constraints : Constraints, optional
        For a bound not given: the rows (eq. 4) involving only x_i (only u_j).
    axes : (Axes, Axes), optional
        State and input axes; a new 1×2 figure (legend below) if None.
    styles, legend :
        As in :func:`plot_cost`.
    time_unit, x_unit, u_unit : str or None
        Units of the labels (defaults s, rad, N m: the arm's angle and motor torque).

    Returns
    -------
    FigureArtists
        ``lines[name]`` = (state curve, input curve); ``bounds`` the dashed lines.

    Raises
    ------
    DimensionError
        If an index is out of range or the constraints do not match the runs.
    """
    resolved = _resolve(_check_runs(trajectories), state_index, input_index, x_bounds, u_bounds, constraints)
    ax_x, ax_u = axes if axes is not None else plt.subplots(1, 2, figsize=(9.0, 3.8), layout="constrained")[1]
    st = _style_map(list(trajectories), styles)
    units = (time_unit, x_unit, u_unit)
    lines, bounds = _state_input(ax_x, ax_u, trajectories, st, resolved, units, "constraint")
    handles = [ln[0] for ln in lines.values()] + bounds
    legends = (_legend(ax_x, handles, outside=axes is None, ncol=4),) if legend else ()
    return FigureArtists(axes=(ax_x, ax_u), lines=lines, bounds=tuple(bounds), legends=legends)


# -- state plane ----------------------------------------------------------------------------
def _plane_rows(constraints: Constraints | None, i: int, j: int) -> np.ndarray:
    """(c_i, c_j) of the state rows (d = 0) that involve only x_i and x_j."""
    if constraints is None:
        return np.zeros((0, 2))
    others = np.delete(constraints.C, [i, j], axis=1)
    mask = ~np.any(constraints.D != 0.0, axis=1) & ~np.any(others != 0.0, axis=1)
    rows = constraints.C[mask][:, [i, j]]
    return rows[np.any(rows != 0.0, axis=1)]


def plot_ellipsoids(
    ellipsoids: Mapping[str, Ellipsoid | Sequence[Ellipsoid]], *, i: int = 0, j: int = 2,
    kind: str = "projection", constraints: Constraints | None = None,
    trajectories: Mapping[str, Trajectory] | None = None, ax: Axes | None = None, styles: Styles = None,
    x_unit: str | None = "rad", equal_aspect: bool = True, n_points: int = 400, legend: bool = True,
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
        raise ValueError(f"kind must be 'projection' or 'slice', got {kind!r}")
    runs = dict(trajectories or {})
    if not ellipsoids and not runs:
        raise ValueError("nothing to draw: pass at least one ellipsoid or trajectory")
    if runs:
        _check_runs(runs)
    sets = {name: (e,) if isinstance(e, Ellipsoid) else tuple(e) for name, e in ellipsoids.items()}
    dims = {e.n for es in sets.values() for e in es} | {tr.x.shape[1] for tr in runs.values()}
    dims |= {constraints.n} if constraints is not None else set()
    if len(dims) != 1:
        raise DimensionError(f"ellipsoids, runs and constraints have different state sizes {sorted(dims)}")
    n = dims.pop()
    i, j = _check_index("i", i, n), _check_index("j", j, n)
    if i == j:
        raise DimensionError(f"i and j must be different components, got i = j = {i}")
    made = ax is None
    ax = _new_axes(ax, (5.2, 5.6))
    st = _style_map(list(sets) + list(runs), styles)
    regions: dict[str, tuple[Line2D, ...]] = {}
    for name, es in sets.items():
        style = dict(st[name], linewidth=0.7, linestyle="-") if len(es) > 1 else st[name]
        pts = [e.projection_points(i, j, n_points) if kind == "projection" else e.slice_points(i, j, n_points)
               for e in es]
        regions[name] = tuple(ax.plot(p[:, 0], p[:, 1], label=name if k == 0 else "_nolegend_", **style)[0]
                              for k, p in enumerate(pts))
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
    bounds = [ax.axline(tuple(f), tuple(f + np.array([-c[1], c[0]])), **BOUND_STYLE,
                        label="_nolegend_" if k else "state constraint")
              for k, (f, c) in enumerate(zip(feet, rows, strict=True))]
    if equal_aspect:
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(_label(_x_name(i), x_unit))
    ax.set_ylabel(_label(_x_name(j), x_unit))
    what = "projection on" if kind == "projection" else "slice by"
    ax.set_title(f"{what} the ({_x_name(i)}, {_x_name(j)}) plane", fontsize="medium")
    handles = [r[0] for r in regions.values()] + [ln[0] for ln in lines.values()] + bounds
    legends = (_legend(ax, handles, outside=made, ncol=2),) if legend else ()
    return FigureArtists(axes=(ax,), lines=lines, regions=regions, bounds=tuple(bounds), legends=legends)


# -- robustness -----------------------------------------------------------------------------
def _check_results(results: Results) -> list[str]:
    """The nonlinearity names, in order of first appearance."""
    if not isinstance(results, Mapping) or not results:
        raise ValueError("pass results as {controller name: {nonlinearity name: Trajectory}}")
    names: list[str] = []
    for ctrl, runs in results.items():
        _check_runs(runs, f"results[{ctrl!r}]")
        names += [k for k in runs if k not in names]
    return names


def plot_constraint_values(results: Results, *, constraints: Constraints | None = None,
                           ax: Axes | None = None, styles: Styles = None,
                           legend: bool = True) -> FigureArtists:
    r"""The worst constraint value max_t max_i (c_iᵀx + d_iᵀu) (eq. 4) of each run, and the limit 1.

    One group of markers per controller, one marker shape per true nonlinearity: a run
    met every constraint iff its marker is at or below the dashed line at 1.

    Parameters
    ----------
    results : mapping of str to mapping of str to Trajectory
        ``{controller: {nonlinearity: run}}``.
    constraints : Constraints, optional
        Rows to evaluate; default each run's ``max_constraint`` (simulated with ``constraints=``).
    ax : Axes, optional
    styles, legend :
        As in :func:`plot_cost`, per nonlinearity (its ``color`` fills the marker).

    Returns
    -------
    FigureArtists
        ``lines[nonlinearity]`` the markers, ``bounds`` the line at 1.

    Raises
    ------
    ValueError
        If a run has no ``max_constraint`` and no constraints are given.
    """
    names = _check_results(results)
    ax, st, width = _new_axes(ax, (4.0, 3.2)), _style_map(names, styles), 0.75 / len(names)
    lines: dict[str, tuple[Line2D, ...]] = {}
    top = 1.0
    for k, name in enumerate(names):
        xs, ys = [], []
        for c, (ctrl, runs) in enumerate(results.items()):
            if name not in runs:
                continue
            tr = runs[name]
            if constraints is None and tr.max_constraint is None:
                raise ValueError(f"results[{ctrl!r}][{name!r}] has no max_constraint: pass constraints= "
                                 "here or to simulate()")
            xs.append(c + (k - (len(names) - 1) / 2) * width)
            ys.append(constraints.max_value(tr.x, tr.u) if constraints is not None else tr.max_constraint)
        top = max(top, *ys) if ys else top
        lines[name] = tuple(ax.plot(xs, ys, linestyle="none", marker=MARKERS[k % len(MARKERS)], markersize=7,
                                    color="0.0", markerfacecolor=st[name]["color"], label=name))
    limit = ax.axhline(1.0, **BOUND_STYLE, label="limit")
    ax.set_xticks(range(len(results)), [textwrap.fill(c, 14) for c in results], rotation=30, ha="right",
                  rotation_mode="anchor")
    ax.set_xlim(-0.5, len(results) - 0.5)
    ax.set_ylim(0.0, 1.1 * top)
    ax.set_ylabel(r"worst $c_i^\top x + d_i^\top u$")
    legends = (ax.legend(loc="lower right", fontsize="small"),) if legend else ()
    return FigureArtists(axes=(ax,), lines=lines, bounds=(limit,), legends=legends)


def plot_robustness(
    results: Results, *, state_index: int = 0, input_index: int = 0, x_bounds: Interval = None,
    u_bounds: Interval = None, constraints: Constraints | None = None,
    figure: Figure | SubFigure | None = None, styles: Styles = None, chart: bool = True,
    time_unit: str | None = "s", x_unit: str | None = "rad", u_unit: str | None = "N m",
) -> FigureArtists:
    r"""Robustness at a glance: x_i(t) and u_j(t) under each true γ of the sector, per controller.

    One column per controller (titled with its name), x_i(t) on top and u_j(t) below,
    one curve per nonlinearity (nominal, sector edges, switching, worst case...) in the
    same style in every column, bounds dashed, y axes shared; then, if ``chart``, a
    column with :func:`plot_constraint_values`. The legend is below the grid.

    Parameters
    ----------
    results : mapping of str to mapping of str to Trajectory
        ``{controller: {nonlinearity: run}}``.
    state_index, input_index, x_bounds, u_bounds, constraints :
        As in :func:`plot_state_and_input`; ``constraints`` also feeds the chart.
    figure : Figure or SubFigure, optional
        An empty (sub)figure to fill; a new figure if None.
    styles : mapping of str to dict, optional
        Line2D keywords per nonlinearity name.
    chart : bool
        Add the worst-constraint-value chart.
    time_unit, x_unit, u_unit : str or None

    Returns
    -------
    FigureArtists
        ``axes`` = (x axes..., u axes..., chart); ``lines[nonlinearity]`` its curves and marks.
    """
    names = _check_results(results)
    first = next(iter(next(iter(results.values())).values()))
    resolved = _resolve(first, state_index, input_index, x_bounds, u_bounds, constraints)
    k = len(results)
    size = (2.8 * k + 2.6 * chart, 5.0)
    fig = figure if figure is not None else plt.figure(figsize=size, layout="constrained")
    mosaic = [[f"{row}{c}" for c in range(k)] + ["chart"] * chart for row in "xu"]
    ax_map = fig.subplot_mosaic(mosaic, width_ratios=[1.0] * k + [0.9] * chart)  # type: ignore[arg-type]
    ax_x, ax_u = [ax_map[f"x{c}"] for c in range(k)], [ax_map[f"u{c}"] for c in range(k)]
    st = _style_map(names, styles)
    curves: dict[str, list[Line2D]] = {name: [] for name in names}
    bounds: list[Line2D] = []
    for c, (ctrl, runs) in enumerate(results.items()):
        drawn, b = _state_input(ax_x[c], ax_u[c], runs, st, resolved, (time_unit, x_unit, u_unit),
                                "_nolegend_" if bounds else "constraint")
        for name, pair in drawn.items():
            curves[name] += pair
        bounds += b
        ax_x[c].set_title(ctrl, fontsize="medium")
        ax_x[c].set_xlabel("")
        ax_x[c].sharex(ax_u[c])
        ax_x[c].tick_params(labelbottom=False)
        ax_u[c].xaxis.set_major_locator(MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]))
        for ax, row in ((ax_x[c], ax_x), (ax_u[c], ax_u)):
            if c:
                ax.sharey(row[0])
                ax.set_ylabel("")
                ax.tick_params(labelleft=False)
    handles = [curves[name][0] for name in names] + bounds
    legends = [_legend(ax_x[0], handles, outside=True, ncol=6)]
    axes = [*ax_x, *ax_u]
    if chart:
        art = plot_constraint_values(results, constraints=constraints, ax=ax_map["chart"], styles=st,
                                     legend=False)
        axes.append(ax_map["chart"])
        bounds += art.bounds
        for name, marks in art.lines.items():
            curves[name] += marks
        ax_map["chart"].set_title("constraints (≤ 1)", fontsize="medium")
    return FigureArtists(axes=tuple(axes), lines={key: tuple(v) for key, v in curves.items()},
                         bounds=tuple(bounds), legends=tuple(legends))


# -- files ----------------------------------------------------------------------------------
def save_figure(fig: Figure, path: str | Path, *, format: str | None = None, dpi: float = 200.0) -> Path:
    """Write a figure as png, svg or pdf, creating the parent folders, then close it.

    Parameters
    ----------
    fig : Figure
    path : str or Path
        Destination; its suffix gives the format unless ``format`` is given.
    format : {"png", "svg", "pdf"}, optional
    dpi : float

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        If the format is not png, svg or pdf.
    """
    out = Path(path)
    fmt = (format or out.suffix.lstrip(".")).lower()
    if fmt not in SUPPORTED_FORMATS:
        raise ValueError(f"cannot save {str(out)!r} as {fmt!r}: use a .png, .svg or .pdf path, or format=")
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig.savefig(out, format=fmt, dpi=dpi)
    finally:
        plt.close(fig)
    return out
