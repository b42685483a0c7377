"""A Gymnasium environment over one robot of a roboloop scenario.

The robot's controller is the caller's (``controller: External`` in the scenario, or
set here with ``set=``); the rest of the loop (sensing, the renderer, perception, the
physics, the task and its metrics) is roboloop's. With ``perception: External`` the
caller's ``perception`` function turns each camera frame into the mask the loop uses.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _native

#: The command kind each robot kind takes by default.
DEFAULT_ACTION = {"rover": "velocity", "quadrotor": "quad_velocity", "arm": "twist"}

#: The metric whose change is the "progress" reward, and its sign.
PROGRESS = {"rover": ("distance_to_goal_m", -1.0), "quadrotor": ("distance_flown_m", 1.0)}


def assignments(sets: Mapping[str, Any] | None) -> list[tuple[str, str]]:
    """``--set`` pairs from a mapping: strings are passed as written, anything else as
    JSON (``{"External": {"rate_hz": 30}}``)."""
    out = []
    for path, value in (sets or {}).items():
        out.append((str(path), value if isinstance(value, str) else json.dumps(value)))
    return out


def pick_robot(robots: list[dict], robot: int | str | None) -> int:
    """The index of the robot to drive: by index, by name, or the first External one."""
    if robot is None:
        for i, r in enumerate(robots):
            if r["controller"] == "External":
                return i
        return 0
    if isinstance(robot, str):
        for i, r in enumerate(robots):
            if r["name"] == robot:
                return i
        names = ", ".join(r["name"] for r in robots)
        raise ValueError(f"no robot named {robot!r} in the scenario (robots: {names})")
    if not 0 <= int(robot) < len(robots):
        raise ValueError(f"robot index {robot} is out of range: the scenario has {len(robots)} robots")
    return int(robot)


def spaces_for(info: dict, action: str | None) -> tuple[str, spaces.Box, spaces.Dict]:
    """The command kind, action space and observation space of one robot."""
    if info["controller"] != "External":
        raise ValueError(
            f"robot {info['name']!r} runs the {info['controller']} controller; an environment drives "
            f"a robot whose controller is External, e.g. "
            f"set={{'robots[0].controller': {{'External': {{'rate_hz': 30.0}}}}}}"
        )
    kind = action or DEFAULT_ACTION[info["kind"]]
    if kind not in info["commands"]:
        raise ValueError(
            f"a {info['kind']} takes the actions {sorted(info['commands'])}, not {kind!r}"
        )
    low, high = (np.asarray(b, dtype=np.float32) for b in info["commands"][kind])
    action_space = spaces.Box(low, high, dtype=np.float32)
    obs: dict[str, spaces.Space] = {
        "pose": spaces.Box(-np.inf, np.inf, (7,), np.float64),
        "velocity": spaces.Box(-np.inf, np.inf, (6,), np.float64),
        "joints": spaces.Box(-np.inf, np.inf, (info["joints"],), np.float64),
    }
    if info["kind"] == "arm":
        obs["wrench"] = spaces.Box(-np.inf, np.inf, (6,), np.float64)
    cam = info["camera"]
    if cam is not None:
        h, w = cam["height"], cam["width"]
        obs["color"] = spaces.Box(0, 255, (h, w, 3), np.uint8)
        obs["depth"] = spaces.Box(0.0, np.inf, (h, w), np.float32)
        obs["labels"] = spaces.Box(0, 255, (h, w), np.uint8)
        if info["perception"] != "GroundTruth":
            obs["mask"] = spaces.Box(0, 1, (h, w), np.uint8)
    return kind, action_space, spaces.Dict(obs)


def observe(observation_space: spaces.Dict, native: dict) -> dict:
    """The observation dict from `Sim.observe`'s (zeros for images the camera has not
    shot yet, or of another size than the space's)."""
    out = {k: native[k] for k in ("pose", "velocity", "joints", "wrench") if k in observation_space.spaces}
    for key in ("color", "depth", "labels", "mask"):
        space = observation_space.spaces.get(key)
        if space is None:
            continue
        image = native.get(key)
        out[key] = image if image is not None and image.shape == space.shape else np.zeros(space.shape, space.dtype)
    return out


def reward_of(reward: Any, info: dict) -> Any:
    """The reward to give: the caller's (a function, or "progress" / "success" /
    "none"), else the scenario's `task.reward`, else progress."""
    if callable(reward):
        return reward
    if reward is None:
        named = info.get("reward")
        return json.loads(named) if named else "Progress"
    names = {"progress": "Progress", "success": "Success", "none": "None"}
    if reward not in names:
        raise ValueError(f"reward {reward!r}: 'progress', 'success', 'none' or a function (obs, info) -> float")
    return names[reward]


def step_rewards(spec: Any, progress: np.ndarray, success: np.ndarray, failure: np.ndarray) -> np.ndarray:
    """`step_reward` over a vector of environments."""
    if spec == "Progress":
        return np.asarray(progress, dtype=np.float64)
    if spec == "Success":
        return success.astype(np.float64)
    if isinstance(spec, dict) and "Shaped" in spec:
        s = spec["Shaped"]
        return progress + s["success_bonus"] * success - s["failure_penalty"] * failure
    return np.zeros(len(progress))


def step_reward(spec: Any, progress: float, success: bool, failure: bool) -> float:
    """One step's reward under a `RewardSpec` (as JSON: "Progress", "Success", or
    {"Shaped": {...}})."""
    if spec == "Progress":
        return progress
    if spec == "Success":
        return 1.0 if success else 0.0
    if isinstance(spec, dict) and "Shaped" in spec:
        s = spec["Shaped"]
        return progress + s["success_bonus"] * success - s["failure_penalty"] * failure
    return 0.0


def check_action(action: Any, space: spaces.Box) -> np.ndarray:
    """The action as float64 in the space's bounds; `TypeError` / `ValueError` otherwise."""
    a = np.asarray(action)
    if a.dtype.kind != "f":
        raise TypeError(f"the action must be a float array, not dtype {a.dtype}")
    if a.shape != space.shape:
        raise ValueError(f"the action has shape {a.shape}; the action space is {space.shape}")
    # A handful of numbers: Python floats beat five NumPy calls, whose code is cold after
    # each step's render and physics (24-40 us a step measured in the loop, against a few).
    values = a.ravel().tolist()
    if not all(map(math.isfinite, values)):
        raise ValueError(f"the action {values} has a NaN or infinite value")
    low, high = _bounds(space)
    clipped = [h if v > h else (lo if v < lo else v) for v, lo, h in zip(values, low, high)]
    return np.array(clipped, dtype=np.float64).reshape(a.shape)


def _bounds(space: spaces.Box) -> tuple[list[float], list[float]]:
    """The space's bounds as float64 Python lists (cached on the space)."""
    cached = getattr(space, "_roboloop_bounds", None)
    if cached is None:
        cached = (space.low.astype(np.float64).ravel().tolist(), space.high.astype(np.float64).ravel().tolist())
        space._roboloop_bounds = cached
    return cached


def check_actions(actions: np.ndarray, space: spaces.Box) -> np.ndarray:
    """`check_action` over the rows of a vector environment's actions, at once."""
    a = np.asarray(actions)
    if a.dtype.kind != "f":
        raise TypeError(f"the actions must be a float array, not dtype {a.dtype}")
    if a.shape[1:] != space.shape:
        raise ValueError(f"the actions have rows of shape {a.shape[1:]}; the action space is {space.shape}")
    a = a.astype(np.float64)
    if not math.isfinite(a.sum()):
        bad = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
        raise ValueError(f"the action {a[bad].tolist()} of environment {bad} has a NaN or infinite value")
    return np.ascontiguousarray(np.minimum(np.maximum(a, space.low), space.high))


class RoboloopEnv(gym.Env):
    """One robot of a scenario as a Gymnasium environment (see `roboloop.make`)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        scenario: str | os.PathLike,
        seed: int | None = None,
        robot: int | str | None = None,
        set: Mapping[str, Any] | None = None,  # noqa: A002 (the CLI's name)
        action: str | None = None,
        perception: Callable[[dict], np.ndarray] | None = None,
        reward: str | Callable[[dict, dict], float] | None = None,
        render_mode: str | None = None,
    ):
        self.scenario = os.fspath(scenario)
        self._sets = assignments(set)
        self._seed = seed
        probe = _native.Sim(self.scenario, seed, self._sets)
        self.robots = probe.robots()
        self.robot = pick_robot(self.robots, robot)
        info = self.robots[self.robot]
        self.kind = info["kind"]
        self.command, self.action_space, self.observation_space = spaces_for(info, action)
        if info["camera"] is not None:
            self.metadata = {**self.metadata, "render_fps": info["camera"]["rate_hz"]}
        self._perception = perception
        self._reward = reward_of(reward, info)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: roboloop renders 'rgb_array'")
        if render_mode is not None and info["camera"] is None:
            raise ValueError(f"robot {info['name']!r} has no camera (sensors.camera) to render")
        self.render_mode = render_mode
        self._sim: _native.Sim | None = None
        self._done = True
        self._progress = 0.0
        self._episodes = 0
        probe.stop("probe")

    # -- Gymnasium API ---------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            run_seed = int(seed)
        elif self._episodes == 0:
            # The first episode: make()'s seed, else the scenario's own.
            run_seed = None if self._seed is None else int(self._seed)
        else:
            run_seed = int(self.np_random.integers(0, 2**63 - 1))
        sets = self._sets + assignments((options or {}).get("set"))
        if self._sim is not None:
            self._sim.stop("reset")
        self._sim = _native.Sim(self.scenario, run_seed, sets)
        self._episodes += 1
        self.seed_used = self._sim.seed
        self._done = False
        self._advance()
        metrics = self._metrics()
        self._progress = self._progress_of(metrics)
        return self._observation(), self._info(metrics)

    def step(self, action):
        if self._sim is None:
            raise RuntimeError("step() before reset(): call reset() first")
        if self._done:
            raise RuntimeError("step() after the episode ended (terminated or truncated): call reset()")
        a = check_action(action, self.action_space)
        self._sim.set_command(self.robot, self.command, a)
        self._advance()
        metrics = self._metrics()
        obs = self._observation()
        info = self._info(metrics)
        progress = self._progress_of(metrics)
        truncated = self._done and self._sim.truncated(self.robot)
        terminated = self._done and not truncated
        if callable(self._reward):
            reward = float(self._reward(obs, info))
        else:
            success = terminated and info.get("outcome") == "success"
            reward = step_reward(self._reward, progress - self._progress, success, terminated and not success)
        self._progress = progress
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array" or self._sim is None:
            return None
        frame = self._sim.frame(self.robot)
        if frame is None:
            # A camera that has not shot yet (the arm's, before a scan asks for a frame).
            cam = self.robots[self.robot]["camera"]
            return np.zeros((cam["height"], cam["width"], 3), np.uint8)
        return frame["color"]

    def close(self):
        if self._sim is not None:
            self._sim.stop("closed")
            self._sim = None
        self._done = True

    # -- Beyond Gymnasium ------------------------------------------------------------

    @property
    def sim(self) -> _native.Sim:
        """The native run (frames of every robot, reports, time)."""
        if self._sim is None:
            raise RuntimeError("no run yet: call reset() first")
        return self._sim

    def report(self) -> dict | None:
        """The run's report (as `roboloop run` writes it) once the episode has ended."""
        text = self._sim.report() if self._sim is not None else None
        return json.loads(text) if text else None

    # -- Internals -------------------------------------------------------------------

    def _advance(self):
        """Runs the loop to the driven robot's next command, answering mask requests."""
        while True:
            need = self._sim.advance()
            if need is None:
                self._done = True
                return
            what, i = need
            if what == "command":
                if i != self.robot:
                    raise RuntimeError(
                        f"robot {self.robots[i]['name']!r} has an External controller too; "
                        "an environment drives one robot"
                    )
                return
            if self._perception is None:
                raise RuntimeError(
                    f"robot {self.robots[i]['name']!r} has perception External: pass "
                    "perception=fn (frame dict -> (H, W) mask) to make()"
                )
            frame = self._sim.frame(i)
            mask = np.asarray(self._perception(frame))
            if mask.shape != frame["labels"].shape:
                raise ValueError(
                    f"the perception function returned shape {mask.shape}; the frame is {frame['labels'].shape}"
                )
            if mask.dtype.kind not in "biu":
                raise TypeError(f"the perception function must return an integer or bool mask, not {mask.dtype}")
            self._sim.set_mask(i, np.ascontiguousarray(mask != 0, dtype=np.uint8))

    def _metrics(self) -> dict:
        return self._sim.metrics(self.robot)

    def _progress_of(self, metrics: dict) -> float:
        key, sign = PROGRESS.get(self.kind, (None, 0.0))
        return sign * metrics.get(key, 0.0) if key else 0.0

    def _observation(self) -> dict:
        return observe(self.observation_space, self._sim.observe(self.robot))

    def _info(self, metrics: dict) -> dict:
        info = {"t_secs": self._sim.time_secs, "metrics": metrics, "seed": self.seed_used}
        report = self.report()
        if report is not None:
            info.update(outcome=report["outcome"], reason=report["reason"], trace_sha256=report["trace_sha256"])
        return info
