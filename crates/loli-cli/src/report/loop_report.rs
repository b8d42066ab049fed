//! The loop's report: the final parameter file, residual and force–velocity plots, Markdown,
//! and the JSON contract (`baseline`, `candidates`, `effects`, `final`, `params`).

use super::plot::{panels, thin, PlotError, Series};
use super::{write_atomic, ReportError};
use crate::idloop::{loop_data, Effect, LoopData, LoopOptions, LoopOutcome};
use crate::misses::Misses;
use crate::pipeline::{Prepared, Trained};
use loli_model::model::LoliModel;
use loli_model::params::Provenance;
use lolimot::predict;
use std::path::Path;

/// Writes everything into `dir`; returns the JSON (with the paths of what was written).
pub fn write(
    o: &LoopOutcome,
    data: &Prepared,
    validate: Option<&Prepared>,
    opts: &LoopOptions,
    provenance: Provenance,
    dir: &Path,
    final_data: Option<(&Prepared, Option<&Prepared>)>,
) -> Result<serde_json::Value, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Write { path: dir.to_path_buf(), source })?;
    let d = loop_data(data, validate, opts);
    // the final model's own records when it was refitted with another window
    let df = final_data.map(|(p, v)| loop_data(p, v, opts));
    let params_path = dir.join("damper_final.json");
    let mut prov = provenance;
    prov.note = Some(format!("identification loop: effects [{}]", o.effect_names().join(", ")));
    write_atomic(&params_path, o.final_trained.params_file(prov).to_json().as_bytes())?;
    let mut residual_plots = Vec::new();
    for (i, e) in o.effects.iter().enumerate() {
        let plot = dir.join(format!("residual_{}.png", i + 1));
        plot_residual(&d, e, &plot)?;
        residual_plots.push(plot);
    }
    let loops_plot = dir.join("force_velocity.png");
    plot_loops(&d, df.as_ref().unwrap_or(&d), &o.baseline_trained, &o.final_trained, &loops_plot)?;
    let mut json = serde_json::to_value(o).expect("plain data");
    for (e, p) in json["effects"].as_array_mut().into_iter().flatten().zip(&residual_plots) {
        e["plot"] = serde_json::json!(p);
    }
    json["params"] = serde_json::json!(params_path);
    // how the final damper couples into the quarter car, over the data it was trained on
    let fd = final_data.map_or(data, |(p, _)| p);
    let feats = &o.final_trained.features;
    let damper = o.final_trained.params_file(Provenance::default()).to_damper(&params_path).expect("the file just written loads");
    let train = crate::pipeline::Split::train_only(fd, feats);
    let coupling = crate::coupling::check(&damper, Some(&train.train_x));
    json["coupling"] = serde_json::to_value(&coupling).expect("plain data");
    json["plots"] = serde_json::json!({"force_velocity": loops_plot, "residuals": residual_plots});
    json["data_quality"] = serde_json::json!(data.quality.flags);
    json["data_quality_excluded"] = serde_json::json!(data.quality.excluded);
    if let Some(v) = validate {
        json["data_quality_validation"] = serde_json::json!(v.quality.flags);
        json["data_quality_validation_excluded"] = serde_json::json!(v.quality.excluded);
    }
    let mut md = markdown(&json);
    md.push_str(&format!("\n## In the quarter car\n\n{coupling}.\n"));
    let texts = [o.car_fallback.as_ref().map(|fb| fb.describe()), o.reselection.as_ref().map(|r| r.describe())];
    for text in texts.into_iter().flatten() {
        md.push_str(&format!("\n{}.\n", capitalized(&text)));
    }
    // what the final model still misses, beside what the baseline missed, region by region
    let misses = (LoopOutcome::misses(&o.final_trained, df.as_ref().unwrap_or(&d)), LoopOutcome::misses(&o.baseline_trained, &d));
    if let (Some(fin), Some(base)) = &misses {
        json["misses"] = serde_json::json!({"final": fin, "baseline": base});
        let plot = dir.join("misses.png");
        plot_misses(fin, base, &plot)?;
        json["plots"]["misses"] = serde_json::json!(plot);
        md.push_str(&misses_section(fin, base, &o.stop.text));
    } else {
        md.push_str(&format!("\n## What the final model still misses\n\n{}.\n", capitalized(&o.stop.text)));
    }
    if let Some(c) = &o.test_coverage {
        let lead = if c.decides_the_test() { "**The test figure is decided where the model extrapolates.** " } else { "" };
        md.push_str(&format!("\n## The test part against the training part\n\n{lead}{c}.\n"));
    }
    md.push_str(&super::quality_section(data));
    if let Some(v) = validate {
        md.push_str(&super::quality_section(v));
    }
    write_atomic(&dir.join("report.md"), md.as_bytes())?;
    Ok(json)
}

fn capitalized(s: &str) -> String {
    let mut s = s.to_string();
    if let Some(c) = s.get_mut(..1) {
        c.make_ascii_uppercase();
    }
    s
}

/// The final model's test residual against the sensor's noise and region by region, beside
/// the baseline's.
fn misses_section(fin: &Misses, base: &Misses, stop: &str) -> String {
    let mut md = format!(
        "\n## What the final model still misses\n\n{}.\n\n{}.\n\n![what the model still misses](misses.png)\n\n",
        capitalized(stop),
        capitalized(&fin.to_string())
    );
    md.push_str(
        "| region of the test part | samples | baseline F(v, a): RMS error, share of the squared error (× the share of the samples) | final model |\n|---|---|---|---|\n",
    );
    let cell = |r: &crate::misses::Region| format!("{:.3e} N, {:.0} % ({:.1}×)", r.rms, 100.0 * r.error_share, r.concentration);
    for f in &fin.regions {
        let b = base.regions.iter().find(|b| b.name == f.name).map_or("–".into(), cell);
        md.push_str(&format!("| {} | {:.0} % | {b} | {} |\n", f.name.replace('|', "\\|"), 100.0 * f.sample_share, cell(f)));
    }
    md.push_str(&format!(
        "\nTest residual RMS: baseline {:.3e} N, final {:.3e} N; the force sensor's sample-to-sample noise {:.3e} N.\n",
        base.residual_rms, fin.residual_rms, fin.noise
    ));
    md
}

/// The RMS error region by region, baseline against final.
fn plot_misses(fin: &Misses, base: &Misses, path: &Path) -> Result<(), PlotError> {
    let labels: Vec<String> = fin.regions.iter().map(|r| r.name.split(" (").next().unwrap_or(r.name).to_string()).collect();
    let of = |m: &Misses| fin.regions.iter().map(|f| m.regions.iter().find(|r| r.name == f.name).map_or(f64::NAN, |r| r.rms)).collect();
    super::plot::bars(
        path,
        "What the model still misses: test RMS error by region",
        "RMS error [N]",
        &labels,
        &[("baseline F(v, a)".into(), of(base)), ("final model".into(), of(fin))],
    )
}

fn predict_cols(model: &LoliModel, cols: &[Vec<f64>]) -> Vec<f64> {
    let x: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
    predict(model, &x)
}

fn plot_residual(d: &LoopData, e: &Effect, path: &Path) -> Result<(), PlotError> {
    let (before, after, signal) = (&e.before, &e.after, &e.feature);
    let sb = d.split(&before.features);
    let sa = d.split(&after.features);
    let sig = d.split(std::slice::from_ref(signal));
    let (x, y, xb, xa) = if sb.has_validation() {
        (&sig.val_x[0], &sb.val_y, &sb.val_x, &sa.val_x)
    } else {
        (&sig.train_x[0], &sb.train_y, &sb.train_x, &sa.train_x)
    };
    let rb = predict_cols(before.fitted.model(), xb);
    let ra = predict_cols(after.fitted.model(), xa);
    let pb = thin(x.iter().zip(y.iter().zip(&rb)).map(|(s, (y, m))| (*s, y - m)).collect(), 6000);
    let pa = thin(x.iter().zip(y.iter().zip(&ra)).map(|(s, (y, m))| (*s, y - m)).collect(), 6000);
    let name = signal.to_string();
    let tb = format!("Residual against {name} before (validation data)");
    let ta = format!("Residual against {name} after adding it");
    panels(
        path,
        900,
        &[
            (&tb, &name, "residual [N]", vec![Series { name: "before".into(), points: &pb, dots: true }]),
            (&ta, &name, "residual [N]", vec![Series { name: "after".into(), points: &pa, dots: true }]),
        ],
    )
}

/// `d` holds the records the baseline was fitted on, `df` the final model's (the same unless
/// the final window differs; then each panel shows its own measured points).
fn plot_loops(d: &LoopData, df: &LoopData, base: &Trained, after: &Trained, path: &Path) -> Result<(), PlotError> {
    let af = &after.features;
    let sb = d.split(&base.features);
    let sa = df.split(af);
    let pick = |s: &crate::pipeline::Split| {
        if s.has_validation() {
            (s.val_x.clone(), s.val_y.clone())
        } else {
            (s.train_x.clone(), s.train_y.clone())
        }
    };
    let ((xb, yb), (xa, ya)) = (pick(&sb), pick(&sa));
    let mb = predict_cols(base.fitted.model(), &xb);
    let ma = predict_cols(after.fitted.model(), &xa);
    // A window of two seconds (or the whole validation part if shorter).
    let len = ((2.0 * d.train.fs) as usize).min(yb.len()).min(ya.len());
    let meas: Vec<(f64, f64)> = (0..len).map(|k| (xb[0][k], yb[k])).collect();
    let meas_f: Vec<(f64, f64)> = (0..len).map(|k| (xa[0][k], ya[k])).collect();
    let pb: Vec<(f64, f64)> = (0..len).map(|k| (xb[0][k], mb[k])).collect();
    let pa: Vec<(f64, f64)> = (0..len).map(|k| (xa[0][k], ma[k])).collect();
    let names: Vec<String> = af.iter().map(|f| f.to_string()).collect();
    let t1 = "Force-velocity: measured and baseline F(v, a) (validation, first 2 s)".to_string();
    let t2 = format!("Force-velocity: measured and final F({})", names.join(", "));
    panels(
        path,
        900,
        &[
            (
                &t1,
                "v [m/s]",
                "F [N]",
                vec![
                    Series { name: "measured".into(), points: &meas, dots: true },
                    Series { name: "F(v, a)".into(), points: &pb, dots: true },
                ],
            ),
            (
                &t2,
                "v [m/s]",
                "F [N]",
                vec![
                    Series { name: "measured".into(), points: &meas_f, dots: true },
                    Series { name: "final".into(), points: &pa, dots: true },
                ],
            ),
        ],
    )
}

fn markdown(j: &serde_json::Value) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let f = |v: &serde_json::Value| v.as_f64().map_or("-".into(), |x| format!("{x:.4}"));
    let _ = writeln!(s, "# Identification loop report\n");
    let _ = writeln!(s, "Data: `{}`  \nTest part (never seen by selection): {}  \nLOLIMOT: {} local models. An effect must improve the {}-fold blocked cross-validated NRMSE of the training part significantly (one-sided paired t-test over the folds, Bonferroni over the candidates ranked, p < {}) and by at least {:.0} %.\n", j["data"].as_str().unwrap_or(""), j["validation"].as_str().unwrap_or(""), j["models"], j["folds"], j["alpha"], j["min_gain"].as_f64().unwrap_or(0.0) * 100.0);
    let _ = writeln!(s, "| model | inputs | NRMSE train | NRMSE validation |\n|---|---|---|---|");
    let inputs = |v: &serde_json::Value| {
        v.as_array().map(|a| a.iter().filter_map(|x| x.as_str()).collect::<Vec<_>>().join(", ")).unwrap_or_default()
    };
    let _ = writeln!(
        s,
        "| baseline | {} | {} | {} |",
        inputs(&j["baseline"]["inputs"]),
        f(&j["baseline"]["nrmse_train"]),
        f(&j["baseline"]["nrmse_validation"])
    );
    let _ = writeln!(
        s,
        "| final | {} | {} | {} |\n",
        inputs(&j["final"]["inputs"]),
        f(&j["final"]["nrmse_train"]),
        f(&j["final"]["nrmse_validation"])
    );
    if let Some(c) = j.get("car_safe").filter(|c| !c.is_null()) {
        let _ = writeln!(
            s,
            "\nMade car-safe (`--car-safe`) for wheels ≥ {} kg and bodies ≥ {} kg: {} → {} local models, 1 + μ·∂F/∂a ≥ {} proven over the whole training box; test NRMSE {} → {} (the `final` row is the model kept).\n",
            c["m1"], c["m2"], c["models_before"], c["models_after"], f(&c["margin_bound"]), f(&c["nrmse_test_before"]), f(&c["nrmse_test_after"])
        );
    }
    if let Some(w) = j.get("final_window").filter(|w| !w.is_null()) {
        let scan: Vec<String> = w["scan"].as_array().into_iter().flatten().map(|p| format!("{} ms: {}", p[0], f(&p[1]))).collect();
        let _ = writeln!(
            s,
            "Inputs were selected with the {} ms window chosen for F(v, a); with the final inputs the windows up to twice that were cross-validated again ({}-fold blocked, training part: {}); best **{} ms**.\n",
            w["selection_ms"],
            j["folds"],
            scan.join(", "),
            w["window_ms"]
        );
    }
    if let Some(m) = j.get("model_size").filter(|m| !m.is_null()) {
        let _ = writeln!(
            s,
            "Inputs are compared at {} local models. The size was cross-validated too ({}-fold blocked over the training part, each fold grown to {}): best {} models at NRMSE {}; the smallest count within one standard error over the folds, NRMSE ≤ {}, is **{}**.\n",
            j["models"],
            j["folds"],
            m["max"],
            m["best"],
            f(&m["nrmse_best"]),
            f(&m["nrmse_threshold"]),
            m["chosen"]
        );
    }
    let fs = &j["final_stage"];
    let _ = writeln!(
        s,
        "## Final stage: {}\n\nThe alternative to the model after the last effect ({} local models, the selection window): {}. Cross-validated NRMSE {} → {} (better in {} folds, paired p = {:.2e}); test part {} → {}. **{}**\n",
        fs["alternative"].as_str().unwrap_or(""),
        j["models"],
        fs["alternative"].as_str().unwrap_or(""),
        f(&fs["nrmse_cv_before"]),
        f(&fs["nrmse_cv_after"]),
        fs["folds_improved"].as_str().unwrap_or(""),
        fs["p_value"].as_f64().unwrap_or(f64::NAN),
        f(&fs["nrmse_test_before"]),
        f(&fs["nrmse_test_after"]),
        if fs["accepted"].as_bool().unwrap_or(false) {
            "Accepted: the final model is the alternative."
        } else {
            "Rejected: the final model is the one after the last effect."
        }
    );
    let effects = j["effects"].as_array().cloned().unwrap_or_default();
    if effects.is_empty() {
        let _ = writeln!(s, "**No effect found**: no candidate passes the significance rule; the final model is the baseline.\n");
    }
    for (i, e) in effects.iter().enumerate() {
        let _ = writeln!(
            s,
            "## Effect {}: `{}` ({})\n\n{}.  \nCross-validated NRMSE {} → {} (better in {} folds, corrected p = {:.2e}); test part {} → {}.{}\n\n![residual](residual_{}.png)\n",
            i + 1,
            e["signal"].as_str().unwrap_or(""),
            e["kind"].as_str().unwrap_or(""),
            e["description"].as_str().unwrap_or(""),
            f(&e["nrmse_cv_before"]),
            f(&e["nrmse_cv_after"]),
            e["folds_improved"].as_str().unwrap_or(""),
            e["p_value"].as_f64().unwrap_or(f64::NAN),
            f(&e["nrmse_test_before"]),
            f(&e["nrmse_test_after"]),
            match e.get("competitor") {
                Some(c) if !c.is_null() => format!(
                    "  \nThe competing hypothesis, {} (`{}`), reached {} cross-validated: {:.1} % worse.",
                    c["kind"].as_str().unwrap_or(""),
                    c["signal"].as_str().unwrap_or(""),
                    f(&c["nrmse_cv"]),
                    c["lost_by"].as_f64().unwrap_or(f64::NAN) * 100.0
                ),
                _ => String::new(),
            },
            i + 1
        );
    }
    let _ = writeln!(s, "## Force–velocity loops\n\n![loops](force_velocity.png)\n");
    let _ = writeln!(s, "## First-round candidates (best first)\n\n| signal | NRMSE held-out block | gain | note |\n|---|---|---|---|");
    for c in j["candidates"].as_array().into_iter().flatten().take(25) {
        let _ = writeln!(
            s,
            "| `{}` | {} | {:.1} % | {} |",
            c["signal"].as_str().unwrap_or(""),
            f(&c["nrmse_validation"]),
            c["gain"].as_f64().unwrap_or(0.0) * 100.0,
            c["excluded"].as_str().unwrap_or("")
        );
    }
    let _ = writeln!(
        s,
        "\nFinal parameter file: `{}` (loads in damper.fmu and quarter_car.fmu). Loop time {:.1} s (ranking {:.1} s, acceptance {:.1} s, final stage {:.1} s).",
        j["params"].as_str().unwrap_or(""),
        j["seconds"]["total"].as_f64().unwrap_or(0.0),
        j["seconds"]["ranking"].as_f64().unwrap_or(0.0),
        j["seconds"]["acceptance"].as_f64().unwrap_or(0.0),
        j["seconds"]["final_stage"].as_f64().unwrap_or(0.0)
    );
    s
}
