//! The closed identification loop: fit, look at the residual, trace it to the physical effect
//! the model lacks, add that effect, and report the error before and after.
//!
//! Selection never sees the test part (the `--validate` record, or else the last 30 %):
//! candidates are ranked by what they add, refitted, on a held-out block at the end of the
//! training part (not by linear correlation: an effect that scales the force has almost no
//! linear correlation with the residual). A candidate that is close to a linear function of the
//! current inputs (R² ≥ `duplicate_r2`) is not an effect but an echo (e.g. a velocity column next
//! to the reconstructed v) and is left out. The best one is an effect when blocked K-fold
//! cross-validation on the training part shows its improvement to be significant: a one-sided
//! paired t-test on the out-of-fold predictions, block by block (blocks of ten decorrelation
//! times of the residual, so they are close to independent), Bonferroni-corrected for the
//! number of candidates ranked, below `alpha`, and a relative effect of at least `min_gain`. The test part gives the before
//! and after figures of the report. Competing explanations are scored together: friction (a
//! force step at reversal) against compliance (the force lagging the kinematics).

use crate::pipeline::{train, Prepared, Split, Trained};
use loli_model::features::{Base, Feature, FeatureError, Transform};
use loli_model::params::fmu_input_for;
use lolimot::{nrmse, predict, Dataset, LolimotError, LolimotParams, Termination};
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

/// The smallest relative improvement of the cross-validated NRMSE worth a new model input
/// (the effect-size floor beside the significance test).
pub const DEFAULT_MIN_GAIN: f64 = 0.03;
/// Family-wise error rate of the acceptance test.
pub const DEFAULT_ALPHA: f64 = 0.05;

#[derive(Debug, Clone)]
pub struct LoopOptions {
    pub models: usize,
    pub min_gain: f64,
    pub alpha: f64,
    /// blocked cross-validation folds of the training part
    pub folds: usize,
    /// fraction of the record (at its end) used for validation without `--validate`
    pub validation_fraction: f64,
    pub max_effects: usize,
    pub duplicate_r2: f64,
    /// at most this many training samples when screening candidates
    pub screen_samples: usize,
    /// time constants tried for delay and low-pass variants [s]
    pub taus: Vec<f64>,
    /// travel constants tried for the Dahl (travel-lag) variant of the velocity sign, as
    /// fractions of the RMS stroke of the training part (a rig with a 1 mm stroke and one with
    /// 50 mm get the same grid relative to their motion)
    pub travels: Vec<f64>,
    /// cooling time constants tried for the heat held in the oil (`energy:leak(τ)`), as
    /// multiples of the training part's duration (a thermal time constant is only seen
    /// relative to how long the record runs)
    pub cooling: Vec<f64>,
    /// the final model may grow up to this many local models; how many it gets is chosen on
    /// the held-out block (`None`: keep `models`)
    pub final_models_max: Option<usize>,
    /// candidates of different signals cross-validated per round before the loop stops (a
    /// rejected best-ranked one does not end the search while a runner-up may be significant)
    pub tries: usize,
}

impl Default for LoopOptions {
    fn default() -> Self {
        LoopOptions {
            models: 21,
            min_gain: DEFAULT_MIN_GAIN,
            alpha: DEFAULT_ALPHA,
            folds: 5,
            validation_fraction: 0.3,
            max_effects: 6,
            duplicate_r2: 0.9,
            screen_samples: 20_000,
            taus: vec![0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1],
            travels: vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.5],
            cooling: vec![0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0],
            tries: 3,
            final_models_max: Some(240),
        }
    }
}

/// The inputs and errors of one model of the loop.
#[derive(Debug, Clone, Serialize)]
pub struct ModelSummary {
    pub inputs: Vec<String>,
    pub nrmse_train: f64,
    /// on the test part (the same number as `nrmse_test`; kept for older readers)
    pub nrmse_validation: f64,
    pub nrmse_test: f64,
}

/// An accepted effect, with the models before and after it (for the residual plot).
#[derive(Debug, Clone, Serialize)]
pub struct Effect {
    pub signal: String,
    /// position, thermal, drift, friction, compliance, control, temperature or other
    pub kind: &'static str,
    pub description: String,
    /// Bonferroni-corrected one-sided p of the paired fold-wise improvement
    pub p_value: f64,
    pub folds_improved: String,
    pub nrmse_cv_before: f64,
    pub nrmse_cv_after: f64,
    pub nrmse_test_before: f64,
    pub nrmse_test_after: f64,
    /// the competing hypothesis and its cross-validated NRMSE, when one was scored
    #[serde(skip_serializing_if = "Option::is_none")]
    pub competitor: Option<Competitor>,
    /// the test part's figures under their older names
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

/// The other family's best candidate when two explanations compete (friction/compliance).
#[derive(Debug, Clone, Serialize)]
pub struct Competitor {
    pub kind: &'static str,
    pub signal: String,
    pub nrmse_cv: f64,
    /// how much worse than the winner, relative
    pub lost_by: f64,
}

/// How many local models the final model gets: selection compares inputs at `models` local
/// models; once the inputs are settled, the tree grows on the training rows before the
/// held-out block and the count is chosen there by the one-standard-error rule (Breiman): the
/// smallest count whose held-out error is within one standard error of the best, the error's
/// standard error from decorrelated blocks of the residual, as in the acceptance test.
#[derive(Debug, Clone, Serialize)]
pub struct ModelSize {
    pub chosen: usize,
    pub max: usize,
    pub best: usize,
    pub nrmse_best: f64,
    /// the best error plus one standard error, in NRMSE
    pub nrmse_threshold: f64,
    /// (local models, NRMSE on the held-out block), every count
    pub scan: Vec<(usize, f64)>,
}

/// One round: the best candidate, its cross-validation and the decision.
#[derive(Debug, Clone, Serialize)]
pub struct Round {
    pub inputs: Vec<String>,
    pub best: String,
    pub kind: &'static str,
    pub screen_nrmse: f64,
    pub nrmse_cv_before: f64,
    pub nrmse_cv_after: f64,
    /// relative improvement of the mean CV NRMSE
    pub gain: f64,
    pub p_value: f64,
    pub folds_improved: String,
    /// paired test blocks of the out-of-fold predictions
    pub blocks: usize,
    /// candidates ranked (the Bonferroni factor)
    pub tried: usize,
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
    /// the final model's number of local models and how it was chosen
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_size: Option<ModelSize>,
    /// the differentiation window chosen again for the final inputs (see [`rewindow_final`])
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_window: Option<FinalWindow>,
    pub min_gain: f64,
    pub alpha: f64,
    pub folds: usize,
    pub models: usize,
    pub seconds: f64,
    /// the final inputs' cross-validated NRMSE at `models`, with the selection window
    #[serde(skip)]
    pub nrmse_cv_final: f64,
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
    /// on the held-out block at the end of the training part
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
    /// a fixed subsample of the kept training rows before `cut`, for ranking candidates
    screen: Vec<usize>,
    /// kept training rows from `cut` on: the ranking's held-out block
    cut: usize,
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

/// Every signal may come back through another transform (a second lag of the same control
/// column, a Dahl lag beside a time lag of the sign): only the exact features in use are left out.
fn base_candidates(d: &Prepared) -> Vec<Base> {
    let mut b = vec![Base::L, Base::Time, Base::Energy, Base::VSign, Base::Travel, Base::Jerk];
    b.extend(d.ext_names.iter().map(|n| Base::External(n.clone())));
    b
}

/// The velocity sign lagged over travel (Dahl): a yield force that builds up over a stroke
/// length after each reversal, whatever the speed — MR fluid and seal friction.
fn dahl_candidates(x0s: &[f64], current: &[Feature]) -> Vec<Feature> {
    x0s.iter().map(|&x| Feature { base: Base::VSign, transform: Transform::Dahl(x) }).filter(|f| !current.contains(f)).collect()
}

/// RMS deviation of the length over the kept training rows [m].
fn rms_stroke(d: &Prepared, split_at: usize) -> f64 {
    let l: Vec<f64> = (0..split_at).filter(|&k| d.kept(k)).map(|k| d.l[k]).collect();
    let m = mean(&l);
    (l.iter().map(|x| (x - m).powi(2)).sum::<f64>() / l.len().max(1) as f64).sqrt()
}

/// The heat held in the oil against Newton cooling: thermal fade when the record is long
/// against the cooling time, where raw energy would let the oil heat without bound.
fn leak_candidates(taus: &[f64], current: &[Feature]) -> Vec<Feature> {
    taus.iter().map(|&t| Feature { base: Base::Energy, transform: Transform::Leak(t) }).filter(|f| !current.contains(f)).collect()
}

/// Kinematic memory: v and a lagged or delayed, the signature of internal relaxation (a
/// series compliance), scored beside friction so the two explanations compete.
fn memory_candidates(taus: &[f64], fs: f64, current: &[Feature]) -> Vec<Feature> {
    let mut out = Vec::new();
    for b in [Base::V, Base::A] {
        for &t in taus.iter().filter(|&&t| t >= 2.0 / fs) {
            for tr in [Transform::Lowpass(t), Transform::Delay(t)] {
                let f = Feature { base: b.clone(), transform: tr };
                if !current.contains(&f) {
                    out.push(f);
                }
            }
        }
    }
    out
}

/// The physical kind of an effect, from its signal.
pub fn kind_of(f: &Feature) -> &'static str {
    match &f.base {
        Base::L => "position",
        Base::Energy => "thermal",
        Base::Time => "drift",
        Base::VSign | Base::Travel => "friction",
        Base::V | Base::A => "compliance",
        Base::External(n) => {
            if fmu_input_for(n) == "T" {
                "temperature"
            } else {
                "control"
            }
        }
        // F(t) ≈ g(v(t − τ)) = g − τ·g′·a + τ²/2·(g″·a² + g′·ȷ) …: a jerk term is the second
        // order of a force lagging the kinematics, a relaxation like the memory terms.
        Base::Jerk => "compliance",
    }
}

/// Out-of-fold predictions of the model with `features`: blocked K-fold CV over the kept
/// training rows (contiguous folds: neighbouring samples are not independent).
#[derive(Debug, Clone)]
struct Cv {
    y: Vec<f64>,
    yhat: Vec<f64>,
    folds: usize,
}

impl Cv {
    fn nrmse(&self) -> f64 {
        nrmse(&self.y, &self.yhat)
    }
    fn fold_nrmse(&self) -> Vec<f64> {
        let n = self.y.len();
        (0..self.folds)
            .map(|k| {
                let (lo, hi) = (k * n / self.folds, (k + 1) * n / self.folds);
                nrmse(&self.y[lo..hi], &self.yhat[lo..hi])
            })
            .collect()
    }
}

fn cross_validate(d: &LoopData, features: &[Feature], opts: &LoopOptions) -> Result<Cv, LoopError> {
    let sp = d.split(features);
    let n = sp.train_y.len();
    let k = opts.folds.max(2);
    let params = LolimotParams::new().max_models(opts.models).check()?;
    let names: Vec<String> = features.iter().map(|f| f.to_string()).collect();
    let parts: Vec<Vec<f64>> = (0..k)
        .into_par_iter()
        .map(|fold| {
            let (lo, hi) = (fold * n / k, (fold + 1) * n / k);
            let tx: Vec<Vec<f64>> = sp.train_x.iter().map(|c| c[..lo].iter().chain(&c[hi..]).copied().collect()).collect();
            let ty: Vec<f64> = sp.train_y[..lo].iter().chain(&sp.train_y[hi..]).copied().collect();
            let refs: Vec<&[f64]> = tx.iter().map(|c| c.as_slice()).collect();
            let fit = params.fit(&Dataset::new(names.clone(), refs, &ty), None)?;
            let vx: Vec<&[f64]> = sp.train_x.iter().map(|c| &c[lo..hi]).collect();
            Ok(predict(fit.model(), &vx))
        })
        .collect::<Result<_, LoopError>>()?;
    Ok(Cv { y: sp.train_y, yhat: parts.concat(), folds: k })
}

/// Test blocks for the paired test: ten decorrelation times of the current residual (the
/// first lag where its autocorrelation falls below 1/e), at least 50 samples and at most a
/// twentieth of the data, so blocks are close to independent and there are enough of them.
fn block_length(cv: &Cv) -> usize {
    let r: Vec<f64> = cv.y.iter().zip(&cv.yhat).map(|(y, p)| y - p).collect();
    let n = r.len();
    let m = mean(&r);
    let var: f64 = r.iter().map(|x| (x - m).powi(2)).sum();
    let mut tau = n;
    if var > 0.0 {
        for lag in 1..n / 20 {
            let c: f64 = (0..n - lag).map(|i| (r[i] - m) * (r[i + lag] - m)).sum();
            if c / var < (-1.0f64).exp() {
                tau = lag;
                break;
            }
        }
    }
    (10 * tau).clamp(50, (n / 20).max(50))
}

/// One-sided paired t-test that `after` predicts better than `before`, block by block (the
/// log ratio of the blocks' mean squared errors); p before correction, and the block count.
fn paired_p(before: &Cv, after: &Cv) -> (f64, usize) {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    let len = block_length(before);
    let n = before.y.len();
    let mse = |cv: &Cv, lo: usize, hi: usize| (lo..hi).map(|i| (cv.y[i] - cv.yhat[i]).powi(2)).sum::<f64>() / (hi - lo) as f64;
    let d: Vec<f64> = (0..n / len)
        .map(|b| {
            let (lo, hi) = (b * len, if (b + 2) * len > n { n } else { (b + 1) * len });
            (mse(before, lo, hi).max(1e-300) / mse(after, lo, hi).max(1e-300)).ln()
        })
        .collect();
    let k = d.len() as f64;
    if k < 3.0 {
        return (1.0, d.len());
    }
    let mu = mean(&d);
    let sd = (d.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (k - 1.0)).sqrt();
    if !(sd > 0.0) {
        return (if mu > 0.0 { 0.0 } else { 1.0 }, d.len());
    }
    let p = match StudentsT::new(0.0, 1.0, k - 1.0) {
        Ok(t) => 1.0 - t.cdf(mu / (sd / k.sqrt())),
        Err(_) => 1.0,
    };
    (p, d.len())
}

/// Gas spring or end stop: the partial dependence of the fitted force on the length `l`
/// (input `j`), over the training rows. A gas spring is smooth in l; an end stop is flat over
/// the middle of the stroke and steep at its ends. Returns the ratio of the mean slope over
/// the outer tenths of the length's range to the slope over its middle half, and the name.
fn position_shape(t: &Trained, d: &LoopData, j: usize) -> (f64, &'static str) {
    let sp = d.split(&t.features);
    let n = sp.train_y.len();
    let step = n.div_ceil(2000).max(1);
    let rows: Vec<usize> = (0..n).step_by(step).collect();
    let mut l: Vec<f64> = sp.train_x[j].clone();
    l.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| l[((l.len() - 1) as f64 * p).round() as usize];
    let model = t.fitted.model();
    let pd = |lv: f64| -> f64 {
        let mut x = vec![0.0; sp.train_x.len()];
        rows.iter()
            .map(|&r| {
                for (c, col) in sp.train_x.iter().enumerate() {
                    x[c] = col[r];
                }
                x[j] = lv;
                model.eval(&x)
            })
            .sum::<f64>()
            / rows.len() as f64
    };
    let slope = |a: f64, b: f64| if b > a { (pd(b) - pd(a)) / (b - a) } else { 0.0 };
    let middle = slope(q(0.25), q(0.75)).abs();
    let outer = 0.5 * (slope(q(0.01), q(0.1)).abs() + slope(q(0.9), q(0.99)).abs());
    let ratio = outer / middle.max(1e-12 * (1.0 + outer));
    // Three times steeper at the ends than in the middle: a threshold, not a smooth spring.
    (ratio, if ratio > 3.0 { "end stop (threshold-like in l)" } else { "gas spring (smooth in l)" })
}

/// How a slow signal acts on the current model's out-of-fold residual r: R² of r on
/// [F̂, s·F̂] (the force scales with s) and on [F̂, s] (an offset in s), s centred so that
/// its product with F̂ is not F̂ again.
fn slow_shape(d: &LoopData, cv: &Cv, slow: &Feature) -> (f64, f64) {
    let s = d.split(std::slice::from_ref(slow)).train_x.swap_remove(0);
    let m = mean(&s);
    let sc: Vec<f64> = s.iter().map(|x| x - m).collect();
    let r: Vec<f64> = cv.y.iter().zip(&cv.yhat).map(|(y, p)| y - p).collect();
    let sf: Vec<f64> = sc.iter().zip(&cv.yhat).map(|(a, f)| a * f).collect();
    (r_squared(&[&cv.yhat, &sf], &r), r_squared(&[&cv.yhat, &sc], &r))
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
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
    /// `before`: the current model's NRMSE on the held-out block, fitted as the candidates are.
    fn new(opts: &'a LoopOptions, data: &'a LoopData<'a>, current: &[Feature]) -> Self {
        let sp = data.split(current);
        let sub = |c: &[f64]| data.screen.iter().map(|&i| c[i]).collect::<Vec<f64>>();
        let cut = data.cut;
        Screen {
            opts,
            data,
            current: current.to_vec(),
            cur_train: sp.train_x.iter().map(|c| sub(c)).collect(),
            cur_val: sp.train_x.iter().map(|c| c[cut..].to_vec()).collect(),
            y_train: sub(&sp.train_y),
            y_val: sp.train_y[cut..].to_vec(),
            before: f64::NAN,
        }
        .with_before()
    }

    fn with_before(mut self) -> Self {
        let xs: Vec<&[f64]> = self.cur_train.iter().map(|c| c.as_slice()).collect();
        let names: Vec<String> = self.current.iter().map(|f| f.to_string()).collect();
        let ds = Dataset::new(names, xs, &self.y_train);
        let params = LolimotParams::new().max_models(self.opts.models).check().expect("valid");
        if let Ok(fit) = params.fit(&ds, None) {
            let vx: Vec<&[f64]> = self.cur_val.iter().map(|c| c.as_slice()).collect();
            self.before = nrmse(&self.y_val, &predict(fit.model(), &vx));
        }
        self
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
                vx.push(&sp.train_x[0][self.data.cut..]);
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

/// Golden-section refinement of a dynamic candidate's time (or travel) constant, in log τ,
/// between its neighbours on the grid it came from.
fn refine(screen: &Screen, best: &Candidate, taus: &[f64], x0s: &[f64], leaks: &[f64]) -> Candidate {
    let f = Feature::parse(&best.signal).expect("own name");
    let (tau, make, taus): (f64, fn(f64) -> Transform, &[f64]) = match f.transform {
        Transform::Lowpass(t) => (t, Transform::Lowpass, taus),
        Transform::Delay(t) => (t, Transform::Delay, taus),
        Transform::Dahl(x) => (x, Transform::Dahl, x0s),
        Transform::Leak(t) => (t, Transform::Leak, leaks),
        Transform::Raw => return best.clone(),
    };
    let i = taus.iter().position(|&t| (t - tau).abs() <= 1e-9 * t).unwrap_or(0);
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
    let cut = kept * 4 / 5;
    let step = cut.div_ceil(opts.screen_samples).max(1);
    LoopData { train: data, val: validate, split_at, screen: (0..cut).step_by(step).collect(), cut }
}

/// The final model's size by the one-standard-error rule on the held-out block (see [`ModelSize`]).
fn choose_size(d: &LoopData, features: &[Feature], max: usize) -> Result<ModelSize, LoopError> {
    let sp = d.split(features);
    let cut = d.cut;
    let names: Vec<String> = features.iter().map(|f| f.to_string()).collect();
    let tx: Vec<&[f64]> = sp.train_x.iter().map(|c| &c[..cut]).collect();
    let vx: Vec<&[f64]> = sp.train_x.iter().map(|c| &c[cut..]).collect();
    let vy = &sp.train_y[cut..];
    let params = LolimotParams::new().max_models(max).termination(Termination::Validation).check()?;
    let fit = params.fit(&Dataset::new(names.clone(), tx, &sp.train_y[..cut]), Some(&Dataset::new(names, vx.clone(), vy)))?;
    let scan: Vec<(usize, f64)> = fit.history().iter().filter_map(|h| h.nrmse_validation.map(|e| (h.models, e))).collect();
    let best = Cv { y: vy.to_vec(), yhat: predict(fit.model(), &vx), folds: 1 };
    let len = block_length(&best);
    let mses: Vec<f64> = best
        .y
        .chunks(len)
        .zip(best.yhat.chunks(len))
        .filter(|(y, _)| y.len() * 2 > len)
        .map(|(y, p)| y.iter().zip(p).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / y.len() as f64)
        .collect();
    let k = mses.len() as f64;
    let m = mean(vy);
    let var = vy.iter().map(|y| (y - m).powi(2)).sum::<f64>() / vy.len() as f64;
    let mm = mean(&mses);
    let se = if k >= 2.0 { (mses.iter().map(|x| (x - mm).powi(2)).sum::<f64>() / (k - 1.0) / k).sqrt() } else { 0.0 };
    let e_best = best.nrmse();
    let threshold = (e_best.powi(2) + se / var).sqrt();
    let best_count = fit.model().n_models();
    let chosen = scan.iter().find(|(_, e)| *e <= threshold).map_or(best_count, |s| s.0);
    Ok(ModelSize { chosen, max, best: best_count, nrmse_best: e_best, nrmse_threshold: threshold, scan })
}

/// The window for the final inputs: the F(v, a) scan chooses the window for a static map,
/// where smoothing trades noise against bias in v and a alone; memory inputs (lags, Dahl
/// terms) filter for themselves and may want less of it. So once the inputs are settled the
/// windows of the same grid, up to twice the selection window, are cross-validated again with
/// those inputs (the blocked K-fold of the training part, at the selection's model count),
/// and the best one gives the final model.
#[derive(Debug, Clone, Serialize)]
pub struct FinalWindow {
    /// the window the inputs were selected with (the F(v, a) scan's)
    pub selection_ms: f64,
    pub window_ms: f64,
    /// (window ms, CV NRMSE with the final inputs)
    pub scan: Vec<(f64, f64)>,
}

/// Re-chooses the differentiation window for the loop's final inputs (see [`FinalWindow`]);
/// `prepare(ms)` gives the record and the optional validation record with that window. When
/// another window wins, the final model is refitted there (its size chosen again) and the
/// records it was fitted on are returned, for the report.
pub fn rewindow_final<E>(
    o: &mut LoopOutcome,
    opts: &LoopOptions,
    selection_ms: f64,
    grid: &[f64],
    mut prepare: impl FnMut(f64) -> Result<(Prepared, Option<Prepared>), E>,
) -> Result<Option<(Prepared, Option<Prepared>)>, E>
where
    E: From<LoopError>,
{
    if o.effects.is_empty() {
        return Ok(None);
    }
    let start = std::time::Instant::now();
    let features = o.final_trained.features.clone();
    let mut scan: Vec<(f64, f64)> = Vec::new();
    let mut best: Option<(f64, Prepared, Option<Prepared>)> = None;
    let mut best_cv = f64::INFINITY;
    let mut windows: Vec<f64> = grid.iter().copied().filter(|&w| w <= 2.0 * selection_ms).collect();
    if !windows.iter().any(|&w| (w - selection_ms).abs() < 1e-9) {
        windows.push(selection_ms);
    }
    windows.sort_by(f64::total_cmp);
    for ms in windows {
        // the loop itself cross-validated the final inputs with the selection window
        if (ms - selection_ms).abs() < 1e-9 {
            scan.push((ms, o.nrmse_cv_final));
            if o.nrmse_cv_final < best_cv {
                best_cv = o.nrmse_cv_final;
                best = None;
            }
            continue;
        }
        let (p, v) = prepare(ms)?;
        let d = loop_data(&p, v.as_ref(), opts);
        let cv = cross_validate(&d, &features, opts)?.nrmse();
        scan.push((ms, cv));
        if cv < best_cv {
            best_cv = cv;
            best = Some((ms, p, v));
        }
    }
    // None: the selection window is best, and the final model stands
    let Some((ms, p, v)) = best else {
        o.final_window = Some(FinalWindow { selection_ms, window_ms: selection_ms, scan });
        o.seconds += start.elapsed().as_secs_f64();
        return Ok(None);
    };
    o.final_window = Some(FinalWindow { selection_ms, window_ms: ms, scan });
    let d = loop_data(&p, v.as_ref(), opts);
    o.model_size = match opts.final_models_max {
        Some(max) if max > opts.models => Some(choose_size(&d, &features, max)?),
        _ => None,
    };
    let m = o.model_size.as_ref().map_or(opts.models, |s| s.chosen);
    let params = LolimotParams::new().max_models(m).check().map_err(LoopError::from)?;
    o.final_trained = train(&d.split(&features), &features, &params, |_| {}).map_err(LoopError::from)?;
    o.final_model = summary(&o.final_trained);
    o.seconds += start.elapsed().as_secs_f64();
    Ok(Some((p, v)))
}

/// The loop as `loli loop` runs it: selection at the window `selection_ms`, then, when the
/// window was chosen from the data (`prepare` given), the window chosen again for the final
/// inputs (see [`rewindow_final`]). Returns the outcome and, when another window won, the
/// records the final model was fitted on.
#[allow(clippy::type_complexity)]
pub fn run_with_window<E: From<LoopError>>(
    data: &Prepared,
    validate: Option<&Prepared>,
    opts: &LoopOptions,
    selection_ms: f64,
    prepare: Option<impl FnMut(f64) -> Result<(Prepared, Option<Prepared>), E>>,
) -> Result<(LoopOutcome, Option<(Prepared, Option<Prepared>)>), E> {
    let mut o = run(data, validate, opts)?;
    let refit = match prepare {
        Some(p) => rewindow_final(&mut o, opts, selection_ms, &crate::window::GRID_MS, p)?,
        None => None,
    };
    Ok((o, refit))
}

fn summary(t: &Trained) -> ModelSummary {
    ModelSummary {
        inputs: t.features.iter().map(|f| f.to_string()).collect(),
        nrmse_train: t.nrmse_train,
        nrmse_validation: t.nrmse_validation.unwrap_or(f64::NAN),
        nrmse_test: t.nrmse_validation.unwrap_or(f64::NAN),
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
    let mut ext_used: Vec<(String, &str)> = Vec::new();
    let mut cv_current = cross_validate(&d, &features, opts)?;
    let x0s: Vec<f64> = {
        let s = rms_stroke(data, d.split_at);
        opts.travels.iter().map(|f| f * s).filter(|x| *x > 0.0).collect()
    };
    let leaks: Vec<f64> = {
        let span = data.t[d.split_at.min(n) - 1] - data.t[0];
        opts.cooling.iter().map(|f| f * span).filter(|t| *t > 0.0).collect()
    };
    'rounds: while effects.len() < opts.max_effects {
        let screen = Screen::new(opts, &d, &features);
        let mut bases = base_candidates(data);
        // The FMUs have one input per external kind (u, T): a second control column has no
        // home, but the same column may come back through another transform.
        bases.retain(|b| match b {
            Base::External(name) => !ext_used.iter().any(|(col, input)| col != name && *input == fmu_input_for(name)),
            _ => true,
        });
        let mut cands: Vec<Feature> =
            bases.iter().flat_map(|b| variants(b, &opts.taus, data.fs)).filter(|f| !features.contains(f)).collect();
        cands.extend(memory_candidates(&opts.taus, data.fs, &features));
        cands.extend(dahl_candidates(&x0s, &features));
        cands.extend(leak_candidates(&leaks, &features));
        let mut scored: Vec<Candidate> = cands.par_iter().map(|c| screen.score(c)).collect();
        scored.sort_by(|a, b| (a.excluded.is_some(), a.nrmse_validation).partial_cmp(&(b.excluded.is_some(), b.nrmse_validation)).unwrap());
        let tried = scored.iter().filter(|c| c.excluded.is_none()).count();
        if first_round.is_empty() {
            first_round = scored.clone();
        }
        // The best-ranked candidate of each signal, best first: a rejected one hands over to
        // the next signal, up to `tries` per round (all of them count in the correction).
        let mut tops: Vec<Candidate> = Vec::new();
        for c in scored.iter().filter(|c| c.excluded.is_none()) {
            let base = Feature::parse(&c.signal)?.base;
            if !tops.iter().any(|t| Feature::parse(&t.signal).is_ok_and(|f| f.base == base)) {
                tops.push(c.clone());
            }
        }
        tops.truncate(opts.tries.max(1));
        if tops.is_empty() {
            break;
        }
        // a try whose rival won may land on a candidate an earlier try already decided on
        let mut decided: Vec<Feature> = Vec::new();
        for top in tops {
            let mut top = refine(&screen, &top, &opts.taus, &x0s, &leaks);
            // Friction and compliance explain a force that lags at reversals alike: the best of
            // the other family is cross-validated too, and the better explanation is taken.
            let mut cand = Feature::parse(&top.signal)?;
            let mut trial = features.clone();
            trial.push(cand.clone());
            let mut cv_trial = cross_validate(&d, &trial, opts)?;
            let mut competitor = None;
            let rival_kind = match kind_of(&cand) {
                "friction" => Some("compliance"),
                "compliance" => Some("friction"),
                _ => None,
            };
            if let Some(rk) = rival_kind {
                let rival =
                    scored.iter().find(|c| c.excluded.is_none() && Feature::parse(&c.signal).is_ok_and(|f| kind_of(&f) == rk)).cloned();
                if let Some(r) = rival {
                    let r = refine(&screen, &r, &opts.taus, &x0s, &leaks);
                    let rf = Feature::parse(&r.signal)?;
                    let mut rtrial = features.clone();
                    rtrial.push(rf.clone());
                    let cv_r = cross_validate(&d, &rtrial, opts)?;
                    let (win, lose) = if cv_r.nrmse() < cv_trial.nrmse() {
                        let old = (kind_of(&cand), cand.to_string(), cv_trial.nrmse());
                        cand = rf;
                        trial = rtrial;
                        cv_trial = cv_r;
                        top = r;
                        (cv_trial.nrmse(), old)
                    } else {
                        (cv_trial.nrmse(), (kind_of(&rf), rf.to_string(), cv_r.nrmse()))
                    };
                    competitor = Some(Competitor { kind: lose.0, signal: lose.1, nrmse_cv: lose.2, lost_by: (lose.2 - win) / win });
                }
            }
            // Thermal fade against a drift in time: under a steady excitation the dissipated
            // energy grows in step with time, and the two fit alike. The better one is taken when
            // it is significantly better; otherwise the residual's shape decides: oil heating
            // changes the viscosity and so scales the force, a drifting sensor adds an offset.
            let mut slow_note = None;
            if matches!(cand.base, Base::Time | Base::Energy) {
                // Both sides by cross-validation: time, and the best heat signal (the raw energy
                // or the heat held against cooling, over the cooling grid).
                let with = |f: &Feature| {
                    let mut t = features.clone();
                    t.push(f.clone());
                    t
                };
                let mut heat: Vec<(Feature, Cv)> = Vec::new();
                if cand.base == Base::Energy {
                    heat.push((cand.clone(), cv_trial.clone()));
                }
                for f in std::iter::once(Feature::raw(Base::Energy)).chain(leak_candidates(&leaks, &features)) {
                    if f != cand && !features.contains(&f) {
                        let cv = cross_validate(&d, &with(&f), opts)?;
                        heat.push((f, cv));
                    }
                }
                let time = Feature::raw(Base::Time);
                let cv_time = if cand.base == Base::Time {
                    Some(cv_trial.clone())
                } else if features.contains(&time) {
                    None
                } else {
                    Some(cross_validate(&d, &with(&time), opts)?)
                };
                heat.sort_by(|a, b| a.1.nrmse().total_cmp(&b.1.nrmse()));
                if let (Some((hf, cv_heat)), Some(cv_time)) = (heat.into_iter().next(), cv_time) {
                    let p_heat_better = paired_p(&cv_time, &cv_heat).0;
                    let p_time_better = paired_p(&cv_heat, &cv_time).0;
                    let (r2_scale, r2_offset) = slow_shape(&d, &cv_current, &time);
                    let thermal = if p_heat_better < opts.alpha {
                        true
                    } else if p_time_better < opts.alpha {
                        false
                    } else {
                        r2_scale > r2_offset
                    };
                    slow_note = Some(if p_heat_better.min(p_time_better) < opts.alpha {
                        format!(
                            "{} fits significantly better than {} (paired p = {:.1e})",
                            if thermal { hf.to_string() } else { "time".into() },
                            if thermal { "time".to_string() } else { hf.to_string() },
                            p_heat_better.min(p_time_better)
                        )
                    } else {
                        format!(
                            "the heat `{hf}` and time fit alike here (paired p = {p_heat_better:.2} and {p_time_better:.2}); the residual {}: R² {r2_scale:.3} for a force scaling over the record against {r2_offset:.3} for an offset",
                            if thermal { "scales the force, as oil heating does to the viscosity" } else { "is an offset, as a drifting sensor gives" },
                        )
                    });
                    let (win, lose) = if thermal { ((hf, cv_heat), (time, cv_time)) } else { ((time, cv_time), (hf, cv_heat)) };
                    let lost_by = (lose.1.nrmse() - win.1.nrmse()) / win.1.nrmse();
                    competitor = Some(Competitor { kind: kind_of(&lose.0), signal: lose.0.to_string(), nrmse_cv: lose.1.nrmse(), lost_by });
                    if win.0 != cand {
                        cand = win.0;
                        trial = with(&cand);
                        cv_trial = win.1;
                        top.signal = cand.to_string();
                    }
                }
            }
            if decided.contains(&cand) {
                continue;
            }
            decided.push(cand.clone());
            // Friction is a force step at reversal: the step itself (the raw sign or travel) must
            // help significantly. When only a lagged version helps, the force lags the reversal —
            // relaxation, a compliance — and the effect is named so.
            let mut kind = kind_of(&cand);
            let mut step_note = None;
            if kind == "friction" && cand.transform != Transform::Raw {
                let raw = Feature::raw(cand.base.clone());
                let mut rtrial = features.clone();
                rtrial.push(raw.clone());
                let cv_raw = cross_validate(&d, &rtrial, opts)?;
                let p_raw = (paired_p(&cv_current, &cv_raw).0 * tried.max(1) as f64).min(1.0);
                let g_raw = (cv_current.nrmse() - cv_raw.nrmse()) / cv_current.nrmse();
                if !(p_raw < opts.alpha && g_raw >= opts.min_gain) {
                    kind = "compliance";
                    let lag = match cand.transform {
                        Transform::Lowpass(t) | Transform::Delay(t) => format!("time constant {:.2} ms", t * 1e3),
                        Transform::Dahl(x) => format!("travel constant {:.3} mm", x * 1e3),
                        Transform::Raw | Transform::Leak(_) => String::new(),
                    };
                    step_note = Some(format!(
                        "the force lags the velocity reversal rather than stepping at it: the step `{raw}` alone improves the cross-validated NRMSE by {:.1} % (corrected p = {p_raw:.2}), not significantly; so a relaxation (series compliance) with {lag}, not friction",
                        g_raw * 100.0,
                    ));
                    competitor = Some(Competitor {
                        kind: "friction",
                        signal: raw.to_string(),
                        nrmse_cv: cv_raw.nrmse(),
                        lost_by: (cv_raw.nrmse() - cv_trial.nrmse()) / cv_trial.nrmse(),
                    });
                }
            }
            let (cv_b, cv_a) = (cv_current.nrmse(), cv_trial.nrmse());
            let gain = (cv_b - cv_a) / cv_b;
            let (fb, fa) = (cv_current.fold_nrmse(), cv_trial.fold_nrmse());
            let improved = fb.iter().zip(&fa).filter(|(b, a)| a < b).count();
            let (p_raw, blocks) = paired_p(&cv_current, &cv_trial);
            let p_value = (p_raw * tried.max(1) as f64).min(1.0);
            let accepted = p_value < opts.alpha && gain >= opts.min_gain;
            let folds_improved = format!("{improved}/{}", fb.len());
            rounds.push(Round {
                inputs: features.iter().map(|f| f.to_string()).collect(),
                best: cand.to_string(),
                kind,
                screen_nrmse: top.nrmse_validation,
                nrmse_cv_before: cv_b,
                nrmse_cv_after: cv_a,
                gain,
                p_value,
                folds_improved: folds_improved.clone(),
                blocks,
                tried,
                accepted,
                candidates: scored.iter().take(12).cloned().collect(),
            });
            if !accepted {
                continue;
            }
            // The test part only reports: the refit on the whole training part, scored there.
            let refit = fit(&trial)?;
            if let Base::External(name) = &cand.base {
                ext_used.push((name.clone(), fmu_input_for(name)));
            }
            let (before, after) = (current.nrmse_validation.unwrap_or(f64::NAN), refit.nrmse_validation.unwrap_or(f64::NAN));
            let mut description = step_note.unwrap_or_else(|| describe_effect(&cand));
            if let Some(note) = slow_note {
                description = format!("{description}; {note}");
            }
            if cand.base == Base::L {
                let (ratio, which) = position_shape(&refit, &d, trial.len() - 1);
                description = format!(
                    "{description}; {which}: the force's slope in l at the ends of the stroke is {ratio:.1}× its slope over the middle half"
                );
            }
            effects.push(Effect {
                signal: cand.to_string(),
                kind,
                description,
                p_value,
                folds_improved,
                nrmse_cv_before: cv_b,
                nrmse_cv_after: cv_a,
                nrmse_test_before: before,
                nrmse_test_after: after,
                competitor,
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
            cv_current = cv_trial;
            continue 'rounds;
        }
        break;
    }
    // The inputs are settled: the final model's size, then the refit reported as `final`.
    let model_size = match opts.final_models_max {
        Some(max) if max > opts.models => Some(choose_size(&d, &features, max)?),
        _ => None,
    };
    if let Some(s) = &model_size {
        if s.chosen != opts.models {
            let p = LolimotParams::new().max_models(s.chosen).check()?;
            current = train(&d.split(&features), &features, &p, |_| {})?;
        }
    }
    Ok(LoopOutcome {
        final_window: None,
        nrmse_cv_final: cv_current.nrmse(),
        data: data.source.clone(),
        validation,
        baseline: summary(&baseline),
        candidates: first_round,
        effects,
        final_model: summary(&current),
        rounds,
        model_size,
        min_gain: opts.min_gain,
        alpha: opts.alpha,
        folds: opts.folds,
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
        Base::Time => "slow drift over the record: an offset growing in time, as a sensor's zero drift gives".into(),
        Base::VSign => "Coulomb-like friction".into(),
        Base::Travel => "seal friction with pre-sliding: the force depends on the travel since the last reversal".into(),
        Base::Jerk => "internal relaxation, second order: the force depends on the jerk, as a force lagging the kinematics does to second order in its lag (series compliance)".into(),
        Base::External(n) => {
            if fmu_input_for(n) == "T" {
                format!("temperature dependence through the measured column '{n}' (FMU input T)")
            } else {
                format!("the force depends on the measured column '{n}' (a control or field signal; FMU input u)")
            }
        }
        Base::V | Base::A => {
            "internal relaxation: the force lags the kinematics, as a damper with a series compliance (Maxwell) does".into()
        }
    };
    match (&f.base, f.transform) {
        (Base::V | Base::A, Transform::Lowpass(t)) => format!("{what}; relaxation time {:.2} ms, ≈ c/k of the series compliance", t * 1e3),
        (Base::V | Base::A, Transform::Delay(t)) => format!("{what}; lag {:.2} ms, ≈ c/k of the series compliance", t * 1e3),
        (_, Transform::Raw) => what,
        (_, Transform::Leak(t)) => format!(
            "thermal fade: the force drifts with the heat held in the oil, the dissipated energy cooling with time constant {t:.1} s (Newton cooling)"
        ),
        (_, Transform::Lowpass(t)) => format!("{what}, acting through a first-order lag of {:.2} ms", t * 1e3),
        (_, Transform::Delay(t)) => format!("{what}, delayed by {:.2} ms", t * 1e3),
        (_, Transform::Dahl(x)) => format!(
            "{what}, building up over {:.3} mm of travel after each reversal whatever the speed (Dahl pre-sliding: a yield force with hysteresis)",
            x * 1e3
        ),
    }
}
