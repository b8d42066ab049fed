//! The closed identification loop: fit, look at the residual, trace it to the physical effect
//! the model lacks, add that effect, and report the error before and after.
//!
//! Candidates are ranked by what they add on **validation** data when added to the model and
//! refitted (not by linear correlation: an effect that scales the force has almost no linear
//! correlation with the residual). A candidate that is close to a linear function of the current
//! inputs (R² ≥ `duplicate_r2`) is not an effect but an echo (e.g. a velocity column next to the
//! reconstructed v) and is left out. A candidate counts as an effect only when its relative
//! validation gain is at least `min_gain`; the default is calibrated on effect-free rig data,
//! where the best candidate gains well under it (see the tests and the README).

use crate::features::{Base, Feature, Transform};
use crate::lolimot::{nrmse, predict, Dataset, LolimotParams};
use crate::model::LoliModel;
use crate::params::{Provenance, FMU_EXTERNAL_INPUTS};
use crate::pipeline::{train, Prepared, Split};
use crate::plot::{panels, thin, Series};
use anyhow::Result;
use rayon::prelude::*;
use std::path::Path;

/// Relative validation gain that makes a candidate an effect.
pub const DEFAULT_MIN_GAIN: f64 = 0.12;
/// And the validation NRMSE must fall by at least this much (2 % of the force's standard
/// deviation): below it, what a kinematic candidate adds is the static F(v, a) structure's own
/// approximation error of the damper's internal dynamics, not a missing physical effect.
pub const DEFAULT_MIN_DROP: f64 = 0.02;

#[derive(Debug, Clone)]
pub struct LoopOptions {
    pub models: usize,
    pub min_gain: f64,
    pub min_drop: f64,
    /// fraction of the record (at its end) used for validation without `--validate`
    pub validation_fraction: f64,
    pub max_effects: usize,
    pub duplicate_r2: f64,
    /// at most this many training samples when screening candidates
    pub screen_samples: usize,
    /// time constants tried for delay and low-pass variants [s]
    pub taus: Vec<f64>,
}

impl Default for LoopOptions {
    fn default() -> Self {
        LoopOptions {
            models: 21,
            min_gain: DEFAULT_MIN_GAIN,
            min_drop: DEFAULT_MIN_DROP,
            validation_fraction: 0.3,
            max_effects: 3,
            duplicate_r2: 0.9,
            screen_samples: 20_000,
            taus: vec![0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1],
        }
    }
}

pub struct LoopReport {
    pub json: serde_json::Value,
    pub summary: String,
    pub baseline_validation: f64,
    pub final_validation: f64,
    pub effects: Vec<String>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct Candidate {
    pub signal: String,
    pub nrmse_validation: f64,
    pub gain: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub excluded: Option<String>,
}

/// Training/validation data as feature columns, with a fixed screening subsample.
struct Data {
    train: Prepared,
    val: Option<Prepared>,
    split_at: usize,
    screen: Vec<usize>,
}

impl Data {
    fn split(&self, features: &[Feature]) -> Split {
        match &self.val {
            Some(v) => Split::two(&self.train, v, features),
            None => {
                let cols = self.train.columns(features);
                let s = self.split_at;
                Split {
                    train_x: cols.iter().map(|c| c[..s].to_vec()).collect(),
                    train_y: self.train.f[..s].to_vec(),
                    val_x: cols.iter().map(|c| c[s..].to_vec()).collect(),
                    val_y: self.train.f[s..].to_vec(),
                }
            }
        }
    }
}

fn base_candidates(d: &Prepared, current: &[Feature]) -> Vec<Base> {
    let mut b = vec![Base::L, Base::Time, Base::Energy, Base::VSign, Base::Travel, Base::Jerk];
    b.extend(d.ext_names.iter().map(|n| Base::External(n.clone())));
    b.retain(|x| !current.iter().any(|f| &f.base == x));
    b
}

/// Dynamic variants make no sense for signals that are slow by construction.
fn has_dynamics(b: &Base) -> bool {
    !matches!(b, Base::Time | Base::Energy)
}

/// R² of the least-squares fit of `y` by [1, xs…].
fn r_squared(xs: &[&[f64]], y: &[f64]) -> f64 {
    let p = xs.len() + 1;
    let n = y.len();
    let mut g = nalgebra::DMatrix::<f64>::zeros(p, p);
    let mut r = nalgebra::DVector::<f64>::zeros(p);
    let mut row = vec![0.0; p];
    for k in 0..n {
        row[0] = 1.0;
        for (j, x) in xs.iter().enumerate() {
            row[j + 1] = x[k];
        }
        for a in 0..p {
            r[a] += row[a] * y[k];
            for b in 0..p {
                g[(a, b)] += row[a] * row[b];
            }
        }
    }
    for j in 0..p {
        g[(j, j)] += 1e-12 * (1.0 + g[(j, j)]);
    }
    let Some(w) = g.cholesky().map(|c| c.solve(&r)) else { return 0.0 };
    let mean = y.iter().sum::<f64>() / n as f64;
    let (mut sse, mut sst) = (0.0, 0.0);
    for k in 0..n {
        let mut yh = w[0];
        for (j, x) in xs.iter().enumerate() {
            yh += w[j + 1] * x[k];
        }
        sse += (y[k] - yh).powi(2);
        sst += (y[k] - mean).powi(2);
    }
    if sst <= 0.0 {
        1.0
    } else {
        1.0 - sse / sst
    }
}

struct Screen<'a> {
    opts: &'a LoopOptions,
    data: &'a Data,
    current: Vec<Feature>,
    /// current feature columns: (train subsample, validation)
    cur_train: Vec<Vec<f64>>,
    cur_val: Vec<Vec<f64>>,
    y_train: Vec<f64>,
    y_val: Vec<f64>,
    before: f64,
}

impl<'a> Screen<'a> {
    fn new(opts: &'a LoopOptions, data: &'a Data, current: &[Feature], before: f64) -> Self {
        let sp = data.split(current);
        let sub = |c: &[f64]| data.screen.iter().map(|&i| c[i]).collect::<Vec<f64>>();
        Screen {
            opts,
            data,
            current: current.to_vec(),
            cur_train: sp.train_x.iter().map(|c| sub(c)).collect(),
            cur_val: sp.val_x,
            y_train: sub(&sp.train_y),
            y_val: sp.val_y,
            before,
        }
    }

    /// Validation NRMSE of the model refitted with `cand` added, and the R² echo measure.
    fn score(&self, cand: &Feature) -> Candidate {
        let sp = self.data.split(std::slice::from_ref(cand));
        let ct: Vec<f64> = self.data.screen.iter().map(|&i| sp.train_x[0][i]).collect();
        let xs: Vec<&[f64]> = self.cur_train.iter().map(|c| c.as_slice()).collect();
        let r2 = r_squared(&xs, &ct);
        let name = cand.to_string();
        if r2 >= self.opts.duplicate_r2 {
            return Candidate {
                signal: name,
                nrmse_validation: self.before,
                gain: 0.0,
                excluded: Some(format!("echoes the current inputs (R² = {r2:.3})")),
            };
        }
        let (lo, hi) = ct.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        if !(hi > lo) {
            return Candidate { signal: name, nrmse_validation: self.before, gain: 0.0, excluded: Some("constant over the training data".into()) };
        }
        let mut tx = xs.clone();
        tx.push(&ct);
        let names: Vec<String> = self.current.iter().chain(std::iter::once(cand)).map(|f| f.to_string()).collect();
        let ds = Dataset::new(names, tx, &self.y_train);
        let params = LolimotParams::new().max_models(self.opts.models).check().expect("valid");
        match params.fit(&ds, None) {
            Ok(fit) => {
                let mut vx: Vec<&[f64]> = self.cur_val.iter().map(|c| c.as_slice()).collect();
                vx.push(&sp.val_x[0]);
                let e = nrmse(&self.y_val, &predict(fit.model(), &vx));
                Candidate { signal: name, nrmse_validation: e, gain: (self.before - e) / self.before, excluded: None }
            }
            Err(err) => Candidate { signal: name, nrmse_validation: self.before, gain: 0.0, excluded: Some(err.to_string()) },
        }
    }
}

fn variants(b: &Base, taus: &[f64], fs: f64) -> Vec<Feature> {
    let mut v = vec![Feature::raw(b.clone())];
    if has_dynamics(b) {
        for &t in taus.iter().filter(|&&t| t >= 2.0 / fs) {
            v.push(Feature { base: b.clone(), transform: Transform::Lowpass(t) });
            v.push(Feature { base: b.clone(), transform: Transform::Delay(t) });
        }
    }
    v
}

/// Golden-section refinement of a dynamic candidate's time constant, in log τ.
fn refine(screen: &Screen, best: &Candidate, taus: &[f64]) -> Candidate {
    let f = Feature::parse(&best.signal).expect("own name");
    let (tau, make): (f64, fn(f64) -> Transform) = match f.transform {
        Transform::Lowpass(t) => (t, Transform::Lowpass),
        Transform::Delay(t) => (t, Transform::Delay),
        Transform::Raw => return best.clone(),
    };
    let i = taus.iter().position(|&t| (t - tau).abs() < 1e-12).unwrap_or(0);
    let lo = if i > 0 { taus[i - 1] } else { tau / 2.0 };
    let hi = if i + 1 < taus.len() { taus[i + 1] } else { tau * 2.0 };
    let (mut a, mut b) = (lo.ln(), hi.ln());
    let g = 0.618_033_988_75;
    let eval = |lt: f64| screen.score(&Feature { base: f.base.clone(), transform: make(lt.exp()) });
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = rayon::join(|| eval(c), || eval(d));
    let mut out = best.clone();
    for _ in 0..4 {
        if fc.nrmse_validation < fd.nrmse_validation {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = eval(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = eval(d);
        }
    }
    for cand in [fc, fd] {
        if cand.excluded.is_none() && cand.nrmse_validation < out.nrmse_validation {
            out = cand;
        }
    }
    out
}

/// Runs the loop; writes the report, plots and the final parameter file into `dir`.
pub fn run(data: &Prepared, validate: Option<&Prepared>, opts: &LoopOptions, dir: &Path) -> Result<LoopReport> {
    let start = std::time::Instant::now();
    std::fs::create_dir_all(dir)?;
    let n = data.len();
    let split_at = if validate.is_some() { n } else { ((1.0 - opts.validation_fraction) * n as f64).round() as usize };
    let step = split_at.div_ceil(opts.screen_samples).max(1);
    let d = Data { train: data.clone(), val: validate.cloned(), split_at, screen: (0..split_at).step_by(step).collect() };
    let validation_desc = match validate {
        Some(v) => format!("separate record {}", v.source),
        None => format!("last {:.0} % of the record in time (t ≥ {:.3} s)", opts.validation_fraction * 100.0, data.t[split_at.min(n - 1)]),
    };
    let params = LolimotParams::new().max_models(opts.models).check()?;
    let mut features = vec![Feature::raw(Base::V), Feature::raw(Base::A)];
    let fit = |features: &[Feature]| train(&d.split(features), features, &params, |_| {});
    let baseline = fit(&features)?;
    let base_val = baseline.nrmse_validation.unwrap_or(f64::NAN);
    let mut current = baseline.clone();
    let mut history = vec![(features.clone(), current.nrmse_train, base_val)];
    let mut effects = Vec::new();
    let mut first_round: Vec<Candidate> = Vec::new();
    let mut residual_plots = Vec::new();
    let mut rounds = Vec::new();
    let mut ext_used: Vec<&str> = Vec::new();
    while effects.len() < opts.max_effects {
        let before = current.nrmse_validation.unwrap_or(f64::NAN);
        let screen = Screen::new(opts, &d, &features, before);
        let mut bases = base_candidates(data, &features);
        // The FMUs have one input per external kind (u, T): a second control column has no home.
        bases.retain(|b| match b {
            Base::External(name) => {
                let slot = fmu_slot(name);
                !ext_used.contains(&slot)
            }
            _ => true,
        });
        let cands: Vec<Feature> = bases.iter().flat_map(|b| variants(b, &opts.taus, data.fs)).collect();
        let mut scored: Vec<Candidate> = cands.par_iter().map(|c| screen.score(c)).collect();
        scored.sort_by(|a, b| {
            (a.excluded.is_some(), a.nrmse_validation).partial_cmp(&(b.excluded.is_some(), b.nrmse_validation)).unwrap()
        });
        let Some(top) = scored.iter().find(|c| c.excluded.is_none()).cloned() else { break };
        let top = refine(&screen, &top, &opts.taus);
        if first_round.is_empty() {
            first_round = scored.clone();
        }
        // Decide on the full-data refit, not on the screening estimate.
        let cand = Feature::parse(&top.signal).map_err(anyhow::Error::msg)?;
        let mut trial = features.clone();
        trial.push(cand.clone());
        let refit = fit(&trial)?;
        let after = refit.nrmse_validation.unwrap_or(f64::NAN);
        let gain = (before - after) / before;
        let accepted = gain >= opts.min_gain && before - after >= opts.min_drop;
        rounds.push(serde_json::json!({
            "inputs": features.iter().map(|f| f.to_string()).collect::<Vec<_>>(),
            "best": top.signal, "screen_nrmse_validation": top.nrmse_validation,
            "refit_nrmse_validation": after, "gain": gain, "drop": before - after, "accepted": accepted,
            "candidates": scored.iter().take(12).collect::<Vec<_>>(),
        }));
        if !accepted {
            break;
        }
        let plot = dir.join(format!("residual_{}.png", effects.len() + 1));
        plot_residual(&d, &features, &current, &trial, &refit, &cand, &plot)?;
        residual_plots.push(plot.clone());
        effects.push(serde_json::json!({
            "signal": cand.to_string(),
            "description": describe_effect(&cand),
            "nrmse_validation_before": before,
            "nrmse_validation_after": after,
            "nrmse_train_before": current.nrmse_train,
            "nrmse_train_after": refit.nrmse_train,
            "plot": plot,
        }));
        if let Base::External(name) = &cand.base {
            ext_used.push(fmu_slot(name));
        }
        features = trial;
        current = refit;
        history.push((features.clone(), current.nrmse_train, after));
    }
    let final_val = current.nrmse_validation.unwrap_or(f64::NAN);
    let params_path = dir.join("damper_final.json");
    let note = format!("identification loop: effects [{}]", effects.iter().map(|e| e["signal"].as_str().unwrap_or("")).collect::<Vec<_>>().join(", "));
    let prov = Provenance {
        data: Some(data.source.clone()),
        created: Some(crate::io::now_iso8601()),
        command: Some(std::env::args().collect::<Vec<_>>().join(" ")),
        note: Some(note),
        ..Default::default()
    };
    current.params_file(prov).save(&params_path)?;
    let baseline_features = vec![Feature::raw(Base::V), Feature::raw(Base::A)];
    let loops_plot = dir.join("force_velocity.png");
    plot_loops(&d, &baseline_features, &baseline, &features, &current, &loops_plot)?;
    let seconds = start.elapsed().as_secs_f64();
    let json = serde_json::json!({
        "data": data.source,
        "validation": validation_desc,
        "baseline": {"inputs": ["v", "a"], "nrmse_train": history[0].1, "nrmse_validation": base_val},
        "candidates": first_round.iter().map(|c| {
            let mut v = serde_json::json!({"signal": c.signal, "nrmse_validation": c.nrmse_validation, "gain": c.gain});
            if let Some(e) = &c.excluded { v["excluded"] = e.clone().into(); }
            v
        }).collect::<Vec<_>>(),
        "effects": effects,
        "final": {"inputs": features.iter().map(|f| f.to_string()).collect::<Vec<_>>(), "nrmse_train": current.nrmse_train, "nrmse_validation": final_val},
        "params": params_path,
        "rounds": rounds,
        "min_gain": opts.min_gain,
        "min_drop": opts.min_drop,
        "models": opts.models,
        "seconds": seconds,
        "plots": {"force_velocity": loops_plot, "residuals": residual_plots},
    });
    let md = markdown(&json);
    crate::io::write_atomic(&dir.join("report.md"), md.as_bytes())?;
    let names: Vec<String> = effects.iter().map(|e| e["signal"].as_str().unwrap_or("").to_string()).collect();
    let summary = format!(
        "baseline F(v, a): validation NRMSE {base_val:.4}; effects found: [{}]; final F({}): validation NRMSE {final_val:.4} ({:.1} s) -> {}",
        names.join(", "),
        features.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(", "),
        seconds,
        dir.join("report.md").display()
    );
    Ok(LoopReport { json, summary, baseline_validation: base_val, final_validation: final_val, effects: names })
}

fn fmu_slot(name: &str) -> &'static str {
    let l = name.to_ascii_lowercase();
    if l == "t" || l.starts_with("temp") || l.starts_with("t_") {
        FMU_EXTERNAL_INPUTS[1]
    } else {
        FMU_EXTERNAL_INPUTS[0]
    }
}

fn describe_effect(f: &Feature) -> String {
    let what = match &f.base {
        Base::L => "position-dependent force (gas spring, end stop): the force depends on the damper length".to_string(),
        Base::Energy => "thermal fade: the force drifts with the dissipated energy (oil heating)".into(),
        Base::Time => "slow drift over the record".into(),
        Base::VSign => "Coulomb-like friction".into(),
        Base::Travel => "seal friction with pre-sliding: the force depends on the travel since the last reversal".into(),
        Base::Jerk => "higher-order dynamics (force depends on the jerk)".into(),
        Base::External(n) => {
            let slot = fmu_slot(n);
            if slot == "T" {
                format!("temperature dependence through the measured column '{n}' (FMU input T)")
            } else {
                format!("the force depends on the measured column '{n}' (a control or field signal; FMU input u)")
            }
        }
        Base::V | Base::A => "kinematics".into(),
    };
    match f.transform {
        Transform::Raw => what,
        Transform::Lowpass(t) => format!("{what}, acting through a first-order lag of {:.2} ms", t * 1e3),
        Transform::Delay(t) => format!("{what}, delayed by {:.2} ms", t * 1e3),
    }
}

fn predict_cols(model: &LoliModel, cols: &[Vec<f64>]) -> Vec<f64> {
    let x: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
    predict(model, &x)
}

fn plot_residual(
    d: &Data,
    before_f: &[Feature],
    before: &crate::pipeline::Trained,
    after_f: &[Feature],
    after: &crate::pipeline::Trained,
    signal: &Feature,
    path: &Path,
) -> Result<()> {
    let sb = d.split(before_f);
    let sa = d.split(after_f);
    let sig = d.split(std::slice::from_ref(signal));
    let (x, y, xb, xa) = if sb.has_validation() { (&sig.val_x[0], &sb.val_y, &sb.val_x, &sa.val_x) } else { (&sig.train_x[0], &sb.train_y, &sb.train_x, &sa.train_x) };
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
    .map_err(anyhow::Error::msg)
}

fn plot_loops(
    d: &Data,
    bf: &[Feature],
    base: &crate::pipeline::Trained,
    af: &[Feature],
    after: &crate::pipeline::Trained,
    path: &Path,
) -> Result<()> {
    let sb = d.split(bf);
    let sa = d.split(af);
    let (vcol, y, xb, xa) = if sb.has_validation() { (&sb.val_x[0], &sb.val_y, &sb.val_x, &sa.val_x) } else { (&sb.train_x[0], &sb.train_y, &sb.train_x, &sa.train_x) };
    let mb = predict_cols(base.fitted.model(), xb);
    let ma = predict_cols(after.fitted.model(), xa);
    // A window of two seconds (or the whole validation part if shorter).
    let len = ((2.0 * d.train.fs) as usize).min(y.len());
    let meas: Vec<(f64, f64)> = (0..len).map(|k| (vcol[k], y[k])).collect();
    let pb: Vec<(f64, f64)> = (0..len).map(|k| (vcol[k], mb[k])).collect();
    let pa: Vec<(f64, f64)> = (0..len).map(|k| (vcol[k], ma[k])).collect();
    let names: Vec<String> = af.iter().map(|f| f.to_string()).collect();
    let t1 = "Force-velocity: measured and baseline F(v, a) (validation, first 2 s)".to_string();
    let t2 = format!("Force-velocity: measured and final F({})", names.join(", "));
    panels(
        path,
        900,
        &[
            (&t1, "v [m/s]", "F [N]", vec![Series { name: "measured".into(), points: &meas, dots: true }, Series { name: "F(v, a)".into(), points: &pb, dots: true }]),
            (&t2, "v [m/s]", "F [N]", vec![Series { name: "measured".into(), points: &meas, dots: true }, Series { name: "final".into(), points: &pa, dots: true }]),
        ],
    )
    .map_err(anyhow::Error::msg)
}

fn markdown(j: &serde_json::Value) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let f = |v: &serde_json::Value| v.as_f64().map_or("-".into(), |x| format!("{x:.4}"));
    let _ = writeln!(s, "# Identification loop report\n");
    let _ = writeln!(s, "Data: `{}`  \nValidation: {}  \nLOLIMOT: {} local models; an effect must cut the validation NRMSE by at least {:.0} % and by at least {} (absolute).\n", j["data"].as_str().unwrap_or(""), j["validation"].as_str().unwrap_or(""), j["models"], j["min_gain"].as_f64().unwrap_or(0.0) * 100.0, j["min_drop"]);
    let _ = writeln!(s, "| model | inputs | NRMSE train | NRMSE validation |\n|---|---|---|---|");
    let inputs = |v: &serde_json::Value| v.as_array().map(|a| a.iter().filter_map(|x| x.as_str()).collect::<Vec<_>>().join(", ")).unwrap_or_default();
    let _ = writeln!(s, "| baseline | {} | {} | {} |", inputs(&j["baseline"]["inputs"]), f(&j["baseline"]["nrmse_train"]), f(&j["baseline"]["nrmse_validation"]));
    let _ = writeln!(s, "| final | {} | {} | {} |\n", inputs(&j["final"]["inputs"]), f(&j["final"]["nrmse_train"]), f(&j["final"]["nrmse_validation"]));
    let effects = j["effects"].as_array().cloned().unwrap_or_default();
    if effects.is_empty() {
        let _ = writeln!(s, "**No effect found**: no candidate passes the significance rule; the final model is the baseline.\n");
    }
    for (i, e) in effects.iter().enumerate() {
        let _ = writeln!(
            s,
            "## Effect {}: `{}`\n\n{}.  \nValidation NRMSE {} → {}.\n\n![residual](residual_{}.png)\n",
            i + 1,
            e["signal"].as_str().unwrap_or(""),
            e["description"].as_str().unwrap_or(""),
            f(&e["nrmse_validation_before"]),
            f(&e["nrmse_validation_after"]),
            i + 1
        );
    }
    let _ = writeln!(s, "## Force–velocity loops\n\n![loops](force_velocity.png)\n");
    let _ = writeln!(s, "## First-round candidates (best first)\n\n| signal | NRMSE validation | gain | note |\n|---|---|---|---|");
    for c in j["candidates"].as_array().into_iter().flatten().take(25) {
        let _ = writeln!(s, "| `{}` | {} | {:.1} % | {} |", c["signal"].as_str().unwrap_or(""), f(&c["nrmse_validation"]), c["gain"].as_f64().unwrap_or(0.0) * 100.0, c["excluded"].as_str().unwrap_or(""));
    }
    let _ = writeln!(s, "\nFinal parameter file: `{}` (loads in damper.fmu and quarter_car.fmu). Loop time {:.1} s.", j["params"].as_str().unwrap_or(""), j["seconds"].as_f64().unwrap_or(0.0));
    s
}
