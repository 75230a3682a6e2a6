"""The event-pixel model, and the reference simulation that defines it.

One pixel, following the DVS / Prophesee pixel (Lichtsteiner et al. 2008; Posch et al. 2011):

* **Photocurrent** ``lam`` in [e-/s]: photo-electrons plus dark current ``I_d``. The dark
  current keeps the log defined in the dark and sets the noise floor there.
* **Photoreceptor.** The pixel follows ``log(lam)`` through a first-order low-pass whose
  bandwidth rises with photocurrent, ``f_pr = f_pr_max * lam / (lam + lam_pr)``: dim pixels are
  slow (motion blur in the dark). ``L`` is the filtered log level.
* **Change detector.** The pixel memorises a level ``m``; it fires ON when ``L - m >= theta_on``
  and OFF when ``L - m <= -theta_off``, then moves ``m`` by one threshold. Thresholds differ
  from pixel to pixel (mismatch, fixed per sensor instance). After any event the pixel is blind
  for the refractory period.
* **Leak.** Junction leakage drifts ``m`` down at ``leak * theta_on`` per second, so a pixel in a
  static scene fires ON "leak events" every ``1/leak`` seconds. The leak has two parts (Nozaki &
  Delbruck, IEEE TED 2017: dark junction leakage plus a parasitic photocurrent in the reset
  switch): ``leak = leak_dark + leak_photo * lam``. The dark part varies a lot from pixel to
  pixel (log-normal, large sigma: only about a third of a Gen3 sensor's pixels fire within
  20 s in dim light), the photo part little (nearly all fire within 20 s at 3000 lux).
* **Shot noise (photon discreteness).** Within one noise time constant ``tau = 1/(2 pi f_n)``
  the pixel collects ``N = lam * tau`` electrons, Poisson distributed, so its log level jitters
  by about ``1/sqrt(N)`` per ``tau``: a random walk in the log domain with variance rate
  ``D = 1 / (N tau) = (2 pi f_n)^2 / lam`` [1/s]. A driftless random walk started at the
  memorised level leaves the band (-theta_off, theta_on) after on average
  ``theta_on * theta_off / D`` seconds, through the ON side with probability
  ``theta_off / (theta_on + theta_off)``. Hence the noise hazards

      r_on  = g * D / (theta_on  * (theta_on + theta_off))
      r_off = g * D / (theta_off * (theta_on + theta_off))

  with a per-pixel gain ``g`` (log-normal). Darker pixels (smaller ``lam``) fire more, both
  polarities; this is the thesis's static sensitivity ``S_s ~ (1/theta) ln(1 + dN/N) / dt``
  carried to second order. ``f_n`` is the noise bandwidth of the front end: it rises with
  photocurrent and saturates (``f_n = f_n_max * lam / (lam^k + lam_n^k)^(1/k)``), which gives a
  noise peak near ``lam_n`` (set by the dark current and the front-end bias) and a monotone
  fall above it. A noise event resets the memorised level to the present level (``m = L``).
  In bright light the fall is steeper than ``1/lam`` on Gen3 sensors (OFF noise ~0.0004 Hz at
  161 lux, a third of the pixels silent for 20 s): ``D`` carries an extra factor
  ``(lam_n / lam)^(beta - 1)`` (``beta = noise_exponent``, 1 for pure shot noise).
* **Drift against OFF.** The leak pushes the walk toward the ON threshold at ``mu = leak *
  theta_on`` [1/s]. An OFF exit must climb against it: the gambler's-ruin probability of a
  drifted walk (scale function ``exp(-2 mu x / D)``) divides the driftless one by
  ``S = expm1(a theta_on) / expm1(a (theta_on + theta_off)) * (theta_on + theta_off) /
  theta_on`` with ``a = 2 mu / (g D)``; ``r_off`` is multiplied by ``S``. In dim light ``S ~ 1``;
  in bright light ``D`` is small and OFF events all but vanish (as measured on Gen3 sensors:
  ~0.0004 Hz at 161 lux). The ON side keeps the driftless hazard (the leak events take the
  rest).
* **Hot pixels**: a small fraction with a large extra ON hazard (ON only, as measured), the
  same pixels at every illuminance (fixed per sensor instance, or listed in the preset).
* **Populations** (fixed per sensor instance, drawn after everything else so that a preset
  without them keeps its sensors): a fast-leak tail (an extra, light-independent dark leak on
  a fraction of the pixels: ON only, nearly periodic), pixels without the light-driven leak
  (silent in bright light) and dead pixels, as a real Gen3 sensor's per-pixel statistics show.

:func:`simulate_reference` steps this model in small time steps and defines its meaning; the
fast paths (:mod:`evgrasp.perception.events.static` and the signal path of the emulator) sample
the same processes directly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from evgrasp.perception.events.errors import EventError
from evgrasp.perception.events.types import EVENT_DTYPE


@dataclass(frozen=True)
class PixelParams:
    """Parameters of the pixel model. Rates in [Hz], currents in [e-/s], times in [s].

    Attributes:
        theta_on: Mean ON contrast threshold (log units).
        theta_off: Mean OFF contrast threshold (log units).
        theta_mismatch: Relative per-pixel threshold spread (std / mean).
        dark_current: Dark current in [e-/s].
        noise_bandwidth_max: Saturated noise bandwidth ``f_n_max`` in [Hz].
        noise_corner: Photocurrent ``lam_n`` at which ``f_n`` saturates, in [e-/s].
        bandwidth_order: Sharpness ``k`` of the saturation (1 = first order).
        noise_exponent: ``beta``: ``D`` falls as ``lam^-beta`` in bright light (1 = shot noise).
        noise_gain_sigma: Log-normal sigma of the per-pixel noise gain ``g``.
        photoreceptor_bandwidth_max: ``f_pr_max`` in [Hz] (signal path).
        photoreceptor_corner: ``lam_pr`` in [e-/s].
        refractory: Refractory period in [s].
        leak_rate: Mean over pixels of the dark leak-event rate ``leak_dark`` in [Hz] (the
            measured quantity, events per pixel per second; the median is
            ``leak_rate * exp(-leak_sigma^2 / 2)``).
        leak_sigma: Log-normal sigma of the dark leak across pixels.
        leak_max: Dark leak rates are drawn below this [Hz] (truncated log-normal): a fitted
            camera lists its pixels above it as hot pixels instead (``inf``: no limit).
        leak_photo: Mean photo-induced leak in [Hz per e-/s] (``leak_photo * lam`` Hz).
        leak_photo_sigma: Log-normal sigma of the photo-induced leak across pixels.
        hot_fraction: Fraction of hot pixels.
        hot_rate: Median extra ON event rate of a hot pixel in [Hz].
        hot_sigma: Log-normal sigma of the hot-pixel rates.
        tail_fraction: Fraction of the fast-leak tail population: pixels with an extra,
            light-independent dark leak (ON only, nearly periodic, as measured on Gen3
            sensors: ~3 % of the pixels at 0.5-5 Hz). 0: none.
        tail_rate: Median extra leak of a tail pixel in [Hz].
        tail_sigma: Log-normal sigma of the tail pixels' extra leak.
        photo_silent_fraction: Fraction of the pixels without the light-driven leak (no tail
            pixel is one): they stay silent in bright light (as measured on Gen3 sensors:
            ~5 % of the pixels fire no event in 40 s at 3000 lux). 0: none.
        dead_fraction: Fraction of dead pixels (no event at any light: no tail or
            photo-silent pixel is one). 0: none.
    """

    theta_on: float = 0.20
    theta_off: float = 0.27
    theta_mismatch: float = 0.05
    dark_current: float = 2000.0
    noise_bandwidth_max: float = 17.0
    noise_corner: float = 2000.0
    bandwidth_order: float = 1.0
    noise_exponent: float = 1.0
    noise_gain_sigma: float = 0.5
    photoreceptor_bandwidth_max: float = 3000.0
    photoreceptor_corner: float = 2.0e6
    refractory: float = 1.0e-3
    leak_rate: float = 0.1
    leak_sigma: float = 0.5
    leak_max: float = math.inf
    leak_photo: float = 0.0
    leak_photo_sigma: float = 0.3
    hot_fraction: float = 1.0e-4
    hot_rate: float = 50.0
    hot_sigma: float = 0.5
    tail_fraction: float = 0.0
    tail_rate: float = 1.0
    tail_sigma: float = 0.5
    photo_silent_fraction: float = 0.0
    dead_fraction: float = 0.0

    def validate(self) -> None:
        """Raise :class:`EventError` naming the first invalid parameter."""
        positive = [
            "theta_on",
            "theta_off",
            "noise_bandwidth_max",
            "noise_corner",
            "bandwidth_order",
            "noise_exponent",
            "photoreceptor_bandwidth_max",
            "photoreceptor_corner",
        ]
        for name in positive:
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise EventError(f"pixel parameter {name}={value} must be positive")
        non_negative = [
            "theta_mismatch",
            "dark_current",
            "noise_gain_sigma",
            "refractory",
            "leak_rate",
            "leak_sigma",
            "leak_photo",
            "leak_photo_sigma",
            "hot_fraction",
            "hot_rate",
            "hot_sigma",
            "tail_fraction",
            "tail_rate",
            "tail_sigma",
            "photo_silent_fraction",
            "dead_fraction",
        ]
        if not self.leak_max > 0:
            raise EventError(f"pixel parameter leak_max={self.leak_max} must be positive")
        for name in non_negative:
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise EventError(f"pixel parameter {name}={value} must be >= 0")
        for name in ("hot_fraction", "tail_fraction"):
            if getattr(self, name) > 1:
                raise EventError(f"pixel parameter {name}={getattr(self, name)} must be <= 1")
        if self.tail_fraction + self.photo_silent_fraction + self.dead_fraction > 1:
            raise EventError(
                "pixel parameters tail_fraction + photo_silent_fraction + dead_fraction must "
                "be <= 1"
            )


def noise_bandwidth(lam: np.ndarray, p: PixelParams) -> np.ndarray:
    """Front-end noise bandwidth ``f_n`` in [Hz] for photocurrent ``lam`` in [e-/s]."""
    k = p.bandwidth_order
    lam = _as_float(lam)
    if k == 1.0:
        return p.noise_bandwidth_max * lam / (lam + lam.dtype.type(p.noise_corner))
    return p.noise_bandwidth_max * lam / (lam**k + p.noise_corner**k) ** (1.0 / k)


def log_diffusion(lam: np.ndarray, p: PixelParams) -> np.ndarray:
    """Variance rate ``D = (2 pi f_n)^2 / lam * (lam_n / lam)^(beta - 1)`` of the log level,
    in [1/s]."""
    lam = np.maximum(_as_float(lam), 1e-9)
    d = (2.0 * np.pi * noise_bandwidth(lam, p)) ** 2 / lam
    if p.noise_exponent != 1.0:
        d = d * (lam.dtype.type(p.noise_corner) / lam) ** lam.dtype.type(p.noise_exponent - 1.0)
    return d


def photoreceptor_bandwidth(lam: np.ndarray, p: PixelParams) -> np.ndarray:
    """Photoreceptor (signal) bandwidth ``f_pr`` in [Hz]."""
    lam = _as_float(lam)
    return p.photoreceptor_bandwidth_max * lam / (lam + lam.dtype.type(p.photoreceptor_corner))


def _as_float(x) -> np.ndarray:
    """float32/float64 arrays pass through (the emulator computes in float32), else float64."""
    a = np.asarray(x)
    return a if a.dtype in (np.float32, np.float64) else a.astype(np.float64)


@dataclass
class SensorInstance:
    """Per-pixel parameters fixed for one physical sensor (mismatch). Arrays of shape (H, W).

    Attributes:
        theta_on: ON thresholds (log units).
        theta_off: OFF thresholds (log units).
        gain: Shot-noise gain ``g`` (unitless).
        leak_dark: Dark leak-event rate in [Hz].
        leak_photo: Photo-induced leak in [Hz per e-/s].
        hot: Extra ON hazard of hot pixels in [Hz] (0 elsewhere).
    """

    theta_on: np.ndarray
    theta_off: np.ndarray
    gain: np.ndarray
    leak_dark: np.ndarray
    leak_photo: np.ndarray
    hot: np.ndarray

    @classmethod
    def sample(
        cls,
        shape: tuple[int, int],
        p: PixelParams,
        rng: np.random.Generator,
        hot_pixels: tuple[tuple[int, int, float], ...] | None = None,
    ) -> SensorInstance:
        """Draw a sensor's mismatch from ``rng`` (same seed, same sensor).

        ``hot_pixels``: an explicit hot-pixel list ``(x, y, rate [Hz])`` (a fitted camera's)
        replaces the random draw.
        """
        p.validate()
        z_on, z_off, z_gain, z_leak = (rng.standard_normal(shape) for _ in range(4))
        hot = np.zeros(shape)
        is_hot = rng.random(shape) < p.hot_fraction
        hot[is_hot] = p.hot_rate * np.exp(p.hot_sigma * rng.standard_normal(int(is_hot.sum())))
        # Drawn last, so that a preset without photo leak keeps the sensors it always had.
        z_photo = rng.standard_normal(shape)
        s = cls.from_normals(p, z_on, z_off, z_gain, z_leak, z_photo, hot)
        leak = s.leak_dark
        if math.isfinite(p.leak_max):
            # Truncated log-normal: redraw the few leaks above the limit (same rng: same sensor).
            for _ in range(64):
                above = leak > p.leak_max
                if not above.any():
                    break
                leak[above] = lognormal_mean(p.leak_rate, p.leak_sigma,
                                             rng.standard_normal(int(above.sum())))  # fmt: skip
            np.minimum(leak, p.leak_max, out=leak)
        if p.tail_fraction > 0 or p.photo_silent_fraction > 0 or p.dead_fraction > 0:
            # Drawn after everything else: a preset without these keeps its sensors.
            u = rng.random(shape)
            is_tail = u < p.tail_fraction
            leak[is_tail] += tail_leak(p, rng.standard_normal(int(is_tail.sum())), rng)
            edge = p.tail_fraction + p.photo_silent_fraction
            s.leak_photo[(u >= p.tail_fraction) & (u < edge)] = 0.0
            dead = (u >= edge) & (u < edge + p.dead_fraction)
            # A dead pixel: thresholds out of reach, no noise, no leak.
            s.theta_on[dead] = s.theta_off[dead] = 1e3
            s.gain[dead] = 1e-30
            leak[dead] = s.leak_photo[dead] = 0.0
        if hot_pixels is not None:
            s.hot = np.zeros(shape)
            for x, y, rate in hot_pixels:
                if not (0 <= int(y) < shape[0] and 0 <= int(x) < shape[1]):
                    raise EventError(
                        f"hot pixel ({x}, {y}) is outside the {shape[1]}x{shape[0]} sensor"
                    )
                s.hot[int(y), int(x)] = float(rate)
        return s

    @classmethod
    def from_normals(cls, p: PixelParams, z_on: np.ndarray, z_off: np.ndarray,
                     z_gain: np.ndarray, z_leak: np.ndarray, z_photo: np.ndarray,
                     hot: np.ndarray) -> SensorInstance:  # fmt: skip
        """The mismatch law applied to given standard normals (one array per parameter, of
        the sensor's shape; ``hot`` as the attribute): :meth:`sample` draws them at random,
        the sensor fit uses fixed stratified ones. The leak is not truncated here."""
        floor = 0.25  # thresholds never fall below a quarter of nominal
        return cls(
            p.theta_on * np.maximum(1 + p.theta_mismatch * z_on, floor),
            p.theta_off * np.maximum(1 + p.theta_mismatch * z_off, floor),
            np.exp(p.noise_gain_sigma * z_gain),
            lognormal_mean(p.leak_rate, p.leak_sigma, z_leak),
            lognormal_mean(p.leak_photo, p.leak_photo_sigma, z_photo),
            hot,
        )

    @property
    def shape(self) -> tuple[int, int]:
        return self.theta_on.shape

    def leak_at(self, lam: np.ndarray) -> np.ndarray:
        """Leak-event rate in [Hz] at photocurrent ``lam`` [e-/s]. Shape as ``lam``."""
        return self.leak_dark + self.leak_photo * lam


def tail_leak(p: PixelParams, z: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
    """Extra leak [Hz] of tail pixels from standard normals ``z`` (median ``tail_rate``,
    log-sigma ``tail_sigma``), below ``leak_max`` (redrawn from ``rng`` above it; clipped when
    ``rng`` is None)."""
    v = p.tail_rate * np.exp(p.tail_sigma * np.asarray(z, dtype=np.float64))
    if math.isfinite(p.leak_max):
        for _ in range(64 if rng is not None else 0):
            above = v > p.leak_max
            if not above.any():
                break
            v[above] = p.tail_rate * np.exp(p.tail_sigma * rng.standard_normal(int(above.sum())))
        np.minimum(v, p.leak_max, out=v)
    return v


def lognormal_mean(mean: float, sigma: float, z: np.ndarray) -> np.ndarray:
    """Log-normal values of the given ``mean`` and log-sigma from standard normals ``z``."""
    return mean * np.exp(sigma * z - 0.5 * sigma * sigma)


def drift_suppression(a: np.ndarray, theta_on: np.ndarray, theta_off: np.ndarray) -> np.ndarray:
    """Factor ``S`` in (0, 1] on the OFF hazard of a walk drifting toward ON (see the module).

    Args:
        a: ``2 mu / (g D)`` in [1/log unit]: drift over variance rate, >= 0.
        theta_on: ON thresholds (log units).
        theta_off: OFF thresholds (log units).
    """
    a = np.maximum(np.asarray(a, dtype=np.float64), 1e-12)
    band = theta_on + theta_off
    x_on, x_band = a * theta_on, a * band
    big = x_band > 30.0  # expm1 ratio -> exp(x_on - x_band)
    with np.errstate(over="ignore"):
        ratio = np.where(
            big,
            np.exp(np.minimum(x_on - x_band, 0.0)),
            np.expm1(x_on) / np.expm1(np.minimum(x_band, 30.0)),
        )
    return np.minimum(ratio * band / theta_on, 1.0)


def noise_rates(
    lam: np.ndarray, sensor: SensorInstance, p: PixelParams
) -> tuple[np.ndarray, np.ndarray]:
    """Shot-noise (plus hot-pixel) hazards ``(r_on, r_off)`` in [Hz]. Shapes as ``lam``."""
    d = sensor.gain * log_diffusion(lam, p)
    band = sensor.theta_on + sensor.theta_off
    r_on = d / (sensor.theta_on * band) + sensor.hot
    with np.errstate(divide="ignore"):
        a = 2.0 * sensor.leak_at(lam) * sensor.theta_on / d
    r_off = d / (sensor.theta_off * band) * drift_suppression(a, sensor.theta_on, sensor.theta_off)
    return r_on, r_off


def expected_static_rates(
    lam: np.ndarray, sensor: SensorInstance, p: PixelParams
) -> tuple[np.ndarray, np.ndarray]:
    """Mean ON and OFF event rates [Hz] of pixels in a static scene (renewal theory).

    An inter-event interval is ``min(R + Exp(r), max(1/leak, R))``; its mean is
    ``R + (1 - exp(-r c)) / r`` with ``c = max(1/leak - R, 0)``; the interval ends in a leak
    event (ON) with probability ``exp(-r c)``.
    """
    r_on, r_off = noise_rates(lam, sensor, p)
    r = r_on + r_off
    leak = sensor.leak_at(lam)
    with np.errstate(divide="ignore", invalid="ignore"):
        cap = np.where(leak > 0, np.maximum(1.0 / leak - p.refractory, 0.0), np.inf)
        p_leak = np.exp(-r * cap)
        mean_wait = np.where(r > 0, (1 - p_leak) / r, cap)
    mean_interval = p.refractory + mean_wait
    total = 1.0 / mean_interval
    frac_on = p_leak + (1 - p_leak) * np.where(r > 0, r_on / np.maximum(r, 1e-300), 0.0)
    return total * frac_on, total * (1 - frac_on)


def static_event_split(
    lam: np.ndarray, sensor: SensorInstance, p: PixelParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean rates [Hz] of a static pixel's noise ON, noise OFF and leak events (the renewal
    split of :func:`expected_static_rates`: an interval ends in noise of either polarity, in
    the ratio of the hazards, or in a leak event). Shapes as ``lam``."""
    r_on, r_off = noise_rates(lam, sensor, p)
    e_on, e_off = expected_static_rates(lam, sensor, p)
    r = r_on + r_off
    with np.errstate(divide="ignore", invalid="ignore"):
        noise_total = np.where(r_off > 0, e_off * r / r_off, 0.0)
        noise_on = np.where(r > 0, noise_total * r_on / r, 0.0)
    return noise_on, e_off, np.maximum(e_on - noise_on, 0.0)


def simulate_reference(
    lam_at: Callable[[float], np.ndarray],
    t0: float,
    t1: float,
    dt: float,
    sensor: SensorInstance,
    p: PixelParams,
    rng: np.random.Generator,
    level: np.ndarray | None = None,
) -> np.ndarray:
    """Step the pixel model from ``t0`` to ``t1`` [s] in steps of ``dt`` [s] (the definition).

    Args:
        lam_at: Photocurrent image [e-/s] at time t, shape (H, W).
        t0: Start time in [s]; the memorised level starts equal to the present level.
        t1: End time in [s].
        dt: Step in [s]; must not exceed the refractory period (one event per step at most).
        sensor: Per-pixel mismatch.
        p: Pixel parameters.
        rng: Source of every random draw.
        level: Initial filtered log level ``L`` (defaults to ``log(lam_at(t0))``).

    Returns:
        Events sorted by time, dtype :data:`EVENT_DTYPE`.
    """
    if dt <= 0 or (p.refractory > 0 and dt > p.refractory):
        raise EventError(f"dt={dt} must be in (0, refractory={p.refractory}]")
    h, w = sensor.shape
    L = np.log(lam_at(t0)).astype(np.float64) if level is None else level.astype(np.float64)
    mem = L.copy()
    t_last = np.full((h, w), -np.inf)
    out_t, out_x, out_y, out_p = [], [], [], []
    n_steps = math.ceil((t1 - t0) / dt - 1e-9)
    for k in range(n_steps):
        t_prev, t = t0 + k * dt, min(t0 + (k + 1) * dt, t1)
        step = t - t_prev
        lam = lam_at(t)
        # Photoreceptor low-pass toward log(lam), exact for a constant input over the step.
        alpha = 1.0 - np.exp(-2.0 * np.pi * photoreceptor_bandwidth(lam, p) * step)
        L += alpha * (np.log(lam) - L)
        mem -= sensor.leak_at(lam) * sensor.theta_on * step
        ready = (t - t_last) >= p.refractory
        diff = L - mem
        on_sig = ready & (diff >= sensor.theta_on)
        off_sig = ready & (diff <= -sensor.theta_off) & ~on_sig
        r_on, r_off = noise_rates(lam, sensor, p)
        p_on = 1.0 - np.exp(-r_on * step)
        p_off = 1.0 - np.exp(-r_off * step)
        u = rng.random((h, w))
        free = ready & ~on_sig & ~off_sig
        n_on = free & (u < p_on)
        n_off = free & ~n_on & (u < p_on + p_off)
        mem[on_sig] += sensor.theta_on[on_sig]
        mem[off_sig] -= sensor.theta_off[off_sig]
        noise = n_on | n_off
        mem[noise] = L[noise]
        fired = on_sig | off_sig | noise
        if not fired.any():
            continue
        ys, xs = np.nonzero(fired)
        # Noise events fall uniformly inside the step; threshold crossings at its end.
        times = np.where(noise[ys, xs], t_prev + rng.random(len(ys)) * step, t)
        t_last[ys, xs] = times
        out_t.append(times)
        out_x.append(xs)
        out_y.append(ys)
        out_p.append((on_sig | n_on)[ys, xs])
    return _pack(out_t, out_x, out_y, out_p)


def _pack(ts: list, xs: list, ys: list, ps: list) -> np.ndarray:
    if not ts:
        return np.zeros(0, dtype=EVENT_DTYPE)
    t = np.concatenate(ts)
    ev = np.empty(len(t), dtype=EVENT_DTYPE)
    ev["t"] = np.floor(t * 1e6).astype(np.int64)
    ev["x"] = np.concatenate(xs)
    ev["y"] = np.concatenate(ys)
    ev["p"] = np.concatenate(ps)
    return ev[np.argsort(ev["t"], kind="stable")]
