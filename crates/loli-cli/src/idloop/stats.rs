//! The statistics the loop decides by: blocked K-fold cross-validation (also the window
//! choice's), the paired block test, and the moments they share.

use super::LoopError;
use lolimot::{nrmse, predict, Dataset, ValidLolimotParams};
use rayon::prelude::*;

pub(crate) fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Population variance (over n); 0 for no values.
pub(crate) fn variance(x: &[f64]) -> f64 {
    let m = mean(x);
    x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len().max(1) as f64
}

/// Sample variance (over n − 1); 0 for fewer than two values.
pub(crate) fn sample_variance(x: &[f64]) -> f64 {
    if x.len() < 2 {
        return 0.0;
    }
    let m = mean(x);
    x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64
}

/// Out-of-fold predictions of a model: contiguous folds (neighbouring samples are not
/// independent), each predicted by a fit on the others.
#[derive(Debug, Clone)]
pub(crate) struct Cv {
    /// the record's sample index of each row
    pub rows: Vec<usize>,
    pub y: Vec<f64>,
    pub yhat: Vec<f64>,
    pub folds: usize,
}

impl Cv {
    pub fn nrmse(&self) -> f64 {
        nrmse(&self.y, &self.yhat)
    }
    pub fn fold_range(&self, k: usize) -> std::ops::Range<usize> {
        fold_range(self.y.len(), self.folds, k)
    }
    pub fn fold_nrmse(&self) -> Vec<f64> {
        (0..self.folds)
            .map(|k| {
                let r = self.fold_range(k);
                nrmse(&self.y[r.clone()], &self.yhat[r])
            })
            .collect()
    }
    pub fn residual(&self) -> Vec<f64> {
        self.y.iter().zip(&self.yhat).map(|(y, p)| y - p).collect()
    }
    /// The rows both hold (records prepared with other windows may keep other samples), in
    /// order: predictions of the same samples, as a paired test needs.
    fn aligned(a: &Cv, b: &Cv) -> (Cv, Cv) {
        let (mut ia, mut ib) = (Vec::new(), Vec::new());
        let (mut i, mut j) = (0, 0);
        while i < a.rows.len() && j < b.rows.len() {
            match a.rows[i].cmp(&b.rows[j]) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => {
                    ia.push(i);
                    ib.push(j);
                    i += 1;
                    j += 1;
                }
            }
        }
        let pick = |c: &Cv, idx: &[usize]| Cv {
            rows: idx.iter().map(|&k| c.rows[k]).collect(),
            y: idx.iter().map(|&k| c.y[k]).collect(),
            yhat: idx.iter().map(|&k| c.yhat[k]).collect(),
            folds: c.folds,
        };
        (pick(a, &ia), pick(b, &ib))
    }
}

pub(crate) fn fold_range(n: usize, folds: usize, k: usize) -> std::ops::Range<usize> {
    k * n / folds..(k + 1) * n / folds
}

/// The training rows without fold `k`, and fold `k` itself.
pub(crate) struct Fold {
    pub train_x: Vec<Vec<f64>>,
    pub train_y: Vec<f64>,
    pub range: std::ops::Range<usize>,
}

pub(crate) fn fold(x: &[Vec<f64>], y: &[f64], folds: usize, k: usize) -> Fold {
    let r = fold_range(y.len(), folds, k);
    let cut = |c: &[f64]| c[..r.start].iter().chain(&c[r.end..]).copied().collect::<Vec<f64>>();
    Fold { train_x: x.iter().map(|c| cut(c)).collect(), train_y: cut(y), range: r }
}

/// Blocked K-fold cross-validation of LOLIMOT with `params` on columns `x` and force `y`; the
/// folds fit in parallel (each fit is deterministic, so the result does not depend on threads).
pub(crate) fn blocked_cv(
    names: &[String],
    rows: &[usize],
    x: &[Vec<f64>],
    y: &[f64],
    folds: usize,
    params: &ValidLolimotParams,
) -> Result<Cv, LoopError> {
    let k = folds.max(2);
    let parts: Vec<Vec<f64>> = (0..k)
        .into_par_iter()
        .map(|i| {
            let f = fold(x, y, k, i);
            let refs: Vec<&[f64]> = f.train_x.iter().map(|c| c.as_slice()).collect();
            let fit = params.fit(&Dataset::new(names.to_vec(), refs, &f.train_y), None)?;
            let vx: Vec<&[f64]> = x.iter().map(|c| &c[f.range.clone()]).collect();
            Ok(predict(fit.model(), &vx))
        })
        .collect::<Result<_, LoopError>>()?;
    Ok(Cv { rows: rows.to_vec(), y: y.to_vec(), yhat: parts.concat(), folds: k })
}

/// Test blocks for the paired test: ten decorrelation times of the current residual (the
/// first lag where its autocorrelation falls below 1/e), at least 50 samples and at most a
/// twentieth of the data, so blocks are close to independent and there are enough of them.
pub(crate) fn block_length(cv: &Cv) -> usize {
    let r = cv.residual();
    let n = r.len();
    let tau = decorrelation(&r, n / 20).unwrap_or(n);
    (10 * tau).clamp(50, (n / 20).max(50))
}

/// The first lag below `max` where the autocorrelation of `r` falls below 1/e (None for a
/// constant `r`, or when it stays above up to `max`).
pub(crate) fn decorrelation(r: &[f64], max: usize) -> Option<usize> {
    let n = r.len();
    let m = mean(r);
    let var: f64 = r.iter().map(|x| (x - m).powi(2)).sum();
    if !(var > 0.0) {
        return None;
    }
    (1..max.min(n)).find(|&lag| (0..n - lag).map(|i| (r[i] - m) * (r[i + lag] - m)).sum::<f64>() / var < (-1.0f64).exp())
}

/// One-sided paired t-test that `after` predicts better than `before`, block by block (the
/// log ratio of the blocks' mean squared errors); p before correction, and the block count.
pub(crate) fn paired_p(before: &Cv, after: &Cv) -> (f64, usize) {
    if before.rows != after.rows {
        let (b, a) = Cv::aligned(before, after);
        return paired_p(&b, &a);
    }
    use statrs::distribution::{ContinuousCDF, StudentsT};
    let len = block_length(before);
    let n = before.y.len();
    let mse = |cv: &Cv, lo: usize, hi: usize| (lo..hi).map(|i| (cv.y[i] - cv.yhat[i]).powi(2)).sum::<f64>() / (hi - lo) as f64;
    let d: Vec<f64> = (0..n / len)
        .map(|b| {
            let (lo, hi) = (b * len, if (b + 2) * len > n { n } else { (b + 1) * len });
            (mse(before, lo, hi).max(1e-300) / mse(after, lo, hi).max(1e-300)).ln()
        })
        .collect();
    let k = d.len() as f64;
    if k < 3.0 {
        return (1.0, d.len());
    }
    let mu = mean(&d);
    let sd = sample_variance(&d).sqrt();
    if !(sd > 0.0) {
        return (if mu > 0.0 { 0.0 } else { 1.0 }, d.len());
    }
    let p = match StudentsT::new(0.0, 1.0, k - 1.0) {
        Ok(t) => 1.0 - t.cdf(mu / (sd / k.sqrt())),
        Err(_) => 1.0,
    };
    (p, d.len())
}

/// R² of the least-squares fit of `y` by [1, xs…].
pub(crate) fn r_squared(xs: &[&[f64]], y: &[f64]) -> f64 {
    let p = xs.len() + 1;
    let n = y.len();
    let mut g = nalgebra::DMatrix::<f64>::zeros(p, p);
    let mut r = nalgebra::DVector::<f64>::zeros(p);
    let mut row = vec![0.0; p];
    for k in 0..n {
        row[0] = 1.0;
        for (j, x) in xs.iter().enumerate() {
            row[j + 1] = x[k];
        }
        for a in 0..p {
            r[a] += row[a] * y[k];
            for b in 0..p {
                g[(a, b)] += row[a] * row[b];
            }
        }
    }
    for j in 0..p {
        g[(j, j)] += 1e-12 * (1.0 + g[(j, j)]);
    }
    let Some(w) = g.cholesky().map(|c| c.solve(&r)) else {
        return 0.0;
    };
    let m = mean(y);
    let (mut sse, mut sst) = (0.0, 0.0);
    for k in 0..n {
        let mut yh = w[0];
        for (j, x) in xs.iter().enumerate() {
            yh += w[j + 1] * x[k];
        }
        sse += (y[k] - yh).powi(2);
        sst += (y[k] - m).powi(2);
    }
    if sst <= 0.0 {
        1.0
    } else {
        1.0 - sse / sst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paired_test_sees_a_real_improvement_and_not_a_null_one() {
        // noise-free truth y, two predictions: one with half the error of the other
        let n = 4000;
        let y: Vec<f64> = (0..n).map(|i| (i as f64 * 0.01).sin()).collect();
        let e: Vec<f64> = (0..n).map(|i| ((i * 7919 % 101) as f64 - 50.0) / 500.0).collect();
        let rows: Vec<usize> = (0..n).collect();
        let before = Cv { rows: rows.clone(), y: y.clone(), yhat: y.iter().zip(&e).map(|(a, b)| a + b).collect(), folds: 5 };
        let after = Cv { rows, y: y.clone(), yhat: y.iter().zip(&e).map(|(a, b)| a + 0.5 * b).collect(), folds: 5 };
        assert!(paired_p(&before, &after).0 < 1e-6);
        assert!(paired_p(&after, &before).0 > 0.99);
        // the same prediction is no improvement
        assert!(paired_p(&before, &before).0 >= 0.5);
        // rows the other lacks are left out of the pairing, not paired with other samples
        let mut shifted = after.clone();
        shifted.rows.remove(0);
        shifted.y.remove(0);
        shifted.yhat.remove(0);
        let (b, a) = Cv::aligned(&before, &shifted);
        assert_eq!(b.rows, a.rows);
        assert_eq!(b.y, a.y);
        assert!(paired_p(&before, &shifted).0 < 1e-6);
    }

    #[test]
    fn moments_are_the_textbook_ones() {
        let x = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(mean(&x), 2.5);
        assert!((sample_variance(&x) - 5.0 / 3.0).abs() < 1e-15);
        assert!((variance(&x) - 1.25).abs() < 1e-15);
        assert_eq!(sample_variance(&[1.0]), 0.0);
    }
}
