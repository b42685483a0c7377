"""roboloop from Python: Gymnasium environments over any scenario, with your own
controller (``controller: External``) or perception (``perception: External``) in the
loop.

>>> import roboloop
>>> env = roboloop.make("scenes/mr_go_to_goal.ron", seed=3,
...                     set={"robots[0].controller": {"External": {"rate_hz": 30.0}}})
>>> obs, info = env.reset()
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

`make` gives one environment (`RoboloopEnv`), `make_vec` a vector of them stepped in
parallel (`RoboloopVectorEnv` on threads, `RoboloopProcessVectorEnv` on worker
processes); `Sim` is the native run underneath (advance, masks,
commands, frames), for loops that are not Gymnasium's.
"""

from __future__ import annotations

import json
import os
from typing import Any, Callable

# As the `roboloop` binary does: llvmpipe rasterizes on the calling thread unless the
# caller says otherwise. At the cameras' sizes its worker threads cost more in hand-offs
# than they save, and each world of a vector environment would bring its own set of them
# onto the same cores. Set before the first renderer opens (GPU drivers ignore it).
os.environ.setdefault("LP_NUM_THREADS", "0")

from ._native import Batch, Sim, __version__  # noqa: E402
from .env import RoboloopEnv  # noqa: E402
from . import vector  # noqa: E402
from .vector import RoboloopProcessVectorEnv, RoboloopVectorEnv  # noqa: E402

import gymnasium as _gym  # noqa: E402

# `gymnasium.make("roboloop/Scenario-v0", scenario=..., set=...)` works too.
_gym.register(id="roboloop/Scenario-v0", entry_point="roboloop.env:RoboloopEnv")

__all__ = ["Batch", "RoboloopProcessVectorEnv", "RoboloopEnv", "RoboloopVectorEnv", "Sim", "make", "make_vec", "run", "__version__"]


def make(scenario: str | os.PathLike, seed: int | None = None, robot: int | str | None = None, **kwargs: Any) -> RoboloopEnv:
    """A `gymnasium.Env` over robot ``robot`` (index or name; default: the first with an
    External controller) of ``scenario``. Keywords: ``set`` (``--set`` assignments as a
    dict), ``action`` (the command kind: velocity / wheels, quad_velocity /
    quad_position, twist), ``perception`` (frame dict -> mask, for perception: External),
    ``reward`` ("progress", "success", "none", a function (obs, info) -> float; default:
    the scenario's ``task.reward``, else progress), ``render_mode``."""
    return RoboloopEnv(scenario, seed=seed, robot=robot, **kwargs)


def make_vec(
    scenario: str | os.PathLike, num_envs: int, seed: int | None = None, vectorization: str = "auto", **kwargs: Any
) -> RoboloopVectorEnv | RoboloopProcessVectorEnv:
    """A `gymnasium.vector.VectorEnv` of ``num_envs`` runs of ``scenario`` (seeds
    ``seed``, ``seed + 1``, ...), stepped in parallel. ``vectorization``: "threads" (one
    process, Rust threads, the GIL released), "processes" (worker
    processes, up to one per core; each has its own software rasterizer) or "auto"
    (processes when the scenario renders on llvmpipe, else threads). Keywords as for
    `make`, but for ``perception`` and ``render_mode``; with processes, also ``workers``
    (at most this many processes) and ``spin_seconds`` (how long a process waiting for a
    step spins before it sleeps; 0 never spins). Worker processes are spawned: a script
    that makes them needs the ``if __name__ == "__main__":`` guard."""
    return vector.make(scenario, num_envs, seed=seed, vectorization=vectorization, **kwargs)


def run(
    scenario: str | os.PathLike,
    seed: int | None = None,
    set: dict | None = None,  # noqa: A002 (the CLI's name)
    perception: Callable[[dict], Any] | None = None,
) -> dict:
    """Runs ``scenario`` to its end and returns its report, as ``roboloop run`` does. With
    ``perception`` (frame dict -> (H, W) mask), robots with ``perception: External`` use
    its masks; the controllers are the scenario's own."""
    import numpy as np

    from .env import assignments

    sim = Sim(os.fspath(scenario), seed, assignments(set))
    while (need := sim.advance()) is not None:
        what, robot = need
        if what == "command" or perception is None:
            raise RuntimeError(
                f"robot {robot} waits for a {what}: run() supplies masks from perception=fn only; "
                "drive External controllers with make()"
            )
        frame = sim.frame(robot)
        sim.set_mask(robot, np.ascontiguousarray(np.asarray(perception(frame)) != 0, dtype=np.uint8))
    return json.loads(sim.report())
