"""PPO from scratch (velocity mode, parameter sharing): ``train/ppo.py`` with the defaults that learn.

The same script, arguments, run directory and outputs as :mod:`train.ppo` (``--help``
lists them), only other defaults: the from-scratch recipe found by measurement on the
open-water proxy (docs/training.md, "PPO from scratch: what we tried"). ``train.ppo``
keeps the residual recipe's defaults, so the shipped residual models stay reproducible.

What differs from ``python -m train.ppo --action-mode velocity``:

- ``--set env.action_frame=heading``: the velocity action in the vessel's heading frame,
  the observations' frame, so that steering towards the slot is linear in the
  observation (``EnvConfig.action_frame``); a ``--set`` given adds to it.
- ``--action-repeat 5``: each decision is held for 5 guidance steps (0.5 s) in training,
  so exploration lasts long enough for the vessel to respond and the horizon counts 200
  decisions per 100 s instead of 1,000; ``--gamma 0.97`` is per decision (a 16 s horizon).
  The budget (``--total-timesteps``) and the logs count decisions; the evaluations act
  every guidance step.
- ``--vessel-distance 0.1``: each vessel also pays 0.1 per metre of its own distance to
  its target per guidance step, a local reward for credit assignment, and ``--shaping 1``
  adds the potential-based progress towards it (``train/shaping.py``); both are for
  training only: every evaluation scores the team reward alone.
- ``--learning-rate 1e-3 --clip-range 0.2``, 10 epochs of minibatches of 2,048: with the
  residual recipe's 3e-4 / 0.1 the policy moved by a KL of 0.001 per update and learnt
  nothing visible in 2 M guidance steps.

Up the ladder, ``--curriculum`` trains one model through the rungs in order (the
normalisation statistics carried over): from scratch, ``transit`` is learnt far faster after
``open_water`` than on its own (docs/training.md).

Usage::

    python -m train.ppo_scratch --scenario open_water --total-timesteps 2000000
    python -m train.ppo_scratch --curriculum open_water:1500000 transit --total-timesteps 4000000
    usv-formation evaluate --policy nsb --policy ppo:runs/open_water__velocity__seed0 --scenario open_water \\
        --set env.action_frame=heading
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from train import ppo

SCRATCH_DEFAULTS = {
    "action_mode": "velocity",
    "set": ("env.action_frame=heading",),
    "action_repeat": 5,
    "vessel_distance": 0.1,
    "shaping": 1.0,
    "gamma": 0.97,
    "gae_lambda": 0.95,
    "learning_rate": 1e-3,
    "clip_range": 0.2,
    "n_steps": 32,
    "batch_size": 2048,
    "n_epochs": 10,
    "num_envs": 32,
    "net_arch": (128, 128),
    "log_std_init": -1.0,
    "policy_fields": ("all",),
    "eval_freq": 200_000,
    "checkpoint_freq": 1_000_000,
}
"""The recipe's defaults (fields of :class:`train.ppo.Args`)."""


def main(argv: Sequence[str] | None = None) -> int:
    """``train.ppo``'s main with :data:`SCRATCH_DEFAULTS`."""
    return ppo.main(argv, SCRATCH_DEFAULTS, prog="python -m train.ppo_scratch")


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
