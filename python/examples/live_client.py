"""A minimal Foxglove WebSocket client for `roboloop run SCENE --live`: subscribes to the
transforms and a camera, prints what arrives, and saves the first camera image as PNG.

    roboloop run scenes/mr_go_to_goal.ron --live &      # ws://127.0.0.1:8765
    python python/examples/live_client.py --url ws://127.0.0.1:8765 --save frame.png

Foxglove itself connects the same way (Open connection -> Foxglove WebSocket).
"""

from __future__ import annotations

import argparse
import base64
import json
import struct

from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.websocket.v1"


def receive(url: str, topics: list[str], timeout: float = 20.0) -> dict:
    """Connects, subscribes to `topics`, and returns the first message of each:
    topic -> (log time ns, decoded JSON); also 'serverInfo' and 'advertise'."""
    out: dict = {}
    with connect(url, subprotocols=[SUBPROTOCOL], open_timeout=timeout) as ws:
        if ws.subprotocol != SUBPROTOCOL:
            raise RuntimeError(f"the server chose subprotocol {ws.subprotocol!r}")
        out["serverInfo"] = json.loads(ws.recv(timeout))
        out["advertise"] = json.loads(ws.recv(timeout))
        channels = {c["topic"]: c for c in out["advertise"]["channels"]}
        missing = [t for t in topics if t not in channels]
        if missing:
            raise RuntimeError(f"not advertised: {missing}; the server has {sorted(channels)}")
        subs = [{"id": i, "channelId": channels[t]["id"]} for i, t in enumerate(topics)]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        while not all(t in out for t in topics):
            message = ws.recv(timeout)
            if isinstance(message, str):
                continue
            opcode, sub, t_ns = struct.unpack("<BIQ", message[:13])
            if opcode == 1 and topics[sub] not in out:
                out[topics[sub]] = (t_ns, json.loads(message[13:]))
    return out


def main():
    p = argparse.ArgumentParser(description="a Foxglove WebSocket client for roboloop --live")
    p.add_argument("--url", default="ws://127.0.0.1:8765")
    p.add_argument("--camera", default="/rover/camera/colour", help="the image topic to save")
    p.add_argument("--save", default="live_frame.png", help="where to write the first image")
    a = p.parse_args()
    got = receive(a.url, ["/tf", a.camera])
    t_tf, tf = got["/tf"]
    for x in tf["transforms"]:
        tr = x["translation"]
        print(f"t={t_tf * 1e-9:.3f} s  {x['parent_frame_id']} -> {x['child_frame_id']}: "
              f"({tr['x']:.3f}, {tr['y']:.3f}, {tr['z']:.3f})")
    t_img, img = got[a.camera]
    with open(a.save, "wb") as f:
        f.write(base64.b64decode(img["data"]))
    print(f"t={t_img * 1e-9:.3f} s  {a.camera}: {img['format']} image saved to {a.save}")


if __name__ == "__main__":
    main()
