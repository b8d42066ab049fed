//! The quarter-car FMU: road in, body and wheel motion out; the LOLI damper's implicit
//! acceleration is solved inside.

use super::{finite, DamperSource, FmuError, FmuModel};
use crate::registry::quarter_car::{integer, real, string};
use loli_model::quarter_car::{Guarantee, Integrator, QcOutputs, QcParams, QcState, QuarterCar, RoadKind, EDAMP, WROAD};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Clone, Serialize, Deserialize)]
struct Inputs {
    z0: f64,
    u: f64,
    temp: f64,
}

#[derive(Clone)]
pub struct QuarterCarFmu {
    resources: PathBuf,
    src: DamperSource,
    p: QcParams,
    road_code: i32,
    start_time: f64,
    inputs: Inputs,
    qc: Option<QuarterCar>,
    cache: Option<QcOutputs>,
    warned_box: bool,
    warnings: Vec<String>,
    /// Model Exchange: the master owns the states; `anchor` is its last completed point.
    me: bool,
    anchor: Option<QcState>,
}

/// [`QcState::y`]'s index of each Model Exchange state, in the order of the registry's `STATES`.
fn state_slot(vr: u32) -> usize {
    use loli_model::quarter_car::{V1, V2, Z1, Z2};
    match vr {
        real::Z1 => Z1,
        real::Z2 => Z2,
        real::Z1_DOT => V1,
        real::Z2_DOT => V2,
        real::W_ROAD => WROAD,
        real::E_DAMPER => EDAMP,
        _ => unreachable!("value reference {vr} is not a state of the quarter car"),
    }
}

impl QuarterCarFmu {
    pub fn new(resources: &Path) -> Result<Self, FmuError> {
        Ok(QuarterCarFmu {
            resources: resources.to_path_buf(),
            src: DamperSource::load(resources, "", 1)?,
            p: QcParams::default(),
            road_code: 1,
            start_time: 0.0,
            inputs: Inputs { z0: 0.0, u: 0.0, temp: 20.0 },
            qc: None,
            cache: None,
            warned_box: false,
            warnings: Vec::new(),
            me: false,
            anchor: None,
        })
    }

    /// Builds the quarter car from the parameters (checks them and the well-posedness).
    fn build(&self) -> Result<QuarterCar, FmuError> {
        let mut p = self.p.clone();
        p.road = RoadKind::from_code(self.road_code).ok_or(FmuError::Parameter {
            name: "road",
            value: self.road_code as i64,
            expected: "must be 0 (external), 1 (harmonic), 2 (ISO 8608) or 3 (bump)",
        })?;
        let mut qc = QuarterCar::new(p, self.src.damper.clone()).map_err(FmuError::from_qc)?;
        qc.state.t = self.start_time;
        qc.state.z0_ext = self.inputs.z0;
        qc.state.ext = [self.inputs.u, self.inputs.temp];
        Ok(qc)
    }

    fn qc(&mut self) -> Result<&mut QuarterCar, FmuError> {
        if self.qc.is_none() {
            self.qc = Some(self.build()?);
        }
        Ok(self.qc.as_mut().unwrap())
    }

    fn outputs(&mut self) -> Result<QcOutputs, FmuError> {
        if let Some(o) = self.cache {
            return Ok(o);
        }
        let o = self.qc()?.outputs().map_err(FmuError::from_qc)?;
        let vals = [o.z1, o.z2, o.z1_dot, o.z2_dot, o.z1_ddot, o.z2_ddot, o.l, o.l_dot, o.l_ddot, o.f_d, o.f_tyre];
        if vals.iter().any(|v| !v.is_finite()) {
            return Err(FmuError::NonFiniteOutputs { t: self.qc()?.state.t });
        }
        self.cache = Some(o);
        // Once per new point, not once per variable read.
        self.check_box();
        Ok(o)
    }

    fn param_mut(&mut self, vr: u32) -> Option<&mut f64> {
        Some(match vr {
            real::M1 => &mut self.p.m1,
            real::M2 => &mut self.p.m2,
            real::K1 => &mut self.p.k1,
            real::K2 => &mut self.p.k2,
            real::ROAD_FREQUENCY => &mut self.p.road_frequency,
            real::ROAD_AMPLITUDE => &mut self.p.road_amplitude,
            real::VEHICLE_SPEED => &mut self.p.vehicle_speed,
            real::BUMP_LENGTH => &mut self.p.bump_length,
            real::BUMP_START => &mut self.p.bump_start,
            real::INTERNAL_STEP => &mut self.p.internal_step,
            real::DAMPER_LENGTH_OFFSET => &mut self.p.damper_length_offset,
            real::RTOL => &mut self.p.rtol,
            real::ATOL => &mut self.p.atol,
            real::METRICS_START => &mut self.p.metrics_start,
            _ => return None,
        })
    }

    fn check_box(&mut self) {
        if self.warned_box {
            return;
        }
        let (Some(qc), Some(o)) = (&self.qc, self.cache) else {
            return;
        };
        if let Some(w) = qc.damper.box_warning(&qc.model_inputs(o.l_ddot), qc.state.t) {
            self.warned_box = true;
            self.warnings.push(format!("{w} (reported once)"));
        }
    }
}

impl FmuModel for QuarterCarFmu {
    fn set_real(&mut self, vr: u32, value: f64) -> Result<(), FmuError> {
        match vr {
            real::Z0 => {
                self.inputs.z0 = finite("z0", value)?;
                if let Some(qc) = &mut self.qc {
                    if self.me {
                        // W_road is the master's state: no jump work is added behind its back.
                        qc.state.z0_ext = value;
                    } else {
                        qc.set_z0(value);
                    }
                }
            }
            real::U | real::T => {
                let name = if vr == real::U { "u" } else { "T" };
                let v = finite(name, value)?;
                if vr == real::U {
                    self.inputs.u = v
                } else {
                    self.inputs.temp = v
                }
                if let Some(qc) = &mut self.qc {
                    qc.set_ext([self.inputs.u, self.inputs.temp]);
                }
            }
            _ => {
                let slot = self.param_mut(vr).ok_or(FmuError::WrongCausality { kind: "Real", vr, what: "settable" })?;
                if !value.is_finite() {
                    let name = crate::registry::find(crate::registry::quarter_car::VARIABLES, crate::registry::Kind::Real, vr)
                        .map_or_else(|| format!("value reference {vr}"), |v| v.name.to_string());
                    return Err(FmuError::NotFinite { name: format!("parameter {name}"), value });
                }
                *slot = value;
                self.qc = None;
            }
        }
        self.cache = None;
        Ok(())
    }

    fn get_real(&mut self, vr: u32) -> Result<f64, FmuError> {
        if let Some(v) = self.param_mut(vr) {
            return Ok(*v);
        }
        match vr {
            real::Z0 => return Ok(self.inputs.z0),
            real::U => return Ok(self.inputs.u),
            real::T => return Ok(self.inputs.temp),
            _ => {}
        }
        let o = self.outputs()?;
        let qc = self.qc()?;
        let s = &qc.state;
        Ok(match vr {
            real::Z1 => o.z1,
            real::Z2 => o.z2,
            real::Z1_DOT => o.z1_dot,
            real::Z2_DOT => o.z2_dot,
            real::Z1_DDOT => o.z1_ddot,
            real::Z2_DDOT => o.z2_ddot,
            real::L => o.l,
            real::L_DOT => o.l_dot,
            real::L_DDOT => o.l_ddot,
            real::F_D => o.f_d,
            real::F_TYRE => o.f_tyre,
            real::Z0_ROAD => o.z0,
            real::WELLPOSEDNESS_MARGIN => s.min_margin.min(o.margin),
            real::W_ROAD => s.y[WROAD],
            real::E_DAMPER => s.y[EDAMP],
            real::E_STORED => qc.stored_energy(),
            real::P_ROAD => o.p_road,
            real::P_DAMPER => o.f_d * o.l_dot,
            real::NEWTON_ITERATIONS_MEAN => {
                if s.total_solves == 0 {
                    0.0
                } else {
                    s.total_iterations as f64 / s.total_solves as f64
                }
            }
            real::COMFORT_WK_RMS => qc.ride().comfort_wk_rms,
            real::TYRE_LOAD_DYN_RMS => qc.ride().tyre_load_dyn_rms,
            real::TYRE_LIFTOFF_FRACTION => qc.ride().tyre_liftoff_fraction,
            real::TRAVEL_RMS => qc.ride().travel_rms,
            real::TRAVEL_MAX => qc.ride().travel_max,
            real::DAMPER_POWER_MEAN => qc.ride().damper_power_mean,
            _ => return Err(FmuError::NoVariable { kind: "Real", vr }),
        })
    }

    fn set_integer(&mut self, vr: u32, value: i32) -> Result<(), FmuError> {
        match vr {
            integer::ROAD => self.road_code = value,
            integer::ROAD_CLASS => self.p.road_class = value,
            integer::ROAD_SEED => self.p.road_seed = value,
            integer::INTEGRATOR => {
                self.p.integrator = match value {
                    0 => Integrator::Adaptive,
                    1 => Integrator::FixedRk4,
                    _ => {
                        return Err(FmuError::Parameter {
                            name: "integrator",
                            value: value as i64,
                            expected: "must be 0 (adaptive) or 1 (fixed RK4)",
                        })
                    }
                }
            }
            integer::DAMPER => {
                self.src = DamperSource::load(&self.resources, &self.src.parameter_file.clone(), value)?;
                self.warned_box = false;
            }
            integer::MAX_STAGES => {
                if value < 7 {
                    return Err(FmuError::Parameter { name: "max_stages", value: value as i64, expected: "must be at least 7" });
                }
                self.p.max_stages = value as u64;
            }
            _ => return Err(FmuError::WrongCausality { kind: "Integer", vr, what: "settable" }),
        }
        self.qc = None;
        self.cache = None;
        Ok(())
    }

    fn get_integer(&mut self, vr: u32) -> Result<i32, FmuError> {
        match vr {
            integer::ROAD => Ok(self.road_code),
            integer::ROAD_CLASS => Ok(self.p.road_class),
            integer::ROAD_SEED => Ok(self.p.road_seed),
            integer::INTEGRATOR => Ok(match self.p.integrator {
                Integrator::Adaptive => 0,
                Integrator::FixedRk4 => 1,
            }),
            integer::MAX_STAGES => Ok(self.p.max_stages.min(i32::MAX as u64) as i32),
            integer::DAMPER => Ok(self.src.choice),
            integer::DAMPER_FINGERPRINT => Ok(self.src.fingerprint31()),
            integer::NEWTON_ITERATIONS => Ok(self.qc()?.state.last_iterations as i32),
            integer::INTERNAL_STEPS => Ok(self.qc()?.state.total_steps.min(i32::MAX as u64) as i32),
            _ => Err(FmuError::NoVariable { kind: "Integer", vr }),
        }
    }

    fn set_string(&mut self, vr: u32, value: &str) -> Result<(), FmuError> {
        if vr != string::PARAMETER_FILE {
            return Err(FmuError::NoVariable { kind: "String", vr });
        }
        self.src = DamperSource::load(&self.resources, value, self.src.choice)?;
        self.qc = None;
        self.cache = None;
        self.warned_box = false;
        Ok(())
    }

    fn get_string(&mut self, vr: u32) -> Result<String, FmuError> {
        self.src.get_string(vr, string::PARAMETER_FILE)
    }

    fn setup(&mut self, start_time: f64) {
        self.start_time = start_time;
        self.qc = None;
        self.cache = None;
    }

    fn exit_initialization(&mut self) -> Result<Vec<String>, FmuError> {
        let qc = self.build()?;
        let proof = match (qc.guarantee(), qc.certificate()) {
            (Guarantee::Box, Some(c)) => format!(
                "well-posedness proven over the model's box: 1 + mu*dF/da >= {:.4} (certified lower bound, {} boxes; smallest value found {:.4})",
                c.bound, c.boxes, c.worst
            ),
            (Guarantee::PerSolve(_), Some(c)) => format!(
                "well-posedness proven at every solve along the acceleration: the damper has derived or memory inputs, whose product box holds input combinations no trajectory reaches (there 1 + mu*dF/da falls to {:.4}), so each solve proves 1 + mu*dF/da > 0 over the acceleration's whole range at its own inputs (a unique root), on the exact line of the solve, where the local models that share their Gaussian along the acceleration blend into a few: one 1-D branch and bound per solve, before Newton runs; a solve where it cannot be proven is refused with its point",
                c.worst
            ),
            _ => "the damper does not depend on the acceleration: the equation is explicit".into(),
        };
        let note = format!("{}; {proof} for m1 = {} kg, m2 = {} kg", self.src.describe(), qc.p.m1, qc.p.m2);
        if self.me {
            self.anchor = Some(qc.state.clone());
        }
        self.qc = Some(qc);
        self.cache = None;
        Ok(vec![note])
    }

    fn do_step(&mut self, _t: f64, h: f64) -> Result<(), FmuError> {
        self.qc()?.advance(h).map_err(FmuError::from_qc)?;
        self.cache = None;
        Ok(())
    }

    fn set_model_exchange(&mut self) {
        self.me = true;
    }

    fn set_time(&mut self, t: f64) {
        if let Ok(qc) = self.qc() {
            qc.state.t = t;
        } else {
            self.start_time = t;
        }
        self.cache = None;
    }

    fn set_states(&mut self, x: &[f64]) -> Result<(), FmuError> {
        let states = crate::registry::quarter_car::STATES;
        for (i, &(vr, _)) in states.iter().enumerate() {
            if !x[i].is_finite() {
                return Err(FmuError::NotFinite {
                    name: format!("state {}", crate::registry::name_of(crate::registry::quarter_car::VARIABLES, vr)),
                    value: x[i],
                });
            }
        }
        let qc = self.qc()?;
        for (i, &(vr, _)) in states.iter().enumerate() {
            qc.state.y[state_slot(vr)] = x[i];
        }
        qc.state.features.set_energy(qc.state.y[EDAMP]);
        self.cache = None;
        Ok(())
    }

    fn completed_step(&mut self) -> Result<(), FmuError> {
        let anchor = match self.anchor.take() {
            Some(a) => a,
            None => self.qc()?.state.clone(),
        };
        let qc = self.qc()?;
        if let Err(e) = qc.complete_step(&anchor) {
            self.anchor = Some(anchor);
            return Err(FmuError::from_qc(e));
        }
        self.anchor = Some(qc.state.clone());
        self.cache = None;
        Ok(())
    }

    fn next_time_event(&mut self, t: f64) -> Option<f64> {
        self.qc().ok()?.next_road_event(t)
    }

    fn partial(&mut self, _unknown: u32, _known: u32) -> Result<f64, FmuError> {
        Err(FmuError::Derivative("the quarter car does not provide directional derivatives".into()))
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
        serde_json::json!({
            "damper": self.src.to_json(),
            "qc_params": self.p,
            "road_code": self.road_code,
            "start_time": self.start_time,
            "inputs": self.inputs,
            "state": self.qc.as_ref().map(|q| &q.state),
            "warned_box": self.warned_box,
            "anchor": self.anchor,
        })
    }

    fn deserialize(&mut self, v: &serde_json::Value) -> Result<(), FmuError> {
        let bad = |e: serde_json::Error| FmuError::Serialized { what: "quarter-car state", msg: e.to_string() };
        self.src = DamperSource::from_json(&v["damper"])?;
        self.p = serde_json::from_value(v["qc_params"].clone()).map_err(bad)?;
        self.road_code = serde_json::from_value(v["road_code"].clone()).map_err(bad)?;
        self.start_time = serde_json::from_value(v["start_time"].clone()).map_err(bad)?;
        self.inputs = serde_json::from_value(v["inputs"].clone()).map_err(bad)?;
        self.warned_box = serde_json::from_value(v["warned_box"].clone()).map_err(bad)?;
        self.anchor = serde_json::from_value(v["anchor"].clone()).map_err(bad)?;
        let state: Option<QcState> = serde_json::from_value(v["state"].clone()).map_err(bad)?;
        self.cache = None;
        self.qc = match state {
            None => None,
            Some(st) => {
                let mut qc = self.build()?;
                let invalid = |msg: String| FmuError::Serialized { what: "quarter-car state", msg };
                st.features.check(&qc.damper.features, &qc.damper.fmu_ext).map_err(invalid)?;
                if !(st.t.is_finite() && st.y.iter().chain(&st.ext).all(|x| x.is_finite()) && st.z0_ext.is_finite()) {
                    return Err(invalid("the time, a state or an input is not finite".into()));
                }
                qc.state = st;
                Some(qc)
            }
        };
        Ok(())
    }
}
