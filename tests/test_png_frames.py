"""The fast PNG frame reader gives OpenCV's pixels, or declines (None) and OpenCV reads."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("isal")
pytest.importorskip("numba")

from evgrasp.perception.events import png_frames
from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.video import _values, open_video


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _filtered(rows: np.ndarray, bpp: int, kinds: list[int]) -> bytes:
    """PNG scanlines of ``rows`` (h, stride) uint8, row y filtered by ``kinds[y % len]``."""
    out, prior = bytearray(), np.zeros(rows.shape[1], np.int32)
    for y, row in enumerate(rows.astype(np.int32)):
        kind = kinds[y % len(kinds)]
        left = np.concatenate([np.zeros(bpp, np.int32), row[:-bpp]])
        upleft = np.concatenate([np.zeros(bpp, np.int32), prior[:-bpp]])
        if kind == 0:
            pred = np.zeros_like(row)
        elif kind == 1:
            pred = left
        elif kind == 2:
            pred = prior
        elif kind == 3:
            pred = (left + prior) // 2
        else:
            p = left + prior - upleft
            pa, pb, pc = np.abs(p - left), np.abs(p - prior), np.abs(p - upleft)
            pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, prior, upleft))
        out.append(kind)
        out += ((row - pred) & 255).astype(np.uint8).tobytes()
        prior = row
    return bytes(out)


def _png(img: np.ndarray, kinds: list[int], extra: list[bytes] = (), split: int = 1000,
         depth: int = 8, interlace: int = 0) -> bytes:  # fmt: skip
    """A PNG of ``img`` (H, W) gray or (H, W, 3|4) RGB(A), with the given row filters, the
    ``extra`` chunks before the data, and the data in IDAT chunks of ``split`` bytes."""
    h, w = img.shape[:2]
    ch = 1 if img.ndim == 2 else img.shape[2]
    colour = {1: 0, 3: 2, 4: 6}[ch]
    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, interlace)
    data = zlib.compress(_filtered(img.reshape(h, w * ch), ch, kinds), 6)
    idat = [_chunk(b"IDAT", data[i : i + split]) for i in range(0, len(data), split)]
    return (
        png_frames.SIGNATURE
        + _chunk(b"IHDR", ihdr)
        + b"".join(extra)
        + b"".join(idat)
        + _chunk(b"IEND", b"")
    )


def _opencv(path: Path) -> np.ndarray:
    return _values(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), path)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("kinds", [[0], [1], [2], [3], [4], [4, 3, 2, 1, 0]])
def test_every_filter_type_gives_opencvs_pixels(tmp_path, rng, channels, kinds):
    shape = (23, 37) if channels == 1 else (23, 37, channels)
    # Smooth ramps plus noise: the predictors' cases (left, up, upper-left) all occur.
    img = (np.add.outer(np.arange(23) * 9, np.arange(37) * 5)[..., None] if channels > 1 else
           np.add.outer(np.arange(23) * 9, np.arange(37) * 5))  # fmt: skip
    img = ((img + rng.integers(0, 40, shape)) % 256).astype(np.uint8)
    f = tmp_path / "f.png"
    f.write_bytes(_png(img, kinds, split=97))
    fast = png_frames.read_png(f)
    assert fast is not None
    want = _opencv(f)
    assert fast.dtype == np.uint8 and fast.shape == want.shape
    np.testing.assert_array_equal(fast, want)
    np.testing.assert_array_equal(fast, img if channels < 4 else img[..., :3])


@pytest.mark.parametrize("level", [0, 1, 3, 9])
@pytest.mark.parametrize("strategy", [0, 1, 2, 3, 4])
def test_opencv_written_frames(tmp_path, rng, level, strategy):
    blur = cv2.GaussianBlur(rng.random((60, 80, 3)).astype(np.float32), (0, 0), 3)
    img = np.round(255 * (blur - blur.min()) / np.ptp(blur)).astype(np.uint8)
    f = tmp_path / "f.png"
    flags = [cv2.IMWRITE_PNG_COMPRESSION, level, cv2.IMWRITE_PNG_STRATEGY, strategy]
    assert cv2.imwrite(str(f), img, flags)
    np.testing.assert_array_equal(png_frames.read_png(f), _opencv(f))


@pytest.mark.parametrize(
    "chunk",
    [b"gAMA" + struct.pack(">I", 100000), b"sRGB\x00", b"sBIT\x05\x06\x05",
     b"bKGD\x00\x10\x00\x20\x00\x30", b"pHYs" + struct.pack(">IIB", 3780, 3780, 1),
     b"tEXtSoftware\x00evgrasp test",
     # EXIF orientation 6 (rotate): IMREAD_UNCHANGED, as the video path reads, ignores it.
     b"eXIfMM\x00\x2a\x00\x00\x00\x08\x00\x01\x01\x12\x00\x03\x00\x00\x00\x01\x00\x06\x00\x00"
     b"\x00\x00\x00\x00",
     # A colour profile (OpenCV keeps it as metadata; libpng warns this one is too short).
     b"iCCPfake\x00\x00" + zlib.compress(bytes(128) + b"acsp" + bytes(300)),
     b"cHRM" + struct.pack(">8I", 31270, 32900, 64000, 33000, 30000, 60000, 15000, 6000)],
)  # fmt: skip
def test_metadata_chunks_leave_opencvs_pixels(tmp_path, rng, chunk):
    img = rng.integers(0, 256, (16, 20, 3), dtype=np.uint8)
    f = tmp_path / "f.png"
    f.write_bytes(_png(img, [4, 1], extra=[_chunk(chunk[:4], chunk[4:])]))
    np.testing.assert_array_equal(png_frames.read_png(f), _opencv(f))


def test_declines_what_it_does_not_read(tmp_path, rng):
    img = rng.integers(0, 256, (8, 10, 3), dtype=np.uint8)
    cases = {
        "16-bit": _png(img[..., 0], [0], depth=16),
        "interlaced": _png(img, [1], interlace=1),
        "transparency": _png(img, [1], extra=[_chunk(b"tRNS", b"\x00\x01\x00\x02\x00\x03")]),
        "not a png": b"GIF89a" + bytes(40),
    }
    good = _png(img, [1])
    # A bad CRC outside IHDR / IDAT: libpng reads past it, so OpenCV is left to.
    text_first = _png(img, [1], extra=[_chunk(b"tEXt", b"k\x00v")])
    cases["bad text crc"] = text_first[: 33 + 11] + b"w" + text_first[33 + 12 :]
    cases["bad IEND crc"] = good[:-1] + bytes([good[-1] ^ 1])
    split = _png(img, [1], split=50)
    first_end = 33 + 12 + 50  # signature and IHDR, then the first IDAT chunk
    text = _chunk(b"tEXt", b"k\x00v")
    cases["data in two runs"] = split[:first_end] + text + split[first_end:]
    ihdr = good[8:33]
    bad_data = _chunk(b"IDAT", b"x\x9c not deflate data")  # its CRC right, its stream not
    cases["bad stream"] = png_frames.SIGNATURE + ihdr + bad_data + _chunk(b"IEND", b"")
    for name, data in cases.items():
        f = tmp_path / f"{name}.png"
        f.write_bytes(data)
        assert png_frames.read_png(f) is None, name
    for name in ("bad text crc", "bad IEND crc"):
        assert _opencv(tmp_path / f"{name}.png").shape == img.shape, name


def test_damage_that_libpng_cannot_read_past_is_named(tmp_path, rng):
    img = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    good = _png(img, [1], split=300)
    first_idat = 33  # after the signature and IHDR
    cases = {
        "cut in its data": (good[: first_idat + 100], r"it ends at byte 133, inside the 'IDAT' "
                            r"chunk at byte 33 \(212 bytes missing\)"),
        "cut before IEND": (good[:-12], r"it ends at byte \d+, before its IEND chunk"),
        "bad data crc": (good[:46] + bytes([good[46] ^ 1]) + good[47:],
                         r"its IDAT chunk at byte 33 fails its CRC"),
    }  # fmt: skip
    for name, (data, message) in cases.items():
        f = tmp_path / f"{name}.png"
        f.write_bytes(data)
        assert cv2.imread(str(f), cv2.IMREAD_UNCHANGED) is None, name  # libpng fails too
        with pytest.raises(EventError, match=rf"frame .*{name}\.png is damaged: {message}"):
            png_frames.read_png(f)


def test_folder_frames_the_same_with_and_without_the_fast_reader(tmp_path, rng, monkeypatch):
    for k in range(3):
        img = rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)
        cv2.imwrite(str(tmp_path / f"{k:02d}.png"), img)
    src = open_video(tmp_path, 10.0)
    fast = list(src.raw_frames())
    monkeypatch.setenv("EVGRASP_NO_NUMBA", "1")
    assert not png_frames.available()
    slow = list(src.raw_frames())
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_damaged_frame_still_says_so(tmp_path, rng, monkeypatch):
    img = rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "00.png"), img)
    data = (tmp_path / "00.png").read_bytes()
    (tmp_path / "01.png").write_bytes(data[: len(data) // 2])
    src = open_video(tmp_path, 10.0)
    with pytest.raises(EventError, match=r"01\.png is damaged: it ends at byte \d+, inside"):
        list(src.raw_frames())
    first = tmp_path / "first"
    first.mkdir()
    (first / "00.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(EventError, match=r"00\.png is damaged: it ends at byte"):
        open_video(first, 10.0)
    monkeypatch.setenv("EVGRASP_NO_NUMBA", "1")  # OpenCV alone: its own words
    with pytest.raises(EventError, match=r"01\.png is not a readable image file"):
        list(src.raw_frames())
