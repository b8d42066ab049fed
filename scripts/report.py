"""Writes out/report.md from what the main job produced (JSON summaries and plots)."""
import argparse
import json
from pathlib import Path


def load(p):
    p = Path(p)
    return json.loads(p.read_text()) if p.exists() else None


def f4(x):
    return "-" if x is None else f"{x:.4f}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out")
    out = Path(ap.parse_args().out)
    tr, st, qc = load(out / "train.json"), load(out / "study.json"), load(out / "quarter_car.json")
    lr, lm, be, nb = load(out / "loop_rig.json"), load(out / "loop_mr.json"), load(out / "bench.json"), load(out / "bench_numpy.json")
    L = ["# loli report", "",
         "Damper force model F(v, a) identified by LOLIMOT from rig data (Šika et al., 2008), packed as FMI 2.0 "
         "co-simulation FMUs and simulated in a quarter car through fmpy.", ""]
    if tr:
        L += ["## Identified damper", "",
              f"Training on the rig's harmonic-block signal (seed Fig. 1), validation on a separate band-limited random run: "
              f"**F({', '.join(tr['inputs'])})** with {tr['models']} local models, NRMSE train {f4(tr['nrmse_train'])}, "
              f"validation {f4(tr['nrmse_validation'])} ({tr['seconds']:.2f} s). Parameter file: `{tr['params']}`.", ""]
    if st:
        L += ["## Input-variant study (seed Fig. 5)", "", "| model | NRMSE train | NRMSE validation |", "|---|---|---|"]
        for v in st["variants"]:
            L.append(f"| {v['variant']} | {f4(v['nrmse_train'])} | {f4(v['nrmse_validation'])} |")
        L += ["", f"![error against splits]({Path(st['plot']).name})", ""]
        for t in st["traces"]:
            L += [f"Process, model and error, {t['segment'].replace('_', ' ')} segment (seed Figs. 2–4):", "",
                  f"![{t['segment']}]({Path(t['plot']).name})", ""]
    if qc:
        L += ["## Quarter car through fmpy (seed Figs. 7 and 8)", "",
              f"`validate_fmu`: {'no problem' if not qc['validate_problems'] else qc['validate_problems']}.", "",
              "| road | amplitude of dl/dt [m/s] | F_d range [N] | body acc. RMS [m/s²] | Newton it. mean | well-posedness margin | energy balance (rel.) |",
              "|---|---|---|---|---|---|---|"]
        for c in qc["cases"]:
            L.append(f"| {c['road_frequency']:g} Hz, 5 mm | {c['l_dot_amplitude']:.4f} | {c['F_d_range'][0]:.0f} … {c['F_d_range'][1]:.0f} | "
                     f"{c['body_acc_rms']:.3f} | {c['newton_iterations_mean']:.2f} | {c['wellposedness_margin']:.3f} | {c['energy_balance_relative']:.1e} |")
        L += ["", "![F_d against dl/dt](quarter_car_fd_ldot.png)", ""]
        if qc.get("ride"):
            L += ["Ride and road-holding figures that `quarter_car.fmu` accumulates itself (outputs at the run's end; "
                  "ISO 8608 road, 20 m/s, 20 s after a 2 s transient):", "",
                  "| road class | comfort W_k RMS [m/s²] | dyn. tyre load RMS / static | lift-off fraction | travel RMS [mm] | travel max [mm] | damper power [W] |",
                  "|---|---|---|---|---|---|---|"]
            for r in qc["ride"]:
                L.append(f"| {r['road_class']} | {r['comfort_wk_rms']:.3f} | {r['tyre_load_dyn_rms']:.3f} | {r['tyre_liftoff_fraction']:.4f} | "
                         f"{1e3 * r['travel_rms']:.2f} | {1e3 * r['travel_max']:.1f} | {r['damper_power_mean']:.1f} |")
            L.append("")
        if qc.get("fmi3"):
            d = qc["fmi3"]["max_abs_difference"]
            L += [f"The FMI 3.0 FMU (`quarter_car-fmi3.fmu`, `validate_fmu`: "
                  f"{'no problem' if not qc['fmi3']['validate_problems'] else qc['fmi3']['validate_problems']}) on the 2 Hz case, "
                  "co-simulation, against the FMI 2.0 one: largest difference "
                  + ", ".join(f"{n} {v:.1e}" for n, v in d.items()) + ".", ""]
    for title, j, d in [("Identification loop: rig data with an undeclared semi-active control", lr, "loop_rig"),
                        ("Identification loop: measured MR damper record (Dyke, NEES-2012-1158, DOI 10.4231/D3V11VM6X)", lm, "loop_mr")]:
        if not j:
            continue
        L += [f"## {title}", "", f"Validation: {j['validation']}.", "",
              "| step | inputs | NRMSE train | NRMSE validation |", "|---|---|---|---|",
              f"| baseline | {', '.join(j['baseline']['inputs'])} | {f4(j['baseline']['nrmse_train'])} | {f4(j['baseline']['nrmse_validation'])} |"]
        for e in j["effects"]:
            L.append(f"| + `{e['signal']}` | {e['description']} | {f4(e['nrmse_train_after'])} | {f4(e['nrmse_validation_after'])} |")
        fs = j["final_stage"]
        L.append(f"| final stage: {fs['alternative']} | {'accepted' if fs['accepted'] else 'rejected (the model after the last effect stays)'}: "
                 f"CV NRMSE {f4(fs['nrmse_cv_before'])} → {f4(fs['nrmse_cv_after'])}, paired p = {fs['p_value']:.1e} | "
                 f"{f4(j['final']['nrmse_train'])} | {f4(j['final']['nrmse_validation'])} |")
        s_ = j["seconds"]
        L += ["", f"Loop time {s_['total']:.1f} s (ranking {s_['ranking']:.1f} s, acceptance {s_['acceptance']:.1f} s, final stage {s_['final_stage']:.1f} s). Full report: [{d}/report.md]({d}/report.md).", "",
              f"![force-velocity before and after]({d}/force_velocity.png)", ""]
        for p in j["plots"]["residuals"]:
            L += [f"![residual]({d}/{Path(p).name})", ""]
        m = j.get("misses")
        if m:
            fin, base = m["final"], m["baseline"]
            r = fin["regions"][fin["most"]]
            L += [f"What the final model still misses: {j['stop']['text']}. Test residual RMS {base['residual_rms']:.1f} N (baseline) → "
                  f"{fin['residual_rms']:.1f} N, {fin['rms_over_noise']:.1f}× the force sensor's sample-to-sample noise; it gathers most at the "
                  f"{r['name']}: {100 * r['error_share']:.0f} % of the squared error in {100 * r['sample_share']:.0f} % of the samples, "
                  f"which points at {r['suggests']}.", "", f"![what the model still misses]({d}/misses.png)", ""]
    ql = load(out / "quarter_car_loop.json")
    if ql:
        L += ["## The loop's dampers in the quarter car (seed Figs. 7 and 8 for each)", "",
              "fmpy drives the control input u on the 2 Hz and 5 Hz, 5 mm roads, the loop's final parameter file swapped in "
              "through `parameterFile`; the quarter car proves the implicit acceleration unique at every solve.", "",
              "| damper | road | u | F_d range, low u [N] | F_d range, high u [N] | min. well-posedness margin | Newton it. mean / max | internal steps | wall s |",
              "|---|---|---|---|---|---|---|---|---|"]
        for name, m in ql.items():
            for c in m["cases"]:
                lo, hi = c["F_d_range_low_u"], c["F_d_range_high_u"]
                L.append(f"| {name} ({len(m['inputs'])} inputs, {m['local_models']} models) | {c['road_frequency']:g} Hz | {c['drive']} | "
                         f"{lo[0]:.0f} … {lo[1]:.0f} | {hi[0]:.0f} … {hi[1]:.0f} | {c['wellposedness_margin_min']:.3f} | "
                         f"{c['newton_iterations_mean']:.2f} / {c['newton_iterations_max']} | {c['internal_steps']} | {c['seconds']:.2f} |")
        L.append("")
        for name, m in ql.items():
            L += [f"![{name} in the quarter car]({Path(m['plot']).name})", ""]
        for title, j in [("semi-active rig damper", lr), ("measured MR damper", lm)]:
            c = (j or {}).get("coupling")
            if c:
                L += [f"Coupling of the {title} (as `loli loop` reports it): guarantee at m1 = {c['m1']:g} kg, m2 = {c['m2']:g} kg: "
                      f"**{c['guarantee']}**; lowest ∂F/∂a over the training data {c['dfda_data_min']:.1f} N·s²/m "
                      f"(every training sample well-posed for m1 ≥ {c['min_wheel_mass_data'] or 0:.1f} kg); lowest found over the "
                      f"product box of its inputs {c['dfda_box_worst']:.1f} with {c['samples_near_worst']} training samples near that point.", ""]
    sweep_md = out / "sweep" / "summary.md"
    if sweep_md.exists():
        # `loli sweep examples/sweep.toml`: its summary, one heading down, and its conflict diagram
        body = sweep_md.read_text().replace("# Damper sweep", "## Damper study on Dask (`loli sweep examples/sweep.toml`)", 1)
        L += [body.replace("(conflict.png)", "(sweep/conflict.png)"), "",
              "The table of every run: `sweep/results.parquet` (and `results.csv`).", ""]
    if be:
        L += ["## Benchmarks", "", f"LOLIMOT training, 2 inputs, 21 local models, {be['threads']} threads:", "",
              "| N | median s | fastest s | runs | µs per sample |", "|---|---|---|---|---|"]
        for r in be["training"]:
            L.append(f"| {r['n']} | {r['seconds']:.4f} | {r['min_seconds']:.4f} | {r['repetitions']} | {r['seconds'] / r['n'] * 1e6:.3f} |")
        L.append("")
        L.append(f"Time grows as N^{be['scaling_exponent']:.2f} (least-squares slope of log t against log N).")
        if nb:
            L.append(f" The straightforward numpy implementation (scripts/lolimot_numpy.py) takes {nb['seconds']:.3f} s for N = {nb['n']} "
                     f"(median of 5; fastest {nb['min_seconds']:.3f} s): **{nb['seconds'] / be['training_seconds_50k']:.1f}×** slower than this trainer "
                     f"by the medians, {nb['min_seconds'] / be['training_min_seconds_50k']:.1f}× by the fastest runs (which the machine's other load disturbs least).")
        q = be.get("quarter_car")
        if q:
            L += ["", f"Quarter car through the FMI layer ({q['local_models']}-model damper, adaptive integrator, 1 ms communication "
                  f"steps): {q['internal_steps_per_second']:.3g} internal steps per second, Newton iterations per solve mean "
                  f"{q['newton_mean']:.2f}, max {q['newton_max']}."]
        f = be.get("integrators")
        if f:
            L += ["", f"### Quarter-car integrators ({f['simulated_seconds']:g} s, {f['communication_step'] * 1e3:g} ms communication steps; "
                  "z1 error against fixed RK4 at 1e-5 s)", "",
                  "| road | integrator | z1 error (rel.) | internal steps | seconds | real-time factor | steps/s | energy balance |",
                  "|---|---|---|---|---|---|---|---|"]
            for r in f["rows"]:
                L.append(f"| {r['road_frequency']:g} Hz | {r['mode']} | {r['z1_error']:.1e} | {r['internal_steps']} | {r['seconds']:.4f} | "
                         f"{r['real_time_factor']:.0f} | {r['internal_steps_per_second']:.3g} | {r['energy_balance']:.1e} |")
            for hz in sorted({r["road_frequency"] for r in f["rows"]}):
                fx = [r for r in f["rows"] if r["road_frequency"] == hz and r["mode"].startswith("fixed")][0]
                ad = [r for r in f["rows"] if r["road_frequency"] == hz and r["mode"].startswith("adaptive")][0]
                L.append(f"\n{hz:g} Hz: the adaptive default is **{fx['seconds'] / ad['seconds']:.1f}×** faster than fixed RK4 at 1e-4 s, "
                         f"with z1 within {ad['z1_error']:.1e} of the reference.")
            L += ["", f"One damper evaluation with its gradient takes {f['eval_seconds'] * 1e9:.0f} ns, so fixed RK4 (4 stages × 2 Newton "
                  f"evaluations) is bounded by {f['fixed_eval_bound_steps_per_second']:.3g} steps/s; a feature that remembers 2 s "
                  f"(`v:delay(2s)`) changes the run time by ×{f['delay_feature_time_ratio']:.2f}."]
        sc = be.get("scaling")
        if sc:
            L += ["", "### Quarter car against the damper's inputs and local models (synthetic LOLIMOT-like dampers, default road, 1 ms steps)", "",
                  "| inputs | local models | init s | guarantee | s per simulated s | × the 2-input, 21-model | certificate share | blended models on a line |",
                  "|---|---|---|---|---|---|---|---|"]
            for r in sc:
                L.append(f"| {r['inputs']} | {r['models']} | {r['init_seconds']:.3f} | {r['guarantee']} | {r['seconds_per_simulated_second']:.4f} | "
                         f"{r['ratio_to_smallest']:.1f} | {100 * r['certificate_share']:.0f} % | {r['line_models'] or '-'} |")
        lp = be.get("loop_scaling")
        if lp:
            L += ["", "### The identification loop against the record's length (`loli bench --loop`: semi-active rig records, 1 kHz, the loop's defaults at the default window)", "",
                  "| samples | seconds | ranking | acceptance | final stage | effects | final local models | test NRMSE |", "|---|---|---|---|---|---|---|---|"]
            for r in lp:
                s = r["seconds"]
                L.append(f"| {r['samples']} | {s['total']:.1f} | {s['ranking']:.1f} | {s['acceptance']:.1f} | {s['final_stage']:.1f} | "
                         f"{r['effects']} | {r['final_models']} | {r['nrmse_test']:.4f} |")
            if be.get("loop_exponent") is not None:
                L.append(f"\nThe loop's time grows as N^{be['loop_exponent']:.2f} over these lengths (least squares of log t against log N); "
                         "the ranking works on a subsample of at most 20 000 samples, the cross-validation and the final stage on all of the training part.")
        df = be.get("deep_fits")
        if df:
            L += ["", "### A deep fit: the lazy worst-leaf pick against every local loss computed anew after each split (`loli bench`, rig v, a and their delayed copies, best of the repetitions)", "",
                  "| inputs | samples | local models | seconds | every loss anew, seconds | ratio | the same tree |", "|---|---|---|---|---|---|---|"]
            for r in df:
                L.append(f"| {r['inputs']} | {r['samples']} | {r['models']} | {r['seconds']:.3f} | {r['eager_seconds']:.3f} | "
                         f"{r['eager_seconds'] / r['seconds']:.2f}× | {'yes' if r['same_tree'] else 'NO'} |")
        for title, j in [("measured MR damper", lm), ("semi-active rig damper", lr)]:
            s = (j or {}).get("seconds")
            if s:
                L.append(f"\nThe loop on the {title} record (the main job's run above): {s['total']:.1f} s — ranking {s['ranking']:.1f}, "
                         f"acceptance {s['acceptance']:.1f}, final stage {s['final_stage']:.1f}.")
        c = be.get("certify")
        if c:
            L += ["", "### Well-posedness proof against the number of local models (synthetic LOLIMOT-like dampers, 40 kg / 300 kg)", "",
                  "| local models | seconds | boxes | certified bound of 1 + μ·∂F/∂a |", "|---|---|---|---|"]
            for r in c:
                L.append(f"| {r['models']} | {r['seconds']:.4f} | {r['boxes']} | {r['bound']:.4f} |")
        L.append("")
    text = "\n".join(L) + "\n"
    tmp = out / ".report.md.tmp"
    tmp.write_text(text)
    tmp.replace(out / "report.md")
    check_readme(out, tr, lr, lm)


def key_figures(tr, lr, lm):
    """The README's key figures, as this run gives them (rounded as the README writes them)."""
    rows = []
    if tr:
        rows.append(("F(v, a), 21 local models, validation NRMSE (rig)", f"{tr['nrmse_validation']:.3f}"))
    for name, j in [("semi-active rig record", lr), ("measured MR record", lm)]:
        if j:
            rows.append((f"loop on the {name}: final test NRMSE", f"{j['final']['nrmse_test']:.4f}"))
            rows.append((f"loop on the {name}: final local models", str(j["final_stage"]["models"])))
    return rows


def check_readme(out, tr, lr, lm):
    """The key-figure table of README.md against this run: said, never silently stale. The
    table is written to out/key_figures.md; the README's block between the markers must match."""
    rows = key_figures(tr, lr, lm)
    table = "\n".join(["| figure | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows])
    (out / "key_figures.md").write_text(table + "\n")
    readme = Path(__file__).resolve().parents[1] / "README.md"
    text = readme.read_text() if readme.exists() else ""
    a, b = "<!-- key-figures -->", "<!-- /key-figures -->"
    if a not in text or b not in text:
        print("README key figures: no block to check")
        return
    block = text.split(a, 1)[1].split(b, 1)[0]
    stale = [f"{k}: README {cell}, this run {v}" for k, v in rows
             for cell in [next((ln.split("|")[2].strip() for ln in block.splitlines() if ln.startswith(f"| {k} |")), "missing")]
             if cell != v]
    if stale:
        print("README key figures differ from this run (out/key_figures.md has the table):\n  " + "\n  ".join(stale))
    else:
        print(f"README key figures: all {len(rows)} match this run")


if __name__ == "__main__":
    main()
