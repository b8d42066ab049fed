//! The LOLI parameter file (JSON): what a trained damper is, in a form users can swap.
//!
//! ```json
//! {"format": "loli-damper", "version": 1,
//!  "inputs": [{"name": "v", "unit": "m/s", "lo": -1.2, "hi": 1.3}, ...],
//!  "output": {"name": "F", "unit": "N"},
//!  "k_sigma": 0.3333,
//!  "local_models": [{"centre": [..], "sigma": [..], "weights": [w0, w1, ..]}, ...],
//!  "provenance": {...}}
//! ```
//! `lo`/`hi` are the scaling (training) box; centres, widths and weights are in the scaled
//! coordinates z = (x − lo)/(hi − lo). An input named after a measured column (e.g. `Y`) is fed in
//! the FMUs from the input given by `fmu_input` (`u` for a control signal, `T` for a temperature).

use crate::features::{Base, Feature};
use crate::model::{LocalModel, LoliModel, ModelError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

pub const FORMAT: &str = "loli-damper";
pub const VERSION: u32 = 1;
/// FMU inputs that may carry an external signal.
pub const FMU_EXTERNAL_INPUTS: [&str; 2] = ["u", "T"];

/// The FMU input that feeds a measured column: `T` for a temperature (`T`, `temp…`, `T_…`),
/// `u` for anything else (a control or field signal).
pub fn fmu_input_for(column: &str) -> &'static str {
    let lower = column.to_ascii_lowercase();
    if lower == "t" || lower.starts_with("temp") || lower.starts_with("t_") {
        "T"
    } else {
        "u"
    }
}

#[derive(Debug, Error)]
pub enum ParamsError {
    #[error("{path}: cannot read: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a valid LOLI parameter file: {msg}")]
    Json { path: PathBuf, msg: String },
    #[error("{path}: format is '{got}', expected '{FORMAT}'")]
    Format { path: PathBuf, got: String },
    #[error("{path}: format version {got} is not supported (this build reads version {VERSION})")]
    Version { path: PathBuf, got: String },
    #[error("{path}: {msg}")]
    Invalid { path: PathBuf, msg: String },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputSpec {
    /// Feature name, e.g. `v`, `a`, `l`, `energy`, `Y:lowpass(2.5ms)`.
    pub name: String,
    pub unit: String,
    pub lo: f64,
    pub hi: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fmu_input: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputSpec {
    pub name: String,
    pub unit: String,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    #[serde(default)]
    pub data: Option<String>,
    #[serde(default)]
    pub created: Option<String>,
    #[serde(default)]
    pub command: Option<String>,
    #[serde(default)]
    pub nrmse_train: Option<f64>,
    #[serde(default)]
    pub nrmse_validation: Option<f64>,
    #[serde(default)]
    pub note: Option<String>,
    /// the differentiation window v and a were reconstructed with [ms] (`loli eval` reuses it)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_ms: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamsFile {
    pub format: String,
    pub version: u32,
    pub inputs: Vec<InputSpec>,
    pub output: OutputSpec,
    pub k_sigma: f64,
    pub local_models: Vec<LocalModel>,
    #[serde(default)]
    pub provenance: Provenance,
}

/// A loaded, checked damper: the model and what its inputs mean.
#[derive(Debug, Clone)]
pub struct Damper {
    pub model: LoliModel,
    pub features: Vec<Feature>,
    /// For each input: which FMU external input feeds it (index into FMU_EXTERNAL_INPUTS).
    pub fmu_ext: Vec<Option<usize>>,
    pub file: ParamsFile,
}

/// A 64-bit fingerprint folded to a non-negative 32-bit integer.
pub fn fold31(h: u64) -> i32 {
    ((h ^ (h >> 32)) & 0x7fff_ffff) as i32
}

impl ParamsFile {
    pub fn from_model(features: &[Feature], model: &LoliModel, k_sigma: f64, provenance: Provenance) -> Self {
        let inputs = features
            .iter()
            .enumerate()
            .map(|(j, f)| InputSpec {
                name: f.to_string(),
                unit: f.unit().to_string(),
                lo: model.lo()[j],
                hi: model.hi()[j],
                fmu_input: match &f.base {
                    Base::External(name) => Some(fmu_input_for(name).to_string()),
                    _ => None,
                },
                description: Some(f.describe()),
            })
            .collect();
        ParamsFile {
            format: FORMAT.into(),
            version: VERSION,
            inputs,
            output: OutputSpec { name: "F".into(), unit: "N".into() },
            k_sigma,
            local_models: model.locals().to_vec(),
            provenance,
        }
    }

    pub fn parse(text: &str, path: &Path) -> Result<Self, ParamsError> {
        // Editors on Windows write a byte-order mark; it is not part of the JSON.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        // Check the header first so a future version gets a version message, not a shape one.
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| ParamsError::Json { path: path.into(), msg: e.to_string() })?;
        match v.get("format").and_then(|f| f.as_str()) {
            Some(FORMAT) => {}
            Some(other) => return Err(ParamsError::Format { path: path.into(), got: other.into() }),
            None => return Err(ParamsError::Json { path: path.into(), msg: "missing string field 'format'".into() }),
        }
        match v.get("version") {
            Some(x) if x.as_u64() == Some(VERSION as u64) => {}
            Some(x) if x.is_u64() || x.is_i64() => return Err(ParamsError::Version { path: path.into(), got: x.to_string() }),
            Some(x) => {
                return Err(ParamsError::Json { path: path.into(), msg: format!("field 'version' is {x}, expected the integer {VERSION}") })
            }
            None => return Err(ParamsError::Json { path: path.into(), msg: "missing integer field 'version'".into() }),
        }
        serde_json::from_value(v).map_err(|e| ParamsError::Json { path: path.into(), msg: e.to_string() })
    }

    pub fn load(path: &Path) -> Result<Self, ParamsError> {
        let text = std::fs::read_to_string(path).map_err(|source| ParamsError::Io { path: path.into(), source })?;
        Self::parse(&text, path)
    }

    /// A 64-bit FNV-1a hash of the file's canonical text: which damper a run used, and whether a
    /// saved state belongs to it.
    pub fn fingerprint(&self) -> u64 {
        self.to_json().bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
    }

    /// [`Self::fingerprint`] folded to a non-negative 32-bit integer: what an FMI Integer
    /// output can carry, so a tool that shows no strings still tells which damper runs.
    pub fn fingerprint31(&self) -> i32 {
        fold31(self.fingerprint())
    }

    /// The file's text, as written by the trainer (pretty JSON, floats round-trip exactly).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a parameter file is plain data")
    }

    pub fn to_damper(&self, path: &Path) -> Result<Damper, ParamsError> {
        let invalid = |msg: String| ParamsError::Invalid { path: path.into(), msg };
        if self.output.name.is_empty() {
            return Err(invalid("output name is empty".into()));
        }
        if !(self.k_sigma.is_finite() && self.k_sigma > 0.0) {
            return Err(invalid(format!("k_sigma = {} must be a positive number", self.k_sigma)));
        }
        let mut features = Vec::new();
        let mut fmu_ext = Vec::new();
        for (j, inp) in self.inputs.iter().enumerate() {
            let f = Feature::parse(&inp.name).map_err(|e| invalid(format!("input {j}: {e}")))?;
            let ext = match (&f.base, &inp.fmu_input) {
                (Base::External(_), Some(name)) => Some(
                    FMU_EXTERNAL_INPUTS
                        .iter()
                        .position(|n| n == name)
                        .ok_or_else(|| invalid(format!("input {j} ('{}'): fmu_input '{name}' is not one of u, T", inp.name)))?,
                ),
                (Base::External(_), None) => {
                    return Err(invalid(format!(
                        "input {j} ('{}') is an external signal and needs \"fmu_input\": \"u\" or \"T\"",
                        inp.name
                    )))
                }
                _ => None,
            };
            features.push(f);
            fmu_ext.push(ext);
        }
        if !features.iter().any(|f| f.base == Base::V) {
            return Err(invalid("the inputs must include the velocity 'v'".into()));
        }
        let model = LoliModel::new(
            self.inputs.iter().map(|i| i.lo).collect(),
            self.inputs.iter().map(|i| i.hi).collect(),
            self.local_models.clone(),
        )
        .map_err(|e: ModelError| invalid(e.to_string()))?;
        Ok(Damper { model, features, fmu_ext, file: self.clone() })
    }
}

impl Damper {
    pub fn load(path: &Path) -> Result<Damper, ParamsError> {
        ParamsFile::load(path)?.to_damper(path)
    }
    pub fn n_inputs(&self) -> usize {
        self.features.len()
    }

    /// The warning for model inputs `x` at time `t` when one lies outside the training box,
    /// where the model no longer interpolates but continues linearly.
    pub fn box_warning(&self, x: &[f64], t: f64) -> Option<String> {
        let j = self.model.first_outside(x)?;
        Some(format!(
            "damper input {} = {:e} at t = {t} s is outside the training box [{}, {}]: the model extrapolates linearly",
            self.features[j],
            x[j],
            self.model.lo()[j],
            self.model.hi()[j]
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ParamsFile {
        let model = LoliModel::new(
            vec![-1.0, -50.0],
            vec![1.0, 50.0],
            vec![LocalModel { centre: vec![0.5, 0.5], sigma: vec![0.33, 0.33], weights: vec![0.0, 2000.0, -10.0] }],
        )
        .unwrap();
        ParamsFile::from_model(
            &[Feature::raw(Base::V), Feature::raw(Base::A)],
            &model,
            1.0 / 3.0,
            Provenance { note: Some("unit test".into()), ..Default::default() },
        )
    }

    #[test]
    fn round_trip_is_exact() {
        let p = Path::new("d.json");
        let f = sample();
        let back = ParamsFile::parse(&f.to_json(), p).unwrap();
        assert_eq!(back, f);
        let d = back.to_damper(p).unwrap();
        assert_eq!(d.model.n_models(), 1);
    }

    #[test]
    fn rejections_name_the_file_and_the_problem() {
        let p = Path::new("bad.json");
        let mut v = serde_json::to_value(sample()).unwrap();
        v["version"] = 7.into();
        let e = ParamsFile::parse(&v.to_string(), p).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("version 7"), "{e}");

        let mut v = serde_json::to_value(sample()).unwrap();
        v["local_models"][0]["weights"] = serde_json::json!([1.0, 2.0]);
        let e = ParamsFile::parse(&v.to_string(), p).unwrap().to_damper(p).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("weights has 2 values, expected 3"), "{e}");

        let mut v = serde_json::to_value(sample()).unwrap();
        v["version"] = serde_json::json!(4_294_967_297u64);
        let e = ParamsFile::parse(&v.to_string(), p).unwrap_err().to_string();
        assert!(e.contains("version 4294967297 is not supported"), "{e}");
        v["version"] = "1".into();
        let e = ParamsFile::parse(&v.to_string(), p).unwrap_err().to_string();
        assert!(e.contains("field 'version' is \"1\", expected the integer 1"), "{e}");
        let with_bom = format!("\u{feff}{}", sample().to_json());
        assert_eq!(ParamsFile::parse(&with_bom, p).unwrap(), sample());

        let e = ParamsFile::parse("{\"format\": \"loli-damper\", \"vers", p).unwrap_err().to_string();
        assert!(e.contains("not a valid LOLI parameter file"), "{e}");

        let mut v = serde_json::to_value(sample()).unwrap();
        v["inputs"][1]["name"] = "Y".into();
        let e = ParamsFile::parse(&v.to_string(), p).unwrap().to_damper(p).unwrap_err().to_string();
        assert!(e.contains("needs \"fmu_input\""), "{e}");
    }
}
