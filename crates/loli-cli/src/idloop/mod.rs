//! The closed identification loop: fit, look at the residual, trace it to the physical effect
//! the model lacks, add that effect, and report the error before and after.
//!
//! Selection never sees the test part (the `--validate` record, or else the last 30 %). Each
//! round ranks every candidate ([`ranking`]) by what it adds on a held-out block at the end of
//! the training part. The best one is an effect when blocked K-fold cross-validation on the
//! training part shows its improvement to be significant ([`stats`]): a one-sided paired
//! t-test on the out-of-fold predictions, block by block (blocks of ten decorrelation times of
//! the residual, so they are close to independent), Bonferroni-corrected for the number of
//! candidates ranked, below `alpha`, and a relative effect of at least `min_gain`. Competing
//! explanations are scored together ([`rivals`]). Once the inputs are settled, the final
//! window and size are an alternative accepted by the same test ([`final_stage`]). The test
//! part gives the before and after figures of the report.

mod candidates;
mod car;
pub mod final_stage;
pub mod outcome;
mod ranking;
mod rivals;
pub(crate) mod stats;

pub use candidates::kind_of;
pub use car::run_for_car;
pub use final_stage::{FinalWindow, ModelSize};
pub use outcome::{
    Candidate, Competitor, Effect, FinalStage, Kind, LoopOutcome, ModelSummary, Reselection, Round, Seconds, Stop, StopReason,
};

use crate::pipeline::{train, Prepared, Split};
use candidates::Grids;
use loli_model::features::{Base, Feature, FeatureError};
use loli_model::params::fmu_input_for;
use lolimot::{LolimotError, LolimotParams};
use ranking::Screen;
use rivals::Hypothesis;
use stats::Cv;
use std::time::Instant;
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
/// The most effects a loop adds (each round costs a ranking of every candidate).
pub const DEFAULT_MAX_EFFECTS: usize = 6;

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
    /// the final stage may grow the model up to this many local models (`None`: keep `models`)
    pub final_models_max: Option<usize>,
    /// candidates of different signals cross-validated per round before the loop stops (a
    /// rejected best-ranked one does not end the search while a runner-up may be significant)
    pub tries: usize,
    /// leave out the candidates the quarter car cannot close (lagged or delayed accelerations,
    /// the jerk: [`crate::coupling::feeds_acceleration_back`])
    pub car_closable: bool,
}

impl Default for LoopOptions {
    fn default() -> Self {
        LoopOptions {
            models: 21,
            min_gain: DEFAULT_MIN_GAIN,
            alpha: DEFAULT_ALPHA,
            folds: 5,
            validation_fraction: 0.3,
            max_effects: DEFAULT_MAX_EFFECTS,
            duplicate_r2: 0.9,
            screen_samples: 20_000,
            taus: vec![0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1],
            travels: vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.5],
            cooling: vec![0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0],
            tries: 3,
            final_models_max: Some(240),
            car_closable: false,
        }
    }
}

/// One feature's training and validation columns.
type Columns = (Vec<f64>, Vec<f64>);

/// Memory the loop's feature columns may keep (the MR record's whole candidate set takes about
/// 120 MB: peak resident 271 → 391 MB; a 500 k-sample record's would take 600 MB). Sets speed
/// only, never a result.
const COLUMN_CACHE_BYTES: usize = 256 << 20;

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
    /// each feature's (training, validation) column, computed once: the rounds, the screen,
    /// the cross-validations and the final stage ask for the same columns again and again, and
    /// the streaming features cost more than a small fit
    columns: std::sync::Mutex<std::collections::HashMap<String, std::sync::Arc<Columns>>>,
    force: std::sync::OnceLock<(Vec<f64>, Vec<f64>)>,
}

impl LoopData<'_> {
    /// The record's sample index of each training row.
    pub(crate) fn train_rows(&self) -> Vec<usize> {
        let end = if self.val.is_some() { self.train.len() } else { self.split_at };
        (0..end).filter(|&k| self.train.kept(k)).collect()
    }
    /// Feature columns split into training and validation.
    pub fn split(&self, features: &[Feature]) -> Split {
        let cols: Vec<_> = features.iter().map(|f| self.column(f)).collect();
        let (train_y, val_y) = self.force.get_or_init(|| {
            let sp = self.compute(&[]);
            (sp.train_y, sp.val_y)
        });
        Split {
            train_x: cols.iter().map(|c| c.0.clone()).collect(),
            train_y: train_y.clone(),
            val_x: cols.iter().map(|c| c.1.clone()).collect(),
            val_y: val_y.clone(),
        }
    }
    fn compute(&self, features: &[Feature]) -> Split {
        match self.val {
            Some(v) => Split::two(self.train, v, features),
            None => Split::at(self.train, features, self.split_at),
        }
    }
    /// One feature's columns; each feature's column depends on the signals alone, so columns
    /// computed one by one are those of the features computed together.
    fn column(&self, f: &Feature) -> std::sync::Arc<Columns> {
        // the exact constants, not the display name (which rounds them)
        let key = format!("{f:?}");
        if let Some(c) = self.columns.lock().expect("column cache").get(&key) {
            return c.clone();
        }
        let mut sp = self.compute(std::slice::from_ref(f));
        let c = std::sync::Arc::new((sp.train_x.swap_remove(0), sp.val_x.swap_remove(0)));
        let mut cache = self.columns.lock().expect("column cache");
        // kept while the cache stays within its memory budget; beyond it (records of millions
        // of samples) a column is computed where it is asked for, as without a cache
        if (cache.len() + 1) * 8 * (c.0.len() + c.1.len()) <= COLUMN_CACHE_BYTES {
            cache.insert(key, c.clone());
        }
        c
    }
}

/// Where the test part of a record without a separate validation record starts: its last
/// `fraction` in time. A stretch the screen left out at either end (a sensor broken to the end
/// of the record) shortens the record first, as cutting it off by hand would; and the time is
/// the stamps', not the sample count's, so a stretch cut out of the record by hand (a gap)
/// moves the split no more than the same stretch flagged and left in does (on a record
/// without gaps the two are the same). Stamps that miss more time than the samples cover
/// (a logger's clock jumping ahead) measure no record's time: the samples split it then.
pub fn training_end(data: &Prepared, fraction: f64) -> usize {
    let n = data.len();
    let first = (0..n).find(|&k| data.kept(k)).unwrap_or(0);
    let end = (0..n).rev().find(|&k| data.kept(k)).map_or(n, |k| k + 1);
    let by_samples = first + ((1.0 - fraction) * (end - first) as f64).round() as usize;
    let t = &data.stamps;
    let span = ((t[end - 1] - t[first]) * data.fs).round() + 1.0;
    if !(span >= 1.0 && span <= 2.0 * (end - first) as f64) {
        return by_samples;
    }
    let at = t[first] + ((1.0 - fraction) * span).round() / data.fs - 0.5 / data.fs;
    (first..end).find(|&k| t[k] >= at).unwrap_or(end)
}

/// The loop's data split for `data` (and the optional separate validation record).
pub fn loop_data<'a>(data: &'a Prepared, validate: Option<&'a Prepared>, opts: &LoopOptions) -> LoopData<'a> {
    let n = data.len();
    let split_at = match validate {
        Some(_) => n,
        None => training_end(data, opts.validation_fraction),
    };
    // the subsample indexes the training rows the data-quality screen kept
    let kept = (0..split_at).filter(|&k| data.kept(k)).count();
    let cut = kept * 4 / 5;
    let step = cut.div_ceil(opts.screen_samples).max(1);
    LoopData {
        train: data,
        val: validate,
        split_at,
        screen: (0..cut).step_by(step).collect(),
        cut,
        columns: Default::default(),
        force: Default::default(),
    }
}

/// Blocked K-fold CV of the model with `features` over the kept training rows.
fn cross_validate(d: &LoopData, features: &[Feature], opts: &LoopOptions) -> Result<Cv, LoopError> {
    cross_validate_at(d, features, opts, opts.models)
}

/// [`cross_validate`] at `models` local models.
pub(crate) fn cross_validate_at(d: &LoopData, features: &[Feature], opts: &LoopOptions, models: usize) -> Result<Cv, LoopError> {
    let sp = d.split(features);
    let params = LolimotParams::new().max_models(models).check()?;
    let names: Vec<String> = features.iter().map(|f| f.to_string()).collect();
    stats::blocked_cv(&names, &d.train_rows(), &sp.train_x, &sp.train_y, opts.folds, &params)
}

/// The model a round starts from: its inputs and out-of-fold predictions.
pub(crate) struct Current<'a> {
    d: &'a LoopData<'a>,
    opts: &'a LoopOptions,
    grids: &'a Grids,
    features: Vec<Feature>,
    cv: Cv,
}

impl Current<'_> {
    fn with(&self, f: &Feature) -> Vec<Feature> {
        let mut t = self.features.clone();
        t.push(f.clone());
        t
    }
    fn cv_with(&self, f: &Feature) -> Result<Cv, LoopError> {
        cross_validate(self.d, &self.with(f), self.opts)
    }
}

/// Runs the loop at the record's window: the final stage chooses the size only.
pub fn run(data: &Prepared, validate: Option<&Prepared>, opts: &LoopOptions) -> Result<LoopOutcome, LoopError> {
    Ok(run_with_window::<LoopError>(data, validate, opts, None)?.0)
}

/// The records a final model was fitted on when the final stage took another window.
pub type Records = (Prepared, Option<Prepared>);

/// Runs the loop: baseline F(v, a), rounds of ranking, refit and decision, then the final
/// stage. With `window` = (the selection window [ms], `prepare(ms)` giving the records at
/// another window), the final stage chooses the window again too. Returns the outcome and,
/// when another window won, the records the final model was fitted on.
pub fn run_with_window<E: From<LoopError>>(
    data: &Prepared,
    validate: Option<&Prepared>,
    opts: &LoopOptions,
    window: Option<(f64, final_stage::Prepare<E>)>,
) -> Result<(LoopOutcome, Option<Records>), E> {
    let start = Instant::now();
    let mut seconds = Seconds::default();
    let d = loop_data(data, validate, opts);
    let n = data.len();
    let validation = match validate {
        Some(v) => format!("separate record {}", v.source),
        None => {
            let ends_kept = data.kept(0) && data.kept(n - 1);
            let of = if ends_kept { "the record" } else { "the record without the stretches left out at its ends" };
            format!("last {:.0} % of {of} in time (t ≥ {:.3} s)", opts.validation_fraction * 100.0, data.stamps[d.split_at.min(n - 1)])
        }
    };
    let params = LolimotParams::new().max_models(opts.models).check().map_err(LoopError::from)?;
    let fit = |features: &[Feature]| train(&d.split(features), features, &params, |_| {});
    let grids = Grids::new(data, d.split_at, opts);
    let base = vec![Feature::raw(Base::V), Feature::raw(Base::A)];
    let t0 = Instant::now();
    let baseline = fit(&base).map_err(LoopError::from)?;
    let mut cur = Current { d: &d, opts, grids: &grids, cv: cross_validate(&d, &base, opts)?, features: base };
    seconds.acceptance += t0.elapsed().as_secs_f64();
    let mut current = baseline.clone();
    let mut effects: Vec<Effect> = Vec::new();
    let mut first_round: Vec<Candidate> = Vec::new();
    let mut rounds = Vec::new();
    let mut ext_used: Vec<(String, &str)> = Vec::new();
    let mut last_scored: Vec<Candidate> = Vec::new();
    // a model holds at most MAX_INPUTS inputs: beyond them no candidate can be fitted
    while effects.len() < opts.max_effects && cur.features.len() < loli_model::model::MAX_INPUTS {
        let t0 = Instant::now();
        let screen = Screen::new(opts, &d, &cur.features);
        let mut cands = candidates::all(data, &grids, &cur.features, &ext_used);
        cands.retain(|f| !(opts.car_closable && crate::coupling::feeds_acceleration_back(f)));
        let scored = screen.rank(&cands);
        seconds.ranking += t0.elapsed().as_secs_f64();
        let tried = scored.iter().filter(|c| c.excluded.is_none()).count();
        if first_round.is_empty() {
            first_round = scored.clone();
        }
        last_scored.clone_from(&scored);
        // The best-ranked candidate of each signal, best first: a rejected one hands over to
        // the next signal, up to `tries` per round (all of them count in the correction).
        let mut tops: Vec<&Candidate> = Vec::new();
        for c in scored.iter().filter(|c| c.excluded.is_none()) {
            if !tops.iter().any(|t| t.feature.base == c.feature.base) {
                tops.push(c);
            }
        }
        tops.truncate(opts.tries.max(1));
        // a try whose rival won may land on a candidate an earlier try already decided on
        let mut decided: Vec<Feature> = Vec::new();
        let mut accepted = None;
        for top in tops {
            let t0 = Instant::now();
            let top = screen.refine(top, &grids);
            seconds.ranking += t0.elapsed().as_secs_f64();
            let t0 = Instant::now();
            let decision = decide(&cur, &screen, &scored, top, tried, &mut decided)?;
            seconds.acceptance += t0.elapsed().as_secs_f64();
            let Some((round, h, kind, description, competitor)) = decision else { continue };
            let ok = round.accepted;
            rounds.push(round);
            if ok {
                accepted = Some((h, kind, description, competitor));
                break;
            }
        }
        let Some((h, kind, mut description, competitor)) = accepted else { break };
        // The test part only reports: the refit on the whole training part, scored there.
        let t0 = Instant::now();
        let cand = h.top.feature.clone();
        let trial = cur.with(&cand);
        let refit = fit(&trial).map_err(LoopError::from)?;
        if let Base::External(name) = &cand.base {
            ext_used.push((name.clone(), fmu_input_for(name)));
        }
        if cand.base == Base::L {
            let (ratio, which) = rivals::position_shape(&refit, &cur, trial.len() - 1);
            description = format!(
                "{description}; {which}: the force's slope in l at the ends of the stroke is {ratio:.1}× its slope over the middle half"
            );
        }
        let r = rounds.last().expect("the accepted round");
        let (before, after) = (current.nrmse_validation.unwrap_or(f64::NAN), refit.nrmse_validation.unwrap_or(f64::NAN));
        effects.push(Effect {
            signal: cand.to_string(),
            kind,
            description,
            p_value: r.p_value,
            folds_improved: r.folds_improved.clone(),
            nrmse_cv_before: r.nrmse_cv_before,
            nrmse_cv_after: r.nrmse_cv_after,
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
        cur.features = trial;
        cur.cv = h.cv;
        current = refit;
        seconds.acceptance += t0.elapsed().as_secs_f64();
    }
    let stop = outcome::Stop::of(effects.len(), opts, cur.features.len(), &rounds, &last_scored);
    let t0 = Instant::now();
    let fin = final_stage::run(&d, opts, &cur.features, &current, &cur.cv, !effects.is_empty(), window)?;
    seconds.final_stage = t0.elapsed().as_secs_f64();
    seconds.total = start.elapsed().as_secs_f64();
    let outcome = LoopOutcome {
        data: data.source.clone(),
        validation,
        baseline: ModelSummary::of(&baseline),
        candidates: first_round,
        effects,
        final_model: ModelSummary::of(&fin.trained),
        rounds,
        stop,
        final_stage: fin.row,
        model_size: fin.size,
        final_window: fin.window,
        window_ms: None,
        window_scan: None,
        min_gain: opts.min_gain,
        alpha: opts.alpha,
        folds: opts.folds,
        models: opts.models,
        seconds,
        car_safe: None,
        car_fallback: None,
        reselection: None,
        test_coverage: None,
        baseline_trained: baseline,
        final_trained: fin.trained,
    };
    Ok((outcome, fin.records))
}

type Decided = (Round, Hypothesis, Kind, String, Option<Competitor>);

/// One try of a round: the refined candidate against its rivals, then the acceptance test
/// against the current model. `None` when the try lands on a candidate already decided on.
fn decide(
    cur: &Current,
    screen: &Screen,
    scored: &[Candidate],
    top: Candidate,
    tried: usize,
    decided: &mut Vec<Feature>,
) -> Result<Option<Decided>, LoopError> {
    let mut h = Hypothesis { cv: cur.cv_with(&top.feature)?, top };
    let mut competitor = rivals::friction_or_compliance(cur, screen, scored, &mut h)?;
    let mut slow_note = None;
    if let Some((c, note)) = rivals::thermal_or_drift(cur, &mut h)? {
        competitor = Some(c);
        slow_note = Some(note);
    }
    if decided.contains(h.feature()) {
        return Ok(None);
    }
    decided.push(h.feature().clone());
    let mut kind = kind_of(h.feature());
    let mut description = candidates::describe(h.feature());
    if let Some((note, c)) = rivals::friction_or_lag(cur, &h, tried)? {
        kind = Kind::Compliance;
        description = note;
        competitor = Some(c);
    }
    if let Some(note) = slow_note {
        description = format!("{description}; {note}");
    }
    let (cv_b, cv_a) = (cur.cv.nrmse(), h.cv.nrmse());
    let gain = (cv_b - cv_a) / cv_b;
    let (fb, fa) = (cur.cv.fold_nrmse(), h.cv.fold_nrmse());
    let improved = fb.iter().zip(&fa).filter(|(b, a)| a < b).count();
    let (p_raw, blocks) = stats::paired_p(&cur.cv, &h.cv);
    let p_value = (p_raw * tried.max(1) as f64).min(1.0);
    let round = Round {
        inputs: cur.features.iter().map(|f| f.to_string()).collect(),
        best: h.feature().to_string(),
        kind,
        screen_nrmse: h.top.nrmse_validation,
        nrmse_cv_before: cv_b,
        nrmse_cv_after: cv_a,
        gain,
        p_value,
        folds_improved: format!("{improved}/{}", fb.len()),
        blocks,
        tried,
        accepted: p_value < cur.opts.alpha && gain >= cur.opts.min_gain,
        candidates: scored.iter().take(12).cloned().collect(),
    };
    Ok(Some((round, h, kind, description, competitor)))
}
