#!/usr/bin/env python3
"""Write the example force curves of `orifice toughness` from orifice's own needle-tissue model.

For each velocity (4, 40, 80, 100 mm/s) it runs

    orifice simulate --model models/bevel-pig.toml --velocity 4,40,80,100 --depth-mm 40 \
                     --curves <tmp>

and turns each simulated curve (columns t_s, x_mm, v_mm_s, force_n, friction_n, control_n,
phase) into the two curves `fracture-work` and `toughness` read (columns depth_mm, force_n):

* vNNN_first.csv: P, the first insertion: the model's total force `force_n` (deformation,
  rupture, cutting force, damping and friction);
* vNNN_second.csv: P', the second insertion along the same track: the model's friction force
  `friction_n` alone, standing in for a pass through the cut already made (no deformation, no
  rupture, no cutting).

Depth is x_mm from the tissue surface (x = 0); the approach before contact (x < 0, zero force in
both curves) is dropped, so the shared depth range is the insertion depth 0-40 mm. Values are
written with 6 decimals. It also writes curves.csv, the list `toughness --curves` reads.

Run from the repository root, with the binary built (`cargo build --release`):

    python3 samples/toughness/make_curves.py [path/to/orifice]
"""

import csv
import pathlib
import subprocess
import sys
import tempfile

VELOCITIES = [4, 40, 80, 100]
HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent.parent


def simulate(orifice: str, out: pathlib.Path) -> None:
    subprocess.run(
        [orifice, "simulate", "--model", str(ROOT / "models" / "bevel-pig.toml"),
         "--velocity", ",".join(str(v) for v in VELOCITIES), "--depth-mm", "40",
         "--curves", str(out)],
        check=True, stdout=subprocess.DEVNULL)


def write_curve(path: pathlib.Path, rows, column: str) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["depth_mm", "force_n"])
        last = None
        for r in rows:
            depth = float(r["x_mm"])
            if depth < 0 or (last is not None and depth <= last):
                continue
            w.writerow([f"{depth:.6f}", f"{float(r[column]):.6f}"])
            last = depth


def main() -> None:
    orifice = sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "target" / "release" / "orifice")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        simulate(orifice, tmp)
        pairs = []
        for v in VELOCITIES:
            with (tmp / f"v{v}.csv").open() as f:
                rows = list(csv.DictReader(f))
            first, second = f"v{v:03d}_first.csv", f"v{v:03d}_second.csv"
            write_curve(HERE / first, rows, "force_n")
            write_curve(HERE / second, rows, "friction_n")
            pairs.append((v, first, second))
    with (HERE / "curves.csv").open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["velocity_mm_s", "first", "second"])
        w.writerows(pairs)


if __name__ == "__main__":
    main()
