//! The data a fit sees: input columns in physical units and the measured output.

use crate::LolimotError;
use loli_model::model::MAX_INPUTS;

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
    pub(crate) fn check(&self) -> Result<(), LolimotError> {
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
    pub(crate) fn name(&self, j: usize) -> String {
        self.names.get(j).cloned().unwrap_or_else(|| format!("x{j}"))
    }
}
