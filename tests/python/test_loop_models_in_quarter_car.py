"""`loli loop` on the measured MR damper record, run once: what it finds (the coil voltage
through a lag, then the fluid's yield; a final stage that earns its window and size), and that
the model it writes runs in the quarter car as it is (all its local models and memory inputs,
none shrunk to fit a proof), co-simulation and Model Exchange, under the guarantee that holds
for it: uniqueness proven at every solve."""
import re
import json
import subprocess

import numpy as np
import pytest

from fmpy import simulate_fmu

from conftest import ROOT, LogCapture, pack, simulate_logged

MR = ROOT / "tests" / "data" / "mr_damper_ranran_50.csv"


@pytest.fixture(scope="module")
def mr_loop(loli, tmp_path_factory):
    d = tmp_path_factory.mktemp("mr")
    subprocess.run([loli, "loop", "--data", str(MR), "--time", "t", "--length", "D", "--force", "F", "--length-scale", "0.01",
                    "--fs", "3004.8", "--json", str(d / "loop.json"), "--report", str(d / "rep")], check=True, capture_output=True)
    return json.loads((d / "loop.json").read_text())


def test_the_loop_finds_the_coil_voltage_through_a_lag_then_the_fluid_yield(mr_loop):
    rep = mr_loop
    first = rep["effects"][0]["signal"]
    m = re.fullmatch(r"Y:lowpass\(([0-9.]+)ms\)", first)
    assert m and 1.0 <= float(m.group(1)) < 30.0, first
    assert rep["baseline"]["nrmse_validation"] > 0.35, rep["baseline"]
    # the yield of MR fluid: a velocity-sign term, by a time or a travel lag
    assert any(e["signal"].startswith("vsign") for e in rep["effects"]), [e["signal"] for e in rep["effects"]]
    # V and A echo the kinematics and are left out, not ranked as effects
    v = next(c for c in rep["candidates"] if c["signal"] == "V")
    assert "echoes" in (v["excluded"] or ""), v
    # the final stage: a shorter window (the scan's best) and more local models, accepted by the
    # paired test, and the test part (never seen) reaches the goal of 0.095
    w = rep["final_window"]
    assert w["window_ms"] == min(w["scan"], key=lambda p: p[1])[0], w
    assert w["window_ms"] < w["selection_ms"] and rep["window_ms"] == w["window_ms"], w
    fs = rep["final_stage"]
    assert fs["accepted"] and fs["models"] > 21, fs
    after_last = rep["effects"][-1]["nrmse_test_after"]
    final_test = rep["final"]["nrmse_test"]
    assert final_test <= 0.095 and final_test < after_last, (final_test, after_last)
    assert fs["nrmse_test_after"] == final_test and fs["nrmse_test_before"] == after_last
    assert all(rep["seconds"][k] > 0 for k in ["ranking", "acceptance", "final_stage", "total"]), rep["seconds"]
    # v, a and six effects fill the eight inputs a model holds, and the report says it stopped
    # there, not for want of a significant effect
    assert len(rep["effects"]) == 6 and rep["stop"]["reason"] == "max_inputs", rep["stop"]
    assert "filled the 8 inputs a model holds" in rep["stop"]["text"], rep["stop"]
    # what the final model still misses: its residual is the test NRMSE's, and the loop cut the
    # baseline's error in every region of the test part
    m = rep["misses"]
    assert m["final"]["residual_rms"] < 0.3 * m["baseline"]["residual_rms"], m
    base = {r["name"]: r for r in m["baseline"]["regions"]}
    assert all(r["rms"] < base[r["name"]]["rms"] for r in m["final"]["regions"]), m["final"]["regions"]
    assert m["final"]["rms_over_noise"] > 1.0, "a residual below the sensor's own noise is no residual"


def test_the_measured_dampers_loop_model_runs_in_the_quarter_car(mr_loop, tmp_path):
    params = json.loads(open(mr_loop["params"]).read())
    assert len(params["inputs"]) >= 6 and len(params["local_models"]) > 100, "the loop's own model, not a smaller one"
    assert any(i.get("fmu_input") == "u" for i in params["inputs"]), "the coil voltage is the FMU's control input"
    # the loop drove the car itself before writing the model, and said so
    assert mr_loop["coupling"]["drive"] == "runs", mr_loop["coupling"]
    fmus = pack(mr_loop["params"], tmp_path / "fmu")
    out = {}
    for fmi_type in ["CoSimulation", "ModelExchange"]:
        # a step of the coil driver from 0 to 1 V at 0.3 s (the record's voltages lie in 0–2.3 V; at
        # 0 V the damper's lagged-voltage inputs sit below their box and extrapolate), the default
        # 2 Hz road; the static force F_d0 that the springs carry is the one at rest, at 0 V
        step = np.array([(0.0, 0.0), (0.3, 0.0), (0.3, 1.0), (1.0, 1.0)], dtype=[("time", float), ("u", float)])
        kwargs = dict(fmi_type=fmi_type, stop_time=1.0, output_interval=1e-3, input=step,
                      output=["z2", "l", "F_d", "W_road", "E_stored", "E_damper", "newton_iterations_mean"])
        if fmi_type == "CoSimulation":
            log = LogCapture()
            r = simulate_logged(fmus["quarter_car"], log, **kwargs)
            assert "proven at every solve along the acceleration" in log.text(), log.text()
        else:
            r = simulate_fmu(fmus["quarter_car"], **kwargs)
        for name in r.dtype.names:
            assert np.all(np.isfinite(r[name])), name
        late = r["time"] > 0.5
        assert np.ptp(r["F_d"][late]) > 1.5 * np.ptp(r["F_d"][(r["time"] > 0.05) & (r["time"] < 0.3)]), "the voltage stiffens the damper"
        W = r["W_road"][-1]
        bal = W - (r["E_stored"][-1] + r["E_damper"][-1] - r["F_d"][0] * r["l"][-1])
        # co-simulation integrates the energies with the state; CVode to its own tolerance
        assert abs(bal) <= (1e-6 if fmi_type == "CoSimulation" else 1e-3) * abs(W), (fmi_type, bal, W)
        out[fmi_type] = r
    cs, me = out["CoSimulation"], out["ModelExchange"]
    n = min(len(cs), len(me))
    # The memory inputs (lags, delays, the Dahl state) are discrete states that Model Exchange
    # moves at each completed CVode step and co-simulation at each internal step: the two
    # discretize them on different step sequences, so they agree to a few per cent, not to the
    # solver tolerance as a model without memory does.
    assert np.max(np.abs(cs["z2"][:n] - me["z2"][:n])) <= 3e-2 * np.max(np.abs(cs["z2"])), "CS and ME agree"


def soft_duty_loop(loli, tmp_path, effect):
    """`loli loop` on a 40 s duty-cycle record of a damper on a soft mount (0.3 MN/m, linear valve,
    20 µm / 10 N noise) with `effect`: its JSON and its console."""
    rec = tmp_path / "rig.csv"
    subprocess.run([loli, "rig", "--excitation", "duty", "--duration", "40", "--seed", "5", "--effects", effect,
                    "--k-series", "3e5", "--valve-linear", "3000", "--noise-length", "20e-6", "--noise-force", "10",
                    "-o", str(rec)], check=True, capture_output=True)
    out = subprocess.run([loli, "loop", "--data", str(rec), "--json", str(tmp_path / "loop.json"), "--report", str(tmp_path / "rep")],
                         check=True, capture_output=True, text=True)
    return json.loads((tmp_path / "loop.json").read_text()), out.stderr


def assert_written_model_runs_in_the_car(rep, tmp_path, nrmse_test, report_says):
    """What the loop wrote is the model it kept (test NRMSE `nrmse_test`), packs, and runs 3 s in
    the quarter car through fmpy, its energy balance closed."""
    params = json.loads(open(rep["params"]).read())
    names = [i["name"] for i in params["inputs"]]
    assert rep["final"]["inputs"] == names and rep["final"]["nrmse_test"] == pytest.approx(nrmse_test, rel=1e-12)
    assert rep["coupling"]["drive"] == "runs", rep["coupling"]
    assert report_says in (tmp_path / "rep" / "report.md").read_text()
    fmus = pack(rep["params"], tmp_path / "fmu")
    r = simulate_fmu(fmus["quarter_car"], stop_time=3.0, output_interval=1e-3,
                     output=["l", "F_d", "W_road", "E_stored", "E_damper"])
    for name in r.dtype.names:
        assert np.all(np.isfinite(r[name])), name
    W = r["W_road"][-1]
    bal = W - (r["E_stored"][-1] + r["E_damper"][-1] - r["F_d"][0] * r["l"][-1])
    assert abs(bal) <= 1e-6 * abs(W), (bal, W)
    return names


def feeds_back(name):
    return name.startswith("jerk") or name.startswith("a:")


def test_a_loop_model_the_car_cannot_run_is_selected_again_without_the_inputs_that_feed_it_back(loli, tmp_path):
    # a thermal damper on a soft mount under a duty cycle: the loop models the compliance with
    # delayed accelerations and jerk, which the rig never fed back; in the car that loop runs away
    rep, err = soft_duty_loop(loli, tmp_path, "thermal")
    rs = rep["reselection"]
    assert not rs["first_drive"].startswith("runs") and any(feeds_back(n) for n in rs["first_inputs"]), rs
    assert "selected again without offering the inputs that feed the acceleration back" in err, err[-2000:]
    # two car-runnable answers, scored on the training part: the first selection refitted
    # without those inputs, and the selection made without offering them; the lower CV decides
    assert rs["refit_inputs"] == [n for n in rs["first_inputs"] if not feeds_back(n)], rs
    assert rs["refit_nrmse_cv"] > 0 and rs["nrmse_cv"] > 0 and rs["drive"] == "runs", rs
    assert rs["kept"] == (rs["nrmse_cv"] <= rs["refit_nrmse_cv"]), rs
    # here the second selection wins (the refit keeps inputs chosen beside the ones it lost);
    # it is the outcome, and it never offered an input that feeds the acceleration back
    assert rs["kept"], rs
    assert [e["signal"] for e in rep["effects"]] == rs["effects"] and "car_fallback" not in rep, rep.keys()
    offered = [c["signal"] for c in rep["candidates"]] + [c["signal"] for rnd in rep["rounds"] for c in rnd["candidates"]]
    assert offered and not any(feeds_back(n) for n in offered), offered
    names = assert_written_model_runs_in_the_car(rep, tmp_path, rs["nrmse_test"], "selected again without offering")
    assert not any(feeds_back(n) for n in names) and "a" in names, names


def test_a_loop_model_ill_posed_in_the_car_is_refitted_without_the_acceleration(loli, tmp_path):
    # an end stop on a soft mount under a duty cycle: hitting the stop decelerates the stroke as
    # it pushes, so the fit gives the force a steep negative slope in a there, which makes the
    # wheel's equation ill-posed at the default masses; it has no memory inputs to leave out
    rep, err = soft_duty_loop(loli, tmp_path, "endstop")
    fb = rep["car_fallback"]
    assert fb["drive_before"] == "not run: refused at initialization" and fb["kept"], fb
    assert [t["dropped"] for t in fb["tries"]] == [["a"]] and "explicit" in fb["tries"][0]["why"], fb
    assert "the car's equation becomes explicit" in err, err[-2000:]
    names = assert_written_model_runs_in_the_car(rep, tmp_path, fb["nrmse_test_after"], "refitted without")
    assert "a" not in names and "l" in names and "reselection" not in rep, names
    assert rep["coupling"]["guarantee"] == "explicit", rep["coupling"]
    # the cost is stated, and it is a cost: the refit cannot use the acceleration
    assert fb["nrmse_test_after"] > fb["nrmse_test_before"], fb
