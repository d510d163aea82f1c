"""Score policies on the same scenarios and seeds: the logic of ``usv-formation evaluate``.

Every policy runs one episode per seed S, S+1, ..., S+K-1 of every scenario through the
PettingZoo env ``usv_formation_v0`` (the env as is, one episode after the other; or all
the seeds as one batch, "Batched scoring" below), and is
scored by the env's own team reward and ``infos[agent]["metrics"]``, so NSB, Motor
Schema, random and learned policies are compared by exactly the same numbers.

Metrics of one episode
----------------------
Computed from the env's infos only (never from the policy), by
:func:`usv_formation_env.episodes.summarize_episode`:

===========================  ==========================================================  =====
metric                       per episode                                                 unit
===========================  ==========================================================  =====
``return``                   sum of the team rewards of all steps                        1
``formation_error_m``        mean over the episode's steps of the formation error        m
                             (RMS slot distance after each step)
``final_formation_error_m``  the same, mean over the last 10 s (``FINAL_WINDOW_S``, the    m
                             last 100 steps of 0.1 s; all steps of a shorter episode)
``barycenter_error_m``       mean over the steps of abs(sigma_b,d - p_b)                 m
``final_barycenter_error_m`` the same, mean over the last 10 s                           m
``min_clearance_m``          smallest vessel-vessel or vessel-obstacle distance          m
                             during the episode (``episode_min_clearance_m``)
``clearance_violations``     steps in which some clearance was below the safe distance   steps
``collisions``               contact onsets (hull discs overlapping, or a vessel         count
                             touching an obstacle)
``success``                  the env's ``success`` at the last step: no collision and    0 / 1
                             both errors below ``config.reward.success_*`` at the end
``control_effort``           mean over the steps of the normalised control effort        1
                             (``mean_control_effort``)
===========================  ==========================================================  =====

Every episode runs to the env's end (truncation at the mission's end, or termination
with ``collision_handling="terminate"``) under a hard cap of
``config.simulation.guidance_steps + 1`` steps.

Batched scoring
---------------
``evaluate(..., batched=True)`` (``usv-formation evaluate --batched``, the leaderboard's
path) steps all the seeds of a policy and scenario as one batch of the env core that the
PettingZoo env is the batch of one of (:func:`run_batched`:
:func:`usv_formation_env.episodes.run_batch` over a
:class:`~usv_formation_env.batched.BatchedFleetEnv` of the policy's env's config), with
the policy's batch act ``act_batch(env, observations (B, n, D)) -> actions (B, n, 2)``
(:mod:`baselines.base`) and ``reset_batch(seeds)`` where it has one (the random policy:
episode b draws from the stream of seed b, as in the one-at-a-time path). Episode b
starts as ``reset(seed=seeds[b])`` starts and is summarised up to its own end by the same
:func:`~usv_formation_env.episodes.summarize_episode`, so the metrics, their names and
the per-episode summaries are those of the one-at-a-time path, bit for bit: the core's
arithmetic is per row, and a learned model runs one forward pass per episode (over B * n
rows at once torch's float32 products round differently, and a mission amplifies that;
docs/evaluation.md gives the measured difference). A policy without ``act_batch``, or
with ``reset`` and no ``reset_batch``, runs one episode after the other even then
(``EvaluationResult.batched`` records which path each policy took); videos need that path.

Intervals
---------
Over the K episodes of a policy: ``mean`` and a 95 % confidence interval of the mean,
the Student t interval ``mean +- t(0.975, K-1) s / sqrt(K)`` (s the sample standard
deviation) for every metric but ``success``, and for the success rate the Wilson score
interval (which stays inside [0, 1] and is not degenerate when every episode succeeds).
With K = 1 the interval is undefined: ``[null, null]`` in JSON. No random resampling is
involved: the same seeds give the same table, bit for bit.

JSON
----
For one scenario exactly ``{"scenario": NAME, "seeds": [...], "policies": {POLICY:
{METRIC: {"mean": x, "ci95": [lo, hi]}}}}``; for several, ``{"scenarios": {NAME: <that
object>, ...}}`` in the order given. Non-finite numbers are written as null. The CSV
holds one row per episode: ``scenario, policy, seed`` and every metric.

Policies
--------
Resolved by name through a registry: ``nsb`` (:class:`baselines.NSBPolicy`),
``motor_schema`` (:class:`baselines.MotorSchemaPolicy`), ``random``
(:class:`baselines.RandomPolicy`, reseeded from each episode seed) and the prefixes
for the stable-baselines3 models of the ``train/`` recipes: ``ppo:PATH``
(:class:`baselines.ppo.PPOPolicy`), ``sac:PATH`` (:class:`baselines.sac.SACPolicy`) and
``ppo_centralized:PATH`` (:class:`baselines.centralized.CentralizedPPOPolicy`, the fleet's
joint observation), and ``rllib:PATH`` for the RLlib modules of ``train/rllib.py``
(:class:`baselines.rllib.RLlibPolicy`), each failing with a clear error where torch (or
ray) is missing. A loader
registers with::

    from usv_formation_env.evaluation import register_policy

    def load_ppo(make_env, path):
        # make_env(action_mode) -> the evaluation env of the scenario in that mode
        return MyPolicy(make_env("residual"), path)  # keeps the env as ``policy.env``

    register_policy("ppo", load_ppo, prefix=True, replace=True, help="PPO model: ppo:PATH")

A policy is called as ``policy(observations) -> {agent: action}`` and must keep the env it
acts in as ``policy.env``; if it has a ``reset(seed)`` method, evaluation calls it with the
episode seed before every episode (so a stochastic policy acts the same on the same seed
whatever the order of the episodes). Registration must happen before ``evaluate`` runs:
the CLI only knows the policies registered when :mod:`usv_formation_env.evaluation` is
imported, so a built-in loader is best added to :func:`_register_builtin_policies`, with
its heavy imports inside the loader.
"""

from __future__ import annotations

import csv
import json
import math
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .config import ConfigError, apply_overrides, json_safe
from .episodes import FINAL_WINDOW_S, METRICS
from .episodes import run_episode as run_summarized_episode

if TYPE_CHECKING:
    from .env.parallel import UsvFormationEnv

__all__ = [
    "FINAL_WINDOW_S",
    "METRICS",
    "METRIC_UNITS",
    "EvaluationResult",
    "PolicyNotFoundError",
    "PolicyUnavailableError",
    "batch_capable",
    "evaluate",
    "interval",
    "load_policy",
    "policy_names",
    "register_policy",
    "run_batched",
    "run_episode",
]

METRIC_UNITS = {
    "return": "",
    "formation_error_m": "m",
    "final_formation_error_m": "m",
    "barycenter_error_m": "m",
    "final_barycenter_error_m": "m",
    "min_clearance_m": "m",
    "clearance_violations": "steps",
    "collisions": "",
    "success": "rate",
    "control_effort": "",
}
_DIGITS = {"return": 1, "final_formation_error_m": 3, "final_barycenter_error_m": 3, "clearance_violations": 1}

EnvMaker = Callable[[str], "UsvFormationEnv"]
PolicyFactory = Callable[[EnvMaker, "str | None"], Any]


class PolicyNotFoundError(ConfigError):
    """An unknown policy name, or an argument given to a policy that takes none."""


class PolicyUnavailableError(RuntimeError):
    """A known policy that cannot be loaded here (a missing extra, or no loader registered yet)."""


# ------------------------------------------------------------------------------------ registry
@dataclass(frozen=True)
class PolicyEntry:
    """A registered policy.

    Attributes:
        factory: ``factory(make_env, argument) -> policy``; ``make_env(action_mode)``
            builds the evaluation env of the current scenario in that action mode.
        prefix: the policy is named ``NAME:ARGUMENT`` (e.g. ``ppo:PATH``) and gets the
            argument; otherwise it is named ``NAME`` and gets None.
        help: one line for ``usv-formation evaluate --help``.
    """

    factory: PolicyFactory
    prefix: bool = False
    help: str = ""


_POLICIES: dict[str, PolicyEntry] = {}


def register_policy(name: str, factory: PolicyFactory, *, prefix: bool = False, help: str = "", replace: bool = False) -> None:
    """Register ``factory`` as policy ``name`` (``NAME:ARGUMENT`` if ``prefix``); see the module docstring."""
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_\-]+", name):
        raise ValueError(f"policy name {name!r} is invalid: use letters, digits, '_' and '-'")
    if name in _POLICIES and not replace:
        raise ValueError(f"policy {name!r} is already registered (pass replace=True to override it)")
    _POLICIES[name] = PolicyEntry(factory=factory, prefix=prefix, help=help)


def policy_names() -> list[str]:
    """Registered policies, prefix ones shown as ``NAME:ARG``."""
    return [f"{name}:ARG" if entry.prefix else name for name, entry in _POLICIES.items()]


def _resolve(spec: str) -> tuple[PolicyEntry, str | None]:
    name, sep, argument = spec.partition(":")
    entry = _POLICIES.get(name)
    if entry is None:
        raise PolicyNotFoundError(f"unknown policy {spec!r}; known policies: {', '.join(policy_names())}")
    if entry.prefix and not argument:
        raise PolicyNotFoundError(f"policy {name!r} needs an argument: --policy {name}:ARG")
    if not entry.prefix and sep:
        raise PolicyNotFoundError(f"policy {name!r} takes no argument, got {spec!r}")
    return entry, (argument if entry.prefix else None)


def load_policy(spec: str, make_env: EnvMaker) -> Any:
    """The policy named ``spec`` (e.g. ``"nsb"``, ``"ppo:runs/x"``), acting in an env from ``make_env``."""
    entry, argument = _resolve(spec)
    policy = entry.factory(make_env, argument)
    if not callable(policy) or getattr(policy, "env", None) is None:
        raise TypeError(f"the factory of policy {spec!r} must return a callable policy that keeps its env as policy.env")
    return policy


def _register_builtin_policies() -> None:
    def nsb(make_env: EnvMaker, _: str | None) -> Any:
        from baselines import NSBPolicy

        return NSBPolicy(make_env("velocity"))

    def motor_schema(make_env: EnvMaker, _: str | None) -> Any:
        from baselines import MotorSchemaPolicy

        return MotorSchemaPolicy(make_env("velocity"))

    def random(make_env: EnvMaker, _: str | None) -> Any:
        from baselines import RandomPolicy

        def stream(seed: int) -> np.random.Generator:
            # spawn_key 2: apart from the env's pose (the seed itself) and world (1) streams.
            return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))

        class EpisodeSeededRandomPolicy(RandomPolicy):
            """RandomPolicy drawing each episode's actions from a stream of the episode seed, in either path."""

            def reset(self, seed: int) -> None:
                self.rng = stream(seed)

            def reset_batch(self, seeds: Sequence[int]) -> None:
                self.batch_rngs = [stream(seed) for seed in seeds]

        return EpisodeSeededRandomPolicy(make_env("velocity"))

    def saved_model(kind: str, module: str, saved_class: str, policy_class: str, recipe: str) -> PolicyFactory:
        """The factory of policy ``KIND:PATH``: ``module.policy_class`` running the ``module.saved_class`` at PATH."""

        def load(make_env: EnvMaker, path: str | None) -> Any:
            if not path:
                raise ConfigError(f"policy {kind!r} needs a model: {kind}:PATH, a run directory of {recipe} or a model .zip")
            import importlib

            try:
                loader = importlib.import_module(module)
                saved = getattr(loader, saved_class)(path)  # imports torch and stable-baselines3
            except ImportError as exc:
                raise PolicyUnavailableError(f"policy '{kind}:{path}' is not available: {exc}") from exc
            except FileNotFoundError as exc:
                raise ConfigError(str(exc)) from exc
            # the model's own action mode and saved normalisation; it acts deterministically
            return getattr(loader, policy_class)(make_env(saved.action_mode or "velocity"), saved)

        return load

    register_policy("nsb", nsb, help="the paper's NSB guidance (baselines.NSBPolicy)")
    register_policy("motor_schema", motor_schema, help="Arkin's motor schemas over NSB's tasks (baselines.MotorSchemaPolicy)")
    register_policy("random", random, help="uniform random velocity actions, seeded per episode (baselines.RandomPolicy)")
    register_policy(
        "ppo",
        saved_model("ppo", "baselines.ppo", "SavedPPO", "PPOPolicy", "train/ppo.py"),
        prefix=True,
        help="a stable-baselines3 PPO model of train/ppo.py: ppo:RUN_DIR or ppo:MODEL.zip",
    )
    register_policy(
        "sac",
        saved_model("sac", "baselines.sac", "SavedSAC", "SACPolicy", "train/sac.py"),
        prefix=True,
        help="a stable-baselines3 SAC model of train/sac.py: sac:RUN_DIR or sac:MODEL.zip",
    )
    register_policy(
        "ppo_centralized",
        saved_model("ppo_centralized", "baselines.centralized", "SavedPPO", "CentralizedPPOPolicy", "train/ppo_centralized.py"),
        prefix=True,
        help="a centralised PPO model of train/ppo_centralized.py (the fleet's joint observation): ppo_centralized:RUN_DIR",
    )
    register_policy(
        "rllib",
        saved_model("rllib", "baselines.rllib", "SavedRLlib", "RLlibPolicy", "train/rllib.py"),
        prefix=True,
        help="an RLlib PPO module of train/rllib.py (rllib extra): rllib:RUN_DIR or rllib:CHECKPOINT_DIR",
    )


_register_builtin_policies()


# ------------------------------------------------------------------------------------ statistics
def interval(values: Sequence[float], proportion: bool = False) -> dict[str, Any]:
    """``{"mean": x, "ci95": [lo, hi]}`` of per-episode values (see the module docstring).

    ``proportion``: the values are 0/1 outcomes; the Wilson score interval is used.
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    k = len(x)
    if k == 0:
        raise ValueError("interval() needs at least one value")
    mean = float(x.mean())
    if k == 1 or not np.all(np.isfinite(x)):
        return {"mean": mean, "ci95": [None, None]}
    if proportion:
        z = float(stats.norm.ppf(0.975))
        centre = (mean + z * z / (2 * k)) / (1 + z * z / k)
        half = z / (1 + z * z / k) * math.sqrt(mean * (1 - mean) / k + z * z / (4 * k * k))
        return {"mean": mean, "ci95": [max(0.0, centre - half), min(1.0, centre + half)]}
    half = float(stats.t.ppf(0.975, k - 1)) * float(x.std(ddof=1)) / math.sqrt(k)
    return {"mean": mean, "ci95": [mean - half, mean + half]}


# ------------------------------------------------------------------------------------ episodes
def run_episode(
    env: UsvFormationEnv, policy: Any, seed: int, frame_every: int | None = None
) -> tuple[dict[str, float], list[np.ndarray]]:
    """One episode of ``policy`` in ``env`` from ``reset(seed=seed)``: its metrics and frames.

    The metrics are :func:`usv_formation_env.episodes.summarize_episode`'s (the
    :data:`METRICS` and the last step's errors). ``frame_every``: keep ``env.render()``
    (an "rgb_array" env) after reset, every this many steps and at the end; None keeps
    no frames.
    """
    frames: list[np.ndarray] = []
    if not frame_every:
        return run_summarized_episode(env, policy, seed), frames

    def keep_frame(steps: int, _: Any) -> None:
        if steps % frame_every == 0 or not env.agents:
            frames.append(env.render())

    metrics = run_summarized_episode(env, policy, seed, on_reset=lambda _: frames.append(env.render()), on_step=keep_frame)
    return metrics, frames


def batch_capable(policy: Any) -> bool:
    """Whether ``policy`` can be scored by :func:`run_batched`: it has ``act_batch``, and ``reset_batch`` if it has ``reset``."""
    if not callable(getattr(policy, "act_batch", None)):
        return False
    return not callable(getattr(policy, "reset", None)) or callable(getattr(policy, "reset_batch", None))


def run_batched(policy: Any, seeds: Sequence[int]) -> list[dict[str, float]]:
    """One episode of ``policy`` per seed, all stepped as one batch of the env core: their metrics, in seed order.

    The batch is a :class:`~usv_formation_env.batched.BatchedFleetEnv` of ``len(seeds)``
    episodes built from the config of the policy's own env (its action mode, settings and
    world sampler), which restarts slot b from ``seeds[b]`` exactly as the PettingZoo env's
    ``reset(seed=seeds[b])`` starts; it is stepped by
    :func:`usv_formation_env.episodes.run_batch` with ``policy.act_batch(batch,
    observations)`` (:mod:`baselines.base`), after ``policy.reset_batch(seeds)`` if the
    policy has it. Each episode is summarised up to its own end by
    :func:`~usv_formation_env.episodes.summarize_episode`, as in :func:`run_episode`.
    """
    from .batched import BatchedFleetEnv
    from .episodes import run_batch

    if not batch_capable(policy):
        raise TypeError(
            f"{type(policy).__name__} cannot act in a batch: it needs act_batch(env, observations), and reset_batch(seeds) "
            "beside its reset(seed); score it one episode after the other (evaluate(..., batched=False))"
        )
    seeds = [int(s) for s in seeds]
    batch = BatchedFleetEnv(policy.env.config, num_envs=len(seeds), autoreset=True)
    reset = getattr(policy, "reset_batch", None)
    if callable(reset):
        reset(seeds)
    return run_batch(batch, lambda observations: policy.act_batch(batch, observations), seeds)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")


def save_gif(frames: Sequence[np.ndarray], path: Path, fps: int) -> Path:
    """Write RGB frames (H, W, 3) uint8 as a looping GIF (needs pillow, the ``plot`` extra)."""
    from .render import PLOT_EXTRA_HINT, PlotDependencyError

    try:
        from PIL import Image
    except ImportError as exc:
        raise PlotDependencyError(f"videos need pillow; install it with: {PLOT_EXTRA_HINT}") from exc
    images = [Image.fromarray(np.asarray(f)) for f in frames]
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return path


@dataclass
class EvaluationResult:
    """Per-episode metrics of every policy on every scenario, and their summaries.

    Attributes:
        scenarios: scenario names, in order.
        policies: policy names (as given), in order.
        seeds: the episode seeds, the same for every policy and scenario.
        episodes: ``episodes[scenario][policy]`` is the list of per-episode metric dicts,
            in seed order.
        seconds: wall time of each (scenario, policy) pair, s.
        batched: whether each (scenario, policy) pair was stepped as one batch
            (:func:`run_batched`) or one episode after the other.
        videos: the GIFs written.
    """

    scenarios: list[str]
    policies: list[str]
    seeds: list[int]
    episodes: dict[str, dict[str, list[dict[str, float]]]] = field(default_factory=dict)
    seconds: dict[tuple[str, str], float] = field(default_factory=dict)
    batched: dict[tuple[str, str], bool] = field(default_factory=dict)
    videos: list[Path] = field(default_factory=list)

    def summary(self, scenario: str) -> dict[str, Any]:
        """The single-scenario JSON object (see the module docstring)."""
        policies = {}
        for policy in self.policies:
            runs = self.episodes[scenario][policy]
            policies[policy] = {m: interval([r[m] for r in runs], proportion=m == "success") for m in METRICS}
        return {"scenario": scenario, "seeds": list(self.seeds), "policies": policies}

    def to_json(self) -> dict[str, Any]:
        """The JSON document: one scenario's object, or ``{"scenarios": {NAME: object}}`` for several."""
        if len(self.scenarios) == 1:
            return self.summary(self.scenarios[0])
        return {"scenarios": {name: self.summary(name) for name in self.scenarios}}

    def write_json(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(json_safe(self.to_json()), indent=2, allow_nan=False) + "\n")

    def write_csv(self, path: Path) -> None:
        """One row per episode: scenario, policy, seed and every metric."""
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["scenario", "policy", "seed", *METRICS])
            for scenario in self.scenarios:
                for policy in self.policies:
                    for seed, run in zip(self.seeds, self.episodes[scenario][policy]):
                        writer.writerow([scenario, policy, seed, *(repr(run[m]) for m in METRICS)])

    def table(self, scenario: str) -> str:
        """A Markdown table of one scenario: a row per metric, a column per policy, mean [95 % interval]."""
        summary = self.summary(scenario)["policies"]
        header = "| metric | " + " | ".join(self.policies) + " |"
        lines = [header, "|---|" + "---|" * len(self.policies)]
        for metric in METRICS:
            unit = METRIC_UNITS[metric]
            cells = [_format_cell(summary[p][metric], _DIGITS.get(metric, 2)) for p in self.policies]
            lines.append(f"| {metric}{f' ({unit})' if unit else ''} | " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def plot(self, path: Path) -> Path:
        """A comparison figure (PNG): one panel per metric, a bar per policy (and scenario) with its interval."""
        from .render import require_matplotlib

        require_matplotlib()
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        summaries = {s: self.summary(s)["policies"] for s in self.scenarios}
        cols = 5
        rows = math.ceil(len(METRICS) / cols)
        fig = Figure(figsize=(3.2 * cols, 2.8 * rows + 0.6), layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(rows, cols, squeeze=False).ravel()
        n_pol, n_sc = len(self.policies), len(self.scenarios)
        width = 0.8 / n_pol
        colors = [f"C{k % 10}" for k in range(n_pol)]
        for ax, metric in zip(axes, METRICS):
            for k, policy in enumerate(self.policies):
                x = np.arange(n_sc) + (k - (n_pol - 1) / 2) * width
                means = np.array([summaries[s][policy][metric]["mean"] for s in self.scenarios], dtype=float)
                lo = np.array([_or_nan(summaries[s][policy][metric]["ci95"][0]) for s in self.scenarios])
                hi = np.array([_or_nan(summaries[s][policy][metric]["ci95"][1]) for s in self.scenarios])
                err = np.nan_to_num(np.stack([means - lo, hi - means]), nan=0.0)
                bars = ax.bar(x, means, width=width * 0.9, color=colors[k], label=policy, yerr=err, capsize=3, ecolor="0.2")
                ax.bar_label(bars, labels=[f"{m:.3g}" for m in means], fontsize=6.5, padding=2)
            unit = METRIC_UNITS[metric]
            ax.set_title(f"{metric}{f' ({unit})' if unit else ''}", fontsize=9)
            ax.set_xticks(np.arange(n_sc), self.scenarios if n_sc > 1 else [""], fontsize=8)
            ax.tick_params(axis="y", labelsize=8)
            ax.grid(True, axis="y", alpha=0.3)
        for ax in axes[len(METRICS) :]:
            ax.set_axis_off()
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=n_pol, fontsize=9)
        fig.suptitle(
            f"{', '.join(self.scenarios)}: mean and 95 % interval over {len(self.seeds)} episodes "
            f"(seeds {self.seeds[0]}-{self.seeds[-1]})",
            fontsize=10,
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        return path


def _or_nan(value: Any) -> float:
    return float("nan") if value is None else float(value)


def _format_cell(stat: Mapping[str, Any], digits: int) -> str:
    lo, hi = stat["ci95"]
    mean = f"{stat['mean']:.{digits}f}"
    if lo is None:
        return mean
    return f"{mean} [{lo:.{digits}f}, {hi:.{digits}f}]"


def evaluate(
    policies: Sequence[str],
    scenarios: Sequence[str],
    seeds: Sequence[int],
    *,
    max_time: float | None = None,
    overrides: Sequence[str] = (),
    progress: Callable[[int, int], Any] | None = None,
    video_episodes: int = 0,
    video_dir: Path | None = None,
    video_every: int = 10,
    batched: bool = False,
) -> EvaluationResult:
    """Run every policy for one episode per seed on every scenario (see the module docstring).

    Args:
        policies: policy names of the registry, e.g. ``["nsb", "motor_schema", "random"]``.
        scenarios: scenario names of ``usv_formation_env.SCENARIOS``.
        seeds: episode seeds, the same for every policy and scenario.
        max_time: override of the mission length, s (for quick runs); None keeps the scenario's.
        overrides: ``KEY=VALUE`` config changes applied to every scenario (the CLI's ``--set``).
        progress: called as ``progress(done, total)`` after every episode.
        video_episodes: write a GIF of the first this many episodes of every policy and
            scenario into ``video_dir`` (rendering slows those episodes down).
        video_every: steps between video frames (10 steps = 1 s of mission per frame).
        batched: step all the seeds of a policy and scenario as one batch of the env core
            (:func:`run_batched`), for the policies that can act in a batch
            (:func:`batch_capable`); the others, and every policy without it, run one
            episode after the other. The same metrics either way (module docstring,
            "Batched scoring"); no videos.
    """
    from .env.parallel import parallel_env
    from .scenarios import SCENARIOS, make_config

    policies, scenarios, seeds = list(policies), list(scenarios), [int(s) for s in seeds]
    if not policies or not scenarios or not seeds:
        raise ConfigError("evaluate needs at least one policy, one scenario and one seed")
    for name in scenarios:
        if name not in SCENARIOS:
            raise ConfigError(f"unknown scenario {name!r}; registered scenarios: {sorted(SCENARIOS)}")
    if len(set(policies)) != len(policies) or len(set(scenarios)) != len(scenarios):
        raise ConfigError(f"policies {policies} and scenarios {scenarios} must not repeat")
    for spec in policies:
        _resolve(spec)  # fail on a bad name before simulating anything
    if video_episodes < 0 or (video_episodes and video_dir is None):
        raise ConfigError("--video-episodes needs a non-negative count and --video-dir")
    if video_every < 1:
        raise ConfigError(f"video_every={video_every} is invalid: must be >= 1")
    if batched and video_episodes:
        raise ConfigError("--batched steps the episodes together and renders none: drop --batched to record videos")
    mission = {} if max_time is None else {"max_time": max_time}
    configs = {name: apply_overrides(make_config(name, **mission), overrides) for name in scenarios}
    render_mode = "rgb_array" if video_episodes else None
    result = EvaluationResult(scenarios=scenarios, policies=policies, seeds=seeds)
    total, done = len(policies) * len(scenarios) * len(seeds), 0
    for scenario in scenarios:
        result.episodes[scenario] = {}
        for spec in policies:

            def make_env(action_mode: str, scenario: str = scenario) -> UsvFormationEnv:
                return parallel_env(config=configs[scenario], action_mode=action_mode, render_mode=render_mode)

            start = time.perf_counter()
            policy = load_policy(spec, make_env)
            env = policy.env
            together = batched and batch_capable(policy)
            result.batched[(scenario, spec)] = together
            if together:
                runs = run_batched(policy, seeds)
                done += len(seeds)
                if progress is not None:
                    progress(done, total)
            else:
                runs = []
                for k, seed in enumerate(seeds):
                    record_video = k < video_episodes
                    metrics, frames = run_episode(env, policy, seed, frame_every=video_every if record_video else None)
                    runs.append(metrics)
                    if record_video:
                        name = f"{_slug(scenario)}_{_slug(spec)}_seed{seed}.gif"
                        result.videos.append(save_gif(frames, Path(video_dir) / name, env.config.env.render_fps))
                    done += 1
                    if progress is not None:
                        progress(done, total)
            env.close()
            result.episodes[scenario][spec] = runs
            result.seconds[(scenario, spec)] = time.perf_counter() - start
    return result
