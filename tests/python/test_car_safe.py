"""`loli train --car-safe`: a damper that the quarter car refuses is made well-posed by
construction for the stated wheel, and the chain rig record → train → pack → quarter car runs."""
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import LogCapture, initialized, pack, simulate_logged


def run(*args):
    return subprocess.run([str(a) for a in args], check=True, capture_output=True, text=True)


def test_a_gas_spring_damper_the_car_refuses_is_made_car_safe_and_runs(loli, tmp_path):
    from fmpy.fmi1 import FMICallException

    tr, te = tmp_path / "tr.csv", tmp_path / "te.csv"
    run(loli, "rig", "--effects", "gas", "-o", tr)
    run(loli, "rig", "--effects", "gas", "--excitation", "random", "--seed", "2", "-o", te)
    common = ["train", "--data", tr, "--validate", te, "--inputs", "v,a,l", "--models", "80"]
    run(loli, *common, "-o", tmp_path / "plain.json")
    # as grown, the quarter car at its default masses (m1 = 40 kg) refuses the damper
    plain = pack(tmp_path / "plain.json", tmp_path / "plain")
    log = LogCapture()
    with pytest.raises(FMICallException):
        initialized(plain["quarter_car"], log)
    assert "ill-posed" in log.text() or "cannot be proven" in log.text(), log.text()

    out = run(loli, *common, "-o", tmp_path / "safe.json", "--car-safe", "40", "--json", tmp_path / "safe_summary.json").stdout
    s = json.loads((tmp_path / "safe_summary.json").read_text())
    cs = s["car_safe"]
    assert cs["m1"] == 40 and cs["m2"] == 300, cs
    assert cs["models_after"] < cs["models_before"] == 80 and s["models"] == cs["models_after"], cs
    assert cs["margin_bound"] > 0.02, cs
    assert len(json.loads((tmp_path / "safe.json").read_text())["local_models"]) == cs["models_after"]
    # the cost is printed and bounded on the unseen record
    assert "car-safe for m1 ≥ 40.0 kg" in out and "test" in out, out
    assert cs["nrmse_test_after"] <= 1.5 * cs["nrmse_test_before"] + 0.005, cs
    assert s["coupling"]["guarantee"] == "box", s["coupling"]

    safe = pack(tmp_path / "safe.json", tmp_path / "safe")
    log = LogCapture()
    r = simulate_logged(safe["quarter_car"], log, stop_time=2.0, output_interval=1e-3,
                        output=["z2", "l", "F_d", "W_road", "E_stored", "E_damper"])
    # the car's own proof at initialization, with the bound the trainer reported
    assert "well-posedness proven over the model's box" in log.text(), log.text()
    assert f">= {cs['margin_bound']:.4f}" in log.text(), (cs, log.text())
    for name in r.dtype.names:
        assert np.all(np.isfinite(r[name])), name
    W = r["W_road"][-1]
    bal = W - (r["E_stored"][-1] + r["E_damper"][-1] - r["F_d"][0] * r["l"][-1])
    assert abs(bal) <= 1e-6 * abs(W), (bal, W)


def test_the_loops_final_model_made_car_safe_is_what_it_writes_and_runs(loli, tmp_path):
    """Trained on a sweep, tested on a random record (the issue's gas-spring case): `loli loop
    --car-safe 40` writes the model it reports, and that model runs in the quarter car."""
    tr, te = tmp_path / "tr.csv", tmp_path / "te.csv"
    run(loli, "rig", "--effects", "gas", "--seed", "3", "-o", tr)
    run(loli, "rig", "--effects", "gas", "--excitation", "random", "--duration", "20", "--seed", "4", "-o", te)
    run(loli, "loop", "--data", tr, "--validate", te, "--json", tmp_path / "loop.json", "--report", tmp_path / "rep",
        "--car-safe", "40")
    rep = json.loads((tmp_path / "loop.json").read_text())
    cs = rep["car_safe"]
    params = json.loads(open(rep["params"]).read())
    assert len(params["local_models"]) == cs["models_after"] <= cs["models_before"], cs
    assert rep["final"]["nrmse_test"] == pytest.approx(cs["nrmse_test_after"], rel=1e-12), (rep["final"], cs)
    assert params["provenance"]["nrmse_validation"] == pytest.approx(cs["nrmse_test_after"], rel=1e-12)
    assert cs["margin_bound"] > 0.02 and rep["coupling"]["guarantee"] in ("box", "per solve", "explicit"), rep["coupling"]
    assert "Made car-safe" in (tmp_path / "rep" / "report.md").read_text()
    fmus = pack(Path(rep["params"]), tmp_path / "fmu")
    log = LogCapture()
    r = simulate_logged(fmus["quarter_car"], log, stop_time=2.0, output_interval=1e-3,
                        output=["z2", "l", "F_d", "W_road", "E_stored", "E_damper"])
    for name in r.dtype.names:
        assert np.all(np.isfinite(r[name])), name
    W = r["W_road"][-1]
    bal = W - (r["E_stored"][-1] + r["E_damper"][-1] - r["F_d"][0] * r["l"][-1])
    assert abs(bal) <= 1e-6 * abs(W), (bal, W)
