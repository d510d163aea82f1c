"""The wall time a training run spends inside its VecEnv: a thin wrapper that times ``reset`` and ``step``.

:func:`train.ppo.wrap_training_env` puts :class:`EnvTimer` outermost, so its ``seconds``
count everything below it (the batched env, the monitor, the training-only shaping, the
action repeat and the observation normalisation) and nothing of the learner: the
forward passes that choose the actions, the updates, the callbacks (evaluations,
checkpoints) all run outside ``step``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

__all__ = ["EnvTimer"]


class EnvTimer(VecEnvWrapper):
    """``venv`` unchanged, with ``seconds``: the wall time spent in its ``reset``, ``step_async`` and ``step_wait``, s.

    Args:
        venv: the VecEnv to time.
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.seconds = 0.0

    def _timed(self, call: Any, *args: Any) -> Any:
        start = time.perf_counter()
        try:
            return call(*args)
        finally:
            self.seconds += time.perf_counter() - start

    def reset(self) -> VecEnvObs:
        return self._timed(self.venv.reset)

    def step_async(self, actions: np.ndarray) -> None:
        self._timed(self.venv.step_async, actions)

    def step_wait(self) -> VecEnvStepReturn:
        return self._timed(self.venv.step_wait)
