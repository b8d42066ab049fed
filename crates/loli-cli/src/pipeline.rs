//! From a rig record to a trained LOLI damper: reconstruct v and a, compute the feature
//! columns, train, and describe the result.

use crate::quality::{self, Quality};
use crate::record::{DiffError, Differentiator, Record};
use loli_model::features::{compute_columns, stream_columns, Base, Feature, FeatureError, Signals};
use loli_model::params::{ParamsFile, Provenance};
use lolimot::{nrmse, predict, Dataset, Fitted, LolimotError, ValidLolimotParams};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum PipelineError {
    #[error("{source_file}: {source}")]
    Differentiation { source_file: String, source: DiffError },
    #[error("{source_file}: input '{feature}' needs a column '{column}', but the usable extra columns are [{available}]")]
    MissingColumn { source_file: String, feature: String, column: String, available: String },
    #[error("--inputs: {0}")]
    Input(#[from] FeatureError),
    #[error("--inputs: give at least one input, e.g. v,a")]
    NoInputs,
    #[error("{source_file}: the length column spans only {range:e} m: the damper did not move, so there is nothing to identify (check --length and --length-scale)")]
    NoMotion { source_file: String, range: f64 },
    #[error("{source_file}: the length column spans {range:e} m between its 1st and 99th percentiles: at {fs} Hz its velocity and acceleration overflow, so the length is not in metres (check --length-scale)")]
    Overflow { source_file: String, range: f64, fs: f64 },
    #[error("{source_file}: the force column '{column}' reads {value} N at every sample: the force does not vary, so there is nothing to identify (check --force and --force-scale)")]
    NoForce { source_file: String, column: String, value: f64 },
    #[error("{source_file}: no numeric column '{column}' for the measured {what} (numeric extra columns are [{available}]); choose one with --{what}")]
    MissingKinematic { source_file: String, column: String, what: &'static str, available: String },
    #[error("{source_file}: the data-quality screen leaves {kept} of {n} samples, too few to fit (at least {need}); flagged: {flags}. Check the record, or take it as it is with --keep-all")]
    TooLittleData { source_file: String, kept: usize, n: usize, need: usize, flags: String },
}

/// A measured kinematic signal that replaces the reconstruction from the length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kinematic {
    Velocity,
    Acceleration,
}

/// The longest memory of a candidate input [s]: the loop's longest first-order lag (0.1 s)
/// settles to 1 % of a disturbance in five time constants.
pub const MEMORY_S: f64 = 0.5;

/// A record with v and a reconstructed: everything the features need.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// the uniform time base the features are computed on
    pub t: Vec<f64>,
    /// the time stamps as read (a stretch cut out of the record leaves a gap in them)
    pub stamps: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
    pub l: Vec<f64>,
    pub f: Vec<f64>,
    pub fs: f64,
    pub ext_names: Vec<String>,
    pub ext: Vec<Vec<f64>>,
    pub source: String,
    /// The data-quality screen: what it flagged, and which samples fitting and validation use.
    pub quality: Quality,
    /// velocity, acceleration: measured columns instead of the reconstruction
    pub measured: [bool; 2],
}

impl Prepared {
    pub fn new(r: &Record, diff: &Differentiator) -> Result<Self, PipelineError> {
        // Below a nanometre of travel a rig has measured nothing but its noise floor.
        let (lo, hi) = r.l.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        if !(hi - lo > 1e-9) {
            return Err(PipelineError::NoMotion { source_file: r.path.display().to_string(), range: hi - lo });
        }
        // A force that never changes has no dependence on anything: every fit's error is 0/0.
        if r.f.iter().all(|&f| f == r.f[0]) {
            return Err(PipelineError::NoForce {
                source_file: r.path.display().to_string(),
                column: r.force_column.clone(),
                value: r.f[0],
            });
        }
        // The bulk of the travel (1st to 99th percentile, so one broken cell does not count)
        // twice differentiated at the sampling rate must stay a number: otherwise the scale is
        // not a length unit, and every derivative overflows.
        let bulk = {
            let mut l: Vec<f64> = r.l.iter().copied().filter(|x| x.is_finite()).collect();
            l.sort_unstable_by(f64::total_cmp);
            let q = |p: f64| l.get(((l.len().saturating_sub(1)) as f64 * p).round() as usize).copied().unwrap_or(0.0);
            q(0.99) - q(0.01)
        };
        if !(bulk * r.fs * r.fs).is_finite() {
            return Err(PipelineError::Overflow { source_file: r.path.display().to_string(), range: bulk, fs: r.fs });
        }
        let (v, a) = diff
            .derivatives(&r.l, r.fs)
            .map_err(|source| PipelineError::Differentiation { source_file: r.path.display().to_string(), source })?;
        Ok(Prepared {
            t: r.t.clone(),
            stamps: r.raw_t.clone(),
            v,
            a,
            l: r.l.clone(),
            f: r.f.clone(),
            fs: r.fs,
            ext_names: r.extra_names.clone(),
            ext: r.extra.clone(),
            source: r.path.display().to_string(),
            // v and a at a sample are made from half a window on each side of it; a memory input
            // remembers a flagged input for up to MEMORY_S after it
            quality: quality::screen(r, diff.window_samples(r.fs) / 2 + 1, (MEMORY_S * r.fs).ceil() as usize),
            measured: [false; 2],
        })
    }

    /// The same record with v and a reconstructed by `diff` (measured kinematics and the
    /// screen's findings stay): what the window scan tries.
    pub fn rewindow(&self, r: &Record, diff: &Differentiator) -> Result<Prepared, PipelineError> {
        let (v, a) = diff
            .derivatives(&r.l, r.fs)
            .map_err(|source| PipelineError::Differentiation { source_file: r.path.display().to_string(), source })?;
        let mut p = self.clone();
        // flagged samples stay out of every fit, with this window's reach around them
        p.quality = self.quality.for_margin(diff.window_samples(r.fs) / 2 + 1);
        if !self.measured[0] {
            p.v = v;
        }
        if !self.measured[1] {
            p.a = a;
        }
        Ok(p)
    }

    /// Takes the record as it is (`--keep-all`): the flags stay reported, nothing is left out.
    pub fn keep_all(&mut self) {
        self.quality = std::mem::take(&mut self.quality).keep_all();
    }

    /// Refuses a record of which the screen leaves too little: less than a quarter, or fewer
    /// than 500 samples (a LOLIMOT fit of 21 local models needs hundreds of samples).
    pub fn check_enough(&self) -> Result<(), PipelineError> {
        let n = self.len();
        let kept = n - self.quality.excluded;
        let need = (n / 4).max(500).min(n);
        if kept < need {
            return Err(PipelineError::TooLittleData {
                source_file: self.source.clone(),
                kept,
                n,
                need,
                flags: self.quality.describe().join("; "),
            });
        }
        Ok(())
    }

    /// Whether sample `k` is used for fitting and validation.
    pub fn kept(&self, k: usize) -> bool {
        self.quality.keep.get(k).copied().unwrap_or(true)
    }

    /// Uses the record's column `column` (times `scale`, to SI) as the velocity or the
    /// acceleration instead of the reconstruction. The column stays an extra column, where
    /// the loop's echo rule keeps it from becoming a candidate effect.
    pub fn use_measured(&mut self, which: Kinematic, column: &str, scale: f64) -> Result<(), PipelineError> {
        let what = match which {
            Kinematic::Velocity => "velocity",
            Kinematic::Acceleration => "acceleration",
        };
        let i = self.ext_names.iter().position(|n| n == column).ok_or_else(|| PipelineError::MissingKinematic {
            source_file: self.source.clone(),
            column: column.into(),
            what,
            available: self.ext_names.join(", "),
        })?;
        let x: Vec<f64> = self.ext[i].iter().map(|v| v * scale).collect();
        match which {
            Kinematic::Velocity => self.v = x,
            Kinematic::Acceleration => self.a = x,
        }
        self.measured[which as usize] = true;
        self.quality = std::mem::take(&mut self.quality).for_measured_kinematics();
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Feature columns over the whole record (stateful features run from its start).
    pub fn columns(&self, features: &[Feature]) -> Vec<Vec<f64>> {
        compute_columns(
            features,
            &Signals { t: &self.t, v: &self.v, a: &self.a, l: &self.l, f: &self.f, ext_names: &self.ext_names, ext: &self.ext },
        )
    }

    /// Feature columns as the FMU computes them with `model`, and the model's force on them:
    /// the heat of the dissipated energy comes from that force, not the measured one.
    pub fn columns_free_run(&self, features: &[Feature], model: &loli_model::model::LoliModel) -> (Vec<Vec<f64>>, Vec<f64>) {
        let mut force = Vec::with_capacity(self.len());
        let cols = stream_columns(
            features,
            &Signals { t: &self.t, v: &self.v, a: &self.a, l: &self.l, f: &self.f, ext_names: &self.ext_names, ext: &self.ext },
            |_, row| {
                let f = model.eval(row);
                force.push(f);
                f
            },
        );
        (cols, force)
    }

    /// Checks that every external feature names a column of the record.
    pub fn check_features(&self, features: &[Feature]) -> Result<(), PipelineError> {
        for f in features {
            if let Base::External(name) = &f.base {
                if !self.ext_names.contains(name) {
                    return Err(PipelineError::MissingColumn {
                        source_file: self.source.clone(),
                        feature: f.to_string(),
                        column: name.clone(),
                        available: self.ext_names.join(", "),
                    });
                }
            }
        }
        Ok(())
    }
}

/// Columns and target, split at `split` (train: [0, split), validation: [split, n)).
pub struct Split {
    pub train_x: Vec<Vec<f64>>,
    pub train_y: Vec<f64>,
    pub val_x: Vec<Vec<f64>>,
    pub val_y: Vec<f64>,
}

impl Split {
    /// One record, samples from `s` on for validation; columns computed on the whole, so that
    /// stateful features run from the record's start.
    /// Samples the screen flagged (with their margin) are in neither part.
    pub fn at(p: &Prepared, features: &[Feature], s: usize) -> Split {
        let cols = p.columns(features);
        let (train_x, train_y) = Self::rows(p, &cols, 0..s);
        let (val_x, val_y) = Self::rows(p, &cols, s..p.len());
        Split { train_x, train_y, val_x, val_y }
    }
    /// One record, all for training.
    pub fn train_only(p: &Prepared, features: &[Feature]) -> Split {
        let (train_x, train_y) = Self::rows(p, &p.columns(features), 0..p.len());
        Split { train_x, train_y, val_x: vec![vec![]; features.len()], val_y: vec![] }
    }
    /// Separate training and validation records.
    pub fn two(train: &Prepared, val: &Prepared, features: &[Feature]) -> Split {
        let (train_x, train_y) = Self::rows(train, &train.columns(features), 0..train.len());
        let (val_x, val_y) = Self::rows(val, &val.columns(features), 0..val.len());
        Split { train_x, train_y, val_x, val_y }
    }
    /// The kept rows of `range`: columns and force.
    fn rows(p: &Prepared, cols: &[Vec<f64>], range: std::ops::Range<usize>) -> (Vec<Vec<f64>>, Vec<f64>) {
        let keep: Vec<usize> = range.filter(|&k| p.kept(k)).collect();
        (cols.iter().map(|c| keep.iter().map(|&k| c[k]).collect()).collect(), keep.iter().map(|&k| p.f[k]).collect())
    }
    pub fn has_validation(&self) -> bool {
        !self.val_y.is_empty()
    }
}

#[derive(Debug, Clone)]
pub struct Trained {
    pub fitted: Fitted,
    pub nrmse_train: f64,
    pub nrmse_validation: Option<f64>,
    pub features: Vec<Feature>,
}

impl Trained {
    pub fn params_file(&self, provenance: Provenance) -> ParamsFile {
        let mut p = provenance;
        p.nrmse_train = Some(self.nrmse_train);
        p.nrmse_validation = self.nrmse_validation;
        ParamsFile::from_model(&self.features, self.fitted.model(), self.fitted.k_sigma(), p)
    }
}

pub fn train(
    split: &Split,
    features: &[Feature],
    params: &ValidLolimotParams,
    progress: impl FnMut(usize) + Send,
) -> Result<Trained, LolimotError> {
    let names: Vec<String> = features.iter().map(|f| f.to_string()).collect();
    let ds = Dataset::new(names.clone(), split.train_x.iter().map(|c| c.as_slice()).collect(), &split.train_y);
    let vds = split.has_validation().then(|| Dataset::new(names, split.val_x.iter().map(|c| c.as_slice()).collect(), &split.val_y));
    let fitted = params.fit_with_progress(&ds, vds.as_ref(), progress)?;
    let tx: Vec<&[f64]> = split.train_x.iter().map(|c| c.as_slice()).collect();
    let nrmse_train = nrmse(&split.train_y, &predict(fitted.model(), &tx));
    let nrmse_validation = split.has_validation().then(|| {
        let vx: Vec<&[f64]> = split.val_x.iter().map(|c| c.as_slice()).collect();
        nrmse(&split.val_y, &predict(fitted.model(), &vx))
    });
    Ok(Trained { fitted, nrmse_train, nrmse_validation, features: features.to_vec() })
}

pub fn parse_inputs(s: &str) -> Result<Vec<Feature>, PipelineError> {
    let feats = split_top_level(s).iter().map(|p| Feature::parse(p)).collect::<Result<Vec<Feature>, _>>()?;
    if feats.is_empty() {
        return Err(PipelineError::NoInputs);
    }
    Ok(feats)
}

/// Splits at commas that are not inside parentheses.
fn split_top_level(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut depth = 0;
    let mut cur = String::new();
    for c in s.chars() {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            ',' if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    if !cur.trim().is_empty() {
        out.push(cur);
    }
    out.into_iter().map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect()
}
