"""Prophesee ``%``-headers (RAW and DAT files) and sensor geometry.

A header is a run of ASCII lines that start with ``%`` at the start of the file, optionally
closed by ``% end``. Keys are the first word after ``% ``; the rest of the line is the value.
Geometry comes from ``% format EVT2;height=480;width=640``, ``% geometry 640x480``,
``% Width``/``% Height`` (DAT), or, for RAW files without it, from the sensor generation in
``% plugin_name`` / ``% sensor_generation`` (Gen3 = 640 x 480; Gen4 / IMX636 = 1280 x 720).
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass, field
from typing import BinaryIO

from evgrasp.perception.events.errors import EventError

MAX_HEADER_BYTES = 1 << 20
"""A header longer than this (1 MiB) is refused: no event file has one."""
MAX_SENSOR_SIDE = 2048  # EVT2/EVT3 coordinates have 11 bits
_READ = 1 << 16
_NOT_TEXT = re.compile(rb"[^\x20-\x7e\t\r]")


class HeaderWarning(UserWarning):
    """The header ended in an unusual way (a binary byte in a ``%`` line); says where."""


@dataclass
class Header:
    """Parsed header: ``lines`` in order, ``fields`` by key, and its size in bytes.

    ``note`` says why the header ended early ("" when it ended normally)."""

    lines: list[str] = field(default_factory=list)
    fields: dict[str, str] = field(default_factory=dict)
    size: int = 0
    note: str = ""


def parse_header(data: bytes | BinaryIO) -> Header:
    """Parse the ``%`` header at the start of a file (an open binary file or its bytes).

    Every line that starts with ``%`` is header, however long, up to ``% end`` or the first
    line that does not start with ``%``. A ``%`` line holding a byte that is not printable
    ASCII is event data that happens to start with 0x25: the header ends before it, and
    ``note`` says so. Raises :class:`EventError` when the file ends inside a header line or
    the header exceeds :data:`MAX_HEADER_BYTES`.
    """
    f = io.BytesIO(data) if isinstance(data, bytes | bytearray) else data
    buf = f.read(_READ)
    h = Header()
    pos = 0
    while True:
        if pos >= len(buf):
            more = f.read(_READ)
            if not more:
                break  # the file is all header
            buf += more
        if buf[pos : pos + 1] != b"%":
            break
        # The end of this line, or the first byte that cannot be header text.
        while True:
            nl = buf.find(b"\n", pos)
            bad = _NOT_TEXT.search(buf, pos, nl if nl >= 0 else len(buf))
            if nl >= 0 or bad is not None:
                break
            if len(buf) - pos > MAX_HEADER_BYTES:
                raise EventError(f"header is longer than {MAX_HEADER_BYTES >> 20} MiB")
            more = f.read(_READ)
            if not more:
                raise EventError(
                    f"file ends inside its header (the line at byte {pos} has no end): "
                    "truncated file"
                )
            buf += more
        if bad is not None:
            h.note = (
                f"header ends at byte {pos}: the line there starts with '%' but holds binary "
                f"byte 0x{buf[bad.start()]:02X} at byte {bad.start()} (read as events)"
            )
            break
        line = buf[pos:nl].decode("ascii")
        pos = nl + 1
        if pos > MAX_HEADER_BYTES:
            raise EventError(f"header is longer than {MAX_HEADER_BYTES >> 20} MiB")
        text = line[1:].strip()
        h.lines.append(line.rstrip("\r"))
        if text == "end":
            break
        if text:
            key, _, value = text.partition(" ")
            h.fields[key] = value.strip()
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
        words = h.fields["evt"].split()
        if not words:
            raise EventError("header line '% evt' has no version (expected 2.0 or 3.0)")
        return words[0]
    fmt = h.fields.get("format", "").upper()
    if fmt.startswith("EVT2"):
        return "2.0"
    if fmt.startswith("EVT3"):
        return "3.0"
    return None
