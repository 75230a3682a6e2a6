"""The deployment configuration (TOML) of ``evgrasp run``: which robot, gripper and cameras.

Switching simulation and the real arm is one line: ``[robot] backend = "sim" | "ur_rtde"``.
Every value is checked when the file is loaded, before anything connects or moves: its type,
that it is finite, and that it lies in the range below; an unknown key or a bad value is a
:class:`ConfigError` naming the key, the value and the range. The smallest real-arm file is

.. code-block:: toml

    [robot]
    backend = "ur_rtde"
    host = "192.168.1.10"

Keys, defaults and ranges (``(a, b]``: a excluded):

=============================  =====================  ==========================================
key                            default                range / choices
=============================  =====================  ==========================================
[robot] backend                "sim"                  "sim", "ur_rtde"
[robot] host                   (required: ur_rtde)    IP address or host name
[robot] armed                  false                  true / false (with --execute: may move)
[robot] frequency              500                    [1, 500] Hz (RTDE and servo rate)
[robot] max_joint_speed        1.0                    (0, 3.14] rad/s (UR5e: 180 deg/s)
[robot] max_joint_accel        1.4                    (0, 40] rad/s^2 (ur_rtde's moveJ limit)
[robot] servo_lookahead        0.1                    [0.03, 0.2] s (ur_rtde's servoJ range)
[robot] servo_gain             300                    [100, 2000] (ur_rtde's servoJ range)
[robot] watchdog_hz            2.0                    0 (off) or [0.5, 500] Hz
[robot] stall_timeout_s        0.5                    [0.01, 2] s (below ur_rtde's own 2.5 s)
[robot] heartbeat_timeout_s    10                     [1, 60] s
[robot] workspace_min/max      see controllers        3 finite numbers in [-2, 2] m, min < max
[gripper] backend              follows [robot]        "sim" (sim only), "robotiq_socket", "none"
[gripper] host                 [robot] host           IP address or host name
[gripper] port                 63352                  [1, 65535]
[gripper] timeout_s            2.0                    (0, 30] s
[camera.event] source          "emulated"             "emulated", "file", "prophesee", "inivation"
[camera.event] path            ""                     an existing file (source = "file")
[camera.event] serial          "" (first camera)      1-32 letters, digits, "_", "-" (inivation)
[camera.event] window_s        2.0                    (0, 60] s
[camera.depth] source          "emulated"             "emulated", "realsense", "none"
[calibration] file             "" (model truth)       an existing OpenCV YAML file
[scene] seed                   0                      [0, 4294967295]
=============================  =====================  ==========================================

Relative paths are relative to the configuration file. The workspace box is in the UR base
frame; the defaults are :data:`evgrasp.controllers.interfaces.WORKSPACE_MIN` / ``MAX``.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from evgrasp.controllers.ur_rtde_config import UrRtdeConfig
from evgrasp.core.errors import EvgraspError


class ConfigError(EvgraspError, ValueError):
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
    serial: str = ""
    """Serial number of the iniVation camera to open (empty: the first one found)."""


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
    ("gripper", "backend"): ("sim", "robotiq_socket", "none"),
    ("camera.event", "source"): ("emulated", "file", "prophesee", "inivation"),
    ("camera.depth", "source"): ("emulated", "realsense", "none"),
}


@dataclass(frozen=True)
class Range:
    """Allowed values of a number: ``lo`` .. ``hi`` (``lo`` excluded when ``open_lo``),
    or exactly 0 when ``zero_off`` (the feature is off)."""

    lo: float
    hi: float
    unit: str = ""
    open_lo: bool = False
    zero_off: bool = False

    def contains(self, v: float) -> bool:
        if self.zero_off and v == 0:
            return True
        above = v > self.lo if self.open_lo else v >= self.lo
        return above and v <= self.hi

    def __str__(self) -> str:
        text = f"{'(' if self.open_lo else '['}{_num(self.lo)}, {_num(self.hi)}]"
        text += f" {self.unit}" if self.unit else ""
        return f"0 (off) or {text}" if self.zero_off else text


RANGES: dict[tuple[str, str], Range] = {
    ("robot", "frequency"): Range(1, 500, "Hz"),
    ("robot", "max_joint_speed"): Range(0, 3.14, "rad/s", open_lo=True),
    ("robot", "max_joint_accel"): Range(0, 40, "rad/s^2", open_lo=True),
    ("robot", "servo_lookahead"): Range(0.03, 0.2, "s"),
    ("robot", "servo_gain"): Range(100, 2000),
    ("robot", "watchdog_hz"): Range(0.5, 500, "Hz", zero_off=True),
    ("robot", "stall_timeout_s"): Range(0.01, 2.0, "s"),
    ("robot", "heartbeat_timeout_s"): Range(1, 60, "s"),
    ("robot", "workspace_min"): Range(-2, 2, "m"),
    ("robot", "workspace_max"): Range(-2, 2, "m"),
    ("gripper", "port"): Range(1, 65535),
    ("gripper", "timeout_s"): Range(0, 30, "s", open_lo=True),
    ("camera.event", "window_s"): Range(0, 60, "s", open_lo=True),
    ("scene", "seed"): Range(0, 2**32 - 1),
}
"""The range of every numeric key (the table in the module docstring)."""

_HOST = re.compile(r"^[A-Za-z0-9._:-]{1,253}$")
_SERIAL = re.compile(r"^[A-Za-z0-9_-]{1,32}$")
"""A camera serial number (iniVation's are like ``DXA00093``)."""


def _num(v) -> str:
    """A plain number for messages (never ``np.float64(...)``)."""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    return repr(v)


def _typed(section: str, key: str, value, default):
    """``value`` checked and converted to the type of ``default``; ConfigError naming it."""
    where = f"[{section}] {key}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {_num(value)}")
        return value
    if isinstance(default, int | float):
        rng = RANGES.get((section, key))
        within = f" in {rng}" if rng is not None else ""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be a number{within}, got {_num(value)}")
        if isinstance(default, int) and not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer{within}, got {_num(value)}")
        if not math.isfinite(value) or (rng is not None and not rng.contains(value)):
            allowed = str(rng) if rng is not None else "a finite number"
            raise ConfigError(f"{where} = {_num(value)} is out of range: allowed {allowed}")
        return type(default)(value)
    if isinstance(default, tuple):
        if not (
            isinstance(value, list)
            and len(value) == 3
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        ):
            raise ConfigError(f"{where} must be a list of 3 numbers [m], got {_num(value)}")
        rng = RANGES[(section, key)]
        bad = [v for v in value if not (math.isfinite(v) and rng.contains(v))]
        if bad:
            shown = "[" + ", ".join(_num(v) for v in value) + "]"
            raise ConfigError(f"{where} = {shown} is out of range: each value finite and in {rng}")
        return tuple(float(v) for v in value)
    if not isinstance(value, str):
        raise ConfigError(f"{where} must be a string, got {_num(value)}")
    allowed = CHOICES.get((section, key))
    if allowed and value not in allowed:
        raise ConfigError(f"{where} = {value!r}; choose one of {', '.join(allowed)}")
    if key == "host" and not _HOST.match(value):
        raise ConfigError(f"{where} = {value!r} is not an IP address or host name")
    if key == "serial" and not _SERIAL.match(value):
        raise ConfigError(
            f'{where} = {value!r} is not a serial number (1-32 letters, digits, "_" or "-")'
        )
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
    """Validate a parsed TOML document (paths are not checked here: see :func:`load_config`)."""
    unknown = sorted(set(raw) - {"robot", "gripper", "camera", "calibration", "scene"})
    if unknown:
        raise ConfigError(f"unknown section [{unknown[0]}]")
    robot_defaults = {f.name: getattr(UrRtdeConfig(), f.name) for f in fields(UrRtdeConfig)}
    robot = _section(raw, "robot", {"backend": "sim", **robot_defaults})
    backend = robot.pop("backend", "sim")
    if backend == "ur_rtde" and "host" not in robot:
        raise ConfigError('[robot] host is required with backend = "ur_rtde"')
    ur = UrRtdeConfig(**robot)
    if any(lo >= hi for lo, hi in zip(ur.workspace_min, ur.workspace_max, strict=True)):
        raise ConfigError("[robot] workspace_min must be below workspace_max on every axis")
    _section(raw, "camera", {})
    gripper_defaults = _defaults(GripperConfig)
    gripper_defaults["backend"] = "sim" if backend == "sim" else "robotiq_socket"
    gripper = GripperConfig(**{**gripper_defaults, **_section(raw, "gripper", gripper_defaults)})
    if backend == "sim" and gripper.backend != "sim":
        raise ConfigError('[gripper] backend must be "sim" with [robot] backend = "sim"')
    if backend == "ur_rtde" and gripper.backend == "sim":
        raise ConfigError('[gripper] backend "sim" needs [robot] backend = "sim"')
    if gripper.backend == "robotiq_socket" and not gripper.host:
        gripper = replace(gripper, host=ur.host)
    event = EventCameraConfig(**_section(raw, "camera.event", _defaults(EventCameraConfig)))
    if event.source == "file" and not event.path:
        raise ConfigError('[camera.event] path is required with source = "file"')
    if event.serial and event.source != "inivation":
        raise ConfigError('[camera.event] serial is only for source = "inivation"')
    depth = DepthCameraConfig(**_section(raw, "camera.depth", _defaults(DepthCameraConfig)))
    calib = _section(raw, "calibration", {"file": ""}).get("file", "")
    seed = _section(raw, "scene", {"seed": 0}).get("seed", 0)
    return RunConfig(backend, ur, gripper, event, depth, calib, seed, path)


def _defaults(cls) -> dict:
    return {f.name: getattr(cls(), f.name) for f in fields(cls)}


def load_config(path: str | Path) -> RunConfig:
    """Read and validate a TOML file. Relative file paths in it are relative to the file, and
    every file it names must exist."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {p} does not exist")
    try:
        raw = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    cfg = parse_config(raw, str(p))
    base = p.resolve().parent

    def rel(key: str, f: str) -> str:
        if not f:
            return f
        full = f if Path(f).is_absolute() else str(base / f)
        if not Path(full).is_file():
            raise ConfigError(f"{key} = {f!r}: no such file ({full})")
        return full

    return replace(
        cfg,
        event=replace(cfg.event, path=rel("[camera.event] path", cfg.event.path)),
        calibration_file=rel("[calibration] file", cfg.calibration_file),
        path=str(p),
    )
