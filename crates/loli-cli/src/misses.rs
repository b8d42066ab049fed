//! What a model still misses on the test part: where its residual gathers (either stroke, the
//! reversals and the speeds, the ends of the stroke, the large accelerations, early or late in
//! the part) and how it stands against the force sensor's own noise. A residual spread as the
//! samples are, white and near that noise leaves little the record can show; one gathered at
//! the reversals, at the ends of the stroke or late in the record points at the physics the
//! model lacks (friction or a lag, an end stop or a gas spring, heating or drift). The bins are
//! the test part's own quantiles and the training part's stroke, so they suit any rig; they
//! describe, and decide nothing.

use crate::pipeline::Split;
use loli_model::features::{Base, Feature};
use loli_model::model::LoliModel;
use lolimot::predict;
use serde::Serialize;
use std::fmt;

/// One bin of the test samples and its share of the test part's squared error.
#[derive(Debug, Clone, Serialize)]
pub struct Region {
    /// the split it belongs to: "stroke", "speed", "position", "acceleration" or "time"
    pub group: &'static str,
    pub name: &'static str,
    pub samples: usize,
    pub sample_share: f64,
    pub error_share: f64,
    /// RMS of the residual over the region [N]
    pub rms: f64,
    /// error share over sample share: 1 where the error is spread as the samples are
    pub concentration: f64,
    /// what an error gathered there points at
    pub suggests: &'static str,
}

#[derive(Debug, Clone, Serialize)]
pub struct Misses {
    pub test_samples: usize,
    /// RMS of the test residual [N]
    pub residual_rms: f64,
    /// the force's sample-to-sample noise over the test part [N]: the robust spread of its
    /// second difference over √6 (from above where the force itself turns within a few samples)
    pub noise: f64,
    pub rms_over_noise: f64,
    /// the first lag [samples] where the residual's autocorrelation falls below 1/e (white
    /// noise: 1), and in ms
    pub decorrelation_samples: usize,
    pub decorrelation_ms: f64,
    pub regions: Vec<Region>,
    /// the index in `regions` of the largest concentration
    pub most: Option<usize>,
}

/// The value at quantile `p` of `x` (nearest rank, as the screen takes its percentiles).
fn quantile(x: &[f64], p: f64) -> f64 {
    let mut s = x.to_vec();
    s.sort_unstable_by(f64::total_cmp);
    crate::quality::percentile(&s, p)
}

impl Misses {
    /// Over the test part's columns: force `y`, prediction `yhat`, length `l`, velocity `v`,
    /// acceleration `a`, at `fs` Hz; the stroke whose ends count is the span of `l_train` (the
    /// training part's length). None without test samples.
    pub fn of(y: &[f64], yhat: &[f64], l: &[f64], v: &[f64], a: &[f64], l_train: &[f64], fs: f64) -> Option<Misses> {
        let n = y.len();
        if n < 3 || l_train.is_empty() {
            return None;
        }
        let e2: Vec<f64> = y.iter().zip(yhat).map(|(y, p)| (y - p).powi(2)).collect();
        let total: f64 = e2.iter().sum();
        let speed: Vec<f64> = v.iter().map(|x| x.abs()).collect();
        let accel: Vec<f64> = a.iter().map(|x| x.abs()).collect();
        let (s10, s50, s90, a90) = (quantile(&speed, 0.1), quantile(&speed, 0.5), quantile(&speed, 0.9), quantile(&accel, 0.9));
        let (lo, hi) = l_train.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        let end = 0.1 * (hi - lo);
        type Bin<'b> = (&'static str, &'static str, &'static str, Box<dyn Fn(usize) -> bool + 'b>);
        let bins: Vec<Bin> = vec![
            ("stroke", "extension (v > 0)", "a force the inputs do not carry in that stroke (its valve, a gas force)", Box::new(|k| v[k] > 0.0)),
            ("stroke", "compression (v < 0)", "a force the inputs do not carry in that stroke (its valve, a gas force)", Box::new(|k| v[k] < 0.0)),
            ("speed", "reversals (|v| below its 10th percentile)", "friction, or the force lagging the motion (a series compliance)", Box::new(|k| speed[k] < s10)),
            ("speed", "slow (|v| from its 10th to its 50th percentile)", "the valve's low-speed (bleed) branch", Box::new(|k| speed[k] >= s10 && speed[k] < s50)),
            ("speed", "fast (|v| from its 50th to its 90th percentile)", "the valve's high-speed (blow-off) branch, or an effect that scales the force (heating, a control signal)", Box::new(|k| speed[k] >= s50 && speed[k] < s90)),
            ("speed", "fastest (|v| above its 90th percentile)", "a force that grows with speed unlike the fit's: the valve's blow-off, an effect that scales the force (heating, a control signal), or speeds the training part rarely ran", Box::new(|k| speed[k] >= s90)),
            ("position", "ends of the stroke (its outer tenth at either end)", "a force that depends on the length: an end stop or a gas spring", Box::new(|k| l[k] < lo + end || l[k] > hi - end)),
            ("position", "middle of the stroke", "a force that depends on the length", Box::new(|k| l[k] >= lo + end && l[k] <= hi - end)),
            ("acceleration", "large |a| (above its 90th percentile)", "inertia, or the force lagging the motion (a series compliance)", Box::new(|k| accel[k] >= a90)),
            ("time", "first third of the test part", "a slow change: heating (thermal fade) or a drifting sensor zero", Box::new(|k| 3 * k < n)),
            ("time", "middle third of the test part", "a slow change: heating (thermal fade) or a drifting sensor zero", Box::new(|k| 3 * k >= n && 3 * k < 2 * n)),
            ("time", "last third of the test part", "a slow change: heating (thermal fade) or a drifting sensor zero", Box::new(|k| 3 * k >= 2 * n)),
        ];
        let regions: Vec<Region> = bins
            .iter()
            .filter_map(|(group, name, suggests, inside)| {
                let (m, sse) = (0..n).filter(|&k| inside(k)).fold((0usize, 0.0), |(m, s), k| (m + 1, s + e2[k]));
                (m > 0).then(|| {
                    let sample_share = m as f64 / n as f64;
                    let error_share = if total > 0.0 { sse / total } else { sample_share };
                    let rms = (sse / m as f64).sqrt();
                    Region { group, name, samples: m, sample_share, error_share, rms, concentration: error_share / sample_share, suggests }
                })
            })
            .collect();
        let most = (0..regions.len()).max_by(|&i, &j| regions[i].concentration.total_cmp(&regions[j].concentration));
        let r: Vec<f64> = y.iter().zip(yhat).map(|(y, p)| y - p).collect();
        let rms = (total / n as f64).sqrt();
        let noise = crate::quality::noise(y);
        // a residual of zero is as white as can be; one that never decorrelates, as long as it is
        let lag = if rms > 0.0 { crate::idloop::stats::decorrelation(&r, n).unwrap_or(n) } else { 1 };
        Some(Misses {
            test_samples: n,
            residual_rms: rms,
            noise,
            rms_over_noise: if noise > 0.0 { rms / noise } else { f64::INFINITY },
            decorrelation_samples: lag,
            decorrelation_ms: lag as f64 / fs * 1e3,
            regions,
            most,
        })
    }

    /// `model` on the test part of `sp`, whose columns are
    /// [`crate::coverage::Coverage::signals`] of its inputs (the model's, then l, v and a).
    pub fn of_split(model: &LoliModel, signals: &[Feature], sp: &Split, fs: f64) -> Option<Misses> {
        if !sp.has_validation() {
            return None;
        }
        let m = model.n_inputs();
        let yhat = predict(model, &sp.val_x[..m].iter().map(|c| c.as_slice()).collect::<Vec<_>>());
        let col = |b: Base| signals.iter().position(|f| *f == Feature::raw(b.clone()));
        let (il, iv, ia) = (col(Base::L)?, col(Base::V)?, col(Base::A)?);
        Misses::of(&sp.val_y, &yhat, &sp.val_x[il], &sp.val_x[iv], &sp.val_x[ia], &sp.train_x[il], fs)
    }

    /// The regions of one group.
    pub fn group<'a>(&'a self, group: &'a str) -> impl Iterator<Item = &'a Region> {
        self.regions.iter().filter(move |r| r.group == group)
    }
}

impl fmt::Display for Misses {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the residual's RMS is {:.3e} N, {:.1}× the force sensor's sample-to-sample noise ({:.3e} N); it decorrelates after {:.1} ms ({} samples; white noise would after one)",
            self.residual_rms, self.rms_over_noise, self.noise, self.decorrelation_ms, self.decorrelation_samples
        )?;
        if let Some(r) = self.most.map(|i| &self.regions[i]) {
            write!(
                f,
                ". It gathers most at the {}: {:.0} % of the squared error in {:.0} % of the samples ({:.1}× their share), which points at {}",
                r.name,
                100.0 * r.error_share,
                100.0 * r.sample_share,
                r.concentration,
                r.suggests
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic white noise, uniform in [−1, 1] (splitmix64 of the index).
    fn jitter(k: usize) -> f64 {
        let mut z = (k as u64).wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    #[test]
    fn the_error_is_found_where_it_was_put() {
        // 1200 samples of a sine stroke with white noise of σ = 2 on the force; the prediction
        // is off by 10 in the last third of the part and by 1 before
        let n = 1200;
        let w = 2.0 * std::f64::consts::PI / 200.0;
        let l: Vec<f64> = (0..n).map(|k| (w * k as f64).sin()).collect();
        let v: Vec<f64> = (0..n).map(|k| w * (w * k as f64).cos()).collect();
        let a: Vec<f64> = (0..n).map(|k| -w * w * (w * k as f64).sin()).collect();
        let truth: Vec<f64> = v.iter().map(|v| 1000.0 * v).collect();
        let y: Vec<f64> = truth.iter().enumerate().map(|(k, t)| t + 2.0 * 3f64.sqrt() * jitter(k)).collect();
        let yhat: Vec<f64> = (0..n).map(|k| truth[k] + if 3 * k >= 2 * n { 10.0 } else { 1.0 }).collect();
        let m = Misses::of(&y, &yhat, &l, &v, &a, &l, 1000.0).unwrap();
        assert_eq!(m.regions[m.most.unwrap()].name, "last third of the test part", "{m}");
        // the shares are the squared error's, bin by bin
        let ends = |k: usize| l[k] < -0.8 || l[k] > 0.8;
        let pos: Vec<&Region> = m.group("position").collect();
        assert_eq!(pos.len(), 2);
        assert_eq!(pos[0].samples, (0..n).filter(|&k| ends(k)).count());
        let sse = |k: usize| (y[k] - yhat[k]).powi(2);
        let total: f64 = (0..n).map(sse).sum();
        let share: f64 = (0..n).filter(|&k| ends(k)).map(sse).sum::<f64>() / total;
        approx::assert_relative_eq!(pos[0].error_share, share, max_relative = 1e-12);
        let ends_mse = (0..n).filter(|&k| ends(k)).map(sse).sum::<f64>() / pos[0].samples as f64;
        approx::assert_relative_eq!(pos[0].rms, ends_mse.sqrt(), max_relative = 1e-12);
        approx::assert_relative_eq!(m.residual_rms, (total / n as f64).sqrt(), max_relative = 1e-12);
        // each group but the acceleration's (one bin) partitions the samples
        for g in ["stroke", "speed", "position", "time"] {
            let (s, e): (f64, f64) = m.group(g).fold((0.0, 0.0), |(s, e), r| (s + r.sample_share, e + r.error_share));
            assert!((s - 1.0).abs() < 1e-12 && (e - 1.0).abs() < 1e-12, "{g}: {s} {e}");
        }
        // the noise is the force's white noise, not its smooth stroke
        assert!((m.noise - 2.0).abs() < 0.3, "{}", m.noise);
        // a stepped residual decorrelates slowly, white noise at once
        assert!(m.decorrelation_samples > 50, "{}", m.decorrelation_samples);
        assert!(m.to_string().contains("last third") && m.to_string().contains("heating (thermal fade)"), "{m}");
        let white = Misses::of(&y, &truth, &l, &v, &a, &l, 1000.0).unwrap();
        assert_eq!(white.decorrelation_samples, 1);
        assert!((white.rms_over_noise - 1.0).abs() < 0.2, "{}", white.rms_over_noise);
        // the error where the prediction is right is spread as the samples are
        assert!(white.regions.iter().all(|r| r.concentration > 0.6 && r.concentration < 1.5), "{:?}", white.regions);
        assert!(Misses::of(&[], &[], &[], &[], &[], &[], 1000.0).is_none());
    }
}
