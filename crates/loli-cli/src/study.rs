//! The seed's input-variant study: overall error against the number of splits for F(v),
//! F(l,v), F(v,a), F(l,v,a) (its Fig. 5), and process/model/error traces for a low-frequency and
//! a high-frequency segment (its Figs. 2–4).

use crate::pipeline::{train, Prepared, Split};
use loli_model::features::{Base, Feature};
use loli_model::model::LoliModel;
use lolimot::{LolimotError, LolimotParams};
use serde::Serialize;

/// One point of a variant's error-against-splits curve.
#[derive(Debug, Clone, Serialize)]
pub struct HistoryPoint {
    pub models: usize,
    pub splits: usize,
    pub nrmse_train: f64,
    pub nrmse_validation: Option<f64>,
}

/// One input variant, trained to the largest model count.
#[derive(Debug, Clone, Serialize)]
pub struct VariantResult {
    pub variant: String,
    pub inputs: Vec<String>,
    pub nrmse_train: f64,
    pub nrmse_validation: Option<f64>,
    pub history: Vec<HistoryPoint>,
    #[serde(skip)]
    pub features: Vec<Feature>,
    #[serde(skip)]
    pub model: LoliModel,
}

/// What the study found; `report::study_report` draws and writes it.
#[derive(Debug, Clone, Serialize)]
pub struct StudyOutcome {
    pub data: String,
    pub validation: Option<String>,
    pub max_models: usize,
    pub variants: Vec<VariantResult>,
}

pub const VARIANTS: [&[Base]; 4] = [&[Base::V], &[Base::L, Base::V], &[Base::V, Base::A], &[Base::L, Base::V, Base::A]];

fn label(bases: &[Base]) -> String {
    format!("F({})", bases.iter().map(|b| b.name()).collect::<Vec<_>>().join(","))
}

/// Start index of a window of `len` samples whose velocity zero-crossing rate is lowest
/// (`low`) or highest, among windows with substantial motion.
pub fn pick_window(v: &[f64], len: usize, low: bool) -> usize {
    if v.len() <= len {
        return 0;
    }
    let rms_all = (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let mut best = (0usize, if low { f64::INFINITY } else { f64::NEG_INFINITY });
    let step = (len / 4).max(1);
    let mut s = 0;
    while s + len <= v.len() {
        let w = &v[s..s + len];
        let rms = (w.iter().map(|x| x * x).sum::<f64>() / len as f64).sqrt();
        if rms > 0.3 * rms_all {
            // Crossings with hysteresis (a Schmitt trigger at ±0.2·RMS) so noise does not count.
            let band = 0.2 * rms_all;
            let mut state = 0.0;
            let mut crossings = 0.0;
            for &x in w {
                let s = if x > band {
                    1.0
                } else if x < -band {
                    -1.0
                } else {
                    state
                };
                if s != state && state != 0.0 {
                    crossings += 1.0;
                }
                state = s;
            }
            if (low && crossings < best.1) || (!low && crossings > best.1) {
                best = (s, crossings);
            }
        }
        s += step;
    }
    best.0
}

/// Trains every input variant of the seed (F(v), F(l,v), F(v,a), F(l,v,a)) up to `max_models`.
pub fn run(data: &Prepared, validate: Option<&Prepared>, max_models: usize) -> Result<StudyOutcome, LolimotError> {
    let params = LolimotParams::new().max_models(max_models).check()?;
    let mut variants = Vec::new();
    for bases in VARIANTS {
        let features: Vec<Feature> = bases.iter().cloned().map(Feature::raw).collect();
        let split = match validate {
            Some(v) => Split::two(data, v, &features),
            None => Split::train_only(data, &features),
        };
        let t = train(&split, &features, &params, |_| {})?;
        let history = t
            .fitted
            .history()
            .iter()
            .map(|h| HistoryPoint {
                models: h.models,
                splits: h.models - 1,
                nrmse_train: h.nrmse_train,
                nrmse_validation: h.nrmse_validation,
            })
            .collect();
        variants.push(VariantResult {
            variant: label(bases),
            inputs: features.iter().map(|f| f.to_string()).collect(),
            nrmse_train: t.nrmse_train,
            nrmse_validation: t.nrmse_validation,
            history,
            features,
            model: t.fitted.into_model(),
        });
    }
    Ok(StudyOutcome { data: data.source.clone(), validation: validate.map(|v| v.source.clone()), max_models, variants })
}
