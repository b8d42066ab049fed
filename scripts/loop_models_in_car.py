"""The loop's final dampers in the quarter car (seed Figs. 7 and 8 for each): fmpy drives the
control input u (a step, and for a semi-active damper a slow sine) on the 2 Hz and 5 Hz, 5 mm
roads, with the damper swapped in through the FMU's parameterFile."""
import argparse
import json
import textwrap
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from fmpy import simulate_fmu

# levels inside the records' control range (0–2.3 V), so the lagged-control inputs stay in
# their training box
U_LOW, U_HIGH, T_STEP, STOP = 0.5, 1.5, 2.0, 6.0


def drive(kind):
    t = np.linspace(0.0, STOP, 601)
    if kind == "step":
        u = np.where(t < T_STEP, U_LOW, U_HIGH)
    else:  # a slow sine between the two levels, 0.5 Hz
        u = 0.5 * (U_LOW + U_HIGH) + 0.5 * (U_HIGH - U_LOW) * np.sin(2 * np.pi * 0.5 * t)
    return np.array(list(zip(t, u)), dtype=[("time", float), ("u", float)])


def run(fmu, params, f, kind):
    t0 = time.time()
    # z0 and T are not driven: the built-in road, the default temperature
    r = simulate_fmu(fmu, stop_time=STOP, output_interval=5e-4, input=drive(kind),
                     start_values={"parameterFile": str(params), "road_frequency": f, "road_amplitude": 0.005},
                     output=["l", "l_dot", "F_d", "u", "wellposedness_margin", "newton_iterations", "newton_iterations_mean",
                             "internal_steps"])
    seconds = time.time() - t0
    before, after = (r["time"] > 1.0) & (r["time"] < T_STEP), r["time"] > T_STEP + 1.0
    return r, {
        "road_frequency": f, "drive": kind, "seconds": seconds,
        "F_d_range_low_u": [float(r["F_d"][before].min()), float(r["F_d"][before].max())],
        "F_d_range_high_u": [float(r["F_d"][after].min()), float(r["F_d"][after].max())],
        "wellposedness_margin_min": float(r["wellposedness_margin"].min()),
        "newton_iterations_mean": float(r["newton_iterations_mean"][-1]),
        "newton_iterations_max": int(r["newton_iterations"].max()),
        "internal_steps": int(r["internal_steps"][-1]),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmu", required=True, help="quarter_car.fmu")
    ap.add_argument("--model", action="append", required=True, help="NAME=PARAMS.json=DRIVES (drives: step or step+sine)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    out = Path(a.out)
    summary = {}
    for spec in a.model:
        name, params, drives = spec.split("=")
        meta = json.loads(Path(params).read_text())
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        cases = []
        for ax, f, fig_no in zip(axes, [2.0, 5.0], [7, 8]):
            for kind in drives.split("+"):
                if kind == "sine" and f != 2.0:
                    continue
                r, c = run(a.fmu, params, f, kind)
                cases.append(c)
                if kind == "step":
                    late = r["time"] > 1.0
                    sc = ax.scatter(r["l_dot"][late], r["F_d"][late], c=r["u"][late], s=1, cmap="viridis")
                    fig.colorbar(sc, ax=ax, label="u")
            ax.set_xlabel("dl/dt [m/s]")
            ax.set_ylabel("F_d [N]")
            ax.set_title(f"Fig. {fig_no}: {f:g} Hz, 5 mm road, u step {U_LOW:g} → {U_HIGH:g}")
            ax.grid(alpha=0.3)
        title = f"{name}: F({', '.join(i['name'] for i in meta['inputs'])}), {len(meta['local_models'])} local models"
        fig.suptitle(textwrap.fill(title, 110), fontsize=9)
        fig.tight_layout()
        plot = out / f"quarter_car_{name}.png"
        fig.savefig(plot, dpi=110)
        plt.close(fig)
        summary[name] = {"params": params, "inputs": [i["name"] for i in meta["inputs"]], "local_models": len(meta["local_models"]),
                         "plot": str(plot), "cases": cases}
    (out / "quarter_car_loop.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
