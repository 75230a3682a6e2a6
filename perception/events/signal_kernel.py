"""The emulator's signal path as compiled per-pixel kernels (numba, the ``fast`` extra).

:meth:`.emulator.EventEmulator._signal_numpy` defines the signal path in numpy passes over
all pixels; :class:`FastSignal` computes the same per-pixel arithmetic (the same float32 /
float64 operations in the same order) in fused loops, and keeps the per-pixel terms that
depend only on the photocurrent (log level, noise hazards, leak drift, photoreceptor step) for
the pixels whose input did not change since the last frame, so that only changed pixels pay
for the transcendental functions (where most changed, every pixel does, in passes that
vectorise). The random draws (fresh noise budgets of the pixels that
fired) stay in numpy, in the same order, so the same seed gives the same events, but for
differences of rounding:

* the libraries' ``pow`` rounding (last bit of a float32);
* the drift suppression's two ``expm1`` (:func:`.pixel.drift_suppression`, float64 there, 30 ns
  each with libm here, the largest cost of a moving step) come from a vectorised float32
  ``exp`` (:func:`_exp32`), their ratio in float32, within 3.3e-6 of the float64 value
  (where it saturates, ``x_band > 30``, the ratio is ``exp(x_on - x_band)`` by :func:`_exp32`
  of the float32 difference: within 5e-6, and ``e^-87`` for a ratio below it, on a hazard
  below ``e^-17`` of the ON one);
* the bright-light factor of the noise (:func:`bright_noise_factor`, numpy's ``exp``) comes
  from :func:`_exp32` too (within 3e-7);
* the photoreceptor step ``-expm1(z)`` (numpy's ``expm1``) is ``1 - exp(z)`` by
  :func:`_exp32` below z = -0.1 and its series above (within 6e-7; :func:`_alpha`).

Either moves an event across a microsecond boundary or a threshold now and then (tests
compare the two paths: >= 99.5 % of the events identical, the statistics within 0.5 %).

The kernels run on numba's threads (``numba.set_num_threads``; :func:`kernel_threads`): each
splits the pixels into one contiguous slice per thread and joins the slices' lists in order,
so the thread count does not change the events (tested bit for bit).

Per step: the photocurrent of an 8-bit render comes from :mod:`.photocurrent_kernel` (the
numpy path's bits); :func:`_changed_kernel` lists the pixels whose photocurrent changed; numpy
takes their log (the same bits); :func:`_rates_kernel` computes their hazards and leak drift
into the caches (where most changed, every pixel's, in vectorised passes: inside
:func:`_pixels_kernel` a block at a time during a step, :func:`_rates_dense_kernel` for a
video frame's held hazards; the same bits); :func:`_pixels_kernel` runs over every pixel
(photoreceptor step, noise budgets, leak drift) and lists the pixels that can fire
(threshold pending or reached, or a noise budget spent); :func:`_events_kernel` runs over
those only: threshold crossings with the refractory period, the noise events, and writes the
events.
"""

from __future__ import annotations

import contextlib
import functools
import math
import sys
import threading
from collections.abc import Iterator

import numpy as np

from evgrasp.core.workers import brief_spin_wait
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
            ratio = _exp32_one(min(xo - xb, f32(0.0)))
        else:
            ratio = _expm1_of(xo, e_on[c]) / _expm1_of(xb, e_band[c])
        roff_c[i] = roff_c[i] * min(ratio * band / th_on[i], f32(1.0))


def _rates_dense_kernel(lam, logs, th_on, th_off, gain, leak_dark, leak_photo, c_on, c_off,
                        hot, lam_c, log_c, ron_c, roff_c, lth_c, alpha_c, consts, x_on, x_band,
                        e_on, e_band, bits, parts):  # fmt: skip  # pragma: no cover - compiled
    """:func:`_rates_kernel` for every pixel (most changed: a video's frame, a moving
    render), the same operations in the same order, so the same bits, in ``parts``
    contiguous slices of loops that each vectorise (no gather, no call in the loop); the
    saturated suppression ratios on a list of their own."""
    for j in prange(parts):
        lo, hi = _bounds(lam.size, parts, j)
        _rates_span(lo, hi, 0, 0, lam, logs, th_on, th_off, gain, leak_dark, leak_photo,
                    c_on, c_off, hot, lam_c, log_c, ron_c, roff_c, lth_c, alpha_c, consts, x_on,
                    x_band, e_on, e_band, bits)  # fmt: skip


def _rates_span(lo, hi, s0, c0, lam, logs, th_on, th_off, gain, leak_dark, leak_photo, c_on,
                c_off, hot, lam_c, log_c, ron_c, roff_c, lth_c, alpha_c, consts, x_on, x_band,
                e_on, e_band, bits):  # fmt: skip  # pragma: no cover - compiled
    """Pixels ``lo:hi`` of :func:`_rates_dense_kernel`, the scratch arrays (``x_on`` ..
    ``bits``) from their slot ``lo - s0`` and the terms (``log_c``, ``ron_c``, ``roff_c``,
    ``lth_c``, ``alpha_c``) from slot ``lo - c0`` (0: full-size arrays; ``lo``: a block's
    own, of :data:`PIXEL_BLOCK` slots); ``lam_c`` full-size. Each loop touches few arrays: LLVM
    vectorises a loop only when it can check that its arrays do not overlap, and gives up
    beyond about eight (one loop over all of them measured 3x slower). ``roff_c`` holds the
    diffusion ``D`` and ``e_on`` the bright-light factor, then the suppression, in between."""
    f32 = np.float32
    mult = consts[2]
    fpr_max, lam_pr, corner, fn_scale = consts[3], consts[4], consts[5], consts[6]
    k_ord, inv_k, beta_m1, corner_k = consts[7], consts[8], consts[9], consts[10]
    photo, closed, log_corner = consts[11] != 0, consts[12] != 0, consts[13]
    # Slices from 0 (see _exp32: a signed lo would stop vectorisation).
    lam, logs, th_on, th_off = lam[lo:hi], logs[lo:hi], th_on[lo:hi], th_off[lo:hi]
    gain, leak_dark, leak_photo = gain[lo:hi], leak_dark[lo:hi], leak_photo[lo:hi]
    c_on, c_off, hot, lam_c = c_on[lo:hi], c_off[lo:hi], hot[lo:hi], lam_c[lo:hi]
    c, d = lo - c0, hi - c0
    log_c, ron_c, roff_c, lth_c = log_c[c:d], ron_c[c:d], roff_c[c:d], lth_c[c:d]
    a, b = lo - s0, hi - s0
    alpha_c, x_on, x_band, e_on = alpha_c[c:d], x_on[a:b], x_band[a:b], e_on[a:b]
    e_band, bits = e_band[a:b], bits[a:b]
    n = hi - lo
    if closed:
        for i in range(n):
            x = lam[i]
            d = x + corner
            d = d * d
            d = x / d
            roff_c[i] = d * fn_scale
    else:
        if beta_m1 != 0.0:
            for i in range(n):
                x_on[i] = beta_m1 * (log_corner - logs[i])
            _exp32(x_on, 0, n, e_on, bits)
        else:
            e_on[:] = f32(1.0)  # d * 1 is d
        if k_ord == 1.0:
            for i in range(n):
                xm = max(lam[i], f32(1e-9))
                w = f32(2.0 * np.pi) * (fn_scale * xm / (xm + corner))
                roff_c[i] = w * w / xm * e_on[i]
        else:
            for i in range(n):
                xm = max(lam[i], f32(1e-9))
                fn = fn_scale * xm / _pow32(_pow32(xm, k_ord) + corner_k, inv_k)
                w = f32(2.0 * np.pi) * fn
                roff_c[i] = w * w / xm * e_on[i]
    if photo:
        for i in range(n):
            lth_c[i] = (leak_dark[i] + leak_photo[i] * lam[i]) * th_on[i]
    else:
        for i in range(n):
            lth_c[i] = leak_dark[i] * th_on[i]
    for i in range(n):
        a = lth_c[i] * f32(2.0)
        a = a / (roff_c[i] * gain[i])
        a = max(a, f32(1e-12))
        x_on[i] = a * th_on[i]
        x_band[i] = a * (th_on[i] + th_off[i])
    for i in range(n):
        d = roff_c[i]
        ron_c[i] = d * c_on[i] + hot[i]
        roff_c[i] = d * c_off[i]
    for i in range(n):
        lam_c[i] = lam[i]
        log_c[i] = logs[i]
    _alpha_span(lam, alpha_c, e_band, bits, fpr_max, lam_pr, mult)
    _exp32(x_on, 0, n, e_on, bits)
    _exp32(x_band, 0, n, e_band, bits)
    for i in range(n):
        xo, xb = x_on[i], x_band[i]
        # _expm1_of, as selects (a branch in the loop stops vectorisation).
        po, pb = _expm1_series(xo), _expm1_series(xb)
        mo = e_on[i] - f32(1.0) if xo >= f32(0.1) else po
        mb = e_band[i] - f32(1.0) if xb >= f32(0.1) else pb
        e_on[i] = mo / mb
    # Saturated pixels (x_band > 30: the expm1 ratio is exp(x_on - x_band) to float32
    # precision there; ~12 % of a lit scene's pixels), listed branch-free, their exp in one
    # vectorised pass (x_on's bits as the exponent scratch: it is not read again).
    m = 0
    for i in range(n):
        bits[m] = i
        m += x_band[i] > f32(30.0)
    for c in range(m):
        i = bits[c]
        e_band[c] = min(x_on[i] - x_band[i], f32(0.0))
    _exp32(e_band, 0, m, e_band, x_on.view(np.int32))
    for c in range(m):
        e_on[bits[c]] = e_band[c]
    for i in range(n):
        roff_c[i] = roff_c[i] * min(e_on[i] * (th_on[i] + th_off[i]) / th_on[i], f32(1.0))


def _alpha_span(lam, alpha, z, bits, fpr_max, lam_pr, mult):  # pragma: no cover - compiled
    """:func:`_alpha` of every ``lam`` into ``alpha`` (``z``, ``bits``: scratch), in loops
    that vectorise: ``exp`` by :func:`_exp32`, the series as a select."""
    f32 = np.float32
    n = lam.size
    for i in range(n):
        x = lam[i]
        z[i] = fpr_max * x / (x + lam_pr) * mult
    _exp32(z, 0, n, alpha, bits)
    for i in range(n):
        zi = z[i]
        series = -_expm1_series(zi)
        alpha[i] = f32(1.0) - alpha[i] if zi < f32(-0.1) else series


def _exp32(x, lo, hi, out, bits):  # pragma: no cover - compiled
    """``exp(x[lo:hi])`` into ``out`` (float32, within 3e-7 relative; x clipped to
    [-87, 30]): ``2^n exp(r)``, ``r = x - n ln 2`` (Cody-Waite), ``exp(r)`` by its degree-6
    Taylor polynomial, ``2^n`` built in the exponent bits. Branch-free, so LLVM vectorises
    it: ~5x faster than libm's scalar ``exp`` (and ~10x than ``expm1``) here."""
    f32 = np.float32
    # Loops over slices from 0: an index from a signed ``lo`` carries numba's negative-index
    # wrap-around test, which stops vectorisation (measured 6x slower).
    xs, o, b = x[lo:hi], out[lo:hi], bits[lo:hi]
    for k in range(xs.size):
        v = min(max(xs[k], f32(-87.0)), f32(30.0))
        n = np.floor(v * f32(1.4426950408889634) + f32(0.5))
        r = v - n * f32(0.693359375) + n * f32(2.12194440e-4)
        q = f32(1.0 / 720.0)
        q = f32(1.0 / 120.0) + r * q
        q = f32(1.0 / 24.0) + r * q
        q = f32(1.0 / 6.0) + r * q
        q = f32(0.5) + r * q
        q = f32(1.0) + r * q
        o[k] = f32(1.0) + r * q
        b[k] = (np.int32(n) + np.int32(127)) << np.int32(23)
    scale = b.view(np.float32)
    for k in range(xs.size):
        o[k] = o[k] * scale[k]


def _exp32_one(v):  # pragma: no cover - compiled
    """:func:`_exp32` of one float32 (the same operations, so the same bits)."""
    f32 = np.float32
    v = min(max(v, f32(-87.0)), f32(30.0))
    n = np.floor(v * f32(1.4426950408889634) + f32(0.5))
    r = v - n * f32(0.693359375) + n * f32(2.12194440e-4)
    q = f32(1.0 / 720.0)
    q = f32(1.0 / 120.0) + r * q
    q = f32(1.0 / 24.0) + r * q
    q = f32(1.0 / 6.0) + r * q
    q = f32(0.5) + r * q
    q = f32(1.0) + r * q
    return (f32(1.0) + r * q) * f32(math.ldexp(1.0, int(n)))


def _expm1_of(x, e):  # pragma: no cover - compiled
    """``expm1(x)`` (float32) from ``e = exp(x)`` (:func:`_exp32`): ``e - 1`` from x = 0.1
    (relative error < 3.3e-6 there), :func:`_expm1_series` below."""
    return e - np.float32(1.0) if x >= np.float32(0.1) else _expm1_series(x)


def _expm1_series(z):  # pragma: no cover - compiled
    """``expm1(z)`` for ``|z| <= 0.1`` (float32): its Taylor series to z^5 (truncation
    < 1.4e-9 relative, below float32 rounding). The one series of every kernel here."""
    f32 = np.float32
    return z * (f32(1.0) + z * (f32(0.5) + z * (f32(1.0 / 6.0) + z * (
        f32(1.0 / 24.0) + z * f32(1.0 / 120.0)))))  # fmt: skip


def _alpha(x, fpr_max, lam_pr, mult):  # pragma: no cover - compiled
    """Photoreceptor step ``-expm1(f_pr(x) * mult)`` (float32; ``mult`` < 0): ``1 - exp(z)``
    by :func:`_exp32_one` below z = -0.1 (no cancellation there; exactly 1 below z = -17.4,
    as numpy's), the series above: within 6e-7 of the float64 value (2M photocurrents, spans
    0.1-20 ms); :func:`_alpha_span`'s bits.
    (libm's scalar ``expm1`` per dim pixel cost ~9 ns, the photoreceptor step of a video's
    every sub-step ~2.8 ms at VGA on one thread.)"""
    f32 = np.float32
    z = fpr_max * x / (x + lam_pr) * mult
    series = -_expm1_series(z)
    return f32(1.0) - _exp32_one(z) if z < f32(-0.1) else series


def _alpha_kernel(lam, alpha_c, z, bits, fpr_max, lam_pr, mult, parts):  # pragma: no cover
    """Every pixel's photoreceptor step (the frame interval changed), in ``parts`` slices."""
    for j in prange(parts):
        lo, hi = _bounds(lam.size, parts, j)
        _alpha_span(lam[lo:hi], alpha_c[lo:hi], z[lo:hi], bits[lo:hi], fpr_max, lam_pr, mult)


PIXEL_BLOCK = 4096
"""Pixels per block of :func:`_pixels_chunk`: both passes run on a block while its arrays are
in the core's cache (~60 bytes a pixel), so the list pass and the records it writes for the
crossings kernel read cached values."""


def _pixels_chunk(lo, hi, level, diff, t_last, b_on, b_off, th_min, log_c, alpha_c, ron_c,
                  roff_c, lth_c, slope, cand, noisy, t_noise, pol, fire, spent, kind, th_on,
                  th_off, rec_c, rec_n, span, inv_span, t_a, t_end, refractory, dense, keep,
                  lam, logs, gain, leak_dark, leak_photo, c_on, c_off, hot, lam_c,
                  consts):  # fmt: skip  # pragma: no cover - compiled
    """Per-pixel update of pixels ``lo:hi`` from the cached terms: photoreceptor step, noise
    budgets, leak drift; lists the pixels that can fire, from slot ``lo`` of each list.
    Returns (n_cand, n_noisy, n_fire, n_spent). ``dense``: each block's terms are first
    computed by :func:`_rates_span` (every pixel's, from photocurrent ``lam`` and its log
    ``logs``), on scratch of the block's own, so that the update reads them while they are in
    cache (the same bits as :func:`_rates_dense_kernel` before): into the caches if ``keep``,
    else into arrays of the block's own (``lam_c`` is written either way), which spares a
    step whose next one needs every pixel's terms anyway the writes of five full arrays.

    Block by block (:data:`PIXEL_BLOCK`), two passes: the arithmetic of every pixel as selects
    (a loop that vectorises; ``kind``: 0 quiet, 1 threshold candidate, 2 noisy), then the
    lists from ``kind``, each listed pixel's diff, slope, last event time and thresholds
    (float64, exact) into its list's records ``rec_c`` / ``rec_n`` (5, N), slot for slot, so
    the crossings kernel reads them in order instead of gathering. ``slope`` is written for
    every pixel."""
    n_cand = n_noisy = n_fire = n_spent = lo
    f32 = np.float32
    nb = PIXEL_BLOCK if dense else 0
    x_on, x_band, bits = np.empty(nb, f32), np.empty(nb, f32), np.empty(nb, np.int32)
    e_on, e_band = np.empty(nb, f32), np.empty(nb, f32)
    own = dense and not keep
    if own:
        log_c, alpha_c, ron_c = np.empty(nb, f32), np.empty(nb, f32), np.empty(nb, f32)
        roff_c, lth_c = np.empty(nb, f32), np.empty(nb, f32)
    for b0 in range(lo, hi, PIXEL_BLOCK):
        b1 = min(b0 + PIXEL_BLOCK, hi)
        c0 = b0 if own else 0
        if dense:
            _rates_span(b0, b1, b0, c0, lam, logs, th_on, th_off, gain, leak_dark, leak_photo,
                        c_on, c_off, hot, lam_c, log_c, ron_c, roff_c, lth_c, alpha_c, consts,
                        x_on, x_band, e_on, e_band, bits)  # fmt: skip
        _pixels_arith(b0, b1, c0, level, diff, t_last, b_on, b_off, th_min, log_c, alpha_c,
                      ron_c, roff_c, lth_c, slope, kind, span, inv_span, t_a, t_end,
                      refractory)  # fmt: skip
        n_cand, n_noisy, n_fire, n_spent = _pixels_lists(
            b0, b1, c0, diff, t_last, b_on, b_off, ron_c, roff_c, slope, cand, noisy, t_noise,
            pol, fire, spent, kind, th_on, th_off, rec_c, rec_n, t_a, t_end, refractory, n_cand,
            n_noisy, n_fire, n_spent,
        )  # fmt: skip
    return n_cand - lo, n_noisy - lo, n_fire - lo, n_spent - lo


def _pixels_arith(lo, hi, c0, level, diff, t_last, b_on, b_off, th_min, log_c, alpha_c, ron_c,
                  roff_c, lth_c, slope, kind, span, inv_span, t_a, t_end,
                  refractory):  # fmt: skip  # pragma: no cover - compiled
    """The first pass of :func:`_pixels_chunk` over pixels ``lo:hi``; the terms (``log_c``,
    ``alpha_c``, ``ron_c``, ``roff_c``, ``lth_c``) from their slot ``lo - c0``."""
    zero = np.float32(0.0)
    t_recent = t_a - refractory
    # Slices from 0 (see _exp32: a signed lo would stop vectorisation).
    lv, df, tls, bo, bf = level[lo:hi], diff[lo:hi], t_last[lo:hi], b_on[lo:hi], b_off[lo:hi]
    c, d = lo - c0, hi - c0
    thm, lg, al, ro, rf = th_min[lo:hi], log_c[c:d], alpha_c[c:d], ron_c[c:d], roff_c[c:d]
    lt, sp, kd = lth_c[c:d], slope[lo:hi], kind[lo:hi]
    n = hi - lo
    for i in range(n):
        ron, roff = ro[i], rf[i]
        dl = np.float32(np.float64(lg[i]) - lv[i])
        dl = dl * al[i]
        sl = dl * inv_span + lt[i]
        lv[i] = lv[i] + np.float64(dl)
        # Noise budgets, by time rescaling; blind for the refractory period after an event.
        tl = tls[i]
        blind = np.float32(min(tl + refractory, t_end) - t_a) if tl > t_recent else zero
        b1 = bo[i] - ron * span
        b2 = bf[i] - roff * span
        b1 = b1 + ron * blind
        b2 = b2 + roff * blind
        bo[i] = b1
        bf[i] = b2
        d0 = df[i]
        d1 = sl * span + d0
        th = thm[i]
        k = np.int8(1) if abs(d1) >= th or abs(d0) >= th else np.int8(0)
        k = np.int8(2) if b1 <= zero or b2 <= zero else k
        kd[i] = k
        sp[i] = sl
        df[i] = d1 if k == 0 else d0


def _pixels_lists(lo, hi, c0, diff, t_last, b_on, b_off, ron_c, roff_c, slope, cand, noisy,
                  t_noise, pol, fire, spent, kind, th_on, th_off, rec_c, rec_n, t_a, t_end,
                  refractory, n_cand, n_noisy, n_fire,
                  n_spent):  # fmt: skip  # pragma: no cover - compiled
    """The list pass of :func:`_pixels_chunk` over pixels ``lo:hi``, appending to the lists
    at the given counts (``ron_c`` / ``roff_c`` from their slot ``lo - c0``); returns the new
    counts."""
    zero = np.float32(0.0)
    t_recent = t_a - refractory
    for g in range(lo, hi):
        k = kind[g]
        if k == 0:
            continue
        if k == 1:
            cand[n_cand] = g
            rec_c[0, n_cand] = diff[g]
            rec_c[1, n_cand] = slope[g]
            rec_c[2, n_cand] = t_last[g]
            rec_c[3, n_cand] = th_on[g]
            rec_c[4, n_cand] = th_off[g]
            n_cand += 1
            continue
        b1, b2 = b_on[g], b_off[g]
        tl = t_last[g]
        start = min(tl + refractory, t_end) if tl > t_recent else t_a
        # Both budgets spent: the earlier fires, the other stays spent (it fires next step).
        t_on = t_end + np.float64(b1) / np.float64(ron_c[g - c0]) if b1 <= zero else np.inf
        t_off = t_end + np.float64(b2) / np.float64(roff_c[g - c0]) if b2 <= zero else np.inf
        on = b1 <= zero and (b2 > zero or t_on <= t_off)
        if on:
            fire[n_fire] = g
            n_fire += 1
            tn = t_on
        else:
            spent[n_spent] = g
            n_spent += 1
            tn = t_off
        noisy[n_noisy] = g
        t_noise[n_noisy] = min(max(tn, start), t_end)
        pol[n_noisy] = on
        rec_n[0, n_noisy] = diff[g]
        rec_n[1, n_noisy] = slope[g]
        rec_n[2, n_noisy] = tl
        rec_n[3, n_noisy] = th_on[g]
        rec_n[4, n_noisy] = th_off[g]
        n_noisy += 1
    return n_cand, n_noisy, n_fire, n_spent


def _bounds(n, parts, j):  # pragma: no cover - compiled
    """Slice ``j`` of ``parts`` near-equal contiguous slices of ``range(n)``."""
    return n * j // parts, n * (j + 1) // parts


def _compact(buf, lo, m, dest):  # pragma: no cover - compiled
    """Moves ``buf[lo:lo + m]`` down to ``buf[dest:dest + m]`` (``dest <= lo``)."""
    if dest != lo:
        for k in range(m):
            buf[dest + k] = buf[lo + k]


def _pixels_kernel(level, diff, t_last, b_on, b_off, th_min, log_c, alpha_c, ron_c, roff_c,
                   lth_c, slope, cand, noisy, t_noise, pol, fire, spent, kind, th_on, th_off,
                   rec_c, rec_n, span, inv_span, t_a, t_end, refractory, dense, keep, lam, logs,
                   gain, leak_dark, leak_photo, c_on, c_off, hot, lam_c,
                   consts, parts):  # fmt: skip  # pragma: no cover - compiled
    """:func:`_pixels_chunk` over all pixels in ``parts`` contiguous slices (in parallel),
    the lists joined in pixel order: the serial loop's lists exactly. Returns (n_cand,
    n_noisy, n_fire, n_spent)."""
    counts = np.zeros((parts, 4), np.int64)
    n = level.size
    for j in prange(parts):
        lo, hi = _bounds(n, parts, j)
        counts[j, 0], counts[j, 1], counts[j, 2], counts[j, 3] = _pixels_chunk(
            lo, hi, level, diff, t_last, b_on, b_off, th_min, log_c, alpha_c, ron_c, roff_c,
            lth_c, slope, cand, noisy, t_noise, pol, fire, spent, kind, th_on, th_off, rec_c,
            rec_n, span, inv_span, t_a, t_end, refractory, dense, keep, lam, logs, gain,
            leak_dark, leak_photo, c_on, c_off, hot, lam_c, consts,
        )  # fmt: skip
    tot = np.zeros(4, np.int64)
    for j in range(parts):
        lo = _bounds(n, parts, j)[0]
        _compact(cand, lo, counts[j, 0], tot[0])
        for r in range(rec_c.shape[0]):
            _compact(rec_c[r], lo, counts[j, 0], tot[0])
            _compact(rec_n[r], lo, counts[j, 1], tot[1])
        _compact(noisy, lo, counts[j, 1], tot[1])
        _compact(t_noise, lo, counts[j, 1], tot[1])
        _compact(pol, lo, counts[j, 1], tot[1])
        _compact(fire, lo, counts[j, 2], tot[2])
        _compact(spent, lo, counts[j, 3], tot[3])
        tot += counts[j]
    return tot[0], tot[1], tot[2], tot[3]


def _levels(d0, d1, th_on, th_off):  # pragma: no cover - compiled
    """The threshold levels a diff going from ``d0`` to ``d1`` reaches (float64): (number of
    levels, threshold, sign: +1 ON when ``d1 >= 0``, -1 OFF)."""
    if d1 >= 0:
        th, reach, sign = th_on, max(d0, d1), 1.0
    else:
        th, reach, sign = th_off, -min(d0, d1), -1.0
    kf = math.floor(reach / th)
    return (int(kf) if kf > 0 else 0), th, sign


def _level_time(j, sign, th, d0, s, t_s):  # pragma: no cover - compiled
    """When ``d0 + s (t - t_s)`` reaches level ``j`` (``sign * j * th``): ``t_s`` where it is
    already there (pending from an earlier step)."""
    lvl = sign * j * th
    pending = d0 >= lvl if sign > 0 else d0 <= lvl
    frac = 0.0 if pending or s == 0 else (lvl - d0) / s
    return t_s + max(frac, 0.0)


def _slice_events(mode, j, parts, lst, m, rec, t_noise, d_mid, tl_mid, d_fin, tl_fin, fin_off,
                  t_a, t_end, refractory, off, out_t, out_i, out_on, base,
                  per):  # fmt: skip  # pragma: no cover - compiled
    """Threshold crossings of slice ``j`` of ``parts`` of the pixel list ``lst[:m]``, written
    from slot ``base + j * per`` (while below the slice's end); returns their number.
    ``mode`` 0: threshold pixels over the step; 1: noisy pixels up to their noise event (the
    state there into ``d_mid`` / ``tl_mid``); 2: noisy pixels from their noise event on. Final
    states (modes 0, 2) into ``d_fin`` / ``tl_fin`` from slot ``fin_off``.

    A pixel's crossings of ``d0 + s (t - ts)`` in [ts, te] after a last event at ``prev``
    are at its levels' times, each held to ``prev + refractory`` (an OFF event's index is
    ``pix + off``). The loop is written here, not in a helper: a compiled call with array
    arguments counts references to each array per call (~40 ns a pixel, 7x the crossings'
    own work, measured; inlining in numba's IR kept the counting)."""
    c0, c1 = _bounds(m, parts, j)
    k = base + j * per
    end = k + per
    for c in range(c0, c1):
        i = lst[c]
        if mode == 2:
            d0, prev, ts, te = np.float64(d_mid[c]), tl_mid[c], t_noise[c], t_end
        else:
            d0, prev, ts = rec[0, c], rec[2, c], t_a
            te = t_noise[c] if mode == 1 else t_end
        s = rec[1, c]
        d1 = d0 + s * (te - ts)
        n_lv, th, sign = _levels(d0, d1, rec[3, c], rec[4, c])
        kept = 0
        for lv in range(1, n_lv + 1):
            tev = max(_level_time(lv, sign, th, d0, s, ts), prev + refractory)
            if tev > te:
                break
            if k < end:
                out_t[k] = tev
                out_i[k] = i if sign > 0 else i + off
                out_on[k] = sign > 0
            k += 1
            kept += 1
            prev = tev
        dr = d1 - sign * kept * th
        if mode == 1:
            d_mid[c] = np.float32(dr)
            tl_mid[c] = prev
        else:
            d_fin[fin_off + c] = dr
            tl_fin[fin_off + c] = prev
    return k - base - j * per


def _join(counts, base, per, out_t, out_i, out_on):  # pragma: no cover - compiled
    """Moves the slices' events (slice ``j`` from ``base + j * per``) down into one run from
    ``base``, in slice order; returns its end."""
    n = base
    for j in range(counts.size):
        _compact(out_t, base + j * per, counts[j], n)
        _compact(out_i, base + j * per, counts[j], n)
        _compact(out_on, base + j * per, counts[j], n)
        n += counts[j]
    return n


def _events_kernel(diff, t_last, cand, n_cand, rec_c, noisy, t_noise, pol, n_noisy, rec_n,
                   d_mid, tl_mid, t_a, t_end, refractory, off, out_t, out_i, out_on,
                   parts):  # fmt: skip  # pragma: no cover - compiled
    """Events of the listed pixels, in the numpy path's order (threshold pixels; then the
    noisy pixels' crossings before their noise event, the noise events, the crossings after).
    Each crossing pass splits its list between the threads (slice j writing into its own part
    of the free buffer, the parts joined in list order). Commits diff / last-event times only
    when every event fit in the buffers; returns the number of events (> buffer size: nothing
    committed, call again with larger buffers)."""
    cap = out_t.size
    m = n_cand + n_noisy
    d_fin = np.empty(m, np.float64)
    tl_fin = np.empty(m, np.float64)
    counts = np.zeros(parts, np.int64)
    n = 0
    for mode in range(3):
        if mode == 2:
            for c in range(n_noisy):
                # The noise event fires unless a crossing's refractory period holds the pixel.
                if t_noise[c] >= tl_mid[c] + refractory:
                    tl_mid[c] = t_noise[c]
                    d_mid[c] = np.float32(0.0)
                    if n < cap:
                        out_t[n] = t_noise[c]
                        out_i[n] = noisy[c] if pol[c] else noisy[c] + off
                        out_on[n] = pol[c]
                    n += 1
            if n > cap:
                return n
        lst, mm, rec = (cand, n_cand, rec_c) if mode == 0 else (noisy, n_noisy, rec_n)
        per = (cap - n) // parts
        for j in prange(parts):
            counts[j] = _slice_events(
                mode, j, parts, lst, mm, rec, t_noise, d_mid, tl_mid, d_fin, tl_fin,
                0 if mode == 0 else n_cand, t_a, t_end, refractory, off, out_t, out_i, out_on,
                n, per,
            )  # fmt: skip
        if counts.max() > per:  # a slice overflowed: ask for room for the largest everywhere
            return cap + parts * counts.max()
        n = _join(counts, n, per, out_t, out_i, out_on)
    for c in prange(m):  # the two lists hold different pixels: no write meets another
        i = cand[c] if c < n_cand else noisy[c - n_cand]
        diff[i] = np.float32(d_fin[c])
        t_last[i] = tl_fin[c]
    return n


def _sorted_events_kernel(t_us, index, on, width, t_min, counts, ev):  # pragma: no cover - compiled
    """A stable counting sort by microsecond (ties in input order, as numpy's stable
    ``argsort``; ``counts``: zeros, one per microsecond from ``t_min`` [us], plus one),
    writing the event records in order (x, y from the flat index, row width ``width``)."""
    n = t_us.size
    for k in range(n):
        counts[t_us[k] - t_min + 1] += 1
    for b in range(1, counts.size):
        counts[b] += counts[b - 1]
    for k in range(n):
        b = t_us[k] - t_min
        j = counts[b]
        counts[b] += 1
        i = index[k]
        ev[j].t = t_us[k]
        ev[j].y = i // width
        ev[j].x = i - (i // width) * width
        ev[j].p = on[k]


def sorted_events(
    t: np.ndarray, index: np.ndarray, on: np.ndarray, width: int, dtype: np.dtype
) -> np.ndarray:
    """Events (``dtype``: t [us], x, y, p) sorted by ``floor(t * 1e6)``, stably, from times
    ``t`` [s], flat pixel indices and polarities (N,): one counting-sort pass over the
    microseconds the events span (a step's events span its interval) writing the records;
    numpy's stable ``argsort`` where the span is much longer than the events are many."""
    t_us = np.floor(t * 1e6).astype(np.int64)
    ev = np.empty(t_us.size, dtype=dtype)
    if t_us.size == 0:
        return ev
    lo, hi = int(t_us.min()), int(t_us.max())
    if hi - lo > 4 * t_us.size + (1 << 16):
        order = np.argsort(t_us, kind="stable")
        ev["t"] = t_us[order]
        ev["y"], ev["x"] = np.divmod(index[order], width)
        ev["p"] = on[order]
        return ev
    counts = np.zeros(hi - lo + 2, np.int64)
    _kernels()["sorted_events"](t_us, index, on, np.int64(width), lo, counts, ev)
    return ev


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
    brief_spin_wait()  # before numba's first parallel launch loads OpenMP
    from evgrasp.perception.events.accel import import_numba

    numba = import_numba()

    # error_model="numpy": a float division by zero gives inf / nan as IEEE says instead of
    # raising; without it every division carries a zero test and no loop is vectorised
    # (measured 4x slower on the rates' divisions). Same bits for every non-zero divisor.
    jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    # Threads: numba's pool (``numba.set_num_threads``; vector-env workers use one each).
    par = numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
    # The kernels call the helpers (and prange) by their module names: bind the compiled ones.
    globals().update(_pow32=jit(_pow32), _levels=jit(_levels), _alpha=jit(_alpha),
                     _bounds=jit(_bounds), _compact=jit(_compact),
                     _pixels_chunk=jit(_pixels_chunk), _pixels_arith=jit(_pixels_arith),
                     _pixels_lists=jit(_pixels_lists),
                     _exp32=jit(_exp32),
                     _exp32_one=jit(_exp32_one), _level_time=jit(_level_time),
                     _slice_events=jit(_slice_events),
                     _join=jit(_join),
                     _rates_span=jit(_rates_span), _alpha_span=jit(_alpha_span),
                     _expm1_of=jit(_expm1_of), _expm1_series=jit(_expm1_series),
                     prange=numba.prange)  # fmt: skip
    return {"changed": jit(_changed_kernel), "rates": par(_rates_kernel),
            "rates_dense": par(_rates_dense_kernel),
            "alpha": par(_alpha_kernel), "pixels": par(_pixels_kernel),
            "events": par(_events_kernel),
            "sorted_events": jit(_sorted_events_kernel),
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
        # The term caches hold every pixel's terms of lam_c (False after a step that kept
        # them in its blocks only: the next step recomputes every pixel's).
        self.cached = True
        self.slope = np.zeros(n, f32)
        self.kind = np.zeros(n, np.int8)  # the pixels kernel's quiet / candidate / noisy
        self.cand, self.noisy = np.zeros(n, np.int64), np.zeros(n, np.int64)
        self.fire, self.spent = np.zeros(n, np.int64), np.zeros(n, np.int64)
        self.t_noise, self.pol = np.zeros(n, np.float64), np.zeros(n, np.bool_)
        self.d_mid, self.tl_mid = np.zeros(n, f32), np.zeros(n, np.float64)
        # The listed pixels' diff, slope, last event, thresholds, per list slot (float64).
        self.rec_c, self.rec_n = np.zeros((5, n)), np.zeros((5, n))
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

    def _cache(self, em, lam: np.ndarray, consts: np.ndarray, parts: int,
               defer: bool = False) -> bool | None:  # fmt: skip
        """The per-pixel terms of photocurrent ``lam`` into the caches (changed pixels);
        returns None where the caches are up to date. ``defer``: where every pixel's terms are
        due (most changed), only their log level is taken (into ``self.logs``): the pixels
        kernel computes the terms block by block (``dense``), into the caches where the
        returned ``keep`` is True, in its blocks only where False."""
        k = _kernels()
        mult = consts[2]
        # Every pixel in vectorised passes from 15 % changed: the listed kernel gathers, and
        # on the env's moving renders (VGA) it cost more than the dense one from ~10-15 %
        # changed, on one thread and on two (dense ~1.8-2.8 ms; listed 2.1-2.5 ms at 10-15 %,
        # 2.8-3.6 ms at 20 %, 3.7-5.3 ms at 30-40 %). Where every 64th pixel says 30 % or more
        # changed (a video frame, a moving wrist camera), without listing them first (a pass
        # over every pixel, ~0.3-0.5 ms at VGA): the dense kernel's terms of an unchanged
        # pixel are its cached ones, bit for bit (tested).
        # Where 60 % or more changed (a moving wrist camera, a video frame) the next step most
        # likely needs every pixel's terms too: a deferred step keeps them in its blocks only
        # (~10 % of a moving VGA step; lam_c stays exact, so the next one knows what changed).
        sample = lam[::64]
        changed = np.count_nonzero(sample != self.lam_c[::64])
        most = changed >= 0.3 * sample.size or not self.cached
        m = lam.size if most else k["changed"](lam, self.lam_c, self.changed, self.values)
        if 20 * m >= 3 * lam.size:
            # numpy's (SIMD) log, as the numpy path takes it: the same bits.
            logs = np.log(lam, out=self.logs)
            self.mult = mult
            if defer:
                self.cached = changed < 0.6 * sample.size
                return self.cached
            self.cached = True
            k["rates_dense"](
                lam, logs, em._theta_on, em._theta_off, em._gain, em._leak_dark,
                em._leak_photo, em._c_on, em._c_off, em._hot_on, self.lam_c, self.log_c,
                self.ron_c, self.roff_c, self.lth_c, self.alpha_c, consts, *self._scratch, parts,
            )  # fmt: skip
            return None
        if mult != self.mult:  # a new frame interval: every pixel's photoreceptor step
            z, bits = self._scratch[3], self._scratch[4]
            k["alpha"](lam, self.alpha_c, z, bits, consts[3], consts[4], mult, parts)
            self.mult = mult
        logs = np.log(self.values[:m], out=self.logs[:m])
        k["rates"](
            self.changed, m, lam, logs, em._theta_on, em._theta_off, em._gain,
            em._leak_dark, em._leak_photo, em._c_on, em._c_off, em._hot_on, self.lam_c, self.log_c,
            self.ron_c, self.roff_c, self.lth_c, self.alpha_c, consts, *self._scratch, parts,
        )  # fmt: skip
        return None

    def warm(self, em) -> None:
        """Compile (or load from numba's cache) both rates kernels now, not inside a timed
        step: which one a step takes depends on how many pixels changed. The caches are
        forgotten after (the next step recomputes every pixel's terms)."""
        lam = np.full(self.lam_c.size, 1e5, np.float32)
        consts = self._consts(em, em.t + 0.01)
        with _LAUNCH:
            self._cache(em, lam, consts, _threads())  # all changed: the dense kernel
            lam[0] = 2e5
            self._cache(em, lam, consts, _threads())  # one changed: the listed one
        self.invalidate()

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
        keep = None  # the terms are in the caches (see _cache)
        if self.held:  # this step's log level and photoreceptor step; the held hazards
            log_src = np.log(lam, out=self.values)
            alpha_src = self.alpha_h
            z, bits = self._scratch[3], self._scratch[4]
            k["alpha"](lam, alpha_src, z, bits, consts[3], consts[4], consts[2], parts)
        else:
            # Most pixels changed: their terms in the pixels kernel, a block at a time, read
            # while in cache (one pass fewer over a dozen arrays; ~10 % of a VGA step).
            keep = self._cache(em, lam, consts, parts, defer=True)
        dense = keep is not None
        n_cand, n_noisy, n_fire, n_spent = k["pixels"](
            em._level, em._diff, em._t_last, em._budget_on, em._budget_off, em._theta_min,
            log_src, alpha_src, self.ron_c, self.roff_c, self.lth_c, self.slope,
            self.cand, self.noisy, self.t_noise, self.pol, self.fire, self.spent, self.kind,
            em._theta_on, em._theta_off, self.rec_c, self.rec_n, consts[0], consts[1], t_a,
            float(t_end), float(p.refractory), dense, bool(keep), lam, self.logs, em._gain,
            em._leak_dark, em._leak_photo, em._c_on, em._c_off, em._hot_on, self.lam_c, consts,
            parts,
        )  # fmt: skip
        # Fresh budgets for the spent ones, drawn and carried as the numpy path does (ON, then
        # OFF; each less the hazard past its end in this step).
        em._budget_on[self.fire[:n_fire]] += em.rng.standard_exponential(n_fire, dtype=np.float32)
        em._budget_off[self.spent[:n_spent]] += em.rng.standard_exponential(
            n_spent, dtype=np.float32
        )
        while True:
            n = k["events"](
                em._diff, em._t_last, self.cand, n_cand, self.rec_c, self.noisy, self.t_noise,
                self.pol, n_noisy, self.rec_n, self.d_mid, self.tl_mid, t_a, float(t_end),
                float(p.refractory), off, self.out_t, self.out_i, self.out_on, parts,
            )  # fmt: skip
            if n <= self.out_t.size:
                break
            self._grow(max(n, 2 * self.out_t.size))
        em.t = float(t_end)
        return self.out_t[:n], self.out_i[:n], self.out_on[:n]
