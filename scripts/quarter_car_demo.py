"""The seed's Fig. 7 and 8: damper force against relative velocity of the quarter car on a
2 Hz and a 5 Hz, 5 mm harmonic road, simulated by fmpy from quarter_car.fmu."""
import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmu", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    out = Path(a.out)
    problems = validate_fmu(a.fmu)
    summary = {"validate_problems": problems, "cases": []}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, f, fig_no in zip(axes, [2.0, 5.0], [7, 8]):
        res = simulate_fmu(a.fmu, stop_time=6.0, output_interval=0.0005,
                           start_values={"road_frequency": f, "road_amplitude": 0.005})
        late = res["time"] >= 3.0
        ax.plot(res["l_dot"][late], res["F_d"][late], lw=1.2)
        ax.set_xlabel("dl/dt [m/s]")
        ax.set_ylabel("F_d [N]")
        ax.set_title(f"Fig. {fig_no}: {f:g} Hz, 5 mm road")
        ax.grid(alpha=0.3)
        np.savetxt(out / f"quarter_car_{f:g}Hz.csv", np.column_stack([res[n] for n in ["time", "z0_road", "z1", "z2", "l", "l_dot", "l_ddot", "F_d"]]),
                   delimiter=",", header="time,z0,z1,z2,l,l_dot,l_ddot,F_d", comments="")
        F0 = res["F_d"][0]
        W = res["W_road"][-1]
        bal = W - (res["E_stored"][-1] + res["E_damper"][-1] - F0 * res["l"][-1])
        summary["cases"].append({
            "road_frequency": f, "l_dot_amplitude": float(np.ptp(res["l_dot"][late]) / 2),
            "F_d_range": [float(res["F_d"][late].min()), float(res["F_d"][late].max())],
            "body_acc_rms": float(np.sqrt(np.mean(res["z2_ddot"][late] ** 2))),
            "newton_iterations_mean": float(res["newton_iterations_mean"][-1]),
            "wellposedness_margin": float(res["wellposedness_margin"][-1]),
            "energy_balance_relative": float(abs(bal) / abs(W)),
        })
    # The ride figures the FMU accumulates itself, over ISO 8608 roads A-D at 20 m/s.
    figures = ["comfort_wk_rms", "tyre_load_dyn_rms", "tyre_liftoff_fraction", "travel_rms", "travel_max", "damper_power_mean"]
    summary["ride"] = []
    for cls, name in enumerate("ABCD", start=1):
        r = simulate_fmu(a.fmu, stop_time=22.0, output_interval=0.1, output=figures,
                         start_values={"road": 2, "road_class": cls, "vehicle_speed": 20.0, "metrics_start": 2.0})
        summary["ride"].append({"road_class": name, "speed": 20.0, **{f: float(r[f][-1]) for f in figures}})
    # The FMI 3.0 FMU that `loli pack` wrote beside it: the same case through the FMI 3.0 API.
    fmu3 = Path(a.fmu).with_name(Path(a.fmu).stem + "-fmi3.fmu")
    if fmu3.exists():
        kw = dict(stop_time=6.0, output_interval=0.0005, start_values={"road_frequency": 2.0, "road_amplitude": 0.005})
        r2, r3 = simulate_fmu(a.fmu, **kw), simulate_fmu(str(fmu3), **kw)
        names = ["z1", "z2", "l_ddot", "F_d", "E_damper"]
        summary["fmi3"] = {"validate_problems": validate_fmu(str(fmu3)),
                           "max_abs_difference": {n: float(np.max(np.abs(r3[n] - r2[n]))) for n in names}}
    fig.tight_layout()
    fig.savefig(out / "quarter_car_fd_ldot.png", dpi=110)
    (out / "quarter_car.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
