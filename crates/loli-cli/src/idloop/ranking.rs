//! Ranking: every candidate refitted with the current inputs on a fixed subsample of the
//! training part and scored on its held-out block at the end (not by linear correlation: an
//! effect that scales the force has almost no linear correlation with the residual). A
//! candidate close to a linear function of the current inputs (R² ≥ `duplicate_r2`) is an
//! echo, not an effect, and is left out.

use super::candidates::Grids;
use super::outcome::Candidate;
use super::stats::r_squared;
use super::{LoopData, LoopOptions};
use loli_model::features::{Feature, Transform};
use lolimot::{nrmse, predict, Dataset, LolimotParams};
use rayon::prelude::*;

pub(crate) struct Screen<'a> {
    opts: &'a LoopOptions,
    data: &'a LoopData<'a>,
    current: Vec<Feature>,
    /// current feature columns: (train subsample, held-out block)
    cur_train: Vec<Vec<f64>>,
    cur_val: Vec<Vec<f64>>,
    y_train: Vec<f64>,
    y_val: Vec<f64>,
    /// the current model's NRMSE on the held-out block, fitted as the candidates are
    before: f64,
}

impl<'a> Screen<'a> {
    pub fn new(opts: &'a LoopOptions, data: &'a LoopData<'a>, current: &[Feature]) -> Self {
        let sp = data.split(current);
        let sub = |c: &[f64]| data.screen.iter().map(|&i| c[i]).collect::<Vec<f64>>();
        let cut = data.cut;
        let mut s = Screen {
            opts,
            data,
            current: current.to_vec(),
            cur_train: sp.train_x.iter().map(|c| sub(c)).collect(),
            cur_val: sp.train_x.iter().map(|c| c[cut..].to_vec()).collect(),
            y_train: sub(&sp.train_y),
            y_val: sp.train_y[cut..].to_vec(),
            before: f64::NAN,
        };
        s.before = s.fit_score(None).unwrap_or(f64::NAN);
        s
    }

    /// The held-out NRMSE of the current inputs plus `extra` (train subsample, held-out block).
    fn fit_score(&self, extra: Option<(&Feature, &[f64], &[f64])>) -> Result<f64, lolimot::LolimotError> {
        let mut tx: Vec<&[f64]> = self.cur_train.iter().map(|c| c.as_slice()).collect();
        let mut vx: Vec<&[f64]> = self.cur_val.iter().map(|c| c.as_slice()).collect();
        let mut names: Vec<String> = self.current.iter().map(|f| f.to_string()).collect();
        if let Some((f, t, v)) = extra {
            tx.push(t);
            vx.push(v);
            names.push(f.to_string());
        }
        let params = LolimotParams::new().max_models(self.opts.models).check()?;
        let fit = params.fit(&Dataset::new(names, tx, &self.y_train), None)?;
        Ok(nrmse(&self.y_val, &predict(fit.model(), &vx)))
    }

    /// The candidate's score: the held-out NRMSE with it added, or why it is left out.
    pub fn score(&self, cand: &Feature) -> Candidate {
        let col = self.data.split(std::slice::from_ref(cand)).train_x.swap_remove(0);
        let ct: Vec<f64> = self.data.screen.iter().map(|&i| col[i]).collect();
        let out = |nrmse_validation: f64, excluded: Option<String>| Candidate {
            feature: cand.clone(),
            nrmse_validation,
            gain: (self.before - nrmse_validation) / self.before,
            excluded,
        };
        let xs: Vec<&[f64]> = self.cur_train.iter().map(|c| c.as_slice()).collect();
        let r2 = r_squared(&xs, &ct);
        if r2 >= self.opts.duplicate_r2 {
            return out(self.before, Some(format!("echoes the current inputs (R² = {r2:.3})")));
        }
        let (lo, hi) = ct.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        if !(hi > lo) {
            return out(self.before, Some("constant over the training data".into()));
        }
        match self.fit_score(Some((cand, &ct, &col[self.data.cut..]))) {
            Ok(e) => out(e, None),
            Err(err) => out(self.before, Some(err.to_string())),
        }
    }

    /// Every candidate scored, best first, then the excluded ones.
    pub fn rank(&self, cands: &[Feature]) -> Vec<Candidate> {
        let mut scored: Vec<Candidate> = cands.par_iter().map(|c| self.score(c)).collect();
        scored.sort_by(|a, b| (a.excluded.is_some(), a.nrmse_validation).partial_cmp(&(b.excluded.is_some(), b.nrmse_validation)).unwrap());
        scored
    }

    /// Golden-section refinement of a dynamic candidate's time (or travel) constant, in log τ,
    /// between its neighbours on the grid it came from. The result is the feature its name
    /// gives (see [`Feature::as_named`]): what the loop cross-validates and writes is what the
    /// parameter file holds.
    pub fn refine(&self, best: &Candidate, g: &Grids) -> Candidate {
        let mut out = self.refine_exact(best, g);
        out.feature = out.feature.as_named();
        out
    }

    fn refine_exact(&self, best: &Candidate, g: &Grids) -> Candidate {
        let f = &best.feature.as_named();
        let (tau, make, grid): (f64, fn(f64) -> Transform, &[f64]) = match f.transform {
            Transform::Lowpass(t) => (t, Transform::Lowpass, &g.taus),
            Transform::Delay(t) => (t, Transform::Delay, &g.taus),
            Transform::Dahl(x) => (x, Transform::Dahl, &g.travels),
            Transform::Leak(t) => (t, Transform::Leak, &g.cooling),
            Transform::Raw => return best.clone(),
        };
        let i = grid.iter().position(|&t| (t - tau).abs() <= 1e-9 * t).unwrap_or(0);
        let lo = if i > 0 { grid[i - 1] } else { tau / 2.0 };
        let hi = if i + 1 < grid.len() { grid[i + 1] } else { tau * 2.0 };
        let (mut a, mut b) = (lo.ln(), hi.ln());
        let gr = 0.618_033_988_75;
        let eval = |lt: f64| self.score(&Feature { base: f.base.clone(), transform: make(lt.exp()) });
        let mut c = b - gr * (b - a);
        let mut d = a + gr * (b - a);
        let (mut fc, mut fd) = rayon::join(|| eval(c), || eval(d));
        let mut out = best.clone();
        for _ in 0..4 {
            if fc.nrmse_validation < fd.nrmse_validation {
                b = d;
                d = c;
                fd = fc;
                c = b - gr * (b - a);
                fc = eval(c);
            } else {
                a = c;
                c = d;
                fc = fd;
                d = a + gr * (b - a);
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
}
