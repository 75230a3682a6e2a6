"""The real UR5e (or ``evgrasp ursim``) behind the :class:`~evgrasp.controllers.interfaces.Robot`
interface, over ur_rtde 1.6.5 (``rtde_control`` / ``rtde_receive``).

Safety, all checked BEFORE anything is sent: every joint target is wrapped to the measured
configuration, clamped to the joint range and rate-limited to ``max_joint_speed``; the TCP of
every servo target and of every waypoint of a joint move (sampled every 0.05 rad) must lie in
the workspace box (UR base frame); speeds and accelerations are capped. Health, checked on
every call: connection, fresh data (the RTDE timestamp must advance), protective and emergency
stop bits. On a fault the backend sends one stop request (servoStop, stopJ, stopScript), latches
the fault and raises :class:`~evgrasp.controllers.errors.RobotFault` on every later call
without sending anything. ``close()`` (also on Ctrl-C or any exception, via ``with``) stops
the script and disconnects.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from evgrasp.controllers.errors import ControllerError, RobotFault
from evgrasp.controllers.ik_controller import ik_model, wrap_to_pi
from evgrasp.controllers.interfaces import WORKSPACE_MAX, WORKSPACE_MIN
from evgrasp.envs.cameras import site_pose_world
from evgrasp.envs.scene import ARM_JOINTS, arm_qpos_indices

PROTECTIVE_STOP_BIT = 2
EMERGENCY_STOP_BITS = (5, 6, 7)  # system / robot / (any) emergency stop
FAULT_BITS = (8, 9, 10)  # violation, fault, stopped due to safety


@dataclass(frozen=True)
class UrRtdeConfig:
    """``[robot]`` settings of the ur_rtde backend. Rates in [Hz], speeds in [rad/s] / [m/s],
    lengths in [m], the workspace box in the UR base frame.

    Attributes:
        host: Robot (or emulator) address.
        frequency: RTDE / servo rate (500 on e-Series).
        max_joint_speed: Cap on joint speed for servo targets and moveJ.
        max_joint_accel: Cap on joint acceleration for moveJ.
        servo_lookahead: servoJ lookahead time in [s] (0.03..0.2).
        servo_gain: servoJ proportional gain (100..2000).
        watchdog_hz: Minimum kick rate; the controller stops the script below it (0 = off).
            2 Hz by default: rendering and perception in this Python process can pause the
            kicking thread for ~0.1 s (GIL), so 10 Hz would trip without any fault.
        stall_timeout_s: Fault when the RTDE timestamp has not advanced for this long.
        heartbeat_timeout_s: The watchdog is kicked only while the program called the
            robot within this time (10 s: an emulated 2 s accumulation plus perception can
            take several seconds on a loaded machine without touching the robot).
        workspace_min: Lower corner (x, y, z) of the allowed TCP box.
        workspace_max: Upper corner of the allowed TCP box.
        armed: Must be true (with ``--execute``) for anything that moves the arm to be sent.
    """

    host: str = "127.0.0.2"
    frequency: float = 500.0
    max_joint_speed: float = 1.0
    max_joint_accel: float = 1.4
    servo_lookahead: float = 0.1
    servo_gain: float = 300.0
    watchdog_hz: float = 2.0
    stall_timeout_s: float = 0.5
    heartbeat_timeout_s: float = 10.0
    workspace_min: tuple[float, float, float] = WORKSPACE_MIN
    workspace_max: tuple[float, float, float] = WORKSPACE_MAX
    armed: bool = False


class ArmKinematics:
    """Forward kinematics of the UR5e + gripper model (flange and TCP) for target checks."""

    def __init__(self) -> None:
        self.model = ik_model()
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
            f"{list(lo)}..{list(hi)}: refused, nothing sent"
        )


class UrRtdeRobot:
    """Args: config, gripper (a :class:`RobotiqSocketGripper` or None), ``execute`` (connect
    the control interface; False = read-only)."""

    def __init__(self, config: UrRtdeConfig, gripper=None, execute: bool = False) -> None:
        import rtde_control
        import rtde_receive

        self.c_cfg = config
        self.control_period_s = 1.0 / config.frequency
        self.kin = ArmKinematics()
        self.gripper_dev = gripper
        self.fault: str | None = None
        self._link_lost = False
        self._ctrl = None
        self._lock = threading.RLock()  # one caller of the control interface at a time
        self._beat: threading.Event | None = None
        self._alive = time.monotonic()
        try:
            self._recv = rtde_receive.RTDEReceiveInterface(config.host, config.frequency)
        except RuntimeError as exc:
            raise ControllerError(f"cannot connect to the robot at {config.host}: {exc}") from exc
        self._last_ts, self._last_ts_change = self._recv.getTimestamp(), time.monotonic()
        self._q_cmd: np.ndarray | None = None
        if execute:
            if not config.armed:
                self.close()
                raise ControllerError("robot.armed is false in the configuration: not moving")
            try:
                self._ctrl = rtde_control.RTDEControlInterface(config.host, config.frequency)
            except RuntimeError as exc:
                self.close()
                raise ControllerError(
                    f"cannot start robot control at {config.host}: {exc}"
                ) from exc
            if config.watchdog_hz > 0:
                self._ctrl.setWatchdog(config.watchdog_hz)
                self._start_heartbeat()

    def _start_heartbeat(self) -> None:
        """Kick the watchdog at 4x its rate while the policy is alive: the kicks stop when no
        robot method was called for ``heartbeat_timeout_s`` (a hung program; a dead one stops
        them at once), and the controller then stops the arm within 1 / watchdog_hz."""
        self._alive = time.monotonic()
        self._beat = threading.Event()

        def beat() -> None:
            period = 0.25 / self.c_cfg.watchdog_hz
            while not self._beat.wait(period):
                if time.monotonic() - self._alive > self.c_cfg.heartbeat_timeout_s:
                    continue
                with self._lock:
                    if self._ctrl is None or self.fault is not None:
                        return
                    try:
                        self._ctrl.kickWatchdog()
                    except RuntimeError:
                        return

        self._beat_thread = threading.Thread(target=beat, name="ur-watchdog", daemon=True)
        self._beat_thread.start()

    def __enter__(self) -> UrRtdeRobot:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----------------------------------------------------------------- health
    def _check(self) -> None:
        self._alive = time.monotonic()
        if self.fault is not None:
            raise RobotFault(self.fault)
        problem, lost = None, False
        try:
            if not self._recv.isConnected():
                problem, lost = "lost the RTDE connection to the robot", True
            else:
                ts = self._recv.getTimestamp()
                now = time.monotonic()
                if ts != self._last_ts:
                    self._last_ts, self._last_ts_change = ts, now
                elif now - self._last_ts_change > self.c_cfg.stall_timeout_s:
                    problem = f"robot data stalled for {now - self._last_ts_change:.1f} s"
                bits = int(self._recv.getSafetyStatusBits())
                if bits & (1 << PROTECTIVE_STOP_BIT):
                    problem = "protective stop on the robot"
                elif any(bits & (1 << b) for b in EMERGENCY_STOP_BITS):
                    problem = "emergency stop on the robot"
                elif any(bits & (1 << b) for b in FAULT_BITS):
                    problem = f"robot safety fault (safety status bits {bits:#x})"
        except RuntimeError as exc:
            problem, lost = f"robot communication failed: {exc}", True
        if problem is not None:
            self._on_fault(problem, lost)

    def _on_fault(self, problem: str, link_lost: bool = False) -> None:
        """Send one stop request (unless the link is gone), latch the fault, raise.

        Over a lost link nothing is sent: the client would block trying to reconnect, and a
        UR controller stops the control script by itself when its RTDE client disappears."""
        self.fault = problem
        self._link_lost = link_lost
        if not link_lost:
            self._stop_now()
        raise RobotFault(problem)

    def _stop_now(self, end_script: bool = True) -> None:
        """servoStop + stopJ; with ``end_script`` also stop the heartbeat and the script."""
        if self._ctrl is None:
            return
        c = self._ctrl
        calls = [c.servoStop, lambda: c.stopJ(2.0)]
        if end_script:
            if self._beat is not None:
                self._beat.set()
            calls.append(c.stopScript)
        for call in calls:
            try:
                call()
            except RuntimeError:
                break

    def _control(self):
        if self._ctrl is None:
            raise ControllerError("read-only robot connection (dry run): motion not sent")
        return self._ctrl

    # ----------------------------------------------------------------- guards
    def _guard_joint_target(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ControllerError(f"joint target must be 6 finite values, got {q}")
        ref = self._q_cmd if self._q_cmd is not None else self.joint_positions()
        q = np.clip(wrap_to_pi(q, ref), self.kin.lower, self.kin.upper)
        step = self.c_cfg.max_joint_speed * self.control_period_s
        return ref + np.clip(q - ref, -step, step)

    def check_workspace(self, q: np.ndarray) -> None:
        """Raise ControllerError when the TCP at joints ``q`` leaves the workspace box."""
        check_workspace(self.kin, q, self.c_cfg)

    # ----------------------------------------------------------------- Robot interface
    def joint_positions(self) -> np.ndarray:
        self._check()
        return np.array(self._recv.getActualQ())

    def flange_pose(self) -> np.ndarray:
        return self.kin.poses(self.joint_positions())[0]

    def servo_joints(self, q: np.ndarray) -> None:
        q = self._guard_joint_target(q)
        self.check_workspace(q)
        self._check()
        c, cfg = self._control(), self.c_cfg
        t0 = c.initPeriod()
        try:
            with self._lock:
                c.servoJ(
                    q.tolist(), 0.5, 0.5, self.control_period_s, cfg.servo_lookahead, cfg.servo_gain
                )
        except RuntimeError as exc:
            self._on_fault(f"servoJ failed (robot connection lost?): {exc}", link_lost=True)
        self._q_cmd = q
        c.waitPeriod(t0)

    def move_joints(self, q: np.ndarray, speed: float = 1.0, accel: float = 1.4) -> None:
        """moveJ, sent asynchronously so that health and the watchdog are served while it
        runs; returns when the arm has settled at ``q`` (within 2 mrad)."""
        q = np.asarray(q, dtype=float)
        q0 = self.joint_positions()
        q = np.clip(wrap_to_pi(q, q0), self.kin.lower, self.kin.upper)
        dist = float(np.max(np.abs(q - q0)))
        for s in np.linspace(0.0, 1.0, max(2, math.ceil(dist / 0.05) + 1)):
            self.check_workspace(q0 + s * (q - q0))
        speed = min(speed, self.c_cfg.max_joint_speed)
        accel = min(accel, self.c_cfg.max_joint_accel)
        c = self._control()
        self._check()
        try:
            with self._lock:
                c.servoStop()
                ok = c.moveJ(q.tolist(), speed, accel, True)
        except RuntimeError as exc:
            self._on_fault(f"moveJ failed (robot connection lost?): {exc}", link_lost=True)
        if not ok:
            self._on_fault("the controller refused moveJ")
        deadline = time.monotonic() + dist / speed + speed / accel + 3.0
        while True:
            t0 = c.initPeriod()
            q_now = self.joint_positions()  # checks health
            if np.max(np.abs(q_now - q)) < 2e-3 and np.max(np.abs(self._recv.getActualQd())) < 1e-2:
                break
            if time.monotonic() > deadline:
                self._on_fault(
                    f"moveJ did not reach its target (off by {np.max(np.abs(q_now - q)):.3f} rad)"
                )
            c.waitPeriod(t0)
        self._q_cmd = q

    def gripper(self, position: int, speed: int = 255, force: int = 150) -> None:
        if self.gripper_dev is None:
            raise ControllerError("no gripper configured")
        self._check()
        self._control()
        self.gripper_dev.move(position, speed, force)

    def gripper_holding(self) -> bool:
        return self.gripper_dev is not None and self.gripper_dev.holding()

    def hold(self, seconds: float) -> None:
        """Stream the last target (kicks the watchdog, keeps checking health)."""
        if self._q_cmd is None:
            self._q_cmd = self.joint_positions()
        for _ in range(max(1, round(seconds / self.control_period_s))):
            self.servo_joints(self._q_cmd)

    def stop(self) -> None:
        """Stop the motion; the session (script, watchdog) stays up for what follows."""
        if self.fault is None:
            self._stop_now(end_script=False)

    def close(self) -> None:
        """Stop the script and disconnect (safe to call twice)."""
        if self._beat is not None:
            self._beat.set()
            self._beat_thread.join(timeout=2.0)
            self._beat = None
        if self._ctrl is not None:
            if self.fault is None:
                self._stop_now()
            if not self._link_lost:
                with contextlib.suppress(RuntimeError):
                    self._ctrl.disconnect()
            self._ctrl = None
        if getattr(self, "_recv", None) is not None:
            with contextlib.suppress(RuntimeError):
                self._recv.disconnect()
            self._recv = None
        if self.gripper_dev is not None:
            self.gripper_dev.close()
