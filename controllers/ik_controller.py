"""Streaming differential IK with mink: the TCP follows Cartesian targets at the servo rate.

Tasks: ``FrameTask`` on the ``tcp`` site and a light ``PostureTask``. Limits:
``ConfigurationLimit`` (with a margin), ``VelocityLimit`` (caps below UR's 180 deg/s) and
``CollisionAvoidanceLimit`` (gripper/wrist/camera geoms vs table and sponge). Solver: daqp.

Pitfalls handled: the mink configuration is the COMMANDED reference (re-syncing it from
measured joints every tick leaves a position-servoed arm nearly stuck); it is re-synced only on
:meth:`IKController.reset` or when it diverges from the measurement by more than
``resync_rad``. The model used for IK has no cube (no free joint) and the finger joints have
no task, staying inside their range. Every target is wrapped, clamped to the joint range and
rate-limited before it is returned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from evgrasp.assets.arm import ARM_JOINTS, arm_qpos_indices
from evgrasp.assets.models import world_model
from evgrasp.controllers.errors import ControllerError

COLLISION_GEOMS = ("wrist_3_collision", "coupling", "housing", "palm", "bracket_plate",
                   "event_camera_housing", "depth_camera_housing", "wrist_2_collision")  # fmt: skip
ENVIRONMENT_GEOMS = ("table_top", "sponge")


@dataclass(frozen=True)
class IKConfig:
    """Controller parameters. Rates in [rad/s], distances in [m]."""

    dt: float = 0.002
    max_joint_speed: float = math.radians(120)
    position_cost: float = 1.0
    orientation_cost: float = 1.0
    posture_cost: float = 1e-3
    limit_margin: float = math.radians(3)
    damping: float = 1e-6
    collision_min_distance: float = 0.01
    collision_detection_distance: float = 0.05
    resync_rad: float = 0.2


def ik_model() -> mujoco.MjModel:
    """The arm + gripper + world without the cube (no free joint in the IK problem)."""
    return world_model(include_cube=False)


def wrap_to_pi(q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Equivalent angles of ``q`` nearest to ``reference`` (no 2 pi jumps between ticks)."""
    return reference + (q - reference + np.pi) % (2 * np.pi) - np.pi


class IKController:
    """Differential IK producing one rate-limited joint target per control tick."""

    def __init__(self, model: mujoco.MjModel | None = None, config: IKConfig | None = None) -> None:
        self.model = model or ik_model()
        self.config = c = config or IKConfig()
        self.cfg = mink.Configuration(self.model)
        self._qa = arm_qpos_indices(self.model)
        self.task = mink.FrameTask("tcp", "site", position_cost=c.position_cost,
                                   orientation_cost=c.orientation_cost)  # fmt: skip
        self.posture = mink.PostureTask(self.model, cost=c.posture_cost)
        gripper = [
            g
            for g in COLLISION_GEOMS
            if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) >= 0
        ]
        self.limits = [
            # No margin here: it would also apply to the finger slides (which sit at a limit);
            # the arm margin is enforced when targets are clamped below.
            mink.ConfigurationLimit(self.model),
            mink.VelocityLimit(self.model, {j: c.max_joint_speed for j in ARM_JOINTS}),
            mink.CollisionAvoidanceLimit(
                self.model, [(gripper, list(ENVIRONMENT_GEOMS))],
                minimum_distance_from_collisions=c.collision_min_distance,
                collision_detection_distance=c.collision_detection_distance,
            ),
        ]  # fmt: skip
        lo, hi = self.model.jnt_range[[self.model.joint(j).id for j in ARM_JOINTS]].T
        self._lo, self._hi = lo + c.limit_margin, hi - c.limit_margin
        self._q_cmd: np.ndarray | None = None
        self.solve_times: list[float] = []

    def reset(self, q_measured: np.ndarray) -> None:
        """Re-sync the commanded reference with the measured joints."""
        q = self.model.qpos0.copy()
        q[self._qa] = q_measured
        self.cfg.update(q)
        self.posture.set_target(q)
        self._q_cmd = np.asarray(q_measured, dtype=float).copy()

    def tcp_pose(self) -> np.ndarray:
        """TCP pose of the commanded reference (4, 4)."""
        return self.cfg.get_transform_frame_to_world("tcp", "site").as_matrix()

    def step(
        self, T_target: np.ndarray, q_measured: np.ndarray | None = None, dt: float | None = None
    ) -> np.ndarray:
        """One tick toward TCP pose ``T_target`` (4x4, base frame). Returns joint targets (6,).

        ``dt``: the tick in [s] (default ``config.dt``); a caller that solves every few servo
        periods passes their sum (velocity limits and integration use it)."""
        import time

        dt = self.config.dt if dt is None else float(dt)
        if self._q_cmd is None:
            if q_measured is None:
                raise ControllerError("IKController.step before reset()")
            self.reset(q_measured)
        if (
            q_measured is not None
            and np.max(np.abs(q_measured - self._q_cmd)) > self.config.resync_rad
        ):
            self.reset(q_measured)
        self.task.set_target(mink.SE3.from_matrix(np.asarray(T_target, dtype=float)))
        t0 = time.perf_counter()
        try:
            v = mink.solve_ik(self.cfg, [self.task, self.posture], dt, "daqp",
                              damping=self.config.damping, limits=self.limits)  # fmt: skip
        except Exception as exc:  # QP infeasible: hold position rather than jump
            raise ControllerError(f"IK solve failed: {exc}") from exc
        self.solve_times.append(time.perf_counter() - t0)
        self.cfg.integrate_inplace(v, dt)
        q = wrap_to_pi(self.cfg.q[self._qa], self._q_cmd)
        q = np.clip(q, self._lo, self._hi)
        max_step = self.config.max_joint_speed * dt
        q = self._q_cmd + np.clip(q - self._q_cmd, -max_step, max_step)
        self._q_cmd = q
        return q.copy()


def min_jerk(s: float) -> float:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def cartesian_path(T0: np.ndarray, T1: np.ndarray, speed: float, accel: float, dt: float):
    """Straight line (position) with SLERP (orientation) under speed/acceleration caps.

    Yields 4x4 targets, one per control tick; the time law is trapezoidal on path length
    (or on angle when the move is a pure rotation).
    """
    if speed <= 0 or accel <= 0:
        raise ControllerError(f"speed and accel must be positive, got {speed}, {accel}")
    p0, p1 = T0[:3, 3], T1[:3, 3]
    length = float(np.linalg.norm(p1 - p0))
    q0 = mink.SO3.from_matrix(T0[:3, :3])
    q1 = mink.SO3.from_matrix(T1[:3, :3])
    angle = float(np.linalg.norm((q0.inverse() @ q1).log()))
    dist = max(length, angle * 0.1)  # 0.1 m per rad for rotations
    t_acc = speed / accel
    if dist < speed * t_acc:  # triangular profile
        t_acc = math.sqrt(dist / accel)
        v_peak = accel * t_acc
        total = 2 * t_acc
    else:
        v_peak = speed
        total = 2 * t_acc + (dist - speed * t_acc) / speed
    n = max(1, math.ceil(total / dt))
    for i in range(1, n + 1):
        t = min(i * dt, total)
        if t < t_acc:
            s = 0.5 * accel * t * t
        elif t > total - t_acc:
            s = dist - 0.5 * accel * (total - t) ** 2
        else:
            s = 0.5 * accel * t_acc * t_acc + v_peak * (t - t_acc)
        f = 1.0 if dist == 0 else min(max(s / dist, 0.0), 1.0)
        T = np.eye(4)
        T[:3, 3] = p0 + f * (p1 - p0)
        T[:3, :3] = q0.interpolate(q1, f).as_matrix()
        yield T
