"""The Python package: Gymnasium's checker on each robot kind, a Python controller and a
NumPy perception in the loop, determinism, the vector environment, and bad input.

Run from the repository root (``.ci/run`` does): ``python -m pytest python/tests``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import roboloop

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "scenes"
EXTERNAL = lambda hz: {"External": {"rate_hz": hz}}  # noqa: E731
ROVER = {"robots[0].controller": EXTERNAL(30.0)}
FLOOR = 1  # SemanticClass::Floor's id


def rover_env(**kw) -> roboloop.RoboloopEnv:
    kw.setdefault("set", ROVER)
    return roboloop.make(SCENES / "mr_go_to_goal.ron", **kw)


@pytest.mark.parametrize(
    "scene, sets, render_mode",
    [
        ("mr_go_to_goal.ron", ROVER, "rgb_array"),
        ("uav_road.ron", {"robots[0].controller": EXTERNAL(40.0)}, "rgb_array"),
        # This arm has no camera (its hole estimates are seeded, not scanned).
        ("arm_peg_in_hole.ron", {"robots[0].controller": EXTERNAL(100.0)}, None),
    ],
)
def test_gymnasium_check_env_passes_for_each_robot_kind(scene, sets, render_mode):
    env = roboloop.make(SCENES / scene, seed=1, set=sets, render_mode=render_mode)
    check_env(env, skip_render_check=render_mode is None)
    env.close()


def pd_go_to(env: roboloop.RoboloopEnv, route, seed: int):
    """A proportional heading controller over `route`, in Python; returns the last info."""
    obs, info = env.reset(seed=seed)
    k = 0
    while True:
        x, y = obs["pose"][:2]
        qz, qw = obs["pose"][5], obs["pose"][6]
        yaw = 2.0 * np.arctan2(qz, qw)
        while k + 1 < len(route) and np.hypot(route[k][0] - x, route[k][1] - y) < 0.08:
            k += 1
        gx, gy = route[k]
        e = (np.arctan2(gy - y, gx - x) - yaw + np.pi) % (2 * np.pi) - np.pi
        action = np.array([0.3 * max(np.cos(e), 0.0), np.clip(2.5 * e, -2.0, 2.0)], dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info, terminated, truncated


def test_a_python_pd_controller_drives_mr_go_to_goal_to_its_goal():
    env = rover_env()
    route = [(-0.5, -0.12), (0.0, -0.35), (0.5, -0.15), (1.2, 0.1)]
    info, terminated, truncated = pd_go_to(env, route, seed=2)
    assert terminated and not truncated, info
    assert info["outcome"] == "success", info["reason"]
    assert info["metrics"]["collisions"] == 0.0


def labels_as_floor(frame: dict) -> np.ndarray:
    """A NumPy "model": the floor wherever the labels say floor."""
    return (frame["labels"] == FLOOR).astype(np.uint8)


def test_a_numpy_perception_drives_mr_scenario2_like_the_labels():
    scene = SCENES / "mr_scenario2.ron"
    labels = roboloop.run(scene, seed=3)
    ours = roboloop.run(scene, seed=3, set={"robots[0].perception": "External"}, perception=labels_as_floor)
    assert labels["outcome"] == "success", labels["reason"]
    assert ours["outcome"] == labels["outcome"], ours["reason"]
    # Masks equal to the labels' make the same run, bit for bit.
    assert ours["trace_sha256"] == labels["trace_sha256"]
    assert ours["metrics"]["mask_iou"] == 1.0


def test_a_numpy_perception_in_the_gymnasium_env_is_called_for_every_frame():
    calls = []

    def perceive(frame):
        calls.append(frame["frames"])
        return labels_as_floor(frame)

    env = rover_env(set={**ROVER, "robots[0].perception": "External"}, perception=perceive)
    obs, _ = env.reset(seed=1)
    assert "mask" in obs and obs["mask"].shape == (120, 160)
    for _ in range(30):
        obs, *_ = env.step(np.array([0.1, 0.0], dtype=np.float32))
    # 30 Hz camera and 30 Hz control: one frame per step, and the first at reset.
    assert calls == list(range(1, 32))
    assert np.array_equal(obs["mask"], labels_as_floor({"labels": obs["labels"]}))


ACTIONS = np.random.default_rng(7).uniform([-0.2, -1.5], [0.4, 1.5], size=(240, 2)).astype(np.float32)


def stopped_digest(seed: int, nudge: float = 0.0) -> str:
    """Replays the actions (the first one `nudge` faster) on a fresh Sim, stops it, and
    returns its trace digest."""
    sim = roboloop.Sim(str(SCENES / "mr_go_to_goal.ron"), seed, [("robots[0].controller", json.dumps(EXTERNAL(30.0)))])
    for k, a in enumerate(ACTIONS):
        assert sim.advance() == ("command", 0)
        sim.set_command(0, "velocity", a.astype(np.float64) + (nudge if k == 0 else 0.0))
    assert sim.advance() == ("command", 0)
    sim.stop("replayed")
    return json.loads(sim.report())["trace_sha256"]


def test_same_seed_and_actions_give_the_same_digest_in_one_process_and_across_processes():
    a, b = stopped_digest(4), stopped_digest(4)
    assert a == b and len(a) == 64
    assert stopped_digest(4, nudge=1e-3) != a
    code = (
        "import sys; sys.path.insert(0, %r); import test_env; print(test_env.stopped_digest(4))"
        % str(Path(__file__).parent)
    )
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert other.stdout.strip() == a


def cli_binary() -> Path:
    explicit = os.environ.get("ROBOLOOP_BIN")
    for p in [explicit, ROOT / "target" / "debug" / "roboloop", ROOT / "target" / "release" / "roboloop"]:
        if p and Path(p).exists():
            return Path(p)
    raise AssertionError("no roboloop binary: build it (cargo build) or set ROBOLOOP_BIN")


def test_a_run_from_python_has_the_command_lines_digest(tmp_path):
    scene = SCENES / "mr_go_to_goal.ron"
    ours = roboloop.run(scene, seed=6, set={"duration_secs": 5.0})
    subprocess.run(
        [str(cli_binary()), "run", str(scene), "--seed", "6", "--set", "duration_secs=5.0", "--out", str(tmp_path)],
        check=True,
        capture_output=True,
    )
    cli = json.loads((tmp_path / "report.json").read_text())
    assert ours["trace_sha256"] == cli["trace_sha256"]
    assert ours["outcome"] == cli["outcome"]


def test_replaying_the_command_lines_commands_from_python_gives_its_digest(tmp_path):
    """The CLI drives with its own GoToGoal controller at 60 Hz; trace.csv holds each
    command (a row per 1/60 s). Python replays them through the External controller at
    the same rate, and the run is the CLI's, bit for bit."""
    import csv

    scene = SCENES / "mr_go_to_goal.ron"
    subprocess.run([str(cli_binary()), "run", str(scene), "--seed", "4", "--out", str(tmp_path)], check=True,
                   capture_output=True)
    cli = json.loads((tmp_path / "report.json").read_text())
    with open(tmp_path / "trace.csv") as f:
        rows = list(csv.DictReader(f))
    commands = [np.array([float(r["rover.cmd_linear_mps"]), float(r["rover.cmd_angular_radps"])]) for r in rows[1:]]
    env = rover_env(set={"robots[0].controller": EXTERNAL(60.0)})
    env.reset(seed=4)
    for c in commands:
        *_, terminated, truncated, info = env.step(c)
        if terminated or truncated:
            break
    assert info["outcome"] == cli["outcome"] == "success"
    assert info["trace_sha256"] == cli["trace_sha256"]


VECTORIZATIONS = ["threads", "processes"]


@pytest.mark.parametrize("vectorization", VECTORIZATIONS)
def test_the_vector_env_steps_each_world_as_a_single_env_would(vectorization):
    venv = roboloop.make_vec(SCENES / "mr_go_to_goal.ron", 2, set=ROVER, vectorization=vectorization)
    obs, _ = venv.reset(seed=[4, 9])
    assert obs["color"].shape == (2, 120, 160, 3)
    assert venv.action_space.shape == (2, 2)
    for a in ACTIONS[:60]:
        obs, rewards, terminated, truncated, _ = venv.step(np.stack([a, a]))
        assert not terminated.any() and not truncated.any()
    single = rover_env()
    single_obs, _ = single.reset(seed=9)
    for a in ACTIONS[:60]:
        single_obs, *_ = single.step(a)
    assert np.array_equal(obs["pose"][1], single_obs["pose"])
    assert np.array_equal(obs["color"][1], single_obs["color"])
    # Seeds 4 and 9 jitter the obstacles differently (the rover, driven blind, moves alike).
    assert not np.array_equal(obs["color"][0], obs["color"][1])


@pytest.mark.parametrize("vectorization", VECTORIZATIONS)
def test_the_vector_env_resets_an_ended_world_on_the_next_step(vectorization):
    venv = roboloop.make_vec(
        SCENES / "mr_go_to_goal.ron",
        2,
        set={**ROVER, "robots[0].task.time_limit_secs": 0.2},
        vectorization=vectorization,
    )
    venv.reset(seed=1)
    ended = None
    for step in range(10):
        _, _, terminated, truncated, _ = venv.step(np.zeros((2, 2), dtype=np.float32))
        if truncated.all():
            ended = step
            break
    assert ended == 5, ended  # 0.2 s at 30 Hz: the sixth command ends it
    _, rewards, terminated, truncated, _ = venv.step(np.zeros((2, 2), dtype=np.float32))
    assert not truncated.any() and not terminated.any() and (rewards == 0).all()
    with pytest.raises(ValueError, match="environment 1 has a NaN"):
        venv.step(np.array([[0.0, 0.0], [np.nan, 0.0]], dtype=np.float32))
    with pytest.raises(TypeError, match="float array"):
        venv.step(np.zeros((2, 2), dtype=np.int64))
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        venv.step(np.zeros((3, 2), dtype=np.float32))
    venv.step(np.zeros((2, 2), dtype=np.float32))  # the refused actions left the worlds as they were
    venv.close()


def test_threads_and_processes_give_the_same_worlds_across_autoresets():
    """Both vector environments: the same seeds and actions, the same observations and
    rewards, through two autoresets (whose seeds each world draws from its own
    generator)."""
    sets = {**ROVER, "robots[0].task.time_limit_secs": 0.5}
    runs = {}
    for vectorization in VECTORIZATIONS:
        venv = roboloop.make_vec(SCENES / "mr_go_to_goal.ron", 2, set=sets, vectorization=vectorization)
        obs, _ = venv.reset(seed=[3, 11])
        poses, rewards, ends, seeds = [obs["pose"]], [], [], []
        for a in ACTIONS[:40]:
            obs, r, terminated, truncated, _ = venv.step(np.stack([a, -a]))
            poses.append(obs["pose"])
            rewards.append(r)
            ends.append(terminated | truncated)
            seeds.append(list(venv.seeds))
        last_color = obs["color"]
        venv.close()
        runs[vectorization] = (np.array(poses), np.array(rewards), np.array(ends), seeds, last_color)
    (p1, r1, e1, s1, c1), (p2, r2, e2, s2, c2) = runs["threads"], runs["processes"]
    assert e1.sum(axis=0).tolist() == [2, 2], e1.sum(axis=0)  # 0.5 s at 30 Hz: steps 14 and 30 end them
    assert s1 == s2 and s1[-1][0] not in (3, 11)
    assert np.array_equal(p1, p2) and np.array_equal(r1, r2) and np.array_equal(e1, e2)
    assert np.array_equal(c1, c2)


def test_the_processes_env_gives_the_same_worlds_when_every_wait_sleeps():
    """With no spinning every handshake sleeps on the pipe and wakes through it (the path
    a slow policy between steps takes): the same worlds as the threads environment."""
    sets = {**ROVER, "robots[0].task.time_limit_secs": 0.5}
    runs = {}
    for vectorization, extra in (("threads", {}), ("processes", {"spin_seconds": 0.0})):
        venv = roboloop.make_vec(SCENES / "mr_go_to_goal.ron", 2, set=sets, vectorization=vectorization, **extra)
        obs, _ = venv.reset(seed=[5, 8])
        poses, rewards = [obs["pose"]], []
        for k, a in enumerate(ACTIONS[:20]):
            if k % 5 == 0:
                time.sleep(0.005)  # the worker goes to sleep on its pipe
            obs, r, _, _, _ = venv.step(np.stack([-a, a]))
            poses.append(obs["pose"])
            rewards.append(r)
        runs[vectorization] = (np.array(poses), np.array(rewards), obs["depth"])
        venv.close()
    for a, b in zip(runs["threads"], runs["processes"]):
        assert np.array_equal(a, b)
    # A worker that dies is named, not waited for.
    venv = roboloop.make_vec(SCENES / "mr_go_to_goal.ron", 2, set=ROVER, vectorization="processes")
    venv.reset(seed=1)
    venv._procs[0].kill()
    venv._procs[0].join()
    with pytest.raises(RuntimeError, match="vector worker 1 exited"):
        venv.step(np.zeros((2, 2), dtype=np.float32))
    venv.close()


def test_the_bell_slots_refuse_bad_arguments_and_time_out():
    slots = np.zeros(4, dtype=np.int64)
    roboloop._native.bell_store(slots, 2, 7)
    assert roboloop._native.bell_load(slots, 2) == 7 and slots.tolist() == [0, 0, 7, 0]
    assert roboloop._native.bell_wait(slots, 2, -7, 1.0) == 7  # reached (magnitude)
    t = time.perf_counter()
    assert roboloop._native.bell_wait(slots, 1, 3, 0.01) == 0  # never reached: gives up
    assert time.perf_counter() - t >= 0.01
    with pytest.raises(IndexError, match="slot 4 of an array of 4"):
        roboloop._native.bell_load(slots, 4)
    with pytest.raises(ValueError, match="bell wait of -1"):
        roboloop._native.bell_wait(slots, 0, 1, -1.0)
    with pytest.raises(ValueError, match="contiguous"):
        roboloop._native.bell_store(np.zeros(8, dtype=np.int64)[::2], 0, 1)
    with pytest.raises(ValueError, match="spin_seconds"):
        roboloop.make_vec(SCENES / "mr_go_to_goal.ron", 2, set=ROVER, vectorization="processes", spin_seconds=-1)
    with pytest.raises(TypeError, match="spin_seconds, workers applies to vectorization='processes' only"):
        roboloop.make_vec(SCENES / "mr_go_to_goal.ron", 2, set=ROVER, vectorization="threads", spin_seconds=0, workers=1)


def test_bad_actions_and_misuse_get_clear_python_exceptions():
    env = rover_env()
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(2, dtype=np.float32))
    env.reset(seed=1)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        env.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(TypeError, match="float array"):
        env.step(np.array([1, 0]))
    with pytest.raises(TypeError, match="float array"):
        env.step(["fast", "left"])
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    # The run is untouched by the refused actions and goes on.
    env.step(np.zeros(2, dtype=np.float32))
    short = rover_env(set={**ROVER, "robots[0].task.time_limit_secs": 0.1})
    short.reset(seed=1)
    done = False
    while not done:
        *_, terminated, truncated, _ = short.step(np.zeros(2, dtype=np.float32))
        done = terminated or truncated
    with pytest.raises(RuntimeError, match="after the episode ended"):
        short.step(np.zeros(2, dtype=np.float32))
    sim = roboloop.Sim(str(SCENES / "mr_go_to_goal.ron"), 1, [("robots[0].controller", json.dumps(EXTERNAL(30.0)))])
    assert sim.advance() == ("command", 0)
    with pytest.raises(ValueError, match="not finite"):
        sim.set_command(0, "velocity", np.array([np.inf, 0.0]))
    with pytest.raises(ValueError, match="takes Velocity or Wheels"):
        sim.set_command(0, "twist", np.zeros(6))
    with pytest.raises(ValueError, match="unknown command kind"):
        sim.set_command(0, "jump", np.zeros(2))
    with pytest.raises(IndexError, match="out of range"):
        sim.set_command(3, "velocity", np.zeros(2))


def test_bad_scenarios_and_settings_name_the_file_line_and_field():
    with pytest.raises(ValueError, match="no_such_scene.ron"):
        roboloop.make(SCENES / "no_such_scene.ron")
    with pytest.raises(ValueError, match=r"mr_go_to_goal.ron:\d+:\d+: .*duration_secs"):
        roboloop.make(SCENES / "mr_go_to_goal.ron", set={**ROVER, "duration_secs": -1.0})
    with pytest.raises(ValueError, match="runs the GoToGoal controller"):
        roboloop.make(SCENES / "mr_go_to_goal.ron")
    with pytest.raises(ValueError, match="no robot named 'arm'"):
        rover_env(robot="arm")
    with pytest.raises(ValueError, match="perception External"):
        roboloop.make_vec(SCENES / "mr_go_to_goal.ron", 2, set={**ROVER, "robots[0].perception": "External"})
    with pytest.raises(ValueError, match="vectorization 'gpu'"):
        roboloop.make_vec(SCENES / "mr_go_to_goal.ron", 2, set=ROVER, vectorization="gpu")


def test_a_perception_function_that_returns_the_wrong_shape_is_refused():
    env = rover_env(set={**ROVER, "robots[0].perception": "External"}, perception=lambda f: np.zeros((3, 3), np.uint8))
    with pytest.raises(ValueError, match=r"returned shape \(3, 3\)"):
        env.reset(seed=1)
    missing = rover_env(set={**ROVER, "robots[0].perception": "External"})
    with pytest.raises(RuntimeError, match="pass perception=fn"):
        missing.reset(seed=1)


def test_the_first_episode_runs_on_the_scenarios_seed_unless_given_one():
    env = rover_env()
    _, info = env.reset()
    assert info["seed"] == 1  # scenes/mr_go_to_goal.ron's own
    _, info = env.reset(seed=8)
    assert info["seed"] == 8
    assert rover_env(seed=5).reset()[1]["seed"] == 5


def test_the_env_is_registered_shaped_and_renders():
    env = rover_env(render_mode="rgb_array")
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert isinstance(env, gym.Env)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 1.0
    assert info["metrics"]["distance_to_goal_m"] > 2.0


def test_a_scenario_names_its_reward_and_the_caller_can_override_it():
    sets = {
        **ROVER,
        "robots[0].task.reward": {"Shaped": {"success_bonus": 10.0, "failure_penalty": 5.0}},
        "robots[0].task.goal.position_m": [-0.9, -0.1],
    }
    env = rover_env(set=sets)
    _, first = env.reset(seed=1)
    rewards = []
    while True:
        *_, reward, terminated, truncated, info = env.step(np.array([0.3, 0.0], dtype=np.float32))
        rewards.append(reward)
        if terminated or truncated:
            break
    assert info["outcome"] == "success"
    # Progress each step (the distance to the goal closed), then the bonus on the last.
    assert rewards[-1] > 10.0 and all(r < 0.05 for r in rewards[:-1])
    closed = first["metrics"]["distance_to_goal_m"] - info["metrics"]["distance_to_goal_m"]
    assert abs(sum(rewards) - 10.0 - closed) < 1e-9
    plain = rover_env(set=sets, reward="success")
    plain.reset(seed=1)
    total = 0.0
    while True:
        *_, reward, terminated, truncated, info = plain.step(np.array([0.3, 0.0], dtype=np.float32))
        total += reward
        if terminated or truncated:
            break
    assert total == 1.0
    with pytest.raises(ValueError, match="reward 'speed'"):
        rover_env(reward="speed")
