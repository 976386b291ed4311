#!/usr/bin/env python3
"""How far across the seam the arm holds the torch, over a weld run.

    python3 tools/reference/weld_reach.py OUT_DIR [WELD_NAME]

reads `OUT_DIR/<name>.csv` (the platform: measured pose, reference) and `OUT_DIR/<name>_weld.csv`
(the torch tip's truth) of `ferroclimb run SCENE --out OUT_DIR` and prints the reach across the
seam: the true tip against where the arm's starting posture would put it on the chassis's
measured pose (the posture taken from the first tick), measured to the left of the path's
starting heading (a straight seam's drawn line). Also how far the platform is off its path
across, and how far the path itself moved over. Plain Python, no numpy.
"""

import csv
import math
import sys


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def main():
    out = sys.argv[1]
    name = sys.argv[2] if len(sys.argv) > 2 else "weld"
    platform = rows(f"{out}/{name}.csv")
    weld = rows(f"{out}/{name}_weld.csv")
    n = min(len(platform), len(weld))
    value = lambda r, k: float(r[k])
    p0, w0 = platform[0], weld[0]
    th0 = value(p0, "theta")
    left = (-math.sin(th0), math.cos(th0))
    # The starting posture's tip in the chassis frame.
    dx, dy = value(w0, "tip_x") - value(p0, "x"), value(w0, "tip_y") - value(p0, "y")
    hx, hy = math.cos(th0) * dx + math.sin(th0) * dy, -math.sin(th0) * dx + math.cos(th0) * dy
    across = lambda x, y: x * left[0] + y * left[1]
    most, at = 0.0, 0.0
    print("t_s,reach_mm,platform_off_path_mm,path_moved_mm")
    for k in range(n):
        p, w = platform[k], weld[k]
        th, x, y = value(p, "theta"), value(p, "x"), value(p, "y")
        home = (x + math.cos(th) * hx - math.sin(th) * hy, y + math.sin(th) * hx + math.cos(th) * hy)
        reach = across(value(w, "tip_x") - home[0], value(w, "tip_y") - home[1])
        if abs(reach) > abs(most):
            most, at = reach, value(p, "t")
        if k % 10_000 == 0 or k == n - 1:
            off = across(x - value(p, "x_d"), y - value(p, "y_d"))
            moved = across(value(p, "x_d") - value(p0, "x_d"), value(p, "y_d") - value(p0, "y_d"))
            print(f"{value(p, 't'):.1f},{reach * 1e3:.1f},{off * 1e3:.1f},{moved * 1e3:.1f}")
    print(f"# at most {most * 1e3:.1f} mm across, at t = {at:.1f} s; at the end {reach * 1e3:.1f} mm")


if __name__ == "__main__":
    main()
