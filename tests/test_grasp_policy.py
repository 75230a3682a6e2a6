"""GraspPolicy against a fake robot: the phase script, and its contract that nothing escapes
``run()`` once motion started (the arm is stopped and the result says why)."""

from __future__ import annotations

import numpy as np
import pytest

from evgrasp.controllers.errors import ControllerError, RobotFault
from evgrasp.controllers.grasp_policy import GraspPolicy, PolicyConfig
from evgrasp.controllers.ik_controller import IKController
from evgrasp.controllers.ur_rtde_robot import ArmKinematics
from evgrasp.envs.scene import HOME_Q
from evgrasp.perception.cube_detection import CubeDetection, CubePose

OBSERVE_Q = HOME_Q + np.array([0.0, 0.2, -0.3, 0.1, 0.0, 0.0])


class FakeRobot:
    """Joints follow every command exactly; ``fail`` = {method: (call number, exception)},
    call number 0 = every call."""

    control_period_s = 0.002

    def __init__(self, fail: dict | None = None, holding: bool = True) -> None:
        self.kin = ArmKinematics()
        self.q = HOME_Q.copy()
        self.calls: list[str] = []
        self.fail = fail or {}
        self.holding = holding
        self.stops = 0

    def _call(self, name: str) -> None:
        self.calls.append(name)
        n, exc = self.fail.get(name, (None, None))
        if n is not None and n in (0, self.calls.count(name)):
            raise exc

    def joint_positions(self) -> np.ndarray:
        return self.q.copy()

    def flange_pose(self) -> np.ndarray:
        return self.kin.poses(self.q)[0]

    def servo_joints(self, q) -> None:
        self._call("servo_joints")
        self.q = np.asarray(q, dtype=float)

    def move_joints(self, q, speed: float = 1.0, accel: float = 1.4) -> None:
        self._call("move_joints")
        self.q = np.asarray(q, dtype=float)

    def gripper(self, position: int, speed: int = 255, force: int = 150) -> None:
        self._call("gripper")

    def gripper_holding(self) -> bool:
        return self.holding

    def hold(self, seconds: float) -> None:
        self.calls.append("hold")

    def stop(self) -> None:
        self.stops += 1
        self.calls.append("stop")


class Sees:
    """Perception stub: the cube at the same place every time."""

    def __init__(self, found: bool = True) -> None:
        self.found = found

    def locate(self, counts, window, depth, T_base_flange):
        if not self.found:
            return CubeDetection(False, "nothing there"), None
        return CubeDetection(True, ""), CubePose(np.array([0.0, 0.45, 0.065]), 0.2, 1.0)


class Events:
    def accumulate(self, window_s: float) -> np.ndarray:
        return np.zeros((2, 4, 4), np.int64)


@pytest.fixture(scope="module")
def ik() -> IKController:
    return IKController()


def _policy(robot, ik, perception=None) -> GraspPolicy:
    cfg = PolicyConfig(window_s=0.1, verify_hold_s=0.01)
    return GraspPolicy(robot, Events(), None, perception or Sees(), ik, [OBSERVE_Q], HOME_Q, cfg)


def test_phase_script_order_on_success(ik) -> None:
    robot = FakeRobot()
    r = _policy(robot, ik).run()
    assert r.success and r.phase == "done" and r.moved and not r.aborted
    # observe (moveJ), open, servo paths, close, servo (lift), hold (verify)
    order = [c for i, c in enumerate(robot.calls) if i == 0 or c != robot.calls[i - 1]]
    assert order[:4] == ["move_joints", "gripper", "servo_joints", "gripper"]
    assert order[-2:] == ["servo_joints", "hold"]


def test_bug_after_motion_started_stops_the_arm_and_is_reported(ik) -> None:
    robot = FakeRobot({"servo_joints": (40, ZeroDivisionError("float division by zero"))})
    r = _policy(robot, ik).run()  # must not raise
    assert not r.success and r.aborted and r.moved
    assert "internal error in pregrasp: ZeroDivisionError" in r.reason
    assert "Traceback" in r.log[-1]
    assert robot.stops == 1 and robot.calls[-1] == "stop"  # nothing sent after the error


def test_vendor_error_during_retreat_does_not_escape(ik) -> None:
    robot = FakeRobot(
        {"move_joints": (2, ValueError("The value is not within [100;2000]"))}, holding=False
    )
    r = _policy(robot, ik).run()
    assert not r.success and r.aborted
    assert "ValueError" in r.reason and "not within" in r.reason
    assert robot.calls[-1] == "stop"


def test_robot_fault_during_retreat_ends_it(ik) -> None:
    fault = RobotFault("protective stop on the robot")
    robot = FakeRobot({"move_joints": (2, fault)}, holding=False)
    r = _policy(robot, ik).run()
    assert not r.success and r.aborted
    assert "closed on nothing" in r.reason and "retreat stopped by a robot fault" in r.reason
    assert robot.calls.count("move_joints") == 2  # nothing after the fault


def test_refused_before_moving_sends_nothing(ik) -> None:
    robot = FakeRobot({"move_joints": (0, ControllerError("outside the workspace box"))})
    r = _policy(robot, ik).run()
    assert not r.success and not r.moved and not r.aborted
    assert robot.calls == ["move_joints", "move_joints"]  # both attempts refused; no retreat
    assert "retreat skipped: nothing moved" in r.log


def test_not_found_retreats_to_the_safe_pose(ik) -> None:
    robot = FakeRobot()
    r = _policy(robot, ik, Sees(found=False)).run()
    assert not r.success and r.phase == "detect" and r.moved and not r.aborted
    assert np.allclose(robot.q, HOME_Q)
