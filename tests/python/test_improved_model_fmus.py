"""The identification loop's improved damper runs in both FMUs: a control-input effect becomes
an FMU input, a length effect is computed by the quarter car."""
import re
import json
import subprocess

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException

from conftest import LogCapture, simulate_logged, slave


def rig_loop(loli, d, effect, seed, *loop_args):
    """A 40 s random rig record with `effect` switched on, and `loli loop` on it: its JSON."""
    subprocess.run([loli, "rig", "--excitation", "random", "--duration", "40", "--seed", str(seed), "--effects", effect,
                    "-o", str(d / "rig.csv")], check=True, capture_output=True)
    subprocess.run([loli, "loop", "--data", str(d / "rig.csv"), "--json", str(d / "loop.json"), "--report", str(d / "rep"),
                    *loop_args], check=True, capture_output=True)
    return json.loads((d / "loop.json").read_text())


@pytest.fixture(scope="module")
def semiactive_params(loli, tmp_path_factory):
    # the loop's own final model, at the size chosen on the data (over a hundred local models on
    # six inputs): the quarter car proves its implicit equation at every solve
    rep = rig_loop(loli, tmp_path_factory.mktemp("loop"), "semiactive", 3)
    assert len(json.loads(open(rep["params"]).read())["local_models"]) > 100, "the loop's own model, not a smaller one"
    # the control column, through a lag near the rig's 15 ms field lag
    first = rep["effects"][0]
    m = re.fullmatch(r"u:lowpass\(([0-9.]+)ms\)", first["signal"])
    assert m and 8.0 <= float(m.group(1)) < 30.0 and first["kind"] == "control", first
    assert rep["final"]["nrmse_validation"] <= 0.5 * rep["baseline"]["nrmse_validation"]
    # the window chosen again for the final inputs: the scan's best, and the parameter file's
    w = rep["final_window"]
    assert w["window_ms"] == min(w["scan"], key=lambda p: p[1])[0]
    # the final model takes that window only when the final stage passes its test
    assert rep["window_ms"] == (w["window_ms"] if rep["final_stage"]["accepted"] else w["selection_ms"])
    assert w["selection_ms"] in [p[0] for p in w["scan"]] and all(p[0] <= 2 * w["selection_ms"] for p in w["scan"])
    assert json.loads(open(rep["params"]).read())["provenance"]["window_ms"] == rep["window_ms"]
    return rep["params"]


def test_control_effect_is_an_input_of_the_damper_fmu(fmus, semiactive_params):
    p = json.load(open(semiactive_params))
    u_inputs = [i for i in p["inputs"] if i.get("fmu_input") == "u"]
    assert len(u_inputs) == 1 and u_inputs[0]["name"].startswith("u:lowpass(")
    t = np.linspace(0, 1, 1001)
    res = {}
    for level in [0.0, 2.0]:
        w = 2 * np.pi * 3
        sig = np.array([(ti, 0.2 * np.sin(w * ti), 0.2 * w * np.cos(w * ti), level)
                        for ti in t], dtype=[("time", float), ("v", float), ("a", float), ("u", float)])
        res[level] = simulate_fmu(fmus["damper"], input=sig, stop_time=1.0, output_interval=0.001, output=["F"],
                                  start_values={"parameterFile": semiactive_params})["F"]
        assert np.all(np.isfinite(res[level]))
    late = t[:len(res[0.0])] > 0.5
    # The rig's valve forces scale with 1 + 0.5·u: a 2 V control roughly doubles the force.
    ratio = np.abs(res[2.0][late]).mean() / np.abs(res[0.0][late]).mean()
    assert 1.5 < ratio < 2.6, ratio


def test_quarter_car_runs_the_improved_damper_with_its_control_input(fmus, semiactive_params):
    # At full control the rig damper is 2.25x harder, and its identified dF/da is strongly
    # negative (the Maxwell lag c²/k_s grows with c²): with a light enough wheel 1 + mu*dF/da < 0
    # and the quarter car rightly refuses at full control. A 120 kg (truck) wheel keeps it well-posed. With memory
    # inputs the guarantee is proven at every solve (their product box holds input combinations
    # no trajectory reaches): the refusal comes at the first solve that cannot be proven unique,
    # with its point, or at initialization when the whole box is refuted.
    log = LogCapture()
    with pytest.raises(FMICallException) as e:
        simulate_logged(fmus["quarter_car"], log, stop_time=0.5, start_values={"parameterFile": semiactive_params, "m1": 10.0, "u": 2.0})
    assert e.value.status == 3
    assert "every solve" in log.text() or e.value.function == "fmi2ExitInitializationMode", log.text()
    text = log.text()
    assert "m1 = 10 kg" in text and re.search(r"ill-posed for m1|cannot be proven unique for m1|lost its unique root", text), text
    out = {}
    for level in [0.0, 2.0]:
        t = np.linspace(0, 3, 31)
        sig = np.array([(ti, level) for ti in t], dtype=[("time", float), ("u", float)])
        r = simulate_fmu(fmus["quarter_car"], input=sig, stop_time=3.0, output_interval=0.001,
                         start_values={"parameterFile": semiactive_params, "road_frequency": 5.0, "m1": 120.0},
                         output=["l_dot", "F_d", "wellposedness_margin"])
        for name in r.dtype.names:
            assert np.all(np.isfinite(r[name])), name
        out[level] = r
    late = out[0.0]["time"] > 1.5
    # A harder damper (u = 2) moves less: the relative velocity amplitude falls.
    assert np.ptp(out[2.0]["l_dot"][late]) < 0.9 * np.ptp(out[0.0]["l_dot"][late])


def test_length_effect_is_computed_by_the_quarter_car(fmus, loli, tmp_path):
    # A 10 % floor keeps the model to the gas spring and the large terms: each further small
    # memory term (the 3 % default takes up to five) widens the box the FMU must prove. Without
    # the final stage (a third of the loop's time): the loop's final-stage models run in the car
    # in the semi-active test above and in test_loop_models_in_quarter_car.py.
    rep = rig_loop(loli, tmp_path, "gas", 3, "--min-gain", "0.1", "--final-models-max", "0")
    # the gas spring: a force of the length (plain, or lagged a little: a position effect either way)
    assert rep["final"]["inputs"][:2] == ["v", "a"] and rep["final"]["inputs"][2].split(":")[0] == "l"
    assert rep["final"]["nrmse_validation"] < 0.5 * rep["baseline"]["nrmse_validation"]
    res = simulate_fmu(fmus["quarter_car"], stop_time=2.0, output_interval=0.001,
                       start_values={"parameterFile": rep["params"]},
                       output=["l", "F_d", "W_road", "E_stored", "E_damper"])
    # Gas spring F = -(300 N - 4 N/mm·l): the force at rest is the preload, and it enters the
    # static balance (energy still balances with F_d0·Δl).
    assert res["F_d"][0] == pytest.approx(-300.0, abs=40.0)
    W = res["W_road"][-1]
    bal = W - (res["E_stored"][-1] + res["E_damper"][-1] - res["F_d"][0] * res["l"][-1])
    assert abs(bal) <= 1e-6 * abs(W)


@pytest.fixture(scope="module")
def thermal_params(loli, tmp_path_factory):
    d = tmp_path_factory.mktemp("thermal")
    # the 10 % floor and 21 local models keep the model to the thermal term and the large ones
    rep = rig_loop(loli, d, "thermal", 5, "--min-gain", "0.1", "--final-models-max", "0")
    first = rep["effects"][0]
    assert first["kind"] == "thermal" and first["signal"].startswith("energy:leak("), first
    return rep["params"], d / "rig.csv"


def test_thermal_effect_heats_the_damper_fmu_as_loli_eval_does(fmus, loli, thermal_params, tmp_path):
    """The heat held against cooling is a state of the damper FMU fed by its own force: the FMU
    gives `loli eval`'s force on the record, and a steady drive fades the force as it heats."""
    params, rig = thermal_params
    out = tmp_path / "pred.csv"
    r = subprocess.run([loli, "eval", "--params", params, "--data", str(rig), "--csv", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    d = np.genfromtxt(out, delimiter=",", names=True)[:10001]
    # Step by step (simulate_fmu reads F after the step, with the heat already moved on): the
    # inputs of sample k set, F read, then one step.
    fmu, vrs = slave(fmus["damper"])
    fmu.setupExperiment(startTime=0.0)
    fmu.setString([vrs["parameterFile"]], [params])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    F = np.empty(len(d))
    for k in range(len(d)):
        fmu.setReal([vrs["v"], vrs["a"]], [d["v_m_per_s"][k], d["a_m_per_s2"][k]])
        F[k] = fmu.getReal([vrs["F"]])[0]
        fmu.doStep(d["time_s"][k], 1e-3)
    fmu.terminate()
    fmu.freeInstance()
    np.testing.assert_allclose(F, d["force_model_N"], rtol=1e-9, atol=1e-9)
    # A steady 3 Hz drive for 20 s: the force amplitude fades as the oil heats.
    t = np.arange(0, 20.0005, 1e-3)
    w = 2 * np.pi * 3
    sig = np.array(list(zip(t, 0.2 * np.sin(w * t), 0.2 * w * np.cos(w * t))), dtype=[("time", float), ("v", float), ("a", float)])
    F = simulate_fmu(fmus["damper"], input=sig, stop_time=20.0, output_interval=1e-3, output=["F"],
                     start_values={"parameterFile": params})["F"]
    early, late = np.ptp(F[(t > 1) & (t < 3)]), np.ptp(F[t > 18])
    assert late < 0.95 * early, (early, late)


def test_quarter_car_balances_energy_with_the_thermal_damper(fmus, thermal_params):
    params, _ = thermal_params
    res = simulate_fmu(fmus["quarter_car"], stop_time=3.0, output_interval=0.001,
                       start_values={"parameterFile": params, "road_frequency": 3.0},
                       output=["l", "F_d", "W_road", "E_stored", "E_damper"])
    for name in res.dtype.names:
        assert np.all(np.isfinite(res[name])), name
    W = res["W_road"][-1]
    bal = W - (res["E_stored"][-1] + res["E_damper"][-1] - res["F_d"][0] * res["l"][-1])
    assert W > 0 and abs(bal) <= 1e-6 * abs(W), (W, bal)
