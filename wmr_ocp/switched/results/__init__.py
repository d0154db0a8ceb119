"""What a solve produced, as data: :class:`Solution` (states on the grid, weights and
controls per interval, the metrics), its table and its figure."""

from wmr_ocp.switched.results.plots import plot_solution, pyplot, save_figure
from wmr_ocp.switched.results.solution import Solution, bang_bang_fraction, count_switches

__all__ = [
    "Solution",
    "bang_bang_fraction",
    "count_switches",
    "plot_solution",
    "pyplot",
    "save_figure",
]
