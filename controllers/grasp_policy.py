"""The scripted grasp policy: a state machine over the robot / event / depth interfaces.

observe -> hold still and accumulate -> detect and localise -> pre-grasp above the cube,
aligned with its yaw -> descend -> close -> lift -> verify. Retries: a second observation pose
when detection fails; one re-observe and retry when the grasp fails. A failure ends with the
arm retreating to a safe pose and a reason; a robot fault (or an unexpected error) ends with
the arm stopped and nothing more sent. Nothing raises out of :meth:`GraspPolicy.run`.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass, field

import numpy as np

from evgrasp.controllers.errors import ControllerError, RobotFault
from evgrasp.controllers.grasp_script import grasp_steps
from evgrasp.controllers.ik_controller import IKController, cartesian_path
from evgrasp.controllers.interfaces import (
    WORKSPACE_MAX,
    WORKSPACE_MIN,
    CubeEstimate,
    CubeLocator,
    DepthSource,
    EventSource,
    Robot,
)


@dataclass(frozen=True)
class PolicyConfig:
    """Policy parameters. Lengths in [m], speeds in [m/s], windows in [s].

    ``ik_period``: servo periods per IK solve (10: 50 Hz at UR's 500 Hz servo); the joint
    command is interpolated linearly in between. The path's targets change by at most 5 mm
    per solve at full speed, well inside what the warm-started solve follows: the demo's
    tracking error (RMS 0.37-0.42 mm), joint steps and outcomes are those of 100 Hz.
    """

    window_s: float = 2.0
    pregrasp_height: float = 0.10
    lift_height: float = 0.15
    speed: float = 0.25
    accel: float = 0.8
    slow_speed: float = 0.08
    close_command: int = 255
    verify_hold_s: float = 1.0
    ik_period: int = 10
    workspace_min: tuple[float, float, float] = WORKSPACE_MIN
    workspace_max: tuple[float, float, float] = WORKSPACE_MAX


@dataclass
class PolicyResult:
    """Outcome of one episode.

    Attributes:
        success: The cube was grasped, lifted and held.
        phase: Phase the episode ended in (``done`` on success).
        reason: Why it failed ("" on success).
        aborted: A robot fault or an unexpected error stopped the arm (no retreat).
        moved: At least one motion command was sent (False: refused before moving).
    """

    success: bool
    phase: str
    reason: str = ""
    cube: CubeEstimate | None = None
    attempts: int = 0
    tracking_rms_mm: float = 0.0
    max_joint_step_rad: float = 0.0
    aborted: bool = False
    moved: bool = False
    log: list[str] = field(default_factory=list)


class _MotionTracker:
    """The robot, remembering whether any motion command returned (reached the robot)."""

    MOTIONS = frozenset({"servo_joints", "move_joints", "gripper"})

    def __init__(self, robot: Robot) -> None:
        self._robot = robot
        self.moved = False

    def __getattr__(self, name: str):
        attr = getattr(self._robot, name)
        if name not in self.MOTIONS:
            return attr

        def call(*args, **kwargs):
            out = attr(*args, **kwargs)
            self.moved = True
            return out

        return call


class GraspPolicy:
    """Args: robot, event source, depth source, perception, IK controller, observation joint
    poses (first and fallback), safe joint pose, configuration."""

    def __init__(self, robot: Robot, events: EventSource, depth: DepthSource | None,
                 perception: CubeLocator, ik: IKController, observe_q: list[np.ndarray],
                 safe_q: np.ndarray, config: PolicyConfig | None = None) -> None:  # fmt: skip
        self.robot = _MotionTracker(robot)
        self.events, self.depth, self.perception = events, depth, perception
        self.ik, self.observe_q, self.safe_q = ik, observe_q, safe_q
        self.c = config or PolicyConfig()
        self._track: list[float] = []
        self._max_step = 0.0

    # -- motion helpers ---------------------------------------------------------------
    def _move_tcp(self, T_goal: np.ndarray, speed: float) -> None:
        lo, hi = np.array(self.c.workspace_min), np.array(self.c.workspace_max)
        if np.any(T_goal[:3, 3] < lo) or np.any(T_goal[:3, 3] > hi):
            raise ControllerError(
                f"target {np.round(T_goal[:3, 3], 3).tolist()} is outside the workspace"
            )
        q = self.robot.joint_positions()
        self.ik.reset(q)
        T0 = self.ik.tcp_pose()
        prev = q
        n = max(1, int(self.c.ik_period))
        dt = n * self.robot.control_period_s
        for T in cartesian_path(T0, T_goal, speed, self.c.accel, dt):
            q_new = self.ik.step(T, self.robot.joint_positions(), dt=dt)
            step = (q_new - prev) / n
            self._max_step = max(self._max_step, float(np.max(np.abs(step))))
            for j in range(1, n + 1):
                self.robot.servo_joints(prev + j * step)
            prev = q_new
            T_meas = self.robot.flange_pose() @ self._flange_tcp()
            self._track.append(float(np.linalg.norm(T_meas[:3, 3] - T[:3, 3])))
        # Let the servo settle on the last target.
        for _ in range(100):
            self.robot.servo_joints(prev)
        err = self.ik.tcp_pose()[:3, 3] - T_goal[:3, 3]
        if np.linalg.norm(err) > 0.005:
            raise ControllerError(
                f"could not reach the target (IK residual {np.linalg.norm(err) * 1e3:.1f} mm)"
            )

    def _flange_tcp(self) -> np.ndarray:
        if not hasattr(self, "_T_ft"):
            import mujoco

            from evgrasp.core.transforms import site_pose_world

            m = self.ik.model
            d = mujoco.MjData(m)
            mujoco.mj_kinematics(m, d)
            self._T_ft = np.linalg.inv(site_pose_world(m, d, "flange")) @ site_pose_world(
                m, d, "tcp"
            )
        return self._T_ft

    def _retreat(self, result: PolicyResult) -> None:
        """Open, lift the TCP to >= 0.25 m, move to the safe pose. A robot fault on the way
        ends the retreat (the arm is already stopped) and marks the result aborted. Nothing
        to undo (no motion was sent yet): no retreat."""
        if not self.robot.moved:
            result.log.append("retreat skipped: nothing moved")
            return
        steps = (
            ("open", lambda: self.robot.gripper(0)),
            ("lift", self._retreat_lift),
            ("safe pose", lambda: self.robot.move_joints(self.safe_q)),
        )
        for name, step in steps:
            try:
                step()
            except RobotFault as exc:
                result.aborted = True
                result.reason = f"{result.reason}; retreat stopped by a robot fault: {exc}"
                result.log.append(f"retreat ({name}) aborted: {exc}")
                return
            except ControllerError as exc:
                result.log.append(f"retreat ({name}) skipped: {exc}")
                if name == "safe pose":
                    self.robot.stop()

    def _retreat_lift(self) -> None:
        T = self.robot.flange_pose() @ self._flange_tcp()
        T[2, 3] = max(T[2, 3], 0.25)
        self._move_tcp(T, self.c.speed)

    # -- phases -----------------------------------------------------------------------
    def _observe(self) -> CubeEstimate | None:
        for k, q in enumerate(self.observe_q):
            self.robot.move_joints(q)
            counts = self.events.accumulate(self.c.window_s)
            depth = self.depth.depth() if self.depth is not None else None
            det, pose = self.perception.locate(
                counts, self.c.window_s, depth, self.robot.flange_pose()
            )
            self.last_counts, self.last_detection = counts, det
            self.last_depth, self.last_pose = depth, pose
            if pose is not None:
                return pose
            self._log.append(f"observation {k + 1}: {det.reason}")
        return None

    def _grasp(self, cube: CubeEstimate) -> None:
        c = self.c
        for step in grasp_steps(cube, c.pregrasp_height, c.lift_height, c.speed, c.slow_speed):
            self.phase = step.phase
            if step.kind == "open":
                self.robot.gripper(0)
            elif step.kind == "move":
                self._move_tcp(step.T, step.speed)
            elif step.kind == "close":
                self.robot.gripper(c.close_command)
                if not self.robot.gripper_holding():
                    raise ControllerError("gripper closed on nothing")
            else:
                self.robot.hold(c.verify_hold_s)
                if not self.robot.gripper_holding():
                    raise ControllerError("cube lost during lift")

    def run(self) -> PolicyResult:
        """One episode. Returns a :class:`PolicyResult`; never raises (an unexpected error
        stops the arm and is reported in ``reason``, with its traceback in ``log``)."""
        result = PolicyResult(False, "observe")
        self._log = result.log
        self.phase = "observe"
        try:
            self._episode(result)
        except Exception as exc:
            result.success, result.aborted, result.phase = False, True, self.phase
            result.reason = f"internal error in {self.phase}: {type(exc).__name__}: {exc}"
            result.log.append(traceback.format_exc())
            try:
                self.robot.stop()
            except Exception as stop_exc:  # the backend's own latch already stopped it
                result.log.append(f"stop after the error failed: {stop_exc}")
        if self._track:
            result.tracking_rms_mm = float(np.sqrt(np.mean(np.square(self._track))) * 1e3)
        result.max_joint_step_rad = self._max_step
        result.moved = self.robot.moved
        return result

    def _episode(self, result: PolicyResult) -> None:
        for attempt in range(2):
            result.attempts = attempt + 1
            try:
                self.phase = "observe"
                cube = self._observe()
                if cube is None:
                    result.phase = "detect"
                    result.reason = "cube not found from any observation pose"
                    break
                result.cube = cube
                self._grasp(cube)
                result.success, result.phase, result.reason = True, "done", ""
                return
            except RobotFault as exc:
                # The arm stopped or is unreachable: no retreat, no retry, nothing more sent.
                result.phase, result.reason = self.phase, f"robot fault: {exc}"
                result.log.append(f"attempt {attempt + 1} aborted in {self.phase}: {exc}")
                result.aborted = True
                return
            except ControllerError as exc:
                result.phase, result.reason = self.phase, str(exc)
                result.log.append(f"attempt {attempt + 1} failed in {self.phase}: {exc}")
                if attempt == 0:
                    self._retreat(result)
                    if result.aborted:
                        return
        self._retreat(result)
