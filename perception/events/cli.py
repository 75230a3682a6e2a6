"""``evgrasp emulate``: events of a static printed surface (a PNG) under given illuminance."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from evgrasp.core.files import log
from evgrasp.perception.events.errors import EventError


def load_surface_png(path: str, width: int, height: int, linear: bool = False) -> np.ndarray:
    """Read a picture as the reflectance of its print, resized to the sensor (area average).

    Values go through the surface model (:func:`evgrasp.core.surface.print_reflectance`):
    sRGB-decoded, between the ink floor and paper white; ``linear`` for pictures whose values
    are already linear reflectance. Returns (H, W) for gray images and (H, W, 3) RGB for
    colour ones, float32.
    """
    import cv2

    from evgrasp.core.surface import print_reflectance

    p = Path(path)
    if not p.is_file():
        raise EventError(f"image {path!r} does not exist")
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise EventError(f"image {path!r} is not a readable image file")
    if img.dtype == np.uint16:
        img = img.astype(np.float32) / 65535.0
    elif img.dtype == np.uint8:
        img = img.astype(np.float32) / 255.0
    else:
        raise EventError(f"image {path!r} has unsupported pixel type {img.dtype}")
    if img.ndim == 3:
        img = img[..., :3][..., ::-1]  # BGR(A) -> RGB
        if np.allclose(img[..., 0], img[..., 1]) and np.allclose(img[..., 1], img[..., 2]):
            img = img[..., 0]
    img = print_reflectance(img, linear=linear)
    if img.shape[:2] != (height, width):
        log(
            f"emulate: resizing {img.shape[1]}x{img.shape[0]} image to the sensor's "
            f"{width}x{height}"
        )
        img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img, dtype=np.float32)


def cmd_emulate(args: argparse.Namespace) -> dict:
    """Emulate ``args.image`` for ``args.duration`` [s] under ``args.lux`` [lux on the print];
    the result names the sensor-plane lux of paper white (what a white PNG prints as) and of an
    ideal white, and which one the picture's white is (``picture_white``)."""
    from evgrasp.core.progress import Progress
    from evgrasp.core.surface import PAPER_WHITE
    from evgrasp.perception.events.emulator import EventEmulator
    from evgrasp.perception.events.npz import write_npz_stream
    from evgrasp.perception.events.preset_file import get_preset

    if not np.isfinite(args.duration) or args.duration <= 0:
        raise EventError(f"--duration must be positive, got {args.duration}")
    if not np.isfinite(args.lux) or args.lux <= 0:
        raise EventError(f"--lux must be positive, got {args.lux}")
    out = Path(args.out)
    if out.suffix.lower() != ".npz":
        raise EventError(f"--out must end in .npz, got {args.out!r}")
    preset = get_preset(args.preset)
    surface = load_surface_png(args.image, preset.width, preset.height, args.linear)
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
        "linear": bool(args.linear),
        # Sensor-plane illuminance [lux] of white paper (the print of the picture's white,
        # reflectance PAPER_WHITE) and of an ideal white diffuser (reflectance 1) under --lux;
        # with --linear the picture's value 1 is the ideal white.
        "sensor_lux_paper_white": preset.optics.sensor_lux(args.lux) * PAPER_WHITE,
        "sensor_lux_ideal_white": preset.optics.sensor_lux(args.lux),
        "picture_white": "ideal" if args.linear else "paper",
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


def cmd_events_info(args: argparse.Namespace) -> dict:
    from evgrasp.perception.events.io import iter_events

    info_list: list = []
    n = on = 0
    t_first = t_last = None
    kw = _geometry_args(args)
    for ev in iter_events(args.file, format=args.format, info_out=info_list, **kw):
        if t_first is None:
            t_first = int(ev["t"][0])
        t_last = int(ev["t"][-1])
        n += len(ev)
        on += int(np.count_nonzero(ev["p"]))
    info = info_list[0]
    span_s = (t_last - t_first) / 1e6 if n > 1 else 0.0
    result = {
        "file": str(args.file),
        "format": info.format,
        "width": info.width,
        "height": info.height,
        "geometry_inferred": info.geometry_inferred,
        "count": n,
        "t_first_us": t_first,
        "t_last_us": t_last,
        "on_fraction": on / n if n else 0.0,
        "rate_ev_per_s": n / span_s if span_s > 0 else 0.0,
        "rate_hz_per_pixel": n / span_s / (info.width * info.height) if span_s > 0 else 0.0,
        "skipped_bytes": info.skipped_bytes,
        "reordered": info.reordered,
        "time_jumps": info.time_jumps,
        "first_time_jump_byte": info.first_time_jump_byte if info.time_jumps else None,
        "header_note": info.header_note,
        "header": info.header,
        "streams": [dataclasses.asdict(s) for s in info.streams],
    }
    if not args.json:
        for key in ("format", "width", "height", "count", "t_first_us", "t_last_us"):
            print(f"{key}: {result[key]}")
        if info.geometry_inferred:
            print("geometry: inferred from the events (the file does not say it)")
        for st in info.streams:
            print(f"stream {st.name}: {st.type}, {st.packets} packets / messages")
        print(f"on_fraction: {result['on_fraction']:.4f}")
        print(f"rate: {result['rate_ev_per_s']:.0f} ev/s ({result['rate_hz_per_pixel']:.3f} Hz/px)")
    return result


def _output_format(path: str) -> str | None:
    """The format an output name implies (``.raw`` is EVT 2.0), or None."""
    from evgrasp.perception.events.io import _format_from_path

    p = Path(path)
    return _format_from_path(p) or ("evt2" if p.suffix.lower() == ".raw" else None)


def _refuse_same_file(output: str, source: str) -> None:
    """An output never replaces its input: one line naming both."""
    o, i = Path(output), Path(source)
    same = o.samefile(i) if o.exists() and i.exists() else o.resolve() == i.resolve()
    if same:
        raise EventError(f"output {output} would overwrite the input {source}")


def cmd_events_convert(args: argparse.Namespace) -> dict:
    from evgrasp.perception.events.io import iter_events, write_events

    info_list: list = []
    counted = {"n": 0}
    geometry = _geometry_args(args)
    probe: list = []
    next(iter_events(args.input, format=args.in_format, info_out=probe, **geometry), None)
    if probe and probe[0].geometry_inferred:
        # The file does not say its geometry: one pass finds the events' bounding box, so
        # that the output header (which every writer needs) is right from the start.
        for _ in iter_events(args.input, format=args.in_format, info_out=probe, **geometry):
            pass
        geometry = {**geometry, "width": probe[-1].width, "height": probe[-1].height}

    def chunks():
        for ev in iter_events(args.input, format=args.in_format, info_out=info_list,
                              **geometry):  # fmt: skip
            counted["n"] += len(ev)
            yield ev

    _refuse_same_file(args.output, args.input)
    if args.out_format is None and _output_format(args.output) is None:
        raise EventError(
            f"cannot tell the output format of {args.output!r} from its name; pass --out-format"
        )
    gen = chunks()
    first = next(gen, None)
    info = info_list[0]

    def all_chunks():
        if first is not None:
            yield first
        yield from gen

    out = write_events(args.output, all_chunks(), info.width, info.height, format=args.out_format,
                       compression=args.compression, topic=args.out_topic,
                       message=args.message, storage=args.storage)  # fmt: skip
    inferred = bool(probe and probe[0].geometry_inferred)
    result = {"input": args.input, "output": str(out), "events": counted["n"],
              "from": info.format, "width": info.width, "height": info.height,
              "geometry_inferred": inferred}  # fmt: skip
    if inferred:
        log(f"convert: geometry {info.width}x{info.height} inferred from the events")
    if not args.json:
        print(f"{counted['n']} events {info.format} -> {out}")
    return result


def cmd_events_accumulate(args: argparse.Namespace) -> dict:
    import cv2

    from evgrasp.core.files import write_png
    from evgrasp.perception.events.accumulate import binary_frame
    from evgrasp.perception.events.io import iter_events, require_geometry

    if args.t1 is not None and args.t0 is not None and args.t1 <= args.t0:
        raise EventError(f"--t1 ({args.t1}) must be after --t0 ({args.t0})")
    if Path(args.out).suffix.lower() != ".png":
        raise EventError(f"--out must be a .png file (a PNG is written), got {args.out!r}")
    _refuse_same_file(args.out, args.file)
    info_list: list = []
    counts = None
    n = 0
    for ev in iter_events(args.file, format=args.format, info_out=info_list,
                          **_geometry_args(args)):  # fmt: skip
        info = info_list[0]
        if counts is None:
            require_geometry(info)
            counts = np.zeros((2, info.height, info.width), np.int64)
        t = ev["t"]
        lo = 0 if args.t0 is None else np.searchsorted(t, args.t0)
        hi = len(t) if args.t1 is None else np.searchsorted(t, args.t1)
        sel = ev[lo:hi]
        idx = sel["y"].astype(np.int64) * info.width + sel["x"]
        on = sel["p"] == 1
        counts[0].ravel()[:] += np.bincount(idx[on], minlength=info.width * info.height)
        counts[1].ravel()[:] += np.bincount(idx[~on], minlength=info.width * info.height)
        n += len(sel)
    info = info_list[0]
    if counts is None:
        require_geometry(info)
        counts = np.zeros((2, info.height, info.width), np.int64)
    if args.mode == "binary":
        img = binary_frame(counts)
    else:
        total = counts.sum(0).astype(np.float64)
        hi = np.percentile(total[total > 0], 99) if np.any(total > 0) else 1.0
        img = (255 * np.clip(total / max(hi, 1e-9), 0, 1)).astype(np.uint8)
        img = cv2.applyColorMap(img, cv2.COLORMAP_INFERNO)[..., ::-1]
    write_png(args.out, img)
    result = {"file": args.file, "out": args.out, "events": n, "t0_us": args.t0, "t1_us": args.t1,
              "width": info.width, "height": info.height}  # fmt: skip
    if not args.json:
        print(f"{n} events -> {args.out}")
    return result


def _geometry_args(args: argparse.Namespace) -> dict:
    """Reader keywords from the common options (geometry, ``--strict``)."""
    return {"width": args.width, "height": args.height, "strict": args.strict,
            "stream": args.topic}  # fmt: skip
