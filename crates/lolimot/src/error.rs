//! What can go wrong before or during a fit; every variant carries the bad value.

use loli_model::model::MAX_INPUTS;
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
    #[error("input {input} ('{name}') spans [{lo:e}, {hi:e}]: its range is not a number, so it cannot be scaled")]
    RangeOverflow { input: usize, name: String, lo: f64, hi: f64 },
    #[error("input {input} ('{name}') has a non-finite value at sample {sample}")]
    NonFinite { input: usize, name: String, sample: usize },
    #[error("the output has a non-finite value at sample {0}")]
    NonFiniteOutput(usize),
}
