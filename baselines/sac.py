"""A trained stable-baselines3 SAC model (from ``train/sac.py``) as a policy of the ``usv_formation_v0`` env.

The run directory is laid out as ``train/ppo.py``'s (:mod:`baselines.ppo`). The
deterministic action is SB3's ``predict(deterministic=True)``: the squashed Gaussian's
mean, ``tanh(mu)``, mapped onto the action box (which is [-1, 1], so that the map is the
identity up to rounding), as the recipe's periodic evaluation computes it.
"""

from __future__ import annotations

from typing import ClassVar

from .ppo import ModelPolicy, SavedModel

__all__ = ["SACPolicy", "SavedSAC"]


class SavedSAC(SavedModel):
    """A loaded SAC model with its normalisation (:class:`baselines.ppo.SavedModel`)."""

    ALGORITHM: ClassVar[str] = "SAC"


class SACPolicy(ModelPolicy):
    """A trained SAC model as a policy (:class:`baselines.ppo.ModelPolicy`), one network shared by every vessel."""

    SAVED: ClassVar[type[SavedModel]] = SavedSAC
