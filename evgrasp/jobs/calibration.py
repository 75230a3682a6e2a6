"""``evgrasp calibrate``: simulated or recorded static captures -> intrinsics, hand-eye, YAML.

Simulation uses the thesis-lab preset (``evk1-vga``, lens distortion on), so the estimate can be
compared with the ground truth the emulator used.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np

from evgrasp.core.files import write_png
from evgrasp.core.progress import Progress
from evgrasp.envs.calibration_scenes import (
    board_radiance_levels,
    intrinsic_scene,
    place_board,
    sample_board_pose,
)
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.perception.board_detection import MODES, Board
from evgrasp.perception.calibration import (
    CalibrationResult,
    CameraModel,
    FlatField,
    calibrate_groups,
    calibrate_views,
    detect_views,
)
from evgrasp.perception.errors import PerceptionError
from evgrasp.perception.events import EventEmulator
from evgrasp.perception.events.accumulate import count_image
from evgrasp.perception.events.presets import SensorPreset

EVENT_SUFFIXES = (".raw", ".dat", ".h5", ".hdf5", ".npz")
SUPERSAMPLE = 2
"""Calibration renders are 2x supersampled and integrated over each pixel's area."""
FLAT_SECONDS = 120.0
"""Default accumulation of each flat-field capture [s] (long: a flat's own shot noise adds to
every view's)."""


def truth_intrinsics(preset: SensorPreset) -> CameraModel:
    """The intrinsics the emulator's preset projects with (the simulation's ground truth)."""
    p = preset
    return p.camera


def simulate_flat_field(em: EventEmulator, dark: float, bright: float,
                        seconds: float = FLAT_SECONDS) -> FlatField:  # fmt: skip
    """Two static captures of uniform surfaces of radiance ``dark`` and ``bright``."""
    counts = []
    for level in (dark, bright):
        img = np.full(em.shape, level, np.float32)
        em.reset(img)
        counts.append(em.accumulate_static(img, seconds))
    return FlatField.from_counts(counts[0], counts[1], seconds, seconds)


def simulate_intrinsic_captures(n: int, seed: int, accumulate: float, board: Board,
                                raw_dir: Path | None = None, quiet: bool = False,
                                events: bool = False,
                                flat_seconds: float = FLAT_SECONDS,
                                preset="evk1-vga"):  # fmt: skip
    """Count frames of ``n`` random static board views, and a flat field, one sensor.

    Returns ``(frames, flat, truth)``. With ``raw_dir`` each view's events are written there as
    EVT 2.0 RAW and the paths are returned instead of frames; ``events=True`` accumulates the
    same event stream in memory (for comparing with the files). The flat field's surfaces have
    the radiance of the board's own ink and paper in this light.
    """
    model = intrinsic_scene(board)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = SceneRenderer(model)
    rng = np.random.default_rng(seed)
    em = EventEmulator(preset, seed=seed)
    frames, levels = [], []
    try:
        with Progress(n, "capture", enabled=not quiet) as bar:
            for i in range(n):
                T = sample_board_pose(rng, model, board)
                place_board(model, data, T)
                rad = renderer.radiance(data, supersample=SUPERSAMPLE)
                levels.append(board_radiance_levels(rad, T, board, em.preset.camera.K, SUPERSAMPLE))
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
    dark, bright = np.median(np.array(levels), axis=0)
    flat = simulate_flat_field(em, float(dark), float(bright), flat_seconds)
    return frames, flat, truth_intrinsics(em.preset)


def _result_dict(res: CalibrationResult, truth: CameraModel | None) -> dict:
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


def calibrate_frames(frames: list, flat: FlatField | None, board: Board,
                     size: tuple[int, int], truth: CameraModel | None,
                     durations: list[float] | None = None, quiet: bool = True,
                     beta: float = 1.0) -> dict:  # fmt: skip
    """Detection in all three modes, calibration on the ``extra`` detections, groups.

    ``durations``: accumulation time of each frame [s], needed with a flat field. ``beta``: the
    sensor preset's noise exponent (corner model).
    """
    dets = {m: detect_views(frames, board, m, fit=False) for m in MODES if m != "extra"}
    with Progress(len(frames), "corners", enabled=not quiet) as bar:
        dets["extra"] = detect_views(frames, board, "extra", flat, durations,
                                     on_view=lambda: bar.update(1), beta=beta)  # fmt: skip
    rate = {m: sum(d.found for d in dets[m]) / len(frames) for m in MODES}
    res = calibrate_views(dets["extra"], board, size)
    out = _result_dict(res, truth)
    out["detection_rate"] = rate
    out["flat_field"] = flat is not None
    out["groups"] = [None if g is None else _result_dict(g, truth)
                     for g in calibrate_groups(dets["extra"], board, size)]  # fmt: skip
    out["_result"] = res
    out["_detections"] = dets["extra"]
    return out


def annotate_view(counts: np.ndarray, det, pattern: tuple[int, int], text: str) -> np.ndarray:
    """A count frame (black = many events) with the detected corners drawn. (H, W, 3) uint8."""
    img = cv2.cvtColor(count_image(counts), cv2.COLOR_GRAY2BGR)
    if det.found:
        corners = det.corners.reshape(-1, 1, 2).astype(np.float32)
        cv2.drawChessboardCorners(img, pattern, corners, True)
    cv2.putText(img, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 200), 2)
    return img[..., ::-1].copy()


def _write_view_images(folder: str, frames: list, result: dict, dets: list,
                       pattern: tuple[int, int]) -> None:  # fmt: skip
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    res = result.get("_result")
    view_rms = dict(zip(res.used_views, res.view_rms_px, strict=True)) if res else {}
    for i, (f, d) in enumerate(zip(frames, dets, strict=True)):
        if not d.found:
            text = f"view {i}: no board"
        elif i in view_rms:
            text = f"view {i}: RMS {view_rms[i]:.3f} px"
        else:
            text = f"view {i}: dropped (outlier)"
        write_png(out / f"view_{i:03d}.png", annotate_view(np.asarray(f), d, pattern, text))


def frames_from_recordings(paths: list[Path], width=None,
                           height=None) -> tuple[list, tuple[int, int], list[float]]:  # fmt: skip
    """Accumulate each recording over its whole duration; all must share one geometry.

    Returns ``(frames, (width, height), durations)``, durations [s] from the first to the
    last event of each recording.
    """
    from evgrasp.perception.events.accumulate import count_frames
    from evgrasp.perception.events.io import read_events, require_geometry

    frames, sizes, durations = [], {}, []
    for p in paths:
        ev, info = read_events(p, width=width, height=height)
        require_geometry(info)
        if len(ev) == 0:
            raise PerceptionError(f"{p}: recording has no events")
        sizes[p] = (info.width, info.height)
        frames.append(count_frames(ev, (info.height, info.width)))
        durations.append(max(float(ev["t"][-1] - ev["t"][0]) * 1e-6, 1e-6))
    distinct = set(sizes.values())
    if len(distinct) > 1:
        detail = ", ".join(f"{Path(p).name} {w}x{h}" for p, (w, h) in sizes.items())
        raise PerceptionError(f"recordings have different resolutions: {detail}")
    return frames, distinct.pop(), durations


def _flat_from_recordings(dark: str | None, bright: str | None,
                          size: tuple[int, int]) -> FlatField | None:  # fmt: skip
    """The two flat-field recordings (both or neither), checked against the views' size."""
    if dark is None and bright is None:
        return None
    if dark is None or bright is None:
        raise PerceptionError("give both --flat-dark and --flat-bright (or neither)")
    frames, (fw, fh), durations = frames_from_recordings(_expand([dark, bright]))
    if len(frames) != 2:
        raise PerceptionError("--flat-dark and --flat-bright must each be one recording")
    if (fw, fh) != size:
        raise PerceptionError(f"flat-field recordings are {fw}x{fh}, views {size[0]}x{size[1]}")
    try:
        return FlatField.from_counts(frames[0], frames[1], durations[0], durations[1])
    except PerceptionError as exc:
        raise PerceptionError(f"{dark}, {bright}: {exc}") from None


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
