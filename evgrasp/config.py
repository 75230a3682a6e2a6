"""The deployment configuration (TOML) of ``evgrasp run``: which robot, gripper and cameras.

Switching simulation and the real arm is one line: ``[robot] backend = "sim" | "ur_rtde"``.
Every key is validated; an unknown key or a bad value is a :class:`ConfigError` naming it.

.. code-block:: toml

    [robot]
    backend = "ur_rtde"          # "sim" | "ur_rtde"
    host = "127.0.0.2"           # robot or `evgrasp ursim` address
    armed = true                 # with --execute: allowed to move
    max_joint_speed = 1.0        # [rad/s]
    workspace_min = [-0.6, 0.15, 0.0]   # TCP box in the UR base frame [m]
    workspace_max = [0.6, 0.85, 0.8]

    [gripper]
    backend = "robotiq_socket"   # "sim" | "robotiq_socket"

    [camera.event]
    source = "emulated"          # "emulated" | "file" | "prophesee"
    window_s = 2.0

    [camera.depth]
    source = "emulated"          # "emulated" | "realsense" | "none"

    [calibration]
    file = ""                    # OpenCV YAML from `evgrasp calibrate` ("" = model truth)

    [scene]
    seed = 0                     # sim / emulated cameras; match `evgrasp ursim --seed`
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from evgrasp.controllers.ur_rtde_robot import UrRtdeConfig


class ConfigError(ValueError):
    """A configuration file is missing, unreadable or invalid; the message names the key."""


@dataclass(frozen=True)
class GripperConfig:
    backend: str = "sim"
    host: str = ""
    port: int = 63352
    timeout_s: float = 2.0


@dataclass(frozen=True)
class EventCameraConfig:
    source: str = "emulated"
    path: str = ""
    window_s: float = 2.0


@dataclass(frozen=True)
class DepthCameraConfig:
    source: str = "emulated"


@dataclass(frozen=True)
class RunConfig:
    """A validated configuration. ``robot`` holds the backend plus :class:`UrRtdeConfig`."""

    backend: str = "sim"
    robot: UrRtdeConfig = field(default_factory=UrRtdeConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    event: EventCameraConfig = field(default_factory=EventCameraConfig)
    depth: DepthCameraConfig = field(default_factory=DepthCameraConfig)
    calibration_file: str = ""
    seed: int = 0
    path: str = ""


CHOICES = {
    ("robot", "backend"): ("sim", "ur_rtde"),
    ("gripper", "backend"): ("sim", "robotiq_socket"),
    ("camera.event", "source"): ("emulated", "file", "prophesee"),
    ("camera.depth", "source"): ("emulated", "realsense", "none"),
}


def _typed(section: str, key: str, value, default):
    """``value`` converted to the type of ``default``, or ConfigError naming the key."""
    where = f"[{section}] {key}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(default, int | float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        if not math.isfinite(value) or (key not in ("seed",) and value < 0):
            raise ConfigError(f"{where} must be a finite number >= 0, got {value!r}")
        if isinstance(default, int) and not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return type(default)(value)
    if isinstance(default, tuple):
        if not (
            isinstance(value, list)
            and len(value) == 3
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        ):
            raise ConfigError(f"{where} must be a list of 3 numbers [m], got {value!r}")
        return tuple(float(v) for v in value)
    if not isinstance(value, str):
        raise ConfigError(f"{where} must be a string, got {value!r}")
    allowed = CHOICES.get((section, key))
    if allowed and value not in allowed:
        raise ConfigError(f"{where} = {value!r}; choose one of {', '.join(allowed)}")
    return value


def _section(raw: dict, section: str, defaults: dict) -> dict:
    table = raw
    for part in section.split("."):
        table = table.get(part, {})
        if not isinstance(table, dict):
            raise ConfigError(f"[{section}] must be a table")
    subtables = {"event", "depth"} if section == "camera" else set()
    unknown = sorted(set(table) - set(defaults) - subtables)
    if unknown:
        raise ConfigError(f"unknown key [{section}] {unknown[0]}")
    return {k: _typed(section, k, table[k], defaults[k]) for k in table if k in defaults}


def parse_config(raw: dict, path: str = "") -> RunConfig:
    """Validate a parsed TOML document."""
    unknown = sorted(set(raw) - {"robot", "gripper", "camera", "calibration", "scene"})
    if unknown:
        raise ConfigError(f"unknown section [{unknown[0]}]")
    robot_defaults = {f.name: getattr(UrRtdeConfig(), f.name) for f in fields(UrRtdeConfig)}
    robot = _section(raw, "robot", {"backend": "sim", **robot_defaults})
    backend = robot.pop("backend", "sim")
    ur = UrRtdeConfig(**robot)
    if any(lo >= hi for lo, hi in zip(ur.workspace_min, ur.workspace_max, strict=True)):
        raise ConfigError("[robot] workspace_min must be below workspace_max on every axis")
    if ur.frequency <= 0:
        raise ConfigError("[robot] frequency must be > 0")
    _section(raw, "camera", {})
    gripper = GripperConfig(**_section(raw, "gripper", _defaults(GripperConfig)))
    if backend == "sim" and gripper.backend != "sim":
        raise ConfigError('[gripper] backend must be "sim" with [robot] backend = "sim"')
    if backend == "ur_rtde" and gripper.backend == "sim":
        raise ConfigError('[gripper] backend "sim" needs [robot] backend = "sim"')
    if gripper.backend == "robotiq_socket" and not gripper.host:
        gripper = GripperConfig(**{**gripper.__dict__, "host": ur.host})
    event = EventCameraConfig(**_section(raw, "camera.event", _defaults(EventCameraConfig)))
    if event.source == "file" and not event.path:
        raise ConfigError('[camera.event] path is required with source = "file"')
    if event.window_s <= 0:
        raise ConfigError("[camera.event] window_s must be > 0")
    depth = DepthCameraConfig(**_section(raw, "camera.depth", _defaults(DepthCameraConfig)))
    calib = _section(raw, "calibration", {"file": ""}).get("file", "")
    seed = _section(raw, "scene", {"seed": 0}).get("seed", 0)
    return RunConfig(backend, ur, gripper, event, depth, calib, seed, path)


def _defaults(cls) -> dict:
    return {f.name: getattr(cls(), f.name) for f in fields(cls)}


def load_config(path: str | Path) -> RunConfig:
    """Read and validate a TOML file. Relative file paths in it are relative to the file."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {p} does not exist")
    try:
        raw = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    cfg = parse_config(raw, str(p))
    base = p.resolve().parent

    def rel(f: str) -> str:
        return f if not f or Path(f).is_absolute() else str(base / f)

    return RunConfig(
        cfg.backend,
        cfg.robot,
        cfg.gripper,
        EventCameraConfig(cfg.event.source, rel(cfg.event.path), cfg.event.window_s),
        cfg.depth,
        rel(cfg.calibration_file),
        cfg.seed,
        str(p),
    )
