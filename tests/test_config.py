"""The run configuration: every value is validated at load, with a message naming the key,
the value and the range; defaults follow the robot backend."""

from __future__ import annotations

import math
import tomllib

import pytest

from evgrasp.config import RANGES, ConfigError, load_config, parse_config

BASE = {"robot": {"backend": "ur_rtde", "host": "127.0.0.2", "armed": True}}

_NUMBERS = [
    "frequency",
    "max_joint_speed",
    "max_joint_accel",
    "servo_lookahead",
    "servo_gain",
    "watchdog_hz",
    "stall_timeout_s",
    "heartbeat_timeout_s",
]
_BAD_NUMBERS = [math.nan, math.inf, -math.inf, -1.0, 1e9, "fast", True]
CASES = [(("robot", key), value) for key in _NUMBERS for value in _BAD_NUMBERS]
CASES += [(("robot", key), 0.0) for key in _NUMBERS if key != "watchdog_hz"]  # 0 = off there
CASES += [
    (("robot", "workspace_min"), [math.nan, math.nan, math.nan]),
    (("robot", "workspace_min"), [-0.6, math.inf, 0.0]),
    (("robot", "workspace_max"), [0.6, 0.85, math.nan]),
    (("robot", "workspace_max"), [0.6, 0.85]),
    (("robot", "workspace_max"), [5.0, 5.0, 5.0]),
    (("robot", "workspace_min"), "box"),
    (("robot", "host"), ""),
    (("robot", "host"), "robot at lab"),
    (("robot", "host"), 42),
    (("robot", "armed"), "yes"),
    (("robot", "backend"), "ros"),
    (("gripper", "port"), 70000),
    (("gripper", "port"), 0),
    (("gripper", "port"), 63352.5),
    (("gripper", "timeout_s"), 0.0),
    (("gripper", "timeout_s"), math.nan),
    (("gripper", "backend"), "suction"),
    (("camera.event", "window_s"), 1e9),
    (("camera.event", "window_s"), 0.0),
    (("camera.event", "window_s"), math.nan),
    (("camera.event", "source"), "webcam"),
    (("scene", "seed"), -1),
    (("scene", "seed"), 1.5),
    (("scene", "seed"), 2**40),
]


def _with(section: str, key: str, value) -> dict:
    raw = {"robot": dict(BASE["robot"])}
    table = raw
    for part in section.split("."):
        table = table.setdefault(part, {})
    table[key] = value
    return raw


def _shown(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float) and math.isfinite(value) and value == int(value):
        return repr(value)  # 0.0, 1000000000.0
    return str(value)


def test_there_are_more_than_51_cases() -> None:
    assert len(CASES) > 51


@pytest.mark.parametrize(("where", "value"), CASES, ids=[f"{w[1]}={v!r}" for w, v in CASES])
def test_bad_value_is_refused_at_load_naming_key_and_value(where, value) -> None:
    section, key = where
    with pytest.raises(ConfigError) as exc:
        parse_config(_with(section, key, value))
    msg = str(exc.value)
    assert f"[{section}] {key}" in msg
    assert "np." not in msg and "\n" not in msg
    if isinstance(value, float) and not isinstance(value, bool) and key != "workspace_max":
        assert _shown(value) in msg or key.startswith("workspace"), msg
    if (section, key) in RANGES and isinstance(value, float) and math.isfinite(value):
        assert str(RANGES[(section, key)]) in msg


def test_nan_workspace_never_switches_the_check_off() -> None:
    with pytest.raises(ConfigError, match=r"workspace_min = \[nan, nan, nan\] is out of range"):
        parse_config(_with("robot", "workspace_min", [math.nan] * 3))


def test_ranges_print_plain_numbers() -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config(_with("robot", "max_joint_speed", 0.0))
    assert str(exc.value) == (
        "[robot] max_joint_speed = 0.0 is out of range: allowed (0, 3.14] rad/s"
    )


def test_smallest_real_robot_config_gets_backend_defaults() -> None:
    cfg = parse_config({"robot": {"backend": "ur_rtde", "host": "192.168.1.10"}})
    assert cfg.gripper.backend == "robotiq_socket" and cfg.gripper.host == "192.168.1.10"
    assert cfg.robot.host == "192.168.1.10" and not cfg.robot.armed
    sim = parse_config({})
    assert sim.backend == "sim" and sim.gripper.backend == "sim"
    none = parse_config(
        {"robot": {"backend": "ur_rtde", "host": "10.0.0.3"}, "gripper": {"backend": "none"}}
    )
    assert none.gripper.backend == "none"


def test_ur_rtde_needs_a_host() -> None:
    with pytest.raises(ConfigError, match=r"\[robot\] host is required"):
        parse_config({"robot": {"backend": "ur_rtde"}})


def test_edges_of_ranges_are_accepted() -> None:
    for (section, key), rng in RANGES.items():
        if key.startswith("workspace"):
            continue
        lo = rng.lo if not rng.open_lo else rng.lo + 1e-6
        for v in (lo, rng.hi):
            value = int(v) if key in ("port", "seed") else float(v)
            parse_config(_with(section, key, value))
    assert parse_config(_with("robot", "watchdog_hz", 0.0)).robot.watchdog_hz == 0.0


def test_docstring_table_lists_every_ranged_key() -> None:
    import evgrasp.config as config

    for section, key in RANGES:
        row = f"[{section}] {key.replace('workspace_min', 'workspace_min/max')}"
        if key == "workspace_max":
            continue
        assert row in config.__doc__, row


def test_files_named_in_the_config_must_exist(tmp_path) -> None:
    p = tmp_path / "run.toml"
    p.write_text(
        '[robot]\nbackend = "sim"\n[camera.event]\nsource = "file"\npath = "missing.raw"\n'
    )
    with pytest.raises(ConfigError, match=r"\[camera.event\] path = 'missing.raw': no such file"):
        load_config(p)
    tomllib.loads(p.read_text())  # the file itself is valid TOML
