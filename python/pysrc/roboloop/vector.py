"""Gymnasium vector environments: several runs of one scenario stepped in parallel.

Two ways to run them (``make_vec(..., vectorization=)``):

- ``"threads"`` (`RoboloopVectorEnv`): one process; the worlds step on Rust threads
  (rayon) with the GIL released and their observations are filled in parallel. The
  cheapest way where the renderer draws in parallel (a GPU) or nothing renders.
- ``"processes"`` (`RoboloopProcessVectorEnv`): the worlds spread over worker processes
  (one per core at most), each stepping its share as above, the observations in shared
  memory. Mesa's llvmpipe has one rasterizer per process (per EGL display), taken under
  a lock by every context of the process, so the threads of one process rasterize one
  frame at a time; processes each have their own.
- ``"auto"`` (the default): processes when the scenario renders on a software rasterizer
  (the adapter's device type is ``Cpu``), threads otherwise.

Both reset with Gymnasium's next-step autoreset, give world ``i`` the seed ``seed + i``,
and draw an autoreset world's next seed from a generator seeded with its last seed, as
`RoboloopEnv.reset` does: the same seeds and actions give the same observations and
rewards either way.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import traceback
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.utils import seeding
from gymnasium.vector.utils import batch_space

from . import _native
from .env import PROGRESS, assignments, check_actions, pick_robot, reward_of, spaces_for, step_rewards

#: The ways `make_vec` can run its worlds.
VECTORIZATIONS = ("auto", "threads", "processes")


def requested_seeds(seed, episodes: int, make_seed: int | None, n: int) -> list[int] | None:
    """The worlds' seeds a reset asks for: ``seed`` (one per world, or ``seed + i``), else
    on the first episode make_vec's ``seed + i``, else None (the caller draws them)."""
    if isinstance(seed, (list, tuple)):
        seeds = [int(s) for s in seed]
    elif seed is not None:
        seeds = [int(seed) + i for i in range(n)]
    elif episodes == 0 and make_seed is not None:
        seeds = [int(make_seed) + i for i in range(n)]
    else:
        return None
    if len(seeds) != n:
        raise ValueError(f"{len(seeds)} seeds for {n} environments")
    return seeds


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
        self._rngs = [seeding.np_random()[0] for _ in range(num_envs)]
        self._into: dict[str, np.ndarray] | None = None

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        super().reset(seed=seed[0] if isinstance(seed, (list, tuple)) else seed)
        seeds = requested_seeds(seed, self._episodes, self._seed, self.num_envs)
        if seeds is None:
            seeds = [int(s) for s in self.np_random.integers(0, 2**63 - 1, self.num_envs)]
        if seed is not None:
            # As RoboloopEnv.reset(seed=s) seeds its own generator (its autoreset seeds).
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._episodes += 1
        if self._batch is None:
            self._batch = _native.Batch(self.scenario, seeds, self.robot, self._sets)
            self._waiting = np.array(self._batch.waiting(), dtype=bool)
        else:
            self._waiting = np.array(self._batch.reset_all(seeds), dtype=bool)
        self._ended = ~self._waiting
        self.seeds = seeds
        self._progress = self._progress_all()
        return self._observations(), {}

    def step(self, actions):
        if self._batch is None:
            raise RuntimeError("step() before reset(): call reset() first")
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"the actions have shape {actions.shape}; the action space is {self.action_space.shape}")
        return self._step_rows(check_actions(actions, self.single_action_space))

    def _step_rows(self, rows: np.ndarray):
        """`step` on actions already checked and clipped (`check_actions`)."""
        # Next-step autoreset: a run that ended on the previous step starts again now.
        restart = self._ended.copy()
        for i in np.flatnonzero(restart):
            self.seeds[i] = int(self._rngs[i].integers(0, 2**63 - 1))
            self._waiting[i] = self._batch.reset(int(i), self.seeds[i])
            self._progress[i] = self._progress_of(int(i))
        active = self._waiting & ~restart
        stepped = self._batch.step(self.command, np.ascontiguousarray(rows), active.tolist())
        self._waiting[active] = np.array(stepped, dtype=bool)[active]
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        success = np.zeros(self.num_envs, dtype=bool)
        for i in np.flatnonzero(active & ~self._waiting):
            cut = self._batch.truncated(int(i))
            truncated[i], terminated[i] = cut, not cut
            success[i] = not cut and (self.report(int(i)) or {}).get("outcome") == "success"
        now = self._progress_all()
        rewards = np.where(active, step_rewards(self._reward, now - self._progress, success, terminated & ~success), 0.0)
        self._progress = np.where(active, now, self._progress)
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
        return float(self._progress_all()[i])

    def _progress_all(self) -> np.ndarray:
        key, sign = PROGRESS.get(self.kind, (None, 0.0))
        if key is None:
            return np.zeros(self.num_envs)
        return sign * np.array(self._batch.metric_all(key))

    def _observations(self):
        # One native call fills every world's arrays in parallel (see Batch.observe_all),
        # or the arrays a processes environment shares (`_into`, see `_worker`).
        if self._into is not None:
            self._batch.observe_into(self._into)
            return self._into
        stacked = self._batch.observe_all()
        return {k: stacked[k] for k in self.single_observation_space.spaces}


#: How long a process spins on a bell slot before it sleeps on its pipe, by default:
#: longer than a small world's step (about 1.3 ms for the rover world on a 2-core AMD EPYC
#: virtual machine), so that in a steady loop nobody sleeps. Each process has a core of
#: its own (one process per core at most).
SPIN_SECONDS = 0.002

#: A worker's four bell slots: the parent's step number, the worker's answer (the step
#: number, negative when the step failed and the error is on the pipe), and whether each
#: side sleeps on its pipe (then the other sends it a wake-up there).
REQUEST, DONE, WORKER_ASLEEP, PARENT_ASLEEP = range(4)
SLOTS = 4


def _ring(slots: np.ndarray, base: int, index: int, value: int, conn, asleep: int) -> None:
    """Writes a bell slot, then wakes the other side if it sleeps on the pipe."""
    _native.bell_store(slots, base + index, value)
    if _native.bell_load(slots, base + asleep):
        try:
            conn.send(("wake", None))
        except OSError:  # the other side has gone: its wait, or the caller's, says so
            pass


def _wait(slots: np.ndarray, base: int, index: int, target: int, conn, asleep: int, spin: float):
    """Waits for bell slot ``index`` to reach ``target`` (or ``-target``): spins for
    ``spin`` seconds, then announces that it sleeps and blocks on the pipe. Returns the
    slot's value, or the first message from the pipe that is not a wake-up."""
    value = _native.bell_wait(slots, base + index, target, spin)
    if abs(value) == target:
        return value
    _native.bell_store(slots, base + asleep, 1)
    try:
        while True:
            # The other side writes the slot, then reads the announcement; this side
            # announces, then reads the slot (both sequentially consistent): one of the
            # two sees the other, so a wake-up is never missed.
            value = _native.bell_load(slots, base + index)
            if abs(value) == target:
                return value
            message = conn.recv()
            if message[0] != "wake":
                return message
    finally:
        _native.bell_store(slots, base + asleep, 0)


def _worker(
    conn, lo: int, hi: int, total: int, args: dict, buffers: dict, layout: dict, bell, w: int, spin: float
) -> None:
    """A worker process: worlds ``lo..hi`` of the vector, as a `RoboloopVectorEnv` of its
    own that writes its observations straight into the shared buffers. Steps come through
    its bell slots; everything else through its pipe."""
    rows = {k: np.frombuffer(buffers[k], dtype).reshape((total, *shape))[lo:hi] for k, (shape, dtype) in layout.items()}
    slots, base = np.frombuffer(bell, dtype=np.int64), SLOTS * w
    try:
        venv = RoboloopVectorEnv(num_envs=hi - lo, **args)
        venv._into = {k: rows[k] for k in venv.single_observation_space.spaces}
        conn.send(("ok", None))
    except Exception:  # noqa: BLE001
        conn.send(("error", traceback.format_exc()))
        return
    step = 0
    while True:
        try:
            got = _wait(slots, base, REQUEST, step + 1, conn, WORKER_ASLEEP, spin)
        except EOFError:  # the parent has gone
            return
        if not isinstance(got, tuple):
            step += 1
            try:
                _, r, terminated, truncated, _ = venv._step_rows(rows["_actions"])
                rows["_results"][:, 0] = r
                rows["_results"][:, 1] = terminated
                rows["_results"][:, 2] = truncated
                done = step
            except Exception:  # noqa: BLE001 (every error goes back to the parent, named)
                conn.send(("error", traceback.format_exc()))
                done = -step
            _ring(slots, base, DONE, done, conn, PARENT_ASLEEP)
            continue
        command, arg = got
        if command == "close":
            conn.close()
            return
        try:
            if command == "reset":
                venv.reset(seed=arg)  # the observations land in the shared rows
                conn.send(("ok", None))
            elif command == "seeds":
                conn.send(("ok", list(venv.seeds)))
            elif command == "report":
                conn.send(("ok", venv.report(arg)))
            else:
                raise ValueError(f"unknown command {command!r}")
        except Exception:  # noqa: BLE001 (every error goes back to the parent, named)
            conn.send(("error", traceback.format_exc()))


class RoboloopProcessVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` runs of one scenario spread over this process and worker processes
    (one process per core at most), each stepping its share as a `RoboloopVectorEnv`;
    observations come back through shared memory (see `roboloop.make_vec`). Episodes
    that end are reset on the next ``step``. Worker processes are spawned: a script that
    makes one needs the ``if __name__ == "__main__":`` guard, as for any spawned Python
    worker."""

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
        workers: int | None = None,
        spin_seconds: float = SPIN_SECONDS,
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, not {num_envs}")
        if not 0.0 <= spin_seconds < float("inf"):
            raise ValueError(f"spin_seconds must be finite and at least 0, not {spin_seconds}")
        self._spin = float(spin_seconds)
        count = max(1, min(num_envs, workers or os.cpu_count() or 1))
        bounds = np.linspace(0, num_envs, count + 1).round().astype(int)
        self._ranges = list(zip(bounds[:-1].tolist(), bounds[1:].tolist()))
        # The first share steps in this process, while the workers step theirs: one core
        # each, and the wait for the workers overlaps this process's own work. It also
        # checks the arguments and gives the spaces.
        lo, hi = self._ranges[0]
        local = RoboloopVectorEnv(scenario, hi - lo, robot=robot, set=set, action=action, reward=reward)
        self._local = local
        self.scenario, self.robots, self.robot, self.kind = local.scenario, local.robots, local.robot, local.kind
        self.single_action_space = local.single_action_space
        self.single_observation_space = local.single_observation_space
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.num_envs = num_envs
        self._seed = seed
        self._episodes = 0
        ctx = mp.get_context("spawn")
        layout = {k: (sp.shape, sp.dtype) for k, sp in self.single_observation_space.spaces.items()}
        layout["_actions"] = (self.single_action_space.shape, np.dtype(np.float64))
        layout["_results"] = ((3,), np.dtype(np.float64))
        buffers = {
            k: ctx.RawArray("B", max(1, num_envs * int(np.prod(shape)) * dtype.itemsize))
            for k, (shape, dtype) in layout.items()
        }
        self._shared = {
            k: np.frombuffer(buffers[k], dtype, count=num_envs * int(np.prod(shape))).reshape((num_envs, *shape))
            for k, (shape, dtype) in layout.items()
        }
        local._into = {k: self._shared[k][lo:hi] for k in self.single_observation_space.spaces}
        args = dict(scenario=self.scenario, robot=self.robot, set=dict(set or {}), action=action, reward=reward)
        bell = ctx.RawArray("q", SLOTS * max(1, count - 1))
        self._slots = np.frombuffer(bell, dtype=np.int64)
        self._step_number = 0
        self._conns, self._procs = [], []
        for w, (lo, hi) in enumerate(self._ranges[1:]):
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker, args=(child, lo, hi, num_envs, args, buffers, layout, bell, w, self._spin), daemon=True
            )
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)
        self._obs = None
        try:
            self._answers()  # each worker has opened its share (or says why not)
        except RuntimeError:
            self.close_extras()
            raise

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        super().reset(seed=seed[0] if isinstance(seed, (list, tuple)) else seed)
        # None: each worker draws its worlds' seeds itself.
        seeds = requested_seeds(seed, self._episodes, self._seed, self.num_envs)
        self._episodes += 1
        parts = [None if seeds is None else seeds[lo:hi] for lo, hi in self._ranges]
        self._send([("reset", part) for part in parts[1:]])
        self._local.reset(seed=parts[0])
        self._answers()
        self._obs = self._observations()
        return self._obs, {}

    def step(self, actions):
        if self._obs is None:
            raise RuntimeError("step() before reset(): call reset() first")
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"the actions have shape {actions.shape}; the action space is {self.action_space.shape}")
        self._shared["_actions"][...] = check_actions(actions, self.single_action_space)
        self._step_number += 1
        for w, conn in enumerate(self._conns):
            _ring(self._slots, SLOTS * w, REQUEST, self._step_number, conn, WORKER_ASLEEP)
        hi = self._ranges[0][1]
        _, r, terminated, truncated, _ = self._local._step_rows(self._shared["_actions"][:hi])
        results = self._shared["_results"]
        results[:hi, 0], results[:hi, 1], results[:hi, 2] = r, terminated, truncated
        # This process's share is copied out while the workers finish theirs.
        obs = {k: np.empty_like(self._shared[k]) for k in self.single_observation_space.spaces}
        for k, rows in obs.items():
            rows[:hi] = self._shared[k][:hi]
        for w in range(len(self._conns)):
            self._stepped(w)
        for k, rows in obs.items():
            rows[hi:] = self._shared[k][hi:]
        self._obs = obs
        return self._obs, results[:, 0].copy(), results[:, 1] != 0, results[:, 2] != 0, {}

    def render(self):
        if self._obs is None or "color" not in self._obs:
            return None
        return tuple(self._obs["color"])

    def close_extras(self, **kwargs):
        for conn in self._conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
        self._conns, self._procs = [], []

    @property
    def seeds(self) -> list[int]:
        """Each world's current run seed."""
        self._send([("seeds", None)] * len(self._conns))
        return list(self._local.seeds) + [s for part in self._answers() for s in part]

    def report(self, i: int) -> dict | None:
        """Environment ``i``'s report once its run has ended (before its autoreset)."""
        if not 0 <= i < self.num_envs:
            raise IndexError(f"environment {i} of {self.num_envs}")
        for w, (lo, hi) in enumerate(self._ranges):
            if lo <= i < hi:
                if w == 0:
                    return self._local.report(i)
                self._conns[w - 1].send(("report", i - lo))
                return self._answer(w - 1)
        return None

    def _observations(self) -> dict:
        return {k: self._shared[k].copy() for k in self.single_observation_space.spaces}

    def _send(self, messages: list) -> None:
        for conn, message in zip(self._conns, messages):
            conn.send(message)

    def _answers(self) -> list:
        return [self._answer(w) for w in range(len(self._conns))]

    def _stepped(self, w: int) -> None:
        """Waits for worker ``w`` to finish the step (its bell), or raises its error."""
        try:
            got = _wait(self._slots, SLOTS * w, DONE, self._step_number, self._conns[w], PARENT_ASLEEP, self._spin)
        except EOFError:
            self._exited(w)
        if isinstance(got, tuple):  # the worker's error, read before its bell
            self._check(w, *got)
        elif got < 0:  # the step failed: the error is on the pipe
            self._answer(w)

    def _answer(self, w: int):
        try:
            while (message := self._conns[w].recv())[0] == "wake":
                pass  # a wake-up sent while this process slept on an earlier step
        except EOFError:
            self._exited(w)
        return self._check(w, *message)

    def _check(self, w: int, status: str, value):
        if status == "error":
            raise RuntimeError(f"vector worker {w + 1} failed:\n{value}")
        return value

    def _exited(self, w: int):
        self._procs[w].join(timeout=1)
        raise RuntimeError(f"vector worker {w + 1} exited (exit code {self._procs[w].exitcode})") from None


#: Keywords of the processes vector environment that the threads one does not take.
PROCESS_ONLY = frozenset({"workers", "spin_seconds"})


def make(
    scenario: str | os.PathLike, num_envs: int, seed: int | None = None, vectorization: str = "auto", **kwargs: Any
) -> RoboloopVectorEnv | RoboloopProcessVectorEnv:
    """The vector environment `roboloop.make_vec` returns."""
    if vectorization not in VECTORIZATIONS:
        raise ValueError(f"vectorization {vectorization!r}: one of {', '.join(VECTORIZATIONS)}")
    if vectorization == "auto":
        probe = _native.Sim(os.fspath(scenario), seed, assignments(kwargs.get("set")))
        adapter = probe.adapter()
        probe.stop("probe")
        software = adapter is not None and adapter["device_type"] == "Cpu"
        vectorization = "processes" if software and num_envs > 1 else "threads"
    if vectorization == "processes":
        return RoboloopProcessVectorEnv(scenario, num_envs, seed=seed, **kwargs)
    only_processes = sorted(set(kwargs) & PROCESS_ONLY)
    if only_processes:
        raise TypeError(
            f"make_vec(vectorization={vectorization!r}) steps its worlds in this process: "
            f"{', '.join(only_processes)} applies to vectorization='processes' only"
        )
    return RoboloopVectorEnv(scenario, num_envs, seed=seed, **kwargs)
