"""Fast reading of plain 8-bit PNG frames (a folder of video frames).

OpenCV reads a PNG through libpng and the system zlib, whose inflate is most of the time: a
VGA RGB frame of a panned photo took 6.0-6.1 ms here, a third of a 50 fps frame's 20 ms on one
core. With the ``fast`` extra (``isal``: Intel ISA-L's inflate, and numba) this module reads
the common case itself in 3.4-3.7 ms: ISA-L inflates the image data (2.1-2.6 ms) and a
compiled loop undoes the PNG row filters (0.7 ms; PNG specification, ISO/IEC 15948, section
9), channel by channel so that each byte waits on one addition.

It takes 8-bit gray, RGB and RGBA, non-interlaced, whose chunks all have valid CRCs and hold
nothing that changes the pixels OpenCV gives (a palette, transparency, 16 bits, Adam7); for
any other file :func:`read_png` returns None and the caller reads it with OpenCV (which also
reports a damaged file). The pixels are OpenCV's ``IMREAD_UNCHANGED`` ones, channels in RGB
order with the alpha dropped (what the video path makes of them); tests compare both on
every filter type.
"""

from __future__ import annotations

import functools
import importlib.util
import struct
from pathlib import Path

import numpy as np

from evgrasp.perception.events.errors import EventError

SIGNATURE = b"\x89PNG\r\n\x1a\n"
"""The 8 bytes every PNG file starts with."""
CHANNELS = {0: 1, 2: 3, 6: 4}
"""Channels of the colour types read here: gray, RGB, RGBA."""
PLAIN_CHUNKS = frozenset(
    {b"IHDR", b"IDAT", b"IEND", b"tEXt", b"zTXt", b"iTXt", b"pHYs", b"tIME", b"gAMA",
     b"cHRM", b"sRGB", b"iCCP", b"bKGD", b"sBIT", b"eXIf"}
)  # fmt: skip
"""Chunks that leave OpenCV's ``IMREAD_UNCHANGED`` pixels as stored (metadata; OpenCV applies
no gamma, colour profile, background or significant-bits shift there; tests check it)."""


def available() -> bool:
    """True when the fast reader can run: ``isal`` and numba installed (the ``fast``
    extra), numba not disabled by ``EVGRASP_NO_NUMBA``."""
    from evgrasp.perception.events import accel

    return accel.available() and importlib.util.find_spec("isal") is not None


def check_png(path: str | Path) -> None:
    """Raises :class:`EventError` for the damage :func:`read_png` names, without decoding
    (a folder's first frame: its size is read by OpenCV, before numba loads)."""
    _parse(Path(path).read_bytes(), path)


def read_png(path: str | Path) -> np.ndarray | None:
    """The pixels of a plain 8-bit PNG file: uint8, (H, W) gray or (H, W, 3) RGB (an alpha
    channel dropped), or None when this reader does not take the file (read it with OpenCV).

    Raises :class:`EventError` for damage that OpenCV cannot read past either (libpng's
    error), naming it: the file ends before its IEND chunk, or an IHDR / IDAT chunk fails its
    CRC. Needs :func:`available`."""
    parsed = _parse(Path(path).read_bytes(), path)
    if parsed is None:
        return None
    (w, h, ch), idat = parsed
    from isal import isal_zlib

    stride = w * ch
    size = h * (stride + 1)
    try:
        raw = isal_zlib.decompress(b"".join(idat), bufsize=size)
    except isal_zlib.error:
        return None
    if len(raw) != size:
        return None
    out = np.empty((h, w, ch), np.uint8)
    if not _unfilter_kernel()(np.frombuffer(raw, np.uint8), h, stride, ch, out.reshape(-1)):
        return None  # a row with an unknown filter type
    if ch == 1:
        return out[..., 0]
    return out if ch == 3 else np.ascontiguousarray(out[..., :3])


def _parse(data: bytes, path: str | Path) -> tuple[tuple[int, int, int], list[memoryview]] | None:
    """((width, height, channels), the IDAT chunks' data) of a PNG this reader takes, else
    None: every chunk's CRC checked (ISA-L's CRC-32: ~0.01 ms a frame). Raises
    :class:`EventError` naming file ``path`` and the damage where libpng fails too
    (measured: a file cut anywhere before its IEND, a bad IHDR / IDAT CRC; a bad CRC
    elsewhere it reads past)."""
    from isal import isal_zlib

    if not data.startswith(SIGNATURE):
        return None
    damaged = f"frame {path} is damaged:"
    view = memoryview(data)
    pos, header, idat, last = len(SIGNATURE), None, [], b""
    while True:
        if pos + 12 > len(data):
            raise EventError(f"{damaged} it ends at byte {len(data)}, before its IEND chunk")
        (n,) = struct.unpack_from(">I", data, pos)
        kind = data[pos + 4 : pos + 8]
        end = pos + 8 + n
        if end + 4 > len(data):
            raise EventError(
                f"{damaged} it ends at byte {len(data)}, inside the "
                f"{kind.decode('latin-1')!r} chunk at byte {pos} "
                f"({end + 4 - len(data)} bytes missing)"
            )
        if kind not in PLAIN_CHUNKS:
            return None
        if isal_zlib.crc32(view[pos + 4 : end]) != struct.unpack_from(">I", data, end)[0]:
            if kind in (b"IHDR", b"IDAT"):
                raise EventError(f"{damaged} its {kind.decode()} chunk at byte {pos} fails its CRC")
            return None
        if header is None and kind != b"IHDR":
            return None
        if kind == b"IHDR":
            if header is not None or n != 13:
                return None
            w, h, depth, colour, method, filt, interlace = struct.unpack_from(
                ">IIBBBBB", data, pos + 8
            )
            if depth != 8 or colour not in CHANNELS or (method, filt, interlace) != (0, 0, 0):
                return None
            if not (0 < w < 1 << 16 and 0 < h < 1 << 16):
                return None
            header = (w, h, CHANNELS[colour])
        elif kind == b"IDAT":
            if idat and last != b"IDAT":
                return None  # the image data must be one run of chunks
            idat.append(view[pos + 8 : end])
        elif kind == b"IEND":
            return (header, idat) if idat else None
        last = kind
        pos = end + 4


def _unfilter(raw, h, stride, bpp, out):  # pragma: no cover - compiled
    """Undo the PNG row filters of ``raw`` (h rows of a filter byte and ``stride`` bytes)
    into ``out`` (h * stride bytes, ``bpp`` bytes a pixel); False at an unknown filter type.
    Channel by channel with the left neighbour and the upper-left one kept in registers: a
    byte-by-byte loop waits on each store (1.2 against 0.7 ms a VGA RGB frame)."""
    for y in range(h):
        r = y * (stride + 1)
        kind = raw[r]
        r += 1
        o = y * stride
        u = o - stride  # the row above (y > 0)
        if kind == 0:
            for i in range(stride):
                out[o + i] = raw[r + i]
        elif kind == 2 and y > 0:
            for i in range(stride):
                out[o + i] = (np.int32(raw[r + i]) + out[u + i]) & 255
        elif kind == 2:
            for i in range(stride):
                out[o + i] = raw[r + i]
        elif kind == 1 or (kind == 4 and y == 0):  # Paeth on the first row is Sub
            for c in range(bpp):
                a = np.int32(0)
                for i in range(c, stride, bpp):
                    a = (np.int32(raw[r + i]) + a) & 255
                    out[o + i] = a
        elif kind == 3:
            for c in range(bpp):
                a = np.int32(0)
                for i in range(c, stride, bpp):
                    b = np.int32(out[u + i]) if y > 0 else np.int32(0)
                    a = (np.int32(raw[r + i]) + ((a + b) >> 1)) & 255
                    out[o + i] = a
        elif kind == 4:
            for c in range(bpp):
                a = np.int32(0)
                q = np.int32(0)  # the upper-left neighbour
                for i in range(c, stride, bpp):
                    b = np.int32(out[u + i])
                    p = a + b - q
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - q)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else q)
                    a = (np.int32(raw[r + i]) + pred) & 255
                    out[o + i] = a
                    q = b
        else:
            return False
    return True


@functools.cache
def _unfilter_kernel():
    from evgrasp.perception.events.accel import import_numba

    return import_numba().njit(cache=True, nogil=True)(_unfilter)
