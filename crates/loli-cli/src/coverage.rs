//! Where the test part leaves the ground the training part covered. A fit can only learn what
//! its training part shows: an end stop the training stroke never reached, or a speed it never
//! ran, is extrapolated on the test part, and the test error gathers there. This names those
//! samples and their share of the error, so that a poor test figure is read as what it is.

use crate::pipeline::Split;
use loli_model::features::{Base, Feature};
use loli_model::model::LoliModel;
use lolimot::predict;
use serde::Serialize;
use std::fmt;

/// One signal's range on either part, and the test samples beyond the training one by more
/// than `margin`.
#[derive(Debug, Clone, Serialize)]
pub struct Range {
    pub signal: String,
    pub train: (f64, f64),
    pub test: (f64, f64),
    /// for a model input its finest local model's σ along it (closer to the training range,
    /// a sample is still inside that model's Gaussian); 0 for a signal the model does not take
    pub margin: f64,
    pub test_samples_outside: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Coverage {
    /// the model's inputs, then l, v and a where the model does not have them
    pub signals: Vec<Range>,
    pub test_samples: usize,
    /// test samples where any of `signals` is beyond its training range
    pub test_samples_outside: usize,
    /// their share of the test part's squared error
    pub error_share_outside: f64,
    /// the test NRMSE over the samples inside, with the whole test part's force variance (so
    /// that it adds up with the rest to the test NRMSE)
    pub nrmse_test_inside: f64,
    pub nrmse_test: f64,
}

impl Coverage {
    /// Over columns: `signals` (name, training column, test column, margin), the test force and
    /// the model's prediction of it. None without a test part.
    pub fn of(signals: &[(String, &[f64], &[f64], f64)], y: &[f64], yhat: &[f64]) -> Option<Coverage> {
        if y.is_empty() {
            return None;
        }
        let span = |c: &[f64]| c.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let mut outside = vec![false; y.len()];
        let ranges = signals
            .iter()
            .map(|&(ref name, tr, te, margin)| {
                let (lo, hi) = span(tr);
                let mut n = 0;
                for (k, v) in te.iter().enumerate() {
                    if *v < lo - margin || *v > hi + margin {
                        outside[k] = true;
                        n += 1;
                    }
                }
                Range { signal: name.clone(), train: (lo, hi), test: span(te), margin, test_samples_outside: n }
            })
            .collect();
        let var = crate::idloop::stats::variance(y);
        let (mut sse_in, mut sse_out) = (0.0, 0.0);
        for k in 0..y.len() {
            let e2 = (y[k] - yhat[k]).powi(2);
            if outside[k] {
                sse_out += e2;
            } else {
                sse_in += e2;
            }
        }
        let n = y.len() as f64;
        let total = sse_in + sse_out;
        Some(Coverage {
            signals: ranges,
            test_samples: y.len(),
            test_samples_outside: outside.iter().filter(|o| **o).count(),
            error_share_outside: if total > 0.0 { sse_out / total } else { 0.0 },
            nrmse_test_inside: (sse_in / n / var).sqrt(),
            nrmse_test: (total / n / var).sqrt(),
        })
    }

    /// The model's inputs, then l, v and a where it does not take them: the columns a split
    /// for [`Coverage::of_split`] holds.
    pub fn signals(inputs: &[Feature]) -> Vec<Feature> {
        let mut out = inputs.to_vec();
        for b in [Base::L, Base::V, Base::A] {
            let f = Feature::raw(b);
            if !out.contains(&f) {
                out.push(f);
            }
        }
        out
    }

    /// `model` on `sp`, whose columns are [`Coverage::signals`] of its inputs.
    pub fn of_split(model: &LoliModel, signals: &[Feature], sp: &Split) -> Option<Coverage> {
        if !sp.has_validation() {
            return None;
        }
        let m = model.n_inputs();
        let yhat = predict(model, &sp.val_x[..m].iter().map(|c| c.as_slice()).collect::<Vec<_>>());
        let finest = |j: usize| model.locals().iter().map(|l| l.sigma[j]).fold(f64::INFINITY, f64::min) * (model.hi()[j] - model.lo()[j]);
        let cols: Vec<(String, &[f64], &[f64], f64)> = signals
            .iter()
            .enumerate()
            .map(|(j, f)| (f.to_string(), sp.train_x[j].as_slice(), sp.val_x[j].as_slice(), if j < m { finest(j) } else { 0.0 }))
            .collect();
        Coverage::of(&cols, &sp.val_y, &yhat)
    }

    /// Whether the samples beyond the training ranges carry most of the test error.
    pub fn decides_the_test(&self) -> bool {
        self.error_share_outside > 0.5
    }

    /// The finding in one sentence, the held-out samples named `kind` ("test", "validation")
    /// and their part `part` ("the test part", "the validation record").
    pub fn describe(&self, kind: &str, part: &str) -> String {
        if self.test_samples_outside == 0 {
            return format!(
                "{part} stays within the training part's range of l, v and a, and of every input to within its finest local model's σ"
            );
        }
        let beyond: Vec<String> = self
            .signals
            .iter()
            .filter(|r| r.test_samples_outside > 0)
            .map(|r| {
                let by =
                    if r.margin > 0.0 { format!(" by more than its finest local model's σ, {:.3e}", r.margin) } else { String::new() };
                format!(
                    "{} {:.4e} … {:.4e} against {:.4e} … {:.4e} ({} samples{by})",
                    r.signal, r.test.0, r.test.1, r.train.0, r.train.1, r.test_samples_outside
                )
            })
            .collect();
        format!(
            "{} of {} {kind} samples ({:.1} %) lie beyond the training part's range — {} — and carry {:.0} % of {part}'s squared error: {kind} NRMSE {:.4}, {:.4} from the samples inside alone{}",
            self.test_samples_outside,
            self.test_samples,
            100.0 * self.test_samples_outside as f64 / self.test_samples as f64,
            beyond.join("; "),
            100.0 * self.error_share_outside,
            self.nrmse_test,
            self.nrmse_test_inside,
            if self.decides_the_test() {
                "; what the training part never showed, the fit cannot learn: record a training part that reaches them"
            } else {
                ""
            }
        )
    }
}

impl fmt::Display for Coverage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.describe("test", "the test part"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_beyond_the_training_range_are_counted_and_carry_their_error() {
        // training l in [-1, 1]; the test part's last 10 of 100 samples at 1.5 with an error of 10,
        // the others inside with an error of 1
        let tr: Vec<f64> = (0..200).map(|k| (k as f64 / 199.0) * 2.0 - 1.0).collect();
        let te: Vec<f64> = (0..100).map(|k| if k >= 90 { 1.5 } else { 0.0 }).collect();
        let v_tr = vec![0.0, 1.0];
        let v_te: Vec<f64> = (0..100).map(|k| if k == 5 { -0.5 } else { 0.5 }).collect();
        let y: Vec<f64> = (0..100).map(|k| k as f64).collect();
        let yhat: Vec<f64> = (0..100).map(|k| k as f64 + if k >= 90 { 10.0 } else { 1.0 }).collect();
        let c = Coverage::of(&[("l".into(), &tr, &te, 0.0), ("v".into(), &v_tr, &v_te, 0.0)], &y, &yhat).unwrap();
        assert_eq!(c.test_samples, 100);
        assert_eq!((c.signals[0].test_samples_outside, c.signals[1].test_samples_outside), (10, 1));
        assert_eq!(c.test_samples_outside, 11);
        assert_eq!(c.signals[0].train, (-1.0, 1.0));
        assert_eq!(c.signals[0].test, (0.0, 1.5));
        // squared error: 10·100 + 1 outside, 89 inside
        approx::assert_relative_eq!(c.error_share_outside, 1001.0 / 1090.0, max_relative = 1e-12);
        let var = crate::idloop::stats::variance(&y);
        approx::assert_relative_eq!(c.nrmse_test, (1090.0 / 100.0 / var).sqrt(), max_relative = 1e-12);
        approx::assert_relative_eq!(c.nrmse_test_inside, (89.0 / 100.0 / var).sqrt(), max_relative = 1e-12);
        assert!(c.decides_the_test());
        let s = c.to_string();
        assert!(s.contains("11 of 100 test samples (11.0 %)") && s.contains("l 0.0000e0 … 1.5000e0") && s.contains("92 %"), "{s}");
        // a test part inside the training ranges
        let inside = Coverage::of(&[("l".into(), &tr, &te[..90], 0.0)], &y[..90], &yhat[..90]).unwrap();
        assert_eq!((inside.test_samples_outside, inside.error_share_outside), (0, 0.0));
        assert!(!inside.decides_the_test() && inside.to_string().starts_with("the test part stays within"));
        assert!(
            c.describe("validation", "the validation record").contains("of 100 validation samples")
                && inside.describe("validation", "the validation record").starts_with("the validation record stays")
        );
        // a margin: l at 1.5 is within 0.5 of the training range, v at -0.5 is not
        let near = Coverage::of(&[("l".into(), &tr, &te, 0.5), ("v".into(), &v_tr, &v_te, 0.25)], &y, &yhat).unwrap();
        assert_eq!((near.signals[0].test_samples_outside, near.signals[1].test_samples_outside, near.test_samples_outside), (0, 1, 1));
        approx::assert_relative_eq!(near.error_share_outside, 1.0 / 1090.0, max_relative = 1e-12);
        assert!(near.to_string().contains("by more than its finest local model's σ, 2.500e-1"), "{near}");
        assert!(Coverage::of(&[], &[], &[]).is_none());
    }
}
