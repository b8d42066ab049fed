//! Model input signals ("features") and their causal, streaming computation.
//!
//! One implementation serves the rig data, the identification loop and both FMUs, so a feature
//! means exactly the same thing in training and in simulation. A feature is a base signal with an
//! optional dynamic transform, written `<base>[:<transform>]`, e.g. `v`, `energy`,
//! `Y:lowpass(9.5ms)`, `l:delay(2ms)`, `vsign:dahl(0.4mm)`.
//!
//! Stateful signals follow zero-order hold between samples: `value(raw)` reads the current state
//! with the current raw inputs, `advance(raw, force, dt)` moves the state on by `dt`.

use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::fmt;
use thiserror::Error;

/// A feature name that does not parse, with the name and what was expected.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FeatureError {
    #[error("empty feature name")]
    Empty,
    #[error("feature '{feature}': transform '{transform}' is not kind(τ)")]
    NotKindTau { feature: String, transform: String },
    #[error("feature '{feature}': time constant '{arg}' is not a positive time like 9.5ms")]
    BadTimeConstant { feature: String, arg: String },
    #[error("feature '{feature}': travel constant '{arg}' is not a positive length like 0.4mm")]
    BadTravelConstant { feature: String, arg: String },
    #[error("feature '{feature}': unknown transform '{kind}' (expected delay, lowpass, dahl or leak)")]
    UnknownTransform { feature: String, kind: String },
    #[error("feature '{feature}': leak(τ) is the heat of the dissipated energy kept against cooling; it applies to 'energy' only")]
    LeakNeedsEnergy { feature: String },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Base {
    /// relative velocity l̇ [m/s]
    V,
    /// relative acceleration l̈ [m/s²]
    A,
    /// length / displacement l [m]
    L,
    /// time since the start [s]
    Time,
    /// cumulative dissipated energy ∫F·v dt [J]: the oil-heating proxy without a temperature
    Energy,
    /// smooth velocity sign tanh(v / 0.01 m/s) [-]: Coulomb-friction-like
    VSign,
    /// travel since the last velocity reversal [m]: the pre-sliding regime of seal friction
    Travel,
    /// jerk d l̈/dt [m/s³], backward difference low-passed at 3 ms
    Jerk,
    /// another column of the data file / an FMU input
    External(String),
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Transform {
    Raw,
    /// value at t − τ [s]
    Delay(f64),
    /// first-order lag with time constant τ [s]
    Lowpass(f64),
    /// first-order lag over travel instead of time, with travel constant x₀ [m]: Dahl's
    /// pre-sliding model, where a yield force builds up over x₀ of stroke after a reversal
    /// whatever the speed (hysteresis that a time lag cannot express)
    Dahl(f64),
    /// energy only: the dissipated heat still held, cooling with time constant τ [s]
    /// (Newton's law, q̇ = F·v − q/τ) — the oil temperature rise times its heat capacity, where
    /// the raw energy would let the oil heat without bound
    Leak(f64),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    pub base: Base,
    pub transform: Transform,
}

const VSIGN_SCALE: f64 = 0.01;
const JERK_TAU: f64 = 0.003;

impl Base {
    pub fn parse(s: &str) -> Base {
        match s {
            "v" => Base::V,
            "a" => Base::A,
            "l" => Base::L,
            "time" => Base::Time,
            "energy" => Base::Energy,
            "vsign" => Base::VSign,
            "travel" => Base::Travel,
            "jerk" => Base::Jerk,
            other => Base::External(other.to_string()),
        }
    }
    pub fn name(&self) -> &str {
        match self {
            Base::V => "v",
            Base::A => "a",
            Base::L => "l",
            Base::Time => "time",
            Base::Energy => "energy",
            Base::VSign => "vsign",
            Base::Travel => "travel",
            Base::Jerk => "jerk",
            Base::External(s) => s,
        }
    }
    pub fn unit(&self) -> &'static str {
        match self {
            Base::V => "m/s",
            Base::A => "m/s2",
            Base::L | Base::Travel => "m",
            Base::Time => "s",
            Base::Energy => "J",
            Base::VSign => "1",
            Base::Jerk => "m/s3",
            Base::External(_) => "",
        }
    }
    pub fn describe(&self) -> String {
        match self {
            Base::V => "relative velocity".into(),
            Base::A => "relative acceleration".into(),
            Base::L => "damper length / displacement (position-dependent force: gas spring, end stop)".into(),
            Base::Time => "time (slow drift)".into(),
            Base::Energy => "dissipated energy (oil heating, thermal fade)".into(),
            Base::VSign => "velocity sign (Coulomb-like friction)".into(),
            Base::Travel => "travel since the last reversal (seal friction, pre-sliding)".into(),
            Base::Jerk => "jerk (higher-order dynamics)".into(),
            Base::External(s) => format!("measured column '{s}'"),
        }
    }
}

fn fmt_ms(tau: f64) -> String {
    let ms = tau * 1e3;
    let r = if ms >= 10.0 { format!("{ms:.1}") } else { format!("{ms:.2}") };
    let r = r.trim_end_matches('0').trim_end_matches('.').to_string();
    format!("{r}ms")
}

/// Four significant digits (the name is parsed back into the feature), then the unit.
fn fmt_sig4(x: f64, unit: &str) -> String {
    let prec = (3 - x.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let r = format!("{x:.prec$}");
    let r = r.trim_end_matches('0').trim_end_matches('.').to_string();
    format!("{r}{unit}")
}

fn fmt_mm(x0: f64) -> String {
    fmt_sig4(x0 * 1e3, "mm")
}

/// A number with one of `units` (suffix, factor to SI), the longer suffixes first.
fn parse_unit(arg: &str, units: &[(&str, f64)]) -> Option<f64> {
    let arg = arg.trim();
    units.iter().find_map(|(suffix, factor)| arg.strip_suffix(suffix).map(|x| x.trim().parse::<f64>().ok().map(|v| v * factor)))?
}

fn parse_mm(arg: &str) -> Option<f64> {
    parse_unit(arg, &[("mm", 1e-3), ("m", 1.0)])
}

fn parse_ms(arg: &str) -> Option<f64> {
    parse_unit(arg, &[("ms", 1e-3), ("s", 1.0)])
}

impl Feature {
    pub fn raw(base: Base) -> Self {
        Feature { base, transform: Transform::Raw }
    }

    /// The feature as its name gives it (constants to the name's four significant digits):
    /// what a parameter file holds, so a model trained on it is the model the file loads.
    pub fn as_named(&self) -> Feature {
        Feature::parse(&self.to_string()).unwrap_or_else(|_| self.clone())
    }

    /// Parses `<base>[:delay(τ)|:lowpass(τ)|:dahl(x₀)]`, τ in `ms` or `s`, x₀ in `mm` or `m`.
    pub fn parse(s: &str) -> Result<Feature, FeatureError> {
        let s = s.trim();
        if s.is_empty() {
            return Err(FeatureError::Empty);
        }
        let (base, transform) = match s.rsplit_once(':') {
            Some((b, t)) if t.ends_with(')') => {
                let (kind, arg) =
                    t[..t.len() - 1].split_once('(').ok_or_else(|| FeatureError::NotKindTau { feature: s.into(), transform: t.into() })?;
                if kind == "dahl" {
                    let x0 = parse_mm(arg)
                        .filter(|x| x.is_finite() && *x > 0.0)
                        .ok_or_else(|| FeatureError::BadTravelConstant { feature: s.into(), arg: arg.into() })?;
                    return Ok(Feature { base: Base::parse(b), transform: Transform::Dahl(x0) });
                }
                let tau = parse_ms(arg)
                    .filter(|t| t.is_finite() && *t > 0.0)
                    .ok_or_else(|| FeatureError::BadTimeConstant { feature: s.into(), arg: arg.into() })?;
                let tr = match kind {
                    "delay" => Transform::Delay(tau),
                    "lowpass" => Transform::Lowpass(tau),
                    "leak" if Base::parse(b) == Base::Energy => Transform::Leak(tau),
                    "leak" => return Err(FeatureError::LeakNeedsEnergy { feature: s.into() }),
                    k => return Err(FeatureError::UnknownTransform { feature: s.into(), kind: k.into() }),
                };
                (b, tr)
            }
            _ => (s, Transform::Raw),
        };
        Ok(Feature { base: Base::parse(base), transform })
    }

    pub fn unit(&self) -> &'static str {
        self.base.unit()
    }

    pub fn describe(&self) -> String {
        match self.transform {
            Transform::Raw => self.base.describe(),
            Transform::Delay(t) => format!("{}, delayed by {}", self.base.describe(), fmt_ms(t)),
            Transform::Lowpass(t) => format!("{}, through a first-order lag of {}", self.base.describe(), fmt_ms(t)),
            Transform::Dahl(x) => format!("{}, through a first-order lag over {} of travel (Dahl)", self.base.describe(), fmt_mm(x)),
            Transform::Leak(t) => format!("heat of the dissipated energy still held, cooling with time constant {}", fmt_sig4(t, "s")),
        }
    }
}

impl fmt::Display for Feature {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.transform {
            Transform::Raw => write!(f, "{}", self.base.name()),
            Transform::Delay(t) => write!(f, "{}:delay({})", self.base.name(), fmt_ms(t)),
            Transform::Lowpass(t) => write!(f, "{}:lowpass({})", self.base.name(), fmt_ms(t)),
            Transform::Dahl(x) => write!(f, "{}:dahl({})", self.base.name(), fmt_mm(x)),
            Transform::Leak(t) => write!(f, "{}:leak({})", self.base.name(), fmt_sig4(t, "s")),
        }
    }
}

/// The raw signals at one instant.
#[derive(Debug, Clone, Copy)]
pub struct Raw<'a> {
    pub t: f64,
    pub v: f64,
    pub a: f64,
    pub l: f64,
    /// External signals, indexed through the resolver given to [`FeatureState::new`].
    pub ext: &'a [f64],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum TState {
    Raw,
    Delay { tau: f64, hist: VecDeque<(f64, f64)> },
    Lowpass { tau: f64, y: Option<f64> },
    Dahl { x0: f64, y: Option<f64> },
    Leak { tau: f64, q: f64 },
}

/// Streaming state of a set of features. Clone + serde so that FMU states can be saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureState {
    features: Vec<Feature>,
    ext_index: Vec<Option<usize>>,
    tstates: Vec<TState>,
    energy: f64,
    last_sign: f64,
    l_rev: Option<f64>,
    prev_a: Option<(f64, f64)>,
    jerk: f64,
}

impl FeatureState {
    /// `ext_index[k]` says where feature k's external base is found in `Raw::ext`
    /// (None for built-in bases; an unresolved external reads as 0).
    pub fn new(features: &[Feature], ext_index: Vec<Option<usize>>) -> Self {
        let tstates = features
            .iter()
            .map(|f| match f.transform {
                Transform::Raw => TState::Raw,
                Transform::Delay(tau) => TState::Delay { tau, hist: VecDeque::new() },
                Transform::Lowpass(tau) => TState::Lowpass { tau, y: None },
                Transform::Dahl(x0) => TState::Dahl { x0, y: None },
                Transform::Leak(tau) => TState::Leak { tau, q: 0.0 },
            })
            .collect();
        FeatureState { features: features.to_vec(), ext_index, tstates, energy: 0.0, last_sign: 0.0, l_rev: None, prev_a: None, jerk: 0.0 }
    }

    /// Checks a state restored from outside (a saved FMU state) against the features it must
    /// serve: the same features in the same order, the same resolver, a history per transform,
    /// and only finite numbers.
    pub fn check(&self, features: &[Feature], ext_index: &[Option<usize>]) -> Result<(), String> {
        if self.features != features {
            let names = |f: &[Feature]| f.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(", ");
            return Err(format!("the state is for the inputs [{}], the damper has [{}]", names(&self.features), names(features)));
        }
        if self.ext_index != ext_index {
            return Err("the state maps the external inputs differently from the damper".into());
        }
        if self.tstates.len() != features.len() {
            return Err(format!("the state has {} feature histories for {} inputs", self.tstates.len(), features.len()));
        }
        for (k, (ts, f)) in self.tstates.iter().zip(features).enumerate() {
            let ok = match (ts, f.transform) {
                (TState::Raw, Transform::Raw) => true,
                (TState::Delay { tau, hist }, Transform::Delay(t)) => *tau == t && hist.iter().all(|(a, b)| a.is_finite() && b.is_finite()),
                (TState::Lowpass { tau, y }, Transform::Lowpass(t)) => *tau == t && y.is_none_or(f64::is_finite),
                (TState::Dahl { x0, y }, Transform::Dahl(x)) => *x0 == x && y.is_none_or(f64::is_finite),
                (TState::Leak { tau, q }, Transform::Leak(t)) => *tau == t && q.is_finite(),
                _ => false,
            };
            if !ok {
                return Err(format!("the history of input {k} ('{f}') does not fit its transform or is not finite"));
            }
        }
        if !self.all_finite() {
            return Err("the state holds a non-finite number".into());
        }
        Ok(())
    }

    /// Every number of the state is finite (what a saved state can hold: JSON has no infinity).
    pub fn all_finite(&self) -> bool {
        let hist_ok = self.tstates.iter().all(|ts| match ts {
            TState::Raw => true,
            TState::Delay { hist, .. } => hist.iter().all(|(a, b)| a.is_finite() && b.is_finite()),
            TState::Lowpass { y, .. } | TState::Dahl { y, .. } => y.is_none_or(f64::is_finite),
            TState::Leak { q, .. } => q.is_finite(),
        });
        hist_ok
            && self.energy.is_finite()
            && self.jerk.is_finite()
            && self.l_rev.is_none_or(f64::is_finite)
            && self.prev_a.is_none_or(|(a, b)| a.is_finite() && b.is_finite())
    }

    /// Dissipated energy so far [J].
    pub fn energy(&self) -> f64 {
        self.energy
    }

    /// Overrides the energy state (the quarter car integrates it itself, more accurately).
    pub fn set_energy(&mut self, e: f64) {
        self.energy = e;
    }

    fn base_value(&self, k: usize, raw: &Raw) -> f64 {
        match &self.features[k].base {
            Base::V => raw.v,
            Base::A => raw.a,
            Base::L => raw.l,
            Base::Time => raw.t,
            Base::Energy => self.energy,
            Base::VSign => (raw.v / VSIGN_SCALE).tanh(),
            Base::Travel => self.l_rev.map_or(0.0, |l0| (raw.l - l0).abs()),
            Base::Jerk => self.jerk,
            Base::External(_) => self.ext_index[k].and_then(|i| raw.ext.get(i).copied()).unwrap_or(0.0),
        }
    }

    /// Feature values at the current instant, written to `out`.
    pub fn values(&self, raw: &Raw, out: &mut [f64]) {
        self.values_with_energy(raw, self.energy, out)
    }

    /// The same with the dissipated energy given (an integrator's stage value), so a stage
    /// needs no copy of the state and its histories.
    pub fn values_with_energy(&self, raw: &Raw, energy: f64, out: &mut [f64]) {
        // the base value only where it is read: a lag's output is its state once it has one
        let x = |k: usize| if self.features[k].base == Base::Energy { energy } else { self.base_value(k, raw) };
        for k in 0..self.features.len() {
            out[k] = match &self.tstates[k] {
                TState::Raw => x(k),
                TState::Lowpass { y, .. } | TState::Dahl { y, .. } => y.unwrap_or_else(|| x(k)),
                TState::Leak { q, .. } => *q,
                TState::Delay { tau, hist } => delayed(hist, raw.t - tau, (raw.t, x(k))),
            };
        }
    }

    /// Moves every state on by `dt`, with `raw` held over the interval; `force` feeds the energy.
    pub fn advance(&mut self, raw: &Raw, force: f64, dt: f64) {
        for k in 0..self.features.len() {
            let x = self.base_value(k, raw);
            match &mut self.tstates[k] {
                TState::Raw => {}
                TState::Lowpass { tau, y } => {
                    let y0 = y.unwrap_or(x);
                    *y = Some(y0 + (x - y0) * (1.0 - (-dt / *tau).exp()));
                }
                TState::Dahl { x0, y } => {
                    let y0 = y.unwrap_or(x);
                    *y = Some(y0 + (x - y0) * (1.0 - (-(raw.v * dt).abs() / *x0).exp()));
                }
                TState::Leak { tau, q } => {
                    // exact for the power held over the step
                    let keep = (-dt / *tau).exp();
                    *q = *q * keep + force * raw.v * *tau * (1.0 - keep);
                }
                TState::Delay { tau, hist } => {
                    hist.push_back((raw.t, x));
                    // Keep one sample older than t + dt − τ for interpolation.
                    let horizon = raw.t + dt - *tau;
                    while hist.len() > 2 && hist[1].0 <= horizon {
                        hist.pop_front();
                    }
                }
            }
        }
        self.energy += force * raw.v * dt;
        let sign = if raw.v > 0.0 {
            1.0
        } else if raw.v < 0.0 {
            -1.0
        } else {
            self.last_sign
        };
        if sign != self.last_sign || self.l_rev.is_none() {
            self.l_rev = Some(raw.l);
            self.last_sign = sign;
        }
        if let Some((t0, a0)) = self.prev_a {
            if raw.t > t0 {
                let jr = (raw.a - a0) / (raw.t - t0);
                self.jerk += (jr - self.jerk) * (1.0 - (-dt / JERK_TAU).exp());
            }
        }
        self.prev_a = Some((raw.t, raw.a));
    }
}

/// Linear interpolation in a time-ordered history completed by the current sample.
fn delayed(hist: &VecDeque<(f64, f64)>, t: f64, current: (f64, f64)) -> f64 {
    let n = hist.len();
    let at = |i: usize| if i < n { hist[i] } else { current };
    if n == 0 || t <= at(0).0 {
        return at(0).1;
    }
    if t >= current.0 {
        return current.1;
    }
    for i in 0..n {
        let (t0, x0) = at(i);
        let (t1, x1) = at(i + 1);
        if t <= t1 {
            return if t1 > t0 { x0 + (x1 - x0) * (t - t0) / (t1 - t0) } else { x1 };
        }
    }
    current.1
}

/// Raw signal columns of a record, the input of [`compute_columns`].
pub struct Signals<'a> {
    pub t: &'a [f64],
    pub v: &'a [f64],
    pub a: &'a [f64],
    pub l: &'a [f64],
    pub f: &'a [f64],
    pub ext_names: &'a [String],
    pub ext: &'a [Vec<f64>],
}

/// Runs the streaming computation over a whole record: one column per feature, the energy
/// states fed by the measured force (as training sees them).
pub fn compute_columns(features: &[Feature], s: &Signals) -> Vec<Vec<f64>> {
    stream_columns(features, s, |k, _| s.f[k])
}

/// The same, the energy states fed by `force(k, row)` of each sample's feature row: with the
/// model itself there, the heat is the model's own, as in the FMUs.
pub fn stream_columns(features: &[Feature], s: &Signals, mut force: impl FnMut(usize, &[f64]) -> f64) -> Vec<Vec<f64>> {
    let ext_index = features
        .iter()
        .map(|f| match &f.base {
            Base::External(name) => s.ext_names.iter().position(|n| n == name),
            _ => None,
        })
        .collect();
    let mut st = FeatureState::new(features, ext_index);
    let n = s.t.len();
    let d = features.len();
    let mut cols = vec![Vec::with_capacity(n); d];
    let mut ext = vec![0.0; s.ext.len()];
    let mut out = vec![0.0; d];
    for k in 0..n {
        for (e, col) in ext.iter_mut().zip(s.ext) {
            *e = col[k];
        }
        let raw = Raw { t: s.t[k], v: s.v[k], a: s.a[k], l: s.l[k], ext: &ext };
        st.values(&raw, &mut out);
        for j in 0..d {
            cols[j].push(out[j]);
        }
        let dt = if k + 1 < n { s.t[k + 1] - s.t[k] } else { 0.0 };
        st.advance(&raw, force(k, &out), dt);
    }
    cols
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn names_round_trip() {
        for s in ["v", "a", "l", "energy", "Y:lowpass(9.5ms)", "T_oil:delay(2ms)", "u:lowpass(0.25ms)"] {
            assert_eq!(Feature::parse(s).unwrap().to_string(), s);
        }
        assert_eq!(Feature::parse("Y:lowpass(0.01s)").unwrap().transform, Transform::Lowpass(0.01));
        assert!(Feature::parse("Y:lowpass(-1ms)").unwrap_err().to_string().contains("positive time"));
        assert_eq!(
            Feature::parse("Y:smooth(1ms)").unwrap_err(),
            FeatureError::UnknownTransform { feature: "Y:smooth(1ms)".into(), kind: "smooth".into() }
        );
    }

    fn run(features: &[Feature], t: &[f64], x: &[f64]) -> Vec<Vec<f64>> {
        let z = vec![0.0; t.len()];
        let names = vec!["u".to_string()];
        let ext = vec![x.to_vec()];
        compute_columns(features, &Signals { t, v: x, a: &z, l: x, f: &z, ext_names: &names, ext: &ext })
    }

    /// The loop computes each feature's column once and assembles feature sets from them: that
    /// is only right while no feature's column depends on the others computed beside it.
    #[test]
    fn columns_computed_one_by_one_are_those_computed_together() {
        let n = 3000;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3 + if k % 7 == 0 { 2e-4 } else { 0.0 }).collect();
        let v: Vec<f64> = t.iter().map(|t| 0.3 * (9.0 * t).sin() + 0.05 * (53.0 * t).cos()).collect();
        let a: Vec<f64> = t.iter().map(|t| 2.7 * (9.0 * t).cos()).collect();
        let l: Vec<f64> = t.iter().map(|t| 0.01 * (9.0 * t).cos()).collect();
        let f: Vec<f64> = v.iter().map(|v| 1500.0 * v + 80.0 * v.signum()).collect();
        let names = vec!["u".to_string()];
        let ext = vec![t.iter().map(|t| (3.0 * t).sin()).collect::<Vec<f64>>()];
        let sig = Signals { t: &t, v: &v, a: &a, l: &l, f: &f, ext_names: &names, ext: &ext };
        let all: Vec<Feature> = [
            "v",
            "a",
            "l",
            "time",
            "energy",
            "vsign",
            "travel",
            "jerk",
            "u",
            "v:delay(3.3ms)",
            "a:lowpass(7ms)",
            "vsign:dahl(0.2mm)",
            "energy:leak(2s)",
            "u:lowpass(4ms)",
            "vsign:lowpass(3.38ms)",
        ]
        .iter()
        .map(|s| Feature::parse(s).unwrap())
        .collect();
        let together = compute_columns(&all, &sig);
        for (j, feat) in all.iter().enumerate() {
            let alone = compute_columns(std::slice::from_ref(feat), &sig);
            assert_eq!(alone[0], together[j], "{feat}");
        }
    }

    #[test]
    fn lowpass_step_response_is_exponential() {
        let dt = 1e-3;
        let t: Vec<f64> = (0..200).map(|k| k as f64 * dt).collect();
        let x: Vec<f64> = t.iter().map(|&t| if t > 0.0 { 1.0 } else { 0.0 }).collect();
        let cols = run(&[Feature::parse("u:lowpass(20ms)").unwrap()], &t, &x);
        // ZOH-exact: y(k) = 1 − exp(−(k−1)·dt/τ) after the step at sample 1.
        for k in 1..200 {
            assert_relative_eq!(cols[0][k], 1.0 - (-((k - 1) as f64) * dt / 0.02).exp(), epsilon = 1e-12);
        }
    }

    #[test]
    fn leaked_heat_settles_where_power_and_cooling_balance() {
        // Constant power P: q(t) = P·τ·(1 − exp(−t/τ)) on an uneven time grid, where the raw
        // energy grows as P·t without bound.
        let (force, speed, tau) = (500.0, 0.2, 3.0);
        let mut t = vec![0.0];
        for k in 1..4000 {
            t.push(t[k - 1] + if k % 3 == 0 { 4e-3 } else { 1e-3 });
        }
        let n = t.len();
        let (v, z, f) = (vec![speed; n], vec![0.0; n], vec![force; n]);
        let leak = Feature::parse("energy:leak(3s)").unwrap();
        assert_eq!(leak.transform, Transform::Leak(tau));
        assert_eq!(leak.to_string(), "energy:leak(3s)");
        assert_eq!(
            Feature::parse(&Feature { base: Base::Energy, transform: Transform::Leak(83.9234) }.to_string()).unwrap().to_string(),
            "energy:leak(83.92s)"
        );
        let cols =
            compute_columns(&[leak, Feature::raw(Base::Energy)], &Signals { t: &t, v: &v, a: &z, l: &z, f: &f, ext_names: &[], ext: &[] });
        let p = force * speed;
        for k in 0..n {
            assert_relative_eq!(cols[0][k], p * tau * (1.0 - (-t[k] / tau).exp()), max_relative = 1e-9, epsilon = 1e-9);
            assert_relative_eq!(cols[1][k], p * t[k], max_relative = 1e-9, epsilon = 1e-9);
        }
        let e = Feature::parse("v:leak(3s)").unwrap_err().to_string();
        assert!(e.contains("'energy' only"), "{e}");
    }

    #[test]
    fn dahl_lag_follows_travel_not_time() {
        // A reversal from -1 to +1: after travel s the state is 1 − 2·exp(−s/x₀), at any speed.
        for speed in [0.01, 0.3] {
            let dt = 1e-4;
            let n = 400;
            let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
            let v: Vec<f64> = (0..n).map(|k| if k < 100 { -speed } else { speed }).collect();
            let z = vec![0.0; n];
            let x0 = 2e-4;
            let f = Feature::parse("vsign:dahl(0.2mm)").unwrap();
            assert_eq!(f.transform, Transform::Dahl(x0));
            assert_eq!(f.to_string(), "vsign:dahl(0.2mm)");
            let cols = compute_columns(&[f], &Signals { t: &t, v: &v, a: &z, l: &z, f: &z, ext_names: &[], ext: &[] });
            let s_neg = (speed / VSIGN_SCALE).tanh();
            for k in 101..n {
                let travel = (k - 100) as f64 * speed * dt;
                let expect = s_neg - 2.0 * s_neg * (-travel / x0).exp();
                assert_relative_eq!(cols[0][k], expect, epsilon = 1e-9);
            }
        }
        assert!(Feature::parse("vsign:dahl(0ms)").unwrap_err().to_string().contains("positive length"));
    }

    #[test]
    fn delay_shifts_a_ramp() {
        let dt = 1e-3;
        let t: Vec<f64> = (0..100).map(|k| k as f64 * dt).collect();
        let cols = run(&[Feature::parse("u:delay(5.5ms)").unwrap()], &t, &t.clone());
        for k in 10..100 {
            assert_relative_eq!(cols[0][k], t[k] - 0.0055, epsilon = 1e-12);
        }
    }

    #[test]
    fn energy_integrates_force_times_velocity() {
        let dt = 1e-3;
        let n = 1001;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
        let v = vec![0.5; n];
        let f = vec![100.0; n];
        let z = vec![0.0; n];
        let cols = compute_columns(
            &[Feature::raw(Base::Energy), Feature::raw(Base::Travel)],
            &Signals { t: &t, v: &v, a: &z, l: &t, f: &f, ext_names: &[], ext: &[] },
        );
        assert_relative_eq!(cols[0][n - 1], 50.0, epsilon = 1e-9);
        assert_relative_eq!(cols[1][n - 1], 1.0, epsilon = 1e-12);
    }
}
