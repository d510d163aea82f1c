"""Behaviour cloning of the slot-tracking rule into the PPO recipe's network: is a good policy reachable?

A sanity check of the from-scratch pipeline, not a training recipe: it builds the same
VecEnv, the same VecNormalize observation statistics and the same SB3 actor as
``train/ppo.py`` (velocity mode, the same ``Args``), drives the training episodes with
:func:`baselines.slot_tracking.slot_tracking_action` plus Gaussian exploration noise,
and fits the actor's mean action to the rule's action (mean squared error, Adam) on
the normalised observations. The run directory then holds ``final_model.zip`` +
``final_vecnormalize.pkl`` + ``args.json`` like a PPO run, so
``usv-formation evaluate --policy ppo:RUN_DIR`` and the periodic evaluation's code score it
through the same action decoding as a PPO model.

Usage::

    python -m train.clone --scenario paper2006 --max-time 100 --set obstacles=[] env.velocity_scale=6.0 \\
        env.action_frame=heading --run-dir runs/clone_open_water
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from train.ppo import (
    Args,
    build_model,
    make_training_env,
    parse_args,
    parse_seeds,
    run_episodes,
    scenario_overrides,
    summarize,
    training_config,
    write_run_files,
)

CLONE_STEPS = 400
"""Vector steps of data collection (each gives num_envs * n_vessels samples)."""
CLONE_EPOCHS = 30
"""Passes of Adam over the collected samples."""
CLONE_NOISE = 0.3
"""Std of the Gaussian noise added to the rule's action while collecting (action units), so that
the data covers the states that a slightly wrong policy visits."""


def clone(args: Args, steps: int = CLONE_STEPS, epochs: int = CLONE_EPOCHS, noise: float = CLONE_NOISE) -> dict:
    """Fit the actor of a new PPO model of ``args`` to the slot-tracking rule; save it in ``args.run_dir``.

    Returns the final training loss and the wall time, s.
    """
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from baselines.slot_tracking import slot_tracking_action

    torch.set_num_threads(args.torch_threads)
    if args.action_mode != "velocity":
        raise ValueError(f"--action-mode={args.action_mode!r}: behaviour cloning of the slot-tracking rule needs velocity")
    start = time.perf_counter()
    raw = make_training_env(args, set(parse_seeds(args.eval_seeds)))
    settings = training_config(args).env
    layout = raw.batch.observation_layout
    venv = VecNormalize(raw, norm_obs=args.norm_obs, norm_reward=False, clip_obs=10.0)
    model = build_model(args, venv)
    rng = np.random.default_rng(args.seed)

    venv.reset()
    observations, targets = [], []
    for _ in range(steps):
        obs = venv.get_original_obs()
        target = slot_tracking_action(obs, layout, settings.velocity_scale, settings.action_frame)
        observations.append(obs.copy())
        targets.append(target)
        explore = np.clip(target + rng.normal(0.0, noise, target.shape), -1.0, 1.0).astype(np.float32)
        venv.step(explore)
    venv.training = False  # freeze the statistics: the network learns on what it will see
    x = torch.as_tensor(venv.normalize_obs(np.concatenate(observations)).astype(np.float32))
    y = torch.as_tensor(np.concatenate(targets))
    policy = model.policy
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    loss = torch.zeros(())
    for _ in range(epochs):
        for batch in torch.randperm(len(x)).split(args.batch_size):
            features = policy.extract_features(x[batch], policy.pi_features_extractor)
            mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
            loss = torch.mean((mean - y[batch]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    run_dir = Path(args.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_run_files(args, run_dir)
    model.save(str(run_dir / "final_model.zip"))
    venv.save(str(run_dir / "final_vecnormalize.pkl"))
    return {"loss": float(loss.detach()), "samples": len(x), "wall_time_s": time.perf_counter() - start}


def main(argv: Sequence[str] | None = None) -> int:
    """Clone, then score the clone and NSB on the first ``--eval-episodes`` of ``--eval-seeds``."""
    from baselines.ppo import SavedPPO

    args = parse_args(argv, {"action_mode": "velocity"}, prog="python -m train.clone")
    result = clone(args)
    saved = SavedPPO(args.run_dir)
    seeds = parse_seeds(args.eval_seeds)[: args.eval_episodes]
    overrides = scenario_overrides(args, evaluation=True)
    for scenario in args.eval_scenarios:
        clone_stats = summarize(run_episodes(saved.act, scenario, "velocity", seeds, overrides, args.set))
        nsb_stats = summarize(run_episodes(None, scenario, "velocity", seeds, overrides, args.set))
        result[scenario] = {"clone": clone_stats, "nsb": nsb_stats}
    (Path(args.run_dir) / "clone.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2), file=sys.stderr)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
