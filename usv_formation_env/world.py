"""Per-episode world of a batch: current, obstacles, barycenter path and formation shape.

A :class:`World` holds, for each of B episodes, everything that a scenario may vary
between episodes. :meth:`World.from_config` repeats one config B times; procedural
scenarios build one world per episode with a :data:`WorldSampler` and
:meth:`World.stack` them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .config import FleetConfig
from .guidance.tasks import formation_template
from .obstacles import ObstacleField, obstacle_field, stack_fields

__all__ = ["World", "WorldSampler", "episode_world_rng", "sample_worlds"]


def episode_world_rng(seed: int | None) -> np.random.Generator:
    """The generator a world sampler receives for episode seed ``seed``.

    A child stream of the seed (spawn key 1), independent of the stream the initial
    poses are drawn from, so that a sampled world never shifts the initial configuration.
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))


@dataclass(frozen=True)
class World:
    """What the fleet meets in each episode.

    Attributes:
        current: environmental force w in NED, N, shape (B, 2).
        obstacles: environmental obstacles, batch size B.
        path_start, path_goal: barycenter segment ends (north, east), m, shape (B, 2).
        path_duration: transfer time, s, shape (B,).
        template: formation slots in the path frame, m, shape (B, n, 2).
        rotate_formation: the shape is rotation-symmetric (a circle), so the slot
            assignment also optimises its rotation; otherwise it is aligned with the path.
    """

    current: np.ndarray
    obstacles: ObstacleField
    path_start: np.ndarray
    path_goal: np.ndarray
    path_duration: np.ndarray
    template: np.ndarray
    rotate_formation: bool

    @property
    def batch_size(self) -> int:
        return self.current.shape[0]

    @property
    def path_angle(self) -> np.ndarray:
        """Direction of the barycenter path from north, rad, shape (B,)."""
        delta = self.path_goal - self.path_start
        return np.arctan2(delta[:, 1], delta[:, 0])

    @classmethod
    def from_config(cls, config: FleetConfig, batch_size: int = 1) -> World:
        if isinstance(batch_size, bool) or not isinstance(batch_size, int | np.integer) or batch_size < 1:
            raise ValueError(f"batch_size={batch_size!r} is invalid: must be an integer >= 1")
        rep = lambda x: np.repeat(np.asarray(x, dtype=float)[None], batch_size, axis=0)  # noqa: E731
        template = formation_template(config.formation.shape, config.n_vessels, config.formation.size)
        return cls(
            current=rep(config.current),
            obstacles=obstacle_field(config.obstacles, batch_size),
            path_start=rep(config.path.start),
            path_goal=rep(config.path.goal),
            path_duration=rep(config.path.duration),
            template=rep(template),
            rotate_formation=config.formation.shape == "circle",
        )

    @classmethod
    def stack(cls, worlds: Sequence[World]) -> World:
        """Concatenate worlds along the batch axis (all with the same fleet size)."""
        if len({w.template.shape[1] for w in worlds}) != 1:
            raise ValueError("worlds to stack must have the same number of vessels")
        if len({w.rotate_formation for w in worlds}) != 1:
            raise ValueError("worlds to stack must agree on rotate_formation")
        cat = lambda name: np.concatenate([getattr(w, name) for w in worlds])  # noqa: E731
        return cls(
            current=cat("current"),
            obstacles=stack_fields([w.obstacles for w in worlds]),
            path_start=cat("path_start"),
            path_goal=cat("path_goal"),
            path_duration=cat("path_duration"),
            template=cat("template"),
            rotate_formation=worlds[0].rotate_formation,
        )

    def replace_episodes(self, episodes: Sequence[int], worlds: Sequence[World]) -> World:
        """This batch with episode ``episodes[k]`` replaced by ``worlds[k]`` (a world of batch one).

        The obstacle field is padded to the larger obstacle and segment counts of the two,
        so it never shrinks (padding slots are invalid and infinitely far away).
        """
        if len(episodes) != len(worlds):
            raise ValueError(f"got {len(worlds)} worlds for {len(episodes)} episodes")
        both = World.stack([self, *worlds])
        take = np.arange(self.batch_size)
        take[np.asarray(episodes, dtype=np.int64)] = self.batch_size + np.arange(len(worlds))
        obstacles = both.obstacles
        return World(
            current=both.current[take],
            obstacles=ObstacleField(
                segments=obstacles.segments[take], valid=obstacles.valid[take], orientation=obstacles.orientation[take]
            ),
            path_start=both.path_start[take],
            path_goal=both.path_goal[take],
            path_duration=both.path_duration[take],
            template=both.template[take],
            rotate_formation=both.rotate_formation,
        )


WorldSampler = Callable[[FleetConfig, np.random.Generator], World]
"""``f(config, rng) -> World``: draws one episode's world (batch of one) from ``rng``.

``rng`` is :func:`episode_world_rng` of the episode seed; a sampler draws from it only.
A config carries its sampler in :attr:`FleetConfig.world_sampler
<usv_formation_env.config.FleetConfig>`, and every env built from that config calls it
at each reset (:mod:`usv_formation_env.procedural` holds the registered ones).
"""


def sample_worlds(sampler: WorldSampler, config: FleetConfig, seeds: Sequence[int | None]) -> list[World]:
    """One world per episode seed, each drawn by ``sampler`` from :func:`episode_world_rng` of its seed.

    Every path that runs a procedural scenario (the environments and
    :func:`~usv_formation_env.rollout.run_mission`) draws its worlds here, so that the
    same seed meets the same world everywhere.
    """
    worlds = []
    for seed in seeds:
        world = sampler(config, episode_world_rng(seed))
        if not isinstance(world, World) or world.batch_size != 1:
            raise TypeError(f"world_sampler must return a World of batch size 1, got {world!r}")
        worlds.append(world)
    return worlds
