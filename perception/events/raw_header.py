"""Prophesee ``%``-headers (RAW and DAT files) and sensor geometry.

A header is a run of ASCII lines that start with ``%`` at the start of the file, optionally
closed by ``% end``. Keys are the first word after ``% ``; the rest of the line is the value.
Geometry comes from ``% format EVT2;height=480;width=640``, ``% geometry 640x480``,
``% Width``/``% Height`` (DAT), or, for RAW files without it, from the sensor generation in
``% plugin_name`` / ``% sensor_generation`` (Gen3 = 640 x 480; Gen4 / IMX636 = 1280 x 720).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from evgrasp.perception.events.errors import EventError

MAX_HEADER_BYTES = 1 << 16
MAX_SENSOR_SIDE = 2048  # EVT2/EVT3 coordinates have 11 bits


@dataclass
class Header:
    """Parsed header: ``lines`` in order, ``fields`` by key, and its size in bytes."""

    lines: list[str] = field(default_factory=list)
    fields: dict[str, str] = field(default_factory=dict)
    size: int = 0


def parse_header(data: bytes) -> Header:
    """Parse the ``%`` header at the start of ``data`` (the first bytes of a file)."""
    h = Header()
    pos = 0
    while pos < len(data) and data[pos : pos + 1] == b"%":
        end = data.find(b"\n", pos, pos + 4096)
        if end < 0:
            break
        raw = data[pos:end]
        try:
            line = raw.decode("ascii")
        except UnicodeDecodeError:
            break  # binary data that happens to start with '%'
        if not line.isprintable() and not all(c.isprintable() or c in "\r\t" for c in line):
            break
        pos = end + 1
        text = line[1:].strip()
        h.lines.append(line.rstrip("\r"))
        if text == "end":
            break
        if text:
            key, _, value = text.partition(" ")
            h.fields[key] = value.strip()
        if pos > MAX_HEADER_BYTES:
            raise EventError("header is longer than 64 KiB: not an event file")
    h.size = pos
    return h


_GENERATIONS = (
    (re.compile(r"imx636|gen4|gen41|imx646|evk4", re.I), (1280, 720)),
    (re.compile(r"gen3|evk1|evk2_gen3|csd3", re.I), (640, 480)),
    (re.compile(r"imx8|genx320", re.I), (320, 320)),
)


def header_geometry(h: Header) -> tuple[int, int] | None:
    """(width, height) claimed or implied by a header, or None when it says nothing."""
    fmt = h.fields.get("format", "")
    w = re.search(r"width=(\d+)", fmt)
    hh = re.search(r"height=(\d+)", fmt)
    if w and hh:
        return _checked(int(w.group(1)), int(hh.group(1)))
    geo = h.fields.get("geometry")
    if geo:
        m = re.fullmatch(r"(\d+)\s*x\s*(\d+)", geo)
        if not m:
            raise EventError(f"header geometry {geo!r} is not WIDTHxHEIGHT")
        return _checked(int(m.group(1)), int(m.group(2)))
    if "Width" in h.fields and "Height" in h.fields:
        try:
            return _checked(int(h.fields["Width"]), int(h.fields["Height"]))
        except ValueError:
            raise EventError(
                f"header Width/Height {h.fields['Width']!r}/{h.fields['Height']!r} are not integers"
            ) from None
    hint = " ".join(h.fields.get(k, "") for k in ("sensor_generation", "plugin_name", "camera"))
    for pattern, size in _GENERATIONS:
        if pattern.search(hint):
            return size
    return None


def _checked(width: int, height: int) -> tuple[int, int]:
    if not (0 < width <= MAX_SENSOR_SIDE and 0 < height <= MAX_SENSOR_SIDE):
        raise EventError(f"header claims impossible geometry {width}x{height}")
    return width, height


def evt_version(h: Header) -> str | None:
    """``"2.0"``, ``"3.0"`` or None from ``% evt`` or ``% format``."""
    if "evt" in h.fields:
        return h.fields["evt"].split()[0]
    fmt = h.fields.get("format", "").upper()
    if fmt.startswith("EVT2"):
        return "2.0"
    if fmt.startswith("EVT3"):
        return "3.0"
    return None
