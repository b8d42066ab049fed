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

use crate::pipeline::{train, Prepared, Split, Trained};
use loli_model::features::{Base, Feature, FeatureError, Transform};
use loli_model::params::fmu_input_for;
use lolimot::{nrmse, predict, Dataset, LolimotError, LolimotParams};
use rayon::prelude::*;
use serde::Serialize;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum LoopError {
    #[error(transparent)]
    Lolimot(#[from] LolimotError),
    #[error(transparent)]
    Feature(#[from] FeatureError),
}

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

/// The inputs and errors of one model of the loop.
#[derive(Debug, Clone, Serialize)]
pub struct ModelSummary {
    pub inputs: Vec<String>,
    pub nrmse_train: f64,
    pub nrmse_validation: f64,
}

/// An accepted effect, with the models before and after it (for the residual plot).
#[derive(Debug, Clone, Serialize)]
pub struct Effect {
    pub signal: String,
    pub description: String,
    pub nrmse_validation_before: f64,
    pub nrmse_validation_after: f64,
    pub nrmse_train_before: f64,
    pub nrmse_train_after: f64,
    #[serde(skip)]
    pub feature: Feature,
    #[serde(skip)]
    pub before: Trained,
    #[serde(skip)]
    pub after: Trained,
}

/// One round: the best candidate, its full-data refit and the decision.
#[derive(Debug, Clone, Serialize)]
pub struct Round {
    pub inputs: Vec<String>,
    pub best: String,
    pub screen_nrmse_validation: f64,
    pub refit_nrmse_validation: f64,
    pub gain: f64,
    pub drop: f64,
    pub accepted: bool,
    pub candidates: Vec<Candidate>,
}

/// What the loop found; `report::loop_report` writes it with its plots and parameter file.
#[derive(Debug, Clone, Serialize)]
pub struct LoopOutcome {
    pub data: String,
    pub validation: String,
    pub baseline: ModelSummary,
    /// the first round's candidates, best first, then the excluded ones
    pub candidates: Vec<Candidate>,
    pub effects: Vec<Effect>,
    #[serde(rename = "final")]
    pub final_model: ModelSummary,
    pub rounds: Vec<Round>,
    pub min_gain: f64,
    pub min_drop: f64,
    pub models: usize,
    pub seconds: f64,
    #[serde(skip)]
    pub baseline_trained: Trained,
    #[serde(skip)]
    pub final_trained: Trained,
    #[serde(skip)]
    pub split_at: usize,
}

impl LoopOutcome {
    pub fn effect_names(&self) -> Vec<String> {
        self.effects.iter().map(|e| e.signal.clone()).collect()
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    pub signal: String,
    pub nrmse_validation: f64,
    pub gain: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub excluded: Option<String>,
}

/// Training/validation data, with a fixed screening subsample of the training part.
pub struct LoopData<'a> {
    pub train: &'a Prepared,
    pub val: Option<&'a Prepared>,
    /// without a validation record: where its validation part starts
    pub split_at: usize,
    /// a fixed subsample of the kept training rows, for ranking candidates
    screen: Vec<usize>,
}

impl LoopData<'_> {
    /// Feature columns split into training and validation.
    pub fn split(&self, features: &[Feature]) -> Split {
        match self.val {
            Some(v) => Split::two(self.train, v, features),
            None => Split::at(self.train, features, self.split_at),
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
    let Some(w) = g.cholesky().map(|c| c.solve(&r)) else {
        return 0.0;
    };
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
    data: &'a LoopData<'a>,
    current: Vec<Feature>,
    /// current feature columns: (train subsample, validation)
    cur_train: Vec<Vec<f64>>,
    cur_val: Vec<Vec<f64>>,
    y_train: Vec<f64>,
    y_val: Vec<f64>,
    before: f64,
}

impl<'a> Screen<'a> {
    fn new(opts: &'a LoopOptions, data: &'a LoopData<'a>, current: &[Feature], before: f64) -> Self {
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
            return Candidate {
                signal: name,
                nrmse_validation: self.before,
                gain: 0.0,
                excluded: Some("constant over the training data".into()),
            };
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

/// The loop's data split for `data` (and the optional separate validation record).
pub fn loop_data<'a>(data: &'a Prepared, validate: Option<&'a Prepared>, opts: &LoopOptions) -> LoopData<'a> {
    let n = data.len();
    let split_at = if validate.is_some() { n } else { ((1.0 - opts.validation_fraction) * n as f64).round() as usize };
    // the subsample indexes the training rows the data-quality screen kept
    let kept = (0..split_at).filter(|&k| data.kept(k)).count();
    let step = kept.div_ceil(opts.screen_samples).max(1);
    LoopData { train: data, val: validate, split_at, screen: (0..kept).step_by(step).collect() }
}

fn summary(t: &Trained) -> ModelSummary {
    ModelSummary {
        inputs: t.features.iter().map(|f| f.to_string()).collect(),
        nrmse_train: t.nrmse_train,
        nrmse_validation: t.nrmse_validation.unwrap_or(f64::NAN),
    }
}

/// Runs the loop: baseline F(v, a), then rounds of candidate screening, refit and decision.
pub fn run(data: &Prepared, validate: Option<&Prepared>, opts: &LoopOptions) -> Result<LoopOutcome, LoopError> {
    let start = std::time::Instant::now();
    let d = loop_data(data, validate, opts);
    let n = data.len();
    let validation = match validate {
        Some(v) => format!("separate record {}", v.source),
        None => {
            format!("last {:.0} % of the record in time (t ≥ {:.3} s)", opts.validation_fraction * 100.0, data.t[d.split_at.min(n - 1)])
        }
    };
    let params = LolimotParams::new().max_models(opts.models).check()?;
    let mut features = vec![Feature::raw(Base::V), Feature::raw(Base::A)];
    let fit = |features: &[Feature]| train(&d.split(features), features, &params, |_| {});
    let baseline = fit(&features)?;
    let mut current = baseline.clone();
    let mut effects: Vec<Effect> = Vec::new();
    let mut first_round: Vec<Candidate> = Vec::new();
    let mut rounds = Vec::new();
    let mut ext_used: Vec<&str> = Vec::new();
    while effects.len() < opts.max_effects {
        let before = current.nrmse_validation.unwrap_or(f64::NAN);
        let screen = Screen::new(opts, &d, &features, before);
        let mut bases = base_candidates(data, &features);
        // The FMUs have one input per external kind (u, T): a second control column has no home.
        bases.retain(|b| match b {
            Base::External(name) => !ext_used.contains(&fmu_input_for(name)),
            _ => true,
        });
        let cands: Vec<Feature> = bases.iter().flat_map(|b| variants(b, &opts.taus, data.fs)).collect();
        let mut scored: Vec<Candidate> = cands.par_iter().map(|c| screen.score(c)).collect();
        scored.sort_by(|a, b| (a.excluded.is_some(), a.nrmse_validation).partial_cmp(&(b.excluded.is_some(), b.nrmse_validation)).unwrap());
        let Some(top) = scored.iter().find(|c| c.excluded.is_none()).cloned() else {
            break;
        };
        let top = refine(&screen, &top, &opts.taus);
        if first_round.is_empty() {
            first_round = scored.clone();
        }
        // Decide on the full-data refit, not on the screening estimate.
        let cand = Feature::parse(&top.signal)?;
        let mut trial = features.clone();
        trial.push(cand.clone());
        let refit = fit(&trial)?;
        let after = refit.nrmse_validation.unwrap_or(f64::NAN);
        let gain = (before - after) / before;
        let accepted = gain >= opts.min_gain && before - after >= opts.min_drop;
        rounds.push(Round {
            inputs: features.iter().map(|f| f.to_string()).collect(),
            best: top.signal.clone(),
            screen_nrmse_validation: top.nrmse_validation,
            refit_nrmse_validation: after,
            gain,
            drop: before - after,
            accepted,
            candidates: scored.iter().take(12).cloned().collect(),
        });
        if !accepted {
            break;
        }
        if let Base::External(name) = &cand.base {
            ext_used.push(fmu_input_for(name));
        }
        effects.push(Effect {
            signal: cand.to_string(),
            description: describe_effect(&cand),
            nrmse_validation_before: before,
            nrmse_validation_after: after,
            nrmse_train_before: current.nrmse_train,
            nrmse_train_after: refit.nrmse_train,
            feature: cand,
            before: current,
            after: refit.clone(),
        });
        features = trial;
        current = refit;
    }
    Ok(LoopOutcome {
        data: data.source.clone(),
        validation,
        baseline: summary(&baseline),
        candidates: first_round,
        effects,
        final_model: summary(&current),
        rounds,
        min_gain: opts.min_gain,
        min_drop: opts.min_drop,
        models: opts.models,
        seconds: start.elapsed().as_secs_f64(),
        baseline_trained: baseline,
        final_trained: current,
        split_at: d.split_at,
    })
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
            if fmu_input_for(n) == "T" {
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
