"""A Gymnasium vector environment: several runs of one scenario stepped in parallel.

The worlds step on Rust threads (rayon) with the GIL released, so ``num_envs`` worlds use
up to ``num_envs`` cores. Perception runs in Rust (the labels or a model file); a robot
with ``perception: External`` needs the single environment, whose perception function
is called from Python.
"""

from __future__ import annotations

import json
import os
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import _native
from .env import PROGRESS, assignments, check_action, observe, pick_robot, reward_of, spaces_for, step_reward


class RoboloopVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` runs of one scenario (see `roboloop.make_vec`). Episodes that end are
    reset on the next ``step`` (Gymnasium's next-step autoreset)."""

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        scenario: str | os.PathLike,
        num_envs: int,
        seed: int | None = None,
        robot: int | str | None = None,
        set: Mapping[str, Any] | None = None,  # noqa: A002 (the CLI's name)
        action: str | None = None,
        reward: str | None = None,
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, not {num_envs}")
        self.scenario = os.fspath(scenario)
        self._sets = assignments(set)
        probe = _native.Sim(self.scenario, seed, self._sets)
        self.robots = probe.robots()
        probe.stop("probe")
        self.robot = pick_robot(self.robots, robot)
        info = self.robots[self.robot]
        if info["perception"] == "External":
            raise ValueError(
                f"robot {info['name']!r} has perception External: a vector environment runs "
                "perception in Rust; use roboloop.make(..., perception=fn) for a Python one"
            )
        self.kind = info["kind"]
        self.command, self.single_action_space, self.single_observation_space = spaces_for(info, action)
        self.num_envs = num_envs
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._seed = seed
        if callable(reward):
            raise ValueError("a vector environment's reward is 'progress', 'success', 'none' or the scenario's")
        self._reward = reward_of(reward, info)
        self._batch: _native.Batch | None = None
        self._waiting = np.zeros(num_envs, dtype=bool)
        self._ended = np.zeros(num_envs, dtype=bool)
        self._progress = np.zeros(num_envs)
        self._episodes = 0
        self.seeds = [0] * num_envs

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        super().reset(seed=seed[0] if isinstance(seed, (list, tuple)) else seed)
        if isinstance(seed, (list, tuple)):
            seeds = [int(s) for s in seed]
        elif seed is not None:
            seeds = [int(seed) + i for i in range(self.num_envs)]
        elif self._episodes == 0 and self._seed is not None:
            seeds = [int(self._seed) + i for i in range(self.num_envs)]
        else:
            seeds = [int(s) for s in self.np_random.integers(0, 2**63 - 1, self.num_envs)]
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        self._episodes += 1
        if self._batch is None:
            self._batch = _native.Batch(self.scenario, seeds, self.robot, self._sets)
            self._waiting = np.array(self._batch.waiting(), dtype=bool)
        else:
            self._waiting = np.array(self._batch.reset_all(seeds), dtype=bool)
        self._ended = ~self._waiting
        self.seeds = seeds
        self._progress = np.array([self._progress_of(i) for i in range(self.num_envs)])
        return self._observations(), {}

    def step(self, actions):
        if self._batch is None:
            raise RuntimeError("step() before reset(): call reset() first")
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"the actions have shape {actions.shape}; the action space is {self.action_space.shape}")
        rows = np.stack([check_action(a, self.single_action_space) for a in actions])
        # Next-step autoreset: a run that ended on the previous step starts again now.
        restart = self._ended.copy()
        for i in np.flatnonzero(restart):
            self.seeds[i] = int(self.np_random.integers(0, 2**63 - 1))
            self._waiting[i] = self._batch.reset(int(i), self.seeds[i])
            self._progress[i] = self._progress_of(int(i))
        active = self._waiting & ~restart
        stepped = self._batch.step(self.command, np.ascontiguousarray(rows), active.tolist())
        self._waiting[active] = np.array(stepped, dtype=bool)[active]
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        for i in np.flatnonzero(active):
            p = self._progress_of(int(i))
            success = False
            if not self._waiting[i]:
                cut = self._batch.truncated(int(i))
                truncated[i], terminated[i] = cut, not cut
                success = bool(terminated[i]) and (self.report(int(i)) or {}).get("outcome") == "success"
            failure = bool(terminated[i]) and not success
            rewards[i] = step_reward(self._reward, p - self._progress[i], success, failure)
            self._progress[i] = p
        self._ended = active & ~self._waiting
        return self._observations(), rewards, terminated, truncated, {}

    def render(self):
        return tuple(
            (f["color"] if f is not None else None) for f in (self._batch.frame(i) for i in range(self.num_envs))
        )

    def close_extras(self, **kwargs):
        self._batch = None

    def report(self, i: int) -> dict | None:
        """Environment ``i``'s report once its run has ended (before its autoreset)."""
        text = self._batch.report(i)
        return json.loads(text) if text else None

    def _progress_of(self, i: int) -> float:
        key, sign = PROGRESS.get(self.kind, (None, 0.0))
        if key is None:
            return 0.0
        return sign * self._batch.metrics(i).get(key, 0.0)

    def _observations(self):
        single = [
            observe(self.single_observation_space, self._batch.observation(i), self._batch.frame(i))
            for i in range(self.num_envs)
        ]
        return {k: np.stack([o[k] for o in single]) for k in self.single_observation_space.spaces}
