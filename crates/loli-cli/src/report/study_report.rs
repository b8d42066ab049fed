//! The study's plots (error against splits; slow and fast time traces) and its JSON.

use super::plot::{panels, thin, Points, Series};
use super::{write_json, ReportError};
use crate::pipeline::Prepared;
use crate::study::{pick_window, StudyOutcome};
use lolimot::predict;
use std::path::{Path, PathBuf};

/// A time-trace plot of one segment.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Trace {
    pub segment: &'static str,
    pub t_start: f64,
    pub t_end: f64,
    pub plot: PathBuf,
}

#[derive(serde::Serialize)]
struct StudyJson<'a> {
    #[serde(flatten)]
    outcome: &'a StudyOutcome,
    plot: &'a Path,
    traces: &'a [Trace],
    data_quality: &'a [crate::quality::Flag],
    data_quality_excluded: usize,
}

/// Draws the error curves to `plot`, the traces beside it, and writes the JSON to `json`.
pub fn write(o: &StudyOutcome, d: &Prepared, json: &Path, plot: &Path) -> Result<Vec<Trace>, ReportError> {
    let which = if o.validation.is_some() { "validation" } else { "training" };
    let curves: Vec<(String, Vec<(f64, f64)>)> = o
        .variants
        .iter()
        .map(|v| {
            let pts = v
                .history
                .iter()
                .map(|h| (h.splits as f64, if o.validation.is_some() { h.nrmse_validation.unwrap_or(f64::NAN) } else { h.nrmse_train }))
                .collect();
            (v.variant.clone(), pts)
        })
        .collect();
    let series: Vec<Series> = curves.iter().map(|(n, p)| Series { name: n.clone(), points: p, dots: false }).collect();
    panels(plot, 900, &[(&format!("Overall error against splits ({which} data)"), "splits", "NRMSE", series)])?;

    // Time traces of F(v) and F(v,a) on the training record: a slow and a fast segment.
    let mut traces = Vec::new();
    for (tag, low, secs) in [("low_frequency", true, 2.0), ("high_frequency", false, 0.3)] {
        let len = (secs * d.fs) as usize;
        let s = pick_window(&d.v, len, low);
        let e = (s + len).min(d.len());
        // Per variant: process, model and error traces.
        let mut owned: Vec<(String, [Points; 3])> = Vec::new();
        for v in o.variants.iter().filter(|v| v.variant == "F(v)" || v.variant == "F(v,a)") {
            let cols = d.columns(&v.features);
            let x: Vec<&[f64]> = cols.iter().map(|c| &c[s..e]).collect();
            let yhat = predict(&v.model, &x);
            let process: Vec<(f64, f64)> = (s..e).map(|k| (d.t[k], d.f[k])).collect();
            let model: Vec<(f64, f64)> = (s..e).zip(&yhat).map(|(k, y)| (d.t[k], *y)).collect();
            let error: Vec<(f64, f64)> = (s..e).zip(&yhat).map(|(k, y)| (d.t[k], d.f[k] - y)).collect();
            owned.push((v.variant.clone(), [thin(process, 3000), thin(model, 3000), thin(error, 3000)]));
        }
        let titles: Vec<String> =
            owned.iter().map(|(n, _)| format!("{n} — {} segment, t = {:.1}–{:.1} s", tag.replace('_', " "), d.t[s], d.t[e - 1])).collect();
        let pans: Vec<(&str, &str, &str, Vec<Series>)> = owned
            .iter()
            .zip(&titles)
            .map(|((_, sers), title)| {
                let series = ["process", "model", "error"]
                    .iter()
                    .zip(sers)
                    .map(|(n, p)| Series { name: n.to_string(), points: p, dots: false })
                    .collect();
                (title.as_str(), "time [s]", "damper force [N]", series)
            })
            .collect();
        let stem = plot.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "study".into());
        let file = plot.with_file_name(format!("{stem}_{tag}.png"));
        panels(&file, 900, &pans)?;
        traces.push(Trace { segment: tag, t_start: d.t[s], t_end: d.t[e - 1], plot: file });
    }
    let q = &d.quality;
    write_json(json, &StudyJson { outcome: o, plot, traces: &traces, data_quality: &q.flags, data_quality_excluded: q.excluded })?;
    Ok(traces)
}
