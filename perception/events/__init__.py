"""Event-camera emulation and event data: ``from evgrasp.perception.events import ...``.

Works on plain numpy images; no MuJoCo needed. Names load on first use (``import`` of this
package is free, so command-line registration stays fast).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from evgrasp.perception.events.accumulate import (
        binary_frame,
        count_frames,
        static_sensitivity,
    )
    from evgrasp.perception.events.emulator import EventEmulator
    from evgrasp.perception.events.errors import EventError
    from evgrasp.perception.events.pixel import PixelParams, SensorInstance
    from evgrasp.perception.events.preset_file import get_preset, load_preset, write_preset
    from evgrasp.perception.events.presets import PRESETS, SensorPreset
    from evgrasp.perception.events.radiometry import Optics
    from evgrasp.perception.events.types import EVENT_DTYPE

_WHERE = {
    "binary_frame": "accumulate",
    "count_frames": "accumulate",
    "static_sensitivity": "accumulate",
    "EventEmulator": "emulator",
    "EventError": "errors",
    "PixelParams": "pixel",
    "SensorInstance": "pixel",
    "PRESETS": "presets",
    "SensorPreset": "presets",
    "get_preset": "preset_file",
    "load_preset": "preset_file",
    "write_preset": "preset_file",
    "Optics": "radiometry",
    "EVENT_DTYPE": "types",
}
__all__ = [
    "EVENT_DTYPE",
    "PRESETS",
    "EventEmulator",
    "EventError",
    "Optics",
    "PixelParams",
    "SensorInstance",
    "SensorPreset",
    "binary_frame",
    "count_frames",
    "get_preset",
    "load_preset",
    "static_sensitivity",
    "write_preset",
]


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
