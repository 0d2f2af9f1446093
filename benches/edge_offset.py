#!/usr/bin/env python3
"""Where a frame's own edge lies against its truth ellipse: a check of the truth, not of orifice.

    python3 benches/edge_offset.py SET [--measured OUT/measurements.csv] [--normals 1440]
    python3 benches/edge_offset.py --self-check

SET is a folder with `truth.csv` (columns file, center_x_px, center_y_px, r1_px, r2_px,
angle_deg; psf_px is printed when present), as in the validation folders and
benches/crack_frames.py's output. For every frame the grey levels are read along normals of the
truth ellipse, evenly in its parameter. Each normal's gradient maximum (after a 1 px Gaussian)
gives a rough rim offset; harmonics 1-12 of those offsets are the centre's shift and the rim's
lobes. The profiles are aligned on that smooth rim, but not on its mean offset, and averaged,
which leaves a profile whose blur is the frame's own. A blurred step (an error function with
free levels) fitted to it within 6 px of the rim gives the edge's mean offset from the truth
ellipse (x0, px, outwards positive), its blur (sigma) and how well a symmetric blurred step
describes it (rms, share of the contrast). For a colour frame the
same is done on each channel as well.

A blurred step's centre is its boundary whichever sub-pixel method reads it, so x0 is where the
image itself puts the rim: 2*x0/sqrt(r1*r2) is the area error that any edge-based measurement
carries against that truth. With --measured, orifice's mean radial offset, sqrt(r1*r2) of its
ellipse minus the truth's, is printed beside it.

Needs numpy and pillow (see benchdeps.py). Reads nothing of orifice's code.
Pixel convention: pixel (row i, column j) has its centre at x = j, y = i.
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchdeps  # noqa: E402

benchdeps.ensure(__file__, ["numpy", "PIL"], ["numpy", "pillow"])

import csv  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402

import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

STEP_PX = 0.1
REACH_PX = 16.0
SMOOTH_PX = 1.0
HARMONICS = 12
# The step, its two levels free, is fitted within FIT_PX of the rim: that holds a blur of
# 2.5 px to 2.4 sigmas and stays on the near side of a bright ring of compressed tissue, whose
# own fall further out is not part of the step.
FIT_PX = 6.0

erf = np.vectorize(math.erf)


def bilinear(img, x, y):
    h, w = img.shape
    x = np.clip(x, 0, w - 1.001)
    y = np.clip(y, 0, h - 1.001)
    x0 = np.floor(x).astype(int)
    y0 = np.floor(y).astype(int)
    fx = x - x0
    fy = y - y0
    a = img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx
    b = img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx
    return a * (1 - fy) + b * fy


def gaussian_smooth(p, sigma_samples):
    r = int(math.ceil(4 * sigma_samples))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_samples) ** 2)
    k /= k.sum()
    padded = np.pad(p, r, mode="edge")
    return np.convolve(padded, k, mode="valid")


def gradient_max(p):
    d = np.gradient(gaussian_smooth(p, SMOOTH_PX / STEP_PX))
    j = int(np.argmax(d))
    if j == 0 or j == len(d) - 1:
        return None
    a, b, c = d[j - 1], d[j], d[j + 1]
    den = a - 2 * b + c
    delta = 0.5 * (a - c) / den if den < 0 else 0.0
    return (j + delta) * STEP_PX - REACH_PX


def fit_step(x, y, sigma0):
    """Least squares of y = lo + (hi - lo) (1 + erf((x - x0) / (sqrt2 sigma))) / 2 by
    Gauss-Newton; returns x0, sigma and the rms residual as a share of hi - lo."""
    x0, s = 0.0, max(sigma0, 0.5)
    lo, hi = float(y[0]), float(y[-1])
    for _ in range(100):
        u = (x - x0) / (math.sqrt(2) * s)
        step = 0.5 * (1 + erf(u))
        g = np.exp(-u * u) / math.sqrt(math.pi) * (hi - lo)
        J = np.vstack([-g / (math.sqrt(2) * s), -g * u / s, 1 - step, step]).T
        r = y - (lo + (hi - lo) * step)
        d = np.linalg.lstsq(J, r, rcond=None)[0]
        x0, s, lo, hi = x0 + d[0], max(s + d[1], 0.2), lo + d[2], hi + d[3]
        if abs(d[0]) < 1e-7 and abs(d[1]) < 1e-7:
            break
    u = (x - x0) / (math.sqrt(2) * s)
    r = y - (lo + (hi - lo) * 0.5 * (1 + erf(u)))
    return x0, s, float(np.sqrt(np.mean(r * r)) / abs(hi - lo))


def edge_of(img, t, normals, sigma0):
    cx, cy = float(t["center_x_px"]), float(t["center_y_px"])
    a, b = float(t["r1_px"]), float(t["r2_px"])
    th = math.radians(float(t["angle_deg"]))
    c, s = math.cos(th), math.sin(th)
    ts = np.linspace(0, 2 * math.pi, normals, endpoint=False)
    ds = np.arange(-REACH_PX, REACH_PX + 1e-9, STEP_PX)
    ex, ey = a * np.cos(ts), b * np.sin(ts)
    nx, ny = b * np.cos(ts), a * np.sin(ts)
    nn = np.hypot(nx, ny)
    nx, ny = nx / nn, ny / nn
    lx = ex[:, None] + nx[:, None] * ds
    ly = ey[:, None] + ny[:, None] * ds
    profiles = bilinear(img, cx + c * lx - s * ly, cy + s * lx + c * ly)
    offsets = [gradient_max(p) for p in profiles]
    keep = np.array([o is not None for o in offsets])
    off = np.array([o for o in offsets if o is not None])
    cols = [np.ones(len(ts))]
    for k in range(1, HARMONICS + 1):
        cols += [np.sin(k * ts), np.cos(k * ts)]
    X = np.vstack(cols).T
    coef = np.linalg.lstsq(X[keep], off, rcond=None)[0]
    smooth = X[:, 1:] @ coef[1:]
    grid = np.arange(-REACH_PX + 3, REACH_PX - 3 + 1e-9, STEP_PX)
    aligned = np.array([np.interp(grid + smooth[i], ds, profiles[i]) for i in range(len(ts))])
    mean = aligned[keep].mean(axis=0)
    sel = np.abs(grid) < FIT_PX
    x0, sigma, rms = fit_step(grid[sel], mean[sel], sigma0)
    return x0, sigma, rms, math.sqrt(a * b)


def self_check():
    """A lobed disc whose blurred step is centred `shift` px outside its stated circle must read
    x0 = shift: the check that the alignment and the fit add no offset of their own."""
    rng = np.random.default_rng(7)
    size, r, sigma = 480, 180.0, 1.8
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    cx, cy = 241.3, 238.6
    phi = np.arctan2(yy - cy, xx - cx)
    rim = r * (1 + 0.012 * np.sin(5 * phi + 0.4) + 0.006 * np.sin(3 * phi + 2.0))
    truth = dict(center_x_px=cx, center_y_px=cy, r1_px=r, r2_px=r, angle_deg=0.0)
    for shift in (0.0, 0.2, -0.15):
        d = (np.hypot(xx - cx, yy - cy) - rim - shift) / (math.sqrt(2) * sigma)
        img = 40 + 120 * 0.5 * (1 + erf(d)) + rng.normal(0, 2.0, d.shape)
        x0, s, _, _ = edge_of(img, truth, 720, sigma)
        if abs(x0 - shift) > 0.02 or abs(s - sigma) > 0.15:
            sys.exit("self-check failed: shift %+.3f read as %+.3f px (sigma %.2f read %.2f)"
                     % (shift, x0, sigma, s))
        print("shift %+.3f px read as %+.3f px, sigma %.2f read %.2f" % (shift, x0, sigma, s))
    print("self-check: ok")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("set", type=Path, nargs="?", help="folder with truth.csv")
    ap.add_argument("--measured", type=Path, help="orifice's measurements.csv of the same frames")
    ap.add_argument("--normals", type=int, default=1440)
    ap.add_argument("--self-check", action="store_true",
                    help="check the method on rendered lobed discs and exit")
    args = ap.parse_args()
    if args.self_check:
        return self_check()
    if args.set is None:
        ap.error("a SET folder is needed (or --self-check)")
    truth = list(csv.DictReader(open(args.set / "truth.csv", newline="")))
    measured = {}
    if args.measured:
        for m in csv.DictReader(open(args.measured, newline="")):
            if m.get("r1_px") and m.get("r2_px"):
                measured[m["file"].replace("\\", "/")] = m
    image_pct, orifice_pct, diff = [], [], []
    for t in truth:
        path = args.set / t["file"]
        try:
            im = Image.open(path)
            im.load()
        except OSError as e:
            sys.exit("edge_offset.py: cannot read %s: %s" % (path, e))
        psf = float(t["psf_px"]) if t.get("psf_px") else None
        sigma0 = psf or 1.5
        chans = [("grey", np.asarray(im.convert("L"), dtype=float))]
        if im.mode in ("RGB", "RGBA", "CMYK", "YCbCr"):
            rgb = np.asarray(im.convert("RGB"), dtype=float)
            chans += [(n, rgb[..., i]) for i, n in enumerate("RGB")]
        cells = []
        for name, img in chans:
            x0, sigma, rms, r = edge_of(img, t, args.normals, sigma0)
            if name == "grey":
                grey = (x0, sigma, rms, r)
            cells.append("%s %+.3f" % (name, x0))
        x0, sigma, rms, r = grey
        line = "%-28s x0 %+.3f px  sigma %.2f px%s  rms %.2f %%  area %+.3f %%" % (
            t["file"][-28:], x0, sigma, "" if psf is None else " (psf %.2f)" % psf, 100 * rms,
            200 * x0 / r)
        image_pct.append(200 * x0 / r)
        m = next((v for k, v in measured.items() if k.endswith(t["file"]) or t["file"].endswith(k)),
                 None)
        if m is not None:
            dr = math.sqrt(float(m["r1_px"]) * float(m["r2_px"])) - r
            orifice_pct.append(200 * dr / r)
            diff.append(200 * dr / r - 200 * x0 / r)
            line += "  | orifice %+.3f px (%+.3f %%)" % (dr, 200 * dr / r)
        if len(cells) > 1:
            line += "  | " + ", ".join(cells[1:])
        print(line, flush=True)
    print("image's own edge, area against the truth: median %+.3f %%, range %+.3f to %+.3f %%"
          % (statistics.median(image_pct), min(image_pct), max(image_pct)))
    if orifice_pct:
        print("orifice's area against the truth: median %+.3f %%; against the image's own edge: "
              "median %+.3f %%, range %+.3f to %+.3f %%"
              % (statistics.median(orifice_pct), statistics.median(diff), min(diff), max(diff)))


if __name__ == "__main__":
    main()
