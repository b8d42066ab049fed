"""The Rust LOLIMOT against the straightforward numpy implementation of the same algorithm
(scripts/lolimot_numpy.py): the same splits, the same training error."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
from lolimot_numpy import lolimot  # noqa: E402

from loli_ref import LoliRef  # noqa: E402


def test_same_splits_and_error_as_the_numpy_reference(loli, tmp_path):
    rng = np.random.default_rng(3)
    n = 6000
    v = rng.uniform(-0.5, 0.5, n)
    a = rng.uniform(-30, 30, n)
    F = np.where(v > 0, 5000, 2000) * 0.08 * np.sign(v) * np.log1p(np.abs(v) / 0.08) - 4.0 * a + 0.2 * a * np.abs(a)
    # The same (v, a) go to `loli train` as measured kinematic columns of a rig-format CSV.
    t = np.arange(n) / 1000.0
    csv = tmp_path / "d.csv"
    np.savetxt(csv, np.column_stack([t, np.zeros(n) + 1e-3 * np.sin(t), F, v, a]), delimiter=",",
               header="time_s,length_m,force_N,vv,aa", comments="")
    out = tmp_path / "p.json"
    subprocess.run([loli, "train", "--data", str(csv), "--velocity", "vv", "--acceleration", "aa",
                    "--inputs", "v,a", "--models", "12", "--ridge", "0",
                    "-o", str(out), "--json", str(tmp_path / "s.json")], check=True, capture_output=True)
    ours = json.loads(out.read_text())
    e_ref, centres_ref = lolimot(np.column_stack([v, a]), F, max_models=12)
    centres = np.array([m["centre"] for m in ours["local_models"]])
    key = lambda c: [tuple(np.round(x, 9)) for x in c]
    assert sorted(key(centres)) == sorted(key(centres_ref))
    summary = json.loads((tmp_path / "s.json").read_text())
    assert abs(summary["nrmse_train"] - e_ref) <= 1e-6 * e_ref
    # And the parameter file evaluates to the same error independently.
    pred = LoliRef(ours)(np.column_stack([v, a]))
    assert abs(np.sqrt(np.mean((F - pred) ** 2) / np.var(F)) - e_ref) <= 1e-6 * e_ref
