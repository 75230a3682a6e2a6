"""Fast unit tests of the controllers' parts: workspace and joint guards, the dry-run robot,
the IK controller's step, and the RTDE wire format the emulator speaks."""

from __future__ import annotations

import socket

import numpy as np
import pytest

from evgrasp.controllers.dry_run import DryRunRobot
from evgrasp.controllers.errors import ControllerError
from evgrasp.controllers.ik_controller import IKController
from evgrasp.controllers.ur_rtde_config import UrRtdeConfig
from evgrasp.controllers.ur_rtde_robot import ArmKinematics, check_workspace, guard_joint_target
from evgrasp.envs.scene import HOME_Q
from evgrasp.envs.ursim import rtde_protocol as rp


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


def test_workspace_check_refuses_outside_and_names_plain_numbers(kin) -> None:
    check_workspace(kin, HOME_Q, UrRtdeConfig())  # home is inside the default box
    low = UrRtdeConfig(workspace_min=(-0.6, 0.15, 0.5), workspace_max=(0.6, 0.85, 0.8))
    with pytest.raises(ControllerError) as exc:
        check_workspace(kin, HOME_Q, low)
    msg = str(exc.value)
    assert "outside the workspace box [-0.6, 0.15, 0.5]..[0.6, 0.85, 0.8]" in msg
    assert "np." not in msg


def test_joint_guard_wraps_clamps_and_rate_limits(kin) -> None:
    ref = HOME_Q.copy()
    step = 1.0 * 0.002
    # A full turn away is the same angle: no motion.
    assert np.allclose(guard_joint_target(ref + 2 * np.pi, ref, kin.lower, kin.upper, step), ref)
    # A large jump is cut to one step per joint.
    out = guard_joint_target(ref + 0.5, ref, kin.lower, kin.upper, step)
    assert np.allclose(out - ref, step)
    # Beyond the joint range: clamped (elbow is limited to +-pi).
    far = ref.copy()
    far[2] = 3.5
    out = guard_joint_target(far, far, kin.lower, kin.upper, 10.0)
    assert out[2] <= kin.upper[2] + 1e-12
    for bad in (np.full(6, np.nan), np.zeros(5)):
        with pytest.raises(ControllerError, match="6 finite values"):
            guard_joint_target(bad, ref, kin.lower, kin.upper, step)


def test_dry_run_robot_records_and_guards() -> None:
    robot = DryRunRobot(HOME_Q, UrRtdeConfig())
    target = HOME_Q + np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    robot.move_joints(target, speed=5.0)
    robot.servo_joints(target + 0.001)
    robot.gripper(255)
    assert [m["type"] for m in robot.motions] == ["moveJ", "servo_path", "gripper"]
    assert robot.motions[0]["speed"] == UrRtdeConfig().max_joint_speed  # capped
    boxed = DryRunRobot(HOME_Q, UrRtdeConfig(workspace_min=(-0.6, 0.15, 0.5)))
    with pytest.raises(ControllerError, match="outside the workspace"):
        boxed.move_joints(target)


def test_ik_step_moves_toward_the_target_within_the_speed_cap() -> None:
    ik = IKController()
    ik.reset(HOME_Q)
    T = ik.tcp_pose().copy()
    T[:3, 3] += [0.02, 0.0, -0.02]
    q = HOME_Q.copy()
    for _ in range(300):
        q_next = ik.step(T, q)
        assert np.max(np.abs(q_next - q)) <= np.pi * ik.config.dt + 1e-9  # 180 deg/s
        q = q_next
    assert np.linalg.norm(ik.tcp_pose()[:3, 3] - T[:3, 3]) < 1e-3


def test_rtde_recipe_round_trip_and_framing() -> None:
    names = ["timestamp", "actual_q", "robot_mode", "safety_status_bits", "input_int_register_0"]
    recipe = rp.Recipe(1, names)
    assert recipe.valid and recipe.types[1] == "VECTOR6D"
    values = {"timestamp": 12.5, "actual_q": [0.1, -0.2, 0.3, -0.4, 0.5, -0.6],
              "robot_mode": 7, "safety_status_bits": 4, "input_int_register_0": -3}  # fmt: skip
    payload = recipe.encode(values)
    assert payload[0] == 1 and recipe.decode(payload[1:]) == values
    assert not rp.Recipe(2, ["no_such_variable"]).valid
    a, b = socket.socketpair()
    try:
        a.sendall(rp.pack(rp.DATA_PACKAGE, payload) + rp.pack(rp.START, b"\x01"))
        assert rp.read_package(b) == (rp.DATA_PACKAGE, payload)
        assert rp.read_package(b) == (rp.START, b"\x01")
        a.sendall(b"\x00\x02U")  # a package claiming 2 bytes: shorter than its header
        with pytest.raises(ControllerError, match="size 2 < 3"):
            rp.read_package(b)
    finally:
        a.close()
        b.close()
