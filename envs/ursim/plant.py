"""The emulator's robot: a MuJoCo UR5e + gripper in the grasp scene, tracking UR commands.

Runs in real time in its own thread (one 2 ms servo period per physics step). Command modes,
with UR e-Series-like limits (joint speed <= 180 deg/s, acceleration <= 40 rad/s^2 on servo
targets): ``hold``, ``servo`` (servoJ targets, rate-limited), ``move`` (moveJ / moveL
trajectories planned when the command arrives), ``speed`` (speedJ), and stops that decelerate.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import mujoco
import numpy as np

from evgrasp.controllers.ik_controller import IKController, cartesian_path
from evgrasp.core.transforms import pose_from_rotvec, site_pose_world
from evgrasp.envs.scene import (
    HOME_Q,
    arm_qpos_indices,
    cube_lift,
)
from evgrasp.envs.sim_robot import FINGER_CLOSED, MujocoRobot
from evgrasp.envs.world import SimScene

MAX_JOINT_SPEED = math.pi
"""UR5e joint speed limit in [rad/s]."""


def rotvec_pose(T: np.ndarray) -> list[float]:
    """RTDE pose (x, y, z, rx, ry, rz) of a 4x4 transform."""
    import mink

    w = mink.SO3.from_matrix(T[:3, :3]).log()
    return [*T[:3, 3].tolist(), *w.tolist()]


@dataclass
class GripperState:
    """Robotiq 2F registers (0..255 scale)."""

    act: int = 0
    gto: int = 0
    pos_request: int = 0
    speed: int = 255
    force: int = 150
    activated_at: float | None = None
    requested_at: float = 0.0
    log: list[str] = field(default_factory=list)


class UrPlant:
    """MuJoCo UR5e for the loopback controller.

    Args:
        seed: Scene randomization seed (the same as the run configuration's, so that an
            emulated camera in the client sees the same scene); None = the default scene.
    """

    dt = 0.002

    def __init__(self, seed: int | None = 0) -> None:
        scene = SimScene.random(seed) if seed is not None else SimScene.build()
        self.options, self.model, self.data = scene.options, scene.model, scene.data
        self.robot = MujocoRobot(self.model, self.data)
        self.robot.servo_joints(HOME_Q)
        self.lock = threading.RLock()
        self.mode = "hold"
        self.q_target = self.robot.joint_positions()
        self.qd_target = np.zeros(6)
        self._traj: deque[np.ndarray] = deque()
        self._speed = np.zeros(6)
        self._speed_acc = 1.4
        self.gripper = GripperState()
        self.protective_stop = False
        self.sim_time = 0.0
        self.state: dict = {}
        self._ik: IKController | None = None
        self._running = False
        self._thread: threading.Thread | None = None
        self._publish()

    # ------------------------------------------------------------------ commands
    def servo(self, q: np.ndarray) -> None:
        with self.lock:
            self.mode, self._servo_goal = "servo", np.asarray(q, dtype=float)

    def move_joints(self, q: np.ndarray, speed: float, accel: float) -> None:
        """Plan a moveJ: synchronized trapezoid in joint space."""
        with self.lock:
            q0 = self.q_target.copy()
            q1 = np.asarray(q, dtype=float)
            dist = float(np.max(np.abs(q1 - q0)))
            speed = min(max(speed, 1e-3), MAX_JOINT_SPEED)
            accel = max(accel, 1e-3)
            t_acc = min(speed / accel, math.sqrt(dist / accel) if dist > 0 else 0.0)
            v = accel * t_acc
            total = 2 * t_acc + (max(dist - v * t_acc, 0.0) / v if v > 0 else 0.0)
            n = max(1, math.ceil(total / self.dt))
            traj = []
            for i in range(1, n + 1):
                t = min(i * self.dt, total)
                if t < t_acc:
                    s = 0.5 * accel * t * t
                elif t > total - t_acc:
                    s = dist - 0.5 * accel * (total - t) ** 2
                else:
                    s = 0.5 * accel * t_acc**2 + v * (t - t_acc)
                f = 1.0 if dist == 0 else min(max(s / dist, 0.0), 1.0)
                traj.append(q0 + f * (q1 - q0))
            self._traj, self.mode = deque(traj), "move"

    def move_linear(self, pose: list[float], speed: float, accel: float) -> bool:
        """Plan a moveL of the flange (TCP offset 0) with the IK controller; False if it fails."""
        with self.lock:
            if self._ik is None:
                self._ik = IKController()
            ik = self._ik
            ik.reset(self.q_target)
            T0 = site_pose_world(ik.model, _kin(ik), "flange")
            T_ft = np.linalg.inv(T0) @ ik.tcp_pose()
            goal = pose_from_rotvec(pose) @ T_ft
            traj = [ik.step(T) for T in cartesian_path(ik.tcp_pose(), goal, speed, accel, self.dt)]
            if np.linalg.norm(ik.tcp_pose()[:3, 3] - goal[:3, 3]) > 0.002:
                return False
            self._traj, self.mode = deque(traj), "move"
            return True

    def speed_joints(self, qd: np.ndarray, accel: float) -> None:
        with self.lock:
            self.mode, self._speed, self._speed_acc = "speed", np.asarray(qd, float), accel

    def stop(self, accel: float = 2.0) -> None:
        """Decelerate and hold (stopJ / stopL / servoStop / speedStop)."""
        with self.lock:
            self._speed = self.qd_target.copy()
            self._speed_acc = max(accel, 0.5)
            self.mode = "stopping"

    def moving(self) -> bool:
        return self.mode == "move" and bool(self._traj)

    # ------------------------------------------------------------------ gripper
    def gripper_set(self, var: str, value: int) -> None:
        g = self.gripper
        with self.lock:
            if var == "ACT":
                g.act = int(value)
                g.activated_at = time.monotonic() if value else None
            elif var == "GTO":
                g.gto = int(value)
            elif var == "POS":
                g.pos_request = int(np.clip(value, 0, 255))
                g.requested_at = time.monotonic()
            elif var == "SPE":
                g.speed = int(np.clip(value, 0, 255))
            elif var == "FOR":
                g.force = int(np.clip(value, 0, 255))

    def gripper_get(self, var: str) -> int:
        g = self.gripper
        with self.lock:
            travel = float(self.data.qpos[self.robot._finger])
            pos = round(float(np.clip(travel / FINGER_CLOSED, 0, 1)) * 255)
            moving = abs(float(self.data.qvel[self.robot._finger_dof])) > 1e-3
            ready = g.activated_at is not None and time.monotonic() - g.activated_at > 0.3
            if var == "POS":
                return pos
            if var == "STA":
                return 3 if ready else (1 if g.act else 0)
            if var == "OBJ":
                # Moving, or just asked to (the fingers need a few ms to start).
                if not (g.act and g.gto) or moving or time.monotonic() - g.requested_at < 0.15:
                    return 0
                if abs(pos - g.pos_request) <= 3:
                    return 3
                return 2 if g.pos_request > pos else 1
            return {
                "ACT": g.act,
                "GTO": g.gto,
                "PRE": g.pos_request,
                "SPE": g.speed,
                "FOR": g.force,
                "FLT": 0,
                "ATR": 0,
                "ADR": 0,
            }.get(var, 0)

    # ------------------------------------------------------------------ loop
    def start(self) -> None:
        self._running = True
        self._thread = threading.Thread(target=self._loop, name="ursim-plant", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _loop(self) -> None:
        next_t = time.perf_counter()
        while self._running:
            with self.lock:
                self._tick()
            next_t += self.dt
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.05:  # far behind (slow machine): do not try to catch up
                next_t = time.perf_counter()

    def _tick(self) -> None:
        q_prev = self.q_target.copy()
        if self.protective_stop:
            self.mode = "hold"
        if self.mode == "servo":
            step = MAX_JOINT_SPEED * self.dt
            self.q_target = q_prev + np.clip(self._servo_goal - q_prev, -step, step)
        elif self.mode == "move":
            if self._traj:
                self.q_target = self._traj.popleft()
            else:
                self.mode = "hold"
        elif self.mode in ("speed", "stopping"):
            goal = np.zeros(6) if self.mode == "stopping" else self._speed
            dv = self._speed_acc * self.dt
            cur = self.qd_target + np.clip(goal - self.qd_target, -dv, dv)
            self.q_target = q_prev + cur * self.dt
            if self.mode == "stopping" and not np.any(cur):
                self.mode = "hold"
        self.qd_target = (self.q_target - q_prev) / self.dt
        g = self.gripper
        if g.act and g.gto:
            self.robot.set_gripper(g.pos_request)
        self.robot.servo_joints(self.q_target)
        self.sim_time += self.dt
        self._publish()

    def _publish(self) -> None:
        """A consistent snapshot for the RTDE streams (replaced, never mutated)."""
        d = self.data
        q = self.robot.joint_positions()
        T = site_pose_world(self.model, d, "flange")
        self.state = {
            "timestamp": self.sim_time,
            "actual_q": q.tolist(),
            "actual_qd": d.qvel[self.robot._va].tolist(),
            "target_q": self.q_target.tolist(),
            "target_qd": self.qd_target.tolist(),
            "actual_TCP_pose": rotvec_pose(T),
            "target_TCP_pose": rotvec_pose(T),
            "cube_position": d.body("cube").xpos.tolist(),
        }

    def cube_lift(self) -> float:
        """Cube bottom above the sponge top in [m]."""
        return cube_lift(self.model, self.data)

    # ------------------------------------------------------------------ kinematics
    def forward_kinematics(self, q: list[float]) -> list[float]:
        with self.lock:
            if self._ik is None:
                self._ik = IKController()
            m = self._ik.model
            d = mujoco.MjData(m)
            d.qpos[arm_qpos_indices(m)] = q
            mujoco.mj_kinematics(m, d)
            return rotvec_pose(site_pose_world(m, d, "flange"))


def _kin(ik: IKController) -> mujoco.MjData:
    d = mujoco.MjData(ik.model)
    d.qpos[:] = ik.cfg.q
    mujoco.mj_kinematics(ik.model, d)
    return d
