"""The event-camera emulator: radiance images in, Prophesee-like events out.

Two paths share the pixel model of :mod:`.pixel` and one per-pixel state (present log level,
level minus memorised level, last event time):

* :meth:`EventEmulator.step` — the **signal path** for a moving scene: one rendered frame per
  call; the log level is interpolated linearly between frames, so threshold crossings get
  timestamps inside the frame interval (no clumping at frame times); noise events are drawn
  from the same hazards, by time rescaling.
* :meth:`EventEmulator.static` / :meth:`EventEmulator.accumulate_static` — the **fast static
  path** (:mod:`.static`) for an interval in which the scene does not change.

Lens distortion of the preset is applied to the rendered (pinhole) radiance by remapping, so
renders made with the preset's pinhole intrinsics come out as the real camera would see them.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Iterator

import cv2
import numpy as np

from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.pixel import (
    SensorInstance,
    drift_suppression,
    noise_bandwidth,
    photoreceptor_bandwidth,
)
from evgrasp.perception.events.preset_file import get_preset
from evgrasp.perception.events.presets import SensorPreset
from evgrasp.perception.events.radiometry import (
    channel_tables,
    check_image,
    electron_rate_checked,
    electron_rate_u8,
)
from evgrasp.perception.events.signal_kernel import bright_noise_factor
from evgrasp.perception.events.static import sample_static
from evgrasp.perception.events.types import EVENT_DTYPE

MAX_CHUNK_EVENTS = 2_000_000
"""Upper bound on the events of one static chunk (bounds peak memory)."""


def distortion_maps(preset: SensorPreset) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.remap`` maps from the pinhole image to the distorted sensor image. (H, W) each.

    Cached per camera geometry (every emulator of a camera shares them: read-only)."""
    c = preset.camera
    return _distortion_maps(c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.skew, c.k1, c.k2)


@functools.lru_cache(maxsize=8)
def _distortion_maps(w, h, fx, fy, cx, cy, skew, k1, k2) -> tuple[np.ndarray, np.ndarray]:
    from evgrasp.core.camera import CameraModel

    cam = CameraModel(w, h, fx=fx, fy=fy, cx=cx, cy=cy, skew=skew, k1=k1, k2=k2)
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    # For each distorted sensor pixel, the undistorted ray, re-projected with the same K.
    # Iterate the inverse to convergence (OpenCV's default 5 iterations leave ~0.05 px at the
    # image corners for the EVK1's k2).
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    und = cv2.undistortPoints(pts, cam.K, cam.dist, None, cam.K, criteria=criteria)
    map_xy = und.reshape(h, w, 2).astype(np.float32)
    maps = map_xy[..., 0].copy(), map_xy[..., 1].copy()
    for m in maps:
        m.flags.writeable = False
    return maps


class EventEmulator:
    """An emulated event camera.

    Args:
        preset: Preset name, preset file (``.toml``) or :class:`SensorPreset` (default
            ``"evk1-vga"``).
        scene_lux: Illuminance on the scene in [lux] for which image value 1.0 is a white
            Lambertian surface (default: the preset's "thesis lab" value).
        seed: Seed of the sensor instance (mismatch) and of all noise draws.
        distortion: Apply the preset's lens distortion to input images.
        fast: Run the signal path as compiled kernels (:mod:`.signal_kernel`); default: when
            numba is installed (:func:`.accel.available`). ``False``: the numpy path, which
            defines it.
    """

    def __init__(
        self,
        preset: str | SensorPreset = "evk1-vga",
        *,
        scene_lux: float | None = None,
        seed: int = 0,
        distortion: bool = True,
        fast: bool | None = None,
    ) -> None:
        from evgrasp.perception.events import accel

        self.preset = get_preset(preset)
        self.preset.pixel.validate()
        lux = self.preset.scene_lux if scene_lux is None else scene_lux
        if not isinstance(lux, int | float) or not math.isfinite(lux) or lux <= 0:
            raise EventError(f"scene_lux must be a positive number, got {lux!r}")
        self.scene_lux = float(lux)
        sensor_seq, noise_seq = np.random.SeedSequence(seed).spawn(2)
        if self.preset.sensor_seed is not None:  # a named camera: the same sensor every run
            sensor_seq = np.random.SeedSequence(self.preset.sensor_seed)
        hot = self.preset.hot_pixels if self.preset.hot_pixels else None
        self.sensor = SensorInstance.sample(
            (self.preset.height, self.preset.width),
            self.preset.pixel,
            np.random.default_rng(sensor_seq),
            hot_pixels=hot,
        )
        self.rng = np.random.default_rng(noise_seq)
        self._maps = distortion_maps(self.preset) if distortion and self._distorted() else None
        self._area_cache: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        self.t = 0.0
        self._level: np.ndarray | None = None
        n = self.preset.width * self.preset.height
        f32 = np.float32
        self._diff = np.zeros(n, dtype=f32)
        self._t_last = np.full(n, -np.inf)
        self._budget_on = self.rng.standard_exponential(n, dtype=f32)
        self._budget_off = self.rng.standard_exponential(n, dtype=f32)
        s = self.sensor
        self._theta_on = s.theta_on.ravel().astype(f32)
        self._theta_off = s.theta_off.ravel().astype(f32)
        self._gain = s.gain.ravel().astype(f32)
        self._leak_dark = s.leak_dark.ravel().astype(f32)
        self._leak_photo = s.leak_photo.ravel().astype(f32)
        self._has_photo_leak = bool(np.any(self._leak_photo))
        band = s.theta_on + s.theta_off
        # Per-pixel factors of the noise hazards (pixel.noise_rates, precomputed).
        self._c_on = (s.gain / (s.theta_on * band)).ravel().astype(f32)
        self._c_off = (s.gain / (s.theta_off * band)).ravel().astype(f32)
        self._hot_on = s.hot.ravel().astype(f32)
        self._hot_idx = np.flatnonzero(self._hot_on)
        self._theta_min = np.minimum(self._theta_on, self._theta_off)
        self._leak = self._leak_dark  # leak of the present photocurrent, set by _rates
        self.fast = accel.available() if fast is None else bool(fast)
        self._fast = None
        if self.fast and not accel.installed():
            raise EventError("fast=True needs numba: pip install 'evgrasp[fast]'")
        if self.fast:
            from evgrasp.perception.events.photocurrent_kernel import FastPhotocurrent
            from evgrasp.perception.events.signal_kernel import FastSignal

            self._fast = FastSignal(n, self.preset.pixel)
            tables = channel_tables(self.scene_lux, self.preset.optics, 3)
            self._fast.photo = FastPhotocurrent(
                self.shape, tables, self.preset.pixel.dark_current, self._maps
            )

    def reseed(self, seed: int) -> None:
        """Restart the noise draws from ``seed``; the sensor instance (mismatch) is kept.

        Call before :meth:`reset` to replay an episode exactly (a Gymnasium ``reset(seed=...)``).
        """
        self.rng = np.random.default_rng(seed)
        n = self.preset.width * self.preset.height
        self._budget_on = self.rng.standard_exponential(n, dtype=np.float32)
        self._budget_off = self.rng.standard_exponential(n, dtype=np.float32)

    @property
    def shape(self) -> tuple[int, int]:
        """Sensor shape (H, W)."""
        return self.preset.height, self.preset.width

    def _distorted(self) -> bool:
        return self.preset.camera.k1 != 0 or self.preset.camera.k2 != 0

    # ----------------------------------------------------------------------------- inputs
    def photocurrent(self, image: np.ndarray, *, checked: bool = False) -> np.ndarray:
        """Photocurrent [e-/s] per sensor pixel for a linear radiance image. Shape (H, W).

        ``image`` is at the sensor resolution or supersampled by an integer factor ``s``
        (``(s H, s W)``); a supersampled render is integrated over each pixel's area (``s x
        s`` samples through the lens distortion), as a real pixel integrates light. At
        ``s = 1`` a distorted pixel takes one bilinear sample, whose blur varies with the
        sub-pixel phase of the distortion map and biases edges near the image border by up to
        ~0.1 px; calibration captures therefore render at ``s = 2``. An 8-bit render at the
        sensor size takes the compiled path where the emulator has one
        (:mod:`.photocurrent_kernel`: the same bits). ``checked``: a float32 image known to
        be finite and >= 0 (a video's table-decoded frames) is not scanned for that again (two
        passes over the frame, ~5 % of a VGA video frame's emulation on one core).
        """
        lam = self._compiled_photocurrent(image)
        if lam is None:
            return self._photocurrent(image, checked=checked)
        return lam.reshape(self.shape).copy()

    def _compiled_photocurrent(self, image: np.ndarray) -> np.ndarray | None:
        """The compiled photocurrent of an 8-bit render (flat, a reused buffer: valid until
        the next call), or None where it does not apply."""
        return None if self._fast is None else self._fast.photocurrent(image)

    def _photocurrent(self, image: np.ndarray, checked: bool = False) -> np.ndarray:
        """:meth:`photocurrent` in numpy / OpenCV passes (the definition). Shape (H, W)."""
        trusted = (
            checked
            and isinstance(image, np.ndarray)
            and image.dtype == np.float32
            and (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3))
        )
        img = image if trusted else check_image(image, keep_uint8=True)
        h, w = self.shape
        s = img.shape[0] // h
        if s < 1 or img.shape[:2] != (s * h, s * w):
            raise EventError(
                f"image must be {w}x{h} for preset {self.preset.name!r} (or an integer "
                f"multiple of it, supersampled), got {img.shape[1]}x{img.shape[0]}"
            )
        p = self.preset
        rate = electron_rate_u8 if img.dtype == np.uint8 else electron_rate_checked
        lam = rate(img, self.scene_lux, p.optics, p.pixel.dark_current)
        if self._maps is None:
            return lam if s == 1 else cv2.resize(lam, (w, h), interpolation=cv2.INTER_AREA)
        if s == 1:
            return cv2.remap(lam, *self._maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out = np.zeros((h, w), np.float32)
        for mx, my in self._area_maps(s):
            out += cv2.remap(lam, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return out / np.float32(s * s)

    def _area_maps(self, s: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Maps into an ``s``-times supersampled pinhole image: ``s x s`` sub-pixel samples."""
        cached = self._area_cache.get(s)
        if cached is None:
            mx, my = self._maps
            # Sub-pixel offsets at the centres of an s x s grid over the pixel; fine-image
            # coordinate of sensor coordinate x is s (x + 0.5) - 0.5 (pixel centres at integers).
            offs = [(k + 0.5) / s - 0.5 for k in range(s)]
            cached = [(s * (mx + ox + 0.5) - 0.5, s * (my + oy + 0.5) - 0.5)
                      for oy in offs for ox in offs]  # fmt: skip
            self._area_cache[s] = cached
        return cached

    def _rates(
        self, lam: np.ndarray, log_lam: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Noise hazards (r_on, r_off) in [Hz] for flat photocurrent ``lam`` (float32), as
        :func:`~.pixel.noise_rates`; sets ``self._leak`` to the leak at ``lam`` [Hz].
        ``log_lam``: ``log(lam)`` where the caller has it."""
        p = self.preset.pixel
        f32 = np.float32
        if p.bandwidth_order == 1.0 and p.noise_exponent == 1.0:
            # D = (2 pi f_max)^2 lam / (lam + lam_n)^2, the same as log_diffusion, fewer passes.
            d = lam + f32(p.noise_corner)
            d *= d
            np.divide(lam, d, out=d)
            d *= f32((2 * np.pi * p.noise_bandwidth_max) ** 2)
        else:
            # log_diffusion, with its bright-light factor from the log level (an exp, not a pow).
            xm = np.maximum(lam, f32(1e-9))
            d = (2.0 * np.pi * noise_bandwidth(xm, p)) ** 2 / xm
            if p.noise_exponent != 1.0:
                d *= bright_noise_factor(np.log(lam) if log_lam is None else log_lam, p)
        leak = self._leak_dark + self._leak_photo * lam if self._has_photo_leak else self._leak_dark
        self._leak = leak
        r_on = d * self._c_on
        # OFF exits against the leak's drift: a = 2 leak theta_on / (g D).
        a = leak * self._theta_on
        a *= f32(2.0)
        with np.errstate(divide="ignore", over="ignore"):
            a /= d * self._gain
        r_off = d * self._c_off
        r_off *= drift_suppression(a, self._theta_on, self._theta_off).astype(f32)
        if self._hot_idx.size:
            r_on[self._hot_idx] += self._hot_on[self._hot_idx]
        return r_on, r_off

    def reset(self, image: np.ndarray, t: float = 0.0, steady_state: bool = True) -> None:
        """Start at time ``t`` [s] with the pixels adapted to ``image``.

        With ``steady_state`` (default) each pixel is where a long static view would leave it:
        its memorised level has leaked for a random time since its last event (``min(E/r,
        U/leak)``, the renewal process's age), so leak events are spread in phase. Without
        it, every memorised level equals the present level (all pixels just fired).
        """
        lam = self.photocurrent(image).ravel()
        self._level = np.log(lam)
        self._t_last[:] = -np.inf
        self.t = float(t)
        if steady_state:
            r_on, r_off = self._rates(lam, self._level)
            with np.errstate(divide="ignore"):
                age = np.minimum(
                    self.rng.standard_exponential(lam.size) / (r_on + r_off),
                    self.rng.random(lam.size) / self._leak,
                )
            self._diff = (self._leak * self._theta_on * age).astype(np.float32)
        else:
            self._diff = np.zeros(lam.size, dtype=np.float32)

    def distort(self, image: np.ndarray, nearest: bool = False) -> np.ndarray:
        """Apply the preset's lens distortion to a pinhole image or mask (any dtype), (H, W)."""
        if self._maps is None:
            return image
        src = image.astype(np.uint8) if image.dtype == bool else image
        mode = cv2.INTER_NEAREST if nearest or image.dtype == bool else cv2.INTER_LINEAR
        out = cv2.remap(src, *self._maps, mode, borderMode=cv2.BORDER_REPLICATE)
        return out.astype(bool) if image.dtype == bool else out

    # ----------------------------------------------------------------------- static path
    def static(
        self, image: np.ndarray, duration: float, max_chunk_events: int = MAX_CHUNK_EVENTS
    ) -> Iterator[np.ndarray]:
        """Events of a static scene over ``duration`` [s], as sorted chunks (an iterator).

        The scene changes to ``image`` at the present time; the photoreceptor settles through
        the signal path first, then the rest is sampled directly.
        """
        duration = _check_duration(duration)
        t_end = self.t + duration
        settle_events, r_on, r_off = self._enter_static(image, duration)
        if len(settle_events):
            yield settle_events
        for out in self._static_chunks(r_on, r_off, t_end, max_chunk_events, counts_only=False):
            yield self._to_events(out.t, out.index, out.on)

    def accumulate_static(self, image: np.ndarray, duration: float) -> np.ndarray:
        """ON and OFF counts of a static scene over ``duration`` [s]. Shape (2, H, W), int32.

        Same statistics as summing :meth:`static`, without sorting or materialising events.
        """
        duration = _check_duration(duration)
        t_end = self.t + duration
        counts = np.zeros((2, self.shape[0] * self.shape[1]), dtype=np.int64)
        settle_events, r_on, r_off = self._enter_static(image, duration)
        _add_counts(counts, settle_events, self.shape[1])
        for out in self._static_chunks(r_on, r_off, t_end, 4 * MAX_CHUNK_EVENTS, counts_only=True):
            counts += out.counts
        return counts.reshape(2, *self.shape).astype(np.int32)

    def binned_still(self, image: np.ndarray, factor: int):
        """A :class:`~.binned.BinnedStill` sampler of a still ``image`` from the present time:
        binned counts step by step with the emulator's statistics (Poisson noise, periodic
        leak events), no per-pixel events."""
        from evgrasp.perception.events.binned import BinnedStill

        lam = self.photocurrent(image)
        return BinnedStill(lam, self.sensor, self.preset.pixel, factor, self.t, self.rng)

    def _enter_static(self, image: np.ndarray, duration: float):
        """Switch to a static ``image``: settle the photoreceptor through the signal path if
        the scene changed, then snap to the settled level (remaining error below exp(-5)).
        Returns (settling events, r_on, r_off)."""
        lam = self.photocurrent(image).ravel()
        events = np.zeros(0, dtype=EVENT_DTYPE)
        if self._level is None:
            self.reset(image, self.t)
        elif np.max(np.abs(np.log(lam) - self._level)) > 1e-3:
            events = self._signal(lam, self.t + min(self._settle_time(lam), duration))
            target = np.log(lam)
            self._diff += target - self._level
            self._level = target
        r_on, r_off = self._rates(lam)
        return events, r_on, r_off

    def _static_chunks(self, r_on, r_off, t_end: float, max_events: int, counts_only: bool):
        """Sample [now, t_end) in chunks of about ``max_events`` events (bounded memory)."""
        total_rate = float(np.sum(r_on + r_off + self._leak))
        chunk = max(1e-3, max_events / max(total_rate, 1e-9))
        while self.t < t_end - 1e-12:
            t1 = min(self.t + chunk, t_end)
            out = sample_static(
                r_on, r_off, self._leak, self._theta_on, self.preset.pixel.refractory,
                self._diff, self._t_last, self.t, t1, self.rng, counts_only=counts_only,
            )  # fmt: skip
            self.t = t1
            yield out

    def _settle_time(self, lam: np.ndarray) -> float:
        f = photoreceptor_bandwidth(np.min(lam), self.preset.pixel)
        return float(5.0 / (2 * np.pi * max(float(f), 1e-3)))

    # ----------------------------------------------------------------------- signal path
    def step(self, image: np.ndarray, t_end: float) -> np.ndarray:
        """Advance to ``t_end`` [s] with the scene reaching ``image`` then (moving scene).

        Returns the events of the interval, sorted by time.
        """
        out = self._step(image, t_end)
        return np.zeros(0, dtype=EVENT_DTYPE) if out is None else self._to_events(*out)

    def step_photocurrent(self, lam: np.ndarray, t_end: float) -> np.ndarray:
        """As :meth:`step`, from the photocurrent the scene reaches (in [e-/s], as
        :meth:`photocurrent` returns it; (H, W) or flat) for a caller that has it already (a
        video's frames). The emulator must have started (:meth:`reset`)."""
        if not math.isfinite(t_end) or t_end <= self.t:
            raise EventError(f"t_end={t_end} must be after the present time {self.t}")
        if self._level is None:
            raise EventError("step_photocurrent needs a started emulator: call reset first")
        flat = np.ascontiguousarray(lam, dtype=np.float32).ravel()
        if flat.size != self._diff.size:
            raise EventError(f"photocurrent has {flat.size} pixels, the sensor {self._diff.size}")
        return self._to_events(*self._signal_raw(flat, t_end))

    def step_pixels(self, image: np.ndarray, t_end: float, copy: bool = True) -> np.ndarray:
        """As :meth:`step`, but each event only as its flat channel-pixel index ``c * H * W +
        y * W + x`` (``c`` = 0 ON, 1 OFF), in no particular order: what per-pixel counts need
        (``np.bincount``), without the time sort or an event array. Shape (N,), int64.
        ``copy=False``: on the compiled path a view into the kernel's buffer, valid until the
        next step (for a caller that counts the events at once)."""
        hw = self.shape[0] * self.shape[1]
        lam = self._step_input(image, t_end)
        if lam is None:
            return np.zeros(0, dtype=np.int64)
        if self._fast is not None:  # the kernel writes OFF events at index + H * W
            idx = self._fast.run(self, np.ascontiguousarray(lam, np.float32), t_end, hw)[1]
            return idx.copy() if copy else idx
        _, idx, on = self._signal_numpy(lam, t_end)
        flat = np.where(on, 0, hw)
        flat += idx
        return flat

    _STATE = ("_level", "_diff", "_t_last", "_budget_on", "_budget_off")
    """The per-pixel state the signal path carries from step to step."""
    _PARAMS = ("_theta_on", "_theta_off", "_gain", "_leak_dark", "_leak_photo", "_c_on",
               "_c_off", "_hot_on", "_theta_min", "_leak")  # fmt: skip
    """Per-pixel sensor terms the signal path reads."""

    def _subset(self, pixels: np.ndarray) -> EventEmulator:
        """A compact emulator of the flat pixels ``pixels`` (ascending, (M,)) for signal-path
        steps of their photocurrent only (:meth:`_signal_raw`, flat (M,)): its event indices
        are positions in ``pixels`` (not for images or event records, whose x / y it would
        get wrong). Their sensor terms and present state copied, the noise draws shared (one
        stream, the same order on either signal path); :meth:`_absorb` writes the state back."""
        from evgrasp.perception.events.signal_kernel import FastSignal

        sub = copy.copy(self)
        sub.__dict__.pop("_rates", None)  # an instance's hook (held hazards) is not the subset's
        for name in self._STATE + self._PARAMS:
            setattr(sub, name, getattr(self, name)[pixels])
        sub._hot_idx = np.flatnonzero(sub._hot_on)
        sub._fast = None if self._fast is None else FastSignal(pixels.size, self.preset.pixel)
        return sub

    def _absorb(self, sub: EventEmulator, pixels: np.ndarray) -> None:
        """Take the state of :meth:`_subset` ``sub`` of ``pixels`` (stepped to this emulator's
        present time) back into those pixels."""
        if abs(sub.t - self.t) > 1e-12:
            raise EventError(f"the subset is at t={sub.t}, the emulator at t={self.t}")
        for name in self._STATE:
            getattr(self, name)[pixels] = getattr(sub, name)

    def _step(self, image: np.ndarray, t_end: float):
        lam = self._step_input(image, t_end)
        return None if lam is None else self._signal_raw(lam, t_end)

    def _step_input(self, image: np.ndarray, t_end: float) -> np.ndarray | None:
        """The step's photocurrent (flat), or None after starting (the first frame)."""
        if not math.isfinite(t_end) or t_end <= self.t:
            raise EventError(f"t_end={t_end} must be after the present time {self.t}")
        if self._level is None:
            self.reset(image, t_end)
            return None
        lam = self._compiled_photocurrent(image)
        return self._photocurrent(image).ravel() if lam is None else lam

    def _signal(self, lam: np.ndarray, t_end: float) -> np.ndarray:
        """Signal path from ``self.t`` to ``t_end`` toward photocurrent ``lam`` (flat): the
        events, sorted."""
        return self._to_events(*self._signal_raw(lam, t_end))

    def _signal_raw(self, lam: np.ndarray, t_end: float):
        """(times [s], flat pixel indices, polarities) of the signal path, unsorted."""
        if self._fast is not None:
            t, idx, on = self._fast.run(self, np.ascontiguousarray(lam, np.float32), t_end)
            return t.copy(), idx.copy(), on.copy()
        return self._signal_numpy(lam, t_end)

    def _signal_numpy(self, lam: np.ndarray, t_end: float):
        """The signal path in numpy passes over all pixels (the definition the compiled
        kernels follow): (times [s], flat pixel indices, polarities), unsorted."""
        p = self.preset.pixel
        t_a, span = self.t, t_end - self.t
        f32 = np.float32
        alpha = -np.expm1(photoreceptor_bandwidth(lam, p) * f32(-2.0 * np.pi * span))
        log_lam = np.log(lam)
        dlevel = log_lam.copy()
        dlevel -= self._level
        dlevel *= alpha
        slope = dlevel * f32(1.0 / span)
        # Noise: hazards of the new photocurrent, by time rescaling of unit-exponential budgets.
        # Hazards are off during the refractory period; only recently fired pixels need that.
        r_on, r_off = self._rates(lam, log_lam)
        slope += self._leak * self._theta_on  # d(diff)/dt, constant within the frame
        self._budget_on -= r_on * f32(span)
        self._budget_off -= r_off * f32(span)
        recent = np.flatnonzero(self._t_last > t_a - p.refractory)
        start = np.full(len(recent), t_a)
        if recent.size:
            start = np.minimum(self._t_last[recent] + p.refractory, t_end)
            blind = (start - t_a).astype(f32)
            self._budget_on[recent] += r_on[recent] * blind
            self._budget_off[recent] += r_off[recent] * blind
        fire_on = self._budget_on <= 0
        spent_off = self._budget_off <= 0
        noisy = np.flatnonzero(fire_on | spent_off)
        both = noisy[fire_on[noisy] & spent_off[noisy]]
        if both.size:  # both spent in this step: the earlier fires, the other waits a step
            with np.errstate(divide="ignore", invalid="ignore"):
                t_on = t_end + self._budget_on[both] / r_on[both].astype(np.float64)
                t_off = t_end + self._budget_off[both] / r_off[both].astype(np.float64)
            fire_on[both[t_on > t_off]] = False
            spent_off[both[t_on <= t_off]] = False
        pol = fire_on[noisy]
        starts = np.full(noisy.size, t_a)
        if recent.size and noisy.size:
            where = np.searchsorted(recent, noisy)
            hit = (where < recent.size) & (recent[np.minimum(where, recent.size - 1)] == noisy)
            starts[hit] = start[where[hit]]
        with np.errstate(divide="ignore", invalid="ignore"):
            rate = np.where(pol, r_on[noisy], r_off[noisy]).astype(np.float64)
            budget = np.where(pol, self._budget_on[noisy], self._budget_off[noisy])
            t_noise = np.clip(t_end + budget / rate, starts, t_end)
        # A fresh budget for the spent ones, less the hazard already past the budget's end in
        # this step (time rescaling from the noise event on, not from the step's end, which
        # dropped the hazard between the event and the step's end: more noise lost the longer
        # the step).
        self._budget_on[fire_on] += self.rng.standard_exponential(int(fire_on.sum()), dtype=f32)
        self._budget_off[spent_off] += self.rng.standard_exponential(
            int(spent_off.sum()), dtype=f32
        )
        # Threshold crossings of the linear diff; pixels with a noise event are split there.
        diff_start = self._diff
        diff_end = slope * f32(span)
        diff_end += diff_start
        # A pixel can cross only if diff ends beyond a threshold or starts there (pending).
        cand = np.abs(diff_end) >= self._theta_min
        cand |= np.abs(diff_start) >= self._theta_min
        cand[noisy] = False
        pix = np.flatnonzero(cand)
        t1, i1, p1, d1 = self._crossings(pix, diff_start[pix], slope[pix], t_a, t_end)
        diff_end[pix] = d1
        parts = [(t1, i1, p1)]
        if noisy.size:
            t2, i2, p2, d2 = self._noise_split(
                noisy, diff_start[noisy], slope[noisy], t_noise, pol, t_a, t_end
            )
            diff_end[noisy] = d2
            parts.append((t2, i2, p2))
        self._diff = diff_end
        self._level += dlevel
        self.t = t_end
        t = np.concatenate([q[0] for q in parts])
        idx = np.concatenate([q[1] for q in parts])
        on = np.concatenate([q[2] for q in parts])
        return t, idx, on

    def _noise_split(self, pix, d0, s, t_noise, pol, t_a, t_end):
        """Crossings before a noise event, the noise event (resetting diff), crossings after."""
        tb, ib, pb, d_mid = self._crossings(pix, d0, s, t_a, t_noise)
        # The noise event fires unless a crossing event's refractory period still holds it.
        ok = t_noise >= self._t_last[pix] + self.preset.pixel.refractory
        self._t_last[pix[ok]] = t_noise[ok]
        d_mid = np.where(ok, np.float32(0.0), d_mid).astype(np.float32)
        ta, ia, pa, d_end = self._crossings(pix, d_mid, s, t_noise, t_end)
        return (
            np.concatenate([tb, t_noise[ok], ta]),
            np.concatenate([ib, pix[ok], ia]),
            np.concatenate([pb, pol[ok], pa]),
            d_end,
        )

    def _crossings(self, pix, d0, s, t_s, t_e):
        """Threshold crossings of ``d0 + s * (t - t_s)`` for pixels ``pix`` in [t_s, t_e].

        ``d0`` and ``s`` are aligned with ``pix``; ``t_s``/``t_e`` are scalars or aligned
        arrays. Updates the pixels' last-event times and returns
        ``(times, pixel indices, polarities, diff at t_e)``.
        """
        if pix.size == 0:
            return np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool), d0
        R = self.preset.pixel.refractory
        t_s = np.broadcast_to(np.asarray(t_s, dtype=np.float64), pix.shape)
        t_e = np.broadcast_to(np.asarray(t_e, dtype=np.float64), pix.shape)
        d0 = d0.astype(np.float64)
        s = s.astype(np.float64)
        d1 = d0 + s * (t_e - t_s)
        th_on = self._theta_on[pix].astype(np.float64)
        th_off = self._theta_off[pix].astype(np.float64)
        up = d1 >= 0
        th = np.where(up, th_on, th_off)
        # Threshold levels passed: k * theta (k >= 1) in the direction of motion.
        reach = np.where(up, np.maximum(d0, d1), -np.minimum(d0, d1))
        k = np.maximum(np.floor(reach / th), 0).astype(np.int64)
        seg = np.repeat(np.arange(pix.size), k)
        if seg.size == 0:
            return np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool), d1
        j = np.arange(seg.size) - np.repeat(np.cumsum(k) - k, k) + 1  # 1..k within segment
        level = np.where(up[seg], 1.0, -1.0) * j * th[seg]
        d0s, ss = d0[seg], s[seg]
        pending = np.where(up[seg], d0s >= level, d0s <= level)
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(pending | (ss == 0), 0.0, (level - d0s) / ss)
        t_cross = t_s[seg] + np.clip(frac, 0.0, None)
        # Refractory: t_j = max(t_cross_j, t_{j-1} + R), t_0 = the last event, level by level
        # over the segments that have a level j (segments by descending k: a prefix).
        t_ev = np.empty_like(t_cross)
        first = np.cumsum(k) - k
        prev = self._t_last[pix].copy()
        order = np.argsort(-k, kind="stable")
        neg_k = -k[order]
        for lv in range(1, int(k.max()) + 1):
            act = order[: np.searchsorted(neg_k, -lv, side="right")]
            pos = first[act] + (lv - 1)
            prev[act] = np.maximum(t_cross[pos], prev[act] + R)
            t_ev[pos] = prev[act]
        keep = t_ev <= t_e[seg]
        n_kept = np.bincount(seg[keep], minlength=pix.size)
        d_end = d1 - np.where(up, 1.0, -1.0) * n_kept * th
        last = np.full(pix.size, -np.inf)
        np.maximum.at(last, seg[keep], t_ev[keep])
        has = n_kept > 0
        self._t_last[pix[has]] = last[has]
        return t_ev[keep], pix[seg[keep]], up[seg[keep]], d_end

    # ------------------------------------------------------------------------------ output
    def _to_events(self, t: np.ndarray, index: np.ndarray, on: np.ndarray) -> np.ndarray:
        """Events sorted by time (stable: same-microsecond events in the signal path's order;
        the compiled path sorts by counting, in the same order)."""
        if self._fast is not None:
            from evgrasp.perception.events.signal_kernel import sorted_events

            return sorted_events(t, index, on, self.shape[1], EVENT_DTYPE)
        t_us = np.floor(t * 1e6).astype(np.int64)
        order = np.argsort(t_us, kind="stable")
        ev = np.empty(len(t), dtype=EVENT_DTYPE)
        ev["t"] = t_us[order]
        ev["y"], ev["x"] = np.divmod(index[order], self.shape[1])
        ev["p"] = on[order]
        return ev


def _check_duration(duration: float) -> float:
    if not isinstance(duration, int | float) or not math.isfinite(duration) or duration <= 0:
        raise EventError(f"duration must be a positive number of seconds, got {duration!r}")
    return float(duration)


def _add_counts(counts: np.ndarray, ev: np.ndarray, width: int) -> None:
    idx = ev["y"].astype(np.int64) * width + ev["x"]
    on = ev["p"] == 1
    counts[0] += np.bincount(idx[on], minlength=counts.shape[1])
    counts[1] += np.bincount(idx[~on], minlength=counts.shape[1])
