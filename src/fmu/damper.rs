//! The damper FMU: inputs v, a (and l, u, T where the parameter file uses them) → force F,
//! with the exact partials dF/dv, dF/da and the dissipated energy.

use super::{finite, DamperSource, FmuModel, StepError};
use crate::features::{FeatureState, Raw};
use crate::md::damper::{real, string};
use crate::model::MAX_INPUTS;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const INPUT_NAMES: [&str; 5] = ["v", "a", "l", "u", "T"];

/// Position of an input's value reference in `Dyn::inputs`.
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

#[derive(Clone, Serialize, Deserialize)]
struct Dyn {
    t: f64,
    /// v, a, l, u, T
    inputs: [f64; 5],
    features: FeatureState,
    warned_box: bool,
}

#[derive(Clone)]
pub struct DamperFmu {
    resources: PathBuf,
    src: DamperSource,
    iv: Option<usize>,
    ia: Option<usize>,
    d: Dyn,
    /// F and its gradient at the current inputs and state (a master reads F, dF_dv, dF_da
    /// together: one evaluation serves all three).
    cache: Option<(f64, [f64; MAX_INPUTS])>,
    warnings: Vec<String>,
}

impl DamperFmu {
    pub fn new(resources: &Path) -> Result<Self, String> {
        Ok(Self::with(resources.to_path_buf(), DamperSource::load(resources, "")?))
    }

    fn with(resources: PathBuf, src: DamperSource) -> Self {
        let damper = &src.damper;
        let features = FeatureState::new(&damper.features, damper.fmu_ext.clone());
        let iv = damper.features.iter().position(|f| f.to_string() == "v");
        let ia = damper.features.iter().position(|f| f.to_string() == "a");
        DamperFmu {
            resources,
            src,
            iv,
            ia,
            d: Dyn { t: 0.0, inputs: [0.0, 0.0, 0.0, 0.0, 20.0], features, warned_box: false },
            cache: None,
            warnings: Vec::new(),
        }
    }

    fn raw(&self) -> ([f64; 2], f64, f64, f64, f64) {
        let i = &self.d.inputs;
        ([i[3], i[4]], i[0], i[1], i[2], self.d.t)
    }

    /// Model inputs, F and ∂F/∂(model input j).
    fn evaluate(&mut self) -> Result<(f64, [f64; MAX_INPUTS]), String> {
        if let Some(c) = self.cache {
            return Ok(c);
        }
        let (ext, v, a, l, t) = self.raw();
        let n = self.src.damper.n_inputs();
        let mut x = [0.0; MAX_INPUTS];
        self.d.features.values(&Raw { t, v, a, l, ext: &ext }, &mut x[..n]);
        let mut g = [0.0; MAX_INPUTS];
        let f = self.src.damper.model.eval_grad(&x[..n], &mut g[..n]);
        if !self.d.warned_box {
            if let Some(j) = self.src.damper.model.first_outside(&x[..n]) {
                self.d.warned_box = true;
                self.warnings.push(format!(
                    "damper input {} = {} at t = {} s is outside the training box [{}, {}]: the model extrapolates linearly (reported once)",
                    self.src.damper.features[j], x[j], t, self.src.damper.model.lo()[j], self.src.damper.model.hi()[j]
                ));
            }
        }
        if !f.is_finite() || g[..n].iter().any(|v| !v.is_finite()) {
            return Err(format!("the damper force is not finite at model inputs {:?}", &x[..n]));
        }
        self.cache = Some((f, g));
        Ok((f, g))
    }

    /// ∂F/∂(FMU input k): only raw model inputs depend directly on an FMU input.
    fn d_f_d_input(&mut self, k: usize) -> Result<f64, String> {
        let (_, g) = self.evaluate()?;
        let mut s = 0.0;
        for (j, f) in self.src.damper.features.iter().enumerate() {
            if f.transform != crate::features::Transform::Raw {
                continue;
            }
            let hit = match (&f.base, k) {
                (crate::features::Base::V, 0) | (crate::features::Base::A, 1) | (crate::features::Base::L, 2) => true,
                (crate::features::Base::External(_), 3 | 4) => self.src.damper.fmu_ext[j] == Some(k - 3),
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
    fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String> {
        let k = input_index(vr).ok_or_else(|| format!("Real value reference {vr} is not an input"))?;
        self.d.inputs[k] = finite(INPUT_NAMES[k], value)?;
        self.cache = None;
        Ok(())
    }

    fn get_real(&mut self, vr: u32) -> Result<f64, String> {
        if let Some(k) = input_index(vr) {
            return Ok(self.d.inputs[k]);
        }
        match vr {
            real::F => Ok(self.evaluate()?.0),
            real::DF_DV => self.iv.map_or(Ok(0.0), |i| Ok(self.evaluate()?.1[i])),
            real::DF_DA => self.ia.map_or(Ok(0.0), |i| Ok(self.evaluate()?.1[i])),
            real::ENERGY => Ok(self.d.features.energy()),
            _ => Err(format!("no Real variable with value reference {vr}")),
        }
    }

    fn set_string(&mut self, vr: u32, value: &str) -> Result<(), String> {
        if vr != string::PARAMETER_FILE {
            return Err(format!("no String variable with value reference {vr}"));
        }
        let src = DamperSource::load(&self.resources, value)?;
        let inputs = self.d.inputs;
        *self = Self::with(self.resources.clone(), src);
        self.d.inputs = inputs;
        Ok(())
    }

    fn get_string(&mut self, vr: u32) -> Result<String, String> {
        self.src.get_string(vr, string::PARAMETER_FILE)
    }

    fn setup(&mut self, start_time: f64) {
        self.d.t = start_time;
        self.cache = None;
    }

    fn exit_initialization(&mut self) -> Result<Vec<String>, String> {
        let m = &self.src.damper.model;
        Ok(vec![format!(
            "damper model from {}: inputs [{}], {} local models",
            self.src.loaded_from.display(),
            self.src.damper.features.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(", "),
            m.n_models()
        )])
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), StepError> {
        let (f, _) = self.evaluate().map_err(StepError::Error)?;
        let (ext, v, a, l, _) = self.raw();
        self.d.features.advance(&Raw { t, v, a, l, ext: &ext }, f, h);
        self.d.t = t + h;
        self.cache = None;
        Ok(())
    }

    fn partial(&mut self, unknown: u32, known: u32) -> Result<f64, String> {
        let k = input_index(known).ok_or_else(|| format!("directional derivative: value reference {known} is not an input"))?;
        match unknown {
            real::F => self.d_f_d_input(k),
            real::ENERGY => Ok(0.0),
            real::DF_DV | real::DF_DA => {
                // Second derivatives by central differences of the exact gradient.
                let j = if unknown == real::DF_DV { self.iv } else { self.ia };
                let Some(j) = j else { return Ok(0.0) };
                let x0 = self.d.inputs[k];
                let h = 1e-6 * (1.0 + x0.abs());
                let mut at = |x: f64| {
                    self.d.inputs[k] = x;
                    self.cache = None;
                    self.evaluate().map(|e| e.1[j])
                };
                let (gp, gm) = (at(x0 + h), at(x0 - h));
                at(x0)?;
                Ok((gp? - gm?) / (2.0 * h))
            }
            _ => Err(format!("directional derivative: value reference {unknown} is not an output")),
        }
    }

    fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    fn boxed_clone(&self) -> Box<dyn FmuModel> {
        Box::new(self.clone())
    }

    fn serialize(&self) -> serde_json::Value {
        serde_json::json!({"damper": self.src.to_json(), "dyn": self.d})
    }

    fn deserialize(&mut self, v: &serde_json::Value) -> Result<(), String> {
        let d: Dyn = serde_json::from_value(v["dyn"].clone()).map_err(|e| format!("serialized damper state: {e}"))?;
        *self = Self::with(self.resources.clone(), DamperSource::from_json(&v["damper"])?);
        self.d = d;
        Ok(())
    }
}
