"""Event-camera emulation and event data: ``from evgrasp.perception.events import ...``.

Works on plain numpy images; no MuJoCo needed.
"""

from evgrasp.perception.events.accumulate import (
    binary_frame,
    count_frames,
    static_sensitivity,
)
from evgrasp.perception.events.emulator import EventEmulator
from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.pixel import PixelParams, SensorInstance
from evgrasp.perception.events.presets import PRESETS, SensorPreset, get_preset
from evgrasp.perception.events.radiometry import Optics
from evgrasp.perception.events.types import EVENT_DTYPE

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
    "static_sensitivity",
]
