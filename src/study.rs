//! The seed's input-variant study: overall error against the number of splits for F(v),
//! F(l,v), F(v,a), F(l,v,a) (its Fig. 5), and process/model/error traces for a low-frequency and
//! a high-frequency segment (its Figs. 2–4).

use crate::features::{Base, Feature};
use crate::lolimot::{predict, LolimotParams};
use crate::pipeline::{train, Prepared, Split};
use crate::plot::{panels, thin, Series};
use anyhow::Result;
use std::path::PathBuf;

pub struct StudyOptions {
    pub data: Prepared,
    pub validate: Option<Prepared>,
    pub max_models: usize,
    pub json: PathBuf,
    pub plot: PathBuf,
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
                let s = if x > band { 1.0 } else if x < -band { -1.0 } else { state };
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

pub fn run(o: &StudyOptions) -> Result<()> {
    let params = LolimotParams::new().max_models(o.max_models).check()?;
    let mut results = Vec::new();
    let mut curves = Vec::new();
    let mut models = Vec::new();
    for bases in VARIANTS {
        let features: Vec<Feature> = bases.iter().cloned().map(Feature::raw).collect();
        let split = match &o.validate {
            Some(v) => Split::two(&o.data, v, &features),
            None => Split { train_x: o.data.columns(&features), train_y: o.data.f.clone(), val_x: vec![vec![]; features.len()], val_y: vec![] },
        };
        let t = train(&split, &features, &params, |_| {})?;
        let hist: Vec<serde_json::Value> = t
            .fitted
            .history()
            .iter()
            .map(|h| serde_json::json!({"models": h.models, "splits": h.models - 1, "nrmse_train": h.nrmse_train, "nrmse_validation": h.nrmse_validation}))
            .collect();
        let name = label(bases);
        println!(
            "{name:<10} {} models: NRMSE train {:.4}, validation {}",
            t.fitted.model().n_models(),
            t.nrmse_train,
            t.nrmse_validation.map_or("-".into(), |v| format!("{v:.4}"))
        );
        let key = if o.validate.is_some() { |h: &crate::lolimot::HistoryEntry| h.nrmse_validation.unwrap() } else { |h: &crate::lolimot::HistoryEntry| h.nrmse_train };
        curves.push((name.clone(), t.fitted.history().iter().map(|h| ((h.models - 1) as f64, key(h))).collect::<Vec<_>>()));
        results.push(serde_json::json!({
            "variant": name,
            "inputs": features.iter().map(|f| f.to_string()).collect::<Vec<_>>(),
            "nrmse_train": t.nrmse_train,
            "nrmse_validation": t.nrmse_validation,
            "history": hist,
        }));
        models.push((name, features, t.fitted.into_model()));
    }
    let which = if o.validate.is_some() { "validation" } else { "training" };
    let series: Vec<Series> = curves.iter().map(|(n, p)| Series { name: n.clone(), points: p, dots: false }).collect();
    panels(&o.plot, 900, &[(&format!("Overall error against splits ({which} data)"), "splits", "NRMSE", series)]).map_err(anyhow::Error::msg)?;

    // Time traces of F(v) and F(v,a) on the training record: a slow and a fast segment.
    let d = &o.data;
    let fs = d.fs;
    let mut trace_files = Vec::new();
    for (tag, low, secs) in [("low_frequency", true, 2.0), ("high_frequency", false, 0.3)] {
        let len = (secs * fs) as usize;
        let s = pick_window(&d.v, len, low);
        let e = (s + len).min(d.len());
        let mut pans = Vec::new();
        let mut owned: Vec<(String, Vec<Vec<(f64, f64)>>)> = Vec::new();
        for (name, features, model) in models.iter().filter(|(n, _, _)| n == "F(v)" || n == "F(v,a)") {
            let cols = d.columns(features);
            let x: Vec<&[f64]> = cols.iter().map(|c| &c[s..e]).collect();
            let yhat = predict(model, &x);
            let proc_: Vec<(f64, f64)> = (s..e).map(|k| (d.t[k], d.f[k])).collect();
            let modl: Vec<(f64, f64)> = (s..e).zip(&yhat).map(|(k, y)| (d.t[k], *y)).collect();
            let err: Vec<(f64, f64)> = (s..e).zip(&yhat).map(|(k, y)| (d.t[k], d.f[k] - y)).collect();
            owned.push((name.clone(), vec![thin(proc_, 3000), thin(modl, 3000), thin(err, 3000)]));
        }
        for (name, sers) in &owned {
            pans.push((
                name.as_str(),
                "time [s]",
                "damper force [N]",
                vec![
                    Series { name: "process".into(), points: &sers[0], dots: false },
                    Series { name: "model".into(), points: &sers[1], dots: false },
                    Series { name: "error".into(), points: &sers[2], dots: false },
                ],
            ));
        }
        let file = o.plot.with_file_name(format!(
            "{}_{tag}.png",
            o.plot.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "study".into())
        ));
        let titles: Vec<String> = pans.iter().map(|p| format!("{} — {} segment, t = {:.1}–{:.1} s", p.0, tag.replace('_', " "), d.t[s], d.t[e - 1])).collect();
        let pans: Vec<(&str, &str, &str, Vec<Series>)> = pans.into_iter().zip(&titles).map(|(p, t)| (t.as_str(), p.1, p.2, p.3)).collect();
        panels(&file, 900, &pans).map_err(anyhow::Error::msg)?;
        trace_files.push(serde_json::json!({"segment": tag, "t_start": d.t[s], "t_end": d.t[e - 1], "plot": file}));
    }
    let json = serde_json::json!({
        "data": d.source,
        "validation": o.validate.as_ref().map(|v| v.source.clone()),
        "max_models": o.max_models,
        "variants": results,
        "plot": o.plot,
        "traces": trace_files,
    });
    crate::io::write_atomic(&o.json, serde_json::to_string_pretty(&json)?.as_bytes())?;
    println!("wrote {}, {}", o.json.display(), o.plot.display());
    Ok(())
}
