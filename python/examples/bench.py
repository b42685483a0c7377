"""What the Python layer costs, and what a vector environment gains.

    python python/examples/bench.py [--seconds 20]

Three ways to run the same rover world (scenes/mr_go_to_goal.ron: 240 Hz physics, a
160 x 120 camera at 30 Hz, commands at 30 Hz) for the same simulated time:

1. `rust`: the Rust loop alone, the scenario's own GoToGoal controller (`roboloop.run`);
2. `native`: the Rust loop with the External controller, fed the same constant command
   through the bare `Sim` (advance, set_command: the Rust loop doing the env's work);
3. `env`: `RoboloopEnv.step` with that command, full observations (frames as NumPy
   arrays, metrics) every step;
4. `make_vec(..., 1)` and `make_vec(..., 2)`, both ways: `threads` (one process, Rust
   threads) and `processes` (a worker process per world).

Each is timed `--repeats` times and the fastest kept; the processes vector environment's
one and two worlds are also alternated round by round, and each round's ratio printed. It also measures the machine's own
ceiling for two cores: two processes of pure Python arithmetic against one (on a shared
virtual machine two vCPUs need not give 2x). Figures on one machine and in one run only
are comparable.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import roboloop
import roboloop.env

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "mr_go_to_goal.ron"
EXTERNAL = {"robots[0].controller": {"External": {"rate_hz": 30.0}}}


def far_goal(seconds: float) -> dict:
    # A goal nobody reaches, so that every run lasts `seconds`.
    return {
        "duration_secs": seconds,
        "robots[0].task.time_limit_secs": seconds,
        "robots[0].task.goal.position_m": [30.0, 0.0],
        "robots[0].task.fail_on_collision": False,
    }


def rust(seconds: float) -> float:
    t = time.perf_counter()
    report = roboloop.run(SCENE, seed=1, set=far_goal(seconds))
    wall = time.perf_counter() - t
    assert abs(report["sim_time_secs"] - seconds) < 1e-6, report["reason"]
    return wall


def native(seconds: float) -> float:
    sets = roboloop.env.assignments({**far_goal(seconds), **EXTERNAL})
    t = time.perf_counter()
    sim = roboloop.Sim(str(SCENE), 1, sets)
    action = np.array([0.15, 0.4])
    while sim.advance() is not None:
        sim.set_command(0, "velocity", action)
    wall = time.perf_counter() - t
    assert abs(sim.time_secs - seconds) < 1e-6
    return wall


def env(seconds: float) -> float:
    e = roboloop.make(SCENE, set={**far_goal(seconds), **EXTERNAL}, reward="progress")
    t = time.perf_counter()
    e.reset(seed=1)
    action = np.array([0.15, 0.4], dtype=np.float32)
    done = False
    while not done:
        _, _, terminated, truncated, info = e.step(action)
        done = terminated or truncated
    wall = time.perf_counter() - t
    assert abs(info["t_secs"] - seconds) < 1e-6
    return wall


def vec(seconds: float, n: int, vectorization: str) -> float:
    # Steady-state steps only: the workers' start-up (spawn, import, the first renderer
    # and its shaders) and the reset (opening the worlds) are left out.
    v = roboloop.make_vec(SCENE, n, set={**far_goal(seconds), **EXTERNAL}, vectorization=vectorization)
    v.reset(seed=1)
    t = time.perf_counter()
    actions = np.tile(np.array([0.15, 0.4], dtype=np.float32), (n, 1))
    steps = int(round(seconds * 30.0))
    for _ in range(steps):
        v.step(actions)
    wall = time.perf_counter() - t
    v.close()
    return wall


def ceiling() -> float:
    """Two CPU-bound processes' throughput against one's."""
    code = "s = 0\nfor i in range(20_000_000): s += i"
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True)
    one = time.perf_counter() - t
    t = time.perf_counter()
    for p in [subprocess.Popen([sys.executable, "-c", code]) for _ in range(2)]:
        p.wait()
    return 2 * one / (time.perf_counter() - t)


def cpu(f, *args) -> float:
    """The process's CPU seconds (every thread) over one call of `f`: steadier than the
    wall clock on a shared machine, where other tenants' load stretches wall time."""
    t = time.process_time()
    f(*args)
    return time.process_time() - t


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    p.add_argument("--repeats", type=int, default=3, help="timings per variant (the fastest is kept)")
    a = p.parse_args()
    s = a.seconds
    best = lambda f, *args: min(f(*args) for _ in range(a.repeats))  # noqa: E731
    r, n, e = best(rust, s), best(native, s), best(env, s)
    t1, t2 = best(vec, s, 1, "threads"), best(vec, s, 2, "threads")
    # One world and two alternated round by round: each round's ratio sees the same
    # stretch of a shared machine's load (its median is the steadier figure).
    rounds = [(vec(s, 1, "processes"), vec(s, 2, "processes")) for _ in range(a.repeats)]
    p1, p2 = min(r[0] for r in rounds), min(r[1] for r in rounds)
    paired = sorted(2 * one / two for one, two in rounds)
    c = max(ceiling() for _ in range(a.repeats))
    nc = min(cpu(native, s) for _ in range(a.repeats))
    ec = min(cpu(env, s) for _ in range(a.repeats))
    print(f"simulated {s:.1f} s per world, fastest of {a.repeats}")
    print(f"rust  (roboloop.run, 1 world):  {r:.3f} s wall")
    print(f"native (Sim, External command): {n:.3f} s wall")
    print(
        f"env   (RoboloopEnv.step):       {e:.3f} s wall  ({100 * (e / n - 1):+.1f} % against native, "
        f"{100 * (e / r - 1):+.1f} % against rust)"
    )
    print("make_vec, steps after the reset:")
    for name, v1, v2 in (("threads", t1, t2), ("processes", p1, p2)):
        print(f"  {name:9}, 1 world:  {v1:.3f} s wall")
        print(
            f"  {name:9}, 2 worlds: {v2:.3f} s wall  ({2 * v1 / v2:.2f}x the steps/s of its 1 world, "
            f"{2 * t1 / v2:.2f}x threads' 1 world)"
        )
    print(
        f"  processes, 2 worlds against 1, round by round: {', '.join(f'{x:.2f}x' for x in paired)} "
        f"(median {paired[len(paired) // 2]:.2f}x)"
    )
    print(f"CPU time: native {nc:.3f} s, env {ec:.3f} s ({100 * (ec / nc - 1):+.1f} %)")
    print(f"two processes of pure Python:   {c:.2f}x the throughput of one (this machine's ceiling)")


if __name__ == "__main__":
    main()
