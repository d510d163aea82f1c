"""Training-only, per-vessel terms added to the team reward: potential-based progress and distance to the target.

Every vessel of an episode receives the same team reward (:mod:`usv_formation_env.reward`),
so a vessel's own contribution to it is hidden among the others' (the credit-assignment
problem of a shared reward). :class:`SlotProgressShaping` adds to slot k's reward

    F_k = gamma * Phi(o_k') - Phi(o_k) - distance_weight * D(o_k'),
    Phi(o) = -weight * D(o),   D(o) = |slot + barycenter_error|,

where ``slot + barycenter_error`` (m) is the vector from the vessel to its own target
(its slot around the desired barycenter), read from the heading-frame observation.

- The potential difference (Ng, Harada & Russell 1999) leaves the optimal policies of
  the discounted problem unchanged; with a critic that fitted the shaped values
  exactly it would leave the advantages unchanged too, so it helps only while the
  critic is poor (it acts as a baseline that knows the distance to the slot).
- The distance term is not potential-based: it changes the objective, to one in which
  each vessel pays for its own distance to its target, a local reward for credit
  assignment that agrees with the team's formation and barycenter terms (both vanish
  exactly when every vessel is at its target) but not with its clearance and collision
  terms, which stay in the team reward.

Both are for training only: the monitor below the wrapper records the team return,
and every evaluation scores the team reward alone. :class:`ActionRepeat` (training
only too) holds each action for several guidance steps.

:class:`VesselClearancePenalty` is the local counterpart of the team's clearance term:
slot k pays ``weight * s(c_k)`` after each step, where c_k is the vessel's clearance (the
distance to its nearest observed vessel or obstacle point, from its observation) and
s(c) = min(max(d - c, 0), d) / d the shortfall below the safe distance d of the
team's clearance term (:func:`usv_formation_env.metrics.clearance_shortfall`). The team
term averages s over the fleet, so a vessel's own approach to a wall moves it by 1/n and
is hidden among the others'; with the per-vessel distance term alone each vessel is paid
to hold its rigid slot into the wall. Not potential-based: it changes the objective, in
the direction of the team's clearance and collision terms.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from usv_formation_env.metrics import clearance_shortfall
from usv_formation_env.observation import Layout

__all__ = [
    "TARGET_FIELDS",
    "ActionRepeat",
    "SlotProgressShaping",
    "StaggeredStarts",
    "VesselClearancePenalty",
    "nearest_clearance",
    "target_distance",
]

TARGET_FIELDS = ("slot_x", "slot_y", "barycenter_error_x", "barycenter_error_y")
"""The observation fields of a vessel's target vector, in the order :func:`target_distance` reads them."""


def target_distance(observations: np.ndarray, layout: Layout) -> np.ndarray:
    """|slot + barycenter_error|, m, (...), of observations (..., D) in the order of ``layout``."""
    slot_x, slot_y, error_x, error_y = (observations[..., layout.index(name)].astype(float) for name in TARGET_FIELDS)
    return np.hypot(slot_x + error_x, slot_y + error_y)


def _as_reached(values: np.ndarray, measure, layout: Layout, dones: np.ndarray, infos: list[dict]) -> np.ndarray:
    """``values`` (per slot, of the new observations) with each ended episode's entry measured on its terminal observation.

    A slot whose episode ended in the step reports the next episode's first observation; what its step
    reached is ``measure(infos[k]["terminal_observation"], layout)``. Returns a copy.
    """
    reached = values.copy()
    for k in np.flatnonzero(dones):
        reached[k] = measure(infos[k]["terminal_observation"], layout)
    return reached


class SlotProgressShaping(VecEnvWrapper):
    """Adds ``gamma * Phi(o') - Phi(o)`` to each slot's reward (see the module docstring).

    Args:
        venv: the vessel-slot VecEnv (raw observations, before any normalisation).
        layout: its observation layout (``venv.batch.observation_layout``).
        weight: of the potential, reward per metre of distance to the target, 1/m (0 adds nothing).
        gamma: the learner's discount.
        distance_weight: penalty per metre of distance to the target after each step, 1/m.
    """

    def __init__(self, venv: VecEnv, layout: Layout, weight: float, gamma: float, distance_weight: float = 0.0) -> None:
        super().__init__(venv)
        for name, value in (("weight", weight), ("distance_weight", distance_weight)):
            if not value >= 0.0:
                raise ValueError(f"shaping {name}={value!r} is invalid: must be >= 0 (reward per metre to the slot)")
        self.layout, self.weight, self.gamma = layout, float(weight), float(gamma)
        self.distance_weight = float(distance_weight)
        self._potential = np.zeros(self.num_envs)

    def reset(self) -> VecEnvObs:
        observations = self.venv.reset()
        self._potential = -self.weight * target_distance(observations, self.layout)
        return observations

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        distance = target_distance(observations, self.layout)
        reached = _as_reached(distance, target_distance, self.layout, dones, infos)
        extra = -self.gamma * self.weight * reached - self._potential - self.distance_weight * reached
        self._potential = -self.weight * distance
        return observations, rewards + extra.astype(np.float32), dones, infos


def nearest_clearance(observations: np.ndarray, layout: Layout) -> np.ndarray:
    """Distance to the nearest observed vessel or obstacle point, m, (...), of observations (..., D); +inf if none.

    The layout's first vessel and obstacle are the nearest ones (:data:`~usv_formation_env.observation.VESSEL_FIELDS`,
    :data:`~usv_formation_env.observation.OBSTACLE_FIELDS`); a layout without either group, or an entry whose
    ``present`` flag is 0, adds nothing.
    """
    clearance = np.full(observations.shape[:-1], np.inf)
    for prefix in ("vessel0_", "obstacle0_"):
        if prefix + "present" not in layout.names:
            continue
        x, y, present = (observations[..., layout.index(prefix + f)].astype(float) for f in ("x", "y", "present"))
        clearance = np.minimum(clearance, np.where(present > 0.5, np.hypot(x, y), np.inf))
    return clearance


class VesselClearancePenalty(VecEnvWrapper):
    """Subtracts ``weight * clearance_shortfall(c_k, safe_distance)`` from each slot's reward (module docstring).

    Args:
        venv: the vessel-slot VecEnv (raw observations, before any normalisation).
        layout: its observation layout (``venv.batch.observation_layout``).
        weight: penalty per step at a full shortfall (clearance 0), reward units (0 adds nothing).
        safe_distance: d of the shortfall, m (the team clearance term's: ``config.guidance.safe_distance``).
    """

    def __init__(self, venv: VecEnv, layout: Layout, weight: float, safe_distance: float) -> None:
        super().__init__(venv)
        if not weight >= 0.0:
            raise ValueError(f"clearance weight={weight!r} is invalid: must be >= 0 (reward per step at zero clearance)")
        if not safe_distance > 0.0:
            raise ValueError(f"safe_distance={safe_distance!r} is invalid: must be > 0 m")
        if "vessel0_present" not in layout.names and "obstacle0_present" not in layout.names:
            raise ValueError("the observation has no vessel or obstacle fields: a clearance penalty cannot be computed")
        self.layout, self.weight, self.safe_distance = layout, float(weight), float(safe_distance)

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        clearance = nearest_clearance(observations, self.layout)
        clearance = _as_reached(clearance, nearest_clearance, self.layout, dones, infos)
        penalty = self.weight * clearance_shortfall(clearance, self.safe_distance)
        return observations, rewards - penalty.astype(np.float32), dones, infos


class ActionRepeat(VecEnvWrapper):
    """Each action held for ``repeat`` env steps, their rewards summed (training only; "frame skip").

    A decision then spans ``repeat`` guidance steps (0.1 s each): the learner's horizon
    in decisions shrinks by that factor and each exploratory action lasts long enough
    for the vessel to respond to it (the surge loop's time constant is 0.6 s, the yaw
    loop's slower). A slot whose episode ends inside the repeat reports it at once: its
    done flag, its terminal observation and its last reward are those of that step, and
    the new episode that starts there receives the same action for the remaining inner
    steps (their rewards are not added). Evaluations step the policy every guidance
    step.

    Args:
        venv: the VecEnv to step.
        repeat: env steps per decision (1: the env itself).
    """

    def __init__(self, venv: VecEnv, repeat: int) -> None:
        if int(repeat) != repeat or repeat < 1:
            raise ValueError(f"action repeat={repeat!r} is invalid: must be an integer >= 1 (env steps per decision)")
        super().__init__(venv)
        self.repeat = int(repeat)
        self._actions: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        total = np.zeros(self.num_envs, dtype=np.float32)
        ended = np.zeros(self.num_envs, dtype=bool)
        kept: list[dict] = [{} for _ in range(self.num_envs)]
        for _ in range(self.repeat):
            observations, rewards, dones, infos = self.venv.step(self._actions)
            total += np.where(ended, np.float32(0.0), rewards)
            for k in np.flatnonzero(dones & ~ended):
                kept[k] = infos[k]
            ended |= dones
            if ended.all():
                break
        return observations, total, ended, kept


class StaggeredStarts(VecEnvWrapper):
    """Training only: the first episode of each batch episode ends at a random step, then every episode runs whole.

    Every episode of the batched env starts at the same reset and lasts the same number of
    steps, so without this the episodes of a rollout all sit at the same phase of the
    mission for ever (a rollout of 32 decisions of 0.5 s covers 16 s of a 120 s mission):
    each update then sees one phase only, forming up or following the path or holding
    station, and the next update another. Cutting each first episode at a step drawn
    uniformly from [1, mission steps) spreads the episodes over the phases from the first
    reset on; a cut episode is reported as truncated (``TimeLimit.truncated``, its terminal
    observation in the infos), like an episode that ran to its end.

    Args:
        venv: a :class:`~usv_formation_env.env.sb3.VesselSlotVecEnv` (the raw slot VecEnv).
        seed: of the cut steps.
    """

    def __init__(self, venv: VecEnv, seed: int) -> None:
        super().__init__(venv)
        self.batch = venv.batch
        self.n_vessels = venv.n_vessels
        self._rng = np.random.default_rng(seed)
        self._cut = np.zeros(self.batch.num_envs, dtype=np.int64)  # step that ends the first episode, 0: none

    def reset(self) -> VecEnvObs:
        observations = self.venv.reset()
        steps = self.batch.config.simulation.guidance_steps
        self._cut = (
            self._rng.integers(1, steps, size=self.batch.num_envs) if steps > 1 else np.zeros(self.batch.num_envs, dtype=np.int64)
        )
        return observations

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        n = self.n_vessels
        ended = dones.reshape(-1, n)[:, 0]
        self._cut[ended] = 0  # an episode that ended by itself needs no cut
        cut = np.flatnonzero((self._cut > 0) & (self.batch.episode_steps >= self._cut))
        if cut.size:
            self._cut[cut] = 0
            final = observations.copy()
            observations = self.batch.restart(cut).reshape(self.num_envs, -1)
            infos = list(infos)
            dones = dones.copy()
            for b in cut:
                for k in range(b * n, (b + 1) * n):
                    infos[k] = {"terminal_observation": final[k], "TimeLimit.truncated": True, "cut": True}
                    dones[k] = True
        return observations, rewards, dones, infos
