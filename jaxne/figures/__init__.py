"""Figures: read results, never compute them. A run's figures (:func:`plot_all`), Monte Carlo's
(:func:`montecarlo_figures`), a sweep's (:func:`sweep_figure`), tuning's
(:func:`tuning_figures`), and the same from a saved run folder (:func:`replot`,
:func:`animate`, what ``jaxne plot`` and ``jaxne animate`` call); the paper's Figs. 2-4 in its
layout (``replot(RUN, paper=True)``, ``jaxne plot RUN --paper``). Every one takes its size,
fonts, colours, format and resolution from one style (``style="screen"`` or ``"paper"``, one
IEEE column; :mod:`jaxne.figures._style`).
"""

from ._plots import battlefield as battlefield
from ._plots import error_plot as error_plot
from ._plots import montecarlo_figures as montecarlo_figures
from ._plots import plot_all as plot_all
from ._plots import sweep_figure as sweep_figure
from ._replot import animate as animate
from ._replot import replot as replot
from ._tuning import tuning_figures as tuning_figures

__all__ = ["animate", "battlefield", "error_plot", "montecarlo_figures", "plot_all", "replot", "sweep_figure",
           "tuning_figures"]
