"""The damper FMU through fmpy, the real client: validation, F against an independent numpy
evaluation, partials against finite differences, parameter-file swap, failure paths, states."""
import json
import threading

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from conftest import LogCapture, simulate_logged, pack, slave
from loli_ref import LoliRef, linear_damper_file


def test_validate_finds_no_problem(fmus):
    assert validate_fmu(fmus["damper"]) == []


def sine_inputs(default_params, t_end=1.0, n=201):
    v_lo, v_hi = default_params["inputs"][0]["lo"], default_params["inputs"][0]["hi"]
    a_lo, a_hi = default_params["inputs"][1]["lo"], default_params["inputs"][1]["hi"]
    t = np.linspace(0, t_end, n)
    w = 2 * np.pi * 3.0
    v = 0.45 * (v_hi + v_lo) + 0.45 * (v_hi - v_lo) * np.sin(w * t)
    a = 0.5 * (a_hi + a_lo) + 0.4 * (a_hi - a_lo) * np.cos(1.7 * w * t)
    sig = np.array(list(zip(t, v, a)), dtype=[("time", float), ("v", float), ("a", float)])
    return sig


def test_force_equals_an_independent_evaluation_of_the_parameter_file(fmus, default_params):
    sig = sine_inputs(default_params)
    res = simulate_fmu(fmus["damper"], input=sig, stop_time=1.0, output_interval=0.005, output=["v", "a", "F"])
    ref = LoliRef(default_params)
    x = np.column_stack([res["v"], res["a"]])
    assert np.ptp(res["v"]) > 0.5 * (default_params["inputs"][0]["hi"] - default_params["inputs"][0]["lo"])
    np.testing.assert_allclose(res["F"], ref(x), rtol=1e-10, atol=1e-8 * np.abs(ref(x)).max())


def test_partials_match_finite_differences(fmus, default_params):
    sig = sine_inputs(default_params, n=51)
    res = simulate_fmu(fmus["damper"], input=sig, stop_time=1.0, output_interval=0.02, output=["v", "a", "dF_dv", "dF_da"])
    ref = LoliRef(default_params)
    x = np.column_stack([res["v"], res["a"]])
    for j, name in enumerate(["dF_dv", "dF_da"]):
        h = 1e-6 * (ref.hi[j] - ref.lo[j])
        xp, xm = x.copy(), x.copy()
        xp[:, j] += h
        xm[:, j] -= h
        fd = (ref(xp) - ref(xm)) / (2 * h)
        np.testing.assert_allclose(res[name], fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_directional_derivative_is_the_exact_gradient(fmus, default_params):
    fmu, vr = slave(fmus["damper"])
    fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    ref = LoliRef(default_params)
    for v, a in [(0.1, 5.0), (-0.2, -30.0), (0.3, 10.0)]:
        fmu.setReal([vr["v"], vr["a"]], [v, a])
        dv, da = fmu.getReal([vr["dF_dv"], vr["dF_da"]])
        d = fmu.getDirectionalDerivative([vr["F"]], [vr["v"], vr["a"]], [2.0, -3.0])[0]
        assert d == pytest.approx(2.0 * dv - 3.0 * da, rel=1e-12)
        h = 1e-7
        fd = (ref([[v + 2 * h, a - 3 * h]]) - ref([[v - 2 * h, a + 3 * h]]))[0] / (2 * h)
        assert d == pytest.approx(fd, rel=1e-5)
    fmu.terminate()
    fmu.freeInstance()


def test_parameter_file_swap_without_rebuilding(fmus, default_params, tmp_path):
    other = linear_damper_file(tmp_path / "linear.json", c=1234.0, md=-2.5)
    sig = sine_inputs(default_params, n=21)
    res = simulate_fmu(fmus["damper"], input=sig, stop_time=1.0, output_interval=0.05, output=["v", "a", "F"],
                       start_values={"parameterFile": str(other)})
    np.testing.assert_allclose(res["F"], 1234.0 * res["v"] - 2.5 * res["a"], rtol=1e-9, atol=1e-9)
    # A file: URI works too, and the default stays the default.
    res2 = simulate_fmu(fmus["damper"], input=sig, stop_time=1.0, output_interval=0.05, output=["F"],
                        start_values={"parameterFile": other.as_uri()})
    np.testing.assert_allclose(res2["F"], res["F"], rtol=1e-12)
    res3 = simulate_fmu(fmus["damper"], input=sig, stop_time=1.0, output_interval=0.05, output=["v", "a", "F"])
    assert not np.allclose(res3["F"], 1234.0 * res3["v"] - 2.5 * res3["a"])


def test_repacked_default_is_used(default_params, tmp_path):
    other = linear_damper_file(tmp_path / "linear.json", c=777.0, md=0.0)
    fm = pack(other, tmp_path / "fmu")
    res = simulate_fmu(fm["damper"], input=sine_inputs(default_params, n=11), stop_time=1.0, output_interval=0.1,
                       output=["v", "F"])
    np.testing.assert_allclose(res["F"], 777.0 * res["v"], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("content,expect", [
    (None, "cannot read"),
    ('{"format": "loli-damper", "version": 1, "inpu', "not a valid LOLI parameter file"),
    ('{"format": "loli-damper", "version": 9}', "version 9 is not supported"),
])
def test_a_bad_parameter_file_fails_with_the_message_in_the_log(fmus, tmp_path, content, expect):
    path = tmp_path / "bad.json"
    if content is not None:
        path.write_text(content)
    log = LogCapture()
    with pytest.raises(Exception):
        simulate_logged(fmus["damper"], log, stop_time=0.1, start_values={"parameterFile": str(path)})
    assert str(path) in log.text() and expect in log.text(), log.text()


def test_nan_input_is_an_error_naming_the_variable(fmus):
    log = LogCapture()
    fmu, vr = slave(fmus["damper"], log)
    fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.setReal([vr["a"]], [float("nan")])
    assert "input a = NaN is not a finite number" in log.text()
    fmu.freeInstance()


def test_illegal_call_sequence_and_bad_step_are_refused(fmus):
    log = LogCapture()
    fmu, vr = slave(fmus["damper"], log)
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 0.01)  # before initialization
    assert "Illegal call sequence" in log.text()
    fmu.reset()
    fmu.setupExperiment(startTime=0, stopTime=1.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.doStep(0.5, 0.01)  # wrong communication point
    assert "currentCommunicationPoint = 0.5" in log.text()
    fmu.reset()
    fmu.setupExperiment(startTime=0, stopTime=1.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 1.5)  # past the stop time
    assert "past the stop time" in log.text()
    fmu.freeInstance()


def run_steps(fmu, vr, t0, n, h=0.01):
    out = []
    t = t0
    for k in range(n):
        fmu.setReal([vr["v"], vr["a"]], [0.2 * np.sin(7 * t), 10 * np.cos(7 * t)])
        fmu.doStep(t, h)
        t += h
        out.append(fmu.getReal([vr["F"], vr["energy"]]))
    return np.array(out), t


def test_state_get_set_and_serialize_continue_identically(fmus):
    fmu, vr = slave(fmus["damper"])
    fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    _, t = run_steps(fmu, vr, 0.0, 20)
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    a, t_end = run_steps(fmu, vr, t, 30)
    fmu.setFMUstate(state)
    b, _ = run_steps(fmu, vr, t, 30)
    s2 = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(s2)
    c, _ = run_steps(fmu, vr, t, 30)
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert a[-1, 1] > 0, "the dissipated energy grows"
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(s2)
    fmu.freeInstance()


def test_instances_in_threads_give_identical_results(fmus, default_params):
    sig = sine_inputs(default_params, n=101)
    results = [None] * 4

    def work(i):
        results[i] = simulate_fmu(fmus["damper"], input=sig, stop_time=1.0, output_interval=0.01, output=["F"])["F"]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for r in results[1:]:
        assert np.array_equal(r, results[0])


def test_extrapolation_is_reported_once(fmus, default_params):
    log = LogCapture()
    fmu, vr = slave(fmus["damper"], log)
    fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    hi = default_params["inputs"][0]["hi"]
    for k in range(3):
        fmu.setReal([vr["v"]], [2 * hi + k])
        assert np.isfinite(fmu.getReal([vr["F"]])[0])
    warnings = [(s, c) for s, c, m in log.messages if "outside the training box" in m]
    # logged as a Warning (the calls return OK: tests/c_api.rs)
    assert warnings == [(1, "logStatusWarning")], log.text()
    fmu.freeInstance()


def test_libcosim_runs_the_damper(fmus):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    ex = CosimExecution.from_step_size(int(1e7))  # 10 ms
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=fmus["damper"], instance_name="damper"))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    man = CosimManipulator.create_override()
    ex.add_manipulator(man)
    ex.real_initial_value(idx, 0, 0.1)
    ex.real_initial_value(idx, 1, 2.0)
    assert ex.simulate_until(int(1e8))  # 0.1 s
    v, a, F = obs.last_real_values(idx, [0, 1, 5])
    params = json.load(open(__import__("conftest").DEFAULT_PARAMS))
    assert F == pytest.approx(LoliRef(params)([[v, a]])[0], rel=1e-10)
    assert (v, a) == (0.1, 2.0)
