//! The LOLI model: local affine models blended by normalized Gaussian validity functions.
//!
//! y = Σ_i Φ_i(z)·(w_i0 + Σ_j w_ij·z_j),  Φ_i = μ_i / Σ_k μ_k,
//! μ_i = exp(−½ Σ_j ((z_j − c_ij)/σ_ij)²),  z_j = (x_j − lo_j)/(hi_j − lo_j).
//!
//! Everything is stored in the scaled coordinates z ∈ [0, 1]^D of the training box.
//!
//! **Extrapolation policy** (as Nelles' LMN-Tool): outside the training box the validity functions
//! are evaluated at the input clamped to the box, while the local affine models see the true input.
//! The model therefore continues linearly with the slopes of the border models, and the
//! normalization cannot underflow: every point of the box lies inside one model's rectangle,
//! where its μ is at least exp(−½·D·(0.5/k_σ)²). The exponents are shifted by their maximum as
//! well (log-sum-exp), so even a hand-made file with tiny widths stays finite.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Inputs beyond this are refused; it lets evaluation run on the stack without allocation.
pub const MAX_INPUTS: usize = 8;
/// Validity widths, in scaled coordinates, that a parameter file may hold: narrower ones make
/// 1/σ² overflow, wider ones a constant validity that ignores its input.
pub const MIN_SIGMA: f64 = 1e-9;
pub const MAX_SIGMA: f64 = 1e6;

#[derive(Debug, Error, PartialEq)]
pub enum ModelError {
    #[error("the model has no inputs")]
    NoInputs,
    #[error("the model has {0} inputs, at most {MAX_INPUTS} are supported")]
    TooManyInputs(usize),
    #[error("the model has no local models")]
    NoLocalModels,
    #[error("input {input}: the scaling box [{lo}, {hi}] is empty, not finite, or too wide to scale (hi − lo must be finite and > 0)")]
    BadBox { input: usize, lo: f64, hi: f64 },
    #[error("local model {model}: sigma[{input}] = {sigma:e} is outside [{MIN_SIGMA:e}, {MAX_SIGMA:e}] of the box: its validity would underflow or be flat")]
    BadSigma { model: usize, input: usize, sigma: f64 },
    #[error("local model {model}: {what} has {got} values, expected {expected}")]
    Shape { model: usize, what: &'static str, got: usize, expected: usize },
    #[error("local model {model}: {what} must be finite{extra}")]
    NotFinite { model: usize, what: &'static str, extra: &'static str },
}

/// One local model: its validity centre and width and its affine weights, in scaled coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalModel {
    pub centre: Vec<f64>,
    pub sigma: Vec<f64>,
    /// w_0 (offset) first, then one slope per input.
    pub weights: Vec<f64>,
}

#[derive(Debug, Clone)]
pub struct LoliModel {
    /// this model's identity (clones share it, a model built again gets another): what a
    /// [`crate::line::Line`] keys the sums it keeps from solve to solve by
    id: u64,
    lo: Vec<f64>,
    hi: Vec<f64>,
    locals: Vec<LocalModel>,
    // Flattened copies for the hot path.
    c: Vec<f64>,
    inv_s2: Vec<f64>,
    w: Vec<f64>,
    /// per input: the local models grouped by their Gaussian along it
    groups: Vec<Grouping>,
}

/// Local models that share their Gaussian along one input (the same centre and width there:
/// siblings of a split along another input). Along that input their relative validities are
/// constant, so on a line along it they blend into one affine model exactly.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Grouping {
    /// per group: centre and 1/σ² along the input (scaled), and where its members start in the
    /// columns below (one past the last group: the number of models)
    pub c: Vec<f64>,
    pub is2: Vec<f64>,
    pub start: Vec<usize>,
    /// the models' centres, 1/σ² and weights, input-major (a column of [`Grouping::stride`]
    /// per input or weight, the models in group order and members in model order, so every sum
    /// adds in the order it always did, padded with zeros to whole [`LANES`]): the columns a
    /// line gathers its live members from
    pub stride: usize,
    pub cols_c: Vec<f64>,
    pub cols_is2: Vec<f64>,
    pub cols_w: Vec<f64>,
}

/// The columns' padding (whole vectors of the widest machine).
pub(crate) const LANES: usize = 8;

impl Grouping {
    fn along(c: &[f64], inv_s2: &[f64], w: &[f64], d: usize, a: usize) -> Grouping {
        let n = c.len() / d;
        let key = |i: usize| (c[i * d + a].to_bits(), inv_s2[i * d + a].to_bits());
        // stable: members keep their model order within a group
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&i| key(i));
        let stride = n.div_ceil(LANES) * LANES;
        let (cols, wcols) = (vec![0.0; stride * d], vec![0.0; stride * (d + 1)]);
        let mut g =
            Grouping { c: Vec::new(), is2: Vec::new(), start: Vec::new(), stride, cols_c: cols.clone(), cols_is2: cols, cols_w: wcols };
        let mut last = None;
        for (r, &i) in order.iter().enumerate() {
            if last != Some(key(i)) {
                last = Some(key(i));
                g.c.push(c[i * d + a]);
                g.is2.push(inv_s2[i * d + a]);
                g.start.push(r);
            }
            for j in 0..d {
                g.cols_c[j * stride + r] = c[i * d + j];
                g.cols_is2[j * stride + r] = inv_s2[i * d + j];
            }
            for j in 0..=d {
                g.cols_w[j * stride + r] = w[i * (d + 1) + j];
            }
        }
        g.start.push(n);
        g
    }
}

/// Models are equal when they are the same model, whatever their identities.
impl PartialEq for LoliModel {
    fn eq(&self, other: &Self) -> bool {
        self.lo == other.lo && self.hi == other.hi && self.locals == other.locals
    }
}

impl LoliModel {
    /// Checks shapes and values once, so evaluation never has to.
    pub fn new(lo: Vec<f64>, hi: Vec<f64>, locals: Vec<LocalModel>) -> Result<Self, ModelError> {
        let d = lo.len();
        if d == 0 {
            return Err(ModelError::NoInputs);
        }
        if d > MAX_INPUTS {
            return Err(ModelError::TooManyInputs(d));
        }
        if hi.len() != d {
            return Err(ModelError::Shape { model: 0, what: "box upper bound", got: hi.len(), expected: d });
        }
        for j in 0..d {
            if !(lo[j].is_finite() && hi[j].is_finite() && hi[j] > lo[j] && (hi[j] - lo[j]).is_finite()) {
                return Err(ModelError::BadBox { input: j, lo: lo[j], hi: hi[j] });
            }
        }
        if locals.is_empty() {
            return Err(ModelError::NoLocalModels);
        }
        let (mut c, mut inv_s2, mut w) = (Vec::new(), Vec::new(), Vec::new());
        for (i, m) in locals.iter().enumerate() {
            for (what, got, expected) in [("centre", m.centre.len(), d), ("sigma", m.sigma.len(), d), ("weights", m.weights.len(), d + 1)] {
                if got != expected {
                    return Err(ModelError::Shape { model: i, what, got, expected });
                }
            }
            if m.centre.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::NotFinite { model: i, what: "centre", extra: "" });
            }
            if m.weights.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::NotFinite { model: i, what: "weights", extra: "" });
            }
            if m.sigma.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(ModelError::NotFinite { model: i, what: "sigma", extra: " and > 0" });
            }
            if let Some((j, &s)) = m.sigma.iter().enumerate().find(|(_, s)| !(MIN_SIGMA..=MAX_SIGMA).contains(*s)) {
                return Err(ModelError::BadSigma { model: i, input: j, sigma: s });
            }
            c.extend_from_slice(&m.centre);
            inv_s2.extend(m.sigma.iter().map(|s| 1.0 / (s * s)));
            w.extend_from_slice(&m.weights);
        }
        let groups = (0..d).map(|a| Grouping::along(&c, &inv_s2, &w, d, a)).collect();
        static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let id = NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Ok(Self { id, lo, hi, locals, c, inv_s2, w, groups })
    }

    pub(crate) fn id(&self) -> u64 {
        self.id
    }

    pub fn n_inputs(&self) -> usize {
        self.lo.len()
    }
    pub fn n_models(&self) -> usize {
        self.locals.len()
    }
    pub fn lo(&self) -> &[f64] {
        &self.lo
    }
    pub fn hi(&self) -> &[f64] {
        &self.hi
    }
    pub fn locals(&self) -> &[LocalModel] {
        &self.locals
    }
    /// The local models grouped by their Gaussian along input `a`.
    pub(crate) fn grouping(&self, a: usize) -> &Grouping {
        &self.groups[a]
    }
    /// Index of the first input outside the training box, if any.
    pub fn first_outside(&self, x: &[f64]) -> Option<usize> {
        (0..self.n_inputs()).find(|&j| !(x[j] >= self.lo[j] && x[j] <= self.hi[j]))
    }

    pub fn eval(&self, x: &[f64]) -> f64 {
        self.eval_impl(x, None)
    }

    /// Output and the exact gradient ∂y/∂x (physical units), including the ∂Φ/∂x terms.
    pub fn eval_grad(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        self.eval_impl(x, Some(grad))
    }

    fn eval_impl(&self, x: &[f64], grad: Option<&mut [f64]>) -> f64 {
        let d = self.n_inputs();
        debug_assert_eq!(x.len(), d);
        let mut z = [0.0; MAX_INPUTS];
        let mut zc = [0.0; MAX_INPUTS];
        let mut inside = [true; MAX_INPUTS];
        for j in 0..d {
            z[j] = (x[j] - self.lo[j]) / (self.hi[j] - self.lo[j]);
            zc[j] = z[j].clamp(0.0, 1.0);
            inside[j] = z[j] == zc[j];
        }
        let exponent = |i: usize| -> f64 {
            let c = &self.c[i * d..(i + 1) * d];
            let s = &self.inv_s2[i * d..(i + 1) * d];
            let mut e = 0.0;
            for j in 0..d {
                let dz = zc[j] - c[j];
                e += dz * dz * s[j];
            }
            -0.5 * e
        };
        let m = self.n_models();
        let mut emax = f64::NEG_INFINITY;
        for i in 0..m {
            emax = emax.max(exponent(i));
        }
        let (mut s, mut num) = (0.0, 0.0);
        let mut a = [0.0; MAX_INPUTS];
        let mut b = [0.0; MAX_INPUTS];
        let mut cc = [0.0; MAX_INPUTS];
        let want_grad = grad.is_some();
        for i in 0..m {
            let mu = (exponent(i) - emax).exp();
            let w = &self.w[i * (d + 1)..(i + 1) * (d + 1)];
            let mut yi = w[0];
            for j in 0..d {
                yi += w[j + 1] * z[j];
            }
            s += mu;
            num += mu * yi;
            if want_grad {
                let c = &self.c[i * d..(i + 1) * d];
                let is2 = &self.inv_s2[i * d..(i + 1) * d];
                for j in 0..d {
                    a[j] += mu * w[j + 1];
                    if inside[j] {
                        let g = -(zc[j] - c[j]) * is2[j];
                        b[j] += mu * g * yi;
                        cc[j] += mu * g;
                    }
                }
            }
        }
        let y = num / s;
        if let Some(grad) = grad {
            for j in 0..d {
                grad[j] = (a[j] + b[j] - y * cc[j]) / s / (self.hi[j] - self.lo[j]);
            }
        }
        y
    }

    /// Normalized validities Φ_i(x) (for reports and tests).
    pub fn validities(&self, x: &[f64]) -> Vec<f64> {
        let d = self.n_inputs();
        let zc: Vec<f64> = (0..d).map(|j| ((x[j] - self.lo[j]) / (self.hi[j] - self.lo[j])).clamp(0.0, 1.0)).collect();
        let e: Vec<f64> = (0..self.n_models())
            .map(|i| -0.5 * (0..d).map(|j| (zc[j] - self.c[i * d + j]).powi(2) * self.inv_s2[i * d + j]).sum::<f64>())
            .collect();
        let emax = e.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let mu: Vec<f64> = e.iter().map(|e| (e - emax).exp()).collect();
        let s: f64 = mu.iter().sum();
        mu.iter().map(|m| m / s).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    pub(crate) fn two_input_model() -> LoliModel {
        let locals = vec![
            LocalModel { centre: vec![0.25, 0.5], sigma: vec![0.5 / 3.0, 1.0 / 3.0], weights: vec![1.0, 2.0, -1.0] },
            LocalModel { centre: vec![0.75, 0.25], sigma: vec![0.5 / 3.0, 0.5 / 3.0], weights: vec![-0.5, 4.0, 0.5] },
            LocalModel { centre: vec![0.75, 0.75], sigma: vec![0.5 / 3.0, 0.5 / 3.0], weights: vec![0.3, -1.0, 3.0] },
        ];
        LoliModel::new(vec![-1.0, -10.0], vec![1.0, 10.0], locals).unwrap()
    }

    #[test]
    fn gradient_matches_central_differences() {
        let m = two_input_model();
        for x in [[0.1, 2.0], [-0.7, -8.0], [0.9, 9.5], [0.0, 0.0], [1.5, -12.0]] {
            let mut g = [0.0; 2];
            let y = m.eval_grad(&x, &mut g);
            assert_relative_eq!(y, m.eval(&x), epsilon = 1e-14);
            for j in 0..2 {
                let h = 1e-6 * (m.hi()[j] - m.lo()[j]);
                let (mut xp, mut xm) = (x, x);
                xp[j] += h;
                xm[j] -= h;
                let fd = (m.eval(&xp) - m.eval(&xm)) / (2.0 * h);
                assert_relative_eq!(g[j], fd, epsilon = 1e-6, max_relative = 1e-6);
            }
        }
    }

    #[test]
    fn single_model_is_affine_in_physical_units() {
        let m = LoliModel::new(
            vec![0.0, 0.0],
            vec![2.0, 4.0],
            vec![LocalModel { centre: vec![0.5, 0.5], sigma: vec![0.3, 0.3], weights: vec![1.0, 2.0, 4.0] }],
        )
        .unwrap();
        // z = (x/2, x/4): y = 1 + x0 + x1.
        let mut g = [0.0; 2];
        assert_relative_eq!(m.eval_grad(&[0.5, 1.0], &mut g), 2.5, epsilon = 1e-14);
        assert_relative_eq!(g[0], 1.0, epsilon = 1e-14);
        assert_relative_eq!(g[1], 1.0, epsilon = 1e-14);
        // Far outside: still affine, still finite.
        assert_relative_eq!(m.eval(&[1e6, -1e6]), 1.0 + 1e6 - 1e6, epsilon = 1e-6);
    }

    #[test]
    fn validities_sum_to_one_and_stay_finite_far_away() {
        let m = two_input_model();
        for x in [[0.0, 0.0], [1e9, -1e9], [-3.0, 40.0]] {
            let phi = m.validities(&x);
            assert_relative_eq!(phi.iter().sum::<f64>(), 1.0, epsilon = 1e-12);
            assert!(m.eval(&x).is_finite());
        }
        // Extremely narrow widths: log-sum-exp keeps the normalization finite.
        let narrow = LoliModel::new(
            vec![0.0],
            vec![1.0],
            vec![
                LocalModel { centre: vec![0.0], sigma: vec![1e-6], weights: vec![1.0, 0.0] },
                LocalModel { centre: vec![1.0], sigma: vec![1e-6], weights: vec![3.0, 0.0] },
            ],
        )
        .unwrap();
        assert!(narrow.eval(&[0.4]).is_finite());
        assert_relative_eq!(narrow.eval(&[0.4]), 1.0, epsilon = 1e-9);
    }

    #[test]
    fn bad_shapes_are_rejected_with_what_is_wrong() {
        let bad = LoliModel::new(vec![0.0], vec![1.0], vec![LocalModel { centre: vec![0.5], sigma: vec![0.3], weights: vec![1.0] }]);
        assert_eq!(bad.unwrap_err(), ModelError::Shape { model: 0, what: "weights", got: 1, expected: 2 });
        let bad = LoliModel::new(vec![1.0], vec![1.0], vec![]);
        assert!(matches!(bad.unwrap_err(), ModelError::BadBox { input: 0, .. }));
        let bad = LoliModel::new(vec![0.0], vec![1.0], vec![LocalModel { centre: vec![0.5], sigma: vec![0.0], weights: vec![1.0, 1.0] }]);
        assert!(bad.unwrap_err().to_string().contains("sigma must be finite and > 0"));
    }
}
