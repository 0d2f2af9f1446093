#!/usr/bin/env python3
"""Frames of needle holes in skin with radial cracks, and their truth: a generator independent of
`orifice synth`, for measuring orifice's crack search (and its hole) on frames it did not make.

    python3 benches/crack_frames.py --out DIR --count 40 --seed 1 [--size 1600x1200]
    python3 benches/crack_frames.py --self-check

Writes DIR/holes/*.jpg (some *.png), DIR/truth.csv (one row per frame), DIR/distractors.csv
(the wrinkles, hairs and pores that are NOT cracks, for diagnosing false cracks),
DIR/crack_details.csv (each crack's tip shape, darkness, width at the rim) and DIR/README.md,
which defines every column. --preview adds DIR/preview/*.png with the truth drawn on the frames. Deterministic for a seed: frame i depends only on
(seed, i, size).

Needs numpy and pillow. Without them the script makes a virtual environment under
target/bench-venv (the repo's target dir, the same one benches/batch.py uses), installs them
there with pip and runs itself again with that Python, or says why it cannot.

Pixel convention: pixel (row i, column j) has its centre at x = j, y = i; x right, y down.
Angles are measured from +x towards +y.
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchdeps  # noqa: E402

benchdeps.ensure(__file__, ["numpy", "PIL"], ["numpy", "pillow"])

import csv  # noqa: E402
import io  # noqa: E402
import math  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

TAU = 2.0 * math.pi
DEG = math.pi / 180.0


# --------------------------------------------------------------------------------------------
# The hole's rim: s(phi) * (r1 cos phi, r2 sin phi) in the ellipse's own frame, rotated by theta.
# s(phi) = 1 + sum a_k cos(k phi) + b_k sin(k phi); the lobes are k = 3..10, plus a tiny k = 0..2
# correction that makes the lobes orthogonal to the ellipse's five first-order variations.
# --------------------------------------------------------------------------------------------

class Rim:
    def __init__(self, cx, cy, r1, r2, theta, lobes):
        self.cx, self.cy, self.r1, self.r2, self.theta = cx, cy, r1, r2, theta
        self.ct, self.st = math.cos(theta), math.sin(theta)
        kmax = 10
        self.a = np.zeros(kmax + 1)
        self.b = np.zeros(kmax + 1)
        for k, eps, psi in lobes:  # eps sin(k phi + psi) = eps sin(psi) cos + eps cos(psi) sin
            self.a[k] += eps * math.sin(psi)
            self.b[k] += eps * math.cos(psi)
        self._orthogonalise()

    def _orthogonalise(self):
        """Subtract from the lobes their first-order projection on the ellipse's own variations.

        The normal displacement of the rim from the base ellipse is (s-1)·r1·r2/N(phi), with
        N = sqrt(r2² cos² + r1² sin²) and arc length ds = N dphi. The ellipse's parameters
        (cx, cy, r1, r2, theta) move its boundary along the normal by g_i(phi). The orthogonal-
        distance least-squares ellipse of the rim is the base ellipse, to first order in eps,
        iff ∫ (s-1)·g_i dphi = 0 for all five i. For a circle the k >= 3 lobes satisfy this
        already; for an eccentric ellipse a small k = 0..2 term is removed so that they do."""
        phi = np.linspace(0, TAU, 4096, endpoint=False)
        c, s = np.cos(phi), np.sin(phi)
        r1, r2 = self.r1, self.r2
        n = np.sqrt((r2 * c) ** 2 + (r1 * s) ** 2)
        g = np.stack([r2 * c / n, r1 * s / n, r2 * c * c / n, r1 * s * s / n,
                      (r1 * r1 - r2 * r2) * s * c / n])
        q = np.stack([np.ones_like(phi), c, s, np.cos(2 * phi), np.sin(2 * phi)])
        p = self.s(phi) - 1.0
        A = g @ q.T
        bvec = g @ p
        scale = np.linalg.norm(A, axis=1)
        scale[scale == 0] = 1.0
        coef = np.linalg.lstsq(A / scale[:, None], bvec / scale, rcond=1e-9)[0]
        self.a[0] -= coef[0]
        self.a[1] -= coef[1]
        self.b[1] -= coef[2]
        self.a[2] -= coef[3]
        self.b[2] -= coef[4]
        self.residual = float(np.max(np.abs(g @ (self.s(phi) - 1.0))) / len(phi))

    def s(self, phi):
        out = np.ones_like(phi, dtype=np.float64)
        for k in range(len(self.a)):
            if self.a[k] or self.b[k]:
                out = out + self.a[k] * np.cos(k * phi) + self.b[k] * np.sin(k * phi)
        return out

    def ds(self, phi):
        out = np.zeros_like(phi, dtype=np.float64)
        for k in range(1, len(self.a)):
            if self.a[k] or self.b[k]:
                out = out - k * self.a[k] * np.sin(k * phi) + k * self.b[k] * np.cos(k * phi)
        return out

    def area(self):
        """Exact area enclosed by the rim: r1 r2 / 2 ∫ s² dphi."""
        return self.r1 * self.r2 * (math.pi * (1 + self.a[0]) ** 2
                                    + 0.5 * math.pi * float(np.sum(self.a[1:] ** 2 + self.b[1:] ** 2)))

    def point(self, phi):
        phi = np.asarray(phi, dtype=np.float64)
        sv = self.s(phi)
        u, v = sv * self.r1 * np.cos(phi), sv * self.r2 * np.sin(phi)
        return np.stack([self.cx + u * self.ct - v * self.st, self.cy + u * self.st + v * self.ct], -1)

    def outward_normal(self, phi):
        sv, dv = self.s(np.array([phi]))[0], self.ds(np.array([phi]))[0]
        tu = self.r1 * (dv * math.cos(phi) - sv * math.sin(phi))
        tv = self.r2 * (dv * math.sin(phi) + sv * math.cos(phi))
        # Counter-clockwise tangent in (u, v); the outward normal is (tv, -tu).
        nu, nv = tv, -tu
        nx, ny = nu * self.ct - nv * self.st, nu * self.st + nv * self.ct
        norm = math.hypot(nx, ny)
        return nx / norm, ny / norm

    def polygon(self, n=16384):
        return self.point(np.linspace(0, TAU, n, endpoint=False))

    def local(self, x, y):
        dx, dy = x - self.cx, y - self.cy
        return dx * self.ct + dy * self.st, -dx * self.st + dy * self.ct

    def s_ds_cs(self, c1, s1):
        """s and ds/dphi from cos phi and sin phi, by the angle-addition recurrence (no trig)."""
        sv = np.full_like(c1, 1.0 + self.a[0])
        dv = np.zeros_like(c1)
        ck, sk = c1, s1
        for k in range(1, len(self.a)):
            if k > 1:
                ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
            if self.a[k] or self.b[k]:
                sv += self.a[k] * ck + self.b[k] * sk
                dv += k * (self.b[k] * ck - self.a[k] * sk)
        return sv, dv

    def signed_distance(self, x, y):
        """Signed distance (px, positive outside) to the rim, to first order: f / |grad f| with
        f = rho - s(phi), rho the ellipse-normalised radius and phi the parametric angle."""
        u, v = self.local(x, y)
        a, b = u / self.r1, v / self.r2
        rho = np.sqrt(a * a + b * b) + 1e-12
        c1, s1 = a / rho, b / rho
        sv, dv = self.s_ds_cs(c1, s1)
        # grad rho and grad phi in (u, v); the rotation keeps norms.
        gru, grv = c1 / self.r1, s1 / self.r2
        gpu, gpv = -s1 / (rho * self.r1), c1 / (rho * self.r2)
        gu, gv = gru - dv * gpu, grv - dv * gpv
        return (rho - sv) / np.sqrt(gu * gu + gv * gv), None

    def base_signed_distance(self, x, y):
        u, v = self.local(x, y)
        a, b = u / self.r1, v / self.r2
        rho = np.sqrt(a * a + b * b) + 1e-12
        gru, grv = a / (rho * self.r1), b / (rho * self.r2)
        return (rho - 1.0) / np.sqrt(gru * gru + grv * grv)


def fit_ellipse_odr(pts, weights, start):
    """Orthogonal-distance least-squares ellipse (cx, cy, r1, r2, theta) of points, by
    Gauss-Newton on the first-order distance, from a start; used by --self-check only."""
    p = np.array(start, dtype=np.float64)
    sw = np.sqrt(weights)

    def res(q):
        e = Rim(q[0], q[1], q[2], q[3], q[4], [])
        return e.base_signed_distance(pts[:, 0], pts[:, 1]) * sw

    for _ in range(8):
        r0 = res(p)
        J = np.empty((len(r0), 5))
        for i in range(5):
            dq = np.zeros(5)
            dq[i] = 1e-4 if i == 4 else 1e-3
            J[:, i] = (res(p + dq) - r0) / dq[i]
        step = np.linalg.lstsq(J, -r0, rcond=None)[0]
        p += step
        if np.max(np.abs(step[:4])) < 1e-6:
            break
    return p


def dist_to_polyline(p, poly):
    """Distance from point p to a closed or open polyline (N×2), exact."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    ap = p[None, :] - a
    t = np.clip(np.sum(ap * ab, 1) / np.maximum(np.sum(ab * ab, 1), 1e-12), 0, 1)
    d = ap - t[:, None] * ab
    return float(np.sqrt(np.min(np.sum(d * d, 1))))


# --------------------------------------------------------------------------------------------
# Rendering primitives (all anti-aliased by coverage at the pixel centres)
# --------------------------------------------------------------------------------------------

def fast_len(n):
    """The smallest 2^a 3^b 5^c >= n (a size the FFT handles quickly)."""
    best = 1 << (n - 1).bit_length()
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            q = p35
            while q < n:
                q *= 2
            best = min(best, q)
            p35 *= 3
        p5 *= 5
    return best


def fft_noise(rng, h, w, beta, fmin=0.0, fmax=None):
    """Gaussian noise with a 1/f^beta amplitude spectrum (f in cycles/px), unit standard deviation.

    A band-limited noise (fmax given) is made on a coarser grid and upsampled (bicubic), which
    keeps its spectrum below fmax and costs a fraction of a full-size FFT."""
    factor = max(1, int(0.12 / fmax)) if fmax else 1
    hl, wl = fast_len(-(-h // factor) + 3), fast_len(-(-w // factor) + 3)
    fy = np.fft.fftfreq(hl)[:, None] / factor
    fx = np.fft.rfftfreq(wl)[None, :] / factor
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    amp = f ** (-beta)
    if fmin:
        amp *= 1.0 - np.exp(-(f / fmin) ** 2)
    if fmax:
        amp *= np.exp(-(f / fmax) ** 2)
    amp[0, 0] = 0.0
    shape = (hl, fx.shape[1])
    spec = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) * amp
    out = np.fft.irfft2(spec, s=(hl, wl)).astype(np.float32)
    if factor > 1:
        big = Image.fromarray(out, mode="F").resize((wl * factor, hl * factor), Image.BICUBIC)
        off = factor  # skip the first coarse sample, where the wrap-around joins
        out = np.asarray(big, dtype=np.float32)[off:off + h, off:off + w]
    else:
        out = out[:h, :w]
    sd = float(out.std())
    return out / sd if sd > 0 else out


def gaussian_blur(img, sigma):
    """Exact Gaussian blur (per channel, by FFT, edges reflected)."""
    if sigma <= 0:
        return img
    pad = int(math.ceil(4 * sigma)) + 2
    single = img.ndim == 2
    chans = [img] if single else [img[..., c] for c in range(img.shape[2])]
    out = []
    for ch in chans:
        hh, ww = ch.shape
        ph, pw = fast_len(hh + 2 * pad) - hh - pad, fast_len(ww + 2 * pad) - ww - pad
        p = np.pad(ch, ((pad, ph), (pad, pw)), mode="reflect")
        h, w = p.shape
        fy = np.fft.fftfreq(h)[:, None]
        fx = np.fft.rfftfreq(w)[None, :]
        g = np.exp(-2 * (math.pi * sigma) ** 2 * (fx * fx + fy * fy))
        r = np.fft.irfft2(np.fft.rfft2(p) * g, s=(h, w))
        out.append(r[pad:pad + hh, pad:pad + ww].astype(np.float32))
    return out[0] if single else np.stack(out, -1)


def stroke(cov, pts, widths, opacity=1.0, step_skip=1):
    """Max-composite a variable-width stroke (centre line pts N×2, full widths N) into cov.

    The coverage of a pixel at distance d from the centre line where the width is w is
    clip(max(w,1)/2 + 0.5 - d, 0, 1) * min(w, 1), so a line narrower than a pixel keeps its
    integrated darkness. Segment ends are round, so a blunt end gets a round cap of radius w/2."""
    h, w = cov.shape
    for i in range(0, len(pts) - 1, step_skip):
        j = min(i + step_skip, len(pts) - 1)
        p0, p1 = pts[i], pts[j]
        w0, w1 = widths[i], widths[j]
        rad = max(w0, w1, 1.0) / 2 + 1.5
        x0 = int(max(0, math.floor(min(p0[0], p1[0]) - rad)))
        x1 = int(min(w - 1, math.ceil(max(p0[0], p1[0]) + rad)))
        y0 = int(max(0, math.floor(min(p0[1], p1[1]) - rad)))
        y1 = int(min(h - 1, math.ceil(max(p0[1], p1[1]) + rad)))
        if x1 < x0 or y1 < y0:
            continue
        yy, xx = np.mgrid[y0:y1 + 1, x0:x1 + 1].astype(np.float32)
        dx, dy = p1[0] - p0[0], p1[1] - p0[1]
        l2 = dx * dx + dy * dy
        if l2 > 1e-9:
            t = np.clip(((xx - p0[0]) * dx + (yy - p0[1]) * dy) / l2, 0, 1)
        else:
            t = np.zeros_like(xx)
        ex, ey = xx - (p0[0] + t * dx), yy - (p0[1] + t * dy)
        d = np.sqrt(ex * ex + ey * ey)
        wd = w0 + t * (w1 - w0)
        c = np.clip(np.maximum(wd, 1.0) / 2 + 0.5 - d, 0, 1) * np.minimum(wd, 1.0) * opacity
        sub = cov[y0:y1 + 1, x0:x1 + 1]
        np.maximum(sub, c, out=sub)


def ellipse_blob(cov, cx, cy, a, b, ang, opacity=1.0, soft=0.0):
    """Max-composite a filled ellipse (semi-axes a, b) with an anti-aliased or soft edge."""
    h, w = cov.shape
    rad = max(a, b) + 2 + 3 * soft
    x0, x1 = int(max(0, cx - rad)), int(min(w - 1, cx + rad))
    y0, y1 = int(max(0, cy - rad)), int(min(h - 1, cy + rad))
    if x1 < x0 or y1 < y0:
        return
    yy, xx = np.mgrid[y0:y1 + 1, x0:x1 + 1].astype(np.float32)
    dx, dy = xx - cx, yy - cy
    ca, sa = math.cos(ang), math.sin(ang)
    u, v = (dx * ca + dy * sa) / a, (-dx * sa + dy * ca) / b
    rho = np.sqrt(u * u + v * v) + 1e-6
    gr = np.sqrt((u / a) ** 2 + (v / b) ** 2) / rho
    d = (rho - 1) / gr
    if soft > 0:
        c = 1.0 / (1.0 + np.exp(d / soft))
    else:
        c = np.clip(0.5 - d, 0, 1)
    sub = cov[y0:y1 + 1, x0:x1 + 1]
    np.maximum(sub, c * opacity, out=sub)


def smooth_curve(rng, p0, heading, length, step, wander_deg, bend_deg):
    """Centre line from p0: the heading wanders smoothly (two random sines plus a steady bend).

    Returns points (N×2), cumulative arc length (N) and headings (N)."""
    n = max(2, int(math.ceil(length / step)) + 1)
    t = np.linspace(0.0, length, n)
    hdg = np.full(n, heading)
    for _ in range(2):
        lam = rng.uniform(0.5, 2.0) * max(length, 1.0)
        ph = rng.uniform(0, TAU)
        amp = rng.uniform(0.3, 1.0) * wander_deg * DEG / 2
        hdg += amp * (np.sin(TAU * t / lam + ph) - math.sin(ph))
    hdg += rng.uniform(-1, 1) * bend_deg * DEG * (t / max(length, 1.0))
    dt = np.diff(t)
    mid = 0.5 * (hdg[1:] + hdg[:-1])
    xs = p0[0] + np.concatenate([[0.0], np.cumsum(dt * np.cos(mid))])
    ys = p0[1] + np.concatenate([[0.0], np.cumsum(dt * np.sin(mid))])
    return np.stack([xs, ys], -1), t, hdg


def smooth_1d(rng, t, scale):
    """A smooth random function of arc length t (unit standard deviation, correlation ~scale)."""
    n = len(t)
    if n < 2:
        return np.zeros(n)
    step = max(1e-9, float(t[1] - t[0]))
    k = max(1.0, scale / step)
    ker = np.exp(-0.5 * (np.arange(-3 * k, 3 * k + 1) / k) ** 2)
    raw = rng.standard_normal(n + len(ker))
    sm = np.convolve(raw, ker, mode="valid")[:n]
    sd = sm.std()
    return sm / sd if sd > 0 else sm


def path_length(pts):
    return float(np.sum(np.hypot(np.diff(pts[:, 0]), np.diff(pts[:, 1]))))


# --------------------------------------------------------------------------------------------
# One frame
# --------------------------------------------------------------------------------------------

def wrap_deg(a):
    return (a + 180.0) % 360.0 - 180.0


def make_frame(seed, index, width, height):
    rng = np.random.default_rng([seed, index, width, height, 7919])
    H, W = height, width
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)

    # The frame's kind comes from low-discrepancy sequences in the index (offset by the seed),
    # so that any run of frames has close to 75 % with cracks, 15 % dark-field and 50 % rings.
    off = np.random.default_rng([seed, 104729]).random(3)
    darkfield = (index * 0.41421356237 + off[0]) % 1.0 < 0.15
    has_cracks = (index * 0.61803398875 + off[1]) % 1.0 < 0.75
    has_ring = (index * 0.73205080757 + off[2]) % 1.0 < 0.5
    rng.random(3)

    # ---- the hole -------------------------------------------------------------------------
    r1 = rng.uniform(0.20, 0.45) * H
    r2 = r1 * rng.uniform(0.6, 1.0)
    theta = rng.uniform(0, math.pi)
    # Half-extents of the rotated ellipse, with room for the lobes.
    ex = 1.03 * math.sqrt((r1 * math.cos(theta)) ** 2 + (r2 * math.sin(theta)) ** 2)
    ey = 1.03 * math.sqrt((r1 * math.sin(theta)) ** 2 + (r2 * math.cos(theta)) ** 2)
    margin = max(30.0, 0.05 * H)
    cx = rng.uniform(ex + margin, max(ex + margin + 1, W - ex - margin))
    cy = rng.uniform(ey + margin, max(ey + margin + 1, H - ey - margin))
    nl = int(rng.integers(1, 5))
    ks = rng.choice(np.arange(3, 11), size=nl, replace=False)
    total = rng.uniform(0.004, 0.025)
    split = rng.dirichlet(np.ones(nl)) * total
    rim = Rim(cx, cy, r1, r2, theta, [(int(k), float(e), float(rng.uniform(0, TAU)))
                                      for k, e in zip(ks, split)])

    # ---- levels and colours ---------------------------------------------------------------
    if darkfield:
        tissue_lv = rng.uniform(0.22, 0.38)
        hole_lv = rng.uniform(0.70, 0.92)
    else:
        tissue_lv = rng.uniform(0.62, 0.86)
        hole_lv = rng.uniform(0.07, 0.26)
    tint_t = np.array([1.0, rng.uniform(0.74, 0.88), rng.uniform(0.66, 0.82)], np.float32)
    tint_h = np.array([1.0, rng.uniform(0.55, 0.75), rng.uniform(0.50, 0.70)], np.float32)
    if darkfield:
        tint_t = np.array([1.0, rng.uniform(0.85, 0.95), rng.uniform(0.80, 0.92)], np.float32)
        tint_h = np.array([1.0, rng.uniform(0.88, 0.97), rng.uniform(0.85, 0.95)], np.float32)

    # ---- tissue texture -------------------------------------------------------------------
    tex = (0.045 * fft_noise(rng, H, W, 1.6, fmax=0.02)       # broad mottling
           + 0.020 * fft_noise(rng, H, W, 1.0, fmin=0.01, fmax=0.12)  # mid-scale grain
           + 0.012 * fft_noise(rng, H, W, 0.0, fmin=0.08))   # fine cellular grain
    tex *= rng.uniform(0.7, 1.4)
    tissue = tissue_lv * (1.0 + tex)

    # Skin lines: two or three families of gently wandering, fragmented furrows (a rhomboid
    # network), rendered through a warped phase so they are vectorised.
    warp = fft_noise(rng, H, W, 2.0, fmax=0.006)
    lines = np.zeros((H, W), np.float32)
    nfam = int(rng.integers(2, 4))
    base_ang = rng.uniform(0, math.pi)
    for f in range(nfam):
        ang = base_ang + f * math.pi / nfam + rng.uniform(-0.25, 0.25)
        spacing = rng.uniform(45, 130)
        lw = rng.uniform(0.8, 2.2)
        phase = (xx * math.cos(ang) + yy * math.sin(ang)) / spacing + rng.uniform(0.25, 0.9) * warp
        frac = phase - np.round(phase)
        dist = np.abs(frac) * spacing
        prof = np.exp(-0.5 * (dist / lw) ** 2)
        gate = fft_noise(rng, H, W, 1.8, fmax=0.01)
        gate = np.clip(0.15 + 0.9 * gate, 0, 1)  # fragments the lines
        lines = np.maximum(lines, prof * gate * rng.uniform(0.5, 1.0))
    furrow_contrast = rng.uniform(0.05, 0.14)

    # The hole's signed distance over a window around it (the rest of the frame is outside).
    sd = np.full((H, W), 1e6, np.float32)
    pad = 0.25 * r1 + 10
    bx0, bx1 = int(max(0, cx - ex - pad)), int(min(W, cx + ex + pad + 1))
    by0, by1 = int(max(0, cy - ey - pad)), int(min(H, cy + ey + pad + 1))
    d_win, _ = rim.signed_distance(xx[by0:by1, bx0:bx1], yy[by0:by1, bx0:bx1])
    sd[by0:by1, bx0:bx1] = d_win
    hole_cov = np.clip(0.5 - sd, 0, 1).astype(np.float32)

    # Skin lines are stretched flat by the compression right at the rim.
    near = np.clip(sd / (0.06 * r1 + 5), 0, 1)
    tissue *= 1.0 - furrow_contrast * lines * near
    # The compressed, brighter ring just outside the rim.
    ring_info = None
    if has_ring:
        off = rng.uniform(0.0, 0.04) * r1
        rw = rng.uniform(0.025, 0.10) * r1
        gain = rng.uniform(0.05, 0.16) * (0.6 if darkfield else 1.0)
        ring = np.exp(-0.5 * ((sd - off - rw * 0.8) / rw) ** 2) * (sd > 0)
        tissue *= 1.0 + gain * ring
        ring_info = (off, rw, gain)
    # A slight darkening slope into the hole wall (tissue bending down at the edge).
    slope_w = rng.uniform(2, 8)
    tissue *= 1.0 - rng.uniform(0.0, 0.10) * np.exp(-np.maximum(sd, 0) / slope_w)

    # ---- features pulled towards the hole's level: pores, wrinkles, cracks -----------------
    feat = np.zeros((H, W), np.float32)     # blend factor towards the hole level
    distractors = []

    def rim_pt(phi):
        return rim.point(np.array([phi]))[0]

    # Pores and follicles: scattered, a few of them close to the rim.
    for _ in range(int(rng.integers(15, 60))):
        px, py = rng.uniform(0, W), rng.uniform(0, H)
        a = rng.uniform(2.0, 9.0)
        ellipse_blob(feat, px, py, a, a * rng.uniform(0.6, 1.0), rng.uniform(0, math.pi),
                     rng.uniform(0.15, 0.55), soft=rng.uniform(0.5, 2.0))
    for _ in range(int(rng.integers(2, 7))):
        phi = rng.uniform(0, TAU)
        nx, ny = rim.outward_normal(phi)
        p = rim_pt(phi)
        a = rng.uniform(2.5, 10.0)
        gap = rng.uniform(6.0, 40.0) + a
        px, py = p[0] + nx * gap, p[1] + ny * gap
        ellipse_blob(feat, px, py, a, a * rng.uniform(0.6, 1.0), rng.uniform(0, math.pi),
                     rng.uniform(0.25, 0.6), soft=rng.uniform(0.5, 1.5))
        distractors.append(("pore_near_rim", px, py, px, py, gap - a, px, py))

    # Wrinkles near the rim: stronger than the skin lines, tangential or crossing near the rim
    # at any angle, but never starting at it: their closest approach stays >= 6 px outside.
    n_wr = int(rng.integers(0, 4))
    for _ in range(n_wr):
        for _try in range(20):
            phi = rng.uniform(0, TAU)
            nx, ny = rim.outward_normal(phi)
            p = rim_pt(phi)
            clear = rng.uniform(8.0, 45.0)
            mid = (p[0] + nx * clear, p[1] + ny * clear)
            tang = math.atan2(ny, nx) + math.pi / 2
            ang = tang + (rng.uniform(-0.35, 0.35) if rng.random() < 0.6 else rng.uniform(-1.2, 1.2))
            length = rng.uniform(0.3, 0.9) * r1
            start = (mid[0] - 0.5 * length * math.cos(ang), mid[1] - 0.5 * length * math.sin(ang))
            pts, _, _ = smooth_curve(rng, start, ang, length, 3.0, 12.0, 15.0)
            d_pts, _ = rim.signed_distance(pts[:, 0], pts[:, 1])
            if d_pts.min() >= 6.0:
                break
        else:
            continue
        wdt = np.full(len(pts), rng.uniform(1.5, 4.0)) * (0.6 + 0.4 * np.sin(np.linspace(0, math.pi, len(pts))))
        stroke(feat, pts, wdt, rng.uniform(0.15, 0.40))
        kn = int(np.argmin(d_pts))
        distractors.append(("wrinkle", pts[0, 0], pts[0, 1], pts[-1, 0], pts[-1, 1], float(d_pts.min()),
                            pts[kn, 0], pts[kn, 1]))

    # Cracks.
    cracks = []
    crack_cov = np.zeros((H, W), np.float32)
    lips = np.zeros((H, W), np.float32)
    if has_cracks:
        n_cr = int(rng.integers(1, 7))
        used = []
        for _c in range(n_cr):
            for _try in range(40):
                phi0 = rng.uniform(0, TAU)
                p0 = rim_pt(phi0)
                if any(math.hypot(p0[0] - q[0], p0[1] - q[1]) < 0.25 * r1 for q in used):
                    continue
                nx, ny = rim.outward_normal(phi0)
                normal = math.atan2(ny, nx)
                if rng.random() < 0.3:
                    length = rng.uniform(10.0, 30.0)
                else:
                    length = rng.uniform(0.08, 0.70) * r1
                w0 = rng.uniform(2.0, 8.0) if length < 60 else rng.uniform(3.0, 8.0)
                if length < 40:
                    w0 = min(w0, max(2.0, 0.35 * length))
                blunt = rng.random() < 0.4
                head0 = normal + rng.uniform(-22, 22) * DEG
                cl = length - (0.0 if not blunt else 0.0)
                pts, t, hdg = smooth_curve(rng, p0, head0, cl, 1.0, 16.0, 18.0)
                # Width along the centre line.
                if blunt:
                    m = rng.uniform(0.2, 0.5)
                    wprof = w0 * (1.0 - m * t / cl)
                else:
                    pw = rng.uniform(0.6, 1.3)
                    wprof = w0 * (1.0 - t / cl) ** pw
                # Torn edges are ragged: the width wanders by up to ±25 % along the tear, and
                # the centre line jitters sideways by a fraction of a pixel.
                rough = rng.uniform(0.12, 0.30)
                wprof = wprof * np.clip(1.0 + rough * (0.6 * smooth_1d(rng, t, rng.uniform(2, 5))
                                                       + 0.8 * smooth_1d(rng, t, rng.uniform(8, 20))),
                                        0.4, 1.6)
                jit = rng.uniform(0.2, 0.8) * smooth_1d(rng, t, rng.uniform(10, 25)) * np.minimum(1.0, t / 5.0)
                pts = pts + jit[:, None] * np.stack([-np.sin(hdg), np.cos(hdg)], -1)
                wend = float(wprof[-1])
                tip = pts[-1].copy()
                if blunt:
                    tip = tip + 0.5 * wend * np.array([math.cos(hdg[-1]), math.sin(hdg[-1])])
                # Checks: roughly radial, stays outside the hole, stays in the frame, no crossing.
                if np.max(np.abs(wrap_deg((hdg - normal) / DEG))) > 30.0:
                    continue
                chord_dir = math.atan2(tip[1] - p0[1], tip[0] - p0[0])
                if abs(wrap_deg((chord_dir - normal) / DEG)) > 30.0:
                    continue
                d_pts, _ = rim.signed_distance(pts[1:, 0], pts[1:, 1])
                if d_pts.min() <= 0.0:
                    continue
                lo = 12.0
                if pts[:, 0].min() < lo or pts[:, 1].min() < lo or pts[:, 0].max() > W - 1 - lo \
                        or pts[:, 1].max() > H - 1 - lo:
                    continue
                if any(min(np.min(np.hypot(pts[:, 0] - q[0], pts[:, 1] - q[1]))
                           for q in other[::4]) < 12 for other in [c["pts"] for c in cracks]):
                    continue
                break
            else:
                continue
            used.append(p0)
            dark = rng.uniform(0.40, 0.95)
            # Stroke: extended back into the hole so it meets the rim at full width.
            ext = w0 + 3.0
            back = np.array([p0[0] - ext * math.cos(head0), p0[1] - ext * math.sin(head0)])
            spts = np.vstack([back[None, :], pts])
            swid = np.concatenate([[w0], wprof])
            # Darkness varies a little along the tear (blood, depth).
            cracks.append(dict(p0=p0, tip=tip, pts=np.vstack([pts, tip[None, :]]) if blunt else pts,
                               t=t, w=wprof, blunt=blunt, dark=dark, w0=w0, wend=wend,
                               head0=head0, normal=normal, phi0=phi0))
            stroke(crack_cov, spts, swid, dark)
            if rng.random() < 0.5:
                stroke(lips, spts, swid + rng.uniform(3.0, 7.0), rng.uniform(0.03, 0.08))
            # A small branch (not part of the truth) on some cracks.
            if rng.random() < 0.18 and length > 60:
                i0 = int(rng.uniform(0.3, 0.7) * (len(pts) - 1))
                bh = hdg[i0] + rng.choice([-1, 1]) * rng.uniform(25, 45) * DEG
                bl = rng.uniform(0.15, 0.35) * length
                bpts, bt, _ = smooth_curve(rng, pts[i0], bh, bl, 1.0, 10.0, 10.0)
                bw = 0.6 * wprof[i0] * (1.0 - bt / bl) ** 0.8
                stroke(crack_cov, bpts, bw, dark * 0.9)
                cracks[-1]["branch"] = True
                distractors.append(("branch", bpts[0, 0], bpts[0, 1], bpts[-1, 0], bpts[-1, 1],
                                    float(rim.signed_distance(bpts[:1, 0], bpts[:1, 1])[0][0]),
                                    bpts[0, 0], bpts[0, 1]))
    tissue *= 1.0 + lips
    # The tear's floor is not uniform.
    crack_cov *= np.clip(1.0 + 0.15 * fft_noise(rng, H, W, 1.0, fmax=0.05), 0.6, 1.2)
    np.maximum(feat, np.clip(crack_cov, 0, 1), out=feat)

    # ---- composite: tissue, features, hole -------------------------------------------------
    hole_tex = hole_lv * (1.0 + 0.05 * fft_noise(rng, H, W, 1.5, fmax=0.02)
                          + 0.015 * fft_noise(rng, H, W, 0.5, fmin=0.05))
    # The hole is a little darker deep inside than near its wall (bright-field).
    depth = np.clip(-sd / (0.5 * r1), 0, 1)
    hole_tex *= 1.0 - (0.25 if not darkfield else -0.05) * depth
    feat_lv = hole_lv
    lum_t = tissue * (1.0 - feat) + feat_lv * feat
    # Colour: the features take the hole's tint in proportion to their blend.
    rgb = (lum_t[..., None] * ((1 - feat)[..., None] * tint_t + feat[..., None] * tint_h))
    # Specular highlights inside the hole.
    spec = np.zeros((H, W), np.float32)
    for _ in range(int(rng.integers(1, 6))):
        for _try in range(20):
            rr = math.sqrt(rng.uniform(0, 0.8))
            ph = rng.uniform(0, TAU)
            hp = rim.point(np.array([ph]))[0]
            sx, sy = cx + rr * (hp[0] - cx), cy + rr * (hp[1] - cy)
            a = rng.uniform(2.0, 0.04 * r1 + 3)
            if rim.signed_distance(np.array([sx]), np.array([sy]))[0][0] < -(a + 0.1 * r1):
                break
        else:
            continue
        ellipse_blob(spec, sx, sy, a, a * rng.uniform(0.3, 1.0), rng.uniform(0, math.pi),
                     rng.uniform(0.4, 1.0), soft=rng.uniform(0.8, 3.0))
    spec_lv = min(0.98, max(tissue_lv, hole_lv) * rng.uniform(1.0, 1.25))
    hole_rgb = (hole_tex[..., None] * tint_h) * (1 - spec[..., None]) + spec[..., None] * spec_lv
    rgb = rgb * (1 - hole_cov[..., None]) + hole_rgb * hole_cov[..., None]

    # Hairs on top of everything, some across the hole.
    for _ in range(int(rng.choice([0, 0, 1, 1, 1, 2, 2, 3]))):
        if rng.random() < 0.5:   # across the hole
            through = (cx + rng.uniform(-0.6, 0.6) * r2, cy + rng.uniform(-0.6, 0.6) * r2)
        else:
            through = (rng.uniform(0, W), rng.uniform(0, H))
        ang = rng.uniform(0, math.pi)
        length = rng.uniform(0.5, 1.3) * math.hypot(W, H)
        start = (through[0] - 0.5 * length * math.cos(ang), through[1] - 0.5 * length * math.sin(ang))
        pts, _, _ = smooth_curve(rng, start, ang, length, 4.0, 14.0, 25.0)
        hw = rng.uniform(3.0, 11.0)
        cov = np.zeros((H, W), np.float32)
        stroke(cov, pts, np.full(len(pts), hw), 1.0)
        core = np.zeros((H, W), np.float32)
        stroke(core, pts, np.full(len(pts), max(1.0, 0.25 * hw)), 1.0)
        if darkfield:
            hair_lv = rng.uniform(0.55, 0.85)
        else:
            hair_lv = rng.uniform(0.18, 0.40) * tissue_lv
        hair_rgb = hair_lv * np.array([1.0, 0.82, 0.70], np.float32)
        shine = rng.uniform(0.0, 0.35)
        m = cov > 0
        cv, co = cov[m][:, None], core[m][:, None]
        rgb[m] = rgb[m] * (1 - cv) + cv * (hair_rgb + shine * co * (1 - hair_rgb))
        d_h, _ = rim.signed_distance(pts[:, 0], pts[:, 1])
        kn = int(np.argmin(np.abs(d_h)))
        distractors.append(("hair", pts[0, 0], pts[0, 1], pts[-1, 0], pts[-1, 1], float(d_h.min()),
                            pts[kn, 0], pts[kn, 1]))

    # Illumination: a tilt and vignetting, with a slight colour cast.
    vx, vy = rng.uniform(0.3, 0.7) * W, rng.uniform(0.3, 0.7) * H
    rr2 = ((xx - vx) ** 2 + (yy - vy) ** 2) / (0.25 * (W * W + H * H))
    gx, gy = rng.uniform(-0.12, 0.12), rng.uniform(-0.12, 0.12)
    illum = (1.0 - rng.uniform(0.05, 0.35) * rr2) * (1 + gx * (xx / W - 0.5) + gy * (yy / H - 0.5))
    cast = np.array([1.0, rng.uniform(0.97, 1.02), rng.uniform(0.96, 1.03)], np.float32)
    rgb = rgb * illum[..., None] * cast

    # Optics and sensor.
    blur = float(rng.uniform(0.8, 2.5))
    rgb = gaussian_blur(rgb, blur)
    noise_sd = rng.uniform(0.004, 0.015)
    shot = rng.uniform(0.0, 0.02)
    rgb = rgb + noise_sd * rng.standard_normal(rgb.shape).astype(np.float32) \
        + shot * np.sqrt(np.clip(rgb, 0, None)) * rng.standard_normal(rgb.shape).astype(np.float32)
    img = np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)
    png = rng.random() < 0.12
    quality = int(rng.integers(78, 96))

    # ---- truth ----------------------------------------------------------------------------
    truth_cracks = []
    for c in cracks:
        cpts = c["pts"]
        length = path_length(cpts)
        # Mean full width over the truth path: the profile, plus the round cap for a blunt end.
        tt = c["t"]
        wsum = float(np.trapezoid(c["w"], tt)) if hasattr(np, "trapezoid") else float(np.trapz(c["w"], tt))
        if c["blunt"]:
            rc = 0.5 * c["wend"]
            wsum += 0.5 * math.pi * rc * rc  # ∫ 2 sqrt(rc² - s²) ds over the cap
        truth_cracks.append(dict(x0=float(c["p0"][0]), y0=float(c["p0"][1]),
                                 x1=float(c["tip"][0]), y1=float(c["tip"][1]),
                                 length=length, width=wsum / length, blunt=c["blunt"],
                                 dark=c["dark"], pts=cpts, phi0=c["phi0"], normal=c["normal"],
                                 w0=c["w0"], branch=c.get("branch", False)))
    span = crack_span(rim, truth_cracks)
    info = dict(rim=rim, area=rim.area(), cracks=truth_cracks, span=span, blur=blur,
                darkfield=darkfield, ring=ring_info, png=png, quality=quality,
                distractors=distractors, hole_cov=hole_cov, crack_cov=crack_cov,
                noise=noise_sd)
    return img, info


def crack_span(rim, cracks):
    """The damage's largest extent through the hole (see README)."""
    base = Rim(rim.cx, rim.cy, rim.r1, rim.r2, rim.theta, [])
    ell = base.point(np.linspace(0, TAU, 4096, endpoint=False))
    best = 2.0 * rim.r1
    tips = [np.array([c["x1"], c["y1"]]) for c in cracks]
    for t in tips:
        best = max(best, float(np.max(np.hypot(ell[:, 0] - t[0], ell[:, 1] - t[1]))))
    for i in range(len(tips)):
        for j in range(i + 1, len(tips)):
            if segment_through_ellipse(rim, tips[i], tips[j]):
                best = max(best, float(np.hypot(*(tips[i] - tips[j]))))
    return best


def segment_through_ellipse(rim, p, q):
    """Does the segment p–q pass through the base ellipse's interior?"""
    u0, v0 = rim.local(p[0], p[1])
    u1, v1 = rim.local(q[0], q[1])
    a0, b0 = u0 / rim.r1, v0 / rim.r2
    a1, b1 = u1 / rim.r1, v1 / rim.r2
    da, db = a1 - a0, b1 - b0
    l2 = da * da + db * db
    t = 0.0 if l2 == 0 else min(1.0, max(0.0, -(a0 * da + b0 * db) / l2))
    return math.hypot(a0 + t * da, b0 + t * db) < 1.0


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------

COLUMNS = ["file", "center_x_px", "center_y_px", "r1_px", "r2_px", "angle_deg", "area_px2",
           "crack_count", "crack_length_px", "crack_span_px", "cracks", "blur_px", "tier"]


def crack_cell(cracks):
    return ";".join("%.2f %.2f %.2f %.2f %.2f %.2f" % (c["x0"], c["y0"], c["x1"], c["y1"],
                                                       c["length"], c["width"]) for c in cracks)


def truth_row(name, info):
    rim = info["rim"]
    return {
        "file": name,
        "center_x_px": "%.4f" % rim.cx,
        "center_y_px": "%.4f" % rim.cy,
        "r1_px": "%.4f" % rim.r1,
        "r2_px": "%.4f" % rim.r2,
        "angle_deg": "%.4f" % ((rim.theta / DEG) % 180.0),
        "area_px2": "%.2f" % info["area"],
        "crack_count": str(len(info["cracks"])),
        "crack_length_px": "%.2f" % sum(c["length"] for c in info["cracks"]),
        "crack_span_px": "%.2f" % info["span"],
        "cracks": crack_cell(info["cracks"]),
        "blur_px": "%.3f" % info["blur"],
        "tier": "cracks" if info["cracks"] else "no_cracks",
    }


def save_image(img, path_stem, info):
    if info["png"]:
        path = path_stem.with_suffix(".png")
        Image.fromarray(img).save(path, optimize=False, compress_level=6)
    else:
        path = path_stem.with_suffix(".jpg")
        Image.fromarray(img).save(path, quality=info["quality"], subsampling=0 if info["quality"] >= 90 else 2)
    return path


README_TEXT = """# Crack frames: needle holes in skin with radial cracks

Made by `benches/crack_frames.py --count {count} --seed {seed} --size {size}` (numpy + pillow),
an independent generator: it shares no code or constants with `orifice synth`. Every random
choice is seeded by (seed, frame index, size), so the same command makes the same frames.

## Pixel convention

Pixel (row i, column j) has its centre at x = j, y = i (x right, y down; (0,0) is the centre of
the top-left pixel). Angles run from +x towards +y. `angle_deg` is the direction of r1, in
[0, 180). All lengths are in px.

## What a frame contains (everything varies per frame)

- **Tissue**: bright, pink-beige skin (bright-field) with multi-scale smooth texture (three
  noise bands: broad mottling, mid grain, fine cellular grain); a network of 2–3 families of faint,
  fragmented, wandering skin lines (5–14 % contrast) that flatten out in the compressed tissue
  right at the rim; 15–60 small dark pores/follicles, plus 2–6 close to the rim (6–40 px
  outside it); a tilt and vignetting of the illumination and a slight colour cast.
- **The hole**: r1 = 20–45 % of the frame height, r2/r1 = 0.6–1, any angle, anywhere with a
  margin of ≥ max(30 px, 5 % of the height). Dark (bright-field), or bright on darker tissue in
  about 15 % of the frames (dark-field). Its interior has low texture, is a little darker deep
  inside, and has 1–5 soft specular highlights that do not touch the rim. The tissue darkens
  slightly where it bends into the wall. In about half the frames there is a brighter ring of
  compressed tissue just outside the rim (offset 0–4 % of r1, width 2.5–10 % of r1).
- **The rim** is s(φ)·(r1 cos φ, r2 sin φ), rotated by the angle and shifted to the centre,
  with s(φ) = 1 + Σ ε_k sin(kφ + ψ_k) over 1–4 harmonics k in 3..10 and Σ ε_k = 0.4–2.5 %,
  φ the ellipse's parametric angle.
- **Cracks** (tier `cracks`, 75 % of the frames: the kinds of frame follow low-discrepancy
  sequences of the index, so any run of frames has close to 75 % with cracks, 15 % dark-field
  and 50 % with a ring): 1–6 radial tears. Each starts ON the rim
  (its centre line leaves the rim at a random point) and runs out into the tissue as a smooth
  random curve whose direction stays within ±30° of the rim's outward normal everywhere (the
  start within ±22°). Length 8–70 % of r1, or 10–30 px for about 30 % of them. Nominal full
  width at the rim 2–8 px (3–8 px for cracks of 60 px or more, at most 35 % of the length for
  short ones); the edges are ragged: the width wanders by ±12–30 % along the tear, at two
  scales, and the centre line jitters sideways by a fraction of a pixel. Two tip shapes: a **wedge** (about
  60 %), whose width falls as (1 − t/L)^p, p = 0.6–1.3, to zero at the tip, and a **blunt**
  end (about 40 %), whose width falls only by 20–50 % along the crack and which ends in a round
  cap. The tear's level is 40–95 % of the way from the tissue's level to the hole's (then
  modulated ±15 % by a smooth texture along it), in the hole's tint; about half the cracks have
  faint brighter lips (3–8 %) along both edges. Cracks start ≥ 0.25·r1 apart along the rim,
  keep ≥ 12 px from each other and ≥ 12 px from the frame's edge. About 18 % of the cracks longer than 60 px have a small **branch** (15–35 %
  of the crack's length, 25–45° off it, starting 30–70 % along it).
- **Distractors that are not cracks**: wrinkles near the rim (0–3 per frame, 1.5–4 px wide,
  stronger than the skin lines, mostly tangential, some crossing near the rim at up to ±70° off
  tangential, never closer than 6 px to the rim), pores close to the rim, the skin-line network,
  crack branches, and hairs (3–11 px wide, long smooth curves across the frame, half of
  them aimed through the hole (0–3 per frame, most often 1), drawn over everything, dark in bright-field and light in
  dark-field, with a faint shine). Tier `no_cracks` frames have none at all.
  `distractors.csv` lists them (kind, end points, the closest approach to the rim in px, a
  negative value meaning it crosses the hole, and the point of that closest approach).
  `crack_details.csv` gives per crack its tip shape, darkness (0.4–0.95), width at the rim,
  whether it has a branch, and `peak_contrast`: darkness × erf(w / (2√2·σ)), the depth of the
  blurred tear at its mean width w as a share of the tissue-to-hole step, for diagnosing misses.
- **Optics**: Gaussian blur σ = 0.8–2.5 px (`blur_px`), Gaussian read noise plus shot noise,
  8-bit; JPEG quality 78–95 (about 88 % of the frames) or PNG.

## truth.csv

One row per frame:

| column | meaning |
|---|---|
| `file` | path relative to this folder |
| `center_x_px`, `center_y_px`, `r1_px`, `r2_px`, `angle_deg` | the **base ellipse** |
| `area_px2` | the exact area enclosed by the irregular rim, r1·r2·½∫s(φ)²dφ (equal to the shoelace area of a dense polygon of the rim) |
| `crack_count` | number of cracks (branches not counted) |
| `crack_length_px` | sum of the cracks' lengths |
| `crack_span_px` | the damage's largest extent through the hole: the largest of 2·r1, the distance from each tip to the farthest point of the base ellipse, and the tip-to-tip distance of every two cracks whose straight segment passes through the base ellipse's interior |
| `cracks` | per crack `x0 y0 x1 y1 length_px width_px` (two decimals, space-separated), cracks separated by `;`, empty for none: the same cell as orifice's `measurements.csv` |
| `blur_px` | the Gaussian blur σ |
| `tier` | `cracks` or `no_cracks` |

**The base ellipse and the least-squares ellipse.** The lobes (k ≥ 3) are made orthogonal, in
arc length, to the normal displacements of the ellipse's five parameters (centre, r1, r2,
angle): for a circle they already are; for an eccentric ellipse a tiny k = 0..2 term
(≈ ε·e², far below a pixel) is subtracted from s(φ). So the orthogonal-distance least-squares
ellipse of the rim is the base ellipse, to first order in ε. `area_px2` is the exact area of
the rim itself, not π·r1·r2 (they differ by the lobes' second-order term).

**Per crack:**
- *start* (`x0 y0`): the point where the crack's centre line leaves the rim (exactly on it);
- *tip* (`x1 y1`): where the tear ends: for a wedge, the end of the centre line, where the width
  has fallen to zero; for a blunt end, the far end of the round cap, i.e. the centre line's end
  plus half the end width along the final direction (the point where the dark tear stops);
- *length*: the path length of the centre line from start to tip (for a blunt end, including
  the cap's radius); always ≥ the start-to-tip chord;
- *width*: the mean full width along that path (the width profile integrated over the path,
  the cap counted as a half disc, divided by the length).
Branches are not in the truth: the crack's length, tip and width are those of its main tear.

Note: in the image the tip of a wedge fades out under the blur, so a detector that stops where
the tear is no longer visible will measure it somewhat short; that is the image's information
limit, not an error of the truth.
"""


def save_preview(img, info, path, scale=0.5):
    """A downscaled PNG with the truth drawn on it: the base ellipse (cyan), each crack's centre
    line (green) from its start (yellow) to its tip (red), and the distractors' closest
    approach to the rim (blue: wrinkles, hairs, pores; magenta: branches)."""
    from PIL import ImageDraw
    im = Image.fromarray(img).convert("RGB")
    w, h = im.size
    im = im.resize((max(1, int(w * scale)), max(1, int(h * scale))), Image.BILINEAR)
    dr = ImageDraw.Draw(im)
    rim = info["rim"]
    base = Rim(rim.cx, rim.cy, rim.r1, rim.r2, rim.theta, [])
    ell = base.point(np.linspace(0, TAU, 720)) * scale
    dr.line([tuple(p) for p in ell], fill=(0, 220, 255), width=1)
    for c in info["cracks"]:
        pts = c["pts"] * scale
        dr.line([tuple(p) for p in pts], fill=(0, 255, 0), width=1)
        for (x, y), col in (((c["x0"], c["y0"]), (255, 255, 0)), ((c["x1"], c["y1"]), (255, 0, 0))):
            dr.ellipse([x * scale - 2, y * scale - 2, x * scale + 2, y * scale + 2], outline=col)
    for kind, x0, y0, x1, y1, clear, nx, ny in info["distractors"]:
        col = (255, 0, 255) if kind == "branch" else (60, 120, 255)
        dr.rectangle([nx * scale - 3, ny * scale - 3, nx * scale + 3, ny * scale + 3], outline=col)
    im.save(path)


def generate(out, count, seed, width, height, quiet=False, preview=False):
    out = Path(out)
    holes = out / "holes"
    if holes.exists():
        shutil.rmtree(holes)
    holes.mkdir(parents=True)
    rows, drows, crows = [], [], []
    t0 = time.perf_counter()
    for i in range(count):
        img, info = make_frame(seed, i, width, height)
        path = save_image(img, holes / ("crack_%03d" % i), info)
        name = "holes/" + path.name
        rows.append(truth_row(name, info))
        if preview:
            (out / "preview").mkdir(exist_ok=True)
            save_preview(img, info, out / "preview" / (path.stem + ".png"))
        for kind, x0, y0, x1, y1, clear, nx, ny in info["distractors"]:
            drows.append(dict(file=name, kind=kind, x0="%.2f" % x0, y0="%.2f" % y0,
                              x1="%.2f" % x1, y1="%.2f" % y1, rim_clearance_px="%.2f" % clear,
                              near_x="%.2f" % nx, near_y="%.2f" % ny))
        for k, c in enumerate(info["cracks"]):
            crows.append(dict(file=name, index=k, tip="blunt" if c["blunt"] else "wedge",
                              darkness="%.3f" % c["dark"], width_at_rim_px="%.2f" % c["w0"],
                              length_px="%.2f" % c["length"], width_px="%.2f" % c["width"],
                              has_branch=int(c.get("branch", False)),
                              peak_contrast="%.3f" % (c["dark"] * math.erf(
                                  c["width"] / (2 * math.sqrt(2) * info["blur"])))))
        if not quiet:
            print("%s  cracks=%d  %.1fs" % (name, len(info["cracks"]), time.perf_counter() - t0),
                  flush=True)
    with open(out / "truth.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    with open(out / "distractors.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["file", "kind", "x0", "y0", "x1", "y1", "rim_clearance_px",
                                          "near_x", "near_y"])
        w.writeheader()
        w.writerows(drows)
    with open(out / "crack_details.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["file", "index", "tip", "darkness", "width_at_rim_px",
                                          "length_px", "width_px", "has_branch", "peak_contrast"])
        w.writeheader()
        w.writerows(crows)
    (out / "README.md").write_text(README_TEXT.format(count=count, seed=seed, size="%dx%d" % (width, height)))
    return rows


# --------------------------------------------------------------------------------------------
# Self-check
# --------------------------------------------------------------------------------------------

def self_check(seed, frames, width, height):
    failures = []
    n_cracks = 0
    for i in range(frames):
        img, info = make_frame(seed, i, width, height)
        rim = info["rim"]
        poly = rim.polygon(16384)
        # Area: exact formula vs shoelace vs the rendered coverage and a 0.5-threshold count.
        xs, ys = poly[:, 0], poly[:, 1]
        shoelace = 0.5 * abs(float(np.dot(xs, np.roll(ys, -1)) - np.dot(ys, np.roll(xs, -1))))
        cov = info["hole_cov"]
        cov_sum = float(cov.sum())
        count = float((cov >= 0.5).sum())
        for label, val in (("shoelace", shoelace), ("coverage", cov_sum), ("pixel count", count)):
            err = abs(val - info["area"]) / info["area"]
            if err > 0.005:
                failures.append("frame %d: area %s %.1f vs truth %.1f (%.3f %%)"
                                % (i, label, val, info["area"], 100 * err))
        # The least-squares ellipse of the rim is the base ellipse (to first order in eps).
        phi = np.linspace(0, TAU, 4096, endpoint=False)
        pts = rim.point(phi)
        seg = np.hypot(*(np.roll(pts, -1, 0) - pts).T)
        fit = fit_ellipse_odr(pts, seg, (rim.cx, rim.cy, rim.r1, rim.r2, rim.theta))
        dev = max(abs(fit[0] - rim.cx), abs(fit[1] - rim.cy), abs(fit[2] - rim.r1), abs(fit[3] - rim.r2))
        eps = float(np.sum(np.hypot(rim.a[3:], rim.b[3:])))
        if dev > max(0.05, 2 * eps * eps * rim.r1):
            failures.append("frame %d: least-squares ellipse %.3f px from the base ellipse" % (i, dev))
        fit_note = "LS ellipse within %.3f px" % dev
        if rim.residual > 1e-9:
            failures.append("frame %d: lobes not orthogonal to the ellipse's variations (%.2e)"
                            % (i, rim.residual))
        # Cracks.
        for k, c in enumerate(info["cracks"]):
            n_cracks += 1
            p0 = np.array([c["x0"], c["y0"]])
            d = dist_to_polyline(p0, poly)
            if d > 0.5:
                failures.append("frame %d crack %d: start %.2f px off the rim" % (i, k, d))
            chord = math.hypot(c["x1"] - c["x0"], c["y1"] - c["y0"])
            if c["length"] < chord - 1e-6:
                failures.append("frame %d crack %d: length %.2f < chord %.2f" % (i, k, c["length"], chord))
            if c["length"] > 1.25 * chord + 1:
                failures.append("frame %d crack %d: length %.2f ≫ chord %.2f (not gently curved)"
                                % (i, k, c["length"], chord))
            dirn = math.atan2(c["y1"] - c["y0"], c["x1"] - c["x0"])
            if abs(wrap_deg((dirn - c["normal"]) / DEG)) > 30.0:
                failures.append("frame %d crack %d: not radial" % (i, k))
            # The crack is drawn where the truth says: dark along the centre line near the start,
            # nothing of it beyond the tip.
            pts = c["pts"]
            j = min(len(pts) - 1, 3)
            yi, xi = int(round(pts[j, 1])), int(round(pts[j, 0]))
            if info["crack_cov"][yi, xi] < 0.3 * c["dark"]:
                failures.append("frame %d crack %d: not drawn at its start" % (i, k))
            hd = math.atan2(pts[-1, 1] - pts[-2, 1], pts[-1, 0] - pts[-2, 0])
            bx, by = c["x1"] + 3 * math.cos(hd), c["y1"] + 3 * math.sin(hd)
            if 0 <= int(round(by)) < height and 0 <= int(round(bx)) < width:
                near_other = any(math.hypot(bx - o["x1"], by - o["y1"]) < 15 for o in info["cracks"] if o is not c)
                if not near_other and info["crack_cov"][int(round(by)), int(round(bx))] > 0.05:
                    # A branch may pass there; only count it when no branch is listed.
                    if not any(kd == "branch" for kd, *_ in info["distractors"]):
                        failures.append("frame %d crack %d: drawn beyond its tip" % (i, k))
        # Distractors are not in the truth: every truth crack is a crack object, and no
        # distractor starts on the rim or coincides with a listed crack.
        starts = [(c["x0"], c["y0"]) for c in info["cracks"]]
        for kind, x0, y0, x1, y1, clear, _nx, _ny in info["distractors"]:
            for sx, sy in starts:
                for ex, ey in ((x0, y0), (x1, y1)):
                    if kind != "branch" and math.hypot(ex - sx, ey - sy) < 3:
                        failures.append("frame %d: %s ends at a listed crack's start" % (i, kind))
            if kind in ("wrinkle", "pore_near_rim") and clear < 5.9:
                failures.append("frame %d: %s within %.1f px of the rim" % (i, kind, clear))
        # The cell round-trips.
        cell = crack_cell(info["cracks"])
        parsed = [list(map(float, part.split())) for part in cell.split(";")] if cell else []
        if len(parsed) != len(info["cracks"]) or any(len(p) != 6 for p in parsed):
            failures.append("frame %d: cracks cell does not parse" % i)
        # Span: at least 2 r1, and at least each tip's distance to the hole's far side.
        if info["span"] < 2 * rim.r1 - 1e-9:
            failures.append("frame %d: span below 2 r1" % i)
        print("frame %d: %d cracks, %d distractors, area %.0f px² (coverage %+.3f %%, count %+.3f %%), %s"
              % (i, len(info["cracks"]), len(info["distractors"]), info["area"],
                 100 * (cov_sum / info["area"] - 1), 100 * (count / info["area"] - 1), fit_note))
    # Span on a hand case: two opposite cracks on a circle of radius 100 at the origin.
    circ = Rim(0.0, 0.0, 100.0, 100.0, 0.0, [])
    hand = [dict(x0=100, y0=0, x1=130, y1=0), dict(x0=-100, y0=0, x1=-120, y1=0)]
    sp = crack_span(circ, hand)
    if abs(sp - 250.0) > 0.01:
        failures.append("span hand case: %.3f, expected 250" % sp)
    one = crack_span(circ, hand[:1])
    if abs(one - 230.0) > 0.01:
        failures.append("span one-crack case: %.3f, expected 230" % one)
    side = crack_span(circ, [dict(x0=100, y0=0, x1=130, y1=0), dict(x0=0, y0=100, x1=0, y1=130)])
    if abs(side - 230.0) > 0.01:  # the tip-to-tip segment misses the interior
        failures.append("span side case: %.3f, expected 230" % side)
    print("%d frames, %d cracks checked" % (frames, n_cracks))
    if failures:
        for f in failures:
            print("FAIL:", f)
        print("self-check: %d passed, %d failed" % (0, len(failures)))
        return 1
    print("self-check: ok")
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, help="output folder")
    ap.add_argument("--count", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--size", default="1600x1200", help="WxH in px")
    ap.add_argument("--self-check", action="store_true", help="render a few frames and verify the truth")
    ap.add_argument("--check-frames", type=int, default=8, help="frames rendered by --self-check")
    ap.add_argument("--preview", action="store_true",
                    help="also write DIR/preview/*.png: half-size frames with the truth drawn on them")
    args = ap.parse_args()
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        ap.error("--size must be WxH, e.g. 1600x1200")
    if width < 200 or height < 150:
        ap.error("--size must be at least 200x150")
    if args.self_check:
        sys.exit(self_check(args.seed, args.check_frames, width, height))
    if not args.out:
        ap.error("--out is required (or --self-check)")
    t = time.perf_counter()
    rows = generate(args.out, args.count, args.seed, width, height, preview=args.preview)
    n = sum(int(r["crack_count"]) for r in rows)
    print("wrote %d frames (%d with cracks, %d cracks) to %s in %.1f s"
          % (len(rows), sum(r["tier"] == "cracks" for r in rows), n, args.out, time.perf_counter() - t))


if __name__ == "__main__":
    main()
