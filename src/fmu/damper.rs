//! The damper FMU: inputs v, a (and l, u, T where the parameter file uses them) → force F,
//! with the exact partials dF/dv, dF/da and the dissipated energy.

use super::{finite, DamperSource, FmuError, FmuModel};
use crate::registry::damper::{integer, real, string};
use loli_model::features::{Base, FeatureState, Raw, Transform};
use loli_model::model::MAX_INPUTS;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// [`DamperFmu::d_f_d_input`]'s index of the continuous state `energy` (Model Exchange's Jacobian).
const ENERGY_KNOWN: usize = 5;

/// The FMU inputs in the order of [`DamperState::inputs`].
const INPUT_NAMES: [&str; 5] = ["v", "a", "l", "u", "T"];

/// Position of an input's value reference in [`DamperState::inputs`].
fn input_index(vr: u32) -> Option<usize> {
    match vr {
        real::V => Some(0),
        real::A => Some(1),
        real::L => Some(2),
        real::U => Some(3),
        real::T => Some(4),
        _ => None,
    }
}

/// What changes during a run (saved and restored with the FMU state).
#[derive(Clone, Serialize, Deserialize)]
struct DamperState {
    t: f64,
    /// v, a, l, u, T
    inputs: [f64; 5],
    features: FeatureState,
    warned_box: bool,
}

impl DamperState {
    /// The external signals u, T, as the feature resolver indexes them.
    fn ext(&self) -> [f64; 2] {
        [self.inputs[3], self.inputs[4]]
    }
}

/// Model Exchange: the last completed point, from which the feature states advance.
#[derive(Clone, Serialize, Deserialize)]
struct Anchor {
    t: f64,
    inputs: [f64; 5],
    force: f64,
}

/// F and its gradient over the model inputs, at the current inputs and state.
#[derive(Clone, Copy)]
struct Evaluation {
    force: f64,
    gradient: [f64; MAX_INPUTS],
}

#[derive(Clone)]
pub struct DamperFmu {
    resources: PathBuf,
    src: DamperSource,
    iv: Option<usize>,
    ia: Option<usize>,
    d: DamperState,
    /// A master reads F, dF_dv and dF_da together: one evaluation serves all three.
    cache: Option<Evaluation>,
    warnings: Vec<String>,
    me: bool,
    anchor: Option<Anchor>,
}

impl DamperFmu {
    pub fn new(resources: &Path) -> Result<Self, FmuError> {
        Ok(Self::with(resources.to_path_buf(), DamperSource::load(resources, "", 1)?))
    }

    fn with(resources: PathBuf, src: DamperSource) -> Self {
        let damper = &src.damper;
        let features = FeatureState::new(&damper.features, damper.fmu_ext.clone());
        let raw_input = |b: Base| damper.features.iter().position(|f| f.base == b && f.transform == Transform::Raw);
        let (iv, ia) = (raw_input(Base::V), raw_input(Base::A));
        DamperFmu {
            resources,
            src,
            iv,
            ia,
            d: DamperState { t: 0.0, inputs: [0.0, 0.0, 0.0, 0.0, 20.0], features, warned_box: false },
            cache: None,
            warnings: Vec::new(),
            me: false,
            anchor: None,
        }
    }

    /// Swaps the damper, keeping the inputs, the time and the interface set so far (fmpy sets
    /// parameterFile after fmi2SetupExperiment).
    fn reload(&mut self, parameter_file: &str, choice: i32) -> Result<(), FmuError> {
        let src = DamperSource::load(&self.resources, parameter_file, choice)?;
        let (inputs, t, me) = (self.d.inputs, self.d.t, self.me);
        *self = Self::with(self.resources.clone(), src);
        self.d.inputs = inputs;
        self.d.t = t;
        self.me = me;
        Ok(())
    }

    fn anchor_here(&mut self) -> Result<(), FmuError> {
        let force = self.evaluate()?.force;
        self.anchor = Some(Anchor { t: self.d.t, inputs: self.d.inputs, force });
        Ok(())
    }

    fn evaluate(&mut self) -> Result<Evaluation, FmuError> {
        if let Some(c) = self.cache {
            return Ok(c);
        }
        let [v, a, l, ..] = self.d.inputs;
        let ext = self.d.ext();
        let damper = &self.src.damper;
        let n = damper.n_inputs();
        let mut x = [0.0; MAX_INPUTS];
        self.d.features.values(&Raw { t: self.d.t, v, a, l, ext: &ext }, &mut x[..n]);
        let mut gradient = [0.0; MAX_INPUTS];
        let force = damper.model.eval_grad(&x[..n], &mut gradient[..n]);
        if !self.d.warned_box {
            if let Some(w) = damper.box_warning(&x[..n], self.d.t) {
                self.d.warned_box = true;
                self.warnings.push(format!("{w} (reported once)"));
            }
        }
        if !force.is_finite() || gradient[..n].iter().any(|v| !v.is_finite()) {
            return Err(FmuError::NonFiniteForce { inputs: x[..n].to_vec() });
        }
        let e = Evaluation { force, gradient };
        self.cache = Some(e);
        Ok(e)
    }

    /// ∂F/∂(FMU input k), k = 0..5 the inputs v, a, l, u, T and k = 5 the state `energy`: only
    /// raw model inputs depend directly on them.
    fn d_f_d_input(&mut self, k: usize) -> Result<f64, FmuError> {
        let g = self.evaluate()?.gradient;
        let damper = &self.src.damper;
        let mut s = 0.0;
        for (j, f) in damper.features.iter().enumerate() {
            if f.transform != Transform::Raw {
                continue;
            }
            let hit = match (&f.base, k) {
                (Base::V, 0) | (Base::A, 1) | (Base::L, 2) | (Base::Energy, ENERGY_KNOWN) => true,
                (Base::External(_), 3 | 4) => damper.fmu_ext[j] == Some(k - 3),
                _ => false,
            };
            if hit {
                s += g[j];
            }
        }
        Ok(s)
    }
}

impl FmuModel for DamperFmu {
    fn set_real(&mut self, vr: u32, value: f64) -> Result<(), FmuError> {
        let k = input_index(vr).ok_or(FmuError::WrongCausality { kind: "Real", vr, what: "an input" })?;
        self.d.inputs[k] = finite(INPUT_NAMES[k], value)?;
        self.cache = None;
        Ok(())
    }

    fn get_real(&mut self, vr: u32) -> Result<f64, FmuError> {
        if let Some(k) = input_index(vr) {
            return Ok(self.d.inputs[k]);
        }
        match vr {
            real::F => Ok(self.evaluate()?.force),
            real::DF_DV => self.iv.map_or(Ok(0.0), |i| Ok(self.evaluate()?.gradient[i])),
            real::DF_DA => self.ia.map_or(Ok(0.0), |i| Ok(self.evaluate()?.gradient[i])),
            real::ENERGY => Ok(self.d.features.energy()),
            real::POWER => Ok(self.evaluate()?.force * self.d.inputs[0]),
            _ => Err(FmuError::NoVariable { kind: "Real", vr }),
        }
    }

    fn set_integer(&mut self, vr: u32, value: i32) -> Result<(), FmuError> {
        match vr {
            integer::DAMPER => {
                let file = self.src.parameter_file.clone();
                self.reload(&file, value)
            }
            _ => Err(FmuError::WrongCausality { kind: "Integer", vr, what: "settable" }),
        }
    }

    fn get_integer(&mut self, vr: u32) -> Result<i32, FmuError> {
        match vr {
            integer::DAMPER => Ok(self.src.choice),
            integer::DAMPER_FINGERPRINT => Ok(self.src.fingerprint31()),
            _ => Err(FmuError::NoVariable { kind: "Integer", vr }),
        }
    }

    fn set_string(&mut self, vr: u32, value: &str) -> Result<(), FmuError> {
        if vr != string::PARAMETER_FILE {
            return Err(FmuError::NoVariable { kind: "String", vr });
        }
        let choice = self.src.choice;
        self.reload(value, choice)
    }

    fn get_string(&mut self, vr: u32) -> Result<String, FmuError> {
        self.src.get_string(vr, string::PARAMETER_FILE)
    }

    fn setup(&mut self, start_time: f64) {
        self.d.t = start_time;
        self.cache = None;
    }

    fn exit_initialization(&mut self) -> Result<Vec<String>, FmuError> {
        if self.me {
            self.anchor_here()?;
        }
        Ok(vec![self.src.describe()])
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError> {
        let force = self.evaluate()?.force;
        let [v, a, l, ..] = self.d.inputs;
        let ext = self.d.ext();
        let mut features = self.d.features.clone();
        features.advance(&Raw { t, v, a, l, ext: &ext }, force, h);
        if !features.all_finite() {
            return Err(FmuError::NonFiniteState { t: t + h, what: "the damper's feature state (e.g. the dissipated energy)" });
        }
        self.d.features = features;
        self.d.t = t + h;
        self.cache = None;
        Ok(())
    }

    fn set_model_exchange(&mut self) {
        self.me = true;
    }

    fn set_time(&mut self, t: f64) {
        self.d.t = t;
        self.cache = None;
    }

    fn set_states(&mut self, x: &[f64]) -> Result<(), FmuError> {
        let e = finite("state energy", x[0])?;
        self.d.features.set_energy(e);
        self.cache = None;
        Ok(())
    }

    fn completed_step(&mut self) -> Result<(), FmuError> {
        let energy = self.d.features.energy();
        if let Some(a) = self.anchor.take() {
            let h = self.d.t - a.t;
            if h > 0.0 {
                let [v, acc, l, u, temp] = a.inputs;
                let mut features = self.d.features.clone();
                features.advance(&Raw { t: a.t, v, a: acc, l, ext: &[u, temp] }, a.force, h);
                // The energy is the master's continuous state, not the held-value sum.
                features.set_energy(energy);
                if !features.all_finite() {
                    return Err(FmuError::NonFiniteState { t: self.d.t, what: "the damper's feature state" });
                }
                self.d.features = features;
            }
        }
        self.cache = None;
        self.anchor_here()
    }

    fn partial(&mut self, unknown: u32, known: u32) -> Result<f64, FmuError> {
        let k = match known {
            real::ENERGY => ENERGY_KNOWN,
            _ => input_index(known)
                .ok_or_else(|| FmuError::Derivative(format!("value reference {known} is neither an input nor a state")))?,
        };
        match unknown {
            real::F => self.d_f_d_input(k),
            // d(F v)/dx = v dF/dx (+ F for x = v)
            real::POWER => Ok(self.d.inputs[0] * self.d_f_d_input(k)? + if k == 0 { self.evaluate()?.force } else { 0.0 }),
            real::ENERGY => Ok(if k == ENERGY_KNOWN { 1.0 } else { 0.0 }),
            real::DF_DV | real::DF_DA => {
                // Second derivatives by central differences of the exact gradient.
                let j = if unknown == real::DF_DV { self.iv } else { self.ia };
                let Some(j) = j else { return Ok(0.0) };
                let x0 = if k == ENERGY_KNOWN { self.d.features.energy() } else { self.d.inputs[k] };
                let h = 1e-6 * (1.0 + x0.abs());
                let mut at = |x: f64| {
                    if k == ENERGY_KNOWN {
                        self.d.features.set_energy(x);
                    } else {
                        self.d.inputs[k] = x;
                    }
                    self.cache = None;
                    self.evaluate().map(|e| e.gradient[j])
                };
                let (gp, gm) = (at(x0 + h), at(x0 - h));
                at(x0)?;
                Ok((gp? - gm?) / (2.0 * h))
            }
            _ => Err(FmuError::Derivative(format!("value reference {unknown} is not an output"))),
        }
    }

    fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    fn damper_fingerprint(&self) -> Option<u64> {
        Some(self.src.fingerprint)
    }

    fn boxed_clone(&self) -> Box<dyn FmuModel> {
        Box::new(self.clone())
    }

    fn serialize(&self) -> serde_json::Value {
        serde_json::json!({"damper": self.src.to_json(), "dyn": self.d, "me": self.me, "anchor": self.anchor})
    }

    fn deserialize(&mut self, v: &serde_json::Value) -> Result<(), FmuError> {
        let bad = |msg: String| FmuError::Serialized { what: "damper state", msg };
        let d: DamperState = serde_json::from_value(v["dyn"].clone()).map_err(|e| bad(e.to_string()))?;
        let fresh = Self::with(self.resources.clone(), DamperSource::from_json(&v["damper"])?);
        let damper = &fresh.src.damper;
        d.features.check(&damper.features, &damper.fmu_ext).map_err(bad)?;
        if !(d.t.is_finite() && d.inputs.iter().all(|x| x.is_finite())) {
            return Err(bad("the time or an input is not finite".into()));
        }
        let anchor: Option<Anchor> = serde_json::from_value(v["anchor"].clone()).map_err(|e| bad(e.to_string()))?;
        let me = self.me;
        *self = fresh;
        self.d = d;
        self.me = me;
        self.anchor = anchor;
        Ok(())
    }
}
