"""``evgrasp run --config FILE [--execute] [--yes] [--json]``: the scripted grasp on the
configured backends.

Dry run (the default): the robot is only read (no control interface, no script, no gripper
command); the policy runs against a :class:`DryRunRobot` that assumes perfect tracking, with
the emulated cameras rendered at the planned poses, and the planned motions are printed. With
``--execute`` and ``[robot] armed = true`` it moves the arm, after a confirmation on a terminal
unless ``--yes``.

Exit status (also ``exit_code`` in the JSON), for scripts:

* 0: the grasp succeeded (dry run: the planned grasp succeeded);
* 2: refused before moving: a bad configuration or argument, ``armed = false``, the robot
  unreachable, or a target refused by the guards before anything was sent;
* 3: a robot fault (protective / emergency stop, lost, stalled or crashed link) or an
  unexpected error while moving; the arm was stopped and nothing more was sent;
* 4: the grasp failed (cube not found, not held, ...); the arm retreated to the safe pose.
"""

from __future__ import annotations

import argparse
import enum
import sys
import time
from pathlib import Path

import numpy as np

from evgrasp.config import ConfigError, RunConfig, load_config
from evgrasp.controllers.dry_run import DryRunRobot
from evgrasp.core.files import log


class RunExit(enum.IntEnum):
    """Exit status of ``evgrasp run`` (see the module docstring)."""

    SUCCESS = 0
    REFUSED = 2
    FAULT = 3
    FAILED = 4


def run_exit(success: bool, aborted: bool, moved: bool) -> RunExit:
    """The exit status of an outcome."""
    if success:
        return RunExit.SUCCESS
    if aborted:
        return RunExit.FAULT
    return RunExit.FAILED if moved else RunExit.REFUSED


def _perception(cfg: RunConfig, model, cube_size: float):
    """CubePerception from the calibration file (intrinsics + hand-eye) or the model's truth."""
    from evgrasp.envs.cameras import mounted_camera
    from evgrasp.envs.scene import SPONGE_SIZE
    from evgrasp.perception.cube_perception import CubePerception
    from evgrasp.perception.events import get_preset

    p = get_preset("evk1-vga")
    event = mounted_camera(model, "event_camera", p.camera)
    if cfg.calibration_file:
        from evgrasp.perception.calibration_io import read_opencv_yaml

        intr, w, h, T = read_opencv_yaml(cfg.calibration_file)
        if (w, h) != (p.width, p.height):
            raise ConfigError(f"{cfg.calibration_file}: {w}x{h} does not match the 640x480 camera")
        event = intr.with_pose(T if T is not None else event.T_flange_cam)
    depth = mounted_camera(model, "depth_camera")
    return CubePerception(event, depth, cube_size, SPONGE_SIZE[2])


def _confirm(cfg: RunConfig, assume_yes: bool) -> None:
    if assume_yes:
        return
    if not sys.stdin.isatty():
        raise ConfigError("--execute needs confirmation on a terminal, or --yes")
    target = "the simulated arm" if cfg.backend == "sim" else f"the robot at {cfg.robot.host}"
    answer = input(f"Move {target}? Type 'yes' to continue: ")
    if answer.strip().lower() != "yes":
        raise ConfigError("not confirmed: nothing was sent")


def _sources(cfg: RunConfig, robot, twin, in_twin: bool):
    """Event and depth sources; ``in_twin``: the robot IS the twin's arm (sim backend)."""
    from evgrasp.envs import sensors

    ev = cfg.event
    if in_twin and ev.source == "emulated" and cfg.depth.source == "emulated":
        from evgrasp.envs.sim_robot import MujocoDepthSource, MujocoEventSource
        from evgrasp.perception.events import EventEmulator

        return (
            MujocoEventSource(robot, EventEmulator(seed=cfg.seed), twin.renderer),
            MujocoDepthSource(robot, twin.renderer, np.random.default_rng(cfg.seed)),
        )
    if ev.source == "emulated":
        events = sensors.TwinEventSource(robot, twin, seed=cfg.seed)
    elif ev.source == "file":
        events = sensors.FileEventSource(robot, ev.path)
    elif ev.source == "inivation":
        from evgrasp.controllers.inivation import inivation_source

        events = inivation_source(robot, ev.serial)
    else:
        events = sensors.prophesee_source(robot)
    if cfg.depth.source == "emulated":
        depth = sensors.TwinDepthSource(robot, twin, seed=cfg.seed)
    elif cfg.depth.source == "realsense":
        from evgrasp.controllers.realsense import realsense_source

        depth = realsense_source()
    else:
        depth = None
    return events, depth


def run_configured(cfg: RunConfig, execute: bool, video: str | None = None) -> dict:
    """Run the scripted grasp on the configured backends. Returns the outcome.

    ``video``: an MP4 of the run (external view of the scene twin | event frame with the
    detection | depth, captioned), on every backend.
    """
    from evgrasp.controllers.grasp_policy import GraspPolicy, PolicyConfig
    from evgrasp.controllers.ik_controller import IKController
    from evgrasp.envs.observation import observation_poses
    from evgrasp.envs.scene import HOME_Q
    from evgrasp.envs.sensors import SceneTwin

    if execute and not cfg.robot.armed:
        raise ConfigError(f"{cfg.path}: [robot] armed = false; set it to true to move the arm")
    twin = SceneTwin(cfg.seed)
    model = twin.model
    observe = observation_poses(model)
    ik = IKController()
    perception = _perception(cfg, model, twin.options.cube_size)
    policy_cfg = PolicyConfig(
        window_s=cfg.event.window_s,
        workspace_min=cfg.robot.workspace_min,
        workspace_max=cfg.robot.workspace_max,
    )
    closers = [twin.close]
    out: dict = {"backend": cfg.backend, "executed": bool(execute), "config": cfg.path}
    t0 = time.perf_counter()
    film = None
    if video:
        from evgrasp.envs.video import EpisodeVideo

        film = EpisodeVideo(video, twin.model)
        closers.append(film.close)
    try:
        in_twin = cfg.backend == "sim" and execute
        if in_twin:
            from evgrasp.envs.sim_robot import MujocoRobot

            robot = MujocoRobot(twin.model, twin.data, on_step=film.on_step if film else None)
        elif cfg.backend == "sim":
            robot = DryRunRobot(HOME_Q, cfg.robot)
        else:
            robot = _ur_robot(cfg, execute, closers)
        inner = robot
        if film is not None and not in_twin:
            from evgrasp.envs.video_robot import VideoRobot

            robot = VideoRobot(robot, twin, film)
        events, depth = _sources(cfg, robot, twin, in_twin)
        policy = GraspPolicy(robot, events, depth, perception, ik, observe, HOME_Q, policy_cfg)
        if film is not None:
            what = f"{cfg.backend}{'' if execute else ' (dry run)'}"
            film.start_episode(f"evgrasp run: {what}   seed {cfg.seed}", policy, twin.data,
                               perception.event, twin.options.cube_size)  # fmt: skip
        result = policy.run()
        if film is not None:
            film.end_episode(bool(result.success), result.reason)
    finally:
        for close in reversed(closers):
            close()
    robot = inner
    if isinstance(robot, DryRunRobot):
        robot.close()
        out["motions"] = robot.motions
        out["planned_motions"] = len(robot.motions)
    out.update(
        success=bool(result.success),
        phase=result.phase,
        reason=result.reason,
        attempts=result.attempts,
        aborted=result.aborted,
        # Whether the arm moved: a dry run never moves it (its plan did, in `planned_motions`).
        moved=bool(result.moved and execute),
        wall_seconds=time.perf_counter() - t0,
    )
    if getattr(robot, "dashboard_reply", None) is not None:
        out["dashboard_stop"] = robot.dashboard_reply
    if result.cube is not None:
        out["cube_position"] = np.round(result.cube.position, 4).tolist()
    if cfg.backend == "sim" and execute:
        out["cube_lift_m"] = twin.cube_lift()
        if out["success"] and out["cube_lift_m"] < 0.1:
            out.update(success=False, reason=f"cube lifted only {out['cube_lift_m']:.3f} m")
    # A dry run's planned grasp that failed after planning motions is `failed`, as it would be.
    code = run_exit(out["success"], result.aborted, result.moved)
    out.update(outcome=code.name.lower(), exit_code=int(code))
    return out


def _ur_robot(cfg: RunConfig, execute: bool, closers: list):
    from evgrasp.controllers.robotiq_socket import RobotiqSocketGripper
    from evgrasp.controllers.ur_rtde_robot import UrRtdeRobot

    gripper = None
    if execute:
        g = cfg.gripper
        gripper = RobotiqSocketGripper(g.host, g.port, g.timeout_s)
    real = UrRtdeRobot(cfg.robot, gripper, execute=execute)
    closers.append(real.close)
    if execute:
        if gripper is not None:
            gripper.activate()
        return real
    # Dry run: read the measured joints once, then plan without sending anything.
    return DryRunRobot(real.joint_positions(), cfg.robot, real.control_period_s)


def cmd_run(args: argparse.Namespace) -> dict:
    cfg = load_config(args.config)
    video = getattr(args, "video", None)
    if video and not str(video).lower().endswith(".mp4"):
        raise ConfigError(f"--video must be an .mp4 file, got {video!r}")
    if video and Path(video).resolve() == Path(args.config).resolve():
        raise ConfigError(f"--video {video} would overwrite the input {args.config}")
    execute = bool(args.execute)
    if execute:
        _confirm(cfg, args.yes)
    else:
        log("evgrasp run: dry run (add --execute to move the arm); nothing that moves is sent")
    out = run_configured(cfg, execute, video)
    if video:
        out["video"] = str(video)
    if not args.json:
        for m in out.get("motions", []):
            print(" ".join(f"{k}={v}" for k, v in m.items()))
        status = "succeeded" if out["success"] else f"failed in {out['phase']}: {out['reason']}"
        print(f"{'grasp' if execute else 'planned grasp'} {status}")
    return out
