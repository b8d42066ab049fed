//! `loli eval`: a parameter file applied to a record, with the same causal, streaming features
//! the FMUs compute, so the number a user sees is the number the FMU would give.

use crate::pipeline::{PipelineError, Prepared};
use loli_model::params::Damper;
use lolimot::{nrmse, predict};
use serde::Serialize;

/// What the model does on the record.
#[derive(Debug, Clone, Serialize)]
pub struct EvalOutcome {
    pub data: String,
    pub inputs: Vec<String>,
    pub local_models: usize,
    pub samples: usize,
    pub nrmse: f64,
    /// samples where an input left the training box (the model extrapolates there)
    pub outside_box: usize,
    #[serde(skip)]
    pub predicted: Vec<f64>,
}

pub fn run(damper: &Damper, data: &Prepared) -> Result<EvalOutcome, PipelineError> {
    data.check_features(&damper.features)?;
    let cols = data.columns(&damper.features);
    let x: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
    let predicted = predict(&damper.model, &x);
    let mut row = vec![0.0; cols.len()];
    let outside_box = (0..data.len())
        .filter(|&k| {
            for (r, c) in row.iter_mut().zip(&cols) {
                *r = c[k];
            }
            damper.model.first_outside(&row).is_some()
        })
        .count();
    Ok(EvalOutcome {
        data: data.source.clone(),
        inputs: damper.features.iter().map(|f| f.to_string()).collect(),
        local_models: damper.model.n_models(),
        samples: data.len(),
        nrmse: nrmse(&data.f, &predicted),
        outside_box,
        predicted,
    })
}
