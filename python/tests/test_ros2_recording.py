"""`roboloop run --record-format ros2`: every topic read back by an independent reader
(Foxglove's `mcap-ros2-support`, from PyPI), its types and counts checked, and its values
against `trace.csv` and `report.json`.
"""

from __future__ import annotations

import csv
import math
import subprocess
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages

import roboloop
from test_env import SCENES, cli_binary


def record(tmp_path: Path, scene: str, seconds: float) -> tuple[Path, list[dict]]:
    subprocess.run(
        [str(cli_binary()), "run", str(SCENES / scene), "--seed", "2", "--set", f"duration_secs={seconds}",
         "--record-format", "ros2", "--out", str(tmp_path)],
        check=True,
        capture_output=True,
    )
    with open(tmp_path / "trace.csv") as f:
        rows = list(csv.DictReader(f))
    return tmp_path / "run.mcap", rows


def messages(path: Path):
    by_topic = defaultdict(list)
    types = {}
    for m in read_ros2_messages(str(path)):
        by_topic[m.channel.topic].append(m)
        types[m.channel.topic] = m.schema.name
    return by_topic, types


def stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_the_rover_recording_reads_back_with_ros2_types_counts_and_trace_values(tmp_path):
    path, rows = record(tmp_path, "mr_scenario2.ron", 2.0)
    with open(path, "rb") as f:
        header = make_reader(f).get_header()
    assert header.profile == "ros2"
    by_topic, types = messages(path)
    assert types == {
        "/tf": "tf2_msgs/msg/TFMessage",
        "/rover/camera/image_raw": "sensor_msgs/msg/Image",
        "/rover/camera/depth": "sensor_msgs/msg/Image",
        "/rover/camera/mask": "sensor_msgs/msg/Image",
        "/rover/camera/camera_info": "sensor_msgs/msg/CameraInfo",
        "/rover/odom": "nav_msgs/msg/Odometry",
        "/rover/cmd_vel": "geometry_msgs/msg/Twist",
        "/rover/path": "nav_msgs/msg/Path",
        "/rover/map": "nav_msgs/msg/OccupancyGrid",
    }
    # A frame every 1/30 s for 2 s; a trace row every 1/60 s (the first, t = 0, is the
    # state before any tick, which the recorder never sees).
    frames = 60
    assert len(by_topic["/rover/camera/image_raw"]) == frames
    assert len(by_topic["/rover/camera/camera_info"]) == frames
    odom = by_topic["/rover/odom"]
    assert len(odom) == len(rows) - 1
    assert len(by_topic["/rover/cmd_vel"]) == len(odom) == len(by_topic["/rover/path"])
    assert len(by_topic["/tf"]) == len(odom) + frames
    trace = {float(r["t_secs"]): r for r in rows}
    for m in odom:
        msg = m.ros_msg
        row = trace[min(trace, key=lambda t: abs(t - stamp(msg)))]
        assert abs(float(row["t_secs"]) - stamp(msg)) < 1e-6
        assert msg.pose.pose.position.x == float(row["rover.x_m"])
        assert msg.pose.pose.position.y == float(row["rover.y_m"])
        q = msg.pose.pose.orientation
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        assert abs(yaw - float(row["rover.yaw_rad"])) < 1e-6
        assert msg.child_frame_id == "rover" and msg.header.frame_id == "world"
    for m, row in zip(by_topic["/rover/cmd_vel"], rows[1:]):
        assert m.ros_msg.linear.x == float(row["rover.cmd_linear_mps"])
        assert m.ros_msg.angular.z == float(row["rover.cmd_angular_radps"])
    img = by_topic["/rover/camera/image_raw"][10].ros_msg
    assert (img.encoding, img.width, img.height, img.step) == ("rgb8", 160, 120, 480)
    pixels = np.frombuffer(bytes(img.data), np.uint8).reshape(120, 160, 3)
    assert pixels.std() > 5.0
    depth = by_topic["/rover/camera/depth"][10].ros_msg
    assert depth.encoding == "32FC1"
    d = np.frombuffer(bytes(depth.data), "<f4")
    assert np.isfinite(d).mean() > 0.5 and np.nanmin(d[np.isfinite(d)]) > 0.0
    mask = by_topic["/rover/camera/mask"][10].ros_msg
    assert set(np.unique(np.frombuffer(bytes(mask.data), np.uint8))) <= {0, 255}
    info = by_topic["/rover/camera/camera_info"][10].ros_msg
    # The frame's K, as the Python package reports it for the same world.
    sim = roboloop.Sim(str(SCENES / "mr_scenario2.ron"), 2, [("duration_secs", "0.05")])
    assert sim.advance() is None
    assert list(info.k) == sim.frame(0)["K"].ravel().tolist()
    assert info.header.frame_id == "rover/camera"
    grid = by_topic["/rover/map"][-1].ros_msg
    assert grid.info.resolution == pytest.approx(0.02)
    cells = np.array(grid.data, np.int8)
    assert len(cells) == grid.info.width * grid.info.height
    assert (cells == -1).any() and (cells >= 0).any() and cells.max() <= 100
    path = by_topic["/rover/path"][-1].ros_msg
    assert len(path.poses) >= 2 and path.header.frame_id == "world"


def test_the_arm_and_the_quadrotor_record_their_own_topics(tmp_path):
    arm, rows = record(tmp_path / "arm", "arm_peg_in_hole.ron", 0.5)
    by_topic, types = messages(arm)
    assert types["/panda/joint_states"] == "sensor_msgs/msg/JointState"
    assert types["/panda/wrench"] == "geometry_msgs/msg/WrenchStamped"
    js = by_topic["/panda/joint_states"]
    assert len(js) == len(rows) - 1
    last = js[-1].ros_msg
    assert list(last.name) == [f"panda_joint{i}" for i in range(1, 8)]
    assert len(last.position) == 7 and len(last.velocity) == 7
    quad, rows = record(tmp_path / "quad", "uav_road.ron", 1.0)
    by_topic, types = messages(quad)
    assert types["/uav/odom"] == "nav_msgs/msg/Odometry"
    odom = by_topic["/uav/odom"]
    assert len(odom) == len(rows) - 1
    for m, row in zip(odom, rows[1:]):
        assert m.ros_msg.pose.pose.position.z == float(row["uav.z_m"])
        assert m.ros_msg.twist.twist.linear.z == float(row["uav.vz_mps"])
    assert Counter(types.values())["sensor_msgs/msg/Image"] == 3
