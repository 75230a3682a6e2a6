"""The emulator's signal path as compiled per-pixel kernels (numba, the ``fast`` extra).

:meth:`.emulator.EventEmulator._signal_numpy` defines the signal path in numpy passes over
all pixels; :class:`FastSignal` computes the same per-pixel arithmetic (the same float32 /
float64 operations in the same order) in fused loops, and keeps the per-pixel terms that
depend only on the photocurrent (log level, noise hazards, leak drift, photoreceptor step) for
the pixels whose input did not change since the last frame, so that only changed pixels pay
for the transcendental functions. The random draws (fresh noise budgets of the pixels that
fired) stay in numpy, in the same order, so the same seed gives the same events, but for
differences of rounding:

* the libraries' ``pow`` rounding (last bit of a float32);
* the drift suppression's two ``expm1`` (:func:`.pixel.drift_suppression`, float64 there, 30 ns
  each with libm here, the largest cost of a moving step) come from a vectorised float32
  ``exp`` (:func:`_exp32`), their ratio in float32, within 3.3e-6 of the float64 value;
* the bright-light factor of the noise (:func:`bright_noise_factor`, numpy's ``exp``) comes
  from :func:`_exp32` too (within 3e-7).

Either moves an event across a microsecond boundary or a threshold now and then (tests
compare the two paths: >= 99.5 % of the events identical, the statistics within 0.5 %).

The kernels run on numba's threads (``numba.set_num_threads``; :func:`kernel_threads`): each
splits the pixels into one contiguous slice per thread and joins the slices' lists in order,
so the thread count does not change the events (tested bit for bit).

Per step: the photocurrent of an 8-bit render comes from :mod:`.photocurrent_kernel` (the
numpy path's bits); :func:`_changed_kernel` lists the pixels whose photocurrent changed; numpy
takes their log (the same bits); :func:`_rates_kernel` computes their hazards and leak drift
into the caches; :func:`_pixels_kernel` runs over every pixel (photoreceptor step, noise
budgets, leak drift) and lists the pixels that can fire (threshold pending or reached, or a
noise budget spent); :func:`_events_kernel` runs over those only: threshold crossings with
the refractory period, the noise events, and writes the events.
"""

from __future__ import annotations

import contextlib
import functools
import math
import sys
import threading
from collections.abc import Iterator

import numpy as np

from evgrasp.perception.events.pixel import PixelParams


def bright_noise_factor(log_lam: np.ndarray, p: PixelParams) -> np.ndarray:
    """``(lam_n / lam)^(beta - 1)``, the bright-light factor of the log diffusion
    (:func:`.pixel.log_diffusion`), as ``exp((beta - 1) (log lam_n - log lam))`` from the log
    photocurrent (float32; numpy's SIMD exp: the numpy signal path's; the compiled one takes
    :func:`_exp32` of the same argument)."""
    f32 = np.float32
    return np.exp(f32(p.noise_exponent - 1.0) * (f32(math.log(p.noise_corner)) - log_lam))


def _pow32(x, e):  # pragma: no cover - compiled
    """``x ** e`` as numpy evaluates it for a float32 array and a Python float (square /
    sqrt / identity fast paths)."""
    if e == 2.0:
        return x * x
    if e == 0.5:
        return np.sqrt(x)
    if e == 1.0:
        return x
    return x**e


def _changed_kernel(lam, lam_c, changed, values):  # pragma: no cover - compiled
    """Indices (ascending) and photocurrents of the pixels whose input changed; returns
    their number. (Serial: a comparison per pixel is memory-bound, and two threads measured
    slower.)"""
    m = 0
    for i in range(lam.size):
        if lam[i] != lam_c[i]:
            changed[m] = i
            values[m] = lam[i]
            m += 1
    return m


def _rates_kernel(changed, m, lam, logs, th_on, th_off, gain, leak_dark, leak_photo,
                  c_on, c_off, hot, lam_c, log_c, ron_c, roff_c, lth_c, alpha_c, consts,
                  x_on, x_band, e_on, e_band, bits,
                  parts):  # fmt: skip  # pragma: no cover - compiled
    """The photocurrent's per-pixel terms of the ``m`` changed pixels, into the caches: log
    level (given: ``logs``), noise hazards as :meth:`.emulator.EventEmulator._rates` computes
    them (the bright-light factor of :func:`bright_noise_factor` by :func:`_exp32`), leak
    drift ``leak * theta_on``, photoreceptor step ``alpha``. Iterations are independent
    (``prange``).

    ``consts`` (float32): span, 1 / span, -2 pi span, f_pr_max, lam_pr, noise corner, f_n
    scale (2 pi f_n_max)^2 or f_n_max, bandwidth order k, 1 / k, beta - 1, lam_n^k, photo
    leak flag, closed form flag (k = beta = 1), log lam_n."""
    f32 = np.float32
    mult = consts[2]
    fpr_max, lam_pr, corner, fn_scale = consts[3], consts[4], consts[5], consts[6]
    k_ord, inv_k, beta_m1, corner_k = consts[7], consts[8], consts[9], consts[10]
    photo, closed, log_corner = consts[11] != 0, consts[12] != 0, consts[13]
    bright = e_on  # the bright-light factor, exp((beta - 1) (log lam_n - log lam)), first
    if not closed and beta_m1 != 0.0:
        for j in prange(parts):
            lo, hi = _bounds(m, parts, j)
            for c in range(lo, hi):
                x_on[c] = beta_m1 * (log_corner - logs[c])
            _exp32(x_on, lo, hi, bright, bits)
    for c in prange(m):
        i = changed[c]
        x = lam[i]
        leak = leak_dark[i] + leak_photo[i] * x if photo else leak_dark[i]
        if closed:
            d = x + corner
            d = d * d
            d = x / d
            d = d * fn_scale
        else:
            xm = max(x, f32(1e-9))
            if k_ord == 1.0:
                fn = fn_scale * xm / (xm + corner)
            else:
                fn = fn_scale * xm / _pow32(_pow32(xm, k_ord) + corner_k, inv_k)
            w = f32(2.0 * np.pi) * fn
            d = w * w / xm
            if beta_m1 != 0.0:
                d = d * bright[c]
        lth = leak * th_on[i]
        a = lth * f32(2.0)
        a = a / (d * gain[i])
        # drift_suppression's arguments; its exponentials in vectorised passes below.
        a = max(a, f32(1e-12))
        x_on[c] = a * th_on[i]
        x_band[c] = a * (th_on[i] + th_off[i])
        lam_c[i] = x
        log_c[i] = logs[c]
        ron_c[i] = d * c_on[i] + hot[i]
        roff_c[i] = d * c_off[i]  # times the suppression below
        lth_c[i] = lth
        alpha_c[i] = _alpha(x, fpr_max, lam_pr, mult)
    for j in prange(parts):
        lo, hi = _bounds(m, parts, j)
        _exp32(x_on, lo, hi, e_on, bits)
        _exp32(x_band, lo, hi, e_band, bits)
    for c in prange(m):
        i = changed[c]
        band = th_on[i] + th_off[i]
        xo, xb = x_on[c], x_band[c]
        if xb > f32(30.0):  # expm1 ratio = exp(x_on - x_band) to float32 precision there
            ratio = f32(math.exp(min(np.float64(xo) - np.float64(xb), 0.0)))
        else:
            ratio = _expm1_of(xo, e_on[c]) / _expm1_of(xb, e_band[c])
        roff_c[i] = roff_c[i] * min(ratio * band / th_on[i], f32(1.0))


def _exp32(x, lo, hi, out, bits):  # pragma: no cover - compiled
    """``exp(x[lo:hi])`` into ``out`` (float32, within 3e-7 relative; x clipped to
    [-87, 30]): ``2^n exp(r)``, ``r = x - n ln 2`` (Cody-Waite), ``exp(r)`` by its degree-6
    Taylor polynomial, ``2^n`` built in the exponent bits. Branch-free, so LLVM vectorises
    it: ~5x faster than libm's scalar ``exp`` (and ~10x than ``expm1``) here."""
    f32 = np.float32
    for k in range(lo, hi):
        v = min(max(x[k], f32(-87.0)), f32(30.0))
        n = np.floor(v * f32(1.4426950408889634) + f32(0.5))
        r = v - n * f32(0.693359375) + n * f32(2.12194440e-4)
        q = f32(1.0 / 720.0)
        q = f32(1.0 / 120.0) + r * q
        q = f32(1.0 / 24.0) + r * q
        q = f32(1.0 / 6.0) + r * q
        q = f32(0.5) + r * q
        q = f32(1.0) + r * q
        out[k] = f32(1.0) + r * q
        bits[k] = (np.int32(n) + np.int32(127)) << np.int32(23)
    scale = bits.view(np.float32)
    for k in range(lo, hi):
        out[k] = out[k] * scale[k]


def _expm1_of(x, e):  # pragma: no cover - compiled
    """``expm1(x)`` (float32) from ``e = exp(x)`` (:func:`_exp32`): ``e - 1`` from x = 0.1
    (relative error < 3.3e-6 there), the Taylor series below (< 1e-7: float32 rounding)."""
    f32 = np.float32
    if x >= f32(0.1):
        return e - f32(1.0)
    return x * (
        f32(1.0)
        + x * (f32(0.5) + x * (f32(1.0 / 6.0) + x * (f32(1.0 / 24.0) + x * f32(1.0 / 120.0))))
    )


def _alpha(x, fpr_max, lam_pr, mult):  # pragma: no cover - compiled
    """Photoreceptor step ``-expm1(f_pr(x) * mult)`` (float32)."""
    z = fpr_max * x / (x + lam_pr) * mult
    # expm1(z) is -1 to the last bit of a float32 below z = -17.4 (tested for numpy's and
    # libm's): no call for bright pixels.
    return np.float32(1.0) if z < -20.0 else -np.float32(math.expm1(z))


def _alpha_kernel(lam, alpha_c, fpr_max, lam_pr, mult):  # pragma: no cover - compiled
    """Every pixel's photoreceptor step (the frame interval changed)."""
    for i in prange(lam.size):
        alpha_c[i] = _alpha(lam[i], fpr_max, lam_pr, mult)


def _pixels_chunk(lo, hi, level, diff, t_last, b_on, b_off, th_min, log_c, alpha_c, ron_c,
                  roff_c, lth_c, slope, cand, noisy, t_noise, pol, fire, spent, span, inv_span,
                  t_a, t_end, refractory):  # fmt: skip  # pragma: no cover - compiled
    """Per-pixel update of pixels ``lo:hi`` from the cached terms: photoreceptor step, noise
    budgets, leak drift; lists the pixels that can fire, from slot ``lo`` of each list.
    Returns (n_cand, n_noisy, n_fire, n_spent)."""
    zero = np.float32(0.0)
    t_recent = t_a - refractory
    n_cand = n_noisy = n_fire = n_spent = lo
    for i in range(lo, hi):
        ron, roff, lth = ron_c[i], roff_c[i], lth_c[i]
        dl = np.float32(np.float64(log_c[i]) - level[i])
        dl = dl * alpha_c[i]
        sl = dl * inv_span + lth
        level[i] = level[i] + np.float64(dl)
        # Noise budgets, by time rescaling; blind for the refractory period after an event.
        b1 = b_on[i] - ron * span
        b2 = b_off[i] - roff * span
        start = t_a
        tl = t_last[i]
        if tl > t_recent:
            start = min(tl + refractory, t_end)
            blind = np.float32(start - t_a)
            b1 = b1 + ron * blind
            b2 = b2 + roff * blind
        b_on[i] = b1
        b_off[i] = b2
        d0 = diff[i]
        if b1 <= zero or b2 <= zero:
            on = b1 <= zero
            if on:
                fire[n_fire] = i
                n_fire += 1
                tn = t_end + np.float64(b1) / np.float64(ron)
            else:
                tn = t_end + np.float64(b2) / np.float64(roff)
            if b2 <= zero:
                spent[n_spent] = i
                n_spent += 1
            noisy[n_noisy] = i
            t_noise[n_noisy] = min(max(tn, start), t_end)
            pol[n_noisy] = on
            n_noisy += 1
            slope[i] = sl
            continue
        d1 = sl * span + d0
        if abs(d1) >= th_min[i] or abs(d0) >= th_min[i]:
            cand[n_cand] = i
            n_cand += 1
            slope[i] = sl
        else:
            diff[i] = d1
    return n_cand - lo, n_noisy - lo, n_fire - lo, n_spent - lo


def _bounds(n, parts, j):  # pragma: no cover - compiled
    """Slice ``j`` of ``parts`` near-equal contiguous slices of ``range(n)``."""
    return n * j // parts, n * (j + 1) // parts


def _compact(buf, lo, m, dest):  # pragma: no cover - compiled
    """Moves ``buf[lo:lo + m]`` down to ``buf[dest:dest + m]`` (``dest <= lo``)."""
    if dest != lo:
        for k in range(m):
            buf[dest + k] = buf[lo + k]


def _pixels_kernel(level, diff, t_last, b_on, b_off, th_min, log_c, alpha_c, ron_c, roff_c,
                   lth_c, slope, cand, noisy, t_noise, pol, fire, spent, span, inv_span, t_a,
                   t_end, refractory, parts):  # fmt: skip  # pragma: no cover - compiled
    """:func:`_pixels_chunk` over all pixels in ``parts`` contiguous slices (in parallel),
    the lists joined in pixel order: the serial loop's lists exactly. Returns (n_cand,
    n_noisy, n_fire, n_spent)."""
    counts = np.zeros((parts, 4), np.int64)
    n = level.size
    for j in prange(parts):
        lo, hi = _bounds(n, parts, j)
        counts[j, 0], counts[j, 1], counts[j, 2], counts[j, 3] = _pixels_chunk(
            lo, hi, level, diff, t_last, b_on, b_off, th_min, log_c, alpha_c, ron_c, roff_c,
            lth_c, slope, cand, noisy, t_noise, pol, fire, spent, span, inv_span, t_a, t_end,
            refractory,
        )  # fmt: skip
    tot = np.zeros(4, np.int64)
    for j in range(parts):
        lo = _bounds(n, parts, j)[0]
        _compact(cand, lo, counts[j, 0], tot[0])
        _compact(noisy, lo, counts[j, 1], tot[1])
        _compact(t_noise, lo, counts[j, 1], tot[1])
        _compact(pol, lo, counts[j, 1], tot[1])
        _compact(fire, lo, counts[j, 2], tot[2])
        _compact(spent, lo, counts[j, 3], tot[3])
        tot += counts[j]
    return tot[0], tot[1], tot[2], tot[3]


def _crossings(d0, s, t_s, t_e, th_on, th_off, prev, refractory, pix, off, out_t, out_i,
               out_on, n, cap):  # fmt: skip  # pragma: no cover - compiled
    """Threshold crossings of ``d0 + s (t - t_s)`` in [t_s, t_e] (float64), after a last
    event at ``prev``; writes them from slot ``n`` (while below ``cap``; an OFF event's index
    is ``pix + off``). Returns (n, diff at t_e, last event time)."""
    d1 = d0 + s * (t_e - t_s)
    up = d1 >= 0
    if up:
        th = th_on
        reach = max(d0, d1)
        sign = 1.0
    else:
        th = th_off
        reach = -min(d0, d1)
        sign = -1.0
    kf = math.floor(reach / th)
    k = int(kf) if kf > 0 else 0
    kept = 0
    for j in range(1, k + 1):
        lvl = sign * j * th
        pending = d0 >= lvl if up else d0 <= lvl
        frac = 0.0 if pending or s == 0 else (lvl - d0) / s
        tc = t_s + max(frac, 0.0)
        tev = max(tc, prev + refractory)
        if tev > t_e:
            break
        if n < cap:
            out_t[n] = tev
            out_i[n] = pix if up else pix + off
            out_on[n] = up
        n += 1
        kept += 1
        prev = tev
    return n, d1 - sign * kept * th, prev


def _events_kernel(diff, t_last, slope, th_on, th_off, cand, n_cand, noisy, t_noise, pol,
                   n_noisy, d_mid, tl_mid, t_a, t_end, refractory, off, out_t, out_i, out_on,
                   parts):  # fmt: skip  # pragma: no cover - compiled
    """Events of the listed pixels, in the numpy path's order (threshold pixels; then the
    noisy pixels' crossings before their noise event, the noise events, the crossings after).
    Commits diff / last-event times only when every event fit in the buffers; returns the
    number of events (> buffer size: nothing committed, call again with larger buffers)."""
    cap = out_t.size
    m = n_cand + n_noisy
    d_fin = np.empty(m, np.float64)
    tl_fin = np.empty(m, np.float64)
    # Threshold pixels: slice j of the list writes from slot j * per; joined in list order.
    per = cap // parts
    counts = np.zeros(parts, np.int64)
    for j in prange(parts):
        c0, c1 = _bounds(n_cand, parts, j)
        k = j * per
        for c in range(c0, c1):
            i = cand[c]
            k, d_fin[c], tl_fin[c] = _crossings(
                np.float64(diff[i]), np.float64(slope[i]), t_a, t_end, np.float64(th_on[i]),
                np.float64(th_off[i]), t_last[i], refractory, i, off, out_t, out_i, out_on, k,
                (j + 1) * per,
            )  # fmt: skip
        counts[j] = k - j * per
    if counts.max() > per:  # a slice overflowed: ask for room for the largest one everywhere
        return cap + parts * counts.max()
    n = 0
    for j in range(parts):
        _compact(out_t, j * per, counts[j], n)
        _compact(out_i, j * per, counts[j], n)
        _compact(out_on, j * per, counts[j], n)
        n += counts[j]
    for c in range(n_noisy):
        i = noisy[c]
        n, dm, tl = _crossings(
            np.float64(diff[i]), np.float64(slope[i]), t_a, t_noise[c], np.float64(th_on[i]),
            np.float64(th_off[i]), t_last[i], refractory, i, off, out_t, out_i, out_on, n, cap,
        )  # fmt: skip
        d_mid[c] = np.float32(dm)
        tl_mid[c] = tl
    for c in range(n_noisy):
        # The noise event fires unless a crossing's refractory period still holds the pixel.
        if t_noise[c] >= tl_mid[c] + refractory:
            tl_mid[c] = t_noise[c]
            d_mid[c] = np.float32(0.0)
            if n < cap:
                out_t[n] = t_noise[c]
                out_i[n] = noisy[c] if pol[c] else noisy[c] + off
                out_on[n] = pol[c]
            n += 1
    for c in range(n_noisy):
        i = noisy[c]
        n, d_fin[n_cand + c], tl_fin[n_cand + c] = _crossings(
            np.float64(d_mid[c]), np.float64(slope[i]), t_noise[c], t_end, np.float64(th_on[i]),
            np.float64(th_off[i]), tl_mid[c], refractory, i, off, out_t, out_i, out_on, n, cap,
        )  # fmt: skip
    if n <= cap:
        for c in range(m):
            i = cand[c] if c < n_cand else noisy[c - n_cand]
            diff[i] = np.float32(d_fin[c])
            t_last[i] = tl_fin[c]
    return n


def _time_order_kernel(t, t_us, perm, counts, t_min):  # pragma: no cover - compiled
    """Stable counting sort by microsecond: ``t_us = floor(t 1e6)`` and the permutation that
    orders it (ties in input order, as numpy's stable ``argsort``). ``counts``: zeros, one
    per microsecond from ``t_min`` [us], plus one."""
    n = t.size
    for k in range(n):
        counts[t_us[k] - t_min + 1] += 1
    for b in range(1, counts.size):
        counts[b] += counts[b - 1]
    for k in range(n):
        b = t_us[k] - t_min
        perm[counts[b]] = k
        counts[b] += 1


def time_order(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(``floor(t * 1e6)`` int64, its stable sort order) for event times ``t`` [s] (N,): a
    counting sort over the microseconds the events span (a step's events span its interval),
    numpy's stable ``argsort`` where the span is much longer than the events are many."""
    t_us = np.floor(t * 1e6).astype(np.int64)
    if t_us.size == 0:
        return t_us, np.zeros(0, np.int64)
    lo, hi = int(t_us.min()), int(t_us.max())
    if hi - lo > 4 * t_us.size + (1 << 16):
        return t_us, np.argsort(t_us, kind="stable")
    perm = np.empty(t_us.size, np.int64)
    _kernels()["order"](t, t_us, perm, np.zeros(hi - lo + 2, np.int64), lo)
    return t_us, perm


def _scatter_kernel(total, idx, lut, sign):  # pragma: no cover - compiled
    """``total[lut[idx[k]]] += sign`` for every k (repeats count; ``lut`` empty: identity)."""
    if lut.size:
        for k in range(idx.size):
            total[lut[idx[k]]] += sign
    else:
        for k in range(idx.size):
            total[idx[k]] += sign


def scatter_add(
    total: np.ndarray, idx: np.ndarray, sign: int, lut: np.ndarray | None = None
) -> None:
    """``total[lut[idx]] += sign`` with repeats counted, compiled (the event window's per-step
    counts: one pass over the events instead of a ``bincount`` over every bin). ``total``
    int32 / int64 (B,); ``idx`` int32 / int64; ``lut`` int64 or None (identity). Needs numba."""
    empty = np.zeros(0, np.int64)
    _kernels()["scatter"](total, idx, empty if lut is None else lut, total.dtype.type(sign))


prange = range  # numba.prange inside the compiled kernels


@functools.cache
def _kernels() -> dict:
    import numba

    jit = numba.njit(cache=True, nogil=True)
    # Threads: numba's pool (``numba.set_num_threads``; vector-env workers use one each).
    par = numba.njit(cache=True, nogil=True, parallel=True)
    # The kernels call the helpers (and prange) by their module names: bind the compiled ones.
    globals().update(_pow32=jit(_pow32), _crossings=jit(_crossings), _alpha=jit(_alpha),
                     _bounds=jit(_bounds), _compact=jit(_compact),
                     _pixels_chunk=jit(_pixels_chunk), _exp32=jit(_exp32),
                     _expm1_of=jit(_expm1_of), prange=numba.prange)  # fmt: skip
    return {"changed": jit(_changed_kernel), "rates": par(_rates_kernel),
            "alpha": par(_alpha_kernel), "pixels": par(_pixels_kernel),
            "events": par(_events_kernel), "order": jit(_time_order_kernel),
            "scatter": jit(_scatter_kernel)}  # fmt: skip


_LAUNCH = threading.Lock()
"""One parallel kernel launch at a time: numba documents its default (workqueue) thread pool
as unsafe for launches from several threads at once (emulators in several threads; numba
0.68 did not fail here without it, but other versions and layers may)."""


def _threads() -> int:
    import numba

    return numba.get_num_threads()


@contextlib.contextmanager
def kernel_threads(n: int) -> Iterator[None]:
    """At most ``n`` threads for the compiled kernels in this thread inside the block (e.g. a
    vector env's calling process, which steps its share while its workers use the other
    cores). A no-op until numba is loaded (no kernel has run yet)."""
    numba = sys.modules.get("numba")
    if numba is None:
        yield
        return
    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(n), before)))
    try:
        yield
    finally:
        numba.set_num_threads(before)


class FastSignal:
    """Buffers and per-pixel caches of the compiled signal path for ``n`` pixels.

    Args:
        n: Number of pixels.
        p: Pixel parameters of the emulator.
    """

    def __init__(self, n: int, p: PixelParams) -> None:
        f32 = np.float32
        self.p = p
        self.lam_c = np.full(n, np.nan, f32)  # NaN: no pixel cached
        self.log_c, self.alpha_c = np.zeros(n, f32), np.zeros(n, f32)
        self.ron_c, self.roff_c, self.lth_c = np.zeros(n, f32), np.zeros(n, f32), np.zeros(n, f32)
        self.mult = f32(np.nan)
        self.slope = np.zeros(n, f32)
        self.cand, self.noisy = np.zeros(n, np.int64), np.zeros(n, np.int64)
        self.fire, self.spent = np.zeros(n, np.int64), np.zeros(n, np.int64)
        self.t_noise, self.pol = np.zeros(n, np.float64), np.zeros(n, np.bool_)
        self.d_mid, self.tl_mid = np.zeros(n, f32), np.zeros(n, np.float64)
        self.changed = np.zeros(n, np.int64)
        self.held, self.alpha_h = False, np.zeros(n, f32)
        # x_on, x_band, exp(x_on), exp(x_band), exponent bits of the rates kernel.
        self._scratch = (*(np.zeros(n, f32) for _ in range(4)), np.zeros(n, np.int32))
        self.values, self.logs = np.zeros(n, f32), np.zeros(n, f32)
        self.photo = None  # the compiled photocurrent of renders (set by the emulator)
        self._grow(1 << 16)
        closed = p.bandwidth_order == 1.0 and p.noise_exponent == 1.0
        fn_scale = (2 * np.pi * p.noise_bandwidth_max) ** 2 if closed else p.noise_bandwidth_max
        self._static = (p.photoreceptor_bandwidth_max, p.photoreceptor_corner, p.noise_corner,
                        fn_scale, p.bandwidth_order, 1.0 / p.bandwidth_order,
                        p.noise_exponent - 1.0, p.noise_corner**p.bandwidth_order)  # fmt: skip
        self._closed = closed

    def _grow(self, size: int) -> None:
        self.out_t = np.empty(size, np.float64)
        self.out_i = np.empty(size, np.int64)
        self.out_on = np.empty(size, np.bool_)

    def invalidate(self) -> None:
        """Forget the cached per-pixel terms (after the emulator's state was set elsewhere)."""
        self.lam_c[:] = np.nan

    def _consts(self, em, t_end: float) -> np.ndarray:
        span = t_end - em.t
        mult = np.float32(-2.0 * np.pi * span)
        return np.array((span, 1.0 / span, mult, *self._static, em._has_photo_leak,
                         self._closed, math.log(self.p.noise_corner)), np.float32)  # fmt: skip

    def _cache(self, em, lam: np.ndarray, consts: np.ndarray, parts: int) -> None:
        """The per-pixel terms of photocurrent ``lam`` into the caches (changed pixels)."""
        k = _kernels()
        mult = consts[2]
        if mult != self.mult:  # a new frame interval: every pixel's photoreceptor step
            k["alpha"](lam, self.alpha_c, consts[3], consts[4], mult)
            self.mult = mult
        m = k["changed"](lam, self.lam_c, self.changed, self.values)
        # numpy's (SIMD) log, as the numpy path takes it: the same bits.
        logs = np.log(self.values[:m], out=self.logs[:m])
        k["rates"](
            self.changed, m, lam, logs, em._theta_on, em._theta_off, em._gain,
            em._leak_dark, em._leak_photo, em._c_on, em._c_off, em._hot_on, self.lam_c, self.log_c,
            self.ron_c, self.roff_c, self.lth_c, self.alpha_c, consts, *self._scratch, parts,
        )  # fmt: skip

    def photocurrent(self, image: np.ndarray) -> np.ndarray | None:
        """The photocurrent of an 8-bit render at the sensor size (flat float32, a reused
        buffer: valid until the next call); None for any other image (the emulator's numpy /
        OpenCV path)."""
        if self.photo is None or not self.photo.accepts(image):
            return None
        with _LAUNCH:
            return self.photo.run(image)

    def hold(self, em, lam: np.ndarray, t_end: float) -> None:
        """Hold the noise hazards and leak drift of photocurrent ``lam`` (flat float32) for the
        following steps until :meth:`release` (the sub-steps of one video frame toward ``lam``,
        ending at ``t_end``: the first one's end); each step's photoreceptor still follows its
        own photocurrent. The numpy path's equivalent: ``video._HeldRates``."""
        with _LAUNCH:
            self._cache(em, lam, self._consts(em, t_end), _threads())
        self.held = True

    def release(self) -> None:
        """End :meth:`hold`: hazards follow each step's photocurrent again."""
        self.held = False

    def run(self, em, lam: np.ndarray, t_end: float, off: int = 0):
        """One signal-path step of emulator ``em`` toward photocurrent ``lam`` (flat float32).

        Returns (times [s], pixel indices, polarities), views into reused buffers (copy
        before the next call), in the numpy path's order (unsorted). ``off``: added to the
        index of OFF events (``H * W``: flat channel-pixel indices, as counts need them)."""
        with _LAUNCH:
            return self._run(em, lam, t_end, off)

    def _run(self, em, lam: np.ndarray, t_end: float, off: int):
        k = _kernels()
        p = self.p
        t_a = em.t
        consts = self._consts(em, t_end)
        parts = _threads()
        log_src, alpha_src = self.log_c, self.alpha_c
        if self.held:  # this step's log level and photoreceptor step; the held hazards
            log_src = np.log(lam, out=self.values)
            alpha_src = self.alpha_h
            k["alpha"](lam, alpha_src, consts[3], consts[4], consts[2])
        else:
            self._cache(em, lam, consts, parts)
        n_cand, n_noisy, n_fire, n_spent = k["pixels"](
            em._level, em._diff, em._t_last, em._budget_on, em._budget_off, em._theta_min,
            log_src, alpha_src, self.ron_c, self.roff_c, self.lth_c, self.slope,
            self.cand, self.noisy, self.t_noise, self.pol, self.fire, self.spent, consts[0],
            consts[1], t_a, float(t_end), float(p.refractory), parts,
        )  # fmt: skip
        # Fresh budgets for the spent ones, drawn as the numpy path draws them (ON, then OFF).
        em._budget_on[self.fire[:n_fire]] = em.rng.standard_exponential(n_fire, dtype=np.float32)
        em._budget_off[self.spent[:n_spent]] = em.rng.standard_exponential(
            n_spent, dtype=np.float32
        )
        while True:
            n = k["events"](
                em._diff, em._t_last, self.slope, em._theta_on, em._theta_off, self.cand,
                n_cand, self.noisy, self.t_noise, self.pol, n_noisy, self.d_mid, self.tl_mid,
                t_a, float(t_end), float(p.refractory), off, self.out_t, self.out_i, self.out_on,
                parts,
            )  # fmt: skip
            if n <= self.out_t.size:
                break
            self._grow(max(n, 2 * self.out_t.size))
        em.t = float(t_end)
        return self.out_t[:n], self.out_i[:n], self.out_on[:n]
