"""The quarter-car FMU through fmpy: the bare default run, a linear damper against the closed-form
2-DOF response, an independent Python coupling of damper.fmu, the energy balance, failure paths,
states, and libcosim as a second master."""
import json

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from conftest import DEFAULT_PARAMS, LogCapture, simulate_logged, slave
from loli_ref import linear_damper_file

M1, M2, K1, K2 = 40.0, 300.0, 200e3, 20e3


def test_validate_and_bare_default_experiment(fmus):
    assert validate_fmu(fmus["quarter_car"]) == []
    res = simulate_fmu(fmus["quarter_car"])
    assert res["time"][-1] == pytest.approx(4.0)
    for name in res.dtype.names:
        assert np.all(np.isfinite(res[name])), name
    # The default road is the seed's Fig. 7 case: 2 Hz, 5 mm.
    late = res["time"] > 2.0
    assert np.ptp(res["z0_road"][late]) == pytest.approx(0.01, rel=1e-3)
    assert 0.002 < np.ptp(res["l"][late]) < 0.05
    assert res["wellposedness_margin"][-1] > 0
    assert 1.0 <= res["newton_iterations_mean"][-1] <= 3.0


def closed_form(c, md, f, amp):
    """Complex amplitudes of z1, z2 for z0 = amp*sin(wt) with F = c*l_dot + md*l_ddot."""
    s = 2j * np.pi * f
    d = K2 + c * s + md * s**2
    A = np.array([[M2 * s**2 + d, -d], [-d, M1 * s**2 + d + K1]])
    z2, z1 = np.linalg.solve(A, np.array([0.0, K1 * amp]))
    return z1, z2


def fit_harmonic(t, y, f):
    """Complex amplitude X with y ≈ Im(X e^{jwt}) by least squares."""
    w = 2 * np.pi * f
    M = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(M, y, rcond=None)
    return a + 1j * b


@pytest.mark.parametrize("f", [2.0, 5.0, 11.0])
def test_linear_damper_matches_the_closed_form_harmonic_response(fmus, tmp_path, f):
    c, md, amp = 1500.0, 4.0, 0.005
    params = linear_damper_file(tmp_path / "lin.json", c=c, md=md, vbox=(-3, 3), abox=(-500, 500))
    res = simulate_fmu(fmus["quarter_car"], stop_time=12.0, output_interval=0.001,
                       start_values={"parameterFile": str(params), "road_frequency": f, "road_amplitude": amp},
                       output=["z1", "z2", "l", "F_d"])
    late = res["time"] >= 9.0
    t = res["time"][late]
    z1, z2 = closed_form(c, md, f, amp)
    for name, exact in [("z1", z1), ("z2", z2), ("l", z2 - z1)]:
        got = fit_harmonic(t, res[name][late], f)
        assert abs(got) == pytest.approx(abs(exact), rel=1e-4), name
        assert np.angle(got / exact) == pytest.approx(0.0, abs=1e-4), name


def rk4_python_master(damper_fmu, t_end, h, road_f, road_a):
    """Independent coupling: this test integrates the quarter car itself and solves
    R(x) = x + mu*(F(l_dot, x) - F0 + k2*l) - k1*(z1 - z0)/m1 = 0 by Newton with the damper
    FMU's F and dF_da."""
    fmu, vr = slave(damper_fmu)
    fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    mu = 1 / M1 + 1 / M2

    def force(v, a):
        fmu.setReal([vr["v"], vr["a"]], [v, a])
        return fmu.getReal([vr["F"], vr["dF_da"]])

    F0 = force(0.0, 0.0)[0]
    state = {"x": 0.0}

    def rhs(t, y):
        z1, v1, z2, v2 = y
        z0 = road_a * np.sin(2 * np.pi * road_f * t)
        l, ld = z2 - z1, v2 - v1
        x = state["x"]
        for _ in range(50):
            F, dFa = force(ld, x)
            r = x + mu * (F - F0 + K2 * l) - K1 * (z1 - z0) / M1
            dx = -r / (1 + mu * dFa)
            x += dx
            if abs(dx) <= 1e-12 * (1 + abs(x)):
                break
        state["x"] = x
        zs = K1 * (z0 - z1) / (M1 + M2)
        return np.array([v1, zs - M2 / (M1 + M2) * x, v2, zs + M1 / (M1 + M2) * x])

    y = np.zeros(4)
    t = 0.0
    out = [(0.0, *y)]
    n = int(round(t_end / h))
    for k in range(n):
        k1 = rhs(t, y)
        k2 = rhs(t + h / 2, y + h / 2 * k1)
        k3 = rhs(t + h / 2, y + h / 2 * k2)
        k4 = rhs(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t = (k + 1) * h
        out.append((t, *y))
    fmu.freeInstance()
    return np.array(out)


def test_internal_newton_agrees_with_an_independent_python_coupling(fmus):
    # Same RK4 step in both: what remains are the two Newton tolerances (1e-10 relative in the
    # FMU, 1e-12 here) and round-off, so the trajectories must agree to ~1e-7 of their range.
    h, t_end = 2e-4, 0.6
    py = rk4_python_master(fmus["damper"], t_end, h, 5.0, 0.005)
    res = simulate_fmu(fmus["quarter_car"], stop_time=t_end, output_interval=0.01,
                       start_values={"integrator": 1, "internal_step": h, "road_frequency": 5.0}, output=["z1", "z2"])
    idx = np.searchsorted(py[:, 0], res["time"] - 1e-9)
    for col, name in [(1, "z1"), (3, "z2")]:
        scale = np.ptp(py[:, col])
        np.testing.assert_allclose(res[name], py[idx, col], atol=1e-7 * scale, rtol=0)


def test_energy_balance_closes_with_the_nonlinear_21_model_damper(fmus):
    params = json.loads(DEFAULT_PARAMS.read_text())
    assert len(params["local_models"]) == 21
    # The balance closes to the integrator's accuracy: a tight tolerance makes it a test of the
    # coupling, not of the step size.
    res = simulate_fmu(fmus["quarter_car"], stop_time=3.0, output_interval=0.01,
                       start_values={"road_frequency": 5.0, "rtol": 1e-10, "atol": 1e-13},
                       output=["W_road", "E_stored", "E_damper", "F_d", "l"])
    F0 = res["F_d"][0]  # at rest at t = 0
    W = res["W_road"][-1]
    balance = W - (res["E_stored"][-1] + res["E_damper"][-1] - F0 * res["l"][-1])
    assert W > 1.0
    assert abs(balance) <= 1e-6 * abs(W), balance


def test_ill_posed_masses_are_refused_with_the_numbers(fmus):
    log = LogCapture()
    with pytest.raises(Exception):
        simulate_logged(fmus["quarter_car"], log, stop_time=0.1, start_values={"m1": 0.5})
    text = log.text()
    assert "ill-posed" in text and "m1 = 0.5 kg" in text and "m2 = 300 kg" in text, text


def test_nan_road_input_is_an_error_and_nothing_nan_leaves(fmus):
    log = LogCapture()
    fmu, vr = slave(fmus["quarter_car"], log)
    fmu.setupExperiment(startTime=0)
    fmu.setInteger([vr["road"]], [0])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([vr["z0"]], [0.01])
    fmu.doStep(0.0, 0.01)
    with pytest.raises(FMICallException):
        fmu.setReal([vr["z0"]], [float("nan")])
    assert "input z0 = NaN" in log.text()
    fmu.freeInstance()


def test_external_road_input_drives_the_car(fmus):
    t = np.linspace(0, 2, 2001)
    z0 = np.where(t > 0.5, 0.01, 0.0)
    sig = np.array(list(zip(t, z0)), dtype=[("time", float), ("z0", float)])
    res = simulate_fmu(fmus["quarter_car"], input=sig, stop_time=2.0, output_interval=0.001,
                       start_values={"road": 0, "rtol": 1e-10, "atol": 1e-13},
                       output=["z0_road", "z1", "z2", "W_road", "E_stored", "E_damper", "F_d", "l"])
    assert res["z2"][-1] == pytest.approx(0.01, abs=2e-3), "the body follows a 10 mm step"
    F0 = res["F_d"][0]
    bal = res["W_road"][-1] - (res["E_stored"][-1] + res["E_damper"][-1] - F0 * res["l"][-1])
    assert abs(bal) <= 1e-6 * abs(res["W_road"][-1])


def test_state_restore_continues_bit_identically(fmus):
    fmu, vr = slave(fmus["quarter_car"])
    fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    outs = [vr[n] for n in ["z1", "z2", "l_ddot", "F_d", "E_damper"]]
    t, h = 0.0, 0.01
    for _ in range(50):
        fmu.doStep(t, h)
        t += h
    st = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(st)

    def go(t):
        rows = []
        for _ in range(40):
            fmu.doStep(t, h)
            t += h
            rows.append(fmu.getReal(outs))
        return np.array(rows)

    a = go(t)
    fmu.setFMUstate(st)
    b = go(t)
    fmu.setFMUstate(fmu.deSerializeFMUstate(blob))
    c = go(t)
    assert np.array_equal(a, b) and np.array_equal(a, c)
    fmu.freeInstance()


def test_variable_and_partial_communication_steps(fmus):
    fmu, vr = slave(fmus["quarter_car"])
    fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    t = 0.0
    for h in [0.00035, 0.01, 0.0001, 0.02337, 0.0005]:
        fmu.doStep(t, h)
        t += h
    assert fmu.getRealStatus(2) == pytest.approx(t)  # fmi2LastSuccessfulTime
    z_a = fmu.getReal([vr["z2"]])[0]
    fmu.freeInstance()
    res = simulate_fmu(fmus["quarter_car"], stop_time=t, output_interval=t / 7, output=["z2"])
    assert res["z2"][-1] == pytest.approx(z_a, rel=1e-6, abs=1e-12)


def test_libcosim_runs_the_quarter_car(fmus):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    ex = CosimExecution.from_step_size(int(1e6))  # 1 ms
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=fmus["quarter_car"], instance_name="qc"))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.simulate_until(int(1e9))  # 1 s
    ref = simulate_fmu(fmus["quarter_car"], stop_time=1.0, output_interval=0.001, output=["z1", "z2"])
    z1, z2 = obs.last_real_values(idx, [100, 101])
    assert z2 == pytest.approx(ref["z2"][-1], rel=1e-9, abs=1e-12)
    assert z1 == pytest.approx(ref["z1"][-1], rel=1e-9, abs=1e-12)


def test_built_in_roads_bump_and_iso8608(fmus):
    bump = simulate_fmu(fmus["quarter_car"], stop_time=1.5, output_interval=0.001,
                        start_values={"road": 3, "road_amplitude": 0.02, "vehicle_speed": 10.0, "bump_length": 1.0,
                                      "bump_start": 0.5}, output=["z0_road", "z2", "F_d"])
    t, z0 = bump["time"], bump["z0_road"]
    assert np.all(z0[t < 0.5] == 0) and np.all(z0[t > 0.6 + 1e-9] == 0)
    assert z0.max() == pytest.approx(0.02, rel=1e-3)
    assert t[np.argmax(z0)] == pytest.approx(0.55, abs=1e-3)  # crest at half the bump duration
    assert np.abs(bump["z2"]).max() > 0.005, "the body feels the bump"
    rms = {}
    for cls in [3, 4]:
        iso = simulate_fmu(fmus["quarter_car"], stop_time=8.0, output_interval=0.002,
                           start_values={"road": 2, "road_class": cls, "vehicle_speed": 20.0}, output=["z0_road", "z2"])
        assert np.all(np.isfinite(iso["z2"]))
        rms[cls] = np.std(iso["z0_road"])
    # ISO 8608: each class step multiplies the displacement PSD by 4, the RMS by 2.
    assert rms[4] / rms[3] == pytest.approx(2.0, rel=1e-6)
    assert 0.002 < rms[3] < 0.05


def test_an_absolute_tolerance_that_turns_error_control_off_is_refused(fmus):
    # atol = 1e300 switched the error control off: the wheel went to 1e32 m with every status OK
    log = LogCapture()
    with pytest.raises(FMICallException):
        simulate_logged(fmus["quarter_car"], log, stop_time=0.1, output_interval=0.05, start_values={"atol": 1e300})
    assert "atol" in log.text() and "maximum" in log.text(), log.text()
    r = simulate_fmu(fmus["quarter_car"], stop_time=0.5, output_interval=0.05, start_values={"atol": 1e-3})
    assert np.max(np.abs(r["z1"])) < 0.02


def test_a_unix_clock_start_time_runs_as_a_start_at_zero(fmus):
    # with 1.7e9 s the adaptive end test (relative to |t|) swallowed every step: z1 stayed 0
    out = {}
    for t0 in [0.0, 1.7e9]:
        out[t0] = simulate_fmu(fmus["quarter_car"], start_time=t0, stop_time=t0 + 0.3, output_interval=1e-3,
                               start_values={"road": 3, "bump_start": t0 + 0.05})["z1"]
    peak = np.max(np.abs(out[0.0]))
    assert peak > 1e-3
    n = min(len(out[0.0]), len(out[1.7e9]))
    assert np.max(np.abs(out[0.0][:n] - out[1.7e9][:n])) < 1e-3 * peak
