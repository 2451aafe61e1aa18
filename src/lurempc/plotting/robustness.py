"""Robustness figures: runs under several sector members, worst constraint values."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping

import matplotlib.pyplot as plt
from matplotlib.axes import Axes
from matplotlib.figure import Figure, SubFigure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from ..constraints import Constraints
from ..errors import ArgumentError
from ._common import (
    BOUND_STYLE,
    MARKERS,
    FigureArtists,
    Interval,
    Results,
    Styles,
    check_runs,
    draw_state_input,
    new_axes,
    place_legend,
    resolve_indices,
    style_map,
)


def _check_results(results: Results) -> list[str]:
    """The nonlinearity names, in order of first appearance."""
    if not isinstance(results, Mapping) or not results:
        raise ArgumentError("pass results as {controller name: {nonlinearity name: Trajectory}}")
    names: list[str] = []
    for ctrl, runs in results.items():
        check_runs(runs, f"results[{ctrl!r}]")
        names += [k for k in runs if k not in names]
    return names


def plot_constraint_values(
    results: Results,
    *,
    constraints: Constraints | None = None,
    ax: Axes | None = None,
    styles: Styles = None,
    legend: bool = True,
) -> FigureArtists:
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
    ax, st, width = new_axes(ax, (4.0, 3.2)), style_map(names, styles), 0.75 / len(names)
    lines: dict[str, tuple[Line2D, ...]] = {}
    top = 1.0
    for k, name in enumerate(names):
        xs, ys = [], []
        for c, (ctrl, runs) in enumerate(results.items()):
            if name not in runs:
                continue
            tr = runs[name]
            if constraints is None and tr.max_constraint is None:
                raise ArgumentError(
                    f"results[{ctrl!r}][{name!r}] has no max_constraint: pass constraints= here or to simulate()"
                )
            xs.append(c + (k - (len(names) - 1) / 2) * width)
            ys.append(constraints.max_value(tr.x, tr.u) if constraints is not None else tr.max_constraint)
        top = max(top, *ys) if ys else top
        lines[name] = tuple(
            ax.plot(
                xs,
                ys,
                linestyle="none",
                marker=MARKERS[k % len(MARKERS)],
                markersize=7,
                color="0.0",
                markerfacecolor=st[name]["color"],
                label=name,
            )
        )
    limit = ax.axhline(1.0, **BOUND_STYLE, label="limit")
    ax.set_xticks(
        range(len(results)), [textwrap.fill(c, 14) for c in results], rotation=30, ha="right", rotation_mode="anchor"
    )
    ax.set_xlim(-0.5, len(results) - 0.5)
    ax.set_ylim(0.0, 1.1 * top)
    ax.set_ylabel(r"worst $c_i^\top x + d_i^\top u$")
    legends = (ax.legend(loc="lower right", fontsize="small"),) if legend else ()
    return FigureArtists(axes=(ax,), lines=lines, bounds=(limit,), legends=legends)


def plot_robustness(
    results: Results,
    *,
    state_index: int = 0,
    input_index: int = 0,
    x_bounds: Interval = None,
    u_bounds: Interval = None,
    constraints: Constraints | None = None,
    figure: Figure | SubFigure | None = None,
    styles: Styles = None,
    chart: bool = True,
    time_unit: str | None = "s",
    x_unit: str | None = "rad",
    u_unit: str | None = "N m",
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
    resolved = resolve_indices(first, state_index, input_index, x_bounds, u_bounds, constraints)
    k = len(results)
    size = (2.8 * k + 2.6 * chart, 5.0)
    fig = figure if figure is not None else plt.figure(figsize=size, layout="constrained")
    mosaic = [[f"{row}{c}" for c in range(k)] + ["chart"] * chart for row in "xu"]
    ax_map = fig.subplot_mosaic(mosaic, width_ratios=[1.0] * k + [0.9] * chart)  # type: ignore[arg-type]
    ax_x, ax_u = [ax_map[f"x{c}"] for c in range(k)], [ax_map[f"u{c}"] for c in range(k)]
    st = style_map(names, styles)
    curves: dict[str, list[Line2D]] = {name: [] for name in names}
    bounds: list[Line2D] = []
    for c, (ctrl, runs) in enumerate(results.items()):
        drawn, b = draw_state_input(
            ax_x[c], ax_u[c], runs, st, resolved, (time_unit, x_unit, u_unit), "_nolegend_" if bounds else "constraint"
        )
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
    legends = [place_legend(ax_x[0], handles, outside=True, ncol=6)]
    axes = [*ax_x, *ax_u]
    if chart:
        art = plot_constraint_values(results, constraints=constraints, ax=ax_map["chart"], styles=st, legend=False)
        axes.append(ax_map["chart"])
        bounds += art.bounds
        for name, marks in art.lines.items():
            curves[name] += marks
        ax_map["chart"].set_title("constraints (≤ 1)", fontsize="medium")
    return FigureArtists(
        axes=tuple(axes),
        lines={key: tuple(v) for key, v in curves.items()},
        bounds=tuple(bounds),
        legends=tuple(legends),
    )
