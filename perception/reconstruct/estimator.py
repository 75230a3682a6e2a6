"""The static-scene estimator: per-pixel likelihood of the counts, then adaptive pooling.

1. **Per pixel**: the posterior of ``z = log(reflectance)`` on the grid of
   :mod:`.forward`, from the ON and OFF counts under the preset's noise model (Poisson counts
   at the mixture of mismatch draws: over-dispersion), summarised as mean and variance on each
   branch of the rate curve, the variance held at or above the mismatch floor (the spread of
   levels that give one rate: :func:`~.forward.mismatch_floor`). Counts repeat across
   pixels, so the likelihood is computed once per distinct (ON, OFF[, gain bin]) pair.
2. **Branch**: where the rate curve is not monotone (HD sensors: rates rise then fall toward the
   dark end), a pixel takes the branch most of its neighbourhood's posterior mass is on.
3. **Hot pixels** (counts the model cannot produce, or ten times their neighbourhood) get no
   weight; their value comes from their neighbours.
4. **Pilot**: inverse-variance-weighted Gaussian pooling of ``z`` at scales of 0 to 12.8 px,
   the scale chosen per pixel by the intersection-of-confidence-intervals rule (Goldenshluger
   and Nemirovski 1997; Katkovnik 1999): the largest scale whose interval still meets those of
   all smaller scales. It fills hot pixels and gives the uncertainty reported.
5. **Spatial prior**: total variation, minimising ``sum_i (z_i - u_i)^2 / (2 var_i) +
   lambda TV(u)`` (Chambolle and Pock 2011, started from the pilot). The data term is in units
   of each pixel's own posterior variance, so the counts set how much each pixel is smoothed
   against the others; the strength is ``lambda = TV_STRENGTH / sqrt(mean var)``
   (:func:`tv_weight`): in units of log reflectance, a TV weight proportional to the image's
   mean noise standard deviation, as for total-variation denoising of Gaussian noise. One
   constant of the method, measured with ``evgrasp reconstruct --sim`` (it is best within
   0.3 dB on every image, illuminance, window and flat-field case tried), not a per-image
   setting.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from evgrasp.perception.reconstruct.forward import RateTable

SCALES = (0.0, 0.8, 1.6, 3.2, 6.4, 12.8)
"""Pooling scales (Gaussian sigma in [px])."""
ICI_GAMMA = 2.0
"""Half-width of the ICI confidence intervals in posterior standard deviations."""
TV_STRENGTH = 1.1
"""TV weight in units of log reflectance per unit of mean noise standard deviation (step 5).
Measured over natural photos at 30 and 300 lux, 10 and 20 s, with and without a flat field:
1.1 was within 0.3 dB of the best of 0.9 / 1.1 / 1.3 in every case; the fixed weights it
replaces (2 without, 3 with a flat field) lost up to 0.7 dB at 300 lux."""
TV_ITERATIONS = 150
GAIN_BINS = 12
_CHUNK = 256


@dataclass
class PixelPosterior:
    """Per-pixel posterior of z = log(reflectance). Arrays of shape (H, W).

    Attributes:
        z: Posterior mean on the chosen branch.
        var: Posterior variance of z.
        hot: Pixels treated as outliers.
        dark: Pixels put on the dark branch of a non-monotone rate curve.
    """

    z: np.ndarray
    var: np.ndarray
    hot: np.ndarray
    dark: np.ndarray


def _log_likelihood(n_on, n_off, log_g, table: RateTable, duration: float) -> np.ndarray:
    """log P(counts | level k) for U count pairs (and gains), shape (U, K)."""
    mu_on = table.on * duration  # (K, M)
    mu_off = table.off * duration
    lon, loff = np.log(np.maximum(mu_on, 1e-300)), np.log(np.maximum(mu_off, 1e-300))
    out = np.empty((n_on.size, table.rho.size))
    for a in range(0, n_on.size, _CHUNK):
        b = slice(a, a + _CHUNK)
        g = np.exp(log_g[b])[:, None, None]
        ll = (
            n_on[b, None, None] * (lon + log_g[b, None, None])
            - mu_on * g
            + n_off[b, None, None] * (loff + log_g[b, None, None])
            - mu_off * g
        )
        top = ll.max(axis=2, keepdims=True)
        out[b] = (top + np.log(np.mean(np.exp(ll - top), axis=2, keepdims=True)))[..., 0]
    return out


def pixel_posterior(
    counts: np.ndarray, duration: float, table: RateTable, gain: np.ndarray | None = None
) -> PixelPosterior:
    """Step 1-3 of the module docstring. ``counts``: (2, H, W) ON / OFF; ``gain``: (H, W)
    relative noise gain per pixel from a flat field (the table made with its residual spread)."""
    on = counts[0].astype(np.int64).ravel()
    off = counts[1].astype(np.int64).ravel()
    shape = counts.shape[1:]
    if gain is None:
        gbin = np.zeros(on.size, np.int64)
        centres = np.zeros(1)
    else:
        lg = np.log(np.clip(gain, 0.05, 20.0)).ravel()
        edges = np.quantile(lg, np.linspace(0, 1, GAIN_BINS + 1)[1:-1])
        gbin = np.digitize(lg, edges)
        centres = np.array(
            [np.median(lg[gbin == b]) if np.any(gbin == b) else 0.0 for b in range(GAIN_BINS)]
        )
    key = (on * (off.max() + 1) + off) * centres.size + gbin
    uniq, inv = np.unique(key, return_inverse=True)
    u_gbin = uniq % centres.size
    u_off = (uniq // centres.size) % (off.max() + 1)
    u_on = (uniq // centres.size) // (off.max() + 1)
    ll = _log_likelihood(u_on, u_off, centres[u_gbin], table, duration)
    post = np.exp(ll - ll.max(axis=1, keepdims=True))
    z = np.log(table.rho)
    branches = []
    for sel in (slice(table.peak, None), slice(0, max(table.peak, 1))):
        w = post[:, sel]
        mass = w.sum(axis=1)
        mean = (w * z[sel]).sum(axis=1) / np.maximum(mass, 1e-300)
        var = (w * z[sel] ** 2).sum(axis=1) / np.maximum(mass, 1e-300) - mean**2
        branches.append((mean, np.maximum(var, 1e-6), mass))
    (zb, vb, _), (zd, vd, md) = branches
    total = post.sum(axis=1)
    p_dark = (md / total if table.peak > 0 else np.zeros_like(md))[inv].reshape(shape)
    dark = cv2.GaussianBlur(p_dark.astype(np.float32), (0, 0), 4.0) > 0.5
    zi = np.where(dark.ravel(), zd[inv], zb[inv]).reshape(shape)
    vi = np.where(dark.ravel(), vd[inv], vb[inv]).reshape(shape)
    # No window pins a pixel below the mismatch floor (forward.mismatch_floor).
    vi = np.maximum(vi, np.interp(zi, z, table.floor))
    hot = _hot(counts, duration, table)
    return PixelPosterior(zi, vi, hot, dark & (table.peak > 0))


def _hot(counts, duration, table: RateTable) -> np.ndarray:
    total = counts.sum(axis=0).astype(np.float32)
    local = cv2.medianBlur(np.minimum(total, 65535).astype(np.uint16), 5).astype(np.float32)
    ceiling = 3.0 * duration * float((table.on + table.off).max()) + 10.0
    return (total > ceiling) | ((total >= 20) & (total > 10.0 * np.maximum(local, 1.0)))


def pool(post: PixelPosterior) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step 4: (z, var, chosen scale [px]) per pixel, shape (H, W) each."""
    w = np.where(post.hot, 0.0, 1.0 / post.var).astype(np.float32)
    wz = (w * post.z).astype(np.float32)
    z_sel = np.where(post.hot, 0.0, post.z).astype(np.float32)
    v_sel = np.where(post.hot, np.inf, post.var).astype(np.float32)
    scale = np.zeros(w.shape, np.float32)
    lo = np.full(w.shape, -np.inf, np.float32)
    hi = np.full(w.shape, np.inf, np.float32)
    alive = np.ones(w.shape, bool)
    for s in SCALES:
        if s == 0:
            zs, vs = z_sel, v_sel
        else:
            k = cv2.getGaussianKernel(2 * int(np.ceil(3 * s)) + 1, s).astype(np.float32)
            a = cv2.sepFilter2D(w, -1, k, k)  # sum of k w
            b = cv2.sepFilter2D(wz, -1, k, k)  # sum of k w z
            c = cv2.sepFilter2D(w, -1, k * k, k * k)  # sum of k^2 w: the pooled variance
            with np.errstate(divide="ignore", invalid="ignore"):
                zs = np.where(a > 0, b / a, 0.0).astype(np.float32)
                vs = np.where(a > 0, c / (a * a), np.inf).astype(np.float32)
        half = ICI_GAMMA * np.sqrt(vs)
        lo = np.maximum(lo, zs - half)
        hi = np.minimum(hi, zs + half)
        ok = alive & (lo <= hi) & np.isfinite(vs)
        z_sel = np.where(ok, zs, z_sel)
        v_sel = np.where(ok, vs, v_sel)
        scale = np.where(ok, s, scale)
        # A hot pixel has no interval at scale 0: it starts at the first scale that has one.
        alive = ok | (post.hot & ~np.isfinite(v_sel))
    return z_sel, v_sel, scale


def tv_weight(post: PixelPosterior) -> float:
    """Step 5's ``lambda`` from the posteriors: ``TV_STRENGTH / sqrt(mean var)`` over the
    pixels that are not hot."""
    ok = ~post.hot & np.isfinite(post.var)
    return TV_STRENGTH / float(np.sqrt(np.mean(post.var[ok]))) if ok.any() else TV_STRENGTH


def total_variation(
    z: np.ndarray,
    var: np.ndarray,
    start: np.ndarray,
    lam: float,
    iterations: int = TV_ITERATIONS,
) -> np.ndarray:
    """Step 5: the variance-weighted TV estimate of z (primal-dual iterations from ``start``).
    Pixels of infinite variance (hot) follow their neighbours only. Shape (H, W), float32."""
    w = np.where(np.isfinite(var), 1.0 / np.maximum(var, 1e-6), 0.0).astype(np.float32)
    z = np.where(w > 0, z, start).astype(np.float32)
    u = start.astype(np.float32).copy()
    ub = u.copy()
    px, py = np.zeros_like(u), np.zeros_like(u)
    gx, gy, div = np.zeros_like(u), np.zeros_like(u), np.zeros_like(u)
    tau = sigma = np.float32(1.0 / np.sqrt(8.0))  # tau sigma ||grad||^2 <= 1
    lam = np.float32(lam)
    tw = tau * w
    tz = tw * z
    for _ in range(iterations):
        np.subtract(ub[:, 1:], ub[:, :-1], out=gx[:, :-1])
        np.subtract(ub[1:], ub[:-1], out=gy[:-1])
        px += sigma * gx
        py += sigma * gy
        norm = np.maximum(np.sqrt(px * px + py * py) / lam, 1.0)
        px /= norm
        py /= norm
        div[:] = 0
        div[:, :-1] += px[:, :-1]
        div[:, 1:] -= px[:, :-1]
        div[:-1] += py[:-1]
        div[1:] -= py[:-1]
        new = (u + tau * div + tz) / (1.0 + tw)
        np.subtract(2.0 * new, u, out=ub)
        u = new
    return u
