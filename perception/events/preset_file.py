"""Sensor presets as TOML files: what ``evgrasp sensor fit`` writes and ``--preset FILE`` reads.

Schema (every table optional except ``[preset]``; a missing key keeps the base preset's value)::

    [preset]
    name = "my-camera"          # shown in reports
    base = "evk1-vga"           # built-in preset that fills every key not given
    scene_lux = 1500.0          # default scene illuminance [lux]
    sensor_seed = 0             # this camera's sensor instance (omit: drawn per run)

    [camera]                    # CameraModel: width, height [px]; fx, fy, cx, cy [px]; k1, k2
    [optics]                    # Optics: f_number, transmission, pixel_pitch [m],
                                # fill_factor, quantum_efficiency
    [pixel]                     # PixelParams: every field, units as its docstring

    [hot_pixels]                # the camera's own hot pixels (ON only)
    x = [12, 400]               # [px]
    y = [7, 301]                # [px]
    rate_hz = [27.5, 31.0]      # extra ON rate [Hz]

    [fit]                       # written by `sensor fit`, ignored on load (provenance)

Every value is checked on load (unknown keys, wrong types, non-finite or out-of-range numbers,
hot pixels off the sensor): a one-line :class:`EventError` names the file and the key.
Writing goes through a temporary file and a rename.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from evgrasp.core.camera import CameraModel
from evgrasp.core.files import atomic_path
from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.pixel import PixelParams
from evgrasp.perception.events.presets import PRESETS, SensorPreset, builtin_preset
from evgrasp.perception.events.radiometry import Optics

_CAMERA_KEYS = ("width", "height", "fx", "fy", "cx", "cy", "skew", "k1", "k2")
_OPTICS_KEYS = ("f_number", "transmission", "pixel_pitch", "fill_factor", "quantum_efficiency")
_PIXEL_KEYS = tuple(f.name for f in fields(PixelParams))
_TABLES = {"preset", "camera", "optics", "pixel", "hot_pixels", "fit"}


def load_preset(path: str | Path) -> SensorPreset:
    """Read and validate a preset TOML file (see the module docstring for the schema)."""
    p = Path(path)
    where = str(p)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise EventError(f"preset file {where} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise EventError(f"preset file {where}: cannot read it ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise EventError(f"preset file {where} is not valid TOML: {exc}") from None
    unknown = set(doc) - _TABLES
    if unknown:
        raise EventError(f"{where}: unknown table [{sorted(unknown)[0]}]; known: {sorted(_TABLES)}")
    head = _table(doc, "preset", where, required=True)
    _only(head, ("name", "base", "scene_lux", "sensor_seed"), "preset", where)
    base_name = head.get("base", "evk1-vga")
    if base_name not in PRESETS:
        raise EventError(f"{where}: [preset] base = {base_name!r} is not a built-in preset "
                         f"({', '.join(sorted(PRESETS))})")  # fmt: skip
    base = PRESETS[base_name]
    name = head.get("name", p.stem)
    if not isinstance(name, str) or not name:
        raise EventError(f"{where}: [preset] name must be a non-empty string")
    changes: dict = {"name": name}
    if "scene_lux" in head:
        changes["scene_lux"] = _number(head["scene_lux"], "preset.scene_lux", where, positive=True)
    if "sensor_seed" in head:
        seed = head["sensor_seed"]
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise EventError(f"{where}: [preset] sensor_seed must be an integer >= 0")
        changes["sensor_seed"] = seed
    cam = _table(doc, "camera", where)
    _only(cam, _CAMERA_KEYS, "camera", where)
    cam_vals = {k: _number(v, f"camera.{k}", where) for k, v in cam.items()}
    for k in ("width", "height"):
        if k in cam_vals and (cam_vals[k] != int(cam_vals[k]) or cam_vals[k] < 1):
            raise EventError(f"{where}: camera.{k} must be a positive integer")
        if k in cam_vals:
            cam_vals[k] = int(cam_vals[k])
    for k in ("fx", "fy"):
        if k in cam_vals and cam_vals[k] <= 0:
            raise EventError(f"{where}: camera.{k} must be positive")
    camera: CameraModel = replace(base.camera, **cam_vals)
    opt = _table(doc, "optics", where)
    _only(opt, _OPTICS_KEYS, "optics", where)
    opt_vals = {k: _number(v, f"optics.{k}", where, positive=True) for k, v in opt.items()}
    for k in ("transmission", "fill_factor", "quantum_efficiency"):
        if opt_vals.get(k, 0.5) > 1:
            raise EventError(f"{where}: optics.{k} must be in (0, 1]")
    optics: Optics = replace(base.optics, **opt_vals)
    pix = _table(doc, "pixel", where)
    _only(pix, _PIXEL_KEYS, "pixel", where)
    pixel = replace(base.pixel, **{k: _number(v, f"pixel.{k}", where, allow_inf=k == "leak_max")
                                   for k, v in pix.items()})  # fmt: skip
    try:
        pixel.validate()
    except EventError as exc:
        raise EventError(f"{where}: {exc}") from None
    hot = _hot_pixels(_table(doc, "hot_pixels", where), camera, where)
    return replace(base, camera=camera, optics=optics, pixel=pixel, hot_pixels=hot, **changes)


def write_preset(
    path: str | Path, preset: SensorPreset, base: str, fit: dict | None = None
) -> None:
    """Write ``preset`` as a TOML preset file (atomically). ``fit``: provenance, flat."""
    lines = ["[preset]", f"name = {_toml(preset.name)}", f"base = {_toml(base)}",
             f"scene_lux = {_toml(preset.scene_lux)}"]  # fmt: skip
    if preset.sensor_seed is not None:
        lines.append(f"sensor_seed = {preset.sensor_seed}")
    lines += ["", "[camera]"] + [f"{k} = {_toml(getattr(preset.camera, k))}" for k in _CAMERA_KEYS]
    lines += ["", "[optics]"] + [f"{k} = {_toml(getattr(preset.optics, k))}" for k in _OPTICS_KEYS]
    lines += ["", "[pixel]"] + [f"{k} = {_toml(getattr(preset.pixel, k))}" for k in _PIXEL_KEYS]
    if preset.hot_pixels:
        xs, ys, rs = zip(*preset.hot_pixels, strict=True)
        lines += ["", "[hot_pixels]", f"x = {_toml([int(v) for v in xs])}",
                  f"y = {_toml([int(v) for v in ys])}",
                  f"rate_hz = {_toml([round(float(v), 4) for v in rs])}"]  # fmt: skip
    if fit:
        lines += ["", "[fit]"] + [f"{k} = {_toml(v)}" for k, v in fit.items()]
    with atomic_path(Path(path), ".toml") as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n", encoding="utf-8")


def fit_table(name_or_path: str | Path | SensorPreset) -> dict:
    """The ``[fit]`` table of a preset file (what ``sensor fit`` recorded: the fitted
    parameters' values and covariance, the held ones' prior ranges), or ``{}`` for a built-in
    preset or a file without one. The preset itself is read and checked by :func:`load_preset`."""
    if isinstance(name_or_path, SensorPreset) or not str(name_or_path).endswith(".toml"):
        return {}
    try:
        doc = tomllib.loads(Path(name_or_path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise EventError(f"preset file {name_or_path}: cannot read it ({exc})") from None
    table = doc.get("fit", {})
    return table if isinstance(table, dict) else {}


def get_preset(name_or_path: str | Path | SensorPreset) -> SensorPreset:
    """A built-in preset by name, a preset file (``*.toml``) by path, or a preset passed
    through. Raises :class:`EventError` naming what was wrong."""
    if isinstance(name_or_path, SensorPreset):
        return name_or_path
    if isinstance(name_or_path, Path) or str(name_or_path).endswith(".toml"):
        return load_preset(name_or_path)
    return builtin_preset(name_or_path)


def _table(doc: dict, name: str, where: str, required: bool = False) -> dict:
    t = doc.get(name)
    if t is None:
        if required:
            raise EventError(f"{where}: missing table [{name}]")
        return {}
    if not isinstance(t, dict):
        raise EventError(f"{where}: [{name}] must be a table")
    return t


def _only(t: dict, keys: tuple[str, ...], table: str, where: str) -> None:
    for k in t:
        if k not in keys:
            raise EventError(f"{where}: unknown key {table}.{k}; known: {', '.join(keys)}")


def _number(v, key: str, where: str, positive: bool = False, allow_inf: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise EventError(f"{where}: {key} must be a number, got {v!r}")
    if allow_inf and v == math.inf:
        return v
    if not math.isfinite(v) or (positive and v <= 0):
        raise EventError(
            f"{where}: {key} = {v} must be a {'positive' if positive else 'finite'} number"
        )
    return float(v)


def _hot_pixels(t: dict, camera: CameraModel, where: str) -> tuple[tuple[int, int, float], ...]:
    if not t:
        return ()
    _only(t, ("x", "y", "rate_hz"), "hot_pixels", where)
    cols = [t.get(k) for k in ("x", "y", "rate_hz")]
    if any(not isinstance(c, list) for c in cols) or len({len(c) for c in cols}) != 1:
        raise EventError(f"{where}: [hot_pixels] needs lists x, y and rate_hz of one length")
    out = []
    for i, (x, y, r) in enumerate(zip(*cols, strict=True)):
        if not (isinstance(x, int) and isinstance(y, int)) or isinstance(x, bool):
            raise EventError(f"{where}: hot_pixels entry {i}: x and y must be integers")
        if not (0 <= x < camera.width and 0 <= y < camera.height):
            raise EventError(f"{where}: hot pixel {i} ({x}, {y}) is outside the "
                             f"{camera.width}x{camera.height} sensor")  # fmt: skip
        out.append((x, y, _number(r, f"hot_pixels.rate_hz[{i}]", where, positive=True)))
    return tuple(out)


def _toml(v) -> str:
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        v = float(v)  # numpy scalars' repr is not TOML
        if not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if v is None:
        return '"none"'
    return _toml(str(v))
