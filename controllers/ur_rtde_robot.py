"""The real UR5e (or ``evgrasp ursim``) behind the :class:`~evgrasp.controllers.interfaces.Robot`
interface, over ur_rtde 1.6.5 (``rtde_control`` / ``rtde_receive``) running in the robot link
process (:mod:`evgrasp.controllers.ur_link`), so that a crash or hang of the vendor client
cannot take evgrasp down and a lost link is never reconnected.

Safety, all checked BEFORE anything is sent: every joint target is wrapped to the measured
configuration, clamped to the joint range and rate-limited to ``max_joint_speed``; the TCP of
every servo target and of every waypoint of a joint move (sampled every 0.05 rad) must lie in
the workspace box (UR base frame); speeds and accelerations are capped. Health, checked by the
link before every command: connections, fresh data (the RTDE timestamp must advance),
protective and emergency stop bits. On a fault the link sends one stop request (servoStop,
stopJ, stopScript; ``stop`` over the dashboard when ur_rtde cannot confirm it) unless the
link is lost, the fault is latched, and every later call raises
:class:`~evgrasp.controllers.errors.RobotFault` without sending anything; a lost, dead or hung
link is also answered by ``stop`` over the dashboard. ``close()`` (also on Ctrl-C or any
exception, via ``with``) stops the script and disconnects.
"""

from __future__ import annotations

import contextlib
import math
import time

import mujoco
import numpy as np

from evgrasp.assets.arm import ARM_JOINTS, arm_qpos_indices
from evgrasp.assets.models import arm_model
from evgrasp.controllers.errors import ControllerError, RobotFault
from evgrasp.controllers.ik_controller import wrap_to_pi
from evgrasp.controllers.ur_link import UrLink
from evgrasp.controllers.ur_rtde_config import UrRtdeConfig
from evgrasp.core.transforms import site_pose_world


class ArmKinematics:
    """Forward kinematics of the UR5e + gripper model (flange and TCP) for target checks."""

    def __init__(self) -> None:
        self.model = arm_model()  # ur5e.xml alone: the arm, the gripper's tcp, no world
        self.data = mujoco.MjData(self.model)
        self._qa = arm_qpos_indices(self.model)
        jr = self.model.jnt_range[[self.model.joint(j).id for j in ARM_JOINTS]]
        self.lower, self.upper = jr[:, 0], jr[:, 1]

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_base_flange, T_base_tcp), each (4, 4), for joints ``q`` [rad]."""
        self.data.qpos[self._qa] = q
        mujoco.mj_kinematics(self.model, self.data)
        return (
            site_pose_world(self.model, self.data, "flange"),
            site_pose_world(self.model, self.data, "tcp"),
        )


def check_workspace(kin: ArmKinematics, q: np.ndarray, cfg: UrRtdeConfig) -> None:
    """Raise ControllerError when the TCP at joints ``q`` [rad] is outside ``cfg``'s box."""
    p = kin.poses(q)[1][:3, 3]
    lo, hi = np.asarray(cfg.workspace_min), np.asarray(cfg.workspace_max)
    if np.any(p < lo) or np.any(p > hi):
        raise ControllerError(
            f"target TCP {np.round(p, 3).tolist()} is outside the workspace box "
            f"{lo.tolist()}..{hi.tolist()}: refused, nothing sent"
        )


def guard_joint_target(
    q: np.ndarray, ref: np.ndarray, lower: np.ndarray, upper: np.ndarray, max_step: float
) -> np.ndarray:
    """The joint target that may be sent after ``ref`` [rad]: 6 finite values (else
    ControllerError), wrapped to the turn nearest ``ref``, clamped to [lower, upper] and
    moved at most ``max_step`` [rad] per joint (the speed cap times the servo period)."""
    q = np.asarray(q, dtype=float)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise ControllerError(f"joint target must be 6 finite values, got {q.tolist()}")
    q = np.clip(wrap_to_pi(q, ref), lower, upper)
    return ref + np.clip(q - ref, -max_step, max_step)


class UrRtdeRobot:
    """Args: config, gripper (a :class:`RobotiqSocketGripper` or None), ``execute`` (connect
    the control interface; False = read-only).

    ``motions_sent`` counts the motion commands that reached the link (servo targets, joint
    moves, gripper moves): 0 means the arm was never asked to move.
    """

    def __init__(self, config: UrRtdeConfig, gripper=None, execute: bool = False) -> None:
        self.c_cfg = config
        self.control_period_s = 1.0 / config.frequency
        self.kin = ArmKinematics()
        self.gripper_dev = gripper
        self.motions_sent = 0
        self.execute = execute
        self._local_fault: str | None = None
        self.dashboard_reply: str | None = None
        """The controller's answer to a ``stop`` sent over the dashboard (lost or dead link)."""
        self._link: UrLink | None = None
        self._q_cmd: np.ndarray | None = None
        self._q, self._state_time = np.zeros(6), -math.inf
        if execute and not config.armed:
            self.close()
            raise ControllerError("robot.armed is false in the configuration: not moving")
        try:
            self._link = UrLink(config, execute)
        except ControllerError:
            self.close()
            raise
        if self._link.lock_problem is not None:
            from evgrasp.core.files import log

            log(f"warning: {self._link.lock_problem}; ur_rtde may reconnect on a lost link")

    def __enter__(self) -> UrRtdeRobot:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def fault(self) -> str | None:
        """The latched fault, or None."""
        if self._local_fault is not None:
            return self._local_fault
        return self._link.fault if self._link is not None else None

    def _request(self, kind: str, *args):
        if self._local_fault is not None:
            raise RobotFault(self._local_fault)
        if self._link is None:
            raise ControllerError("the robot connection is closed")
        return self._link.request(kind, *args)

    def _control(self) -> None:
        if not self.execute:
            raise ControllerError("read-only robot connection (dry run): motion not sent")

    # ----------------------------------------------------------------- guards
    def _guard_joint_target(self, q: np.ndarray) -> np.ndarray:
        ref = self._q_cmd if self._q_cmd is not None else self.joint_positions()
        step = self.c_cfg.max_joint_speed * self.control_period_s
        return guard_joint_target(q, ref, self.kin.lower, self.kin.upper, step)

    def check_workspace(self, q: np.ndarray) -> None:
        """Raise ControllerError when the TCP at joints ``q`` leaves the workspace box."""
        check_workspace(self.kin, q, self.c_cfg)

    # ----------------------------------------------------------------- Robot interface
    def joint_positions(self) -> np.ndarray:
        # A servo answer carries the state: reuse it within half a period (the RTDE data
        # changes once a period), which saves a round trip to the link per servo cycle.
        if time.monotonic() - self._state_time > 0.5 * self.control_period_s:
            self._store_state(self._request("state"))
        return self._q.copy()

    def _store_state(self, state) -> None:
        self._q, self._state_time = np.array(state[0]), time.monotonic()

    def flange_pose(self) -> np.ndarray:
        return self.kin.poses(self.joint_positions())[0]

    def servo_joints(self, q: np.ndarray) -> None:
        t0 = time.perf_counter()
        self._control()
        q = self._guard_joint_target(q)
        self.check_workspace(q)
        self.motions_sent += 1
        self._store_state(self._request("servo", q.tolist()))
        self._q_cmd = q
        _sleep_until(t0 + self.control_period_s)

    def move_joints(self, q: np.ndarray, speed: float = 1.0, accel: float = 1.4) -> None:
        """moveJ, sent asynchronously so that health and the watchdog are served while it
        runs; returns when the arm has settled at ``q`` (within 2 mrad)."""
        self._control()
        q = np.asarray(q, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ControllerError(f"joint target must be 6 finite values, got {q.tolist()}")
        q0 = self.joint_positions()
        q = np.clip(wrap_to_pi(q, q0), self.kin.lower, self.kin.upper)
        dist = float(np.max(np.abs(q - q0)))
        for s in np.linspace(0.0, 1.0, max(2, math.ceil(dist / 0.05) + 1)):
            self.check_workspace(q0 + s * (q - q0))
        speed = min(speed, self.c_cfg.max_joint_speed)
        accel = min(accel, self.c_cfg.max_joint_accel)
        if not (speed > 0 and accel > 0):
            raise ControllerError(f"moveJ needs speed and acceleration > 0, got {speed}, {accel}")
        self.motions_sent += 1
        self._request("move", q.tolist(), speed, accel)
        deadline = time.monotonic() + dist / speed + speed / accel + 3.0
        while True:
            t0 = time.perf_counter()
            q_now, qd_now = self._request("state")
            err = float(np.max(np.abs(np.asarray(q_now) - q)))
            if err < 2e-3 and np.max(np.abs(qd_now)) < 1e-2:
                break
            if time.monotonic() > deadline:
                self._request("stop")
                self._local_fault = f"moveJ did not reach its target (off by {err:.3f} rad)"
                raise RobotFault(self._local_fault)
            _sleep_until(t0 + self.control_period_s)
        self._q_cmd = q

    def gripper(self, position: int, speed: int = 255, force: int = 150) -> None:
        if self.gripper_dev is None:
            raise ControllerError("no gripper configured")
        self._control()
        self._request("state")  # health first: no gripper motion on a faulted arm
        self.motions_sent += 1
        try:
            self.gripper_dev.move(position, speed, force)
        except RobotFault as exc:
            self._halt(str(exc))

    def gripper_holding(self) -> bool:
        if self.gripper_dev is None:
            return False
        try:
            return self.gripper_dev.holding()
        except RobotFault as exc:
            self._halt(str(exc))

    def _halt(self, problem: str) -> None:
        """A fault outside the link (the gripper socket): latch it, stop the arm, raise."""
        self._local_fault = problem
        if self._link is not None and self._link.fault is None:
            with contextlib.suppress(RobotFault, ControllerError):
                self._link.request("halt", problem)
        raise RobotFault(problem)

    def hold(self, seconds: float) -> None:
        """Stream the last target (keeps the watchdog fed and health checked)."""
        if self._q_cmd is None:
            self._q_cmd = self.joint_positions()
        for _ in range(max(1, round(seconds / self.control_period_s))):
            self.servo_joints(self._q_cmd)

    def stop(self) -> None:
        """Stop the motion; the session (script, watchdog) stays up for what follows.
        Does nothing once a fault is latched (the link already stopped the arm)."""
        if self._link is not None and self.fault is None and self.execute:
            with contextlib.suppress(RobotFault):
                self._request("stop")

    def close(self) -> None:
        """Stop the script and disconnect (safe to call twice)."""
        if self._link is not None:
            self._link.close()
            self.dashboard_reply = self._link.dashboard_reply
            self._link = None
        if self.gripper_dev is not None:
            self.gripper_dev.close()
            self.gripper_dev = None


def _sleep_until(t_end: float) -> None:
    """Sleep until ``time.perf_counter()`` reaches ``t_end`` (the servo period)."""
    delay = t_end - time.perf_counter()
    if delay > 0:
        time.sleep(delay)
