"""Both FMUs as FMI 2.0 Model Exchange, through fmpy's own solvers (CVode and Euler), against
their co-simulation results: the master integrates, the FMU gives derivatives."""
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model

from conftest import LogCapture, unzipped


def test_both_interfaces_are_declared_with_one_binary(fmus):
    for name, fmu in fmus.items():
        md = read_model_description(fmu)
        assert md.coSimulation.modelIdentifier == md.modelExchange.modelIdentifier == name
    qc = read_model_description(fmus["quarter_car"])
    states = [d.variable.name for d in qc.derivatives]
    assert [s for s in states] == ["z1_dot", "z2_dot", "z1_ddot", "z2_ddot", "P_road", "P_damper"]


@pytest.mark.parametrize("road", [1, 3])
def test_quarter_car_cvode_agrees_with_co_simulation(fmus, road):
    kw = dict(stop_time=2.0, output_interval=1e-3, start_values={"road": road}, output=["z1", "z2", "F_d", "l_ddot", "E_damper"])
    cs = simulate_fmu(fmus["quarter_car"], fmi_type="CoSimulation", **kw)
    me = simulate_fmu(fmus["quarter_car"], fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8, **kw)
    assert np.ptp(cs["z2"]) > 1e-3, "the road moves the body"
    # The bump's start and end are time events: CVode stops there (rows at the events are
    # extra), and so cannot step over a bump that starts on a road at rest.
    t = cs["time"]
    for k in ["z1", "z2", "F_d", "l_ddot", "E_damper"]:
        scale = np.max(np.abs(cs[k]))
        # Two integrators, both error-controlled (DOPRI5 rtol 1e-6 inside, CVode rtol 1e-8).
        assert np.max(np.abs(np.interp(t, me["time"], me[k]) - cs[k])) <= 2e-5 * scale, k


def test_quarter_car_euler_converges_to_co_simulation_at_first_order(fmus):
    # fmpy's Euler takes one step per output interval
    err = []
    for h in [1e-4, 5e-5]:
        kw = dict(stop_time=1.0, output_interval=h, output=["z2"])
        cs = simulate_fmu(fmus["quarter_car"], fmi_type="CoSimulation", **kw)
        me = simulate_fmu(fmus["quarter_car"], fmi_type="ModelExchange", solver="Euler", step_size=h, **kw)
        err.append(np.max(np.abs(me["z2"] - cs["z2"])))
    assert err[1] < 0.02 * np.ptp(cs["z2"])
    # Halving the step halves the error: the derivatives are the co-simulation's equations.
    assert 1.6 < err[0] / err[1] < 2.4, err


def test_damper_model_exchange_agrees_with_co_simulation(fmus):
    t = np.linspace(0.0, 1.0, 101)
    sig = np.array(list(zip(t, 0.3 * np.sin(2 * np.pi * 2 * t), 0.3 * 2 * np.pi * 2 * np.cos(2 * np.pi * 2 * t))),
                   dtype=[("time", float), ("v", float), ("a", float)])
    kw = dict(stop_time=1.0, output_interval=1e-4, input=sig, output=["F", "energy", "dF_dv"])
    cs = simulate_fmu(fmus["damper"], fmi_type="CoSimulation", **kw)
    me = simulate_fmu(fmus["damper"], fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-9, **kw)
    # fmpy holds a co-simulation input over each step and interpolates it for Model Exchange:
    # the force differs by about one output interval's change.
    dF = np.max(np.abs(np.diff(cs["F"])))
    assert np.max(np.abs(me["F"] - cs["F"])) <= 2 * dF
    # energy: CVode integrates F·v; co-simulation sums it with the inputs held over each step
    assert me["energy"][-1] > 0
    assert abs(me["energy"][-1] - cs["energy"][-1]) <= 2e-3 * cs["energy"][-1]


def test_energy_balance_closes_in_model_exchange(fmus):
    res = simulate_fmu(fmus["quarter_car"], fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                       stop_time=3.0, output_interval=0.01, start_values={"road_frequency": 5.0},
                       output=["W_road", "E_damper", "E_stored", "F_d", "l"])
    # road work = damper heat + stored energy, less the work of the damper's force at rest
    # (W_road and E_damper are continuous states; the FMU knows dz0/dt of a built-in road)
    W = res["W_road"][-1]
    balance = W - (res["E_stored"][-1] + res["E_damper"][-1] - res["F_d"][0] * res["l"][-1])
    assert W > 1.0
    assert abs(balance) <= 1e-6 * abs(W), balance


def raw_me(fmu_path, log):
    """An fmpy FMU2Model, instantiated and initialized, in continuous-time mode."""
    md = read_model_description(fmu_path)
    m = FMU2Model(guid=md.guid, unzipDirectory=unzipped(fmu_path), modelIdentifier=md.modelExchange.modelIdentifier,
                  instanceName="me")
    m.instantiate(loggingOn=True)
    m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    m.exitInitializationMode()
    m.newDiscreteStates()
    m.enterContinuousTimeMode()
    return m, md


def test_derivatives_are_the_state_variables_rates(fmus):
    import ctypes
    m, md = raw_me(fmus["quarter_car"], LogCapture())
    vr = {v.name: v.valueReference for v in md.modelVariables}
    x = [0.001, 0.002, 0.1, -0.05, 0.0, 0.0]
    m.setTime(0.1)
    m.setContinuousStates((ctypes.c_double * 6)(*x), 6)
    buf = (ctypes.c_double * 6)()
    m.getDerivatives(buf, 6)
    dx = list(buf)
    got = m.getReal([vr[n] for n in ["z1_dot", "z2_dot", "z1_ddot", "z2_ddot", "l_ddot", "F_d", "l_dot"]])
    assert dx[0] == got[0] == x[2] and dx[1] == got[1] == x[3]
    assert dx[2] == got[2] and dx[3] == got[3]
    # Newton's l̈ closes the two mass balances: z2'' - z1'' = l̈
    assert got[3] - got[2] == pytest.approx(got[4], rel=1e-12, abs=1e-12)
    assert dx[5] == pytest.approx(got[5] * got[6], rel=1e-12)
    m.getContinuousStates(buf, 6)
    assert list(buf) == x
    m.terminate()
    m.freeInstance()


def test_a_wrong_state_count_is_refused_with_the_right_one(fmus):
    log = LogCapture()
    md = read_model_description(fmus["damper"])
    m = FMU2Model(guid=md.guid, unzipDirectory=unzipped(fmus["damper"]), modelIdentifier="damper", instanceName="me")
    from conftest import _KEEP
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
    from fmpy import calloc, free
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    _KEEP.append(cb)
    m.instantiate(callbacks=cb, loggingOn=True)
    m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    m.exitInitializationMode()
    m.newDiscreteStates()
    m.enterContinuousTimeMode()
    from fmpy.fmi1 import FMICallException
    import ctypes
    with pytest.raises(FMICallException):
        m.getDerivatives((ctypes.c_double * 3)(), 3)
    assert "nx = 3, but this model has 1 continuous states" in log.text(), log.text()
    m.freeInstance()


FMI_SIM = shutil.which("fmi-sim") or (str(Path.home() / ".cargo/bin/fmi-sim") if (Path.home() / ".cargo/bin/fmi-sim").exists() else None)


@pytest.mark.skipif(FMI_SIM is None, reason="needs the Rust fmi-sim (`cargo install --locked fmi-sim`, scripts/setup.sh does it)")
@pytest.mark.parametrize("interface", ["co-simulation", "model-exchange"])
def test_the_rust_fmi_sim_runs_both_interfaces(fmus, tmp_path, interface):
    out = tmp_path / "out.csv"
    r = subprocess.run([FMI_SIM, "--model", fmus["quarter_car"], "-o", str(out), interface, "--step", "1e-4", "-f", "1", "-n", "0"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    data = np.genfromtxt(out, delimiter=",", names=True)
    ref = simulate_fmu(fmus["quarter_car"], fmi_type="CoSimulation", stop_time=1.0, output_interval=1e-3, output=["z2", "F_d"])
    z2 = np.interp(ref["time"], data["time"], data["z2"])
    # co-simulation: the FMU's own integrator at every step size; Model Exchange: fmi-sim's
    # forward Euler at 1e-4 s, first order
    tol = 1e-6 if interface == "co-simulation" else 2e-2
    assert np.max(np.abs(z2 - ref["z2"])) <= tol * np.ptp(ref["z2"]), interface
    assert int(data["damper_fingerprint"][-1]) > 0


def test_damper_jacobian_by_directional_derivatives_matches_differences(tmp_path):
    """Model Exchange's Jacobian of the damper (power and F over the input v and the state
    energy) from fmi2GetDirectionalDerivative, against central differences of the outputs."""
    import ctypes
    import json as _json
    from conftest import pack
    boxes = [("v", "m/s", -1.0, 1.0, 1500.0), ("energy", "J", 0.0, 100.0, -2.0)]
    d = {"format": "loli-damper", "version": 1,
         "inputs": [{"name": n, "unit": u, "lo": lo, "hi": hi} for n, u, lo, hi, _ in boxes],
         "output": {"name": "F", "unit": "N"}, "k_sigma": 1 / 3,
         # two local models split along v, so the validities make F nonlinear
         "local_models": [{"centre": [c, 0.5], "sigma": [0.3, 1 / 3], "weights": [w0, 1500.0 * s, -2.0 * 100.0]}
                          for c, w0, s in [(0.25, -1500.0, 1.0), (0.75, -1400.0, 1.5)]]}
    (tmp_path / "e.json").write_text(_json.dumps(d))
    fmu_path = pack(tmp_path / "e.json", tmp_path / "fmu")["damper"]
    m, md = raw_me(fmu_path, LogCapture())
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def out(v, e):
        m.setReal([vr["v"]], [v])
        m.setContinuousStates((ctypes.c_double * 1)(e), 1)
        return m.getReal([vr["F"], vr["power"]])

    v0, e0 = 0.3, 20.0
    out(v0, e0)
    jac = {(u, k): m.getDirectionalDerivative([vr[u]], [vr[k]], [1.0])[0] for u in ["F", "power"] for k in ["v", "energy"]}
    hv, he = 1e-6, 1e-4
    num = {}
    for j, u in enumerate(["F", "power"]):
        num[(u, "v")] = (out(v0 + hv, e0)[j] - out(v0 - hv, e0)[j]) / (2 * hv)
        num[(u, "energy")] = (out(v0, e0 + he)[j] - out(v0, e0 - he)[j]) / (2 * he)
    for key in jac:
        assert jac[key] == pytest.approx(num[key], rel=1e-6, abs=1e-6), (key, jac[key], num[key])
    assert jac[("F", "energy")] != 0.0
    m.freeInstance()
