//! LOLIMOT (Nelles): local linear model tree training.
//!
//! linfa-style: [`LolimotParams`] (unchecked builder) → [`LolimotParams::check`] →
//! [`ValidLolimotParams::fit`] → [`Fitted`] (the model and the training history).
//!
//! | Name | Default | Purpose | Range |
//! |---|---|---|---|
//! | `max_models` | 21 | largest number of local models (the seed: 20 splits) | ≥ 1 |
//! | `k_sigma` | 1/3 | validity width = k_σ · rectangle extent | > 0 |
//! | `ridge` | 1e-8 | ridge on the slopes (times Σ Φ), offset unpenalised | ≥ 0 |
//! | `termination` | `MaxModels` | or `Aicc` / `Validation`: return the best model seen | |
//!
//! Each iteration splits the local model with the largest local loss Σ Φ_i e² in halves along
//! every input in turn, estimates only the two new local models by weighted least squares
//! (minimising Σ Φ e², i.e. rows weighted by √Φ), and keeps the split with the lowest global loss.
//! A split is refused when a new model would have fewer effective points (Σ Φ) than parameters.
//!
//! Speed: the validity sum S and the weighted output Σ μ ŷ of all models are cached per point, so
//! a trial split only computes the two new Gaussians, in branch-free passes over the points that
//! the compiler vectorizes; the chosen split's validities are kept, not recomputed.

use crate::model::{LocalModel, LoliModel, MAX_INPUTS};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum LolimotError {
    #[error("max_models must be at least 1, got {0}")]
    InvalidMaxModels(usize),
    #[error("k_sigma must be a positive number, got {0}")]
    InvalidKSigma(f64),
    #[error("ridge must be a non-negative number, got {0}")]
    InvalidRidge(f64),
    #[error("no inputs given")]
    NoInputs,
    #[error("{0} inputs given, at most {MAX_INPUTS} are supported")]
    TooManyInputs(usize),
    #[error("input {input} has {got} samples but the output has {expected}")]
    Length { input: usize, got: usize, expected: usize },
    #[error("too few samples: {got} for {inputs} inputs (need at least {need})")]
    TooFewSamples { got: usize, inputs: usize, need: usize },
    #[error("input {input} ('{name}') is constant over the training data: it cannot be scaled")]
    ConstantInput { input: usize, name: String },
    #[error("input {input} ('{name}') has a non-finite value at sample {sample}")]
    NonFinite { input: usize, name: String, sample: usize },
    #[error("the output has a non-finite value at sample {0}")]
    NonFiniteOutput(usize),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Termination {
    /// Grow to `max_models` and return the last model.
    MaxModels,
    /// Return the model with the lowest corrected Akaike criterion (effective parameters).
    Aicc,
    /// Return the model with the lowest validation loss (needs validation data).
    Validation,
}

#[derive(Debug, Clone)]
pub struct LolimotParams {
    max_models: usize,
    k_sigma: f64,
    ridge: f64,
    termination: Termination,
}

#[derive(Debug, Clone)]
pub struct ValidLolimotParams(LolimotParams);

impl Default for LolimotParams {
    fn default() -> Self {
        LolimotParams { max_models: 21, k_sigma: 1.0 / 3.0, ridge: 1e-8, termination: Termination::MaxModels }
    }
}

impl LolimotParams {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn max_models(mut self, n: usize) -> Self {
        self.max_models = n;
        self
    }
    pub fn k_sigma(mut self, k: f64) -> Self {
        self.k_sigma = k;
        self
    }
    pub fn ridge(mut self, r: f64) -> Self {
        self.ridge = r;
        self
    }
    pub fn termination(mut self, t: Termination) -> Self {
        self.termination = t;
        self
    }
    pub fn check(self) -> Result<ValidLolimotParams, LolimotError> {
        if self.max_models < 1 {
            return Err(LolimotError::InvalidMaxModels(self.max_models));
        }
        if !(self.k_sigma.is_finite() && self.k_sigma > 0.0) {
            return Err(LolimotError::InvalidKSigma(self.k_sigma));
        }
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(LolimotError::InvalidRidge(self.ridge));
        }
        Ok(ValidLolimotParams(self))
    }
}

/// Training (and optional validation) data, inputs as columns in physical units.
pub struct Dataset<'a> {
    pub names: Vec<String>,
    pub x: Vec<&'a [f64]>,
    pub y: &'a [f64],
}

impl<'a> Dataset<'a> {
    pub fn new(names: Vec<String>, x: Vec<&'a [f64]>, y: &'a [f64]) -> Self {
        Dataset { names, x, y }
    }
    fn check(&self) -> Result<(), LolimotError> {
        let d = self.x.len();
        if d == 0 {
            return Err(LolimotError::NoInputs);
        }
        if d > MAX_INPUTS {
            return Err(LolimotError::TooManyInputs(d));
        }
        let n = self.y.len();
        for (j, c) in self.x.iter().enumerate() {
            if c.len() != n {
                return Err(LolimotError::Length { input: j, got: c.len(), expected: n });
            }
            if let Some(k) = c.iter().position(|v| !v.is_finite()) {
                return Err(LolimotError::NonFinite { input: j, name: self.name(j), sample: k });
            }
        }
        if let Some(k) = self.y.iter().position(|v| !v.is_finite()) {
            return Err(LolimotError::NonFiniteOutput(k));
        }
        let need = 4 * (d + 1);
        if n < need {
            return Err(LolimotError::TooFewSamples { got: n, inputs: d, need });
        }
        Ok(())
    }
    fn name(&self, j: usize) -> String {
        self.names.get(j).cloned().unwrap_or_else(|| format!("x{j}"))
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct HistoryEntry {
    pub models: usize,
    pub nrmse_train: f64,
    pub nrmse_validation: Option<f64>,
    pub aicc: Option<f64>,
}

#[derive(Debug, Clone)]
pub struct Fitted {
    model: LoliModel,
    history: Vec<HistoryEntry>,
    k_sigma: f64,
}

impl Fitted {
    pub fn model(&self) -> &LoliModel {
        &self.model
    }
    pub fn into_model(self) -> LoliModel {
        self.model
    }
    /// One entry per model count, 1 … final.
    pub fn history(&self) -> &[HistoryEntry] {
        &self.history
    }
    pub fn k_sigma(&self) -> f64 {
        self.k_sigma
    }
}

/// RMS error divided by the standard deviation of the measurement.
pub fn nrmse(y: &[f64], yhat: &[f64]) -> f64 {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let mse = y.iter().zip(yhat).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n;
    (mse / var).sqrt()
}

/// Evaluates a model on columns.
pub fn predict(model: &LoliModel, x: &[&[f64]]) -> Vec<f64> {
    let n = x.first().map_or(0, |c| c.len());
    let d = x.len();
    (0..n)
        .into_par_iter()
        .with_min_len(4096)
        .map(|k| {
            let mut row = [0.0; MAX_INPUTS];
            for j in 0..d {
                row[j] = x[j][k];
            }
            model.eval(&row[..d])
        })
        .collect()
}

/// Σ a·b with four partial sums, so it vectorizes.
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// exp(x) for x ≤ 0 by range reduction and a degree-13 Taylor polynomial (relative error
/// < 2e-16 on |r| ≤ ln2/2); branch-free so the point loops vectorize. Underflows to 0 below −700.
#[inline(always)]
fn exp_neg(x: f64) -> f64 {
    let x = if x < -700.0 { -700.0 } else { x };
    // Round to nearest by the 1.5·2^52 trick: an add and a subtract, no libm call.
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let k = (x * std::f64::consts::LOG2_E + MAGIC) - MAGIC;
    // Cody–Waite: ln 2 in two parts keeps r exact to the last bit for |k| up to ~1000.
    let r = (x - k * 6.931_471_803_691_238_164_9e-1) - k * 1.908_214_929_270_587_700_02e-10;
    let mut p = 1.0 / 6_227_020_800.0;
    for c in [1.0 / 479_001_600.0, 1.0 / 39_916_800.0, 1.0 / 3_628_800.0, 1.0 / 362_880.0, 1.0 / 40_320.0, 1.0 / 5_040.0, 1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
        p = p * r + c;
    }
    // 2^k from the exponent bits; k sits in the low mantissa bits of k + MAGIC (k ≥ −1010).
    let bits = (k + MAGIC).to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(1023);
    p * f64::from_bits(bits << 52)
}

#[derive(Debug, Clone)]
struct Leaf {
    lo: Vec<f64>,
    hi: Vec<f64>,
    w: Vec<f64>,
    splittable: bool,
}

impl Leaf {
    fn centre_sigma(&self, k_sigma: f64) -> (Vec<f64>, Vec<f64>) {
        let c = self.lo.iter().zip(&self.hi).map(|(l, h)| 0.5 * (l + h)).collect();
        let s = self.lo.iter().zip(&self.hi).map(|(l, h)| k_sigma * (h - l)).collect();
        (c, s)
    }
}

struct Trainer<'a> {
    d: usize,
    n: usize,
    z: Vec<f64>,
    y: &'a [f64],
    k: f64,
    ridge: f64,
}

/// Weighted normal equations of an affine model in z.
struct Gram {
    p: usize,
    g: [f64; (MAX_INPUTS + 1) * (MAX_INPUTS + 1)],
    r: [f64; MAX_INPUTS + 1],
    sw: f64,
}

impl Gram {
    fn new(d: usize) -> Self {
        Gram { p: d + 1, g: [0.0; (MAX_INPUTS + 1) * (MAX_INPUTS + 1)], r: [0.0; MAX_INPUTS + 1], sw: 0.0 }
    }
    #[inline]
    fn add(&mut self, z: &[f64], y: f64, w: f64) {
        let p = self.p;
        self.sw += w;
        let mut x = [1.0; MAX_INPUTS + 1];
        x[1..p].copy_from_slice(z);
        for a in 0..p {
            let wa = w * x[a];
            self.r[a] += wa * y;
            for b in a..p {
                self.g[a * p + b] += wa * x[b];
            }
        }
    }
    fn solve(&self, ridge: f64) -> Vec<f64> {
        let p = self.p;
        let m = DMatrix::<f64>::from_fn(p, p, |a, b| if a <= b { self.g[a * p + b] } else { self.g[b * p + a] });
        let rhs = DVector::from_column_slice(&self.r[..p]);
        // A singular system (e.g. a dead input in a small region) gets a growing ridge.
        let mut lam = ridge * self.sw.max(1e-300);
        for _ in 0..8 {
            let mut mm = m.clone();
            for j in 1..p {
                mm[(j, j)] += lam;
            }
            if let Some(ch) = mm.cholesky() {
                return ch.solve(&rhs).iter().cloned().collect();
            }
            lam = if lam == 0.0 { 1e-12 * self.sw.max(1.0) } else { lam * 1e3 };
        }
        // Degenerate beyond repair: constant model at the weighted mean.
        let mut w = vec![0.0; p];
        w[0] = if self.sw > 0.0 { self.r[0] / self.sw } else { 0.0 };
        w
    }
}

impl<'a> Trainer<'a> {
    #[inline]
    fn row(&self, n: usize) -> &[f64] {
        &self.z[n * self.d..(n + 1) * self.d]
    }
    #[inline]
    fn local(w: &[f64], z: &[f64]) -> f64 {
        let mut y = w[0];
        for j in 0..z.len() {
            y += w[j + 1] * z[j];
        }
        y
    }
    fn gauss(&self, c: &[f64], s: &[f64], out: &mut Vec<f64>) {
        let inv: Vec<f64> = s.iter().map(|s| 1.0 / (s * s)).collect();
        out.clear();
        out.extend((0..self.n).map(|n| {
            let z = self.row(n);
            let mut e = 0.0;
            for j in 0..self.d {
                let dz = z[j] - c[j];
                e += dz * dz * inv[j];
            }
            exp_neg(-0.5 * e)
        }));
    }

    /// Trial split of `leaf` along `dim`, monomorphized over the input count so the point
    /// loops unroll (D inputs, P = D + 1 parameters).
    fn try_split(&self, leaf: &Leaf, mu_p: &[f64], s: &[f64], num: &[f64], dim: usize) -> Option<Trial> {
        match self.d {
            1 => self.try_split_n::<1, 2>(leaf, mu_p, s, num, dim),
            2 => self.try_split_n::<2, 3>(leaf, mu_p, s, num, dim),
            3 => self.try_split_n::<3, 4>(leaf, mu_p, s, num, dim),
            4 => self.try_split_n::<4, 5>(leaf, mu_p, s, num, dim),
            5 => self.try_split_n::<5, 6>(leaf, mu_p, s, num, dim),
            6 => self.try_split_n::<6, 7>(leaf, mu_p, s, num, dim),
            7 => self.try_split_n::<7, 8>(leaf, mu_p, s, num, dim),
            _ => self.try_split_n::<8, 9>(leaf, mu_p, s, num, dim),
        }
    }

    /// The loss, the two new leaves and their validities. Three branch-free passes over the
    /// points (validities and weights; one normal-equation accumulation per child, small
    /// enough to stay in registers; the loss), so the compiler can vectorize them.
    #[allow(clippy::too_many_arguments)]
    fn try_split_n<const D: usize, const P: usize>(
        &self,
        leaf: &Leaf,
        mu_p: &[f64],
        s: &[f64],
        num: &[f64],
        dim: usize,
    ) -> Option<Trial> {
        debug_assert_eq!(D, self.d);
        let mid = 0.5 * (leaf.lo[dim] + leaf.hi[dim]);
        let mut a = leaf.clone();
        let mut b = leaf.clone();
        a.hi[dim] = mid;
        b.lo[dim] = mid;
        let arr = |v: Vec<f64>| -> [f64; D] { v.try_into().expect("D inputs") };
        let (ca, sa) = a.centre_sigma(self.k);
        let (cb, sb) = b.centre_sigma(self.k);
        let (ca, cb) = (arr(ca), arr(cb));
        let ia: [f64; D] = arr(sa.iter().map(|s| 0.5 / (s * s)).collect());
        let ib: [f64; D] = arr(sb.iter().map(|s| 0.5 / (s * s)).collect());
        let n_all = self.n;
        let zs = &self.z[..n_all * D];
        let y = &self.y[..n_all];
        let (mu_p, s, num) = (&mu_p[..n_all], &s[..n_all], &num[..n_all]);
        let mut mu_a = vec![0.0; n_all];
        let mut mu_b = vec![0.0; n_all];
        let mut wa = vec![0.0; n_all];
        let mut wb = vec![0.0; n_all];
        child_validities::<D>(zs, mu_p, s, &ca, &cb, &ia, &ib, &mut mu_a, &mut mu_b, &mut wa, &mut wb);
        let accumulate = |w: &[f64]| -> Gram {
            let (g, r, sw) = normal_equations::<D, P>(zs, y, w);
            let mut out = Gram::new(D);
            for i in 0..P {
                out.r[i] = r[i];
                for j in i..P {
                    out.g[i * P + j] = g[i][j];
                }
            }
            out.sw = sw;
            out
        };
        let (ga, gb) = (accumulate(&wa), accumulate(&wb));
        let need = P as f64;
        if ga.sw < need || gb.sw < need {
            return None;
        }
        a.w = ga.solve(self.ridge);
        b.w = gb.solve(self.ridge);
        let (va, vb, vp): ([f64; P], [f64; P], [f64; P]) =
            (a.w.clone().try_into().unwrap(), b.w.clone().try_into().unwrap(), leaf.w.clone().try_into().unwrap());
        let loss = trial_loss::<D, P>(zs, y, mu_p, s, num, &mu_a, &mu_b, &va, &vb, &vp);
        Some(Trial { loss, leaves: [a, b], mus: [mu_a, mu_b] })
    }
}

// The point loops of a trial split, compiled for AVX2+FMA too and picked at run time
// (multiversion): the same arithmetic, wider vectors where the CPU has them.

#[allow(clippy::too_many_arguments)]
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn child_validities<const D: usize>(
    zs: &[f64],
    mu_p: &[f64],
    s: &[f64],
    ca: &[f64; D],
    cb: &[f64; D],
    ia: &[f64; D],
    ib: &[f64; D],
    mu_a: &mut [f64],
    mu_b: &mut [f64],
    wa: &mut [f64],
    wb: &mut [f64],
) {
    let n_all = s.len();
    for n in 0..n_all {
        let z = &zs[n * D..n * D + D];
        let (mut ea, mut eb) = (0.0, 0.0);
        for j in 0..D {
            let da = z[j] - ca[j];
            let db = z[j] - cb[j];
            ea += da * da * ia[j];
            eb += db * db * ib[j];
        }
        let (ma, mb) = (exp_neg(-ea), exp_neg(-eb));
        let inv = 1.0 / (s[n] - mu_p[n] + ma + mb);
        mu_a[n] = ma;
        mu_b[n] = mb;
        wa[n] = ma * inv;
        wb[n] = mb * inv;
    }
}

#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn normal_equations<const D: usize, const P: usize>(zs: &[f64], y: &[f64], w: &[f64]) -> ([[f64; P]; P], [f64; P], f64) {
    // Four interleaved partial sums per entry, so the reduction vectorizes across points.
    const L: usize = 4;
    let mut g = [[[0.0; L]; P]; P];
    let mut r = [[0.0; L]; P];
    let mut sw = [0.0; L];
    let n = y.len();
    let full = n / L * L;
    for base in (0..full).step_by(L) {
        for l in 0..L {
            let k = base + l;
            let z = &zs[k * D..k * D + D];
            let wk = w[k];
            let mut x = [1.0; P];
            x[1..].copy_from_slice(z);
            sw[l] += wk;
            for i in 0..P {
                let xi = wk * x[i];
                r[i][l] += xi * y[k];
                for j in i..P {
                    g[i][j][l] += xi * x[j];
                }
            }
        }
    }
    let mut go = [[0.0; P]; P];
    let mut ro = [0.0; P];
    let mut swo = sw.iter().sum::<f64>();
    for i in 0..P {
        ro[i] = r[i].iter().sum();
        for j in i..P {
            go[i][j] = g[i][j].iter().sum();
        }
    }
    for k in full..n {
        let z = &zs[k * D..k * D + D];
        let wk = w[k];
        let mut x = [1.0; P];
        x[1..].copy_from_slice(z);
        swo += wk;
        for i in 0..P {
            let xi = wk * x[i];
            ro[i] += xi * y[k];
            for j in i..P {
                go[i][j] += xi * x[j];
            }
        }
    }
    (go, ro, swo)
}

#[allow(clippy::too_many_arguments)]
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn trial_loss<const D: usize, const P: usize>(
    zs: &[f64],
    y: &[f64],
    mu_p: &[f64],
    s: &[f64],
    num: &[f64],
    mu_a: &[f64],
    mu_b: &[f64],
    va: &[f64; P],
    vb: &[f64; P],
    vp: &[f64; P],
) -> f64 {
    let err = |n: usize| {
        let z = &zs[n * D..n * D + D];
        let (mut ya, mut yb, mut yp) = (va[0], vb[0], vp[0]);
        for j in 0..D {
            ya += va[j + 1] * z[j];
            yb += vb[j + 1] * z[j];
            yp += vp[j + 1] * z[j];
        }
        let (ma, mb) = (mu_a[n], mu_b[n]);
        let yhat = (num[n] - mu_p[n] * yp + ma * ya + mb * yb) / (s[n] - mu_p[n] + ma + mb);
        let e = y[n] - yhat;
        e * e
    };
    let mut acc = [0.0; 4];
    let full = y.len() / 4 * 4;
    for base in (0..full).step_by(4) {
        for l in 0..4 {
            acc[l] += err(base + l);
        }
    }
    let tail: f64 = (full..y.len()).map(err).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// After a split: S += μ_a + μ_b − μ_p, Σμŷ likewise, and the new squared errors.
#[allow(clippy::too_many_arguments)]
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn update_sums(zs: &[f64], d: usize, y: &[f64], mu: [&[f64]; 3], w: [&[f64]; 3], s: &mut [f64], num: &mut [f64], e2: &mut [f64]) {
    let local = |w: &[f64], z: &[f64]| {
        let mut v = w[0];
        for j in 0..z.len() {
            v += w[j + 1] * z[j];
        }
        v
    };
    for k in 0..y.len() {
        let z = &zs[k * d..k * d + d];
        s[k] += mu[0][k] + mu[1][k] - mu[2][k];
        num[k] += mu[0][k] * local(w[0], z) + mu[1][k] * local(w[1], z) - mu[2][k] * local(w[2], z);
        e2[k] = (y[k] - num[k] / s[k]).powi(2);
    }
}

struct Trial {
    loss: f64,
    leaves: [Leaf; 2],
    mus: [Vec<f64>; 2],
}

impl ValidLolimotParams {
    pub fn max_models(&self) -> usize {
        self.0.max_models
    }
    pub fn k_sigma(&self) -> f64 {
        self.0.k_sigma
    }

    pub fn fit(&self, data: &Dataset, validation: Option<&Dataset>) -> Result<Fitted, LolimotError> {
        self.fit_with_progress(data, validation, |_| {})
    }

    /// `progress(models)` is called after each split.
    pub fn fit_with_progress(
        &self,
        data: &Dataset,
        validation: Option<&Dataset>,
        mut progress: impl FnMut(usize),
    ) -> Result<Fitted, LolimotError> {
        data.check()?;
        if let Some(v) = validation {
            v.check()?;
            if v.x.len() != data.x.len() {
                return Err(LolimotError::Length { input: v.x.len(), got: v.x.len(), expected: data.x.len() });
            }
        }
        let p = &self.0;
        let d = data.x.len();
        let n = data.y.len();
        let mut lo = vec![0.0; d];
        let mut hi = vec![0.0; d];
        for j in 0..d {
            let (mn, mx) = data.x[j].iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
            if !(mx > mn) {
                return Err(LolimotError::ConstantInput { input: j, name: data.name(j) });
            }
            lo[j] = mn;
            hi[j] = mx;
        }
        let mut z = vec![0.0; n * d];
        for k in 0..n {
            for j in 0..d {
                z[k * d + j] = (data.x[j][k] - lo[j]) / (hi[j] - lo[j]);
            }
        }
        let tr = Trainer { d, n, z, y: data.y, k: p.k_sigma, ridge: p.ridge };
        let var = {
            let mean = data.y.iter().sum::<f64>() / n as f64;
            data.y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64
        };

        // One model over the whole box.
        let mut root = Leaf { lo: vec![0.0; d], hi: vec![1.0; d], w: vec![0.0; d + 1], splittable: true };
        let mut g = Gram::new(d);
        for k in 0..n {
            g.add(tr.row(k), data.y[k], 1.0);
        }
        root.w = g.solve(p.ridge);
        let mut leaves = vec![root];
        let mut mus: Vec<Vec<f64>> = vec![Vec::new()];
        {
            let (c, s) = leaves[0].centre_sigma(p.k_sigma);
            tr.gauss(&c, &s, &mut mus[0]);
        }
        let mut s = vec![0.0; n];
        let mut num = vec![0.0; n];
        let mut err2 = vec![0.0; n];
        let refresh = |leaves: &[Leaf], mus: &[Vec<f64>], s: &mut [f64], num: &mut [f64], err2: &mut [f64]| {
            s.par_iter_mut().zip(num.par_iter_mut()).zip(err2.par_iter_mut()).enumerate().with_min_len(4096).for_each(
                |(k, ((s, num), e2))| {
                    let z = tr.row(k);
                    let (mut ss, mut nn) = (0.0, 0.0);
                    for (leaf, mu) in leaves.iter().zip(mus) {
                        ss += mu[k];
                        nn += mu[k] * Trainer::local(&leaf.w, z);
                    }
                    *s = ss;
                    *num = nn;
                    *e2 = (data.y[k] - nn / ss).powi(2);
                },
            );
        };
        refresh(&leaves, &mus, &mut s, &mut num, &mut err2);

        let make_model = |leaves: &[Leaf]| -> LoliModel {
            let locals = leaves
                .iter()
                .map(|l| {
                    let (centre, sigma) = l.centre_sigma(p.k_sigma);
                    LocalModel { centre, sigma, weights: l.w.clone() }
                })
                .collect();
            LoliModel::new(lo.clone(), hi.clone(), locals).expect("trainer builds consistent models")
        };
        let mut history = Vec::new();
        let mut snapshots: Vec<Vec<Leaf>> = Vec::new();
        let record = |leaves: &[Leaf], mus: &[Vec<f64>], s: &[f64], err2: &[f64], history: &mut Vec<HistoryEntry>| {
            let sse: f64 = err2.iter().sum();
            let nrmse_train = (sse / n as f64 / var).sqrt();
            let nrmse_validation = validation.map(|v| {
                let m = make_model(leaves);
                nrmse(v.y, &predict(&m, &v.x))
            });
            let aicc = (p.termination == Termination::Aicc).then(|| {
                let pe = tr_effective_parameters(&tr, leaves, mus, s, p.ridge);
                let nf = n as f64;
                nf * (sse / nf).max(1e-300).ln() + 2.0 * pe + 2.0 * pe * (pe + 1.0) / (nf - pe - 1.0).max(1.0)
            });
            history.push(HistoryEntry { models: leaves.len(), nrmse_train, nrmse_validation, aicc });
        };
        record(&leaves, &mus, &s, &err2, &mut history);
        snapshots.push(leaves.clone());
        progress(1);

        while leaves.len() < p.max_models {
            // Local losses Σ Φ_i e².
            let w: Vec<f64> = (0..n).map(|k| err2[k] / s[k]).collect();
            let local_loss: Vec<f64> = leaves
                .par_iter()
                .zip(mus.par_iter())
                .map(|(leaf, mu)| if leaf.splittable { dot(mu, &w) } else { -1.0 })
                .collect();
            let worst = local_loss
                .iter()
                .enumerate()
                .filter(|(_, l)| **l >= 0.0)
                .max_by(|a, b| a.1.partial_cmp(b.1).unwrap())
                .map(|(i, _)| i);
            let Some(worst) = worst else { break };
            let best = (0..d)
                .into_par_iter()
                .filter_map(|dim| tr.try_split(&leaves[worst], &mus[worst], &s, &num, dim))
                .min_by(|a, b| a.loss.partial_cmp(&b.loss).unwrap());
            let Some(Trial { leaves: [a, b], mus: [mu_a, mu_b], .. }) = best else {
                leaves[worst].splittable = false;
                continue;
            };
            // Only the parent and its two children change: update the per-point sums.
            {
                let (parent, mu_p) = (&leaves[worst], &mus[worst]);
                const CH: usize = 8192;
                s.par_chunks_mut(CH).zip(num.par_chunks_mut(CH)).zip(err2.par_chunks_mut(CH)).enumerate().for_each(
                    |(c, ((s, num), e2))| {
                        let r = c * CH..c * CH + s.len();
                        update_sums(
                            &tr.z[r.start * d..r.end * d],
                            d,
                            &data.y[r.clone()],
                            [&mu_a[r.clone()], &mu_b[r.clone()], &mu_p[r.clone()]],
                            [&a.w, &b.w, &parent.w],
                            s,
                            num,
                            e2,
                        );
                    },
                );
            }
            leaves[worst] = a;
            mus[worst] = mu_a;
            leaves.push(b);
            mus.push(mu_b);
            record(&leaves, &mus, &s, &err2, &mut history);
            snapshots.push(leaves.clone());
            progress(leaves.len());
        }

        let pick = match p.termination {
            Termination::MaxModels => history.len() - 1,
            Termination::Aicc => argmin(history.iter().map(|h| h.aicc.unwrap_or(f64::INFINITY))),
            Termination::Validation => match validation {
                Some(_) => argmin(history.iter().map(|h| h.nrmse_validation.unwrap_or(f64::INFINITY))),
                None => history.len() - 1,
            },
        };
        Ok(Fitted { model: make_model(&snapshots[pick]), history, k_sigma: p.k_sigma })
    }
}

fn argmin(it: impl Iterator<Item = f64>) -> usize {
    it.enumerate().fold((0, f64::INFINITY), |(bi, bv), (i, v)| if v < bv { (i, v) } else { (bi, bv) }).0
}

/// Σ_i tr((XᵀQ_iX + R)⁻¹ XᵀQ_i²X): the trace of the global smoother matrix (LMN-Tool's
/// effective number of parameters).
fn tr_effective_parameters(tr: &Trainer, leaves: &[Leaf], mus: &[Vec<f64>], s: &[f64], ridge: f64) -> f64 {
    let d = tr.d;
    let p = d + 1;
    leaves
        .par_iter()
        .zip(mus.par_iter())
        .map(|(_, mu)| {
            let mut g1 = Gram::new(d);
            let mut g2 = Gram::new(d);
            for k in 0..tr.n {
                let phi = mu[k] / s[k];
                g1.add(tr.row(k), 0.0, phi);
                g2.add(tr.row(k), 0.0, phi * phi);
            }
            let full = |g: &Gram| DMatrix::<f64>::from_fn(p, p, |a, b| if a <= b { g.g[a * p + b] } else { g.g[b * p + a] });
            let mut a = full(&g1);
            for j in 1..p {
                a[(j, j)] += ridge * g1.sw.max(1e-300);
            }
            match a.clone().cholesky() {
                Some(ch) => (ch.solve(&full(&g2))).trace(),
                None => p as f64,
            }
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn fast_exp_is_accurate_to_a_few_ulp() {
        let mut worst: f64 = 0.0;
        for i in 0..200_000 {
            let x = -700.0 * i as f64 / 200_000.0;
            let (a, b) = (exp_neg(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 1e-15, "{worst}");
        assert_eq!(exp_neg(0.0), 1.0);
        assert_eq!(exp_neg(-1e6), exp_neg(-700.0));
    }

    #[test]
    fn rejects_bad_hyperparameters_before_fitting() {
        assert_eq!(LolimotParams::new().max_models(0).check().unwrap_err(), LolimotError::InvalidMaxModels(0));
        assert_eq!(LolimotParams::new().k_sigma(-1.0).check().unwrap_err(), LolimotError::InvalidKSigma(-1.0));
        assert!(matches!(LolimotParams::new().ridge(f64::NAN).check().unwrap_err(), LolimotError::InvalidRidge(_)));
    }

    #[test]
    fn one_model_equals_ordinary_least_squares() {
        // y = 3 + 2 x0 − x1 + noise-free: one local model recovers it exactly in physical units.
        let n = 500;
        let x0: Vec<f64> = (0..n).map(|k| (k as f64 * 0.37).sin()).collect();
        let x1: Vec<f64> = (0..n).map(|k| (k as f64 * 0.11).cos() * 5.0).collect();
        let y: Vec<f64> = x0.iter().zip(&x1).map(|(a, b)| 3.0 + 2.0 * a - b).collect();
        let ds = Dataset::new(vec!["x0".into(), "x1".into()], vec![&x0, &x1], &y);
        let f = LolimotParams::new().max_models(1).ridge(0.0).check().unwrap().fit(&ds, None).unwrap();
        let mut g = [0.0; 2];
        let y0 = f.model().eval_grad(&[0.2, 1.0], &mut g);
        assert_relative_eq!(y0, 3.0 + 0.4 - 1.0, epsilon = 1e-9);
        assert_relative_eq!(g[0], 2.0, epsilon = 1e-9);
        assert_relative_eq!(g[1], -1.0, epsilon = 1e-9);
    }

    #[test]
    fn weighted_least_squares_matches_a_direct_qr_solve() {
        let n = 300;
        let z: Vec<f64> = (0..n).map(|k| k as f64 / n as f64).collect();
        let y: Vec<f64> = z.iter().map(|z| (6.0 * z).sin() + 0.1 * z * z).collect();
        let w: Vec<f64> = z.iter().map(|z| (-((z - 0.3) / 0.2f64).powi(2)).exp()).collect();
        let mut g = Gram::new(1);
        for k in 0..n {
            g.add(&[z[k]], y[k], w[k]);
        }
        let ours = g.solve(0.0);
        // √w-weighted rows, solved by QR: minimises Σ w e².
        let a = DMatrix::from_fn(n, 2, |r, c| w[r].sqrt() * if c == 0 { 1.0 } else { z[r] });
        let b = DVector::from_fn(n, |r, _| w[r].sqrt() * y[r]);
        let qr = a.qr();
        let sol = qr.r().solve_upper_triangular(&(qr.q().transpose() * b)).unwrap();
        assert_relative_eq!(ours[0], sol[0], epsilon = 1e-9);
        assert_relative_eq!(ours[1], sol[1], epsilon = 1e-9);
    }

    #[test]
    fn finds_the_kink_of_a_piecewise_linear_function() {
        // y = |x0 − 0.5| depends on x0 only: every split must be along x0, the first at its kink.
        let n = 4000;
        let x0: Vec<f64> = (0..n).map(|k| ((k * 7919) % n) as f64 / n as f64).collect();
        let x1: Vec<f64> = (0..n).map(|k| ((k * 104729) % n) as f64 / n as f64).collect();
        let y: Vec<f64> = x0.iter().map(|x| (x - 0.5).abs()).collect();
        let ds = Dataset::new(vec!["x0".into(), "x1".into()], vec![&x0, &x1], &y);
        let f = LolimotParams::new().max_models(2).check().unwrap().fit(&ds, None).unwrap();
        let locals = f.model().locals();
        let mut c0: Vec<f64> = locals.iter().map(|m| m.centre[0]).collect();
        c0.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert_relative_eq!(c0[0], 0.25, epsilon = 0.01);
        assert_relative_eq!(c0[1], 0.75, epsilon = 0.01);
        assert!(locals.iter().all(|m| (m.centre[1] - 0.5).abs() < 1e-9), "no split along x1");
        // Slopes ≈ ∓1 on either side.
        let mut g = [0.0; 2];
        f.model().eval_grad(&[0.1, 0.5], &mut g);
        assert!(g[0] < -0.8 && g[1].abs() < 0.05, "{g:?}");
        f.model().eval_grad(&[0.9, 0.5], &mut g);
        assert!(g[0] > 0.8, "{g:?}");
        // More models: the error falls by an order of magnitude.
        let f = LolimotParams::new().max_models(8).check().unwrap().fit(&ds, None).unwrap();
        let h = f.history();
        assert_eq!(h.len(), 8);
        assert!(h[7].nrmse_train < 0.1 * h[0].nrmse_train, "{h:?}");
    }

    #[test]
    fn recovers_a_piecewise_linear_function_in_two_inputs() {
        // Continuous, with kinks along x1 at 0.5 and along x0 at 0.25: the tree must find both.
        let n = 6000;
        let x0: Vec<f64> = (0..n).map(|k| ((k * 7919) % n) as f64 / n as f64).collect();
        let x1: Vec<f64> = (0..n).map(|k| ((k * 104729 + 17) % n) as f64 / n as f64).collect();
        let f = |a: f64, b: f64| a + 2.0 * (b - 0.5).max(0.0) - 3.0 * (0.25 - a).max(0.0);
        let y: Vec<f64> = x0.iter().zip(&x1).map(|(a, b)| f(*a, *b)).collect();
        let ds = Dataset::new(vec!["x0".into(), "x1".into()], vec![&x0, &x1], &y);
        let fit = LolimotParams::new().max_models(12).check().unwrap().fit(&ds, None).unwrap();
        assert!(fit.history()[11].nrmse_train < 0.05, "{:?}", fit.history().last());
        // Far from the kinks the model is close to the local planes (range of y ≈ 2).
        for (a, b) in [(0.1, 0.15), (0.1, 0.85), (0.85, 0.85), (0.85, 0.15)] {
            assert_relative_eq!(fit.model().eval(&[a, b]), f(a, b), epsilon = 0.05);
        }
        let splits_x1 = fit.model().locals().iter().filter(|m| (m.centre[1] - 0.5).abs() > 1e-9).count();
        let splits_x0 = fit.model().locals().iter().filter(|m| (m.centre[0] - 0.5).abs() > 1e-9).count();
        assert!(splits_x1 > 0 && splits_x0 > 0);
    }

    #[test]
    fn aicc_and_validation_termination_pick_from_history() {
        let n = 2000;
        let x: Vec<f64> = (0..n).map(|k| k as f64 / n as f64).collect();
        let y: Vec<f64> = x.iter().map(|x| (8.0 * x).sin()).collect();
        let ds = Dataset::new(vec!["x".into()], vec![&x], &y);
        let f = LolimotParams::new().max_models(15).termination(Termination::Aicc).check().unwrap().fit(&ds, None).unwrap();
        let best = f.history().iter().map(|h| h.aicc.unwrap()).fold(f64::INFINITY, f64::min);
        let chosen = f.history().iter().find(|h| h.models == f.model().n_models()).unwrap();
        assert_eq!(chosen.aicc.unwrap(), best);
        let f = LolimotParams::new().max_models(15).termination(Termination::Validation).check().unwrap().fit(&ds, Some(&ds)).unwrap();
        let chosen = f.history().iter().find(|h| h.models == f.model().n_models()).unwrap();
        let best = f.history().iter().map(|h| h.nrmse_validation.unwrap()).fold(f64::INFINITY, f64::min);
        assert_eq!(chosen.nrmse_validation.unwrap(), best);
    }

    #[test]
    fn data_errors_name_the_input() {
        let x = vec![1.0; 100];
        let y: Vec<f64> = (0..100).map(|k| k as f64).collect();
        let ds = Dataset::new(vec!["v".into()], vec![&x], &y);
        let e = LolimotParams::new().check().unwrap().fit(&ds, None).unwrap_err();
        assert_eq!(e.to_string(), "input 0 ('v') is constant over the training data: it cannot be scaled");
        let mut x2 = y.clone();
        x2[42] = f64::NAN;
        let ds = Dataset::new(vec!["a".into()], vec![&x2], &y);
        let e = LolimotParams::new().check().unwrap().fit(&ds, None).unwrap_err();
        assert!(e.to_string().contains("sample 42"));
    }
}
