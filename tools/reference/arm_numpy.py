#!/usr/bin/env python3
"""Independent numpy implementation of the §4.3 arm runs (docs/equations.md §2).

Written from the equations, not from the Rust code, to cross-check ferroclimb's CSVs and to
time a reference implementation on this machine:

    python3 tools/reference/arm_numpy.py out/paper_arm

prints, per controller of scenes/paper_arm.ron, the largest difference to DIR/<name>.csv in
every column and the median wall time of the run (compute only, 5 repetitions).
"""
import ast
import math
import re
import sys
import time
from pathlib import Path

import numpy as np

# Table 1 and the §4.3 experiment.
M2, M3, A2, A3, G = 2.5, 4.0, 0.23, 0.27, 9.8
NOMINAL = 0.8  # the controller believes 80 % of both link masses
LAMBDA, BETA, ETA = np.array([10.0, 10.0]), 100.0, 1.0
DT, T_END, RATE, HISTORY = 1e-3, 10.0, 5.0, 5
DISTURBANCE, OMEGA = np.array([0.1, 0.1]), 1.0

WEIGHTS = Path(__file__).resolve().parents[2] / "scenes/weights/cnn_init_seed0.ron"


def h_terms(scale):
    m2, m3 = scale * M2, scale * M3
    return ((m2 + m3) * A2 ** 2, m3 * A3 ** 2, m3 * A2 * A3, (m2 + m3) * A2, m3 * A3)


def model(h, q, dq):
    """M, C and G of eq. (10) for the H terms `h`."""
    h1, h2, h3, h4, h5 = h
    c3, s3 = math.cos(q[1]), math.sin(q[1])
    m = np.array([[h1 + h2 + 2 * h3 * c3, h2 + h3 * c3], [h2 + h3 * c3, h2]])
    c = h3 * s3 * np.array([[-dq[1], -(dq[0] + dq[1])], [dq[0], 0.0]])
    g = np.array([h4 * G * math.cos(q[0]) + h5 * G * math.cos(q[0] + q[1]), h5 * G * math.cos(q[0] + q[1])])
    return m, c, g


TRUE, BELIEVED = h_terms(1.0), h_terms(NOMINAL)


def plant(x, tau, t):
    """(q̇, q̈) of the true arm under τ and the disturbance d(t)."""
    q, dq = x[:2], x[2:]
    m, c, g = model(TRUE, q, dq)
    ddq = np.linalg.solve(m, tau + DISTURBANCE * math.sin(OMEGA * t) - c @ dq - g)
    return np.concatenate([dq, ddq])


def rk4(x, tau, t):
    k1 = plant(x, tau, t)
    k2 = plant(x + 0.5 * DT * k1, tau, t + 0.5 * DT)
    k3 = plant(x + 0.5 * DT * k2, tau, t + 0.5 * DT)
    k4 = plant(x + DT * k3, tau, t + DT)
    return x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def load_weights():
    """The RON weights file as a dict of numpy arrays (it is a Python literal once its keys
    are quoted and its comments dropped)."""
    text = "\n".join(l for l in WEIGHTS.read_text().splitlines() if not l.lstrip().startswith("//"))
    text = re.sub(r"(\w+):", r'"\1":', text.strip())
    w = ast.literal_eval("{" + text[1:-1] + "}")
    return {k: np.array(v, dtype=float) for k, v in w.items()}


class Cnn:
    """§3.4's compensator: conv 2×2 (5 kernels) → ReLU → conv 1×4 summed over maps (5) → ReLU
    → linear 2×5; trained on L = Σ s_i ṡ_i, so ∂L/∂V_D = −s."""

    def __init__(self, scale, output_only):
        w = load_weights()
        self.w1, self.b1, self.w2, self.b2, self.wv, self.bv = (w[k] for k in ("w1", "b1", "w2", "b2", "wv", "bv"))
        self.scale, self.output_only = scale, output_only
        self.history = None

    def forward(self, e):
        # Columns e(t_k), e(t_{k-1}), …; before t = 0 the history holds e(0).
        if self.history is None:
            self.history = np.tile(e[:, None], (1, HISTORY))
        else:
            self.history = np.concatenate([e[:, None], self.history[:, :-1]], axis=1)
        v0 = self.history
        # Each 2×2 window of V0: [row, window c, column q] = V0[row, c + q].
        windows = np.lib.stride_tricks.sliding_window_view(v0, 2, axis=1)
        z1 = np.einsum("jrq,rcq->jc", self.w1, windows) + self.b1[:, None]
        v1 = np.maximum(z1, 0.0)
        summed = v1.sum(axis=0)
        z2 = self.w2 @ summed + self.b2
        vv = np.maximum(z2, 0.0)
        self.cache = (windows, z1, v1, summed, z2, vv)
        return self.wv @ vv + self.bv

    def learn(self, s):
        windows, z1, v1, summed, z2, vv = self.cache
        g_wv, g_bv = -np.outer(s, vv), -s
        d2 = -(s @ self.wv) * (z2 > 0)
        g_w2, g_b2 = np.outer(d2, summed), d2
        d1 = (d2 @ self.w2)[None, :] * (z1 > 0)
        g_w1 = np.einsum("jc,rcq->jrq", d1, windows)
        g_b1 = d1.sum(axis=1)
        k = RATE * self.scale
        self.wv -= k * g_wv
        self.bv -= k * g_bv
        if not self.output_only:
            self.w2 -= k * g_w2
            self.b2 -= k * g_b2
            self.w1 -= k * g_w1
            self.b1 -= k * g_b1


def run(cnn, eta):
    x = np.array([1.0, 1.0, 0.0, 0.0])  # (q2, q3, q̇2, q̇3)
    n = int(round(T_END / DT))
    rows = np.empty((n, 15))
    for k in range(n):
        t = k * DT
        q, dq = x[:2], x[2:]
        qd = np.array([math.cos(t), math.sin(t)])
        dqd = np.array([-math.sin(t), math.cos(t)])
        ddqd = np.array([-math.cos(t), -math.sin(t)])
        e, de = q - qd, dq - dqd
        s = de + LAMBDA * e
        vd = cnn.forward(e) if cnn else np.zeros(2)
        norm = np.linalg.norm(s)
        unit = s / norm if norm > 0 else np.zeros(2)
        m0, _, _ = model(BELIEVED, q, dq)
        tau = -m0 @ (vd - ddqd + BETA * s + eta * unit + LAMBDA * de)
        rows[k] = [t, *q, *qd, *dq, *e, *s, *vd, *tau]
        if cnn:
            cnn.learn(s)
        x = rk4(x, tau, t)
    return rows


CONTROLLERS = {
    "cnn": lambda: (Cnn(DT, output_only=False), ETA),
    "cnn_output_per_sample": lambda: (Cnn(1.0, output_only=True), ETA),
    "smc": lambda: (None, ETA),
    "smc_robust": lambda: (None, 90.0),
}

HEADER = "t,q2,q3,q2_d,q3_d,dq2,dq3,e2,e3,s2,s3,vd2,vd3,tau2,tau3".split(",")

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "out/paper_arm"
    for name, make in CONTROLLERS.items():
        times = []
        for _ in range(5):
            cnn, eta = make()
            t0 = time.perf_counter()
            rows = run(cnn, eta)
            times.append(time.perf_counter() - t0)
        ours = np.loadtxt(f"{out}/{name}.csv", delimiter=",", skiprows=1)
        with open(f"{out}/{name}.csv") as f:
            header = f.readline().strip().split(",")
        if header != HEADER:
            sys.exit(f"{out}/{name}.csv has columns {header}; expected {HEADER}")
        diff = np.abs(ours - rows).max(axis=0)
        worst = max(zip(diff, header))
        joints = max(zip(diff[[1, 2, 5, 6]], ["q2", "q3", "dq2", "dq3"]))
        print(f"{name}: numpy run median {1e3 * float(np.median(times)):.1f} ms over 5; "
              f"largest |ferroclimb - numpy| {worst[0]:.3e} (column {worst[1]}), "
              f"of the joints {joints[0]:.3e} ({joints[1]})")
