//! Hyper-parameters: an unchecked builder, checked once before any fit.

use crate::LolimotError;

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
    pub(crate) max_models: usize,
    pub(crate) k_sigma: f64,
    pub(crate) ridge: f64,
    pub(crate) termination: Termination,
}

#[derive(Debug, Clone)]
pub struct ValidLolimotParams(pub(crate) LolimotParams);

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

impl ValidLolimotParams {
    pub fn max_models(&self) -> usize {
        self.0.max_models
    }
    pub fn k_sigma(&self) -> f64 {
        self.0.k_sigma
    }
}
