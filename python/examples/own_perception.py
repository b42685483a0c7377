"""Your perception in the loop: a NumPy floor segmenter (the depth image's points near the
ground plane) replaces the segmentation model in scenes/mr_scenario2.ron; the map, A* and
the adaptive DWA run on its masks. The labels' run is shown beside it.

    python python/examples/own_perception.py [--seeds 0 1 2]
"""

import argparse
from pathlib import Path

import numpy as np

import roboloop

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "mr_scenario2.ron"


def floor_from_depth(frame: dict, height_m: float = 0.015) -> np.ndarray:
    """Floor where the depth image's point lies within `height_m` of the ground plane
    z = 0: every pixel back-projected through K (OpenCV axes: x right, y down, z ahead) and
    the camera's pose, as an RGB-D robot finds its floor without a network."""
    depth = frame["depth"].astype(np.float64)
    h, w = depth.shape
    k = frame["K"]
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    finite = np.isfinite(depth)
    z = np.where(finite, depth, 0.0)
    points = np.stack([(u - k[0, 2]) / k[0, 0] * z, (v - k[1, 2]) / k[1, 1] * z, z], axis=-1)
    pose = frame["world_from_camera"]
    world_z = points @ pose[2, :3] + pose[2, 3]
    return (finite & (np.abs(world_z) < height_m)).astype(np.uint8)


def main():
    p = argparse.ArgumentParser(description="a NumPy floor segmenter from depth drives the rover")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    for seed in p.parse_args().seeds:
        labels = roboloop.run(SCENE, seed=seed)
        ours = roboloop.run(SCENE, seed=seed, set={"robots[0].perception": "External"}, perception=floor_from_depth)
        print(
            f"seed {seed}: labels {labels['outcome']} ({labels['reason']}); "
            f"depth rule {ours['outcome']} ({ours['reason']}), mask IoU {ours['metrics']['mask_iou']:.3f}"
        )


if __name__ == "__main__":
    main()
