//! The FMI 2.0 instance, co-simulation or Model Exchange: the state machine, causality and
//! range checks, status codes and logging, common to every model (Reference-FMUs'
//! `fmi2Functions.c`, in safe Rust).

use crate::fmu::{FmuError, FmuModel};
use crate::registry::{Causality, Kind, Variable};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u32)]
pub enum Status {
    Ok = 0,
    Warning = 1,
    Discard = 2,
    Error = 3,
    Fatal = 4,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    Terminated,
    Error,
    Fatal,
    /// Model Exchange
    EventMode,
    ContinuousTimeMode,
}

impl State {
    fn bit(self) -> u32 {
        1 << (self as u32)
    }
}

/// Allowed-state masks, one per group of API functions.
pub mod mask {
    use super::State::*;
    pub const fn b(s: super::State) -> u32 {
        1 << (s as u32)
    }
    const ME: u32 = b(EventMode) | b(ContinuousTimeMode);
    pub const SET_DEBUG_LOGGING: u32 =
        b(Instantiated) | b(InitializationMode) | b(StepComplete) | b(StepFailed) | b(Terminated) | b(Error) | ME;
    pub const SETUP_EXPERIMENT: u32 = b(Instantiated);
    pub const ENTER_INITIALIZATION_MODE: u32 = b(Instantiated);
    pub const EXIT_INITIALIZATION_MODE: u32 = b(InitializationMode);
    pub const TERMINATE: u32 = b(StepComplete) | b(StepFailed) | ME;
    pub const RESET: u32 = SET_DEBUG_LOGGING;
    /// (Instantiated: parameters and inputs only, see [`super::Instance::readable`])
    pub const GET: u32 = b(Instantiated) | b(InitializationMode) | b(StepComplete) | b(StepFailed) | b(Terminated) | b(Error) | ME;
    pub const SET: u32 = b(Instantiated) | b(InitializationMode) | b(StepComplete) | ME;
    pub const ENTER_EVENT_MODE: u32 = ME;
    pub const NEW_DISCRETE_STATES: u32 = b(EventMode);
    pub const ENTER_CONTINUOUS_TIME_MODE: u32 = b(EventMode);
    pub const COMPLETED_INTEGRATOR_STEP: u32 = b(ContinuousTimeMode);
    pub const SET_TIME: u32 = ME;
    pub const SET_CONTINUOUS_STATES: u32 = ME;
    pub const GET_ME: u32 = b(InitializationMode) | b(Terminated) | b(Error) | ME;
    /// the nominals are the model's, known from instantiation on (FMI 2.0, table 3.5.1)
    pub const GET_NOMINALS: u32 = GET_ME | b(Instantiated);
    pub const FMU_STATE: u32 = SET_DEBUG_LOGGING;
    pub const DIRECTIONAL_DERIVATIVE: u32 = GET;
    pub const DO_STEP: u32 = b(StepComplete);
    pub const CANCEL_STEP: u32 = 0;
    pub const GET_STATUS: u32 = b(StepComplete) | b(StepFailed) | b(Terminated);
    pub const SET_INPUT_DERIVATIVES: u32 = SET;
    pub const GET_OUTPUT_DERIVATIVES: u32 = b(StepComplete) | b(StepFailed) | b(Terminated) | b(Error);
}

/// A state runs the damper it was saved with; restored into an instance that runs another, it
/// would swap the damper silently: refused, naming both fingerprints.
fn same_damper(state: &dyn FmuModel, current: &dyn FmuModel) -> Result<(), String> {
    match (state.damper_fingerprint(), current.damper_fingerprint()) {
        (Some(a), Some(b)) if a != b => Err(format!(
            "the state was saved with the damper of fingerprint {}, this instance runs the damper of fingerprint {}",
            loli_model::params::fold31(a),
            loli_model::params::fold31(b)
        )),
        _ => Ok(()),
    }
}

/// The interface an instance serves, as a state names it.
fn interface(me: bool) -> &'static str {
    if me {
        "Model Exchange"
    } else {
        "co-simulation"
    }
}

/// The version of the serialized FMU state's layout.
pub const STATE_VERSION: u32 = 3;

/// How the instance reaches the master's logger: (status, category, message).
pub type LogFn = Box<dyn Fn(Status, &str, &str) + Send>;

pub struct Instance {
    pub name: String,
    log: LogFn,
    logging_on: bool,
    categories: Vec<String>,
    pub state: State,
    model: Box<dyn FmuModel>,
    initial: Box<dyn FmuModel>,
    guid: &'static str,
    vars: &'static [Variable],
    /// Model Exchange's (state, derivative) value references; `me`: instantiated for it.
    states: &'static [(u32, u32)],
    me: bool,
    /// serves the FMI 3.0 API (the same state machine; messages name the FMI 3.0 functions)
    fmi3: bool,
    pub time: f64,
    start_time: f64,
    stop_time: Option<f64>,
    pub last_successful_time: f64,
    /// Keeps the strings handed out by fmi2GetString alive until the next call.
    pub string_buf: Vec<std::ffi::CString>,
}

/// A saved FMU state.
pub struct Snapshot {
    model: Box<dyn FmuModel>,
    /// saved by a Model Exchange instance (its call sequence and state differ from CS)
    me: bool,
    state: State,
    time: f64,
    start_time: f64,
    stop_time: Option<f64>,
    last_successful_time: f64,
}

impl Instance {
    pub fn new(
        name: String,
        info: &crate::registry::ModelInfo,
        me: bool,
        mut model: Box<dyn FmuModel>,
        log: LogFn,
        logging_on: bool,
        fmi3: bool,
    ) -> Self {
        if me {
            model.set_model_exchange();
        }
        let (guid, vars, states) = (info.guid, info.variables, info.states);
        let initial = model.boxed_clone();
        Instance {
            name,
            log,
            logging_on,
            categories: Vec::new(),
            state: State::Instantiated,
            model,
            initial,
            guid,
            vars,
            states,
            me,
            fmi3,
            time: 0.0,
            start_time: 0.0,
            stop_time: None,
            last_successful_time: 0.0,
            string_buf: Vec::new(),
        }
    }

    /// The name of the API function `fmi2` stands for, in the API this instance serves.
    pub fn f(&self, fmi2: &'static str) -> &'static str {
        if !self.fmi3 {
            return fmi2;
        }
        match fmi2 {
            "fmi2SetupExperiment" => "fmi3EnterInitializationMode",
            "fmi2GetReal" => "fmi3GetFloat64",
            "fmi2SetReal" => "fmi3SetFloat64",
            "fmi2GetInteger" => "fmi3GetInt32",
            "fmi2SetInteger" => "fmi3SetInt32",
            "fmi2SetFMUstate" => "fmi3SetFMUState",
            "fmi2DeSerializeFMUstate" => "fmi3DeserializeFMUState",
            "fmi2SetDebugLogging" => "fmi3SetDebugLogging",
            "fmi2ExitInitializationMode" => "fmi3ExitInitializationMode",
            "fmi2GetBoolean" => "fmi3GetBoolean",
            "fmi2GetString" => "fmi3GetString",
            "fmi2SetString" => "fmi3SetString",
            "fmi2DoStep" => "fmi3DoStep",
            "fmi2SetTime" => "fmi3SetTime",
            "fmi2SetContinuousStates" => "fmi3SetContinuousStates",
            "fmi2CompletedIntegratorStep" => "fmi3CompletedIntegratorStep",
            "fmi2GetDirectionalDerivative" => "fmi3GetDirectionalDerivative",
            other => other,
        }
    }

    /// Logs; informational messages only with logging on (and their category enabled).
    pub fn log(&self, status: Status, category: &str, msg: &str) {
        let shown = match status {
            Status::Ok => self.logging_on && (self.categories.is_empty() || self.categories.iter().any(|c| c == category || c == "logAll")),
            _ => true,
        };
        if shown {
            (self.log)(status, category, msg);
        }
    }

    /// An error: logged, and the instance moves to Error (or Fatal).
    pub fn fail(&mut self, status: Status, msg: &str) -> Status {
        self.log(status, if status >= Status::Error { "logStatusError" } else { "logStatusWarning" }, msg);
        match status {
            Status::Error => self.state = State::Error,
            Status::Fatal => self.state = State::Fatal,
            _ => {}
        }
        status
    }

    /// Checks the call against the allowed-state mask.
    pub fn allowed(&mut self, function: &str, mask: u32) -> bool {
        if mask & self.state.bit() != 0 {
            return true;
        }
        let msg = format!("{function}: Illegal call sequence: not allowed in state {:?}", self.state);
        self.fail(Status::Error, &msg);
        false
    }

    /// A warning (an input beyond the training box) goes to the logger with status Warning,
    /// and the call still returns OK: the values are valid, and PyFMI raises on any status
    /// but OK from a get, a set or a step, so a returned Warning would end its simulation.
    fn flush_warnings(&mut self) -> Status {
        for m in &self.model.take_warnings() {
            self.log(Status::Warning, "logStatusWarning", m);
        }
        Status::Ok
    }

    pub fn set_debug_logging(&mut self, on: bool, categories: Vec<String>) -> Status {
        for c in &categories {
            if !["logEvents", "logStatusWarning", "logStatusError", "logAll"].contains(&c.as_str()) {
                let msg = format!("{}: unknown log category '{c}'", self.f("fmi2SetDebugLogging"));
                return self.fail(Status::Error, &msg);
            }
        }
        self.logging_on = on;
        self.categories = categories;
        Status::Ok
    }

    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Status {
        if !start.is_finite() || stop.is_some_and(|s| !(s >= start)) {
            let msg = format!("{}: start time {start} and stop time {stop:?} are not a valid interval", self.f("fmi2SetupExperiment"));
            return self.fail(Status::Error, &msg);
        }
        self.start_time = start;
        self.stop_time = stop;
        self.time = start;
        self.last_successful_time = start;
        self.model.setup(start);
        Status::Ok
    }

    pub fn enter_initialization_mode(&mut self) -> Status {
        self.state = State::InitializationMode;
        Status::Ok
    }

    pub fn exit_initialization_mode(&mut self) -> Status {
        match self.model.exit_initialization() {
            Ok(notes) => {
                for n in notes {
                    self.log(Status::Ok, "logEvents", &n);
                }
                self.state = if self.me { State::EventMode } else { State::StepComplete };
                self.flush_warnings()
            }
            Err(e) => self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2ExitInitializationMode"))),
        }
    }

    pub fn terminate(&mut self) -> Status {
        self.state = State::Terminated;
        Status::Ok
    }

    pub fn reset(&mut self) -> Status {
        self.model = self.initial.boxed_clone();
        self.state = State::Instantiated;
        self.time = 0.0;
        self.start_time = 0.0;
        self.stop_time = None;
        self.last_successful_time = 0.0;
        Status::Ok
    }

    fn var(&self, kind: Kind, vr: u32) -> Option<&'static Variable> {
        crate::registry::find(self.vars, kind, vr)
    }

    /// Checks that `vr` of `kind` may be set now.
    fn settable(&mut self, function: &str, kind: Kind, vr: u32) -> Result<&'static Variable, Status> {
        let Some(v) = self.var(kind, vr) else {
            let msg = format!("{function}: no {kind:?} variable with value reference {vr}");
            return Err(self.fail(Status::Error, &msg));
        };
        let ok = match v.causality {
            Causality::Input => true,
            Causality::Parameter => {
                matches!(self.state, State::Instantiated | State::InitializationMode)
            }
            _ => false,
        };
        if !ok {
            let msg = format!("{function}: variable {} ({:?}) cannot be set in state {:?}", v.name, v.causality, self.state);
            return Err(self.fail(Status::Error, &msg));
        }
        Ok(v)
    }

    /// Refuses a value outside the variable's declared range, naming both.
    fn in_range(&mut self, function: &str, v: &Variable, x: f64) -> Result<(), Status> {
        let low = v.min.is_some_and(|m| x < m);
        let high = v.max.is_some_and(|m| x > m);
        if low || high {
            let (which, bound) = if low { ("minimum", v.min) } else { ("maximum", v.max) };
            let b = bound.unwrap_or_default();
            let (x, b) = if v.kind == Kind::Integer {
                ((x as i64).to_string(), (b as i64).to_string())
            } else {
                (format!("{x:?}"), format!("{b:?}"))
            };
            let msg = format!("{function}: {} = {x} is beyond its {which} {b} (modelDescription.xml)", v.name);
            return Err(self.fail(Status::Error, &msg));
        }
        Ok(())
    }

    fn check_vr(&mut self, function: &str, kind: Kind, vr: u32) -> Result<&'static Variable, Status> {
        match self.var(kind, vr) {
            Some(v) => Ok(v),
            None => {
                let msg = format!("{function}: no {kind:?} variable with value reference {vr}");
                Err(self.fail(Status::Error, &msg))
            }
        }
    }

    /// Before initialization a parameter or an input has its value (its start, or what was
    /// set), and reading it is allowed, though FMI 2.0 lists no getter there: PyFMI users read
    /// parameters right after `load_fmu`, and an Error would leave the instance unusable for
    /// the run that follows. Any other variable has no value yet.
    fn readable(&mut self, function: &str, v: &Variable) -> Result<(), Status> {
        if self.state == State::Instantiated && !matches!(v.causality, Causality::Parameter | Causality::Input) {
            let msg = format!(
                "{function}: {} ({:?}) has no value before initialization (only parameters and inputs can be read in state Instantiated)",
                v.name, v.causality
            );
            return Err(self.fail(Status::Error, &msg));
        }
        Ok(())
    }

    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Status {
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            let v = match self.check_vr(self.f("fmi2GetReal"), Kind::Real, *vr) {
                Ok(v) => v,
                Err(s) => return s,
            };
            if let Err(s) = self.readable(self.f("fmi2GetReal"), v) {
                return s;
            }
            match self.model.get_real(*vr) {
                Ok(x) if x.is_finite() => *o = x,
                Ok(x) => return self.fail(Status::Error, &format!("{}: {} = {x} is not finite", self.f("fmi2GetReal"), v.name)),
                Err(e) => return self.fail(Status::Error, &format!("{}: {}: {e}", self.f("fmi2GetReal"), v.name)),
            }
        }
        self.flush_warnings()
    }

    pub fn set_real(&mut self, vrs: &[u32], vals: &[f64]) -> Status {
        for (vr, x) in vrs.iter().zip(vals) {
            if let Some(i) = self.me_state_index(*vr) {
                if let Err(s) = self.set_one_state(i, *x) {
                    return s;
                }
                continue;
            }
            match self.settable(self.f("fmi2SetReal"), Kind::Real, *vr) {
                Ok(v) => {
                    if let Err(s) = self.in_range(self.f("fmi2SetReal"), v, *x) {
                        return s;
                    }
                }
                Err(s) => return s,
            }
            if let Err(e) = self.model.set_real(*vr, *x) {
                return self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2SetReal")));
            }
        }
        Status::Ok
    }

    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Status {
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            if let Err(s) =
                self.check_vr(self.f("fmi2GetInteger"), Kind::Integer, *vr).and_then(|v| self.readable(self.f("fmi2GetInteger"), v))
            {
                return s;
            }
            match self.model.get_integer(*vr) {
                Ok(x) => *o = x,
                Err(e) => return self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2GetInteger"))),
            }
        }
        Status::Ok
    }

    pub fn set_integer(&mut self, vrs: &[u32], vals: &[i32]) -> Status {
        for (vr, x) in vrs.iter().zip(vals) {
            match self.settable(self.f("fmi2SetInteger"), Kind::Integer, *vr) {
                Ok(v) => {
                    if let Err(s) = self.in_range(self.f("fmi2SetInteger"), v, *x as f64) {
                        return s;
                    }
                }
                Err(s) => return s,
            }
            if let Err(e) = self.model.set_integer(*vr, *x) {
                return self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2SetInteger")));
            }
        }
        Status::Ok
    }

    pub fn get_boolean(&mut self, vrs: &[u32]) -> Status {
        match vrs.first() {
            None => Status::Ok,
            Some(vr) => self.fail(Status::Error, &format!("{}: no Boolean variable with value reference {vr}", self.f("fmi2GetBoolean"))),
        }
    }

    pub fn get_string(&mut self, vrs: &[u32]) -> Result<Vec<String>, Status> {
        let mut out = Vec::with_capacity(vrs.len());
        for vr in vrs {
            let v = self.check_vr(self.f("fmi2GetString"), Kind::String, *vr)?;
            self.readable(self.f("fmi2GetString"), v)?;
            match self.model.get_string(*vr) {
                Ok(s) => out.push(s),
                Err(e) => return Err(self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2GetString")))),
            }
        }
        Ok(out)
    }

    pub fn set_string(&mut self, vrs: &[u32], vals: &[String]) -> Status {
        for (vr, x) in vrs.iter().zip(vals) {
            if let Err(s) = self.settable(self.f("fmi2SetString"), Kind::String, *vr) {
                return s;
            }
            if let Err(e) = self.model.set_string(*vr, x) {
                return self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2SetString")));
            }
            self.log(Status::Ok, "logEvents", &format!("parameterFile set to '{x}'"));
        }
        Status::Ok
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Status {
        // Rounding of an accumulated time, never as much as a step: a repeated or skipped
        // communication point is refused even late in a run with small steps.
        let tol = (1e-9 * (1.0 + self.time.abs())).min(1e-3 * h.abs());
        if !(t.is_finite() && h.is_finite()) {
            return self.fail(Status::Error, &format!("{}: communication point {t} or step {h} is not finite", self.f("fmi2DoStep")));
        }
        if (t - self.time).abs() > tol {
            let msg = format!("{}: currentCommunicationPoint = {t} but the FMU is at t = {}", self.f("fmi2DoStep"), self.time);
            return self.fail(Status::Error, &msg);
        }
        if h <= 0.0 {
            return self.fail(Status::Error, &format!("{}: communicationStepSize = {h} must be > 0", self.f("fmi2DoStep")));
        }
        if let Some(stop) = self.stop_time {
            if t + h > stop + 1e-9 * (1.0 + stop.abs()) {
                let msg = format!("{}: the step to {} goes past the stop time {stop}", self.f("fmi2DoStep"), t + h);
                return self.fail(Status::Error, &msg);
            }
        }
        match self.model.do_step(t, h) {
            Ok(()) => {
                self.time = t + h;
                self.last_successful_time = self.time;
                self.flush_warnings()
            }
            Err(FmuError::Discard(m)) => {
                self.log(Status::Discard, "logStatusError", &format!("{}: {m}", self.f("fmi2DoStep")));
                self.state = State::StepFailed;
                Status::Discard
            }
            Err(e) => self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2DoStep"))),
        }
    }

    /// Model Exchange: `fmi2SetTime`.
    pub fn set_time(&mut self, t: f64) -> Status {
        if !t.is_finite() {
            return self.fail(Status::Error, &format!("{}: time {t} is not finite", self.f("fmi2SetTime")));
        }
        self.time = t;
        self.model.set_time(t);
        Status::Ok
    }

    fn state_count(&mut self, function: &str, n: usize) -> Result<(), Status> {
        if n != self.states.len() {
            let msg = format!("{function}: nx = {n}, but this model has {} continuous states", self.states.len());
            return Err(self.fail(Status::Error, &msg));
        }
        Ok(())
    }

    /// In Event and Continuous-Time Mode, a continuous state's index: fmi2SetReal on it sets
    /// that state as fmi2SetContinuousStates (the standard's way) would, since masters that
    /// perturb one state at a time do so (PyFMI's finite-difference Jacobian).
    fn me_state_index(&self, vr: u32) -> Option<usize> {
        let me = matches!(self.state, State::EventMode | State::ContinuousTimeMode);
        if me {
            self.states.iter().position(|&(x, _)| x == vr)
        } else {
            None
        }
    }

    fn set_one_state(&mut self, i: usize, value: f64) -> Result<(), Status> {
        let mut x = vec![0.0; self.states.len()];
        match self.get_states(self.f("fmi2SetReal"), false, &mut x) {
            Status::Ok => {}
            s => return Err(s),
        }
        x[i] = value;
        match self.model.set_states(&x) {
            Ok(()) => Ok(()),
            Err(e) => Err(self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2SetReal")))),
        }
    }

    pub fn set_continuous_states(&mut self, x: &[f64]) -> Status {
        if let Err(s) = self.state_count(self.f("fmi2SetContinuousStates"), x.len()) {
            return s;
        }
        match self.model.set_states(x) {
            Ok(()) => Status::Ok,
            Err(e) => self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2SetContinuousStates"))),
        }
    }

    /// The states (`derivatives` false) or their derivatives, read as the model's variables.
    pub fn get_states(&mut self, function: &str, derivatives: bool, out: &mut [f64]) -> Status {
        if let Err(s) = self.state_count(function, out.len()) {
            return s;
        }
        for (o, &(x, dx)) in out.iter_mut().zip(self.states) {
            let vr = if derivatives { dx } else { x };
            match self.model.get_real(vr) {
                Ok(v) if v.is_finite() => *o = v,
                Ok(v) => {
                    let name = crate::registry::name_of(self.vars, vr);
                    return self.fail(Status::Error, &format!("{function}: {name} = {v} is not finite"));
                }
                // A failed Newton solve: the master may retry with a shorter step.
                Err(FmuError::Discard(m)) => {
                    self.log(Status::Discard, "logStatusError", &format!("{function}: {m}"));
                    return Status::Discard;
                }
                Err(e) => return self.fail(Status::Error, &format!("{function}: {e}")),
            }
        }
        self.flush_warnings()
    }

    pub fn completed_integrator_step(&mut self) -> Status {
        match self.model.completed_step() {
            Ok(()) => self.flush_warnings(),
            Err(FmuError::Discard(m)) => {
                self.log(Status::Discard, "logStatusError", &format!("{}: {m}", self.f("fmi2CompletedIntegratorStep")));
                Status::Discard
            }
            Err(e) => self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2CompletedIntegratorStep"))),
        }
    }

    /// Model Exchange: the next time event, if any (fmi2NewDiscreteStates).
    pub fn next_time_event(&mut self) -> Option<f64> {
        let t = self.time;
        self.model.next_time_event(t)
    }

    pub fn state_len(&self) -> usize {
        self.states.len()
    }

    pub fn directional_derivative(&mut self, unknowns: &[u32], knowns: &[u32], dv_known: &[f64], out: &mut [f64]) -> Status {
        for (i, u) in unknowns.iter().enumerate() {
            let mut s = 0.0;
            for (k, dk) in knowns.iter().zip(dv_known) {
                match self.model.partial(*u, *k) {
                    Ok(p) => s += p * dk,
                    Err(e) => return self.fail(Status::Error, &format!("{}: {e}", self.f("fmi2GetDirectionalDerivative"))),
                }
            }
            if !s.is_finite() {
                return self.fail(Status::Error, &format!("{}: the derivative is not finite", self.f("fmi2GetDirectionalDerivative")));
            }
            out[i] = s;
        }
        Status::Ok
    }

    /// FMI 3.0's adjoint derivative: out_k = Σ_i seed_i ∂unknown_i/∂known_k, the transposed
    /// product of the same exact partials the directional derivative uses.
    pub fn adjoint_derivative(&mut self, unknowns: &[u32], knowns: &[u32], seed: &[f64], out: &mut [f64]) -> Status {
        for (k, o) in knowns.iter().zip(out.iter_mut()) {
            let mut s = 0.0;
            for (u, w) in unknowns.iter().zip(seed) {
                match self.model.partial(*u, *k) {
                    Ok(p) => s += p * w,
                    Err(e) => return self.fail(Status::Error, &format!("fmi3GetAdjointDerivative: {e}")),
                }
            }
            if !s.is_finite() {
                return self.fail(Status::Error, "fmi3GetAdjointDerivative: the derivative is not finite");
            }
            *o = s;
        }
        Status::Ok
    }

    /// The start time the experiment was set up with.
    pub fn start_time(&self) -> f64 {
        self.start_time
    }

    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            model: self.model.boxed_clone(),
            me: self.me,
            state: self.state,
            time: self.time,
            start_time: self.start_time,
            stop_time: self.stop_time,
            last_successful_time: self.last_successful_time,
        }
    }

    pub fn restore(&mut self, s: &Snapshot) -> Status {
        if s.me != self.me {
            let msg = format!(
                "{}: the state was saved by a {} instance, this one is {}",
                self.f("fmi2SetFMUstate"),
                interface(s.me),
                interface(self.me)
            );
            return self.fail(Status::Error, &msg);
        }
        if let Err(msg) = same_damper(&*s.model, &*self.model) {
            return self.fail(Status::Error, &format!("{}: {msg}", self.f("fmi2SetFMUstate")));
        }
        self.model = s.model.boxed_clone();
        self.state = s.state;
        self.time = s.time;
        self.start_time = s.start_time;
        self.stop_time = s.stop_time;
        self.last_successful_time = s.last_successful_time;
        self.log(Status::Ok, "logEvents", &format!("FMU state restored at t = {}", s.time));
        Status::Ok
    }

    pub fn serialize(&self, s: &Snapshot) -> Vec<u8> {
        serde_json::to_vec(&serde_json::json!({
            "format": "loli-fmu-state",
            "version": STATE_VERSION,
            "guid": self.guid,
            "interface": interface(s.me),
            "state": s.state,
            "time": s.time,
            "start_time": s.start_time,
            "stop_time": s.stop_time,
            "last_successful_time": s.last_successful_time,
            "model": s.model.serialize(),
        }))
        .expect("serializable")
    }

    pub fn deserialize(&mut self, bytes: &[u8]) -> Result<Snapshot, Status> {
        let err = |me: &mut Self, m: String| Err(me.fail(Status::Error, &format!("{}: {m}", me.f("fmi2DeSerializeFMUstate"))));
        let v: serde_json::Value = match serde_json::from_slice(bytes) {
            Ok(v) => v,
            Err(e) => return err(self, format!("not a serialized state of this FMU: {e}")),
        };
        if v["format"] != "loli-fmu-state" || v["guid"] != self.guid {
            return err(self, "the serialized state belongs to another FMU (format or GUID differ)".into());
        }
        if v["version"] != STATE_VERSION {
            return err(self, format!("the serialized state has format version {}, this FMU reads version {STATE_VERSION}", v["version"]));
        }
        if v["interface"] != interface(self.me) {
            return err(
                self,
                format!("the state was saved by a {} instance, this one is {}", v["interface"].as_str().unwrap_or("?"), interface(self.me)),
            );
        }
        let mut model = self.model.boxed_clone();
        if let Err(e) = model.deserialize(&v["model"]) {
            return err(self, e.to_string());
        }
        if let Err(msg) = same_damper(&*model, &*self.model) {
            return err(self, msg);
        }
        let parse = || -> Result<(State, f64, f64, Option<f64>, f64), serde_json::Error> {
            Ok((
                serde_json::from_value(v["state"].clone())?,
                serde_json::from_value(v["time"].clone())?,
                serde_json::from_value(v["start_time"].clone())?,
                serde_json::from_value(v["stop_time"].clone())?,
                serde_json::from_value(v["last_successful_time"].clone())?,
            ))
        };
        match parse() {
            Ok((state, time, start_time, stop_time, last_successful_time)) => {
                Ok(Snapshot { model, me: self.me, state, time, start_time, stop_time, last_successful_time })
            }
            Err(e) => err(self, e.to_string()),
        }
    }
}
