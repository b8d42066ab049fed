//! `loli eval`: a parameter file applied to a record, with the same causal, streaming features
//! the FMUs compute, so the number a user sees is the number the FMU would give.

use crate::pipeline::{PipelineError, Prepared};
use loli_model::features::{Base, Feature};
use loli_model::params::Damper;
use lolimot::nrmse;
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
    /// over the samples the data-quality screen kept
    pub nrmse_clean: f64,
    /// each stretch the screen kept (at least 100 samples), with its own NRMSE
    pub segments: Vec<Segment>,
    pub data_quality: Vec<crate::quality::Flag>,
    /// where the error gathers over the clean samples (the stroke's ends: the model's box
    /// in l when it takes l, else the record's stroke)
    pub misses: Option<crate::misses::Misses>,
    #[serde(skip)]
    pub predicted: Vec<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Segment {
    pub t_start: f64,
    pub t_end: f64,
    pub samples: usize,
    pub nrmse: f64,
}

pub fn run(damper: &Damper, data: &Prepared) -> Result<EvalOutcome, PipelineError> {
    data.check_features(&damper.features)?;
    let (cols, predicted) = data.columns_free_run(&damper.features, &damper.model);
    let mut row = vec![0.0; cols.len()];
    let outside_box = (0..data.len())
        .filter(|&k| {
            for (r, c) in row.iter_mut().zip(&cols) {
                *r = c[k];
            }
            damper.model.first_outside(&row).is_some()
        })
        .count();
    let kept: Vec<usize> = (0..data.len()).filter(|&k| data.kept(k)).collect();
    let pick = |idx: &[usize], x: &[f64]| idx.iter().map(|&k| x[k]).collect::<Vec<f64>>();
    let (f_kept, predicted_kept) = (pick(&kept, &data.f), pick(&kept, &predicted));
    let nrmse_clean = nrmse(&f_kept, &predicted_kept);
    let mut segments = Vec::new();
    let mut s = 0;
    while s < kept.len() {
        let mut e = s + 1;
        while e < kept.len() && kept[e] == kept[e - 1] + 1 {
            e += 1;
        }
        let idx = &kept[s..e];
        if idx.len() >= 100 {
            let nr = nrmse(&pick(idx, &data.f), &pick(idx, &predicted));
            segments.push(Segment { t_start: data.t[idx[0]], t_end: data.t[idx[idx.len() - 1]], samples: idx.len(), nrmse: nr });
        }
        s = e;
    }
    let stroke = match damper.features.iter().position(|f| *f == Feature::raw(Base::L)) {
        Some(j) => vec![damper.model.lo()[j], damper.model.hi()[j]],
        None => pick(&kept, &data.l),
    };
    let misses = crate::misses::Misses::of(
        &f_kept,
        &predicted_kept,
        &pick(&kept, &data.l),
        &pick(&kept, &data.v),
        &pick(&kept, &data.a),
        &stroke,
        data.fs,
    );
    Ok(EvalOutcome {
        misses,
        nrmse_clean,
        segments,
        data_quality: data.quality.flags.clone(),
        data: data.source.clone(),
        inputs: damper.features.iter().map(|f| f.to_string()).collect(),
        local_models: damper.model.n_models(),
        samples: data.len(),
        nrmse: nrmse(&data.f, &predicted),
        outside_box,
        predicted,
    })
}
