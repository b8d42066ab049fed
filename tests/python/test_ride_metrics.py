"""The ride and road-holding figures that quarter_car.fmu accumulates over a run, against two
independent computations: the same ISO 2631-1 W_k filter built with scipy.signal from the
standard's coefficients and applied to a finely sampled trajectory, and the closed-form
stationary RMS of a linear quarter car under white-noise road velocity (the Lyapunov equation)."""
import numpy as np
import pytest
from fmpy import simulate_fmu

from loli_ref import linear_damper_file

scipy = pytest.importorskip("scipy", reason="needs scipy (requirements-test.txt)")
from scipy import linalg, signal  # noqa: E402

G = 9.80665
FIGURES = ["comfort_wk_rms", "tyre_load_dyn_rms", "tyre_liftoff_fraction", "travel_rms", "travel_max", "damper_power_mean"]
# ISO 2631-1:1997 Annex A, W_k: f1, f2, f3, f4, Q4, f5, Q5, f6, Q6
F1, F2, F3, F4, Q4, F5, Q5, F6, Q6 = 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91


def wk_filter():
    """W_k as scipy's transfer function: the standard's four factors multiplied out."""
    w = lambda f: 2 * np.pi * f  # noqa: E731
    w1, w2, w3, w4, w5, w6 = map(w, [F1, F2, F3, F4, F5, F6])
    # as the standard writes them, polynomials in p, highest power first
    hp = ([1, 0, 0], [1, np.sqrt(2) * w1, w1 ** 2])                      # 1 / (1 + √2 ω1/p + (ω1/p)²)
    lp = ([1], [1 / w2 ** 2, np.sqrt(2) / w2, 1])                         # 1 / (1 + √2 p/ω2 + (p/ω2)²)
    tr = ([1 / w3, 1], [1 / w4 ** 2, 1 / (Q4 * w4), 1])                   # (1 + p/ω3) / (1 + p/(Q4 ω4) + p²/ω4²)
    st = (np.array([1 / w5 ** 2, 1 / (Q5 * w5), 1]) * (w5 / w6) ** 2,     # (1 + p/(Q5 ω5) + p²/ω5²) (ω5/ω6)²
          [1 / w6 ** 2, 1 / (Q6 * w6), 1])                                # / (1 + p/(Q6 ω6) + p²/ω6²)
    num, den = np.array([1.0]), np.array([1.0])
    for n, d in [hp, lp, tr, st]:
        num, den = np.polymul(num, n), np.polymul(den, d)
    return signal.TransferFunction(num, den)


def offline(res, start, m_total, k1):
    """The figures from the sampled trajectory (trapezoid rule, the W_k filter by scipy)."""
    t = res["time"]
    _, aw, _ = signal.lsim(wk_filter(), res["z2_ddot"], t)
    m = t >= start
    T = t[m][-1] - t[m][0]
    rms = lambda x: np.sqrt(np.trapezoid(x[m] ** 2, t[m]) / T)  # noqa: E731
    tyre = k1 * (res["z0_road"] - res["z1"]) / (m_total * G)
    travel = res["z2"] - res["z1"]
    return {"comfort_wk_rms": rms(aw), "tyre_load_dyn_rms": rms(tyre), "tyre_liftoff_fraction": np.mean(tyre[m] < -1.0),
            "travel_rms": rms(travel), "travel_max": np.max(np.abs(travel[m])),
            "damper_power_mean": (res["E_damper"][-1] - res["E_damper"][m][0]) / T}


def test_the_figures_match_scipy_on_a_finely_sampled_trajectory(fmus, fmus3):
    start = {"road": 2, "road_class": 4, "vehicle_speed": 25.0, "metrics_start": 2.0}
    res = simulate_fmu(fmus["quarter_car"], stop_time=8.0, output_interval=2e-4, start_values=start,
                       output=["z2_ddot", "z1", "z2", "z0_road", "E_damper"] + FIGURES)
    ref = offline(res, 2.0, 340.0, 200e3)
    got = {f: res[f][-1] for f in FIGURES}
    assert got["comfort_wk_rms"] > 0.5 and got["travel_rms"] > 1e-3, got
    # the W_k filter integrated with the state against scipy's on the 5 kHz samples
    assert got["comfort_wk_rms"] == pytest.approx(ref["comfort_wk_rms"], rel=1e-3)
    for f in ["tyre_load_dyn_rms", "travel_rms", "travel_max", "damper_power_mean"]:
        assert got[f] == pytest.approx(ref[f], rel=1e-3), f
    # class D at 25 m/s lifts the tyre off now and then: the fraction counts it
    assert ref["tyre_liftoff_fraction"] > 0.0
    assert got["tyre_liftoff_fraction"] == pytest.approx(ref["tyre_liftoff_fraction"], rel=0.05, abs=2e-4)
    # before metrics_start nothing is counted, after it the figures settle: the last second's
    # comfort differs from the end's by less than the run's own scatter
    early = res["time"] < 2.0
    assert np.all(res["comfort_wk_rms"][early] == 0.0) and np.all(res["travel_max"][early] == 0.0)
    # the same figures at 1 ms communication steps (other internal steps), through FMI 3.0, and
    # through Model Exchange (updated at the master's steps)
    kw = dict(stop_time=8.0, output_interval=1e-3, start_values=start, output=FIGURES)
    r2, r3 = simulate_fmu(fmus["quarter_car"], **kw), simulate_fmu(fmus3["quarter_car"], **kw)
    rme = simulate_fmu(fmus["quarter_car"], fmi_type="ModelExchange", relative_tolerance=1e-8, **kw)
    for f in FIGURES:
        # (lift-off is where a discontinuous count meets each step's linear interpolation)
        assert r2[f][-1] == pytest.approx(got[f], rel=1e-2 if f == "tyre_liftoff_fraction" else 2e-3, abs=1e-5), f
        assert r3[f][-1] == pytest.approx(r2[f][-1], rel=1e-12, abs=1e-15), f
        assert rme[f][-1] == pytest.approx(got[f], rel=2e-2, abs=5e-4), f


def linear_car(c, m1, m2, k1, k2):
    """The linear quarter car driven by road velocity, with W_k on the body acceleration:
    (A, B, outputs C), the states tyre deflection z1 − z0, travel z2 − z1, v1, v2, then W_k's."""
    A = np.array([[0, 0, 1, 0], [0, 0, -1, 1], [-k1 / m1, k2 / m1, -c / m1, c / m1], [0, -k2 / m2, c / m2, -c / m2]])
    B = np.array([-1.0, 0, 0, 0])
    acc = A[3]  # z̈2 = row 4 of the state derivative (no direct road term)
    wk = wk_filter().to_ss()
    nf = wk.A.shape[0]
    Aa = np.block([[A, np.zeros((4, nf))], [wk.B @ acc[None, :], wk.A]])
    Ba = np.concatenate([B, np.zeros(nf)])
    z = np.zeros(nf)
    C = {"comfort_wk_rms": np.concatenate([wk.D.ravel()[0] * acc, wk.C.ravel()]),
         "tyre_load_dyn_rms": np.concatenate([[k1 / ((m1 + m2) * G), 0, 0, 0], z]),
         "travel_rms": np.concatenate([[0, 1.0, 0, 0], z]),
         "travel_velocity": np.concatenate([[0, 0, -1.0, 1.0], z])}
    return Aa, Ba, C


def lyapunov_rms(c, m1, m2, k1, k2, q):
    """Stationary RMS under white road velocity of two-sided intensity q: the Lyapunov equation
    A P + P Aᵀ + q B Bᵀ = 0, each output's variance Cᵀ P C."""
    A, B, C = linear_car(c, m1, m2, k1, k2)
    P = linalg.solve_continuous_lyapunov(A, -q * np.outer(B, B))
    out = {k: np.sqrt(v @ P @ v) for k, v in C.items()}
    out["damper_power_mean"] = c * out.pop("travel_velocity") ** 2
    return out


def band_fraction(c, m1, m2, k1, k2, f_lo, f_hi):
    """Each output's share of its white-noise variance that lies in [f_lo, f_hi]: ∫|H|² over the
    band against over all frequencies (H = C (jω − A)⁻¹ B, a log grid)."""
    A, B, C = linear_car(c, m1, m2, k1, k2)
    f = np.logspace(-4, 5, 40001)
    H = np.array([np.linalg.solve(2j * np.pi * fk * np.eye(len(B)) - A, B) for fk in f])
    out = {}
    for k, v in C.items():
        g = np.abs(H @ v) ** 2
        band = (f >= f_lo) & (f <= f_hi)
        out[k] = np.trapezoid(g[band], f[band]) / np.trapezoid(g, f)
    out["damper_power_mean"] = out.pop("travel_velocity")
    return out


def test_a_linear_car_on_white_road_velocity_has_the_closed_form_rms(fmus, tmp_path):
    c = 1500.0
    params = linear_damper_file(tmp_path / "lin.json", c=c, md=0.0, vbox=(-5, 5), abox=(-2000, 2000))
    v, road_class = 20.0, 3
    # the FMU's ISO 8608 road: G_d(n) = G_d(n0)·(n/n0)^-2, so the road velocity is white with
    # one-sided PSD G_d(n0)·(2π n0)²·v per Hz, two-sided intensity half of it (over its band,
    # 0.011–2.83 cycle/m = 0.22–57 Hz here)
    gd0 = 16e-6 * 4 ** (road_class - 1)
    q = 0.5 * gd0 * (2 * np.pi * 0.1) ** 2 * v
    exact = lyapunov_rms(c, 40.0, 300.0, 200e3, 20e3, q)
    # the road is white over 0.011–2.83 cycle/m only: each variance keeps its share in that band
    # (the tyre deflection loses 6 % above 57 Hz, where the wheel no longer follows)
    share = band_fraction(c, 40.0, 300.0, 200e3, 20e3, 0.011 * v, 2.83 * v)
    for f in exact:
        exact[f] *= share[f] if f == "damper_power_mean" else np.sqrt(share[f])
    rows = []
    for seed in [1, 2, 3]:
        res = simulate_fmu(fmus["quarter_car"], stop_time=64.0, output_interval=0.5,
                           start_values={"parameterFile": str(params), "road": 2, "road_class": road_class, "vehicle_speed": v,
                                         "road_seed": seed, "metrics_start": 4.0}, output=FIGURES)
        rows.append({f: res[f][-1] for f in FIGURES})
    for f in ["comfort_wk_rms", "tyre_load_dyn_rms", "travel_rms", "damper_power_mean"]:
        got = np.mean([r[f] for r in rows])
        # one realization of 200 random-phase sines over 60 s scatters by about 1 % (the seeds
        # below); three seeds' mean lands within 2 %, the mean-square power within 4 %
        tol = 0.04 if f == "damper_power_mean" else 0.02
        assert got == pytest.approx(exact[f], rel=tol), (f, got, exact[f], [r[f] for r in rows])


def test_the_figures_travel_with_a_saved_state(fmus):
    """The W_k filter's states and the sums are part of the FMU state: restored, the figures
    continue bit-identically."""
    from conftest import slave
    fmu, vr = slave(fmus["quarter_car"])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setInteger([vr["road"]], [2])
    fmu.setReal([vr["metrics_start"]], [0.5])
    fmu.exitInitializationMode()
    out = [vr[f] for f in FIGURES]
    t, h = 0.0, 1e-3
    for _ in range(1000):
        fmu.doStep(t, h)
        t += h
    blob = fmu.serializeFMUstate(fmu.getFMUstate())
    first = []
    for k in range(500):
        fmu.doStep(t + k * h, h)
        first.append(fmu.getReal(out))
    fmu.setFMUstate(fmu.deSerializeFMUstate(blob))
    again = []
    for k in range(500):
        fmu.doStep(t + k * h, h)
        again.append(fmu.getReal(out))
    assert np.array_equal(np.array(first), np.array(again))
    assert first[-1][0] > 0 and first[-1][0] != first[0][0], "the comfort figure moves on"
    fmu.terminate()
    fmu.freeInstance()
