"""``evgrasp calibrate``: simulated or recorded static captures -> intrinsics, hand-eye, YAML.

Simulation uses the thesis-lab preset (``evk1-vga``, lens distortion on), so the estimate can be
compared with the ground truth the emulator used.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
import numpy as np

from evgrasp.envs.calibration_scenes import Board, intrinsic_scene, place_board, sample_board_pose
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.io_utils import log
from evgrasp.perception.board_detection import MODES, BoardSpec
from evgrasp.perception.calibration import (
    CalibrationResult,
    Intrinsics,
    calibrate_groups,
    calibrate_views,
    detect_views,
    flat_field,
)
from evgrasp.perception.calibration_io import write_opencv_yaml, write_ros_camera_info
from evgrasp.perception.errors import PerceptionError
from evgrasp.perception.events import EventEmulator
from evgrasp.progress import Progress

EVENT_SUFFIXES = (".raw", ".dat", ".h5", ".hdf5", ".npz")
FLAT_RADIANCE = 0.03
"""Uniform radiance of the simulated flat-field capture (a dark, even wall)."""


def truth_intrinsics(em: EventEmulator) -> Intrinsics:
    p = em.preset
    return Intrinsics(p.fx, p.fy, p.cx, p.cy, 0.0, p.k1, p.k2)


def simulate_intrinsic_captures(n: int, seed: int, accumulate: float, board: Board,
                                raw_dir: Path | None = None, quiet: bool = False,
                                events: bool = False):  # fmt: skip
    """Count frames of ``n`` random static board views (and a flat field), one sensor.

    With ``raw_dir`` each view's events are written there as EVT 2.0 RAW and the paths are
    returned instead of frames; ``events=True`` accumulates the same event stream in memory
    (for comparing with the files).
    """
    model = intrinsic_scene(board)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = SceneRenderer(model)
    rng = np.random.default_rng(seed)
    em = EventEmulator(seed=seed)
    frames = []
    try:
        with Progress(n, "capture", enabled=not quiet) as bar:
            for i in range(n):
                place_board(model, data, sample_board_pose(rng, model, board))
                rad = renderer.radiance(data)
                em.reset(rad)
                if events:
                    from evgrasp.perception.events.accumulate import count_frames

                    acc = np.zeros((2, em.preset.height, em.preset.width), np.int64)
                    for ev in em.static(rad, accumulate):
                        acc += count_frames(ev, em.shape)
                    frames.append(acc)
                elif raw_dir is None:
                    frames.append(em.accumulate_static(rad, accumulate))
                else:
                    from evgrasp.perception.events.io import write_events

                    path = raw_dir / f"view_{i:03d}.raw"
                    write_events(path, em.static(rad, accumulate), em.preset.width,
                                 em.preset.height)  # fmt: skip
                    frames.append(path)
                bar.update(1)
    finally:
        renderer.close()
    flat_img = np.full((em.preset.height, em.preset.width), FLAT_RADIANCE, np.float32)
    em.reset(flat_img)
    flat = em.accumulate_static(flat_img, accumulate)
    return frames, flat, truth_intrinsics(em)


def _result_dict(res: CalibrationResult, truth: Intrinsics | None) -> dict:
    out = {"intrinsics": res.intrinsics.as_dict(), "rms_px": res.rms_px,
           "n_views": len(res.used_views), "dropped_views": res.dropped_views,
           "view_rms_px": res.view_rms_px, "skew_estimated": False}  # fmt: skip
    if truth is not None:
        t = truth.as_dict()
        e = res.intrinsics.as_dict()
        out["ground_truth"] = t
        out["relative_error"] = {k: abs(e[k] - t[k]) / abs(t[k]) for k in ("fx", "fy", "cx", "cy")}
        out["abs_error"] = {k: abs(e[k] - t[k]) for k in ("k1", "k2")}
    return out


def calibrate_frames(frames: list, flat: np.ndarray | None, board: BoardSpec,
                     size: tuple[int, int], truth: Intrinsics | None) -> dict:  # fmt: skip
    """Detection in all three modes, calibration on the ``extra`` detections, groups."""
    dets = {m: detect_views(frames, board, m, flat if m == "extra" else None) for m in MODES}
    rate = {m: sum(d.found for d in dets[m]) / len(frames) for m in MODES}
    res = calibrate_views(dets["extra"], board, size)
    out = _result_dict(res, truth)
    out["detection_rate"] = rate
    out["groups"] = [None if g is None else _result_dict(g, truth)
                     for g in calibrate_groups(dets["extra"], board, size)]  # fmt: skip
    out["_result"] = res
    return out


def frames_from_recordings(paths: list[Path], width=None, height=None) -> tuple[list, tuple]:
    """Accumulate each recording over its whole duration; all must share one geometry."""
    from evgrasp.perception.events.accumulate import count_frames
    from evgrasp.perception.events.io import read_events

    frames, sizes = [], {}
    for p in paths:
        ev, info = read_events(p, width=width, height=height)
        if len(ev) == 0:
            raise PerceptionError(f"{p}: recording has no events")
        sizes[p] = (info.width, info.height)
        frames.append(count_frames(ev, (info.height, info.width)))
    distinct = set(sizes.values())
    if len(distinct) > 1:
        detail = ", ".join(f"{Path(p).name} {w}x{h}" for p, (w, h) in sizes.items())
        raise PerceptionError(f"recordings have different resolutions: {detail}")
    return frames, distinct.pop()


def _expand(inputs: list[str]) -> list[Path]:
    paths: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.suffix.lower() in EVENT_SUFFIXES)
            if not found:
                raise PerceptionError(f"folder {item!r} holds no event recordings")
            paths += found
        elif p.is_file():
            paths.append(p)
        else:
            raise PerceptionError(f"recording {item!r} does not exist")
    if not paths:
        raise PerceptionError("no recordings given")
    return paths


def cmd_calibrate(args: argparse.Namespace) -> dict:
    t0 = time.perf_counter()
    board = BoardSpec((args.squares_x, args.squares_y), args.square_size)
    if args.hand_eye:
        from evgrasp.calibration_hand_eye import run_hand_eye_sim

        if not args.sim:
            raise PerceptionError("hand-eye calibration is available with --sim")
        result = run_hand_eye_sim(args.poses or 12, args.seed, args.accumulate, quiet=args.quiet)
    elif args.sim:
        if (args.poses or 50) < 4:
            raise PerceptionError(f"--poses must be >= 4, got {args.poses}")
        raw_dir = Path(args.via_files) if args.via_files else None
        if raw_dir is not None:
            raw_dir.mkdir(parents=True, exist_ok=True)
        frames, flat, truth = simulate_intrinsic_captures(
            args.poses or 50, args.seed, args.accumulate, Board(board.squares, board.square_size),
            raw_dir, quiet=args.quiet,
        )  # fmt: skip
        if raw_dir is not None:  # the round trip: calibrate from the written RAW files
            frames, _ = frames_from_recordings(frames)
        result = calibrate_frames(frames, flat_field(flat), board, (640, 480), truth)
    else:
        if not args.recordings:
            raise PerceptionError("give --sim or --recordings DIR_OR_FILES")
        paths = _expand(args.recordings)
        frames, (w, h) = frames_from_recordings(paths)
        flat = None
        if args.flat:
            fl, (fw, fh) = frames_from_recordings(_expand([args.flat]))
            if (fw, fh) != (w, h):
                raise PerceptionError(f"flat field {args.flat} is {fw}x{fh}, recordings {w}x{h}")
            flat = flat_field(fl[0])
        try:
            result = calibrate_frames(frames, flat, board, (w, h), None)
        except PerceptionError as exc:
            found = detect_views(frames, board, "extra")
            missing = [p.name for p, d in zip(paths, found, strict=True)
                       if not d.found]  # fmt: skip
            raise PerceptionError(f"{exc}; no board in: {', '.join(missing) or 'none'}") from None
        result["files"] = [str(p) for p in paths]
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
    log(f"calibrate: {result['wall_s']:.1f} s")
    return result
