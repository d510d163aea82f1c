"""A trained stable-baselines3 model of a ``train/`` recipe as a policy of the ``usv_formation_v0`` env.

A run directory of ``train/ppo.py`` (or of a recipe on its machinery: ``train/sac.py``,
``train/ppo_centralized.py``; or a shipped copy of one) holds

- ``final_model.zip``: the SB3 model (PPO or SAC; one policy shared by every vessel, or
  one for the whole fleet);
- ``final_vecnormalize.pkl``: the SB3 ``VecNormalize`` statistics the model was
  trained with (absent when the run did not normalise observations);
- ``args.json``: the training arguments (action mode, scenario, ...);
- ``env_config.json``: the ``EnvConfig`` of the training episodes (runs of earlier
  versions lack it), so that a policy refuses an env whose action frame, action units or
  observation sizes differ from those it was trained with.

:class:`SavedModel` (of any algorithm; :class:`SavedPPO` here, ``SavedSAC`` in
:mod:`baselines.sac`) applies the saved observation normalisation and acts
deterministically (the mean action, clipped to the action box), so the same seeds always
give the same episodes; :class:`ModelPolicy` (:class:`PPOPolicy` here) runs one on every
vessel's observation. torch and stable-baselines3 are imported when a model is loaded,
not when this module is.
"""

from __future__ import annotations

import json
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .base import Policy

__all__ = [
    "ENV_CONFIG_FILE",
    "MATCHED_ENV_FIELDS",
    "MODEL_FILE",
    "NORMALIZE_FILE",
    "ModelPolicy",
    "PPOPolicy",
    "SavedModel",
    "SavedPPO",
    "resolve_model_path",
]

MODEL_FILE = "final_model.zip"
NORMALIZE_FILE = "final_vecnormalize.pkl"
ARGS_FILE = "args.json"
ENV_CONFIG_FILE = "env_config.json"
MATCHED_ENV_FIELDS = ("action_frame", "velocity_scale", "residual_scale", "k_nearest_vessels", "k_nearest_obstacles")
"""``EnvConfig`` fields that must be the same in training and evaluation: they give the actions and observations their meaning."""


def resolve_model_path(path: str | Path, algorithm: str = "PPO") -> tuple[Path, Path | None, dict[str, Any]]:
    """The model zip, its normalisation file (or None) and its training arguments for ``path``.

    ``path`` is a run directory (its ``final_model.zip`` is used) or a model ``.zip``; a
    checkpoint ``ckpt_<steps>_steps.zip`` pairs with ``vecnormalize_<steps>_steps.pkl``
    beside it, any other zip with ``final_vecnormalize.pkl`` beside it. ``algorithm``
    names the model in the error when there is none.
    """
    path = Path(path)
    if path.is_dir():
        model = path / MODEL_FILE
    elif path.suffix == ".zip":
        model = path
    else:
        model = path.with_suffix(".zip")
    if not model.is_file():
        raise FileNotFoundError(f"no {algorithm} model at {model}: pass a run directory of a train/ recipe or a model .zip")
    stem = model.stem
    if stem.startswith("ckpt_"):
        normalize = model.with_name("ckpt_vecnormalize_" + stem.removeprefix("ckpt_") + ".pkl")
    else:
        normalize = model.with_name(NORMALIZE_FILE)
    args: dict[str, Any] = {}
    for candidate in (model.parent / ARGS_FILE, model.parent.parent / ARGS_FILE):
        if candidate.is_file():
            args = json.loads(candidate.read_text())
            break
    return model, normalize if normalize.is_file() else None, args


class SavedModel:
    """A loaded SB3 model with its normalisation: ``act(observations) -> actions`` on arrays.

    ``ALGORITHM`` is the stable-baselines3 class that loads it; deterministic actions are
    those of SB3's ``predict(deterministic=True)``, clipped to the action box.

    Args:
        path: see :func:`resolve_model_path`.
        device: torch device for inference (default "cpu").
    """

    ALGORITHM: ClassVar[str] = "PPO"

    def __init__(self, path: str | Path, device: str = "cpu") -> None:
        try:
            import stable_baselines3
        except ImportError as exc:
            raise ImportError(
                f"loading a {self.ALGORITHM} policy needs torch and stable-baselines3: "
                'pip install -c constraints.txt -e ".[train]"'
            ) from exc
        self.model_path, self.normalize_path, self.train_args = resolve_model_path(path, self.ALGORITHM)
        self.model = getattr(stable_baselines3, self.ALGORITHM).load(self.model_path, device=device)
        self.normalizer = None
        if self.normalize_path is not None:
            with open(self.normalize_path, "rb") as f:
                self.normalizer = pickle.load(f)  # SB3 VecNormalize without its venv
        self.action_mode: str | None = self.train_args.get("action_mode")
        env_file = self.model_path.parent / ENV_CONFIG_FILE
        if not env_file.is_file():
            env_file = self.model_path.parent.parent / ENV_CONFIG_FILE
        self.env_config: dict[str, Any] | None = json.loads(env_file.read_text()) if env_file.is_file() else None
        self.obs_dim = int(self.model.observation_space.shape[0])

    def normalize(self, observations: np.ndarray) -> np.ndarray:
        """The observations as the network saw them in training (float32)."""
        obs = np.asarray(observations, dtype=np.float32)
        if self.normalizer is None or not self.normalizer.norm_obs:
            return obs
        return self.normalizer.normalize_obs(obs).astype(np.float32)

    def deterministic_actions(self, normalized: np.ndarray) -> np.ndarray:
        """The model's deterministic actions (K, action_dim) of normalised observations (K, obs_dim), unclipped."""
        return self.model.predict(normalized, deterministic=True)[0]

    def act(self, observations: np.ndarray) -> np.ndarray:
        """Deterministic actions, float32 in [-1, 1], shape (..., action_dim), of observations (..., obs_dim)."""
        obs = np.asarray(observations, dtype=np.float32)
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"observations have {obs.shape[-1]} fields, the model was trained on {self.obs_dim} "
                f"(action mode {self.action_mode!r}): evaluate it in the env settings it was trained in"
            )
        flat = self.normalize(obs.reshape(-1, self.obs_dim))
        actions = np.clip(np.asarray(self.deterministic_actions(flat), dtype=np.float32), -1.0, 1.0)
        return actions.reshape(*obs.shape[:-1], -1)


class SavedPPO(SavedModel):
    """A loaded PPO model (:class:`SavedModel`); its deterministic action is the Gaussian's mean."""

    ALGORITHM: ClassVar[str] = "PPO"

    def deterministic_actions(self, normalized: np.ndarray) -> np.ndarray:
        import torch

        # the Gaussian's mean, computed as SB3's predict(deterministic=True) does, without its per-call overhead
        policy = self.model.policy
        with torch.no_grad():
            features = policy.extract_features(torch.as_tensor(normalized), policy.pi_features_extractor)
            mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
        return mean.numpy()


class ModelPolicy(Policy):
    """A trained model as a policy: ``policy(observations) -> {agent: action}``.

    Every vessel runs the same network on its own observation (parameter sharing, as in
    training). The env must be in the action mode the model was trained in, with the
    :data:`MATCHED_ENV_FIELDS` of its training episodes. ``SAVED`` is the class that loads
    the model.

    Args:
        env: a ``usv_formation_v0`` env or a wrapper of one.
        path: a run directory of a ``train/`` recipe or a model zip (see :func:`resolve_model_path`),
            or an already loaded model of the ``SAVED`` class.
    """

    SAVED: ClassVar[type[SavedModel]] = SavedModel

    def __init__(self, env: Any, path: str | Path | SavedModel) -> None:
        super().__init__(env)
        self.saved = path if isinstance(path, SavedModel) else self.SAVED(path)
        name = f"the {self.saved.ALGORITHM} model at {self.saved.model_path}"
        mode = self.saved.action_mode
        if mode is not None and mode != self.env.action_mode:
            raise ValueError(
                f"{name} was trained in action mode {mode!r}, "
                f"the env is in {self.env.action_mode!r}: create the env with action_mode={mode!r}"
            )
        trained = self.saved.env_config or {}
        for field in MATCHED_ENV_FIELDS:
            if field in trained and trained[field] != getattr(self.env.config.env, field):
                raise ValueError(
                    f"{name} was trained with EnvConfig.{field}={trained[field]!r}, "
                    f"the env has {getattr(self.env.config.env, field)!r}: evaluate it with --set env.{field}={trained[field]}"
                )

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = self._check_observations(observations)
        actions = self.saved.act(np.stack([observations[a] for a in agents]))
        return {a: actions[k] for k, a in enumerate(agents)}

    def act_batch(self, env: Any, observations: np.ndarray) -> np.ndarray:
        """The model's actions (B, n, 2) in every episode of the batched env ``env`` (see :mod:`baselines.base`).

        One forward pass per episode over the observations of its live vessels, the rows
        :meth:`__call__` passes in that episode's state (a lost vessel's action is 0, which
        the env ignores). Not one pass over all B * n rows: torch's float32 matrix products
        round differently for a different number of rows (by one unit in the last place of
        an action, measured), and a mission amplifies that into another episode, so only
        passes of the same rows give the one-at-a-time path's episodes exactly.
        """
        obs = self._check_batch(env, observations)
        alive = env.alive()
        actions = np.zeros((*obs.shape[:2], 2), dtype=np.float32)
        for b in range(len(obs)):
            actions[b, alive[b]] = self.saved.act(obs[b, alive[b]])
        return actions


class PPOPolicy(ModelPolicy):
    """A trained PPO model as a policy (:class:`ModelPolicy`), one network shared by every vessel."""

    SAVED: ClassVar[type[SavedModel]] = SavedPPO
