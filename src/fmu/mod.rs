//! The two FMU models as safe Rust: equations, variables and states, no FMI call.
//!
//! [`crate::fmi2`] drives them through [`FmuModel`]; each model only says what its variables
//! are and how to step, and fails with a typed [`FmuError`]. Call-sequence checks, causality checks, logging and status codes are the
//! FMI layer's business.

pub mod damper;
pub mod quarter_car;

use loli_model::params::{Damper, ParamsError};
use loli_model::quarter_car::QcError;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a model call failed. [`FmuError::Discard`] is the one the master may retry with a
/// smaller step (the state is unchanged); every other variant is an error of the call.
#[derive(Debug, Error, Clone)]
pub enum FmuError {
    /// Newton did not converge: the step was not taken, a smaller one may succeed.
    #[error("{0}")]
    Discard(QcError),
    #[error("no {kind} variable with value reference {vr}")]
    NoVariable { kind: &'static str, vr: u32 },
    #[error("{kind} value reference {vr} is not {what}")]
    WrongCausality { kind: &'static str, vr: u32, what: &'static str },
    #[error("{name} = {value} is not a finite number")]
    NotFinite { name: String, value: f64 },
    #[error("parameter {name} = {value}: {expected}")]
    Parameter { name: &'static str, value: i64, expected: &'static str },
    /// The packed default (`parameter_file` empty) or the file named by `parameterFile`.
    #[error("{}{source}", if *.packed { "" } else { "parameterFile: " })]
    ParameterFile { packed: bool, source: std::sync::Arc<ParamsError> },
    #[error(transparent)]
    QuarterCar(QcError),
    #[error("the damper force is not finite at model inputs {inputs:?}")]
    NonFiniteForce { inputs: Vec<f64> },
    #[error("outputs are not finite at t = {t}")]
    NonFiniteOutputs { t: f64 },
    #[error("the step to t = {t} s would make {what} non-finite; the state is kept")]
    NonFiniteState { t: f64, what: &'static str },
    #[error("serialized {what}: {msg}")]
    Serialized { what: &'static str, msg: String },
    #[error("directional derivative: {0}")]
    Derivative(String),
}

impl FmuError {
    /// A quarter-car failure: a Newton failure and a spent work budget discard the step (the
    /// state stays where it was, a shorter step may go); the rest are errors.
    fn from_qc(e: QcError) -> FmuError {
        match e {
            QcError::Newton { .. } | QcError::Budget { .. } | QcError::BudgetSpent { .. } => FmuError::Discard(e),
            e => FmuError::QuarterCar(e),
        }
    }
}

/// One FMU model behind the FMI layer.
pub trait FmuModel: Send {
    fn set_real(&mut self, vr: u32, value: f64) -> Result<(), FmuError>;
    fn get_real(&mut self, vr: u32) -> Result<f64, FmuError>;
    fn set_integer(&mut self, vr: u32, _value: i32) -> Result<(), FmuError> {
        Err(FmuError::NoVariable { kind: "Integer", vr })
    }
    fn get_integer(&mut self, vr: u32) -> Result<i32, FmuError> {
        Err(FmuError::NoVariable { kind: "Integer", vr })
    }
    fn set_string(&mut self, vr: u32, value: &str) -> Result<(), FmuError>;
    fn get_string(&mut self, vr: u32) -> Result<String, FmuError>;
    /// Start of the experiment.
    fn setup(&mut self, start_time: f64);
    /// Freezes the parameters; returns informational notes for the log.
    fn exit_initialization(&mut self) -> Result<Vec<String>, FmuError>;
    fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError>;
    /// Model Exchange from here on (chosen at instantiation): the master owns the continuous
    /// states and the time.
    fn set_model_exchange(&mut self);
    /// Model Exchange: the independent variable.
    fn set_time(&mut self, t: f64);
    /// Model Exchange: the continuous states, in the order of the registry's `STATES`.
    fn set_states(&mut self, x: &[f64]) -> Result<(), FmuError>;
    /// Model Exchange: the master accepted its step to the current time and states. The
    /// damper's memory features (lags, travel) are discrete states: they advance here over the
    /// step, with the start-of-step values held, as co-simulation advances them at its steps.
    fn completed_step(&mut self) -> Result<(), FmuError>;
    /// Model Exchange: the next time event after `t` (a kink of a built-in input profile).
    fn next_time_event(&mut self, _t: f64) -> Option<f64> {
        None
    }
    /// ∂unknown/∂known at the current point.
    fn partial(&mut self, unknown: u32, known: u32) -> Result<f64, FmuError>;
    /// Warnings produced since the last call (each reported once per instance).
    fn take_warnings(&mut self) -> Vec<String>;
    fn boxed_clone(&self) -> Box<dyn FmuModel>;
    /// The fingerprint of the damper the model runs (a restored state must bring the same).
    fn damper_fingerprint(&self) -> Option<u64> {
        None
    }
    fn serialize(&self) -> serde_json::Value;
    fn deserialize(&mut self, v: &serde_json::Value) -> Result<(), FmuError>;
}

/// Builds the model with identifier `id` (from the registry) over its resources folder.
pub fn instantiate(id: &str, resources: &Path) -> Result<Box<dyn FmuModel>, FmuError> {
    Ok(match id {
        "damper" => Box::new(damper::DamperFmu::new(resources)?),
        "quarter_car" => Box::new(quarter_car::QuarterCarFmu::new(resources)?),
        other => unreachable!("the registry names model '{other}', which has no implementation"),
    })
}

/// The packed default parameter file of both FMUs.
pub const DEFAULT_PARAMS: &str = "damper.json";

/// The resource file of the packed damper that the Enumeration `damper` = `choice` selects:
/// 1 is the default `damper.json`, k ≥ 2 is `damper<k>.json`.
pub fn packed_params(choice: i32) -> String {
    if choice == 1 {
        DEFAULT_PARAMS.to_string()
    } else {
        format!("damper{choice}.json")
    }
}

/// Loads the damper named by the `parameterFile` value, or else the packed one `choice` names.
pub fn load_damper(resources: &Path, parameter_file: &str, choice: i32) -> Result<(Damper, PathBuf), ParamsError> {
    let path = if parameter_file.trim().is_empty() {
        resources.join(packed_params(choice))
    } else if parameter_file.starts_with("file:") {
        uri_to_path(parameter_file).unwrap_or_else(|| PathBuf::from(parameter_file))
    } else {
        PathBuf::from(parameter_file)
    };
    Damper::load(&path).map(|d| (d, path))
}

/// `file:///a%20b/c/`, `file:/a/c`, `file://localhost/a` → `/a b/c`, `/a/c`, `/a`; on Windows
/// `file:///C:/x` (and `file:/C:/x`, `file://localhost/C:/x`, `C%3A`) → `C:/x`.
pub fn uri_to_path(uri: &str) -> Option<PathBuf> {
    uri_to_path_for(uri, cfg!(windows))
}

/// [`uri_to_path`] for Windows paths (`windows`) or POSIX ones, testable on either.
pub fn uri_to_path_for(uri: &str, windows: bool) -> Option<PathBuf> {
    let rest = uri.strip_prefix("file:")?;
    let rest = if let Some(r) = rest.strip_prefix("//") {
        // authority: empty or localhost
        let slash = r.find('/')?;
        let (auth, path) = r.split_at(slash);
        if !(auth.is_empty() || auth.eq_ignore_ascii_case("localhost")) {
            return None;
        }
        path
    } else {
        rest
    };
    let bytes = rest.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            if i + 2 >= bytes.len() {
                return None;
            }
            let hex = std::str::from_utf8(&bytes[i + 1..i + 3]).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    let s = String::from_utf8(out).ok()?;
    // A drive letter: the URI's path is `/C:/…`, the file system's `C:/…`.
    let b = s.as_bytes();
    let s = if windows && b.len() >= 3 && b[0] == b'/' && b[1].is_ascii_alphabetic() && (b[2] == b':' || b[2] == b'|') {
        format!("{}:{}", &s[1..2], &s[3..])
    } else {
        s
    };
    let keep = if windows { 3 } else { 1 }; // `/` and `C:/` stay as they are
    let trimmed = if s.len() > keep { s.trim_end_matches('/') } else { &s };
    Some(PathBuf::from(trimmed))
}

/// The damper an FMU uses: the `parameterFile` value, where it was read from, the checked model.
#[derive(Clone)]
pub struct DamperSource {
    pub parameter_file: String,
    /// The value of the Enumeration `damper`: which packed file (used when `parameter_file` is empty).
    pub choice: i32,
    pub loaded_from: PathBuf,
    pub damper: Damper,
    /// the parameter file's fingerprint, hashed once (a master reads it at every step)
    pub fingerprint: u64,
}

impl DamperSource {
    /// The `parameterFile` value `value` (empty: the packed file `choice` in `resources`).
    pub fn load(resources: &Path, value: &str, choice: i32) -> Result<Self, FmuError> {
        let packed = value.trim().is_empty();
        if packed && !resources.join(packed_params(choice)).is_file() && resources.join(DEFAULT_PARAMS).is_file() {
            let n = (2..1000).take_while(|k| resources.join(packed_params(*k)).is_file()).count() + 1;
            return Err(FmuError::Parameter {
                name: "damper",
                value: choice as i64,
                expected: if n == 1 {
                    "this FMU packs one damper, 1"
                } else {
                    "names no packed damper (the Enumeration DamperChoice lists them)"
                },
            });
        }
        let (damper, loaded_from) =
            load_damper(resources, value, choice).map_err(|e| FmuError::ParameterFile { packed, source: std::sync::Arc::new(e) })?;
        let fingerprint = damper.file.fingerprint();
        Ok(DamperSource { parameter_file: value.to_string(), choice, loaded_from, damper, fingerprint })
    }

    /// The log line that says which damper runs (also for tools that show no strings).
    pub fn describe(&self) -> String {
        format!(
            "damper model from {} (damper = {}, fingerprint {}): inputs [{}], {} local models",
            self.loaded_from.display(),
            self.choice,
            self.fingerprint31(),
            self.damper.features.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(", "),
            self.damper.model.n_models()
        )
    }

    /// The `parameterFile` String variable (value reference `own_vr`), the only String of both FMUs.
    pub fn get_string(&self, vr: u32, own_vr: u32) -> Result<String, FmuError> {
        if vr == own_vr {
            Ok(self.parameter_file.clone())
        } else {
            Err(FmuError::NoVariable { kind: "String", vr })
        }
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "parameter_file": self.parameter_file,
            "choice": self.choice,
            "loaded_from": self.loaded_from,
            "fingerprint": self.fingerprint.to_string(),
            "params": self.damper.file,
        })
    }

    pub fn from_json(v: &serde_json::Value) -> Result<Self, FmuError> {
        let bad = |e: serde_json::Error| FmuError::Serialized { what: "damper", msg: e.to_string() };
        let file: loli_model::params::ParamsFile = serde_json::from_value(v["params"].clone()).map_err(bad)?;
        let loaded_from: PathBuf = serde_json::from_value(v["loaded_from"].clone()).map_err(bad)?;
        let parameter_file: String = serde_json::from_value(v["parameter_file"].clone()).map_err(bad)?;
        let choice: i32 = serde_json::from_value(v["choice"].clone()).map_err(bad)?;
        let damper = file.to_damper(&loaded_from).map_err(|e| FmuError::Serialized { what: "damper", msg: e.to_string() })?;
        // The parameter file travels with the state; its fingerprint proves it is the one the
        // state was made with.
        let want = v["fingerprint"].as_str().unwrap_or("");
        if want != file.fingerprint().to_string() {
            let msg = format!("the damper's fingerprint {want:?} does not match its parameters ({})", file.fingerprint());
            return Err(FmuError::Serialized { what: "damper", msg });
        }
        let fingerprint = file.fingerprint();
        Ok(DamperSource { parameter_file, choice, loaded_from, damper, fingerprint })
    }

    /// The fingerprint as the FMUs' Integer output carries it.
    pub fn fingerprint31(&self) -> i32 {
        loli_model::params::fold31(self.fingerprint)
    }
}

/// Rejects NaN and infinity in an input, naming it.
pub fn finite(name: &str, v: f64) -> Result<f64, FmuError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(FmuError::NotFinite { name: format!("input {name}"), value: v })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uris_in_every_accepted_form() {
        for (uri, path) in [
            ("file:///tmp/fmu/resources", "/tmp/fmu/resources"),
            ("file:///tmp/fmu/resources/", "/tmp/fmu/resources"),
            ("file:/tmp/fmu/resources", "/tmp/fmu/resources"),
            ("file://localhost/tmp/fmu", "/tmp/fmu"),
            ("file:///tmp/my%20fmu/res%2Bources/", "/tmp/my fmu/res+ources"),
        ] {
            assert_eq!(uri_to_path(uri).unwrap(), PathBuf::from(path), "{uri}");
        }
        for (uri, path) in [
            ("file:///C:/fmu/resources", "C:/fmu/resources"),
            ("file:/C:/fmu/resources/", "C:/fmu/resources"),
            ("file://localhost/c:/my%20fmu", "c:/my fmu"),
            ("file:///C%3A/fmu", "C:/fmu"),
            ("file:///D|/fmu", "D:/fmu"),
            ("file:///Z:/", "Z:/"),
        ] {
            assert_eq!(uri_to_path_for(uri, true).unwrap(), PathBuf::from(path), "{uri}");
        }
        // On POSIX a leading drive-like segment is an ordinary directory name.
        assert_eq!(uri_to_path_for("file:///C:/x", false).unwrap(), PathBuf::from("/C:/x"));
        assert!(uri_to_path("http://x/y").is_none());
        assert!(uri_to_path("file://remote/y").is_none());
        assert!(uri_to_path("file:///bad%zz").is_none());
    }
}
