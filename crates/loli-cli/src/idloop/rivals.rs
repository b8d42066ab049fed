//! Rival hypotheses: physics that fits the same residual in different ways, each scored by
//! cross-validation, the better one taken and the other reported as its competitor.
//! - friction (a force step at reversal) against compliance (the force lagging the kinematics);
//! - thermal fade (the dissipated heat) against a drift in time;
//! - a gas spring (smooth in l) against an end stop (threshold-like in l).

use super::candidates::{heat_candidates, kind_of};
use super::outcome::{Candidate, Competitor, Kind};
use super::ranking::Screen;
use super::stats::{mean, paired_p, r_squared, Cv};
use super::{Current, LoopError};
use crate::pipeline::Trained;
use loli_model::features::{Base, Feature, Transform};

/// A candidate under test: its ranking entry and its out-of-fold predictions.
pub(crate) struct Hypothesis {
    pub top: Candidate,
    pub cv: Cv,
}

impl Hypothesis {
    pub fn feature(&self) -> &Feature {
        &self.top.feature
    }
}

fn competitor(kind: Kind, f: &Feature, cv: f64, winner: f64) -> Competitor {
    Competitor { kind, signal: f.to_string(), nrmse_cv: cv, lost_by: (cv - winner) / winner }
}

/// Friction and compliance explain a force that lags at reversals alike: the best-ranked
/// candidate of the other family is refined and cross-validated too, and the better one kept.
pub(crate) fn friction_or_compliance(
    cur: &Current,
    screen: &Screen,
    scored: &[Candidate],
    h: &mut Hypothesis,
) -> Result<Option<Competitor>, LoopError> {
    let rival_kind = match kind_of(h.feature()) {
        Kind::Friction => Kind::Compliance,
        Kind::Compliance => Kind::Friction,
        _ => return Ok(None),
    };
    let Some(r) = scored.iter().find(|c| c.excluded.is_none() && kind_of(&c.feature) == rival_kind) else {
        return Ok(None);
    };
    let r = screen.refine(r, cur.grids);
    let cv_r = cur.cv_with(&r.feature)?;
    let (e, er) = (h.cv.nrmse(), cv_r.nrmse());
    Ok(Some(if er < e {
        let lost = competitor(kind_of(h.feature()), h.feature(), e, er);
        *h = Hypothesis { top: r, cv: cv_r };
        lost
    } else {
        competitor(kind_of(&r.feature), &r.feature, er, e)
    }))
}

/// Thermal fade against a drift in time: under a steady excitation the dissipated energy grows
/// in step with time, and the two fit alike. Both sides are cross-validated (time, and the best
/// heat signal: raw energy or the heat held against cooling, over the cooling grid); the better
/// one is taken when it is significantly better, otherwise the residual's shape decides: oil
/// heating changes the viscosity and so scales the force, a drifting sensor adds an offset.
/// Returns the loser and the note for the description.
pub(crate) fn thermal_or_drift(cur: &Current, h: &mut Hypothesis) -> Result<Option<(Competitor, String)>, LoopError> {
    let cand = h.feature().clone();
    if !matches!(cand.base, Base::Time | Base::Energy) {
        return Ok(None);
    }
    let mut heat: Vec<(Feature, Cv)> = Vec::new();
    if cand.base == Base::Energy {
        heat.push((cand.clone(), h.cv.clone()));
    }
    for f in std::iter::once(Feature::raw(Base::Energy)).chain(heat_candidates(cur.grids)) {
        if f != cand && !cur.features.contains(&f) {
            let cv = cur.cv_with(&f)?;
            heat.push((f, cv));
        }
    }
    let time = Feature::raw(Base::Time);
    let cv_time = if cand.base == Base::Time {
        Some(h.cv.clone())
    } else if cur.features.contains(&time) {
        None
    } else {
        Some(cur.cv_with(&time)?)
    };
    heat.sort_by(|a, b| a.1.nrmse().total_cmp(&b.1.nrmse()));
    let (Some((hf, cv_heat)), Some(cv_time)) = (heat.into_iter().next(), cv_time) else {
        return Ok(None);
    };
    let alpha = cur.opts.alpha;
    let p_heat_better = paired_p(&cv_time, &cv_heat).0;
    let p_time_better = paired_p(&cv_heat, &cv_time).0;
    let (r2_scale, r2_offset) = slow_shape(cur, &time);
    let thermal = if p_heat_better < alpha {
        true
    } else if p_time_better < alpha {
        false
    } else {
        r2_scale > r2_offset
    };
    let note = if p_heat_better.min(p_time_better) < alpha {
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
    };
    let (win, lose) = if thermal { ((hf, cv_heat), (time, cv_time)) } else { ((time, cv_time), (hf, cv_heat)) };
    let lost = competitor(kind_of(&lose.0), &lose.0, lose.1.nrmse(), win.1.nrmse());
    if win.0 != cand {
        h.top.feature = win.0.as_named();
        h.cv = win.1;
    }
    Ok(Some((lost, note)))
}

/// How a slow signal acts on the current model's out-of-fold residual r: R² of r on
/// [F̂, s·F̂] (the force scales with s) and on [F̂, s] (an offset in s), s centred so that
/// its product with F̂ is not F̂ again.
fn slow_shape(cur: &Current, slow: &Feature) -> (f64, f64) {
    let s = cur.d.split(std::slice::from_ref(slow)).train_x.swap_remove(0);
    let m = mean(&s);
    let sc: Vec<f64> = s.iter().map(|x| x - m).collect();
    let r = cur.cv.residual();
    let sf: Vec<f64> = sc.iter().zip(&cur.cv.yhat).map(|(a, f)| a * f).collect();
    (r_squared(&[&cur.cv.yhat, &sf], &r), r_squared(&[&cur.cv.yhat, &sc], &r))
}

/// Friction is a force step at reversal: the step itself (the raw sign or travel) must help
/// significantly. When only a lagged version helps, the force lags the reversal — relaxation,
/// a compliance — and the effect is named so: returns the note and the raw step as competitor.
pub(crate) fn friction_or_lag(cur: &Current, h: &Hypothesis, tried: usize) -> Result<Option<(String, Competitor)>, LoopError> {
    let cand = h.feature();
    if kind_of(cand) != Kind::Friction || cand.transform == Transform::Raw {
        return Ok(None);
    }
    let raw = Feature::raw(cand.base.clone());
    let cv_raw = cur.cv_with(&raw)?;
    let p_raw = (paired_p(&cur.cv, &cv_raw).0 * tried.max(1) as f64).min(1.0);
    let g_raw = (cur.cv.nrmse() - cv_raw.nrmse()) / cur.cv.nrmse();
    if p_raw < cur.opts.alpha && g_raw >= cur.opts.min_gain {
        return Ok(None);
    }
    let lag = match cand.transform {
        Transform::Lowpass(t) | Transform::Delay(t) => format!("time constant {:.2} ms", t * 1e3),
        Transform::Dahl(x) => format!("travel constant {:.3} mm", x * 1e3),
        Transform::Raw | Transform::Leak(_) => String::new(),
    };
    let note = format!(
        "the force lags the velocity reversal rather than stepping at it: the step `{raw}` alone improves the cross-validated NRMSE by {:.1} % (corrected p = {p_raw:.2}), not significantly; so a relaxation (series compliance) with {lag}, not friction",
        g_raw * 100.0,
    );
    Ok(Some((note, competitor(Kind::Friction, &raw, cv_raw.nrmse(), h.cv.nrmse()))))
}

/// Gas spring or end stop: the partial dependence of the fitted force on the length `l`
/// (input `j`), over the training rows. A gas spring is smooth in l; an end stop is flat over
/// the middle of the stroke and steep at its ends. Returns the ratio of the mean slope over
/// the outer tenths of the length's range to the slope over its middle half, and the name.
pub(crate) fn position_shape(t: &Trained, cur: &Current, j: usize) -> (f64, &'static str) {
    let sp = cur.d.split(&t.features);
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
