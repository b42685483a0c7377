"""Your controller in the loop: a proportional heading controller in Python drives the
rover of scenes/mr_go_to_goal.ron along hand-placed waypoints to its goal.

    python python/examples/pd_controller.py [--seed 2]
"""

import argparse
from pathlib import Path

import numpy as np

import roboloop

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "mr_go_to_goal.ron"
ROUTE = [(-0.5, -0.12), (0.0, -0.35), (0.5, -0.15), (1.2, 0.1)]


def main():
    p = argparse.ArgumentParser(description="a Python PD controller drives the rover")
    p.add_argument("--seed", type=int, default=2)
    seed = p.parse_args().seed
    env = roboloop.make(SCENE, set={"robots[0].controller": {"External": {"rate_hz": 30.0}}})
    obs, info = env.reset(seed=seed)
    k, previous, total = 0, 0.0, 0.0
    while True:
        x, y = obs["pose"][:2]
        yaw = 2.0 * np.arctan2(obs["pose"][5], obs["pose"][6])
        while k + 1 < len(ROUTE) and np.hypot(ROUTE[k][0] - x, ROUTE[k][1] - y) < 0.08:
            k += 1
        e = (np.arctan2(ROUTE[k][1] - y, ROUTE[k][0] - x) - yaw + np.pi) % (2 * np.pi) - np.pi
        # P on the heading error, D on its change; slow down while turning.
        omega = np.clip(2.5 * e + 0.02 * (e - previous) * 30.0, -2.0, 2.0)
        previous = e
        obs, reward, terminated, truncated, info = env.step(np.array([0.3 * max(np.cos(e), 0.0), omega]))
        total += reward
        if terminated or truncated:
            break
    print(f"{info['outcome']}: {info['reason']}; progress reward {total:.3f} m, "
          f"collisions {info['metrics']['collisions']:.0f}, trace {info['trace_sha256'][:12]}")


if __name__ == "__main__":
    main()
