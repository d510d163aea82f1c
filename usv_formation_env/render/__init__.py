"""Figures and animation of a recorded mission (the paper's Figs. 3-7).

Everything here draws a :class:`~usv_formation_env.rollout.MissionRecord`; nothing in
the simulation core imports this package. matplotlib is imported only inside the
functions, so ``import usv_formation_env.render`` works without it; calling a function
without matplotlib installed raises :class:`PlotDependencyError` (an ImportError) naming
the ``plot`` extra.
"""

from .plots import (
    FIGURE_FILES,
    PLOT_EXTRA_HINT,
    PlotDependencyError,
    RenderedFile,
    animate_mission,
    plot_barycenter_error,
    plot_formation_error,
    plot_obstacle_error,
    plot_paths,
    plot_snapshots,
    require_matplotlib,
    save_paper_figures,
)

__all__ = [
    "FIGURE_FILES",
    "PLOT_EXTRA_HINT",
    "PlotDependencyError",
    "RenderedFile",
    "animate_mission",
    "plot_barycenter_error",
    "plot_formation_error",
    "plot_obstacle_error",
    "plot_paths",
    "plot_snapshots",
    "require_matplotlib",
    "save_paper_figures",
]
