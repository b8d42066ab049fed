//! LOLIMOT (Nelles): local linear model tree training.
//!
//! linfa-style: [`LolimotParams`] (unchecked builder) → [`LolimotParams::check`] →
//! [`ValidLolimotParams::fit`] → [`Fitted`] (the model and the training history).
//! The trained model is a [`loli_model::model::LoliModel`], the type the FMUs evaluate.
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
//! a trial split only computes the two new Gaussians; the chosen split's validities are kept,
//! not recomputed. A child's validity is its parent's times a factor in the halved input alone.
//! Halvings whose halves would hold fewer than P samples are not tried. The points are cut into
//! fixed chunks that the threads share; per chunk, one pass builds the children's validities
//! and the normal equations of every trial at once (one matrix product of the 2·D children's
//! weights with the points' terms), a second the trial losses, and after the split one pass
//! updates the sums together with every local loss. The point loops are in `kernels`, in SIMD
//! vectors of the width the CPU has.

mod dataset;
mod error;
mod hyperparams;
mod kernels;
pub mod metrics;
mod trainer;

pub use dataset::Dataset;
pub use error::LolimotError;
pub use hyperparams::{LolimotParams, Termination, ValidLolimotParams};
pub use metrics::nrmse;
pub use trainer::{predict, Fitted, HistoryEntry};
