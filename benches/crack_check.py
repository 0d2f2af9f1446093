#!/usr/bin/env python3
"""Score `orifice measure`'s cracks (and hole) against benches/crack_frames.py's truth.

    python3 benches/crack_frames.py --out /tmp/cf --count 40 --seed 1
    orifice measure /tmp/cf/holes --out /tmp/cf-out --no-report
    python3 benches/crack_check.py /tmp/cf /tmp/cf-out [--worst 8]

A found crack matches a true one when its start lies within max(4 px, 3 % of r1) of the true
start, measured along the rim (both projected on the true base ellipse), and its direction
(start to tip) is within 25° of the true one; pairs are matched greedily, best first, one to
one. Prints the share of true cracks found, false cracks per 10 frames, the median |length
error| (% and px) and the share within 5 % or 2 px, the crack span error, the hole's area
error (the rim's own area vs `area_px2`, and the ellipse's π·r1·r2 vs the truth's) for frames
with and without cracks, and the frames that fail most, with the distractor nearest to each
false crack.
Standard library only; reads nothing of orifice's code.
"""

import argparse
import csv
import math
import statistics
import sys
from pathlib import Path


def cell(text):
    text = (text or "").strip()
    if not text:
        return []
    out = []
    for part in text.split(";"):
        v = [float(x) for x in part.split()]
        if len(v) != 6:
            raise ValueError("bad crack cell part %r" % part)
        out.append(dict(x0=v[0], y0=v[1], x1=v[2], y1=v[3], length=v[4], width=v[5]))
    return out


class Ellipse:
    def __init__(self, row):
        self.cx, self.cy = float(row["center_x_px"]), float(row["center_y_px"])
        self.r1, self.r2 = float(row["r1_px"]), float(row["r2_px"])
        t = math.radians(float(row["angle_deg"]))
        self.c, self.s = math.cos(t), math.sin(t)

    def phi(self, x, y):
        dx, dy = x - self.cx, y - self.cy
        u, v = dx * self.c + dy * self.s, -dx * self.s + dy * self.c
        return math.atan2(v / self.r2, u / self.r1)

    def arc(self, pa, pb, steps=200):
        """Arc length along the ellipse between parametric angles, the shorter way."""
        d = (pb - pa + math.pi) % (2 * math.pi) - math.pi
        tot = 0.0
        for i in range(steps):
            p = pa + d * (i + 0.5) / steps
            tot += math.hypot(self.r1 * math.sin(p), self.r2 * math.cos(p)) * abs(d) / steps
        return tot


def direction(c):
    return math.degrees(math.atan2(c["y1"] - c["y0"], c["x1"] - c["x0"]))


def adiff(a, b):
    return abs((a - b + 180.0) % 360.0 - 180.0)


def match(ell, truth, found):
    tol = max(4.0, 0.03 * ell.r1)
    cands = []
    for i, t in enumerate(truth):
        pt = ell.phi(t["x0"], t["y0"])
        for j, f in enumerate(found):
            along = ell.arc(pt, ell.phi(f["x0"], f["y0"]))
            ang = adiff(direction(t), direction(f))
            if along <= tol and ang <= 25.0:
                cands.append((along / tol + ang / 25.0, i, j, along, ang))
    cands.sort()
    ti, fj, pairs = set(), set(), []
    for _, i, j, along, ang in cands:
        if i in ti or j in fj:
            continue
        ti.add(i)
        fj.add(j)
        pairs.append((i, j, along, ang))
    return pairs


def pct(xs, q):
    if not xs:
        return float("nan")
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


def med(xs):
    return statistics.median(xs) if xs else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("frames", type=Path, help="crack_frames.py's --out folder (truth.csv)")
    ap.add_argument("out", type=Path, help="orifice measure's --out folder (measurements.csv)")
    ap.add_argument("--worst", type=int, default=8, help="frames to list")
    args = ap.parse_args()

    truth = {Path(r["file"]).name: r for r in csv.DictReader(open(args.frames / "truth.csv"))}
    meas = {Path(r["file"]).name: r for r in csv.DictReader(open(args.out / "measurements.csv"))}
    distr = {}
    if (args.frames / "distractors.csv").exists():
        for r in csv.DictReader(open(args.frames / "distractors.csv")):
            distr.setdefault(Path(r["file"]).name, []).append(r)
    details = {}
    if (args.frames / "crack_details.csv").exists():
        for r in csv.DictReader(open(args.frames / "crack_details.csv")):
            details[(Path(r["file"]).name, int(r["index"]))] = r

    n_true = n_found_ok = n_false = 0
    len_err_pct, len_err_px, len_err_signed = [], [], []
    within_target = 0
    short_err_px = []
    tip_err, start_err, width_err = [], [], []
    span_err = {"cracks": [], "no_cracks": []}
    area_rim = {"cracks": [], "no_cracks": []}
    area_ell = {"cracks": [], "no_cracks": []}
    status = {}
    per_frame = []
    missing = []
    by_class = {}
    for name, t in sorted(truth.items()):
        m = meas.get(name)
        if m is None:
            missing.append(name)
            continue
        status[m.get("status", "?")] = status.get(m.get("status", "?"), 0) + 1
        ell = Ellipse(t)
        tc = cell(t["cracks"])
        try:
            fc = cell(m.get("cracks", ""))
        except ValueError as e:
            sys.exit("%s: %s" % (name, e))
        pairs = match(ell, tc, fc)
        n_true += len(tc)
        n_found_ok += len(pairs)
        hit = {p[0] for p in pairs}
        for i, c in enumerate(tc):
            d = details.get((name, i), {})
            keys = ["length <= 30 px" if c["length"] <= 30 else "length > 30 px"]
            if d.get("peak_contrast"):
                keys.append("peak contrast < 0.25" if float(d["peak_contrast"]) < 0.25 else "peak contrast >= 0.25")
            if d.get("tip"):
                keys.append("tip " + d["tip"])
            for k in keys:
                n, h = by_class.get(k, (0, 0))
                by_class[k] = (n + 1, h + (i in hit))
        false = [j for j in range(len(fc)) if j not in {p[1] for p in pairs}]
        missed = [i for i in range(len(tc)) if i not in {p[0] for p in pairs}]
        n_false += len(false)
        notes = []
        for i, j, along, ang in pairs:
            e = fc[j]["length"] - tc[i]["length"]
            len_err_px.append(abs(e))
            len_err_signed.append(e)
            len_err_pct.append(100 * abs(e) / tc[i]["length"])
            within_target += abs(e) <= 2.0 or 100 * abs(e) / tc[i]["length"] <= 5.0
            tip_err.append(math.hypot(fc[j]["x1"] - tc[i]["x1"], fc[j]["y1"] - tc[i]["y1"]))
            start_err.append(math.hypot(fc[j]["x0"] - tc[i]["x0"], fc[j]["y0"] - tc[i]["y0"]))
            if tc[i]["width"] > 0:
                width_err.append(fc[j]["width"] - tc[i]["width"])
            if tc[i]["length"] <= 30:
                short_err_px.append(abs(e))
            if abs(e) > max(2.0, 0.10 * tc[i]["length"]):
                notes.append("crack %d length %.1f vs %.1f px" % (i, fc[j]["length"], tc[i]["length"]))
        for i in missed:
            d = details.get((name, i), {})
            notes.append("missed crack %d (%.0f px, width %.1f px, %s, darkness %s, peak contrast %s)"
                         % (i, tc[i]["length"], tc[i]["width"], d.get("tip", "?"), d.get("darkness", "?"),
                            d.get("peak_contrast", "?")))
        for j in false:
            f = fc[j]
            near = ""
            best = None
            for r in distr.get(name, []):
                for x, y in ((float(r["near_x"]), float(r["near_y"])),
                             (float(r["x0"]), float(r["y0"])), (float(r["x1"]), float(r["y1"]))):
                    dd = min(math.hypot(x - f["x0"], y - f["y0"]), math.hypot(x - f["x1"], y - f["y1"]))
                    if best is None or dd < best[0]:
                        best = (dd, r["kind"])
            if best and best[0] < 60:
                near = ", near a %s (%.0f px)" % (best[1], best[0])
            notes.append("false crack at (%.0f, %.0f)->(%.0f, %.0f), %.0f px%s"
                         % (f["x0"], f["y0"], f["x1"], f["y1"], f["length"], near))
        tier = t["tier"]
        if m.get("crack_span_px"):
            ts = float(t["crack_span_px"])
            span_err[tier].append(100 * (float(m["crack_span_px"]) - ts) / ts)
        if m.get("area_rim_px2"):
            area_rim[tier].append(100 * (float(m["area_rim_px2"]) - float(t["area_px2"])) / float(t["area_px2"]))
        if m.get("r1_px") and m.get("r2_px"):
            te = math.pi * float(t["r1_px"]) * float(t["r2_px"])
            area_ell[tier].append(100 * (math.pi * float(m["r1_px"]) * float(m["r2_px"]) - te) / te)
        score = 2 * len(missed) + 2 * len(false) + len(notes) - len(missed) - len(false)
        per_frame.append((score, name, m.get("status", "?"), len(tc), len(fc), notes))

    frames = len(truth) - len(missing)
    searched = sum(1 for r in meas.values() if (r.get("crack_count") or "").strip() != "")
    if searched == 0:
        print("note: measurements.csv has no crack_count in any row: the crack search did not run "
              "(an orifice without it, or --no-cracks); only the hole's figures mean anything")
    print("frames: %d scored (%d with cracks), %d missing from measurements.csv; status %s"
          % (frames, sum(1 for t in truth.values() if t["tier"] == "cracks"), len(missing),
             ", ".join("%s %d" % kv for kv in sorted(status.items()))))
    print("true cracks: %d, found: %d (%.1f %%)" % (n_true, n_found_ok, 100.0 * n_found_ok / max(n_true, 1)))
    print("  found by class: " + "; ".join("%s %d/%d" % (k, h, n) for k, (n, h) in sorted(by_class.items())))
    print("false cracks: %d (%.2f per 10 frames)" % (n_false, 10.0 * n_false / max(frames, 1)))
    print("length error of matched cracks: median |err| %.1f %% / %.1f px, p90 %.1f %% / %.1f px, "
          "median signed %+.1f px; short cracks (<= 30 px): median |err| %.1f px (n=%d)"
          % (med(len_err_pct), med(len_err_px), pct(len_err_pct, 0.9), pct(len_err_px, 0.9),
             med(len_err_signed), med(short_err_px), len(short_err_px)))
    print("length within 5 %% or 2 px: %.0f %% of %d matched cracks"
          % (100.0 * within_target / max(len(len_err_pct), 1), len(len_err_pct)))
    print("matched cracks: median start error %.1f px, median tip error %.1f px (p90 %.1f), "
          "median width error %+.2f px"
          % (med(start_err), med(tip_err), pct(tip_err, 0.9), med(width_err)))
    for tier in ("cracks", "no_cracks"):
        se = span_err[tier]
        print("crack span error (%s frames): median |err| %.2f %%, max |err| %.2f %%, median signed %+.2f %% (n=%d)"
              % (tier, med([abs(x) for x in se]), max([abs(x) for x in se], default=float("nan")), med(se), len(se)))
    for tier in ("cracks", "no_cracks"):
        ar, ae = area_rim[tier], area_ell[tier]
        print("hole area (%s frames): rim area vs area_px2 median |err| %.3f %%, p90 %.3f %%, max %.3f %%; "
              "ellipse pi*r1*r2 median |err| %.3f %%, max %.3f %% (n=%d)"
              % (tier, med([abs(x) for x in ar]), pct([abs(x) for x in ar], 0.9),
                 max([abs(x) for x in ar], default=float("nan")), med([abs(x) for x in ae]),
                 max([abs(x) for x in ae], default=float("nan")), len(ar)))
    per_frame.sort(key=lambda r: (-r[0], r[1]))
    print("\nframes that fail most:")
    for score, name, st, nt, nf, notes in per_frame[:args.worst]:
        if score <= 0:
            break
        print("  %s (status %s, %d true, %d found):" % (name, st, nt, nf))
        for n in notes:
            print("    - " + n)


if __name__ == "__main__":
    main()
