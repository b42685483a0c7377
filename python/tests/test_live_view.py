"""`roboloop run SCENE --live`: a WebSocket client on loopback (`websockets`, from PyPI)
speaks Foxglove's protocol to it, subscribes, and receives a camera frame and a
transform; the run paces itself to the wall clock."""

from __future__ import annotations

import base64
import json
import struct
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

from live_client import receive  # noqa: E402
from test_env import SCENES, cli_binary  # noqa: E402


def test_a_websocket_client_receives_a_frame_and_a_transform(tmp_path):
    pace = 2.0
    run = subprocess.Popen(
        [str(cli_binary()), "run", str(SCENES / "mr_go_to_goal.ron"), "--seed", "1", "--live", "--port", "0",
         "--pace", str(pace), "--out", str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = run.stderr.readline()
        assert line.startswith("live view at ws://127.0.0.1:"), line
        url = line.split()[3]
        got = receive(url, ["/tf", "/rover/camera/colour"])
    finally:
        out, err = run.communicate(timeout=60)
    assert run.returncode == 0, err
    assert got["serverInfo"]["op"] == "serverInfo" and got["serverInfo"]["supportedEncodings"] == ["json"]
    topics = {c["topic"]: c for c in got["advertise"]["channels"]}
    assert topics["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert topics["/rover/camera/colour"]["encoding"] == "json"
    _, tf = got["/tf"]
    rover = [x for x in tf["transforms"] if x["child_frame_id"] == "rover"][0]
    assert rover["parent_frame_id"] == "world"
    # Near the start, (-1.2, -0.1), at most a few cm into the run.
    assert abs(rover["translation"]["x"] + 1.2) < 0.5 and abs(rover["translation"]["y"] + 0.1) < 0.2
    _, image = got["/rover/camera/colour"]
    png = base64.b64decode(image["data"])
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", png[16:24]) == (160, 120)
    (tmp_path / "live_frame.png").write_bytes(png)
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["outcome"] == "success"
    # Paced: the wall clock cannot run ahead of simulated time / pace.
    assert report["wall_time_secs"] >= report["sim_time_secs"] / pace * 0.95
