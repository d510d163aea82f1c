"""The paper's Figs. 3-7 and an animation, drawn from a recorded mission.

All drawing is in the NED frame with east on the x axis and north on the y axis, equal
aspect, metres. Vessel hulls are drawn as boat-shaped glyphs oriented by the heading psi;
a CyberShip II is 1.255 m long, invisible at the scale of the mission, so the glyphs are
enlarged (the legend says by how much).

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas directly, not
through ``pyplot``: no global backend switch, no figure registry to leak, safe on a
headless machine. matplotlib is imported inside the functions only.

Functions (each takes a :class:`~usv_formation_env.rollout.MissionRecord` and an
``episode`` index into its batch, 0 by default):

- :func:`plot_snapshots`: Fig. 3, nine snapshots of the mission.
- :func:`plot_paths`: Fig. 4, the paths followed by the ships.
- :func:`plot_obstacle_error`, :func:`plot_barycenter_error`,
  :func:`plot_formation_error`: Figs. 5, 6 and 7, task errors over time.
- :func:`animate_mission`: a GIF of the whole mission (needs pillow).
- :func:`save_paper_figures`: all of the above into a directory.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..rollout import MissionRecord

__all__ = [
    "FIGURE_FILES",
    "PLOT_EXTRA_HINT",
    "PlotDependencyError",
    "RenderedFile",
    "animate_mission",
    "default_snapshot_steps",
    "hull_polygons",
    "plot_barycenter_error",
    "plot_formation_error",
    "plot_obstacle_error",
    "plot_paths",
    "plot_snapshots",
    "require_matplotlib",
    "save_paper_figures",
]

PLOT_EXTRA_HINT = 'pip install "usv-formation[plot]"'
"""The install command that brings matplotlib, pillow and tqdm."""

FIGURE_FILES = {
    "fig3": "fig3_snapshots.png",
    "fig4": "fig4_paths.png",
    "fig5": "fig5_obstacle_error.png",
    "fig6": "fig6_barycenter_error.png",
    "fig7": "fig7_formation_error.png",
    "animation": "mission.gif",
}
"""File written by :func:`save_paper_figures` for each figure."""

_HULL_OUTLINE = np.array([[1.0, 0.0], [0.35, 0.42], [-1.0, 0.36], [-1.0, -0.36], [0.35, -0.42]])
"""Boat glyph in the body frame (x forward, y starboard), in half-lengths."""

_STYLE = {
    "font.size": 9.5,
    "axes.titlesize": 10.5,
    "axes.labelsize": 9.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.25,
    "grid.linewidth": 0.6,
    "legend.fontsize": 8.5,
    "legend.framealpha": 0.9,
}
_OBSTACLE_COLOR = "0.2"
_PATH_COLOR = "0.55"
_CURRENT_COLOR = "#1f5fa8"
_ACTIVE_COLOR = "#f4a259"


class PlotDependencyError(ImportError):
    """matplotlib or pillow is missing; the message gives the install command."""


def require_matplotlib() -> Any:
    """Import and return matplotlib, or raise :class:`PlotDependencyError` naming the ``plot`` extra."""
    try:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    except ImportError as exc:
        raise PlotDependencyError(
            f"plotting needs matplotlib (and pillow for the animation); install them with: {PLOT_EXTRA_HINT}"
        ) from exc
    return matplotlib


def _new_figure(figsize: tuple[float, float], layout: str | None = "constrained") -> Figure:
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _vessel_colors(n: int) -> list[Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"] if n <= 10 else colormaps["turbo"].resampled(n)
    return [cmap(i) for i in range(n)]


def _ne_to_xy(points: np.ndarray) -> np.ndarray:
    """(..., 2) [north, east] -> (..., 2) [east, north], the plot's (x, y)."""
    return np.asarray(points)[..., ::-1]


def hull_polygons(eta: np.ndarray, length: float) -> np.ndarray:
    """Boat glyphs in plot coordinates (east, north), shape (n, 5, 2), for poses eta (n, 3) [m, m, rad]."""
    x = _HULL_OUTLINE[:, 0] * (0.5 * length)
    y = _HULL_OUTLINE[:, 1] * (0.5 * length)
    c, s = np.cos(eta[:, 2:3]), np.sin(eta[:, 2:3])
    north = eta[:, 0:1] + x * c - y * s  # R(psi) of Fossen: body x forward, y starboard
    east = eta[:, 1:2] + x * s + y * c
    return np.stack([east, north], axis=-1)


def _obstacle_segments_xy(record: MissionRecord) -> tuple[np.ndarray, np.ndarray]:
    """Finite obstacle segments (S, 2, 2) and point obstacles (P, 2), both in (east, north)."""
    segs = np.asarray(record.obstacles, dtype=float).reshape(-1, 2, 2)
    segs = segs[np.all(np.isfinite(segs), axis=(1, 2))]
    point = np.all(np.isclose(segs[:, 0], segs[:, 1]), axis=-1)
    return _ne_to_xy(segs[~point]), _ne_to_xy(segs[point, 0])


def _draw_obstacles(ax: Axes, record: MissionRecord) -> None:
    from matplotlib.collections import LineCollection

    segs, points = _obstacle_segments_xy(record)
    if len(segs):
        ax.add_collection(LineCollection(segs, colors=_OBSTACLE_COLOR, linewidths=3.5, capstyle="round", zorder=3))
    if len(points):
        ax.scatter(points[:, 0], points[:, 1], s=40, color=_OBSTACLE_COLOR, zorder=3)


def _draw_desired_path(ax: Axes, record: MissionRecord) -> None:
    start, goal = _ne_to_xy(np.asarray(record.config.path.start)), _ne_to_xy(np.asarray(record.config.path.goal))
    ax.plot([start[0], goal[0]], [start[1], goal[1]], ls=(0, (5, 4)), lw=1.0, color=_PATH_COLOR, zorder=1)
    ax.plot(*goal, marker="*", ms=12, color="gold", mec="0.25", mew=0.8, ls="none", zorder=6)


def _draw_current_arrow(ax: Axes, current: Sequence[float], anchor: tuple[float, float] = (0.87, 0.9)) -> None:
    """Arrow along the environmental force w (NED, N), drawn in axes coordinates."""
    w = np.asarray(current, dtype=float)
    magnitude = float(np.hypot(*w))
    if magnitude == 0.0:
        return
    direction = _ne_to_xy(w) / magnitude
    half = 0.065 * direction
    tail, head = np.asarray(anchor) - half, np.asarray(anchor) + half
    ax.annotate(
        "",
        xy=tuple(head),
        xytext=tuple(tail),
        xycoords="axes fraction",
        arrowprops={"arrowstyle": "-|>,head_length=0.6,head_width=0.35", "lw": 2.2, "color": _CURRENT_COLOR},
        zorder=8,
    )
    ax.text(
        anchor[0],
        anchor[1] - 0.085,
        f"w = {magnitude:.1f} N",
        transform=ax.transAxes,
        ha="center",
        va="top",
        fontsize=8,
        color=_CURRENT_COLOR,
        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75},
        zorder=8,
    )


def _glyph_length(span: float, hull_radius: float, fraction: float = 1.0 / 30.0) -> float:
    """Glyph length, m: ``fraction`` of the view's span, never smaller than the hull disc."""
    return max(2.0 * hull_radius, fraction * span)


def _scene_limits(record: MissionRecord, episode: int, margin: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """(x, y) limits containing every vessel position, the obstacles and the path."""
    pts = [record.eta[:, episode, :, :2].reshape(-1, 2), np.asarray(record.obstacles).reshape(-1, 2)]
    pts.append(np.array([record.config.path.start, record.config.path.goal], dtype=float))
    xy = _ne_to_xy(np.concatenate(pts))
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))


class _MissionScene:
    """The artists of one view of the mission, updated to any recorded step ``k``."""

    def __init__(self, ax: Axes, record: MissionRecord, episode: int, glyph_length: float, trail_s: float = 10.0) -> None:
        from matplotlib.collections import LineCollection, PolyCollection
        from matplotlib.patches import Circle

        self.record, self.episode, self.glyph_length = record, episode, glyph_length
        cfg = record.config
        n = record.eta.shape[2]
        self.colors = _vessel_colors(n)
        self.steps_trail = max(1, int(round(trail_s / cfg.simulation.guidance_dt)))
        self.barycenter_xy = _ne_to_xy(record.eta[:, episode, :, :2].mean(axis=1))

        _draw_desired_path(ax, record)
        _draw_obstacles(ax, record)
        _draw_current_arrow(ax, cfg.current)
        self.safe = [
            Circle((0.0, 0.0), cfg.guidance.safe_distance, fc=(*c[:3], 0.07), ec=c, ls=(0, (3, 2)), lw=0.9, zorder=2)
            for c in self.colors
        ]
        for circle in self.safe:
            ax.add_patch(circle)
        self.links = LineCollection([], colors="0.45", linewidths=0.6, alpha=0.5, zorder=2)
        ax.add_collection(self.links)
        self.trails = [ax.plot([], [], color=c, lw=1.0, alpha=0.55, zorder=2)[0] for c in self.colors]
        (self.bary_path,) = ax.plot([], [], color="k", lw=1.1, zorder=4)
        self.slots = ax.scatter(np.zeros(n), np.zeros(n), s=34, facecolors="none", edgecolors=self.colors, lw=1.2, zorder=5)
        self.hulls = PolyCollection([], facecolors=self.colors, edgecolors="k", linewidths=0.6, zorder=7)
        ax.add_collection(self.hulls)
        (self.bary_desired,) = ax.plot([], [], marker="+", ms=11, mew=1.8, color="k", ls="none", zorder=8)
        self.clock = ax.text(
            0.03,
            0.97,
            "",
            transform=ax.transAxes,
            ha="left",
            va="top",
            fontsize=9,
            bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": "0.7", "alpha": 0.9},
            zorder=9,
        )
        self.dynamic_artists = [
            *self.safe,
            self.links,
            *self.trails,
            self.bary_path,
            self.slots,
            self.hulls,
            self.bary_desired,
            self.clock,
        ]

    def update(self, k: int) -> None:
        rec, b = self.record, self.episode
        eta = rec.eta[k, b]
        pos_xy = _ne_to_xy(eta[:, :2])
        slots_xy = _ne_to_xy(rec.sigma_bd[k, b] + rec.offsets[k, b])
        active = rec.obstacle_active[min(k, rec.obstacle_active.shape[0] - 1), b] > 0
        for circle, xy, on in zip(self.safe, pos_xy, active):
            circle.set_center(tuple(xy))
            circle.set_visible(bool(on))
        self.links.set_segments(np.stack([pos_xy, slots_xy], axis=1))
        k0 = max(0, k - self.steps_trail)
        trail = _ne_to_xy(rec.eta[k0 : k + 1, b, :, :2])
        for i, line in enumerate(self.trails):
            line.set_data(trail[:, i, 0], trail[:, i, 1])
        self.bary_path.set_data(self.barycenter_xy[: k + 1, 0], self.barycenter_xy[: k + 1, 1])
        self.slots.set_offsets(slots_xy)
        self.hulls.set_verts(list(hull_polygons(eta, self.glyph_length)))
        desired = _ne_to_xy(rec.sigma_bd[k, b])
        self.bary_desired.set_data([desired[0]], [desired[1]])
        self.clock.set_text(f"t = {rec.time[k]:.1f} s")


def _scene_legend_handles(record: MissionRecord, glyph_length: float) -> list[Any]:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    hull = 2.0 * record.config.vessel.hull_radius
    safe = record.config.guidance.safe_distance
    return [
        Line2D(
            [],
            [],
            marker=(3, 0, -90),
            ms=9,
            color="tab:blue",
            mec="k",
            ls="none",
            label=f"vessel (glyph ×{glyph_length / hull:.0f})",
        ),
        Line2D([], [], marker="o", ms=6, mfc="none", mec="tab:blue", ls="none", label="assigned formation slot"),
        Patch(fc=(0.12, 0.47, 0.71, 0.07), ec="tab:blue", ls=(0, (3, 2)), label=f"safe distance {safe:g} m (avoidance active)"),
        Line2D([], [], marker="+", ms=10, mew=1.8, color="k", ls="none", label="desired barycenter"),
        Line2D([], [], color="k", lw=1.1, label="barycenter path"),
        Line2D([], [], color=_PATH_COLOR, ls=(0, (5, 4)), label="desired path"),
        Line2D([], [], marker="*", ms=11, color="gold", mec="0.25", ls="none", label="target"),
        Line2D([], [], color=_OBSTACLE_COLOR, lw=3.5, label="obstacle"),
    ]


def _title(record: MissionRecord, episode: int, label: str | None) -> str:
    parts = [p for p in (label, f"seed {record.seeds[episode]}" if record.seeds[episode] is not None else None) if p]
    return f" ({', '.join(parts)})" if parts else ""


def default_snapshot_steps(record: MissionRecord, count: int = 9) -> np.ndarray:
    """Recorded step indices of the snapshots: count - 1 evenly over the transfer, then the final step."""
    t_end = min(record.config.path.duration, float(record.time[-1]))
    times = np.linspace(0.0, t_end, count - 1) if record.time[-1] > t_end else np.linspace(0.0, t_end, count)
    steps = np.searchsorted(record.time, times - 1e-9)
    if len(times) < count:
        steps = np.append(steps, len(record.time) - 1)
    return np.clip(steps, 0, len(record.time) - 1)


def plot_snapshots(
    record: MissionRecord,
    episode: int = 0,
    steps: Sequence[int] | None = None,
    view: Literal["follow", "scene"] = "follow",
    label: str | None = None,
) -> Figure:
    """Fig. 3: nine snapshots of the mission on a 3 x 3 grid.

    Args:
        record: the mission.
        episode: index into the record's batch.
        steps: recorded step indices to show (default: eight evenly over the barycenter
            transfer and the final step).
        view: "follow" (square windows centred on the fleet, same scale in every panel)
            or "scene" (the whole mission area in every panel).
        label: scenario name for the title.
    """
    require_matplotlib()
    import matplotlib

    steps = default_snapshot_steps(record) if steps is None else np.asarray(steps, dtype=int)
    cfg = record.config
    ncols = 3
    nrows = int(np.ceil(len(steps) / ncols))
    if view == "follow":
        centres, half = [], cfg.formation.size + cfg.guidance.safe_distance + 20.0
        for k in steps:
            xy = _ne_to_xy(np.vstack([record.eta[k, episode, :, :2], record.sigma_bd[k, episode]]))
            lo, hi = np.nanmin(xy, axis=0), np.nanmax(xy, axis=0)
            centres.append(0.5 * (lo + hi))
            half = max(half, float(np.nanmax(hi - lo)) / 2.0 + cfg.guidance.safe_distance + 5.0)
        limits = [((c[0] - half, c[0] + half), (c[1] - half, c[1] + half)) for c in centres]
        panel = (3.6, 3.6)
        span = 2.0 * half
    elif view == "scene":
        xlim, ylim = _scene_limits(record, episode, margin=cfg.guidance.safe_distance + 5.0)
        limits = [(xlim, ylim)] * len(steps)
        panel = (3.0, 3.0 * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0]))
        span = max(xlim[1] - xlim[0], ylim[1] - ylim[0])
    else:
        raise ValueError(f"view={view!r} is invalid: must be 'follow' or 'scene'")
    glyph = _glyph_length(span, cfg.vessel.hull_radius)
    with matplotlib.rc_context(_STYLE):
        fig = _new_figure((panel[0] * ncols + 0.4, panel[1] * nrows + 1.3))
        axes = fig.subplots(nrows, ncols, squeeze=False)
        for ax, k, (xlim, ylim) in zip(axes.flat, steps, limits):
            scene = _MissionScene(ax, record, episode, glyph)
            scene.update(int(k))
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("east (m)")
        for ax in axes[:, 0]:
            ax.set_ylabel("north (m)")
        for ax in list(axes.flat)[len(steps) :]:
            ax.set_visible(False)
        fig.suptitle(f"Fig. 3 — Snapshots of the mission{_title(record, episode, label)}", fontsize=12)
        fig.legend(handles=_scene_legend_handles(record, glyph), loc="outside lower center", ncol=4, frameon=False)
    return fig


def plot_paths(record: MissionRecord, episode: int = 0, label: str | None = None) -> Figure:
    """Fig. 4: the paths followed by the ships, with the obstacles, start and end poses."""
    require_matplotlib()
    import matplotlib
    from matplotlib.collections import PolyCollection
    from matplotlib.lines import Line2D

    cfg = record.config
    xlim, ylim = _scene_limits(record, episode, margin=10.0)
    width = 5.6
    height = min(9.0, width * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0]) + 0.9)
    glyph = _glyph_length(max(xlim[1] - xlim[0], ylim[1] - ylim[0]), cfg.vessel.hull_radius, fraction=1.0 / 50.0)
    eta = record.eta[:, episode]
    colors = _vessel_colors(eta.shape[1])
    with matplotlib.rc_context(_STYLE):
        fig = _new_figure((width, height))
        ax = fig.add_subplot()
        _draw_desired_path(ax, record)
        _draw_obstacles(ax, record)
        _draw_current_arrow(ax, cfg.current, anchor=(0.86, 0.93))
        xy = _ne_to_xy(eta[..., :2])
        for i, c in enumerate(colors):
            ax.plot(xy[:, i, 0], xy[:, i, 1], color=c, lw=1.1, zorder=4)
        bary = xy.mean(axis=1)
        ax.plot(bary[:, 0], bary[:, 1], color="k", lw=1.2, zorder=5)
        ax.scatter(xy[0, :, 0], xy[0, :, 1], s=28, facecolors="white", edgecolors=colors, lw=1.4, zorder=6)
        ax.add_collection(
            PolyCollection(list(hull_polygons(eta[-1], glyph)), facecolors=colors, edgecolors="k", linewidths=0.6, zorder=7)
        )
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_title(f"Fig. 4 — Paths followed by the ships{_title(record, episode, label)}")
        handles = [
            Line2D([], [], color=colors[0], lw=1.1, label="vessel path"),
            Line2D([], [], color="k", lw=1.2, label="barycenter path"),
            Line2D([], [], marker="o", ms=6, mfc="white", mec=colors[0], ls="none", label="start"),
            Line2D(
                [], [], marker=(3, 0, -90), ms=9, color=colors[0], mec="k", ls="none", label=f"end (t = {record.time[-1]:.0f} s)"
            ),
            Line2D([], [], color=_PATH_COLOR, ls=(0, (5, 4)), label="desired path"),
            Line2D([], [], marker="*", ms=11, color="gold", mec="0.25", ls="none", label="target"),
            Line2D([], [], color=_OBSTACLE_COLOR, lw=3.5, label="obstacle"),
        ]
        ax.legend(handles=handles, loc="lower left", fontsize=7.5)
    return fig


def _error_figure(record: MissionRecord, episode: int, title: str, ylabel: str) -> tuple[Figure, Axes]:
    """An empty task-error axes with the obstacle-active periods and the end of the transfer marked."""
    fig = _new_figure((7.0, 3.3))
    ax = fig.add_subplot()
    t_steps = record.time[:-1]
    active = np.any(record.obstacle_active[:, episode] > 0, axis=-1)
    ax.fill_between(
        t_steps,
        0.0,
        1.0,
        where=active,
        step="post",
        transform=ax.get_xaxis_transform(),
        color=_ACTIVE_COLOR,
        alpha=0.18,
        lw=0,
        label="obstacle avoidance active",
    )
    t_transfer = record.config.path.duration
    if t_transfer < record.time[-1]:
        ax.axvline(t_transfer, color="0.4", ls=":", lw=1.0, label=f"end of transfer ({t_transfer:g} s)")
    ax.set_xlim(record.time[0], record.time[-1])
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title}{_title(record, episode, None)}")
    return fig, ax


def plot_obstacle_error(record: MissionRecord, episode: int = 0) -> Figure:
    """Fig. 5: obstacle-avoidance task error per vessel (d - sigma_o of its most violated active task), m."""
    require_matplotlib()
    import matplotlib

    error = record.obstacle_error[:, episode]
    with matplotlib.rc_context(_STYLE):
        fig, ax = _error_figure(record, episode, "Fig. 5 — Obstacle-avoidance task error", "obstacle task error (m)")
        for i, c in enumerate(_vessel_colors(error.shape[1])):
            ax.plot(record.time[:-1], error[:, i], color=c, lw=1.0, label=f"vessel {i + 1}")
        ax.set_ylim(bottom=0.0)
        fig.legend(loc="outside right upper", fontsize=7.5)
    return fig


def plot_barycenter_error(record: MissionRecord, episode: int = 0) -> Figure:
    """Fig. 6: barycenter task error |sigma_b,d - p_b| over time, m."""
    require_matplotlib()
    import matplotlib

    with matplotlib.rc_context(_STYLE):
        fig, ax = _error_figure(record, episode, "Fig. 6 — Barycenter task error", "barycenter error (m)")
        ax.plot(record.time, record.barycenter_error[:, episode], color="k", lw=1.2, label=r"$\|\sigma_{b,d} - p_b\|$")
        ax.set_ylim(bottom=0.0)
        ax.legend(loc="upper right")
    return fig


def plot_formation_error(record: MissionRecord, episode: int = 0) -> Figure:
    """Fig. 7: formation task error (RMS distance of the vessels from their slots) over time, m."""
    require_matplotlib()
    import matplotlib

    with matplotlib.rc_context(_STYLE):
        fig, ax = _error_figure(record, episode, "Fig. 7 — Formation task error", "formation error, RMS (m)")
        ax.plot(record.time, record.formation_error[:, episode], color="k", lw=1.2, label="RMS slot distance")
        ax.set_ylim(bottom=0.0)
        ax.legend(loc="upper right")
    return fig


def animate_mission(
    record: MissionRecord,
    path: str | Path,
    episode: int = 0,
    frames: int = 150,
    fps: int = 12,
    dpi: int = 72,
    label: str | None = None,
) -> Path:
    """Write a GIF of the whole mission (whole mission area, ``frames`` frames evenly over time).

    The static background (axes, ticks, obstacles, path) is rendered once and the moving
    artists are blitted over it for each frame: re-rendering the whole figure per frame,
    as :class:`matplotlib.animation.PillowWriter` does, spent two thirds of its time
    redrawing tick labels. Frames are written with pillow.

    Args:
        record: the mission.
        path: output file (.gif).
        episode: index into the record's batch.
        frames: number of frames (at most one per recorded step).
        fps: frames per second of the GIF.
        dpi: resolution; the figure is about 5 x 7 inches.
        label: scenario name for the title.
    """
    matplotlib = require_matplotlib()
    try:
        from PIL import Image
    except ImportError as exc:
        raise PlotDependencyError(f"the animation needs pillow; install it with: {PLOT_EXTRA_HINT}") from exc
    path = Path(path)
    cfg = record.config
    xlim, ylim = _scene_limits(record, episode, margin=cfg.guidance.safe_distance + 5.0)
    width = 5.2
    height = min(8.0, width * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0]) * 0.83 / 0.86)
    steps = np.unique(np.linspace(0, len(record.time) - 1, max(2, frames)).round().astype(int))
    with matplotlib.rc_context(_STYLE):
        fig = _new_figure((width, height), layout=None)
        fig.set_dpi(dpi)
        fig.subplots_adjust(left=0.14, right=0.97, bottom=0.08, top=0.94)
        ax = fig.add_subplot()
        scene = _MissionScene(
            ax, record, episode, _glyph_length(max(xlim[1] - xlim[0], ylim[1] - ylim[0]), cfg.vessel.hull_radius)
        )
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_title(f"NSB formation mission{_title(record, episode, label)}")
        dynamic = sorted(scene.dynamic_artists, key=lambda a: a.get_zorder())
        for artist in dynamic:
            artist.set_animated(True)  # left out of the background render
        canvas = fig.canvas
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)
        images = []
        for k in steps:
            scene.update(int(k))
            canvas.restore_region(background)
            for artist in dynamic:
                ax.draw_artist(artist)
            images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return path


@dataclass(frozen=True)
class RenderedFile:
    """A file written by :func:`save_paper_figures` and the wall time it took, s."""

    path: Path
    seconds: float


def save_paper_figures(
    record: MissionRecord,
    out_dir: str | Path,
    episode: int = 0,
    animation: bool = True,
    label: str | None = None,
    dpi: int = 150,
) -> dict[str, RenderedFile]:
    """Write Figs. 3-7 as PNG (and the GIF unless ``animation`` is False) into ``out_dir``.

    Returns the files by key of :data:`FIGURE_FILES`, with the time each took.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    makers = {
        "fig3": lambda: plot_snapshots(record, episode, label=label),
        "fig4": lambda: plot_paths(record, episode, label=label),
        "fig5": lambda: plot_obstacle_error(record, episode),
        "fig6": lambda: plot_barycenter_error(record, episode),
        "fig7": lambda: plot_formation_error(record, episode),
    }
    written: dict[str, RenderedFile] = {}
    for key, make in makers.items():
        start = time.perf_counter()
        path = out / FIGURE_FILES[key]
        make().savefig(path, dpi=dpi, bbox_inches="tight", pad_inches=0.08)
        written[key] = RenderedFile(path, time.perf_counter() - start)
    if animation:
        start = time.perf_counter()
        path = animate_mission(record, out / FIGURE_FILES["animation"], episode, label=label)
        written["animation"] = RenderedFile(path, time.perf_counter() - start)
    return written
