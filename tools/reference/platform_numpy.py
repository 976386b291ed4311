#!/usr/bin/env python3
"""Independent numpy implementation of the §4.1 platform run (docs/equations.md §1).

Written from the equations, not from the Rust code, to cross-check ferroclimb's CSVs and to
time a reference implementation on this machine:

    python3 tools/reference/platform_numpy.py out/paper_platform

prints, per controller, the largest difference to DIR/<name>.csv in every column and the
median wall time of the run (compute only, 5 repetitions).
"""
import math
import sys
import time

import numpy as np

NEW_V = dict(k1=1.0, k2=0.89, k3=1.5, a=1.7, b=0.5, alpha=0.5)
NEW_W = dict(k1=1.1, k2=0.89, k3=0.9, a=1.6, b=0.5, alpha=0.5)
V_D, W_D, D, GAMMA, D_HAT0, DT, T_END = 1.5, 1.0, 0.025, 0.1, 0.06, 1e-3, 10.0
R_WHEEL, HALF_TRACK = 0.05, 0.20


def sgn(s):
    return 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)


def new_law(p, s):
    m = abs(s)
    beta = p["b"] if m < math.log(2) / math.log(p["a"]) else m
    return -p["k1"] * (p["a"] ** m - 1) ** beta * sgn(s) - p["k2"] * m ** p["alpha"] * sgn(s) - p["k3"] * s


def reference(t):
    return np.array([1 + 1.5 * math.sin(t) + D * (math.cos(t) - 1), 1.5 * (1 - math.cos(t)) + D * math.sin(t), t])


def kin(q, v, w):
    return np.array([v * math.cos(q[2]) - D * w * math.sin(q[2]), v * math.sin(q[2]) + D * w * math.cos(q[2]), w])


def run(r1, r2):
    q = np.array([1.0, 1.0, math.pi / 3])
    d_hat = D_HAT0
    n = int(round(T_END / DT))
    rows = np.empty((n, 15))
    for k in range(n):
        t = k * DT
        qd = reference(t)
        c, s = math.cos(q[2]), math.sin(q[2])
        dx, dy = qd[0] - q[0], qd[1] - q[1]
        xe, ye, the = c * dx + s * dy, -s * dx + c * dy, qd[2] - q[2]
        p = V_D * ye
        a_vd, a_ye = ye / (1 + p * p), V_D / (1 + p * p)
        s1, s2 = xe, the + math.atan(p)
        w = (W_D + a_ye * V_D * math.sin(the) + a_ye * W_D * d_hat * math.cos(the) - r2(s2)) / (
            1 + a_ye * xe + a_ye * d_hat)
        v = ye * w + V_D * math.cos(the) - d_hat * W_D * math.sin(the) - r1(s1)
        rows[k] = [t, *q, *qd, xe, ye, the, s1, s2, v, w, d_hat]
        d_tilde_dot = GAMMA * (s1 * W_D * math.sin(the) - s2 * a_ye * W_D * math.cos(the) + s2 * a_ye * w)
        d_hat = d_hat - DT * d_tilde_dot
        # Wheel speeds and back, as the framework's actuators do.
        left, right = (v - HALF_TRACK * w) / R_WHEEL, (v + HALF_TRACK * w) / R_WHEEL
        v, w = R_WHEEL * (right + left) / 2, R_WHEEL * (right - left) / (2 * HALF_TRACK)
        k1 = kin(q, v, w)
        k2 = kin(q + 0.5 * DT * k1, v, w)
        k3 = kin(q + 0.5 * DT * k2, v, w)
        k4 = kin(q + DT * k3, v, w)
        q = q + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return rows


CONTROLLERS = {
    "new": (lambda s: new_law(NEW_V, s), lambda s: new_law(NEW_W, s)),
    "traditional": (lambda s: -1.0 * sgn(s), lambda s: -1.1 * sgn(s)),
}

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "out/paper_platform"
    for name, (r1, r2) in CONTROLLERS.items():
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            rows = run(r1, r2)
            times.append(time.perf_counter() - t0)
        ours = np.loadtxt(f"{out}/{name}.csv", delimiter=",", skiprows=1)
        diff = np.abs(ours - rows).max(axis=0)
        header = "t,x,y,theta,x_d,y_d,theta_d,x_e,y_e,theta_e,s1,s2,v,omega,d_hat".split(",")
        worst = max(zip(diff, header))
        print(f"{name}: numpy run median {1e3 * float(np.median(times)):.1f} ms over 5; "
              f"largest |ferroclimb - numpy| {worst[0]:.3e} (column {worst[1]})")
