//! What the loop found: the types of its JSON contract (`baseline`, `candidates`, `effects`,
//! `final_stage`, `final`, `rounds`, `seconds`) and what the report needs beside them.

use super::final_stage::{FinalWindow, ModelSize};
use crate::pipeline::Trained;
use loli_model::features::{Base, Feature, Transform};
use serde::{Serialize, Serializer};

/// The physical kind of an effect (serialized as its lower-case name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Position,
    Thermal,
    Drift,
    Friction,
    Compliance,
    Control,
    Temperature,
}

impl Kind {
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Position => "position",
            Kind::Thermal => "thermal",
            Kind::Drift => "drift",
            Kind::Friction => "friction",
            Kind::Compliance => "compliance",
            Kind::Control => "control",
            Kind::Temperature => "temperature",
        }
    }
}

impl std::fmt::Display for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

pub(crate) fn as_name<S: Serializer>(f: &Feature, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(f)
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

impl ModelSummary {
    pub(crate) fn of(t: &Trained) -> Self {
        ModelSummary {
            inputs: t.features.iter().map(|f| f.to_string()).collect(),
            nrmse_train: t.nrmse_train,
            nrmse_validation: t.nrmse_validation.unwrap_or(f64::NAN),
            nrmse_test: t.nrmse_validation.unwrap_or(f64::NAN),
        }
    }
}

/// A candidate input, scored by what it adds on the ranking's held-out block.
#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    #[serde(rename = "signal", serialize_with = "as_name")]
    pub feature: Feature,
    /// on the held-out block at the end of the training part
    pub nrmse_validation: f64,
    pub gain: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub excluded: Option<String>,
}

/// An accepted effect, with the models before and after it (for the residual plot).
#[derive(Debug, Clone, Serialize)]
pub struct Effect {
    pub signal: String,
    pub kind: Kind,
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
    pub(crate) feature: Feature,
    #[serde(skip)]
    pub(crate) before: Trained,
    #[serde(skip)]
    pub(crate) after: Trained,
}

impl Effect {
    /// The model with this effect, refitted on the whole training part.
    pub fn after(&self) -> &Trained {
        &self.after
    }
}

/// The other hypothesis's best candidate when two explanations compete.
#[derive(Debug, Clone, Serialize)]
pub struct Competitor {
    pub kind: Kind,
    pub signal: String,
    pub nrmse_cv: f64,
    /// how much worse than the winner, relative
    pub lost_by: f64,
}

/// One round: the best candidate, its cross-validation and the decision.
#[derive(Debug, Clone, Serialize)]
pub struct Round {
    pub inputs: Vec<String>,
    pub best: String,
    pub kind: Kind,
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

/// Why the loop took no further effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// v, a and the effects fill the inputs a model holds
    MaxInputs,
    /// its cap: a higher `--max-effects` may find more
    MaxEffects,
    /// the last round's tries failed the test
    NotSignificant,
    /// every candidate was left out
    NoCandidates,
}

/// Why the loop took no further effect: a user reads what the model may still miss from it.
#[derive(Debug, Clone, Serialize)]
pub struct Stop {
    pub reason: StopReason,
    /// the sentence the report gives
    pub text: String,
}

impl Stop {
    /// From the loop's end: the effects it took and its cap, the inputs of its model, its
    /// rounds (each try one) and the last round's ranked candidates.
    pub(crate) fn of(effects: usize, opts: &super::LoopOptions, inputs: usize, rounds: &[Round], last: &[Candidate]) -> Stop {
        use loli_model::model::MAX_INPUTS;
        if inputs >= MAX_INPUTS {
            let text = format!("the loop stopped when v, a and its {effects} effects filled the {MAX_INPUTS} inputs a model holds: no further effect fits, whatever --max-effects says");
            return Stop { reason: StopReason::MaxInputs, text };
        }
        if effects >= opts.max_effects {
            let text = format!(
                "the loop stopped at its cap of {} effects, not for want of a significant one: a higher --max-effects may find more (up to {} effects, the {MAX_INPUTS} inputs a model holds)",
                opts.max_effects,
                MAX_INPUTS - 2
            );
            return Stop { reason: StopReason::MaxEffects, text };
        }
        let first = rounds.iter().rposition(|r| r.accepted).map_or(0, |i| i + 1);
        let tries = &rounds[first..];
        // the closest: the lowest p, and among equal ones (a correction caps p at 1) the largest gain
        let Some(best) = tries.iter().min_by(|a, b| a.p_value.total_cmp(&b.p_value).then(b.gain.total_cmp(&a.gain))) else {
            // why each was left out, by the reason's words before its figures
            let mut why: Vec<(String, usize)> = Vec::new();
            for c in last.iter().filter_map(|c| c.excluded.as_deref()) {
                let key = c.split(" (").next().unwrap_or(c).to_string();
                match why.iter_mut().find(|w| w.0 == key) {
                    Some(w) => w.1 += 1,
                    None => why.push((key, 1)),
                }
            }
            let why: Vec<String> = why.iter().map(|(w, n)| format!("{n} {w}")).collect();
            let text = format!("the loop stopped with no candidate left to try: of the last round's {}, {}", last.len(), why.join(", "));
            return Stop { reason: StopReason::NoCandidates, text };
        };
        let names: Vec<String> = tries.iter().map(|r| format!("`{}`", r.best)).collect();
        Stop {
            reason: StopReason::NotSignificant,
            text: format!(
                "the loop stopped when none of its last round's tries ({}) passed the test: the closest, `{}`, changed the cross-validated NRMSE by {:+.1} % at corrected p = {:.2} (p < {} and a gain of at least {:.0} % needed)",
                names.join(", "),
                best.best,
                -100.0 * best.gain,
                best.p_value,
                opts.alpha,
                100.0 * opts.min_gain
            ),
        }
    }
}

/// Wall-clock seconds of the loop's phases.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Seconds {
    /// screening the candidates on the held-out block, and refining their constants
    pub ranking: f64,
    /// blocked cross-validation of the best candidates, the rivals and the paired tests
    pub acceptance: f64,
    /// the final window and size, their test, and the final refit
    pub final_stage: f64,
    pub total: f64,
}

/// The final stage as a row of its own, with an effect's keys: the final window and size are
/// an alternative to the model after the last effect, kept only when they pass its test.
#[derive(Debug, Clone, Serialize)]
pub struct FinalStage {
    /// `window W ms, M local models` of the alternative
    pub alternative: String,
    pub accepted: bool,
    /// one-sided p of the paired block test (one alternative: no correction)
    pub p_value: f64,
    pub folds_improved: String,
    pub nrmse_cv_before: f64,
    pub nrmse_cv_after: f64,
    /// the test part: the model after the last effect, and the final model
    pub nrmse_test_before: f64,
    pub nrmse_test_after: f64,
    pub window_ms: f64,
    pub models: usize,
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
    /// why no further effect was taken
    pub stop: Stop,
    /// the final stage's decision
    pub final_stage: FinalStage,
    /// the final size's cross-validation (when the final stage may grow the model)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_size: Option<ModelSize>,
    /// the differentiation window chosen again for the final inputs
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_window: Option<FinalWindow>,
    /// the window of the final model [ms] (set by the caller that chose it)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub window_ms: Option<f64>,
    /// the F(v, a) window scan that chose the selection window
    #[serde(skip_serializing_if = "Option::is_none")]
    pub window_scan: Option<Vec<crate::window::ScanPoint>>,
    pub min_gain: f64,
    pub alpha: f64,
    pub folds: usize,
    pub models: usize,
    pub seconds: Seconds,
    /// what `--car-safe` did to the final model (`final` then describes the model it kept)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub car_safe: Option<crate::coupling::CarSafe>,
    /// what the loop did when the quarter car could not run its final model (see
    /// [`LoopOutcome::fall_back_for_car`])
    #[serde(skip_serializing_if = "Option::is_none")]
    pub car_fallback: Option<CarFallback>,
    /// where the car refused the model of a selection that used inputs it cannot close: the
    /// selection made again without them, against the first one refitted without them
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reselection: Option<Reselection>,
    /// where the test part leaves the training part's ranges, and its share of the test error
    /// (set by the caller once the final model is settled)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub test_coverage: Option<crate::coverage::Coverage>,
    #[serde(skip)]
    pub(crate) baseline_trained: Trained,
    #[serde(skip)]
    pub(crate) final_trained: Trained,
}

/// What the loop did when the quarter car could not run its final model: refits that leave out
/// the inputs the car closes a loop through, tried in order until the car runs one.
#[derive(Debug, Clone, Serialize)]
pub struct CarFallback {
    /// the inputs the last refit left out (the kept one's, if one is kept)
    pub dropped: Vec<String>,
    /// what the car did with the loop's model
    pub drive_before: String,
    /// what it did with the last refit; a refit is kept only if it runs
    pub drive_after: String,
    pub kept: bool,
    pub nrmse_test_before: f64,
    pub nrmse_test_after: f64,
    /// every refit tried, in order
    pub tries: Vec<FallbackTry>,
}

/// Which inputs a refit of [`LoopOutcome::fall_back_for_car`] leaves out.
type LeftOut = fn(&Feature) -> bool;

/// One refit of [`CarFallback`].
#[derive(Debug, Clone, Serialize)]
pub struct FallbackTry {
    pub dropped: Vec<String>,
    /// why these inputs: what the car does through them
    pub why: String,
    pub drive: String,
    pub nrmse_test: f64,
}

/// Two car-runnable answers to a first selection the quarter car refused because some of its
/// inputs feed the solved acceleration back: that selection refitted without them
/// ([`CarFallback`]), and the loop run again without offering them. The one with the lower
/// blocked-CV error on the training part is kept; the test part only reports.
#[derive(Debug, Clone, Serialize)]
pub struct Reselection {
    /// the first selection's effects and final inputs, and what the car did with its model
    pub first_effects: Vec<String>,
    pub first_inputs: Vec<String>,
    pub first_drive: String,
    pub first_nrmse_test: f64,
    /// the first selection's refit without those inputs (`null` where the car refuses it too)
    pub refit_inputs: Vec<String>,
    pub refit_nrmse_cv: Option<f64>,
    pub refit_nrmse_test: Option<f64>,
    /// the selection without them: its effects, its final model's CV (the final stage's, or
    /// its own refit's where the car needed one: its `car_fallback`), whether the car runs it
    pub effects: Vec<String>,
    pub nrmse_cv: f64,
    pub nrmse_test: f64,
    pub drive: String,
    /// the selection without them is the outcome (else the first selection's refit is)
    pub kept: bool,
    /// the first selection's loop [s]; the outcome's `seconds` are the second's
    pub seconds_first: f64,
}

impl Reselection {
    pub fn describe(&self) -> String {
        let refit = match (self.refit_nrmse_cv, self.refit_nrmse_test) {
            (Some(cv), Some(t)) => format!("refitted without them as F({}): CV NRMSE {cv:.4} (test {t:.4})", self.refit_inputs.join(", ")),
            _ => "refitted without them, the car refuses it too".into(),
        };
        format!(
            "the car cannot run the selection [{}] (test NRMSE {:.4}; {}); {refit}; selected again without offering the inputs that feed the acceleration back: [{}], CV NRMSE {:.4} (test {:.4}), in the car {}; {} is kept, by the lower CV error on the training part",
            self.first_effects.join(", "),
            self.first_nrmse_test,
            self.first_drive,
            self.effects.join(", "),
            self.nrmse_cv,
            self.nrmse_test,
            self.drive,
            if self.kept { "the second selection" } else { "the refit" }
        )
    }
}

impl CarFallback {
    /// The tries in one sentence, for the console and the report.
    pub fn describe(&self) -> String {
        let tries: Vec<String> = self
            .tries
            .iter()
            .map(|t| format!("refitted without [{}] ({}): {}, test NRMSE {:.4}", t.dropped.join(", "), t.why, t.drive, t.nrmse_test))
            .collect();
        format!(
            "with the loop's own inputs, in the car: {} (test NRMSE {:.4}); {}; {}",
            self.drive_before,
            self.nrmse_test_before,
            tries.join("; then "),
            if self.kept { "that model is the one written (`final`)" } else { "the loop's model is written, and the car will not run it" }
        )
    }
}

impl LoopOutcome {
    pub fn effect_names(&self) -> Vec<String> {
        self.effects.iter().map(|e| e.signal.clone()).collect()
    }
    /// The final model, as its parameter file holds it.
    pub fn final_trained(&self) -> &Trained {
        &self.final_trained
    }
    pub fn baseline_trained(&self) -> &Trained {
        &self.baseline_trained
    }
    /// What `t` still misses on the test part of `d` (the records it was fitted on).
    pub fn misses(t: &Trained, d: &super::LoopData) -> Option<crate::misses::Misses> {
        let signals = crate::coverage::Coverage::signals(&t.features);
        crate::misses::Misses::of_split(t.fitted.model(), &signals, &d.split(&signals), d.train.fs)
    }

    /// Makes the final model well-posed in the quarter car for wheels ≥ `m1` and bodies ≥ `m2`
    /// ([`crate::coupling::make_safe`]), on its own training and test parts `d`.
    /// Where the final model's test part (on `d`, the records it was fitted on) leaves its
    /// training part.
    pub fn coverage(&self, d: &super::LoopData) -> Option<crate::coverage::Coverage> {
        let t = &self.final_trained;
        let signals = crate::coverage::Coverage::signals(&t.features);
        crate::coverage::Coverage::of_split(t.fitted.model(), &signals, &d.split(&signals))
    }
    pub fn make_car_safe(&mut self, d: &super::LoopData, m1: f64, m2: f64) -> Result<(), String> {
        let t = &self.final_trained;
        let split = d.split(&t.features);
        let damper = t.params_file(Default::default()).to_damper(std::path::Path::new("damper_final.json")).map_err(|e| e.to_string())?;
        let test = split.has_validation().then_some((split.val_x.as_slice(), split.val_y.as_slice()));
        let (_, r) = crate::coupling::make_safe(&damper, &t.fitted, (&split.train_x, &split.train_y), test, m1, m2)?;
        let fitted =
            t.fitted.truncated(r.models_after).ok_or_else(|| format!("no tree of {} local models in the growth", r.models_after))?;
        self.final_trained =
            Trained { fitted, nrmse_train: r.nrmse_train_after, nrmse_validation: r.nrmse_test_after, features: t.features.clone() };
        self.final_model = ModelSummary::of(&self.final_trained);
        self.car_safe = Some(r);
        Ok(())
    }

    /// Whether the quarter car (default masses, 2 s of its default road) runs the final model,
    /// and what it does with it.
    pub fn drive_in_car(&self) -> Result<String, String> {
        let damper = self
            .final_trained
            .params_file(Default::default())
            .to_damper(std::path::Path::new("damper_final.json"))
            .map_err(|e| e.to_string())?;
        Ok(crate::coupling::check(&damper, None).drive)
    }
    /// The blocked-CV NRMSE of the final model's inputs at its size over the training part of `d`.
    pub fn final_cv(&self, d: &super::LoopData, opts: &super::LoopOptions) -> Result<f64, String> {
        let t = &self.final_trained;
        let cv = super::cross_validate_at(d, &t.features, opts, t.fitted.model().n_models()).map_err(|e| e.to_string())?;
        Ok(cv.nrmse())
    }
    /// The CV NRMSE the final stage gave the final model.
    pub fn final_stage_cv(&self) -> f64 {
        if self.final_stage.accepted {
            self.final_stage.nrmse_cv_after
        } else {
            self.final_stage.nrmse_cv_before
        }
    }

    /// Where the quarter car (default masses, 2 s of its default road) cannot run the final
    /// model, refits it on `d` at the same size without the inputs that remember the solved
    /// acceleration (delayed or lagged accelerations, jerk): the rig imposed the motion and
    /// never closed the loop those inputs close in the car, so the data cannot say whether it
    /// is stable. Where the car still cannot run it (or there were none), without the
    /// acceleration too: a ∂F/∂a the rig's collinear l and l̈ let the fit choose (an end stop
    /// decelerates the stroke as it pushes) can make the wheel's equation ill-posed, and a
    /// model without it leaves the car explicit. The first refit the car runs is kept.
    /// None: the car runs the model as it is.
    pub fn fall_back_for_car(&mut self, d: &super::LoopData) -> Result<Option<&CarFallback>, String> {
        let t = &self.final_trained;
        let to_damper =
            |t: &Trained| t.params_file(Default::default()).to_damper(std::path::Path::new("damper_final.json")).map_err(|e| e.to_string());
        let before = crate::coupling::check(&to_damper(t)?, None);
        if before.runs() {
            return Ok(None);
        }
        // First the inputs that feed the solved acceleration back (the rig imposed the motion
        // and never closed the loop they close in the car); then the acceleration itself, which
        // leaves the car an explicit equation, well-posed whatever the masses.
        let stages: [(LeftOut, &str); 2] = [
            (crate::coupling::feeds_acceleration_back, "the inputs that feed the solved acceleration back"),
            (
                |f| crate::coupling::feeds_acceleration_back(f) || (f.base == Base::A && f.transform == Transform::Raw),
                "the acceleration: the car's equation becomes explicit",
            ),
        ];
        let params = lolimot::LolimotParams::new().max_models(t.fitted.model().n_models()).check().map_err(|e| e.to_string())?;
        let mut tries = Vec::new();
        let mut kept = None;
        let mut tried: Vec<Vec<Feature>> = Vec::new();
        for (drop, why) in stages {
            let keep: Vec<Feature> = t.features.iter().filter(|f| !drop(f)).cloned().collect();
            if keep.len() == t.features.len() || keep.is_empty() || tried.contains(&keep) {
                continue;
            }
            tried.push(keep.clone());
            let refit = crate::pipeline::train(&d.split(&keep), &keep, &params, |_| {}).map_err(|e| e.to_string())?;
            let after = crate::coupling::check(&to_damper(&refit)?, None);
            tries.push(FallbackTry {
                dropped: t.features.iter().filter(|f| drop(f)).map(|f| f.to_string()).collect(),
                why: why.to_string(),
                drive: after.drive.clone(),
                nrmse_test: ModelSummary::of(&refit).nrmse_test,
            });
            if after.runs() {
                kept = Some(refit);
                break;
            }
        }
        let Some(last) = tries.last() else { return Ok(None) };
        let fb = CarFallback {
            dropped: last.dropped.clone(),
            drive_before: before.drive.clone(),
            drive_after: last.drive.clone(),
            kept: kept.is_some(),
            nrmse_test_before: ModelSummary::of(t).nrmse_test,
            nrmse_test_after: last.nrmse_test,
            tries,
        };
        if let Some(refit) = kept {
            self.final_trained = refit;
            self.final_model = ModelSummary::of(&self.final_trained);
        }
        self.car_fallback = Some(fb);
        Ok(self.car_fallback.as_ref())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use loli_model::features::{Base, Feature};

    fn round(best: &str, p_value: f64, gain: f64, accepted: bool) -> Round {
        Round {
            inputs: vec!["v".into(), "a".into()],
            best: best.into(),
            kind: Kind::Position,
            screen_nrmse: 0.1,
            nrmse_cv_before: 0.2,
            nrmse_cv_after: 0.2 * (1.0 - gain),
            gain,
            p_value,
            folds_improved: "3/5".into(),
            blocks: 40,
            tried: 100,
            accepted,
            candidates: Vec::new(),
        }
    }

    fn left_out(why: &str) -> Candidate {
        Candidate { feature: Feature::raw(Base::L), nrmse_validation: 0.1, gain: 0.0, excluded: Some(why.into()) }
    }

    #[test]
    fn the_stop_names_the_reason_that_held() {
        let opts = crate::idloop::LoopOptions::default();
        // full inputs come first: no cap could let another effect in
        assert_eq!(Stop::of(6, &opts, 8, &[], &[]).reason, StopReason::MaxInputs);
        assert_eq!(Stop::of(2, &options_with(2), 4, &[], &[]).reason, StopReason::MaxEffects);
        // the last round's failed tries, after the last accepted one, and the closest of them
        let rounds = [round("l", 1e-9, 0.3, true), round("jerk", 0.9, 0.01, false), round("vsign", 0.2, 0.05, false)];
        let capped = [round("jerk", 1.0, -0.2, false), round("time", 1.0, 0.01, false)];
        assert!(Stop::of(0, &opts, 2, &capped, &[]).text.contains("the closest, `time`"));
        let s = Stop::of(1, &opts, 3, &rounds, &[]);
        assert_eq!(s.reason, StopReason::NotSignificant);
        assert!(s.text.contains("(`jerk`, `vsign`)") && s.text.contains("the closest, `vsign`") && s.text.contains("-5.0 %"), "{}", s.text);
        assert!(!s.text.contains("`l`"), "{}", s.text);
        // no try at all: every candidate left out, counted by reason
        let last = [
            left_out("echoes the current inputs (R² = 0.953)"),
            left_out("echoes the current inputs (R² = 0.91)"),
            left_out("constant over the training data"),
        ];
        let s = Stop::of(1, &opts, 3, &rounds[..1], &last);
        assert_eq!(s.reason, StopReason::NoCandidates);
        assert!(s.text.contains("of the last round's 3, 2 echoes the current inputs, 1 constant over the training data"), "{}", s.text);
    }

    fn options_with(max_effects: usize) -> crate::idloop::LoopOptions {
        crate::idloop::LoopOptions { max_effects, ..Default::default() }
    }
}
