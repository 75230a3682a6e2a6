"""``evgrasp calibrate``: intrinsic calibration (simulated or from recordings) and hand-eye."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from evgrasp.core.files import log
from evgrasp.jobs.calibration import (
    _expand,
    _flat_from_recordings,
    _write_view_images,
    calibrate_frames,
    frames_from_recordings,
    simulate_intrinsic_captures,
    truth_intrinsics,
)
from evgrasp.jobs.outputs import refuse_overwrite
from evgrasp.perception.board_detection import Board
from evgrasp.perception.calibration import (
    detect_views,
)
from evgrasp.perception.calibration_io import (
    read_opencv_yaml,
    read_rms,
    write_opencv_yaml,
    write_ros_camera_info,
)
from evgrasp.perception.errors import PerceptionError
from evgrasp.perception.events import get_preset


def cmd_calibrate(args: argparse.Namespace) -> dict:
    t0 = time.perf_counter()
    if args.out:
        ros_out = Path(args.out).with_name(Path(args.out).stem + "_camera_info.yaml")
        inputs = [*(args.recordings or []), args.flat_dark, args.flat_bright]
        refuse_overwrite([args.out, ros_out], inputs)
    board = Board((args.squares_x, args.squares_y), args.square_size)
    preset = get_preset(getattr(args, "preset", "evk1-vga"))
    beta = preset.pixel.noise_exponent
    if args.hand_eye:
        from evgrasp.jobs.hand_eye import run_hand_eye_sim

        if not args.sim:
            raise PerceptionError("hand-eye calibration is available with --sim")
        intr, source, rms = truth_intrinsics(preset), "ground truth", None
        if args.out and Path(args.out).exists():
            # The real workflow: intrinsics first (this file), then hand-eye added to it.
            intr, w, h, _ = read_opencv_yaml(args.out)
            if (w, h) != (640, 480):
                raise PerceptionError(f"{args.out} is for a {w}x{h} camera, the sim is 640x480")
            source, rms = args.out, read_rms(args.out)
        result = run_hand_eye_sim(args.poses or 12, args.seed, args.accumulate, quiet=args.quiet,
                                  intrinsics=intr, preset=preset)  # fmt: skip
        result["intrinsics_from"] = source
        if args.out:
            write_opencv_yaml(args.out, intr, 640, 480, rms,
                              np.asarray(result["T_flange_camera"]))  # fmt: skip
            result["out"] = [args.out]
    elif args.sim:
        if (args.poses or 50) < 4:
            raise PerceptionError(f"--poses must be >= 4, got {args.poses}")
        if args.flat_seconds <= 0:
            raise PerceptionError(f"--flat-seconds must be > 0, got {args.flat_seconds}")
        raw_dir = Path(args.via_files) if args.via_files else None
        if raw_dir is not None:
            raw_dir.mkdir(parents=True, exist_ok=True)
        frames, flat, truth = simulate_intrinsic_captures(
            args.poses or 50, args.seed, args.accumulate, board,
            raw_dir, quiet=args.quiet, flat_seconds=args.flat_seconds, preset=preset,
        )  # fmt: skip
        durations = [args.accumulate] * len(frames)
        if raw_dir is not None:  # the round trip: calibrate from the written RAW files
            frames, _, durations = frames_from_recordings(frames)
        flat = None if args.no_flat else flat
        result = calibrate_frames(frames, flat, board, (640, 480), truth, durations,
                                  quiet=args.quiet, beta=beta)  # fmt: skip
    else:
        if not args.recordings:
            raise PerceptionError("give --sim or --recordings DIR_OR_FILES")
        paths = _expand(args.recordings)
        frames, (w, h), durations = frames_from_recordings(paths)
        flat = _flat_from_recordings(args.flat_dark, args.flat_bright, (w, h))
        try:
            result = calibrate_frames(frames, flat, board, (w, h), None, durations,
                                      quiet=args.quiet, beta=beta)  # fmt: skip
        except PerceptionError as exc:
            found = detect_views(frames, board, "extra", fit=False)
            missing = [p.name for p, d in zip(paths, found, strict=True)
                       if not d.found]  # fmt: skip
            raise PerceptionError(f"{exc}; no board in: {', '.join(missing) or 'none'}") from None
        result["files"] = [str(p) for p in paths]
    dets = result.pop("_detections", None)
    if args.images and dets is not None:
        _write_view_images(args.images, frames, result, dets, board.pattern)
        result["images"] = args.images
    res = result.pop("_result", None)
    if args.out and res is not None:
        write_opencv_yaml(args.out, res.intrinsics, res.width, res.height, res.rms_px)
        ros = Path(args.out).with_name(Path(args.out).stem + "_camera_info.yaml")
        write_ros_camera_info(ros, res.intrinsics, res.width, res.height)
        result["out"] = [args.out, str(ros)]
    result["wall_s"] = time.perf_counter() - t0
    if not args.json:
        if "intrinsics" in result:
            i = result["intrinsics"]
            print(f"fx {i['fx']:.2f} fy {i['fy']:.2f} cx {i['cx']:.2f} cy {i['cy']:.2f} "
                  f"k1 {i['k1']:.4f} k2 {i['k2']:.4f}; RMS {result['rms_px']:.3f} px, "
                  f"{result['n_views']} views")  # fmt: skip
        if "translation_error_mm" in result:
            print(f"hand-eye error {result['translation_error_mm']:.2f} mm, "
                  f"{result['rotation_error_deg']:.3f} deg")  # fmt: skip
    if not args.quiet:
        log(f"calibrate: {result['wall_s']:.1f} s")
    return result
