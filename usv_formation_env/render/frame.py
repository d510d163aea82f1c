"""Live frames of a running simulation, for the environments' ``render()``.

:class:`FrameRenderer` draws one :class:`~usv_formation_env.simulation.FleetState` (batch
of one) onto a matplotlib Agg canvas and returns it as an RGB array: vessels as oriented
hulls (enlarged glyphs, as in :mod:`usv_formation_env.render.plots`), obstacles, the
formation slots around the desired barycenter, the barycenter's path so far and its
target, the current arrow, and the safe-distance circle of every vessel with an active
avoidance task (with a line to each obstacle point it avoids). East is on the x axis and
north on the y axis, metres.

:class:`HumanWindow` shows such frames in a pyplot window ("human" mode). matplotlib is
imported only when one of them is created, with an error naming the ``plot`` extra.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..config import FleetConfig
from ..guidance.nsb import GuidanceOutput
from ..simulation import FleetSimulation, FleetState
from .plots import hull_polygons, require_matplotlib

__all__ = ["FrameRenderer", "HumanWindow"]

_OBSTACLE_COLOR = "0.2"
_PATH_COLOR = "0.55"
_CURRENT_COLOR = "#1f5fa8"
_ACTIVE_COLOR = "#f4a259"


def _xy(points: np.ndarray) -> np.ndarray:
    """(..., 2) [north, east] -> (..., 2) [east, north], the plot's (x, y)."""
    return np.asarray(points)[..., ::-1]


class FrameRenderer:
    """Draws frames of one episode (batch of one) on an off-screen canvas.

    Args:
        config: the mission (colours, safe distance, hull size).
        width, height: frame size, pixels.
    """

    def __init__(self, config: FleetConfig, width: int = 640, height: int = 640) -> None:
        require_matplotlib()
        from matplotlib import colormaps
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.config = config
        self.width, self.height = int(width), int(height)
        self.figure = Figure(figsize=(self.width / 100.0, self.height / 100.0), dpi=100)
        self.canvas = FigureCanvasAgg(self.figure)
        self.ax = self.figure.add_axes((0.1, 0.08, 0.86, 0.86))
        n = config.n_vessels
        cmap = colormaps["tab10"] if n <= 10 else colormaps["turbo"].resampled(n)
        self.colors = [cmap(i) for i in range(n)]
        self._world: Any = None
        self._limits: np.ndarray | None = None

    # ------------------------------------------------------------ scene
    def _build_scene(self, sim: FleetSimulation, state: FleetState) -> None:
        from matplotlib.collections import LineCollection, PolyCollection
        from matplotlib.patches import Circle, Polygon

        ax, world, cfg = self.ax, sim.world, self.config
        ax.cla()
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.grid(True, alpha=0.25, lw=0.6)

        segs = world.obstacles.segments[0][world.obstacles.valid[0]]  # (O, K, 2, 2)
        orient = world.obstacles.orientation[0][world.obstacles.valid[0]]
        points = []
        for obs_segs, o in zip(segs, orient):
            if o != 0.0:
                ax.add_patch(Polygon(_xy(obs_segs[:, 0]), closed=True, fc="0.75", ec=_OBSTACLE_COLOR, lw=2.0, zorder=3))
            elif np.allclose(obs_segs[:, 0], obs_segs[:, 1]):
                points.append(obs_segs[0, 0])
            else:
                ax.add_collection(
                    LineCollection(_xy(obs_segs), colors=_OBSTACLE_COLOR, linewidths=3.5, capstyle="round", zorder=3)
                )
        if points:
            pts = _xy(np.array(points))
            ax.scatter(pts[:, 0], pts[:, 1], s=40, color=_OBSTACLE_COLOR, zorder=3)

        start, goal = _xy(world.path_start[0]), _xy(world.path_goal[0])
        ax.plot([start[0], goal[0]], [start[1], goal[1]], ls=(0, (5, 4)), lw=1.0, color=_PATH_COLOR, zorder=1)
        ax.plot(*goal, marker="*", ms=12, color="gold", mec="0.25", mew=0.8, ls="none", zorder=6)
        self._draw_current_arrow(world.current[0])

        safe = cfg.guidance.safe_distance
        self.safe_circles = [
            Circle((0.0, 0.0), safe, fc=(*c[:3], 0.07), ec=_ACTIVE_COLOR, ls=(0, (3, 2)), lw=1.0, zorder=2, visible=False)
            for c in self.colors
        ]
        for circle in self.safe_circles:
            ax.add_patch(circle)
        self.task_links = LineCollection([], colors=_ACTIVE_COLOR, linewidths=1.0, zorder=2)
        ax.add_collection(self.task_links)
        (self.trail,) = ax.plot([], [], color="k", lw=1.1, zorder=4)
        n = cfg.n_vessels
        self.slots = ax.scatter(np.zeros(n), np.zeros(n), s=34, facecolors="none", edgecolors=self.colors, lw=1.2, zorder=5)
        self.hulls = PolyCollection([], facecolors=self.colors, edgecolors="k", linewidths=0.6, zorder=7)
        ax.add_collection(self.hulls)
        (self.target,) = ax.plot([], [], marker="+", ms=11, mew=1.8, color="k", ls="none", zorder=8)
        self.clock = ax.text(
            0.02,
            0.98,
            "",
            transform=ax.transAxes,
            ha="left",
            va="top",
            fontsize=8.5,
            bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": "0.7", "alpha": 0.9},
            zorder=9,
        )

        pts = [world.path_start[0][None], world.path_goal[0][None], state.positions[0]]
        if len(segs):
            pts.append(segs.reshape(-1, 2))
        xy = _xy(np.concatenate(pts))
        margin = cfg.formation.size * 0.5 + safe
        self._limits = np.array([xy.min(axis=0) - margin, xy.max(axis=0) + margin])
        span = float(np.max(self._limits[1] - self._limits[0]))
        self.glyph_length = max(2.0 * cfg.vessel.hull_radius, span / 30.0)
        self._apply_limits()
        self._world = world

    def _apply_limits(self) -> None:
        """Show the limits, widened to the axes' pixel aspect so that 1 m is as long on both axes."""
        (x0, y0), (x1, y1) = self._limits
        cx, cy, dx, dy = 0.5 * (x0 + x1), 0.5 * (y0 + y1), x1 - x0, y1 - y0
        pos = self.ax.get_position()
        ratio = (pos.height * self.height) / (pos.width * self.width)
        if dy < dx * ratio:
            dy = dx * ratio
        else:
            dx = dy / ratio
        self.ax.set_xlim(cx - 0.5 * dx, cx + 0.5 * dx)
        self.ax.set_ylim(cy - 0.5 * dy, cy + 0.5 * dy)

    def _draw_current_arrow(self, current: np.ndarray) -> None:
        magnitude = float(np.hypot(*current))
        if magnitude == 0.0:
            return
        anchor = np.array([0.88, 0.9])
        half = 0.06 * _xy(current) / magnitude
        self.ax.annotate(
            "",
            xy=tuple(anchor + half),
            xytext=tuple(anchor - half),
            xycoords="axes fraction",
            arrowprops={"arrowstyle": "-|>,head_length=0.6,head_width=0.35", "lw": 2.2, "color": _CURRENT_COLOR},
            zorder=8,
        )
        self.ax.text(
            anchor[0],
            anchor[1] - 0.08,
            f"w = {magnitude:.1f} N",
            transform=self.ax.transAxes,
            ha="center",
            va="top",
            fontsize=8,
            color=_CURRENT_COLOR,
        )

    # ------------------------------------------------------------ frame
    def draw(
        self,
        sim: FleetSimulation,
        state: FleetState,
        guidance: GuidanceOutput,
        barycenter_trail: np.ndarray,
        seed: int | None = None,
    ) -> np.ndarray:
        """The frame of ``state`` (batch of one), uint8 (height, width, 3).

        Args:
            sim: the simulation (its world is drawn; a new world rebuilds the scene).
            state: fleet state, batch of one.
            guidance: NSB guidance of the state (for its active avoidance tasks).
            barycenter_trail: barycenter positions so far, (T, 2), m.
            seed: the episode seed, shown in the corner.
        """
        if sim.world is not self._world:
            self._build_scene(sim, state)
        eta = state.eta[0]
        pos_xy = _xy(eta[:, :2])
        lo, hi = pos_xy.min(axis=0) - 5.0, pos_xy.max(axis=0) + 5.0
        if np.any(lo < self._limits[0]) or np.any(hi > self._limits[1]):
            self._limits = np.array([np.minimum(lo, self._limits[0]), np.maximum(hi, self._limits[1])])
            self._apply_limits()

        sigma_bd, _ = sim.barycenter_reference(state.time)
        tasks = guidance.obstacle_tasks
        active = tasks.active[0]  # (n, K)
        links = []
        for i, circle in enumerate(self.safe_circles):
            on = bool(active[i].any())
            circle.set_visible(on)
            circle.set_center(tuple(pos_xy[i]))
            links.extend(np.stack([pos_xy[i], _xy(p)]) for p in tasks.point[0, i][active[i]])
        self.task_links.set_segments(links)
        trail = _xy(np.asarray(barycenter_trail).reshape(-1, 2))
        self.trail.set_data(trail[:, 0], trail[:, 1])
        self.slots.set_offsets(_xy(sigma_bd[0] + state.offsets[0]))
        self.hulls.set_verts(list(hull_polygons(eta, self.glyph_length)))
        target = _xy(sigma_bd[0])
        self.target.set_data([target[0]], [target[1]])
        label = f"t = {state.time[0]:.1f} s"
        if seed is not None:
            label += f"   seed {seed}"
        self.clock.set_text(label + f"\nactive avoidance tasks: {int(active.sum())}")
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def _interactive_backend() -> tuple[bool, str]:
    import matplotlib

    backend = matplotlib.get_backend()
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        interactive = backend_registry.list_builtin(BackendFilter.INTERACTIVE)
    except ImportError:  # matplotlib < 3.9
        from matplotlib import rcsetup

        interactive = rcsetup.interactive_bk
    return backend.lower() in {b.lower() for b in interactive}, backend


class HumanWindow:
    """A pyplot window showing frames at ``fps``; without an interactive backend it warns once and shows nothing."""

    def __init__(self, title: str, fps: int) -> None:
        require_matplotlib()
        self.fps = fps
        self._figure: Any = None
        self._image: Any = None
        ok, backend = _interactive_backend()
        self.interactive = ok
        if not ok:
            warnings.warn(
                f"render_mode='human' needs an interactive matplotlib backend, the current one is {backend!r}: "
                "frames are drawn but not displayed (use render_mode='rgb_array' on a headless machine)",
                stacklevel=3,
            )
            return
        import matplotlib.pyplot as plt

        self._figure = plt.figure(title)
        ax = self._figure.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_axis_off()
        self._ax = ax

    def show(self, frame: np.ndarray) -> None:
        if not self.interactive:
            return
        import matplotlib.pyplot as plt

        if self._image is None:
            self._image = self._ax.imshow(frame)
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None
