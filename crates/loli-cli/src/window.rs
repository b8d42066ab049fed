//! `--window-ms auto`: the Savitzky–Golay window that reconstructs v and a is chosen by blocked
//! cross-validation of the F(v, a) fit, because the best window depends on the record's noise,
//! sampling rate and excitation band, which no default knows.
//!
//! The procedure: for each window of a log-spaced grid from 5 to 100 ms (windows that round
//! to the same number of samples are tried once), reconstruct v and a, take the samples the
//! data-quality screen keeps, thin them evenly to at most [`CV_SAMPLES`], cut them into
//! [`FOLDS`] contiguous blocks (neighbouring samples are not independent, so never random
//! samples), and for each block fit LOLIMOT on the others and predict it. The window with the
//! smallest pooled NRMSE over all blocks wins. The fits use at most [`CV_MODELS`] local models:
//! the ranking of windows needs the shape of F, not its last digit, and so the whole scan costs
//! about one full training (`loli bench` reports the ratio).

use crate::pipeline::{PipelineError, Prepared};
use crate::record::{Differentiator, Record};
use loli_model::features::{Base, Feature};
use lolimot::LolimotParams;
use serde::Serialize;

/// The grid [ms].
pub const GRID_MS: [f64; 10] = [5.0, 7.0, 10.0, 14.0, 20.0, 28.0, 40.0, 56.0, 80.0, 100.0];
pub const FOLDS: usize = 5;
pub const CV_SAMPLES: usize = 2000;
pub const CV_MODELS: usize = 8;

#[derive(Debug, Clone, Serialize)]
pub struct ScanPoint {
    pub window_ms: f64,
    pub nrmse_cv: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct WindowScan {
    pub window_ms: f64,
    pub scan: Vec<ScanPoint>,
    pub folds: usize,
}

/// Windows whose CV error is within this fraction of the best one's are said to be near-equal:
/// a third of the loop's effect floor (`idloop::DEFAULT_MIN_GAIN`), a difference the loop would
/// not count as an effect. It decides nothing; it tells the user where the scan is flat, for the
/// pick between such windows follows the CV's noise, and the loop's decisions may follow the pick.
pub const NEAR: f64 = 0.01;

impl WindowScan {
    /// The windows within [`NEAR`] of the chosen one, from the smallest to the largest, when
    /// there is more than the chosen one.
    pub fn near_best(&self) -> Option<(f64, f64)> {
        let best = self.scan.iter().find(|p| p.window_ms == self.window_ms)?.nrmse_cv;
        let near: Vec<f64> = self.scan.iter().filter(|p| p.nrmse_cv <= best * (1.0 + NEAR)).map(|p| p.window_ms).collect();
        (near.len() > 1).then(|| (near[0], near[near.len() - 1]))
    }
}

/// Pooled blocked-CV NRMSE of F(v, a) with the kinematics of `p`.
fn cv_nrmse(p: &Prepared, models: usize) -> f64 {
    let features = [Feature::raw(Base::V), Feature::raw(Base::A)];
    let cols = p.columns(&features);
    let kept: Vec<usize> = (0..p.len()).filter(|&k| p.kept(k)).collect();
    let step = kept.len().div_ceil(CV_SAMPLES).max(1);
    let idx: Vec<usize> = kept.into_iter().step_by(step).collect();
    let n = idx.len();
    if n < 10 * FOLDS {
        return f64::NAN;
    }
    let y: Vec<f64> = idx.iter().map(|&k| p.f[k]).collect();
    let x: Vec<Vec<f64>> = cols.iter().map(|c| idx.iter().map(|&k| c[k]).collect()).collect();
    let Ok(params) = LolimotParams::new().max_models(models).check() else { return f64::NAN };
    let names = ["v".to_string(), "a".to_string()];
    crate::idloop::stats::blocked_cv(&names, &idx, &x, &y, FOLDS, &params).map_or(f64::NAN, |cv| cv.nrmse())
}

/// Scans the grid on `r`; `base` is the record prepared as the fit will see it (measured
/// kinematics, the screen's findings), of which only v and a change with the window.
pub fn choose(r: &Record, base: &Prepared) -> Result<WindowScan, PipelineError> {
    // a record the screen leaves too little of is refused before a scan of NaNs
    base.check_enough()?;
    let mut seen = Vec::new();
    let mut scan = Vec::new();
    for ms in GRID_MS {
        let diff = Differentiator { window_s: ms * 1e-3, ..Default::default() };
        let w = diff.window_samples(r.fs);
        if seen.contains(&w) || w > r.len() / 4 {
            continue;
        }
        seen.push(w);
        let p = base.rewindow(r, &diff)?;
        scan.push(ScanPoint { window_ms: ms, nrmse_cv: cv_nrmse(&p, CV_MODELS) });
    }
    let best = scan
        .iter()
        .filter(|s| s.nrmse_cv.is_finite())
        .min_by(|a, b| a.nrmse_cv.total_cmp(&b.nrmse_cv))
        .map_or(Differentiator::default().window_s * 1e3, |s| s.window_ms);
    Ok(WindowScan { window_ms: best, scan, folds: FOLDS })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(values: &[(f64, f64)], chosen: f64) -> WindowScan {
        WindowScan { window_ms: chosen, scan: values.iter().map(|&(w, e)| ScanPoint { window_ms: w, nrmse_cv: e }).collect(), folds: FOLDS }
    }

    #[test]
    fn a_flat_scan_names_its_near_equal_windows_and_a_sharp_one_none() {
        // the measured MR record's scan: 7-20 ms within 1 % of 10 ms, 5 ms just outside
        let mr = [(5.0, 0.39067), (7.0, 0.38701), (10.0, 0.38674), (14.0, 0.38887), (20.0, 0.38839), (28.0, 0.41361), (40.0, 0.49922)];
        assert_eq!(scan(&mr, 10.0).near_best(), Some((7.0, 20.0)));
        let sharp =
            [(5.0, 0.078), (7.0, 0.054), (10.0, 0.0345), (14.0, 0.0292), (20.0, 0.0274), (28.0, 0.0268), (40.0, 0.0263), (56.0, 0.0304)];
        assert_eq!(scan(&sharp, 40.0).near_best(), None);
        // NaN points (too little data at that window) are never near
        assert_eq!(scan(&[(5.0, f64::NAN), (7.0, 0.3)], 7.0).near_best(), None);
    }
}
