"""MuJoCo implementations of the robot, event-source and depth-source interfaces."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from evgrasp.controllers.errors import ControllerError
from evgrasp.envs.cameras import site_pose_world
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import (
    arm_actuator_indices,
    arm_dof_indices,
    arm_qpos_indices,
    contiguous,
)
from evgrasp.perception.events import EventEmulator

FINGER_CLOSED = 0.0425
"""Finger travel [m] at command 255 with nothing in between."""


class MujocoRobot:
    """The simulated UR5e + gripper. One ``servo_joints`` call = one 2 ms control period.

    Args:
        model: Compiled scene.
        data: Its state.
        on_step: Optional callback after every physics step (video, collision checks).
    """

    control_period_s = 0.002

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, on_step=None) -> None:
        self.model, self.data = model, data
        self._qa = arm_qpos_indices(model)
        self._va = arm_dof_indices(model)
        self._act = contiguous(arm_actuator_indices(model))
        self._grip = model.actuator("gripper").id
        self._finger = model.joint("left_finger_joint").qposadr[0]
        self._finger_dof = model.joint("left_finger_joint").dofadr[0]
        self._steps = max(1, round(self.control_period_s / model.opt.timestep))
        self.on_step = on_step
        self.commands = 0
        # Velocity feed-forward (as UR's joint controller does): MuJoCo's position servo damps
        # toward zero velocity, so a lead of kv/kp * qdot_ref turns it into
        # kp (q_ref - q) + kv (qdot_ref - qdot).
        kp = model.actuator_gainprm[self._act, 0]
        kv = -model.actuator_biasprm[self._act, 2]
        self._lead = kv / kp
        self._q_prev: np.ndarray | None = None
        self._ramps: dict[int, np.ndarray] = {}  # ramp fractions (n, 1) per length n

    def _step(self, n: int = 1) -> None:
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)
            if self.on_step is not None:
                self.on_step(self.model, self.data)

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._qa].copy()

    def flange_pose(self) -> np.ndarray:
        return site_pose_world(self.model, self.data, "flange")

    def place(self, q: np.ndarray) -> None:
        """Put the arm at ``q`` [rad] at rest, servo reference included (episode resets)."""
        q = np.asarray(q, dtype=float)
        self.data.qpos[self._qa] = q
        self.data.qvel[self._va] = 0.0
        self.data.ctrl[self._act] = q
        self._q_prev = q.copy()

    def servo_joints(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        # One finiteness test for all six (a NaN or inf makes the sum non-finite).
        if q.shape != (6,) or not math.isfinite(q.sum()):
            raise ControllerError(f"joint target must be 6 finite values, got {q}")
        prev = self._q_prev if self._q_prev is not None else q
        qdot_ref = (q - prev) / self.control_period_s
        self._q_prev = q
        self.data.ctrl[self._act] = q + self._lead * qdot_ref
        self.commands += 1
        self._step(self._steps)

    def servo_ramp(self, q_goal: np.ndarray, n: int) -> None:
        """Ramp the joint target linearly to ``q_goal`` [rad] over ``n`` control periods.

        The same as ``n`` :meth:`servo_joints` calls on the interpolated targets, with less
        Python overhead per period (the Gymnasium environment's inner loop: every
        microsecond here is ~0.2 % of an environment step).
        """
        q_goal = np.asarray(q_goal, dtype=float)
        # One finiteness test for all six (a NaN or inf makes the sum non-finite).
        if q_goal.shape != (6,) or not math.isfinite(q_goal.sum()):
            raise ControllerError(f"joint target must be 6 finite values, got {q_goal}")
        q0 = self._q_prev if self._q_prev is not None else q_goal
        dq = q_goal - q0
        frac = self._ramps.get(n)
        if frac is None:
            frac = self._ramps[n] = (np.arange(1, n + 1) / n)[:, None]
        # Constant velocity feed-forward over the ramp: kv/kp * dq / duration.
        targets = frac * dq + (q0 + self._lead * dq / (n * self.control_period_s))
        ctrl, act, m, d, k = self.data.ctrl, self._act, self.model, self.data, self._steps
        on_step = self.on_step
        for target in targets:
            ctrl[act] = target
            if on_step is None:
                mujoco.mj_step(m, d, k)
                continue
            for _ in range(k):
                mujoco.mj_step(m, d)
                on_step(m, d)
        self._q_prev = q_goal
        self.commands += n

    def move_joints(self, q: np.ndarray, speed: float = 1.0, accel: float = 1.4) -> None:
        q0 = self.data.ctrl[self._act].copy()
        q = np.asarray(q, dtype=float)
        dist = float(np.max(np.abs(q - q0)))
        duration = max(dist / speed + speed / accel, 0.2)
        n = int(duration / self.control_period_s)
        for i in range(n):
            s = (i + 1) / n
            self.servo_joints(q0 + (q - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5))
        self.hold(0.3)

    def gripper(self, position: int, speed: int = 255, force: int = 150) -> None:
        if not 0 <= position <= 255:
            raise ControllerError(f"gripper position must be 0..255, got {position}")
        self.data.ctrl[self._grip] = position
        last = self.data.qpos[self._finger]
        for _ in range(int(1.0 / self.control_period_s)):
            self._step(self._steps)
            now = self.data.qpos[self._finger]
            if (
                abs(now - last) < 1e-6
                and abs(self.data.qvel[self.model.joint("left_finger_joint").dofadr[0]]) < 1e-4
            ):
                break
            last = now

    def set_gripper(self, position: float) -> None:
        """Set the gripper command 0..255 without waiting (one call per control step)."""
        self.data.ctrl[self._grip] = min(max(float(position), 0.0), 255.0)

    def gripper_holding(self) -> bool:
        travel = self.data.qpos[self._finger]
        target = self.data.ctrl[self._grip] / 255 * FINGER_CLOSED
        return bool(self.data.ctrl[self._grip] > 0 and travel < target - 0.003 and travel > 0.002)

    def hold(self, seconds: float) -> None:
        if self._q_prev is not None:
            self.data.ctrl[self._act] = self._q_prev
        self._step(int(seconds / self.model.opt.timestep))

    def stop(self) -> None:
        self.data.ctrl[self._act] = self.data.qpos[self._qa]


class MujocoEventSource:
    """The emulated event camera on the wrist; the robot holds still while it accumulates."""

    def __init__(self, robot: MujocoRobot, emulator: EventEmulator, renderer: SceneRenderer,
                 camera: str = "event_camera") -> None:  # fmt: skip
        self.robot, self.em, self.renderer, self.camera = robot, emulator, renderer, camera

    def accumulate(self, window_s: float) -> np.ndarray:
        mujoco.mj_forward(self.robot.model, self.robot.data)
        counts = static_view(self.em, self.renderer, self.robot.data, window_s, self.camera)
        self.robot.hold(window_s)
        return counts


def static_view(em: EventEmulator, renderer: SceneRenderer, data: mujoco.MjData,
                window_s: float, camera: str = "event_camera") -> np.ndarray:  # fmt: skip
    """ON/OFF counts of the static view of ``camera`` over ``window_s`` [s]. (2, H, W)."""
    rad = renderer.radiance(data, camera)
    em.reset(rad)
    return em.accumulate_static(rad, window_s)


class MujocoDepthSource:
    """The simulated active-stereo depth camera."""

    def __init__(self, robot: MujocoRobot, renderer: SceneRenderer, rng: np.random.Generator,
                 camera: str = "depth_camera") -> None:  # fmt: skip
        self.robot, self.renderer, self.rng, self.camera = robot, renderer, rng, camera

    def depth(self) -> np.ndarray:
        mujoco.mj_forward(self.robot.model, self.robot.data)
        return self.renderer.depth(self.robot.data, self.rng, self.camera)
