"""An independent numpy evaluation of a LOLI parameter file (the test's second implementation)."""
import json

import numpy as np


class LoliRef:
    def __init__(self, path_or_dict):
        d = path_or_dict if isinstance(path_or_dict, dict) else json.load(open(path_or_dict))
        self.names = [i["name"] for i in d["inputs"]]
        self.lo = np.array([i["lo"] for i in d["inputs"]])
        self.hi = np.array([i["hi"] for i in d["inputs"]])
        self.c = np.array([m["centre"] for m in d["local_models"]])
        self.s = np.array([m["sigma"] for m in d["local_models"]])
        self.w = np.array([m["weights"] for m in d["local_models"]])

    def __call__(self, x):
        """x: (N, D) physical inputs -> (N,) output."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        z = (x - self.lo) / (self.hi - self.lo)
        zc = np.clip(z, 0.0, 1.0)  # validities at the clamped input (documented policy)
        e = -0.5 * (((zc[:, None, :] - self.c[None]) / self.s[None]) ** 2).sum(-1)
        e -= e.max(axis=1, keepdims=True)
        mu = np.exp(e)
        phi = mu / mu.sum(axis=1, keepdims=True)
        local = self.w[None, :, 0] + (z[:, None, :] * self.w[None, :, 1:]).sum(-1)
        return (phi * local).sum(axis=1)


def linear_damper_file(path, c, md, vbox=(-2.0, 2.0), abox=(-300.0, 300.0), extra=None):
    """One local model F = c*v + md*a, written as a LOLI parameter file."""
    (vl, vh), (al, ah) = vbox, abox
    d = {
        "format": "loli-damper",
        "version": 1,
        "inputs": [
            {"name": "v", "unit": "m/s", "lo": vl, "hi": vh},
            {"name": "a", "unit": "m/s2", "lo": al, "hi": ah},
        ],
        "output": {"name": "F", "unit": "N"},
        "k_sigma": 0.3333333333333333,
        "local_models": [
            {"centre": [0.5, 0.5], "sigma": [1 / 3, 1 / 3], "weights": [c * vl + md * al, c * (vh - vl), md * (ah - al)]}
        ],
        "provenance": {"note": "linear test damper"},
    }
    if extra:
        d.update(extra)
    with open(path, "w") as f:
        json.dump(d, f)
    return path
