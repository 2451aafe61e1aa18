r"""Figures of closed-loop runs and invariant ellipsoids (the paper's Fig. 4–7 and more).

Each ``plot_*`` draws on the axes (or figure) given, else on a new figure, returns a
:class:`FigureArtists` and never calls ``plt.show()``; the backend is the caller's choice
(``MPLBACKEND=Agg`` for files). Two looks: ``style="screen"`` (default) draws the curves in
Okabe and Ito's colour-blind safe palette with changing line styles, and nested ellipsoids
with the viridis colour map and a colour bar; ``style="paper"`` is greyscale like the
paper's figures (black and grey; solid, dashed, dotted, dash-dot). Constraint lines are
thin, black, long-dashed in both. Labels take the names and units of the plant (the
``state_names``, ``state_units``, ... a Trajectory carries from its LureSystem), x₁.., u
when it has none; time is in s.
"""

from ._common import FigureArtists, save_figure
from ._styles import BOUND_STYLE, DEFAULT_STYLES, OKABE_ITO, PAPER_STYLES, SCREEN_STYLES, STYLE_NAMES
from .plane import plot_ellipsoids
from .robustness import ROW_GROUPS, plot_constraint_values, plot_robustness
from .series import plot_cost, plot_state_and_input

__all__ = [
    "BOUND_STYLE",
    "DEFAULT_STYLES",
    "FigureArtists",
    "OKABE_ITO",
    "PAPER_STYLES",
    "ROW_GROUPS",
    "SCREEN_STYLES",
    "STYLE_NAMES",
    "plot_constraint_values",
    "plot_cost",
    "plot_ellipsoids",
    "plot_robustness",
    "plot_state_and_input",
    "save_figure",
]
