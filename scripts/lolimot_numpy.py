"""A straightforward vectorized numpy LOLIMOT, the yardstick of `loli bench`.

Same algorithm as the Rust trainer (worst local model by Σ Φ e², halving in every input, only the
two new local models estimated by √Φ-weighted least squares, σ = extent/3), written the way one
writes it first in numpy: all validities recomputed for every trial split."""
import argparse
import json
import time

import numpy as np


def lolimot(X, y, max_models=21, k=1 / 3):
    n, d = X.shape
    lo, hi = X.min(0), X.max(0)
    Z = (X - lo) / (hi - lo)
    A = np.column_stack([np.ones(n), Z])
    boxes = [(np.zeros(d), np.ones(d))]

    def gauss(b):
        c = 0.5 * (b[0] + b[1])
        s = k * (b[1] - b[0])
        return np.exp(-0.5 * (((Z - c) / s) ** 2).sum(1))

    def wls(phi):
        w = np.sqrt(phi)
        return np.linalg.lstsq(A * w[:, None], y * w, rcond=None)[0]

    mus = [gauss(boxes[0])]
    W = [wls(np.ones(n))]
    while len(boxes) < max_models:
        MU = np.array(mus)
        PHI = MU / MU.sum(0)
        yhat = (PHI * (np.array(W) @ A.T)).sum(0)
        e2 = (y - yhat) ** 2
        worst = int(np.argmax(PHI @ e2))
        best = None
        for j in range(d):
            lo_b, hi_b = boxes[worst]
            mid = 0.5 * (lo_b[j] + hi_b[j])
            ba = (lo_b.copy(), hi_b.copy())
            bb = (lo_b.copy(), hi_b.copy())
            ba[1][j] = mid
            bb[0][j] = mid
            trial_mu = mus[:worst] + mus[worst + 1:] + [gauss(ba), gauss(bb)]
            MU = np.array(trial_mu)
            PHI = MU / MU.sum(0)
            wa, wb = wls(PHI[-2]), wls(PHI[-1])
            Wt = W[:worst] + W[worst + 1:] + [wa, wb]
            loss = (((PHI * (np.array(Wt) @ A.T)).sum(0) - y) ** 2).sum()
            if best is None or loss < best[0]:
                best = (loss, ba, bb, wa, wb, trial_mu[-2], trial_mu[-1])
        _, ba, bb, wa, wb, ma, mb = best
        boxes = boxes[:worst] + boxes[worst + 1:] + [ba, bb]
        W = W[:worst] + W[worst + 1:] + [wa, wb]
        mus = mus[:worst] + mus[worst + 1:] + [ma, mb]
    MU = np.array(mus)
    PHI = MU / MU.sum(0)
    yhat = (PHI * (np.array(W) @ A.T)).sum(0)
    centres = np.array([0.5 * (b[0] + b[1]) for b in boxes])
    return np.sqrt(np.mean((y - yhat) ** 2) / np.var(y)), centres


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=50_000)
    ap.add_argument("--json")
    a = ap.parse_args()
    rng = np.random.default_rng(1)
    t = np.arange(a.n) / 1000.0
    v = 0.3 * np.sin(2 * np.pi * 1.3 * t) * np.sin(2 * np.pi * 0.07 * t) + 0.05 * rng.standard_normal(a.n)
    acc = 20 * np.cos(2 * np.pi * 4.1 * t) + 2 * rng.standard_normal(a.n)
    F = np.where(v > 0, 5000, 2000) * 0.08 * np.sign(v) * np.log1p(np.abs(v) / 0.08) - 3 * acc
    X = np.column_stack([v, acc])
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        e, _ = lolimot(X, F)
        times.append(time.perf_counter() - t0)
    out = {"n": a.n, "seconds": sorted(times)[2], "min_seconds": min(times), "nrmse": float(e)}
    print(json.dumps(out))
    if a.json:
        open(a.json, "w").write(json.dumps(out))


if __name__ == "__main__":
    main()
