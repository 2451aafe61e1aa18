r"""Figures of closed-loop runs and invariant ellipsoids (the paper's Fig. 4–7 and more).

Each ``plot_*`` draws on the axes (or figure) given, else on a new figure, returns a
:class:`FigureArtists` and never calls ``plt.show()``; the backend is the caller's choice
(``MPLBACKEND=Agg`` for files). Default styles are greyscale like the paper's (black and
grey; solid, dashed, dotted, dash-dot); constraint lines are thin, black, long-dashed.
Units default to the robot arm of Sec. 8 (s, rad, N m); pass None for no unit.
"""

from ._common import BOUND_STYLE, DEFAULT_STYLES, FigureArtists, save_figure
from .plane import plot_ellipsoids
from .robustness import plot_constraint_values, plot_robustness
from .series import plot_cost, plot_state_and_input

__all__ = [
    "BOUND_STYLE",
    "DEFAULT_STYLES",
    "FigureArtists",
    "plot_constraint_values",
    "plot_cost",
    "plot_ellipsoids",
    "plot_robustness",
    "plot_state_and_input",
    "save_figure",
]
