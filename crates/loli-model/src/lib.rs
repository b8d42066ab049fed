//! The LOLI damper as pure, safe math: what a trained damper is and how it is evaluated, with
//! nothing of FMI, training or plotting.
//!
//! - [`model`]: local affine models blended by normalized Gaussians, with the exact gradient;
//! - [`params`]: the swappable parameter file (JSON) and the checked [`params::Damper`];
//! - [`features`]: the model inputs (v, a, l, energy, `Y:lowpass(8ms)` …), causal and streaming,
//!   the one implementation shared by training and the FMUs;
//! - [`newton`]: a safeguarded scalar Newton solver that knows only a residual;
//! - [`quarter_car`]: the seed's quarter car with the implicit relative acceleration;
//! - [`ride`]: comfort (ISO 2631-1 W_k), road-holding and travel figures accumulated over a run;
//! - [`wellposed`]: a certified bound of its well-posedness margin over the whole model box.

pub mod features;
pub mod line;
pub mod model;
pub mod newton;
pub mod params;
pub mod quarter_car;
pub mod ride;
pub mod wellposed;
