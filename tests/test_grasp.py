"""IK controller, scripted grasp policy and demo (small versions of the acceptance checks)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from test_cli import run_cli

from evgrasp.controllers.ik_controller import IKController, cartesian_path, wrap_to_pi
from evgrasp.envs.episode import OraclePerception, run_episode
from evgrasp.envs.scene import HOME_Q
from evgrasp.perception.cube_detection import CubeDetection, CubePose


@pytest.fixture(scope="module")
def ik() -> IKController:
    return IKController()


@pytest.mark.parametrize("seed", [0, 1])
def test_episode_with_perception_succeeds_cleanly(ik, seed: int) -> None:
    r = run_episode(seed, oracle=False, window=2.0, ik=ik)
    assert r["success"], r
    assert r["collisions"] == 0
    assert r["tracking_rms_mm"] <= 2.0
    assert r["max_joint_step_rad"] <= 0.05


def test_oracle_episode(ik) -> None:
    assert run_episode(7, oracle=True, window=2.0, ik=ik)["success"]


class _Never:
    def locate(self, *a):
        return CubeDetection(False, "nothing there"), None


class _Offset(OraclePerception):
    def __init__(self, data, offset):
        super().__init__(data)
        self.offset = np.asarray(offset)

    def locate(self, *a):
        det, pose = super().locate(*a)
        return det, CubePose(pose.position + self.offset, pose.yaw, 1.0)


@pytest.mark.parametrize(
    ("factory", "phase", "words"),
    [
        (lambda m, d, o: _Never(), "detect", "not found"),
        (lambda m, d, o: _Offset(d, [1.5, 1.5, 0.0]), "pregrasp", "outside the workspace"),
        (lambda m, d, o: _Offset(d, [0.0, 0.09, 0.0]), "close", "closed on nothing"),
    ],
)
def test_failures_end_cleanly_with_a_reason(ik, factory, phase: str, words: str) -> None:
    r = run_episode(3, oracle=False, window=1.0, ik=ik, perception_factory=factory)
    assert not r["success"] and r["phase"] == phase and words in r["reason"]
    # The arm retreated to the safe pose.
    assert np.max(np.abs(np.array(r["final_q"]) - HOME_Q)) < 0.02
    assert r["collisions"] == 0


def test_cartesian_path_caps_and_ends_on_target() -> None:
    T0, T1 = np.eye(4), np.eye(4)
    T1[:3, 3] = [0.3, 0.0, 0.0]
    poses = list(cartesian_path(T0, T1, speed=0.25, accel=0.8, dt=0.002))
    p = np.array([T[:3, 3] for T in poses])
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / 0.002
    assert np.allclose(p[-1], T1[:3, 3]) and v.max() <= 0.25 + 1e-6
    assert np.abs(np.diff(v)).max() / 0.002 <= 0.8 + 1e-3
    q = wrap_to_pi(np.array([3.1 + 2 * np.pi]), np.array([3.0]))
    assert q[0] == pytest.approx(3.1)


def test_demo_cli_json_and_video(tmp_path) -> None:
    video = tmp_path / "demo.mp4"
    proc = run_cli("demo", "--episodes", "1", "--seed", "2", "--video", str(video), "--json")
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("episodes", "successes", "success_rate", "failures", "sim_seconds",
                "wall_seconds", "collisions"):  # fmt: skip
        assert key in r
    assert r["successes"] == 1
    cap = cv2.VideoCapture(str(video))
    ok, frame = cap.read()
    from evgrasp.envs.video import CAPTION_H, PANEL

    # The composite: external view | event frame | depth, over a caption band.
    shape = (PANEL[0] + CAPTION_H, 3 * PANEL[1], 3)
    assert ok and frame.shape == shape and cap.get(cv2.CAP_PROP_FRAME_COUNT) > 100


def test_collision_counter_counts_robot_contacts_with_table_or_sponge() -> None:
    """The demo's collision count: a step where a robot geom (not a pad) touches the table or
    the sponge counts; the cube on the sponge does not."""
    import mujoco

    from evgrasp.envs.episode import World, _collision_counter

    world = World()
    m, d = world.model, world.scene.data
    check, state = _collision_counter(m)
    mujoco.mj_forward(m, d)
    check(m, d)
    assert d.ncon > 0 and state["count"] == 0  # the cube rests on the sponge
    # Move the forearm's collision geom onto the sponge: a robot geom now touches it.
    geom = m.geom("forearm_collision").id
    body = m.geom_bodyid[geom]
    target = d.geom_xpos[m.geom("sponge").id]
    m.geom_pos[geom] = d.xmat[body].reshape(3, 3).T @ (target - d.xpos[body])
    mujoco.mj_forward(m, d)
    check(m, d)
    assert state["count"] == 1
    world.close()
