#!/usr/bin/env python3
"""Batch speed of `orifice measure` beside the OpenCV recipe, on the same frames and machine.

    python3 benches/batch.py                  # 48 frames, 1000-frame memory run
    python3 benches/batch.py --frames 96 --memory-frames 0 --keep /tmp/frames

Generates synthetic JPEG frames (`orifice synth`, standard and hard, 1600x1200 to 2048x1536),
then times, each as the best of --repeat runs:
  - decode only, with orifice's own decoder (`cargo bench --bench decode`);
  - `orifice measure --jobs 1`, `--jobs N` (all cores) and `--jobs 1 --overlays`, whole
    processes (start-up, hashing and writing the results included);
  - the untuned OpenCV recipe in one Python process (imread grey, GaussianBlur, Otsu,
    findContours, fitEllipse on the largest contour), timed inside its loop, so Python's own
    start-up is not counted against it. Without opencv-python-headless the script makes a
    virtual environment for it under target/bench-venv, or says why it cannot;
  - peak resident memory of `orifice measure` over a folder of --memory-frames files (hard
    links to the same frames, so the disk is not filled).
Prints frames per second, the ratios the targets are stated in, and the machine's core count.
Standard library only; needs cargo and python3.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# Where cargo builds: CARGO_TARGET_DIR when set (relative to the repository, where cargo runs),
# so that a worktree with its own target directory times its own binary.
TARGET = ROOT / os.environ.get("CARGO_TARGET_DIR", "target")
SIZES = ["1600x1200", "1792x1344", "2048x1536"]

RECIPE = r"""
import glob, sys, time
import cv2
files = sorted(glob.glob(sys.argv[1] + "/**/*.jpg", recursive=True))
repeat = int(sys.argv[2])
if len(sys.argv) > 3:
    cv2.setNumThreads(int(sys.argv[3]))
best = float("inf")
for _ in range(repeat):
    t = time.perf_counter()
    for f in files:
        g = cv2.imread(f, cv2.IMREAD_GRAYSCALE)
        b = cv2.GaussianBlur(g, (5, 5), 0)
        _, m = cv2.threshold(b, 0, 255, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
        cs, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        c = max(cs, key=cv2.contourArea)
        e = cv2.fitEllipse(c)
    best = min(best, time.perf_counter() - t)
print("frames=%d" % len(files))
print("recipe_s=%.6f" % best)
print("opencv=%s threads=%d" % (cv2.__version__, cv2.getNumThreads()))
"""


def run(cmd, **kw):
    return subprocess.run(cmd, check=True, text=True, capture_output=True, **kw)


def timed(cmd):
    """Wall time and peak RSS (MB) of one child process."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    elapsed = time.perf_counter() - start
    err = proc.stderr.read()
    proc.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit("failed: %s\n%s" % (" ".join(map(str, cmd)), err))
    return elapsed, usage.ru_maxrss / 1024.0


def best_of(repeat, cmd):
    runs = [timed(cmd) for _ in range(repeat)]
    return min(t for t, _ in runs), max(m for _, m in runs)


def parse(text):
    return dict(line.split("=", 1) for line in text.split() if "=" in line)


def recipe_python(work):
    """A Python with cv2, or None and the reason."""
    try:
        run([sys.executable, "-c", "import cv2"])
        return sys.executable, None
    except subprocess.CalledProcessError:
        pass
    venv = TARGET / "bench-venv"
    py = venv / "bin" / "python"
    if py.exists():
        try:
            run([str(py), "-c", "import cv2"])
            return str(py), None
        except subprocess.CalledProcessError:
            pass
    print("opencv-python-headless is not installed: making a virtual environment in %s" % venv)
    try:
        run([sys.executable, "-m", "venv", str(venv)])
        run([str(py), "-m", "pip", "install", "--quiet", "opencv-python-headless", "numpy"])
        run([str(py), "-c", "import cv2"])
        return str(py), None
    except (subprocess.CalledProcessError, OSError) as e:
        detail = getattr(e, "stderr", "") or str(e)
        return None, "could not install opencv-python-headless (%s)" % detail.strip()[-300:]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=48, help="frames to time (half standard, half hard)")
    ap.add_argument("--memory-frames", type=int, default=1000, help="files in the memory run (0: skip)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per timing; the best is kept")
    ap.add_argument("--keep", type=Path, help="generate into this folder and keep it")
    args = ap.parse_args()
    cores = os.cpu_count() or 1

    print("building orifice (release) ...", flush=True)
    run(["cargo", "build", "--release", "--quiet"], cwd=ROOT)
    orifice = TARGET / "release" / "orifice"
    run(["cargo", "bench", "--quiet", "--bench", "decode", "--no-run"], cwd=ROOT)

    work = args.keep or Path(tempfile.mkdtemp(prefix="orifice-bench-"))
    frames = work / "frames"
    if frames.exists():
        shutil.rmtree(frames)
    frames.mkdir(parents=True)
    per_kind = max(args.frames // 2, 1)
    print("generating %d frames in %s ..." % (2 * per_kind, frames), flush=True)
    batch = 0
    for hard in (False, True):
        done = 0
        while done < per_kind:
            size = SIZES[batch % len(SIZES)]
            count = min(8, per_kind - done)
            out = frames / ("%s-%02d" % ("hard" if hard else "std", batch))
            cmd = [str(orifice), "synth", "--count", str(count), "--seed", str(100 + batch), "--size", size, str(out)]
            if hard:
                cmd.insert(2, "--hard")
            run(cmd)
            # Truth and manifests stay out of the timed folder.
            for extra in out.glob("*.csv"):
                extra.unlink()
            done += count
            batch += 1
    n = 2 * per_kind

    out_dir = work / "out"

    def measure(*extra):
        if out_dir.exists():
            shutil.rmtree(out_dir)
        # One run per output folder: every repeat replaces the one before.
        return [str(orifice), "measure", "--overwrite", "--out", str(out_dir), *extra, str(frames)]

    dec = parse(run(["cargo", "bench", "--quiet", "--bench", "decode", "--", str(frames), "--repeat", str(args.repeat)], cwd=ROOT).stdout)
    decode_ms = float(dec["decode_ms_per_frame"])
    t1, rss1 = best_of(args.repeat, measure("--jobs", "1"))
    tr, _ = best_of(args.repeat, measure("--jobs", "1", "--no-report"))
    tn, rssn = best_of(args.repeat, measure("--jobs", str(cores)))
    to, _ = best_of(args.repeat, measure("--jobs", "1", "--overlays"))
    ms1, msr, msn, mso = (1e3 * t / n for t in (t1, tr, tn, to))

    py, why = recipe_python(work)
    recipes = []
    if py:
        # As installed (OpenCV's own threads on every core), and held to one core as orifice's
        # --jobs 1 is.
        for threads in ([], ["1"]):
            r = parse(run([py, "-c", RECIPE, str(frames), str(args.repeat), *threads]).stdout.replace(" ", "\n"))
            recipes.append((1e3 * float(r["recipe_s"]) / n, "OpenCV %s, %s thread%s" % (r["opencv"], r["threads"], "" if r["threads"] == "1" else "s")))

    mem = None
    if args.memory_frames > 0:
        big = work / "many"
        if big.exists():
            shutil.rmtree(big)
        big.mkdir()
        sources = sorted(frames.rglob("*.jpg"))
        for i in range(args.memory_frames):
            os.link(sources[i % len(sources)], big / ("frame_%05d.jpg" % i))
        if out_dir.exists():
            shutil.rmtree(out_dir)
        tm, mem = timed([str(orifice), "measure", "--jobs", str(cores), "--out", str(out_dir), str(big)])
        shutil.rmtree(big)

    print()
    print("machine: %d cores; %d frames (%d standard, %d hard), %s; best of %d runs" % (cores, n, per_kind, per_kind, " / ".join(SIZES), args.repeat))
    print()
    print("| | ms/frame | frames/s | |")
    print("|---|---|---|---|")
    print("| decode only (orifice's decoder, 1 thread) | %.2f | %.1f | |" % (decode_ms, 1e3 / decode_ms))
    print("| orifice measure --jobs 1 | %.2f | %.1f | %.2f x decode (target <= 1.3) |" % (ms1, 1e3 / ms1, ms1 / decode_ms))
    print("| orifice measure --jobs 1 --no-report | %.2f | %.1f | %.2f x decode; the report adds %.0f %% |" % (msr, 1e3 / msr, msr / decode_ms, 100 * (ms1 / msr - 1)))
    print("| orifice measure --jobs %d | %.2f | %.1f | %.2f x one core (target >= 1.8) |" % (cores, msn, 1e3 / msn, ms1 / msn))
    print("| orifice measure --jobs 1 --overlays | %.2f | %.1f | +%.2f ms/frame for overlays |" % (mso, 1e3 / mso, mso - ms1))
    for recipe_ms, recipe_info in recipes:
        print("| OpenCV recipe, one Python process (%s) | %.2f | %.1f | orifice --jobs 1 at %.2f x its speed (target >= 1) |" % (recipe_info, recipe_ms, 1e3 / recipe_ms, recipe_ms / ms1))
    if not recipes:
        print("| OpenCV recipe | not run: %s | | |" % why)
    print()
    print("peak memory: --jobs 1 %.0f MB, --jobs %d %.0f MB over %d frames" % (rss1, cores, rssn, n))
    if mem is not None:
        print("peak memory over %d files (--jobs %d): %.0f MB (target < 300 MB), %.1f frames/s" % (args.memory_frames, cores, mem, args.memory_frames / tm))
    if not args.keep:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
