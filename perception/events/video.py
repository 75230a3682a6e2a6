"""Videos to events: the frames of a video file or a folder of pictures, through the emulator.

A video is a sequence of prints (sRGB picture values through
:func:`evgrasp.core.surface.print_reflectance`, ``linear`` for linear reflectance), resized to
the sensor by area averaging, as ``evgrasp emulate IMAGE`` reads one picture. Frame ``k`` is
reached at ``static_s + k / fps`` [s]; before the first frame plays it is held still for
``static_s`` (the static lead-in of a real recording).

Between two frames the radiance is interpolated linearly (the photocurrent is affine in the
image, so this is linear in photocurrent too) in equal sub-steps whose number is chosen from
the change, per frame, by the worst pixel (:func:`ratio_limits`, :func:`substep_count`); only
the pixels whose own change needs more than one take them (:func:`frame_change_pixels`), the
others step once per frame (a pan over a photo: ~0.03 % of the pixels), unless that is most
of the frame:

* ``rule="change"``: no pixel's log photocurrent moves more than ``fraction`` of its smaller
  threshold per sub-step, the bound ESIM (Rebecq et al. 2018) and v2e (Hu et al. 2021) put on
  the brightness change per sample;
* ``rule="deviation"`` (default): the log-linear path the emulator's signal path follows
  inside a sub-step (it times every crossing on it) stays within ``fraction`` of a threshold
  of the radiance-linear path. This bounds the crossings' level error directly; for a pan
  over a photo it needs about 10x fewer sub-steps than ``change`` at the same fraction
  (a pixel that brightens 30x in one frame needs ~21 sub-steps instead of ~280).

The sub-steps of one frame share the noise hazards of the frame's photocurrent (one emulator
step over the whole interval does the same). A run of frames that do not change (log
photocurrent within :data:`STILL_LOG_CHANGE`) goes through the emulator's static path, so a
still video costs what a still picture costs and has its statistics.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from evgrasp.perception.events.errors import EventError

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm")
"""File suffixes read as a video container (OpenCV)."""
FRAME_SUFFIXES = (".png", ".jpg", ".jpeg")
"""Picture suffixes of a folder of frames (read in name order)."""
STILL_LOG_CHANGE = 1e-3
"""Largest change of log photocurrent between frames counted as no change (the emulator's own
criterion for a changed static scene)."""
DEFAULT_FRACTION = 0.5
"""Default largest log change per sub-step, as a fraction of the pixel's smaller threshold."""
LOCAL_SUBSTEPS_MAX = 0.5
"""Largest fraction of a frame's pixels that take the sub-steps on their own (the rest stepping
once); beyond it every pixel takes them (one pass per sub-step is then the cheaper)."""


def is_video_input(path: str | Path) -> bool:
    """True for a folder (of frames) or a file with a video suffix."""
    p = Path(path)
    return p.is_dir() or p.suffix.lower() in VIDEO_SUFFIXES


@dataclass(frozen=True)
class VideoSource:
    """Where the frames come from.

    Attributes:
        path: The video file or folder.
        fps: Frame rate [1/s] (given, or the container's).
        n_frames: Number of frames (a container's count is its header's and may be estimated).
        width: Frame width [px] (of the first frame).
        height: Frame height [px].
        files: The frame files of a folder, in name order (empty for a container).
    """

    path: Path
    fps: float
    n_frames: int
    width: int
    height: int
    files: tuple[Path, ...] = ()

    @property
    def duration_s(self) -> float:
        """Playing time of the frames [s]: from the first frame to the last."""
        return max(self.n_frames - 1, 0) / self.fps

    def raw_frames(self) -> Iterator[np.ndarray]:
        """Picture values in order, (H, W) gray or (H, W, 3) RGB: uint8 as stored for 8-bit
        frames (:class:`PrintFrames` decodes them by table), float32 in [0, 1] otherwise.

        Raises :class:`EventError` for a frame that cannot be read or has another size."""
        if self.files:
            from evgrasp.perception.events import png_frames

            fast = png_frames.available()
            for f in self.files:
                yield self._checked(_read_frame(f, fast), f"frame {f.name}")
            return
        cap = cv2.VideoCapture(str(self.path))
        try:
            k = 0
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                yield self._checked(_values(img, self.path), f"frame {k} of {self.path}")
                k += 1
        finally:
            cap.release()
        if k == 0:
            raise EventError(f"video {str(self.path)!r} has no readable frames")

    def _checked(self, img: np.ndarray, name: str) -> np.ndarray:
        if img.shape[:2] != (self.height, self.width):
            raise EventError(
                f"{name} is {img.shape[1]}x{img.shape[0]}, the first frame "
                f"{self.width}x{self.height}: frames must have one size"
            )
        return img


def _read_frame(f: Path, fast: bool) -> np.ndarray:
    """A frame file's values as :func:`_values` gives them. Plain 8-bit PNGs by ISA-L and a
    compiled unfilter where ``fast`` (:func:`.png_frames.available`: ~1.7x OpenCV's libpng
    here, the same pixels); anything else by OpenCV. Raises :class:`EventError` (one line)
    for a file that cannot be read."""
    from evgrasp.perception.events import png_frames

    img = png_frames.read_png(f) if fast and f.suffix.lower() == ".png" else None
    if img is None:
        raw = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise EventError(f"frame {f} is not a readable image file")
        img = _values(raw, f)
    return img


def _values(img: np.ndarray, where: Path) -> np.ndarray:
    """uint8 BGR(A) or gray pixels -> uint8 RGB or gray (contiguous: the print table reads
    them so, and OpenCV swaps the channels ~5x faster than numpy copies a reversed view);
    others as :func:`_to_unit`."""
    if img.dtype != np.uint8:
        return _to_unit(img, where)
    if img.ndim == 3 and img.shape[2] == 1:
        return img[..., 0]
    if img.ndim == 3 and img.shape[2] in (3, 4):
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)
    if img.ndim == 3:
        return np.ascontiguousarray(img[..., ::-1])
    return img


def _to_unit(img: np.ndarray, where: Path) -> np.ndarray:
    """uint8 / uint16 BGR(A) or gray pixels -> float32 values in [0, 1], RGB or gray."""
    if img.dtype == np.uint8:
        scale = 1.0 / 255.0
    elif img.dtype == np.uint16:
        scale = 1.0 / 65535.0
    else:
        raise EventError(f"{where}: unsupported pixel type {img.dtype}")
    if img.ndim == 3:
        img = img[..., :3][..., ::-1]
        if img.shape[2] == 1:
            img = img[..., 0]
    return img.astype(np.float32) * np.float32(scale)


def open_video(path: str | Path, fps: float | None = None) -> VideoSource:
    """Open a video file (MP4 / AVI / ... through OpenCV) or a folder of PNG / JPEG frames.

    ``fps`` [1/s] is required for a folder and overrides a container's rate. Reads the first
    frame (its size is every frame's); raises :class:`EventError` with one line naming what is
    wrong (missing, unreadable, empty, no frame rate)."""
    p = Path(path)
    if fps is not None and (not math.isfinite(fps) or fps <= 0):
        raise EventError(f"--fps must be a positive number, got {fps}")
    if not p.exists():
        raise EventError(f"video {str(path)!r} does not exist")
    if p.is_dir():
        files = tuple(sorted(f for f in p.iterdir() if f.suffix.lower() in FRAME_SUFFIXES))
        if not files:
            raise EventError(f"{str(path)!r} has no PNG / JPEG frames")
        if fps is None:
            raise EventError(f"{str(path)!r} is a folder of frames: give its --fps")
        from evgrasp.perception.events import png_frames

        if png_frames.available() and files[0].suffix.lower() == ".png":
            png_frames.check_png(files[0])  # damage named in one line, not libpng's
        h, w = _read_frame(files[0], fast=False).shape[:2]  # OpenCV: numba not loaded yet
        return VideoSource(p, float(fps), len(files), w, h, files)
    # FFmpeg's own log lines would break the one-line error of a bad file.
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    cap = cv2.VideoCapture(str(p))
    try:
        ok, first = cap.read() if cap.isOpened() else (False, None)
        if not ok or first is None:
            raise EventError(f"video {str(path)!r} is not a readable video file")
        rate = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    finally:
        cap.release()
    if fps is None:
        if not (math.isfinite(rate) and rate > 0):
            raise EventError(f"video {str(path)!r} does not say its frame rate: give --fps")
        fps = rate
    h, w = first.shape[:2]
    return VideoSource(p, float(fps), max(n, 1), w, h)


def prefetched(items: Iterator, depth: int = 2) -> Iterator:
    """``items`` in order, produced ``depth`` ahead on a thread of their own (decoding a
    video frame releases the GIL, so it overlaps the emulator's work; memory: ``depth``
    items). An exception raised by ``items`` is raised here, at its place in the order; the
    thread stops when the consumer does."""
    import queue
    import threading

    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()
    done = object()

    def put(x) -> bool:
        while not stop.is_set():
            try:
                q.put(x, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        try:
            for x in items:
                if not put((x, None)):
                    if hasattr(items, "close"):  # the consumer stopped: release the source now
                        items.close()
                    return
        except BaseException as e:  # handed to the consumer
            put((done, e))
            return
        put((done, None))

    th = threading.Thread(target=work, name="evgrasp-prefetch", daemon=True)
    th.start()
    try:
        while True:
            x, err = q.get()
            if x is done:
                if err is not None:
                    raise err
                return
            yield x
    finally:
        stop.set()
        th.join()


class PrintFrames:
    """Picture values -> print reflectance at the sensor's size, as ``emulate IMAGE`` reads.

    One table per source decodes 8-bit values (sRGB decoding of a VGA frame by ``pow`` costs
    more than emulating it). Gray or colour is decided by the first frame: a gray first frame
    makes every frame gray (the channel mean)."""

    def __init__(self, width: int, height: int, linear: bool = False) -> None:
        from evgrasp.core.surface import print_reflectance

        self.size = (width, height)
        self.linear = linear
        self._lut = print_reflectance(np.arange(256) / 255.0, linear=linear)
        self._lut32 = self._lut.astype(np.float32)
        self._gray: bool | None = None
        self.resized = False

    def __call__(self, values: np.ndarray) -> np.ndarray:
        """Reflectance, float32, (H, W) or (H, W, 3) at the sensor size, of picture values
        (uint8, or floats in [0, 1]; (H, W) or (H, W, 3))."""
        from evgrasp.core.surface import print_reflectance

        if self._gray is None:
            self._gray = values.ndim == 2 or bool(
                np.allclose(values[..., 0], values[..., 1])
                and np.allclose(values[..., 1], values[..., 2])
            )
        if values.dtype == np.uint8:
            # 8-bit values straight through the table (the same numbers as k / 255 below).
            if values.ndim == 3 and self._gray:
                if np.array_equal(values[..., 0], values[..., 1]) and np.array_equal(
                    values[..., 1], values[..., 2]
                ):
                    values = values[..., 0]
                else:
                    values = values.astype(np.float32) * np.float32(1.0 / 255.0)
            if values.dtype == np.uint8:
                if not self._gray and values.ndim == 2:
                    values = np.repeat(values[..., None], 3, axis=2)
                if values.shape[:2] == (self.size[1], self.size[0]):
                    # The float32 table (the same numbers) by OpenCV: ~5x numpy's indexing.
                    return cv2.LUT(np.ascontiguousarray(values), self._lut32)
                return self._sized(self._lut[values])  # float64 to resize, as below
        if values.ndim == 3 and self._gray:
            values = values.mean(axis=2)
        if not self._gray and values.ndim == 2:
            values = np.repeat(values[..., None], 3, axis=2)
        scaled = values * np.float32(255.0)
        q = np.round(scaled)
        # 8-bit values (k / 255 in float32, within rounding of an integer): the table.
        if np.max(np.abs(scaled - q), initial=0.0) < 1e-3:
            rho = self._lut[q.astype(np.intp)]
        else:
            rho = print_reflectance(values, linear=self.linear)
        return self._sized(rho)

    def _sized(self, rho: np.ndarray) -> np.ndarray:
        if rho.shape[:2] != (self.size[1], self.size[0]):
            self.resized = True
            rho = cv2.resize(rho, self.size, interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(rho, dtype=np.float32)


@dataclass
class VideoStats:
    """What :func:`emulate_frames` did.

    Attributes:
        frames: Frames read.
        substeps: Signal-path sub-steps taken (all moving frames together).
        still_frames: Frames that did not change (static path).
        max_substeps: Most sub-steps of one frame interval.
        substep_pixels: Pixels that took the sub-steps, summed over the frames (the others
            step once per frame).
        duration_s: Emulated time [s] (static lead-in plus playing time).
    """

    frames: int = 0
    substeps: int = 0
    still_frames: int = 0
    max_substeps: int = 0
    substep_pixels: int = 0
    duration_s: float = 0.0


SUBSTEP_RULES = ("change", "deviation")
"""How sub-steps are bounded (see :func:`ratio_limits`)."""


def _chord_deviation(rho: np.ndarray) -> np.ndarray:
    """Largest gap between ``log(1 + s (rho - 1))`` and its chord ``s log(rho)`` over s in
    [0, 1] (radiance-linear vs log-linear over one sub-step of radiance ratio ``rho`` > 1)."""
    lg = np.log(rho)
    return np.log((rho - 1.0) / lg) - 1.0 + lg / (rho - 1.0)


def ratio_limits(theta_min: np.ndarray, fraction: float, rule: str = "change") -> np.ndarray:
    """Largest radiance ratio ``rho`` one sub-step may span, minus 1, per pixel (N,).

    ``change``: the sub-step's log change ``log(rho)`` stays within ``fraction * theta``
    (ESIM / v2e). ``deviation``: the log-linear path the emulator follows inside a sub-step
    stays within ``fraction * theta`` of the radiance-linear one (``~ log(rho)^2 / 8``), so
    every crossing is timed as on the radiance-linear path to that precision in level."""
    if rule not in SUBSTEP_RULES:
        raise EventError(f"sub-step rule must be one of {SUBSTEP_RULES}, got {rule!r}")
    bound = fraction * np.asarray(theta_min, dtype=np.float64)
    if rule == "change":
        return np.expm1(bound)
    # The limit grows with the bound: solved on a grid of bounds (not per pixel: 60
    # bisections over a VGA sensor cost more than a second), each pixel taking the grid
    # point at or below its bound, so every limit is within it.
    grid = np.unique(bound) if bound.size <= 4096 else np.linspace(bound.min(), bound.max(), 4096)
    lo, hi = np.full(grid.shape, 1.0 + 1e-9), np.exp(np.sqrt(8.0 * grid) * 2.0) + 1.0
    for _ in range(60):  # bisection: the deviation grows with rho
        mid = 0.5 * (lo + hi)
        below = _chord_deviation(mid) <= grid
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    at = np.clip(np.searchsorted(grid, bound, side="right") - 1, 0, grid.size - 1)
    return lo[at] - 1.0


def substep_count(lam_a: np.ndarray, lam_b: np.ndarray, limits: np.ndarray) -> int:
    """Sub-steps between two frames' photocurrents (flat (N,) arrays, > 0).

    The sub-steps are equal in radiance, so the one at a pixel's darker end spans the largest
    ratio, ``1 + (R - 1) / n`` with ``R = max(lam_b / lam_a, lam_a / lam_b)``; ``n`` keeps it
    within ``1 + limits`` (:func:`ratio_limits`) at every pixel."""
    return frame_change(lam_a, lam_b, limits)[1]


def frame_change(lam_a: np.ndarray, lam_b: np.ndarray, limits: np.ndarray) -> tuple[float, int]:
    """(largest log change ``max |log lam_b - log lam_a|``, :func:`substep_count`) of two
    frames' photocurrents (flat (N,), > 0)."""
    big, n, _ = frame_change_pixels(lam_a, lam_b, limits)
    return big, n


def frame_change_pixels(
    lam_a: np.ndarray, lam_b: np.ndarray, limits: np.ndarray
) -> tuple[float, int, np.ndarray]:
    """:func:`frame_change` and the pixels (flat, ascending) that need more than one sub-step
    (those whose own :func:`substep_count` exceeds 1): one compiled pass where numba is
    installed, the same float64 operations in numpy otherwise (the same result)."""
    from evgrasp.perception.events import accel

    if accel.available():
        r, w = np.empty(lam_a.size), np.empty(lam_a.size)
        _change_kernel()(lam_a, lam_b, limits, r, w)
    else:
        a, b = lam_a.astype(np.float64), lam_b.astype(np.float64)
        r = np.maximum(a, b) / np.minimum(a, b)
        w = (r - 1.0) / limits
    worst = float(w.max())
    pixels = np.flatnonzero(w - 1e-9 > 1.0) if worst - 1e-9 > 1.0 else np.zeros(0, np.int64)
    return math.log(float(r.max())), max(1, math.ceil(worst - 1e-9)), pixels


def _change_pass(lam_a, lam_b, limits, r_out, w_out):  # pragma: no cover - compiled
    """Per pixel the ratio ``r`` of the larger to the smaller photocurrent and ``(r - 1) /
    limit``, in float64. Written out, not reduced here: numba leaves a loop with max
    reductions scalar (one division after another); this one vectorises. With numpy's max
    and listing passes after it: 0.40-0.61 against 0.84-0.89 ms a VGA frame, one core."""
    for i in range(lam_a.size):
        a, b = np.float64(lam_a[i]), np.float64(lam_b[i])
        r = max(a, b) / min(a, b)
        r_out[i] = r
        w_out[i] = (r - 1.0) / limits[i]


@functools.cache
def _change_kernel():
    from evgrasp.perception.events.accel import import_numba

    numba = import_numba()

    # The photocurrents and limits are positive numbers (nnan / nsz); divisions stay IEEE.
    opts = {"error_model": "numpy", "fastmath": {"nnan", "nsz"}}
    return numba.njit(cache=True, nogil=True, **opts)(_change_pass)


def _after(ev: np.ndarray, order: list[int]) -> np.ndarray:
    """Events no earlier than the last one given out (``order[0]``, [us]).

    The emulator's segmented refractory scan adds ``segment * 1e7`` to times in float64, so
    a step with ~10^5 crossing pixels times them to ~0.5 ms (its ulp there) and a few fall
    before the step's start; they are held at the last time given out (the chunks stay in
    order for every writer)."""
    if len(ev):
        if ev["t"][0] < order[0]:
            np.maximum(ev["t"], order[0], out=ev["t"])
        order[0] = int(ev["t"][-1])
    return ev


class _HeldRates:
    """Within one frame interval the sub-steps share the noise hazards of the frame's
    photocurrent (what one emulator step over the whole interval uses): one evaluation of the
    hazards per frame instead of one per sub-step. Installed on the emulator instance for the
    sub-steps only, then removed."""

    def __init__(self, emulator) -> None:
        self.em = emulator
        self.compute = emulator._rates
        self._own = emulator.__dict__.get("_rates")  # an instance's own hook, kept
        self._fast = None
        self.calls = 0

    def __enter__(self):
        return self

    def hold(self, lam: np.ndarray, t_end: float) -> None:
        """Hold the hazards of photocurrent ``lam`` (flat); ``t_end``: the first sub-step's
        end [s]."""
        fast = getattr(self.em, "_fast", None)
        if fast is not None:
            self._fast = fast
            fast.hold(self.em, np.ascontiguousarray(lam, np.float32), t_end)
            return
        held = self.compute(lam)
        leak = self.em._leak

        def rates(_lam, _log_lam=None):
            self.calls += 1
            self.em._leak = leak
            return held

        self.em._rates = rates

    def __exit__(self, *exc) -> None:
        if self._fast is not None:
            self._fast.release()
        if self._own is None:
            self.em.__dict__.pop("_rates", None)
        else:
            self.em._rates = self._own


def _substeps(lam_a: np.ndarray, lam_b: np.ndarray, t_a: float, t_b: float, n: int):
    """(photocurrent, end time [s]) of the ``n`` equal sub-steps from ``lam_a`` at ``t_a``
    to ``lam_b`` at ``t_b``: the photocurrent is affine in the radiance, so the sub-step's is
    interpolated."""
    for j in range(1, n + 1):
        w = np.float32(j / n)
        sub = lam_b if j == n else (np.float32(1.0) - w) * lam_a + w * lam_b
        yield sub, (t_b if j == n else t_a + (t_b - t_a) * (j / n))


def _local_substeps(emulator, lam_a, lam_b, t_b: float, n: int, local: np.ndarray) -> np.ndarray:
    """One frame interval with sub-steps where they are needed: every pixel in one step to
    ``lam_b`` at ``t_b``, except the pixels ``local`` (those whose own change needs more than
    one sub-step), which take the ``n`` sub-steps (their hazards held at ``lam_b``) on a
    compact copy of their state (:meth:`~.emulator.EventEmulator._subset`). The interval's
    events, sorted. (A pan over a photo: ~0.03 % of a VGA frame's pixels need sub-steps, yet
    the frame's worst pixel asked 2-4 of every pixel.)"""
    t_a = emulator.t
    sub = emulator._subset(local)
    # The listed pixels step here too (dense kernels over the frame); their events and state
    # from this step are replaced by the sub-steps' below.
    t, idx, on = emulator._signal_raw(lam_b, t_b)
    mine = np.zeros(lam_b.size, bool)
    mine[local] = True
    keep = ~mine[idx]
    parts = [(t[keep], idx[keep], on[keep])]
    a, b = lam_a[local], lam_b[local]
    with _HeldRates(sub) as held:
        held.hold(b, t_a + (t_b - t_a) / n)
        for lam, t_end in _substeps(a, b, t_a, t_b, n):
            ts, js, ons = sub._signal_raw(lam, t_end)
            parts.append((ts, local[js], ons))
    emulator._absorb(sub, local)
    return emulator._to_events(*(np.concatenate([q[k] for q in parts]) for k in range(3)))


def emulate_frames(
    emulator,
    frames: Iterator[np.ndarray],
    fps: float,
    *,
    static_s: float = 0.0,
    fraction: float = DEFAULT_FRACTION,
    rule: str = "deviation",
    stats: VideoStats | None = None,
    on_time: Callable[[float], None] | None = None,
    checked: bool = False,
) -> Iterator[np.ndarray]:
    """Events of a video, as sorted chunks (an iterator; memory: one frame interval's events).

    Args:
        emulator: An :class:`~evgrasp.perception.events.emulator.EventEmulator` (its sensor
            shape is the frames' shape); it starts at time 0, adapted to the first frame.
        frames: Linear radiance frames (reflectance at the sensor size), (H, W) or (H, W, 3).
        fps: Frame rate [1/s]: frame ``k`` is reached at ``static_s + k / fps`` [s].
        static_s: Seconds the first frame is held still before the video plays.
        fraction: Bound per sub-step, in units of the pixel's smaller threshold.
        rule: ``change`` or ``deviation`` (:func:`ratio_limits`).
        stats: Filled in as the frames go by.
        on_time: Called with the emulated time [s] after each chunk (a progress bar).
        checked: The frames are float32, finite and >= 0 by construction (:class:`PrintFrames`
            output): not scanned for NaN / negative values again.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise EventError(f"fps must be positive, got {fps}")
    if not (math.isfinite(static_s) and static_s >= 0):
        raise EventError(f"static_s must be >= 0, got {static_s}")
    if not (math.isfinite(fraction) and 0 < fraction <= 1):
        raise EventError(f"fraction must be in (0, 1], got {fraction}")
    stats = stats if stats is not None else VideoStats()
    s = emulator.sensor
    limits = ratio_limits(np.minimum(s.theta_on, s.theta_off).ravel(), fraction, rule)
    order = [0]  # time [us] of the last event given out
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise EventError("the video has no frames")
    stats.frames = 1
    emulator.reset(first, 0.0)
    prev_lam = emulator.photocurrent(first).ravel()
    prev = first
    t_prev = 0.0
    still_until = float(static_s)  # the first frame holds until here

    def flush_still(image: np.ndarray) -> Iterator[np.ndarray]:
        # A still run [emulator.t, still_until) through the static path.
        if still_until > emulator.t + 1e-9:
            for ev in emulator.static(image, still_until - emulator.t):
                yield _after(ev, order)
                if on_time:
                    on_time(emulator.t)

    for k, frame in enumerate(it, start=1):
        stats.frames += 1
        t_frame = static_s + k / fps
        lam = emulator.photocurrent(frame, checked=checked).ravel()
        change, n, local = frame_change_pixels(prev_lam, lam, limits)
        if change <= STILL_LOG_CHANGE:
            stats.still_frames += 1
            still_until = t_frame
            continue
        yield from flush_still(prev)
        t_prev = emulator.t
        stats.substeps += n
        stats.max_substeps = max(stats.max_substeps, n)
        every = local.size > LOCAL_SUBSTEPS_MAX * lam.size  # most of the frame: every pixel
        stats.substep_pixels += lam.size if every else local.size
        if local.size and not every:
            ev = _local_substeps(emulator, prev_lam, lam, t_frame, n, local)
            yield _after(ev, order)
            if on_time:
                on_time(emulator.t)
        else:
            with _HeldRates(emulator) as held:
                if n > 1:
                    held.hold(lam, t_prev + (t_frame - t_prev) / n)
                for sub, t in _substeps(prev_lam, lam, t_prev, t_frame, n):
                    yield _after(emulator.step_photocurrent(sub, t), order)
                    if on_time:
                        on_time(emulator.t)
        prev, prev_lam, still_until = frame, lam, t_frame
    yield from flush_still(prev)
    stats.duration_s = emulator.t
