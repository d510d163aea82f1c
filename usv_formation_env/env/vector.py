"""Gymnasium ``VectorEnv`` of the centralised env: B fleets, each one agent, stepped in one batch.

``CentralizedVectorEnv(num_envs=B, **kwargs)`` (or
``gymnasium.make_vec("usv_formation_env/Centralized-v0", num_envs=B,
vectorization_mode="vector_entry_point", **kwargs)``) behaves exactly like
``gymnasium.vector.SyncVectorEnv`` over B copies of
:class:`~usv_formation_env.env.centralized.CentralizedEnv` with
``autoreset_mode=AutoresetMode.SAME_STEP`` (a test holds them equal), but runs the B
episodes as one :class:`~usv_formation_env.batched.BatchedFleetEnv`:

- observation ``Box(float32, (B, n * D))``, action ``Box(-1, 1, (B, 2 n), float32)``
  (the centralised env's, batched), rewards (B,) float64, terminations and
  truncations (B,) bool;
- infos in Gymnasium's vector form: each key of the centralised env's info
  (``reward_terms``, ``cost``, ``metrics``) as an array over the envs with its ``_key``
  mask; an episode that ends is restarted in the same step, its ``final_obs`` and
  ``final_info`` hold the last observation and info, and its row of the other keys the
  new episode's reset info;
- ``reset(seed=s)`` starts env b from seed ``s + b`` (a list gives one seed per env);
  ``options={"eta": poses}`` (B, n, 3) sets the initial poses.

Keyword arguments are those of :func:`usv_formation_env.env.parallel_env` (scenario,
overrides, ``config``, ``action_mode``, ``world_sampler``), with its defaults (scenario
``paper2006``; a ``make_config`` config of a procedural scenario draws the worlds the
scenario name draws); rendering is not supported.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..batched import INT_METRICS, METRICS, batched_env
from ..reward import REWARD_TERMS

__all__ = ["CentralizedVectorEnv"]


def _masked(values: Mapping[str, np.ndarray], names: tuple[str, ...], mask: np.ndarray, cast: Any = None) -> dict:
    out: dict[str, np.ndarray] = {}
    for name in names:
        value = np.asarray(values[name])
        dtype = cast(name) if cast is not None else np.float64
        out[name] = np.where(mask, value, 0).astype(dtype)
        out[f"_{name}"] = mask.copy()
    return out


def _metric_dtype(name: str) -> Any:
    return np.bool_ if name == "success" else np.int64 if name in INT_METRICS else np.float64


def _vector_info(info: Mapping[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """A batched env info (or reset info) in Gymnasium's vector form, rows outside ``mask`` zeroed."""
    return {
        "reward_terms": _masked(info["reward_terms"], REWARD_TERMS, mask),
        "_reward_terms": mask.copy(),
        "cost": np.where(mask, info["cost"], 0.0).astype(np.float64),
        "_cost": mask.copy(),
        "metrics": _masked(info["metrics"], METRICS, mask, _metric_dtype),
        "_metrics": mask.copy(),
    }


def _merge_rows(top: dict[str, Any], other: dict[str, Any], rows: np.ndarray) -> dict[str, Any]:
    """``top`` with the given rows taken from ``other`` (same structure)."""
    out: dict[str, Any] = {}
    for key, value in top.items():
        if isinstance(value, dict):
            out[key] = _merge_rows(value, other[key], rows)
        elif key.startswith("_"):
            out[key] = value
        else:
            out[key] = np.where(rows, other[key], value)
    return out


class CentralizedVectorEnv(VectorEnv):
    """B centralised fleets in one batch (see the module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r}: the vector env does not render; render a CentralizedEnv instead")
        self.batch = batched_env(num_envs=num_envs, autoreset=True, **kwargs)
        self.num_envs = self.batch.num_envs
        self.render_mode = None
        n, layout = self.batch.n_vessels, self.batch.observation_layout
        self.single_observation_space = spaces.Box(
            np.tile(layout.low, n).astype(np.float32), np.tile(layout.high, n).astype(np.float32), dtype=np.float32
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(self.batch.action_dim * n,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._all = np.ones(self.num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        options = {} if options is None else dict(options)
        unknown = sorted(set(options) - {"eta"}, key=str)
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; known options: ['eta']")
        obs = self.batch.reset(seed=seed, eta=options.get("eta"))
        return obs.reshape(self.num_envs, -1), _vector_info(self.batch.reset_infos, self._all)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        arr = np.asarray(actions)
        if arr.shape != self.action_space.shape:
            raise ValueError(
                f"actions have shape {arr.shape}: expected (num_envs, 2 * n_vessels) = {self.action_space.shape}, "
                "each row the vessels' [a0, a1] concatenated in agent order"
            )
        batch = self.batch
        obs, rewards, terminated, truncated, infos = batch.step(arr.reshape(self.num_envs, batch.n_vessels, batch.action_dim))
        vector_info = _vector_info(infos, self._all)
        done = terminated | truncated
        if done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            final = infos["final_observation"].reshape(self.num_envs, -1)
            for b in np.flatnonzero(done):
                final_obs[b] = final[b]
            final_info = _vector_info(infos, done)
            vector_info = _merge_rows(vector_info, _vector_info(batch.reset_infos, self._all), done)
            vector_info = {
                "final_obs": final_obs,
                "_final_obs": done.copy(),
                "final_info": final_info,
                "_final_info": done.copy(),
                **vector_info,
            }
        return obs.reshape(self.num_envs, -1), rewards.copy(), terminated.copy(), truncated.copy(), vector_info

    def close_extras(self, **kwargs: Any) -> None:
        pass
