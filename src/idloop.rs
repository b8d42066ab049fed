//! placeholder
use crate::pipeline::Prepared;
use std::path::Path;
pub const DEFAULT_MIN_GAIN: f64 = 0.05;
#[derive(Default)]
pub struct LoopOptions { pub models: usize, pub min_gain: f64 }
pub struct LoopReport { pub json: serde_json::Value, pub summary: String }
pub fn run(_d: &Prepared, _v: Option<&Prepared>, _o: &LoopOptions, _r: &Path) -> anyhow::Result<LoopReport> { anyhow::bail!("todo") }
