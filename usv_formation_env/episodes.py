"""The episode runner and the per-episode summary metrics of the ``usv_formation_v0`` envs.

Every loop of the project that steps an env with a policy goes through :func:`drive`:

- :func:`run_episode`: one episode of the PettingZoo env, ``policy(observations) ->
  {agent: action}`` (``usv-formation evaluate``);
- :func:`run_batch`: one episode per seed, stepped as one batch of the batched env,
  ``policy(observations (B, n, obs_dim)) -> actions (B, n, 2)`` (the training
  evaluations of ``train/ppo.py``);
- :func:`drive` itself: a fixed number of steps, finished episodes restarted (the
  throughput benchmark times it).

Every episode is summarised by :func:`summarize_episode`, from the env's
``infos["metrics"]`` only (never from the policy), so that every policy is scored by the
same numbers. :func:`usv_formation_env.rollout.summarize` summarises the recorded NSB
missions with the same final window and :func:`error_means`.

Summary metrics of one episode
------------------------------
:data:`METRICS` are the columns of ``usv-formation evaluate``, defined in the table of
:mod:`usv_formation_env.evaluation`; their ``final_*`` errors average over the final
window, the last :data:`FINAL_WINDOW_S` of the episode counted in steps
(:func:`final_window`). :data:`LAST_STEP_METRICS` beside them: ``last_formation_error_m``
and ``last_barycenter_error_m``, the errors after the episode's last step, m (what the
env's ``success`` compares with its thresholds).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "FINAL_WINDOW_S",
    "LAST_STEP_METRICS",
    "METRICS",
    "drive",
    "error_means",
    "final_window",
    "run_batch",
    "run_episode",
    "summarize_episode",
]

FINAL_WINDOW_S = 10.0
"""The ``final_*`` metrics average over the last this many seconds of an episode, s."""

METRICS = (
    "return",
    "formation_error_m",
    "final_formation_error_m",
    "barycenter_error_m",
    "final_barycenter_error_m",
    "min_clearance_m",
    "clearance_violations",
    "collisions",
    "success",
    "control_effort",
)
"""Per-episode summary metrics, in table order (see the module docstring)."""

LAST_STEP_METRICS = ("last_formation_error_m", "last_barycenter_error_m")
"""The errors after the last step of an episode, m (see the module docstring)."""

StepOutput = tuple[Any, ...]
"""What ``env.step`` returns, observations first: for the ``usv_formation_v0`` envs
observations, rewards, terminated, truncated, infos."""
OnStep = Callable[[int, StepOutput], "bool | None"]
"""``on_step(steps, output)``: called after every step with the steps taken so far in the
call and that step's output; a true return value stops the loop."""


# ------------------------------------------------------------------------------------ metrics
def final_window(num_steps: int, guidance_dt: float) -> slice:
    """The steps of the final window among ``num_steps`` per-step values (after each step).

    The last ``round(FINAL_WINDOW_S / guidance_dt)`` steps (at least one), all of them in
    a shorter episode. Counted in steps, not compared in float times, so that the edge
    does not depend on rounding of the accumulated mission time.
    """
    length = max(1, round(FINAL_WINDOW_S / guidance_dt))
    return slice(max(0, num_steps - length), num_steps)


def error_means(formation_error: np.ndarray, barycenter_error: np.ndarray, guidance_dt: float) -> dict[str, float]:
    """Episode means and final-window means of the per-step errors, m.

    Args:
        formation_error, barycenter_error: the errors after each step of one episode, m, (T,).
        guidance_dt: guidance step, s.

    Returns:
        ``formation_error_m``, ``final_formation_error_m``, ``barycenter_error_m`` and
        ``final_barycenter_error_m``.
    """
    out = {}
    for name, values in (("formation_error_m", formation_error), ("barycenter_error_m", barycenter_error)):
        values = np.asarray(values, dtype=float)
        if values.ndim != 1 or values.size == 0:
            raise ValueError(f"{name} must hold the errors of at least one step, shape (T,), got shape {values.shape}")
        out[name] = float(values.mean())
        out[f"final_{name}"] = float(values[final_window(values.size, guidance_dt)].mean())
    return out


def summarize_episode(
    formation_error: np.ndarray, barycenter_error: np.ndarray, last: Mapping[str, Any], guidance_dt: float
) -> dict[str, float]:
    """The :data:`METRICS` and :data:`LAST_STEP_METRICS` of one episode (see the module docstring).

    Args:
        formation_error, barycenter_error: ``infos["metrics"]`` errors after each step, m, (T,).
        last: ``infos["metrics"]`` of the episode's last step (one episode's scalars).
        guidance_dt: guidance step, s.
    """
    means = error_means(formation_error, barycenter_error, guidance_dt)
    return {
        "return": float(last["return"]),
        "formation_error_m": means["formation_error_m"],
        "final_formation_error_m": means["final_formation_error_m"],
        "barycenter_error_m": means["barycenter_error_m"],
        "final_barycenter_error_m": means["final_barycenter_error_m"],
        "min_clearance_m": float(last["episode_min_clearance_m"]),
        "clearance_violations": float(last["clearance_violations"]),
        "collisions": float(last["collisions"]),
        "success": float(bool(last["success"])),
        "control_effort": float(last["mean_control_effort"]),
        "last_formation_error_m": float(last["formation_error_m"]),
        "last_barycenter_error_m": float(last["barycenter_error_m"]),
    }


class _EpisodeLog:
    """The per-step errors of a batch of B episodes, up to the end of each one's first episode."""

    def __init__(self, batch_size: int) -> None:
        self._formation: list[np.ndarray] = []
        self._barycenter: list[np.ndarray] = []
        self._end = np.full(batch_size, -1)
        self._last: list[dict[str, Any] | None] = [None] * batch_size

    @property
    def complete(self) -> bool:
        """Every episode of the batch has ended."""
        return bool(np.all(self._end >= 0))

    def add(self, metrics: Mapping[str, Any], done: np.ndarray) -> bool:
        """Log one step's ``infos["metrics"]`` (each (B,), or scalars when B = 1); True once complete."""
        self._formation.append(np.atleast_1d(metrics["formation_error_m"]))
        self._barycenter.append(np.atleast_1d(metrics["barycenter_error_m"]))
        if not done.any():
            return False
        for b in np.flatnonzero(done & (self._end < 0)):
            self._end[b] = len(self._formation)
            self._last[b] = {name: np.atleast_1d(value)[b] for name, value in metrics.items()}
        return self.complete

    def summaries(self, guidance_dt: float) -> list[dict[str, float]]:
        """:func:`summarize_episode` of every episode, in batch order."""
        formation, barycenter = np.stack(self._formation), np.stack(self._barycenter)  # (T, B)
        return [
            summarize_episode(formation[:end, b], barycenter[:end, b], last, guidance_dt)
            for b, (end, last) in enumerate(zip(self._end, self._last))
        ]


# ------------------------------------------------------------------------------------ loops
def drive(
    env: Any, policy: Callable[[Any], Any], steps: int, observations: Any, *, on_step: OnStep | None = None
) -> tuple[Any, int]:
    """Step ``env`` with ``policy`` for ``steps`` steps, restarting finished episodes.

    The one stepping loop of the project. A PettingZoo env (it has ``agents``) whose
    episode is over is reset (without a seed: the next episode seed) before the next
    step; a batched env restarts its finished episodes itself (``autoreset``). Nothing
    is recorded: timing this call times the env and the policy only.

    Args:
        env: a ``usv_formation_v0`` PettingZoo env (:func:`usv_formation_env.parallel_env`)
            or a batched env (:func:`usv_formation_env.batched_env`), already reset; any
            other env that restarts its episodes itself and whose ``step`` returns the
            observations first (e.g. an SB3 ``VecEnv``) is stepped the same way.
        policy: ``policy(observations) -> actions`` in the env's format (an agent dict,
            or an array (B, n, 2)).
        steps: steps to take, >= 0.
        observations: the observations of the last reset or step.
        on_step: see :data:`OnStep`.

    Returns:
        The last observations and the number of steps taken.
    """
    parallel = hasattr(env, "agents")
    for k in range(steps):
        if parallel and not env.agents:
            observations, _ = env.reset()
        output = env.step(policy(observations))
        observations = output[0]
        if on_step is not None and on_step(k + 1, output):
            return observations, k + 1
    return observations, steps


def run_episode(
    env: Any,
    policy: Callable[[Any], Any],
    seed: int,
    *,
    on_reset: Callable[[Any], None] | None = None,
    on_step: OnStep | None = None,
) -> dict[str, float]:
    """One episode of ``policy`` in the PettingZoo env from ``reset(seed=seed)``: its summary.

    If the policy has a ``reset(seed)`` method it is called first, so that a stochastic
    policy acts the same on the same seed whatever the order of the episodes. The
    episode runs to the env's end (truncation at the mission's end, or termination)
    under a hard cap of ``config.simulation.guidance_steps + 1`` steps.

    Args:
        env: a ``usv_formation_v0`` PettingZoo env.
        policy: ``policy(observations) -> {agent: action}``.
        seed: the episode seed.
        on_reset: called with the observations of the reset.
        on_step: called after every step (see :data:`OnStep`); ``env.agents`` is empty
            after the last one. Its return value is ignored.

    Returns:
        :func:`summarize_episode` of the episode.
    """
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset(seed)
    observations, _ = env.reset(seed=seed)
    if not env.agents:
        raise RuntimeError("the env ended the episode at reset")
    if on_reset is not None:
        on_reset(observations)

    def step_view(output: StepOutput) -> tuple[Mapping[str, Any], np.ndarray]:
        return next(iter(output[4].values()))["metrics"], np.array([not env.agents])

    return _run_logged(env, policy, observations, 1, step_view, on_step, f"the episode of seed {seed}")[0]


def run_batch(
    env: Any, policy: Callable[[np.ndarray], np.ndarray], seeds: Sequence[int], *, on_step: OnStep | None = None
) -> list[dict[str, float]]:
    """One episode per seed, all stepped as one batch of the batched env: their summaries.

    Episode b starts from seed ``seeds[b]`` and is summarised up to its first end; the
    batch is stepped until every episode has ended (a slot that ended early runs its
    next episode meanwhile, unrecorded), under a hard cap of
    ``config.simulation.guidance_steps + 1`` steps.

    Args:
        env: a batched env with ``num_envs == len(seeds)`` and ``autoreset`` on.
        policy: ``policy(observations (B, n, obs_dim)) -> actions (B, n, 2)``.
        seeds: the episode seeds.
        on_step: called after every step (see :data:`OnStep`). Its return value is ignored.

    Returns:
        :func:`summarize_episode` of every episode, in seed order.
    """
    seeds = [int(s) for s in seeds]
    if env.num_envs != len(seeds):
        raise ValueError(f"run_batch needs one seed per episode of the batch: num_envs={env.num_envs}, {len(seeds)} seeds")
    if not env.autoreset:
        raise ValueError("run_batch needs a batched env with autoreset=True: episodes may end at different steps")
    observations = env.reset(seed=seeds)

    def step_view(output: StepOutput) -> tuple[Mapping[str, Any], np.ndarray]:
        return output[4]["metrics"], output[2] | output[3]

    return _run_logged(env, policy, observations, len(seeds), step_view, on_step, f"some episode of seeds {seeds}")


def _run_logged(
    env: Any,
    policy: Callable[[Any], Any],
    observations: Any,
    batch_size: int,
    step_view: Callable[[StepOutput], tuple[Mapping[str, Any], np.ndarray]],
    on_step: OnStep | None,
    episodes: str,
) -> list[dict[str, float]]:
    """:func:`drive` from ``observations`` until each of the B episodes has ended once: their summaries.

    ``step_view(output)`` gives the step's ``infos["metrics"]`` and which episodes ended (B,).
    """
    log = _EpisodeLog(batch_size)

    def record(steps: int, output: StepOutput) -> bool:
        complete = log.add(*step_view(output))
        if on_step is not None:
            on_step(steps, output)
        return complete

    cap = env.config.simulation.guidance_steps + 1
    drive(env, policy, cap, observations, on_step=record)
    if not log.complete:
        raise RuntimeError(f"{episodes} did not end within {cap} steps: the env should truncate it")
    return log.summaries(env.config.simulation.guidance_dt)
