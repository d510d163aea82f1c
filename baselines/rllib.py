"""A trained RLlib PPO module (from ``train/rllib.py``) as a policy of the ``usv_formation_v0`` env.

A run directory of ``train/rllib.py`` holds ``args.json``, ``env_config.json`` (as
:mod:`baselines.ppo`'s run directories) and RLlib checkpoints: ``final/`` and
``checkpoints/iter_NNNNNN/``. The shared module of a checkpoint lies in
``learner_group/learner/rl_module/shared``; :class:`SavedRLlib` loads it with RLlib's
``RLModule.from_checkpoint`` (no Ray cluster is started) and acts deterministically: the
mean of the Gaussian (the first half of the module's action-distribution inputs),
clipped to the action box, as RLlib's env runners compute a deterministic action. The
module sees the observation fields it was trained on (the run's ``--policy-fields``); the
observations are not normalised (the recipe trains on the raw ones). ray and torch are
imported when a module is loaded, not when this module is.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .ppo import ARGS_FILE, ENV_CONFIG_FILE, ModelPolicy, SavedModel

__all__ = ["RLlibPolicy", "SavedRLlib", "module_actions", "resolve_checkpoint"]

MODULE_PATH = Path("learner_group", "learner", "rl_module", "shared")
"""Where a checkpoint of ``train/rllib.py`` keeps its shared module."""


def resolve_checkpoint(path: str | Path) -> tuple[Path, Path]:
    """(the checkpoint directory, the run directory holding ``args.json``) for ``path``.

    ``path`` is a run directory (its ``final/`` checkpoint, or the newest of
    ``checkpoints/`` if the run has not finished) or a checkpoint directory of one.
    FileNotFoundError says what was expected otherwise.
    """
    path = Path(path)
    if (path / MODULE_PATH).is_dir():
        checkpoint = path
    else:
        iterations = sorted((path / "checkpoints").glob("iter_*"), key=lambda p: p.name)
        candidates = [path / "final", *reversed(iterations)]
        checkpoint = next((c for c in candidates if (c / MODULE_PATH).is_dir()), None)
        if checkpoint is None:
            raise FileNotFoundError(
                f"no RLlib checkpoint at {path}: pass a run directory of train/rllib.py or one of its checkpoints "
                f"(a directory holding {MODULE_PATH})"
            )
    for run_dir in (checkpoint, checkpoint.parent, checkpoint.parent.parent):
        if (run_dir / ARGS_FILE).is_file():
            return checkpoint, run_dir
    raise FileNotFoundError(f"no {ARGS_FILE} beside the RLlib checkpoint {checkpoint}: it is not a run of train/rllib.py")


def module_actions(module: Any, observations: np.ndarray) -> np.ndarray:
    """Deterministic actions (..., 2) float32 in [-1, 1] of an RLlib PPO module for observations (..., obs_dim).

    The Gaussian's mean: the first half of ``forward_inference``'s action-distribution inputs.
    """
    import torch
    from ray.rllib.core.columns import Columns

    obs = np.asarray(observations, dtype=np.float32)
    flat = torch.as_tensor(obs.reshape(-1, obs.shape[-1]))
    with torch.no_grad():
        inputs = module.forward_inference({Columns.OBS: flat})[Columns.ACTION_DIST_INPUTS]
    mean = inputs[:, : inputs.shape[-1] // 2].numpy()
    return np.clip(mean, -1.0, 1.0).astype(np.float32).reshape(*obs.shape[:-1], -1)


class SavedRLlib(SavedModel):
    """A loaded RLlib module of ``train/rllib.py`` with the interface of :class:`baselines.ppo.SavedModel`.

    ``obs_dim`` is the env's observation size in the run's settings; the module sees the
    run's ``--policy-fields`` of it.

    Args:
        path: see :func:`resolve_checkpoint`.
    """

    ALGORITHM: ClassVar[str] = "RLlib PPO"

    def __init__(self, path: str | Path, device: str = "cpu") -> None:
        try:
            from ray.rllib.core.rl_module.rl_module import RLModule

            from train.rllib import observation_fields, stored_args
        except ImportError as exc:
            raise ImportError(
                f'loading an RLlib policy needs ray[rllib]: pip install -c constraints.txt -e ".[rllib]" ({exc})'
            ) from exc
        self.model_path, run_dir = resolve_checkpoint(path)
        self.normalize_path = None
        self.normalizer = None
        self.train_args: dict[str, Any] = json.loads((run_dir / ARGS_FILE).read_text())
        self.model = RLModule.from_checkpoint(str(self.model_path.resolve() / MODULE_PATH))  # RLlib needs an absolute path
        self.model.eval()
        self.action_mode = self.train_args.get("action_mode")
        env_file = run_dir / ENV_CONFIG_FILE
        self.env_config = json.loads(env_file.read_text()) if env_file.is_file() else None
        self.obs_dim, self.fields = observation_fields(stored_args(run_dir))

    def normalize(self, observations: np.ndarray) -> np.ndarray:
        """The fields of the observations (K, obs_dim) that the module sees, float32."""
        obs = np.asarray(observations, dtype=np.float32)
        return obs if self.fields is None else obs[..., self.fields]

    def deterministic_actions(self, normalized: np.ndarray) -> np.ndarray:
        return module_actions(self.model, normalized)


class RLlibPolicy(ModelPolicy):
    """A trained RLlib module as a policy (:class:`baselines.ppo.ModelPolicy`), one module shared by every vessel."""

    SAVED: ClassVar[type[SavedModel]] = SavedRLlib
