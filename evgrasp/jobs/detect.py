"""``evgrasp detect``: randomized simulated trials (or a recording) of transparent-cube detection.

Each simulated trial: a randomized scene (cube position/yaw on the sponge, light intensity and
direction, sponge shade, sensor noise seed); the arm servos the eye-in-hand cameras to the
observation pose (event camera straight down, 0.36 m above the sponge top) and holds still;
the event camera accumulates ``--accumulate`` seconds (fast static path); the depth camera
measures the sponge through the cube; the cube is detected and localised in the UR base frame.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evgrasp.core.errors import UsageError
from evgrasp.core.files import log, write_png
from evgrasp.core.progress import Progress
from evgrasp.envs.cameras import (
    camera_intrinsics,
    camera_pose_world,
)
from evgrasp.envs.observation import observation_pose, servo_to
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import (
    SPONGE_SIZE,
    SceneOptions,
    cube_yaw,
)
from evgrasp.envs.world import SimScene
from evgrasp.jobs.detection_summary import detection_summary
from evgrasp.jobs.outputs import refuse_overwrite
from evgrasp.perception.cube_detection import CubeDetection, detect_cube
from evgrasp.perception.cube_perception import CameraModel, CubePerception
from evgrasp.perception.detection_image import annotate
from evgrasp.perception.events import EventEmulator

DEFAULT_WINDOW_S = 20.0
"""Default accumulation window [s]: the thesis's window, where the accumulation experiment's
cube contrast is near its best (10-20 s) on the measured Gen3 noise at the lab's 800 lux."""


@dataclass
class Observation:
    counts: np.ndarray
    depth: np.ndarray
    T_world_cam: np.ndarray
    T_world_depth: np.ndarray
    window_s: float


def detect_and_localise(obs: Observation, model, cube_size: float, camera: CameraModel):
    """The policy's perception on one simulated observation (camera poses from the sim):
    ``camera`` is the event camera's model (preset or calibration)."""
    # Express both cameras relative to the event camera (the "flange" here is the camera).
    event = camera.with_pose(np.eye(4))
    T_cam_depth = np.linalg.inv(obs.T_world_cam) @ obs.T_world_depth
    depth = camera_intrinsics(model, "depth_camera").with_pose(T_cam_depth)
    perception = CubePerception(event, depth, cube_size, SPONGE_SIZE[2])
    return perception.locate(obs.counts, obs.window_s, obs.depth, obs.T_world_cam)


def yaw_error_deg(a: float, b: float) -> float:
    d = (a - b) % (math.pi / 2)
    return math.degrees(min(d, math.pi / 2 - d))


def run_sim(trials: int, seed: int, window: float, empty_trials: int = 20,
            calib: str | None = None, save_images: Path | None = None,
            quiet: bool = False, save_failures_only: bool = False,
            preset="evk1-vga") -> dict:  # fmt: skip
    """Randomized trials with a cube, plus ``empty_trials`` scenes without one."""
    from evgrasp.perception.calibration_io import read_opencv_yaml

    rng = np.random.default_rng(seed)
    pos_err, yaw_err, failures, times, per_trial = [], [], [], [], []
    detected = false_pos = 0
    intr_override = read_opencv_yaml(calib)[0] if calib else None
    with Progress(trials + empty_trials, "detect", enabled=not quiet) as bar:
        for k in range(trials + empty_trials):
            with_cube = k < trials
            scene = SimScene.random(rng, SceneOptions(include_cube=with_cube))
            opts, model, data = scene.options, scene.model, scene.data
            servo_to(model, data, observation_pose(model))
            renderer = SceneRenderer(model)
            em = EventEmulator(preset, seed=int(rng.integers(2**31)))
            rad = renderer.radiance(data)
            depth = renderer.depth(data, rng)
            # Timed: static accumulation (fast path) + detection + localisation.
            t0 = time.perf_counter()
            em.reset(rad)
            counts = em.accumulate_static(rad, window)
            obs = Observation(counts, depth, camera_pose_world(model, data, "event_camera"),
                              camera_pose_world(model, data, "depth_camera"), window)  # fmt: skip
            camera = intr_override if intr_override is not None else em.preset.camera
            det, pose = detect_and_localise(obs, model, opts.cube_size, camera)
            times.append(time.perf_counter() - t0)
            renderer.close()
            if with_cube:
                if pose is not None:
                    detected += 1
                    truth = data.body("cube").xpos
                    pos_err.append(float(np.linalg.norm(pose.position - truth) * 1e3))
                    yaw_err.append(yaw_error_deg(pose.yaw, cube_yaw(data)))
                    err = ((pose.position - truth) * 1e3).tolist()
                    per_trial.append({"trial": k, "error_xyz_mm": err, "yaw_error_deg": yaw_err[-1],
                                      "iou": float(pose.iou)})  # fmt: skip
                else:
                    failures.append({"trial": k, "reason": det.reason})
            elif det.found:
                false_pos += 1
            failed = (with_cube and pose is None) or (not with_cube and det.found)
            if save_images is not None and (failed or not save_failures_only):
                text = (f"err {pos_err[-1]:.1f} mm {yaw_err[-1]:.2f} deg" if with_cube and pose
                        else "")  # fmt: skip
                write_png(save_images / f"trial_{k:03d}.png", annotate(obs.counts, det, text))
            bar.update(1)
    return detection_summary(trials, detected, pos_err, yaw_err, false_pos, empty_trials, window,
                             failures, times, "calibrated" if calib else "ground_truth",
                             per_trial)  # fmt: skip


def run_recording(path: str, calib: str | None, out_png: str | None, window: float | None) -> dict:
    from evgrasp.perception.events.accumulate import count_frames
    from evgrasp.perception.events.io import read_events, require_geometry

    ev, info = read_events(path)
    require_geometry(info)
    if len(ev) == 0:
        det = CubeDetection(False, "recording has no events")
        span = 1.0
        counts = np.zeros((2, info.height, info.width))
    else:
        t0 = int(ev["t"][0])
        span = (int(ev["t"][-1]) - t0) / 1e6 if window is None else window
        counts = count_frames(ev, (info.height, info.width), t0, t0 + int(span * 1e6) + 1)
        det = detect_cube(counts, max(span, 1e-6))
    out = {"file": path, "found": det.found, "reason": det.reason, "window_s": span,
           "centroid_px": det.centroid_px, "angle_deg": det.angle_deg,
           "confidence": det.confidence}  # fmt: skip
    if out_png:
        write_png(out_png, annotate(counts, det))
        out["png"] = out_png
    if calib:
        out["calibration"] = calib
    return out


def cmd_detect(args: argparse.Namespace) -> dict:
    if args.accumulate is not None and not args.accumulate > 0:
        raise UsageError(f"--accumulate must be positive, got {args.accumulate}")
    if args.calib and not Path(args.calib).is_file():
        raise UsageError(f"calibration file {args.calib!r} does not exist")
    if args.recording and (
        getattr(args, "object", "cube") != "cube" or getattr(args, "unknown", False)
    ):
        raise UsageError(
            "--object / --unknown apply to --sim (a recording is searched for the cube)"
        )
    if args.recording:
        png = args.out or "detection.png"
        if Path(png).suffix.lower() != ".png":
            raise UsageError(f"--out must be a .png file (a PNG is written), got {png!r}")
        refuse_overwrite([png], [args.recording, args.calib])
        result = run_recording(args.recording, args.calib, png, args.accumulate)
        if not args.json:
            print("found" if result["found"] else f"not found: {result['reason']}")
        return result
    if not args.sim:
        raise UsageError("give --sim or --recording FILE")
    if args.trials < 1 or args.empty_trials < 0:
        raise UsageError(f"--trials must be >= 1 and --empty-trials >= 0, got {args.trials}, "
                         f"{args.empty_trials}")  # fmt: skip
    save = Path(args.save_images) if args.save_images else None
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
    from evgrasp.perception.events import get_preset

    kind = getattr(args, "object", "cube")
    if kind != "cube" or getattr(args, "unknown", False) or getattr(args, "object_size", None):
        return _cmd_detect_object(args, kind, save)
    result = run_sim(args.trials, args.seed, args.accumulate or DEFAULT_WINDOW_S,
                     args.empty_trials, args.calib, save, args.quiet,
                     preset=get_preset(getattr(args, "preset", "evk1-vga")))  # fmt: skip
    if not args.json:
        pe, ye = result["position_error_mm"], result["yaw_error_deg"]
        print(f"detected {result['detected']}/{result['trials']}; position error median "
              f"{pe['median']} mm, p95 {pe['p95']}; yaw median {ye['median']} deg; false "
              f"positives {result['false_positives']}/{result['empty_trials']}")  # fmt: skip
    if not args.quiet:
        log(f"detect: {result['seconds_per_detection']['median'] or 0:.2f} s/detection")
    return result


def _cmd_detect_object(args: argparse.Namespace, kind: str, save: Path | None) -> dict:
    """``detect --sim --object KIND`` (:mod:`evgrasp.jobs.object_detect`)."""
    from evgrasp.envs.objects import check_object_option, object_size
    from evgrasp.jobs.object_detect import run_object_sim
    from evgrasp.perception.events import get_preset

    check_object_option(kind)
    if args.calib:
        raise UsageError("--calib applies to the cube only")
    result = run_object_sim(kind, args.trials, args.seed, args.accumulate or DEFAULT_WINDOW_S,
                            args.empty_trials, save, args.quiet,
                            preset=get_preset(getattr(args, "preset", "evk1-vga")),
                            unknown=args.unknown,
                            size=object_size(kind, args.object_size))  # fmt: skip
    if not args.json:
        pe = result["position_error_mm"]
        print(f"{kind}: detected {result['detected']}/{result['trials']}; position error median "
              f"{pe['median']} mm, p95 {pe['p95']}; false positives "
              f"{result['false_positives']}/{result['empty_trials']}")  # fmt: skip
    return result
