"""PPO from scratch (velocity mode, parameter sharing): ``train/ppo.py`` with the defaults that learn.

The same script, arguments, run directory and outputs as :mod:`train.ppo` (``--help``
lists them), only other defaults: the from-scratch recipe found by measurement on the
open-water proxy (docs/training.md, "PPO from scratch: what we tried"). ``train.ppo``
keeps the residual recipe's defaults, so the shipped residual models stay reproducible.

What differs from ``python -m train.ppo --action-mode velocity``:

- ``--set env.action_frame=heading``: the velocity action in the vessel's heading frame,
  the observations' frame, so that steering towards the slot is linear in the
  observation (``EnvConfig.action_frame``); a ``--set`` given adds to it.
- ``--shaping``: a per-vessel potential-based progress term towards the vessel's own
  target (``train/shaping.py``), for training only; every evaluation scores the team
  reward alone.
- the discount, GAE lambda, network, batch, spread and learning rate of :data:`SCRATCH_DEFAULTS`.

Usage::

    python -m train.ppo_scratch --scenario open_water --total-timesteps 8000000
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
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "net_arch": (128, 128),
    "log_std_init": -1.0,
    "num_envs": 32,
    "batch_size": 8192,
    "learning_rate": 3e-4,
    "shaping": 1.0,
    "policy_fields": ("all",),
    "eval_freq": 1_000_000,
    "checkpoint_freq": 2_000_000,
}
"""The recipe's defaults (fields of :class:`train.ppo.Args`)."""


def main(argv: Sequence[str] | None = None) -> int:
    """``train.ppo``'s main with :data:`SCRATCH_DEFAULTS`."""
    return ppo.main(argv, SCRATCH_DEFAULTS, prog="python -m train.ppo_scratch")


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
