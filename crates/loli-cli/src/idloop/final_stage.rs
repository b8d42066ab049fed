//! The final stage: once the inputs are settled, the differentiation window and the number of
//! local models are chosen again, and the result is an alternative to the model after the
//! last effect (`models` local models, the selection window), kept only when it passes the
//! same blocked-CV paired test an effect passes.
//!
//! - The window: the F(v, a) scan chose it for a static map, where smoothing trades noise
//!   against bias in v and a alone; memory inputs (lags, Dahl terms) filter for themselves and
//!   may want less of it. The windows of the same grid up to twice the selection window are
//!   cross-validated with the final inputs at `models` local models.
//! - The size: at that window, blocked K-fold CV over the whole training part, each fold's
//!   tree grown to the largest count and scored on its held-out fold at every count; the
//!   count is the smallest whose pooled CV error is within one standard error (over the folds)
//!   of the best (Breiman's one-standard-error rule).

use super::outcome::{FinalStage, ModelSummary};
use super::stats::{fold, fold_range, paired_p, sample_variance, variance, Cv};
use super::{cross_validate, loop_data, LoopData, LoopError, LoopOptions};
use crate::pipeline::{train, Prepared, Trained};
use loli_model::features::Feature;
use lolimot::{predict, Dataset, LolimotParams};
use rayon::prelude::*;
use serde::Serialize;

/// How many local models the alternative gets (see the module's doc).
#[derive(Debug, Clone, Serialize)]
pub struct ModelSize {
    pub chosen: usize,
    pub max: usize,
    /// the count with the lowest pooled CV error
    pub best: usize,
    pub nrmse_best: f64,
    /// the best error plus one standard error, in NRMSE
    pub nrmse_threshold: f64,
    /// each fold's mean squared error at the best count, the standard error's evidence [N²]
    pub fold_mse_best: Vec<f64>,
    /// the variance of the force over the training part [N²], the NRMSE's denominator
    pub force_variance: f64,
    /// (local models, pooled CV NRMSE), every count
    pub scan: Vec<(usize, f64)>,
}

/// The window scan for the final inputs.
#[derive(Debug, Clone, Serialize)]
pub struct FinalWindow {
    /// the window the inputs were selected with (the F(v, a) scan's)
    pub selection_ms: f64,
    pub window_ms: f64,
    /// (window ms, CV NRMSE with the final inputs at `models` local models)
    pub scan: Vec<(f64, f64)>,
}

/// What the final stage decided: its row, the final model, and the records that model was
/// fitted on when another window won.
pub(crate) struct Decision {
    pub row: FinalStage,
    pub size: Option<ModelSize>,
    pub window: Option<FinalWindow>,
    pub trained: Trained,
    pub records: Option<(Prepared, Option<Prepared>)>,
}

/// The records at another window: `prepare(ms)`.
pub type Prepare<'p, E> = &'p mut dyn FnMut(f64) -> Result<(Prepared, Option<Prepared>), E>;

#[allow(clippy::too_many_arguments)]
pub(crate) fn run<E: From<LoopError>>(
    d: &LoopData,
    opts: &LoopOptions,
    features: &[Feature],
    last: &Trained,
    cv_last: &Cv,
    has_effects: bool,
    window: Option<(f64, Prepare<E>)>,
) -> Result<Decision, E> {
    let selection_ms = window.as_ref().map(|w| w.0);
    // the window: only memory inputs give a reason to choose it again
    let mut best: Option<(f64, Prepared, Option<Prepared>, Cv)> = None;
    let mut fw = None;
    if let (true, Some((sel, prepare))) = (has_effects, window) {
        let mut windows: Vec<f64> = crate::window::GRID_MS.iter().copied().filter(|&w| w <= 2.0 * sel).collect();
        if !windows.iter().any(|&w| (w - sel).abs() < 1e-9) {
            windows.push(sel);
        }
        windows.sort_by(f64::total_cmp);
        let mut scan = Vec::new();
        let mut best_cv = cv_last.nrmse();
        for ms in windows {
            if (ms - sel).abs() < 1e-9 {
                scan.push((ms, cv_last.nrmse()));
                continue;
            }
            let (p, v) = prepare(ms)?;
            let dw = loop_data(&p, v.as_ref(), opts);
            let cv = cross_validate(&dw, features, opts)?;
            let e = cv.nrmse();
            scan.push((ms, e));
            if e < best_cv {
                best_cv = e;
                best = Some((ms, p, v, cv));
            }
        }
        let window_ms = best.as_ref().map_or(sel, |b| b.0);
        fw = Some(FinalWindow { selection_ms: sel, window_ms, scan });
    }
    let window_ms = best.as_ref().map(|b| b.0).or(selection_ms);
    let dw = best.as_ref().map(|(_, p, v, _)| loop_data(p, v.as_ref(), opts));
    let dw_ref = dw.as_ref().unwrap_or(d);
    // the size, at that window
    let (size, cv_alt) = match opts.final_models_max {
        Some(max) if max > opts.models => {
            let (s, cv) = choose_size(dw_ref, features, max, opts.folds)?;
            (Some(s), Some(cv))
        }
        _ => (None, best.as_ref().map(|b| b.3.clone())),
    };
    let models = size.as_ref().map_or(opts.models, |s| s.chosen);
    let test_before = last.nrmse_validation.unwrap_or(f64::NAN);
    let alternative = format!("{}{models} local models", window_ms.map_or(String::new(), |w| format!("window {w} ms, ")));
    let nothing_new = models == opts.models && best.is_none();
    let (p_value, folds_improved, cv_after) = match (&cv_alt, nothing_new) {
        (Some(alt), false) => {
            let (fb, fa) = (cv_last.fold_nrmse(), alt.fold_nrmse());
            let improved = fb.iter().zip(&fa).filter(|(b, a)| a < b).count();
            (paired_p(cv_last, alt).0, format!("{improved}/{}", fb.len()), alt.nrmse())
        }
        _ => (1.0, format!("0/{}", cv_last.folds), cv_last.nrmse()),
    };
    let gain = (cv_last.nrmse() - cv_after) / cv_last.nrmse();
    let accepted = !nothing_new && p_value < opts.alpha && gain >= opts.min_gain;
    let (trained, records) = if accepted {
        let params = LolimotParams::new().max_models(models).check().map_err(LoopError::from)?;
        let t = train(&dw_ref.split(features), features, &params, |_| {}).map_err(LoopError::from)?;
        (t, best.map(|(_, p, v, _)| (p, v)))
    } else {
        (last.clone(), None)
    };
    let test_after = ModelSummary::of(&trained).nrmse_test;
    let row = FinalStage {
        alternative,
        accepted,
        p_value,
        folds_improved,
        nrmse_cv_before: cv_last.nrmse(),
        nrmse_cv_after: cv_after,
        nrmse_test_before: test_before,
        nrmse_test_after: test_after,
        window_ms: if accepted { window_ms.unwrap_or(f64::NAN) } else { selection_ms.unwrap_or(f64::NAN) },
        models: trained.fitted.model().n_models(),
    };
    Ok(Decision { row, size, window: fw, trained, records })
}

/// The size by blocked K-fold CV and the one-standard-error rule (see the module's doc);
/// returns it and the out-of-fold predictions at the chosen count.
fn choose_size(d: &LoopData, features: &[Feature], max: usize, folds: usize) -> Result<(ModelSize, Cv), LoopError> {
    let sp = d.split(features);
    let (x, y) = (&sp.train_x, &sp.train_y);
    let n = y.len();
    let k = folds.max(2);
    let names: Vec<String> = features.iter().map(|f| f.to_string()).collect();
    let params = LolimotParams::new().max_models(max).check()?;
    // per fold: the fitted tree, and its squared error on the fold at every count
    let fits: Vec<(lolimot::Fitted, Vec<f64>)> = (0..k)
        .into_par_iter()
        .map(|i| {
            let f = fold(x, y, k, i);
            let refs: Vec<&[f64]> = f.train_x.iter().map(|c| c.as_slice()).collect();
            let vx: Vec<&[f64]> = x.iter().map(|c| &c[f.range.clone()]).collect();
            let vy = &y[f.range.clone()];
            let fit = params.fit(&Dataset::new(names.clone(), refs, &f.train_y), Some(&Dataset::new(names.clone(), vx, vy)))?;
            let var = variance(vy) * vy.len() as f64;
            let sse = fit.history().iter().map(|h| h.nrmse_validation.unwrap_or(f64::INFINITY).powi(2) * var).collect();
            Ok((fit, sse))
        })
        .collect::<Result<_, LoopError>>()?;
    let counts: Vec<usize> = fits[0].0.history().iter().map(|h| h.models).collect();
    let var = variance(y);
    // counts every fold reached (a fold's growth may end early)
    let scan: Vec<(usize, f64)> = counts
        .iter()
        .enumerate()
        .filter(|(i, _)| fits.iter().all(|(f, _)| f.history().get(*i).is_some_and(|h| h.models == counts[*i])))
        .map(|(i, &m)| (m, (fits.iter().map(|(_, s)| s[i]).sum::<f64>() / n as f64 / var).sqrt()))
        .collect();
    let (ib, &(best, nrmse_best)) = scan.iter().enumerate().min_by(|a, b| a.1 .1.total_cmp(&b.1 .1)).expect("one count at least");
    let fold_mse_best: Vec<f64> = fits.iter().enumerate().map(|(i, (_, s))| s[ib] / fold_range(n, k, i).len() as f64).collect();
    let se = (sample_variance(&fold_mse_best) / k as f64).sqrt();
    let nrmse_threshold = ((nrmse_best.powi(2) * var + se) / var).sqrt();
    let chosen = scan.iter().find(|(_, e)| *e <= nrmse_threshold).map_or(best, |s| s.0);
    let yhat: Vec<f64> = fits
        .iter()
        .enumerate()
        .flat_map(|(i, (f, _))| {
            let m = f.model_at(chosen).expect("every fold grew to the chosen count");
            let vx: Vec<&[f64]> = x.iter().map(|c| &c[fold_range(n, k, i)]).collect();
            predict(&m, &vx)
        })
        .collect();
    Ok((
        ModelSize { chosen, max, best, nrmse_best, nrmse_threshold, fold_mse_best, force_variance: var, scan },
        Cv { rows: d.train_rows(), y: y.clone(), yhat, folds: k },
    ))
}
