"""``evgrasp emulate``: events of a static printed surface (a PNG) under given illuminance."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from evgrasp.io_utils import log
from evgrasp.perception.events.errors import EventError


def load_surface_png(path: str, width: int, height: int) -> np.ndarray:
    """Read a PNG as reflectance in [0, 1] (gray value = reflectance), resized to the sensor.

    Returns (H, W) for gray images and (H, W, 3) RGB for colour ones.
    """
    import cv2

    p = Path(path)
    if not p.is_file():
        raise EventError(f"image {path!r} does not exist")
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise EventError(f"image {path!r} is not a readable image file")
    if img.dtype == np.uint16:
        img = (img / 257.0).astype(np.float32) / 255.0
    elif img.dtype == np.uint8:
        img = img.astype(np.float32) / 255.0
    else:
        raise EventError(f"image {path!r} has unsupported pixel type {img.dtype}")
    if img.ndim == 3:
        img = img[..., :3][..., ::-1]  # BGR(A) -> RGB
        if np.allclose(img[..., 0], img[..., 1]) and np.allclose(img[..., 1], img[..., 2]):
            img = img[..., 0]
    if img.shape[:2] != (height, width):
        log(
            f"emulate: resizing {img.shape[1]}x{img.shape[0]} image to the sensor's "
            f"{width}x{height}"
        )
        img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img, dtype=np.float32)


def cmd_emulate(args: argparse.Namespace) -> dict:
    from evgrasp.perception.events.emulator import EventEmulator
    from evgrasp.perception.events.npz import write_npz_stream
    from evgrasp.perception.events.presets import get_preset
    from evgrasp.progress import Progress

    if not np.isfinite(args.duration) or args.duration <= 0:
        raise EventError(f"--duration must be positive, got {args.duration}")
    if not np.isfinite(args.lux) or args.lux <= 0:
        raise EventError(f"--lux must be positive, got {args.lux}")
    out = Path(args.out)
    if out.suffix.lower() != ".npz":
        raise EventError(f"--out must end in .npz, got {args.out!r}")
    preset = get_preset(args.preset)
    surface = load_surface_png(args.image, preset.width, preset.height)
    em = EventEmulator(preset, scene_lux=args.lux, seed=args.seed)
    em.reset(surface)
    stats = {"n": 0, "on": 0}

    def chunks():
        with Progress(args.duration, "emulate", enabled=not args.quiet) as bar:
            t_prev = em.t
            for ev in em.static(surface, args.duration):
                stats["n"] += len(ev)
                stats["on"] += int(np.count_nonzero(ev["p"]))
                bar.update(em.t - t_prev)
                t_prev = em.t
                yield ev

    n = write_npz_stream(out, chunks(), preset.width, preset.height)
    pixels = preset.width * preset.height
    result = {
        "events": n,
        "duration_s": float(args.duration),
        "width": preset.width,
        "height": preset.height,
        "rate_hz_per_pixel": n / (pixels * args.duration),
        "on_fraction": stats["on"] / n if n else 0.0,
        "lux": float(args.lux),
        "sensor_lux_white": preset.optics.sensor_lux(args.lux),
        "preset": preset.name,
        "seed": args.seed,
        "out": str(out),
    }
    if not args.json:
        print(
            f"{n} events ({result['rate_hz_per_pixel']:.3f} ev/px/s, "
            f"ON {result['on_fraction']:.2f}) -> {out}"
        )
    return result


def register(sub) -> None:
    p = sub.add_parser("emulate", help="emulate a static printed surface (PNG) for some seconds")
    p.add_argument("image", help="PNG; gray value = reflectance (colour PNGs per channel)")
    p.add_argument("--duration", type=float, required=True, help="seconds")
    p.add_argument("--lux", type=float, required=True, help="illuminance on the surface [lux]")
    p.add_argument("--preset", default="evk1-vga")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="output .npz")
    p.add_argument("--json", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_emulate)
