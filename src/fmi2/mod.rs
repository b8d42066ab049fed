//! The FMI 2.0 C API of both FMUs, co-simulation and Model Exchange, exported from this cdylib.
//!
//! Every `unsafe` line of the project is in this file. Each export checks its pointers once,
//! turns them into slices and strings, and hands over to the safe [`instance::Instance`]; the
//! call runs inside `catch_unwind`, so a panic becomes `fmi2Fatal` (or NULL from instantiate)
//! with a logged message instead of aborting the host. There is no global mutable state: the
//! model is chosen by the GUID at instantiate, and everything lives in the instance.
#![allow(non_snake_case, clippy::missing_safety_doc)]

pub mod instance;

use crate::fmu::uri_to_path;
use crate::registry;
use fmi_sys::fmi2::*;
use instance::{mask, Instance, LogFn, Snapshot, State, Status};
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

/// The master's logger, made callable from safe code.
struct Logger {
    f: unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...),
    env: fmi2ComponentEnvironment,
    name: CString,
}

// The FMI standard lets an instance be used from any one thread at a time; the logger and
// its environment belong to the instance.
unsafe impl Send for Logger {}

impl Logger {
    fn call(&self, status: Status, category: &str, msg: &str) {
        // The master treats the message as a printf format: escape '%'.
        let msg = CString::new(msg.replace('%', "%%").replace('\0', " ")).unwrap_or_default();
        let cat = CString::new(category).unwrap_or_default();
        unsafe { (self.f)(self.env, self.name.as_ptr(), status as fmi2Status, cat.as_ptr(), msg.as_ptr()) };
    }
}

pub(crate) fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".into()
    }
}

unsafe fn cstr<'a>(p: fmi2String) -> Option<&'a str> {
    unsafe { text(p) }.ok()
}

/// A C string as UTF-8, or what is wrong with it (for the message).
pub(crate) unsafe fn text<'a>(p: fmi2String) -> Result<&'a str, &'static str> {
    if p.is_null() {
        Err("is NULL")
    } else {
        unsafe { CStr::from_ptr(p) }.to_str().map_err(|_| "is not valid UTF-8")
    }
}

/// Runs `body` on the instance behind `c` if the call is allowed in its state.
fn entry(c: fmi2Component, function: &str, allowed: u32, body: impl FnOnce(&mut Instance) -> Status) -> fmi2Status {
    if c.is_null() {
        return fmi2Status_fmi2Error;
    }
    let ptr = c as *mut Instance;
    let result = catch_unwind(AssertUnwindSafe(|| {
        let inst = unsafe { &mut *ptr };
        // Fatal is final: nothing but fmi2FreeInstance may touch the instance again.
        if inst.state == State::Fatal {
            return Status::Fatal;
        }
        if !inst.allowed(function, allowed) {
            return Status::Error;
        }
        body(inst)
    }));
    match result {
        Ok(s) => s as fmi2Status,
        Err(p) => {
            let msg = format!("{function}: internal error (panic): {}", panic_message(p));
            let inst = unsafe { &mut *ptr };
            let _ = catch_unwind(AssertUnwindSafe(|| inst.fail(Status::Fatal, &msg)));
            inst.state = State::Fatal;
            fmi2Status_fmi2Fatal
        }
    }
}

/// Slices from (pointer, length); a null pointer with a non-zero length is an error.
pub(crate) unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

pub(crate) unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

fn null_arg(inst: &mut Instance, function: &str) -> Status {
    inst.fail(Status::Error, &format!("{function}: a required pointer argument is NULL"))
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    fmi2TypesPlatform.as_ptr() as *const c_char
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    fmi2Version.as_ptr() as *const c_char
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    if functions.is_null() {
        return std::ptr::null_mut();
    }
    let functions = unsafe { &*functions };
    let Some(logf) = functions.logger else {
        return std::ptr::null_mut();
    };
    let name_text = unsafe { text(instanceName) };
    let name = name_text.unwrap_or("").to_string();
    let logger = Logger { f: logf, env: functions.componentEnvironment, name: CString::new(name.clone()).unwrap_or_default() };
    let result = catch_unwind(AssertUnwindSafe(|| -> Result<Box<Instance>, String> {
        if let Err(why) = name_text {
            return Err(format!("fmi2Instantiate: instanceName {why}"));
        }
        if name.is_empty() {
            return Err("fmi2Instantiate: instanceName must be a non-empty string".into());
        }
        let me = match fmuType {
            t if t == fmi2Type_fmi2CoSimulation => false,
            t if t == fmi2Type_fmi2ModelExchange => true,
            t => return Err(format!("fmi2Instantiate: fmuType {t} is neither fmi2ModelExchange (0) nor fmi2CoSimulation (1)")),
        };
        let guid = unsafe { text(fmuGUID) }.map_err(|why| format!("fmi2Instantiate: fmuGUID {why}"))?;
        let loc = unsafe { text(fmuResourceLocation) }
            .map_err(|why| format!("fmi2Instantiate: fmuResourceLocation {why}; the FMU needs its resources"))?;
        let resources: PathBuf = if loc.starts_with("file:") {
            uri_to_path(loc).ok_or_else(|| format!("fmi2Instantiate: cannot use the resource location '{loc}' (expected a file: URI)"))?
        } else {
            PathBuf::from(loc)
        };
        let Some(info) = registry::by_guid(guid) else {
            let known: Vec<String> = registry::MODELS.iter().map(|m| format!("{} {}", m.id, m.guid)).collect();
            return Err(format!("fmi2Instantiate: GUID '{guid}' does not match this binary's models ({})", known.join(", ")));
        };
        let model = crate::fmu::instantiate(info.id, &resources).map_err(|e| format!("fmi2Instantiate: {e}"))?;
        let log_logger = Logger { f: logger.f, env: logger.env, name: logger.name.clone() };
        let log: LogFn = Box::new(move |s, c, m| log_logger.call(s, c, m));
        Ok(Box::new(Instance::new(name.clone(), info, me, model, log, loggingOn != 0, false)))
    }));
    match result {
        Ok(Ok(inst)) => Box::into_raw(inst) as fmi2Component,
        Ok(Err(msg)) => {
            logger.call(Status::Error, "logStatusError", &msg);
            std::ptr::null_mut()
        }
        Err(p) => {
            logger.call(Status::Fatal, "logStatusError", &format!("fmi2Instantiate: internal error (panic): {}", panic_message(p)));
            std::ptr::null_mut()
        }
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(c as *mut Instance) })));
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    nCategories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    entry(c, "fmi2SetDebugLogging", mask::SET_DEBUG_LOGGING, |inst| {
        let Some(cats) = (unsafe { slice(categories, nCategories) }) else {
            return null_arg(inst, "fmi2SetDebugLogging");
        };
        let mut names = Vec::new();
        for &p in cats {
            match unsafe { cstr(p) } {
                Some(s) => names.push(s.to_string()),
                None => return null_arg(inst, "fmi2SetDebugLogging"),
            }
        }
        inst.set_debug_logging(loggingOn != 0, names)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    _toleranceDefined: fmi2Boolean,
    _tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    entry(c, "fmi2SetupExperiment", mask::SETUP_EXPERIMENT, |inst| {
        inst.setup_experiment(startTime, (stopTimeDefined != 0).then_some(stopTime))
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    entry(c, "fmi2EnterInitializationMode", mask::ENTER_INITIALIZATION_MODE, |i| i.enter_initialization_mode())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    entry(c, "fmi2ExitInitializationMode", mask::EXIT_INITIALIZATION_MODE, |i| i.exit_initialization_mode())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    entry(c, "fmi2Terminate", mask::TERMINATE, |i| i.terminate())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    entry(c, "fmi2Reset", mask::RESET, |i| i.reset())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetReal(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *mut fmi2Real) -> fmi2Status {
    entry(c, "fmi2GetReal", mask::GET, |inst| match unsafe { (slice(vr, nvr), slice_mut(value, nvr)) } {
        (Some(v), Some(o)) => inst.get_real(v, o),
        _ => null_arg(inst, "fmi2GetReal"),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    entry(c, "fmi2GetInteger", mask::GET, |inst| match unsafe { (slice(vr, nvr), slice_mut(value, nvr)) } {
        (Some(v), Some(o)) => inst.get_integer(v, o),
        _ => null_arg(inst, "fmi2GetInteger"),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    _value: *mut fmi2Boolean,
) -> fmi2Status {
    entry(c, "fmi2GetBoolean", mask::GET, |inst| match unsafe { slice(vr, nvr) } {
        Some(v) => inst.get_boolean(v),
        None => null_arg(inst, "fmi2GetBoolean"),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *mut fmi2String) -> fmi2Status {
    entry(c, "fmi2GetString", mask::GET, |inst| {
        let (Some(v), Some(o)) = (unsafe { (slice(vr, nvr), slice_mut(value, nvr)) }) else {
            return null_arg(inst, "fmi2GetString");
        };
        match inst.get_string(v) {
            Ok(strings) => {
                inst.string_buf = strings.into_iter().map(|s| CString::new(s).unwrap_or_default()).collect();
                for (o, s) in o.iter_mut().zip(&inst.string_buf) {
                    *o = s.as_ptr();
                }
                Status::Ok
            }
            Err(s) => s,
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetReal(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *const fmi2Real) -> fmi2Status {
    entry(c, "fmi2SetReal", mask::SET, |inst| match unsafe { (slice(vr, nvr), slice(value, nvr)) } {
        (Some(v), Some(x)) => inst.set_real(v, x),
        _ => null_arg(inst, "fmi2SetReal"),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    entry(c, "fmi2SetInteger", mask::SET, |inst| match unsafe { (slice(vr, nvr), slice(value, nvr)) } {
        (Some(v), Some(x)) => inst.set_integer(v, x),
        _ => null_arg(inst, "fmi2SetInteger"),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    _value: *const fmi2Boolean,
) -> fmi2Status {
    entry(c, "fmi2SetBoolean", mask::SET, |inst| match unsafe { slice(vr, nvr) } {
        Some([]) => Status::Ok,
        Some([v, ..]) => inst.fail(Status::Error, &format!("fmi2SetBoolean: no Boolean variable with value reference {v}")),
        None => null_arg(inst, "fmi2SetBoolean"),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2String,
) -> fmi2Status {
    entry(c, "fmi2SetString", mask::SET, |inst| {
        let (Some(v), Some(x)) = (unsafe { (slice(vr, nvr), slice(value, nvr)) }) else {
            return null_arg(inst, "fmi2SetString");
        };
        let mut strings = Vec::with_capacity(x.len());
        for &p in x {
            match unsafe { cstr(p) } {
                Some(s) => strings.push(s.to_string()),
                None => return inst.fail(Status::Error, "fmi2SetString: a value is NULL or not UTF-8"),
            }
        }
        inst.set_string(v, &strings)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    entry(c, "fmi2GetFMUstate", mask::FMU_STATE, |inst| {
        if FMUstate.is_null() {
            return null_arg(inst, "fmi2GetFMUstate");
        }
        let snap = inst.snapshot();
        let slot = unsafe { &mut *FMUstate };
        if slot.is_null() {
            *slot = Box::into_raw(Box::new(snap)) as fmi2FMUstate;
        } else {
            unsafe { *(*slot as *mut Snapshot) = snap };
        }
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate) -> fmi2Status {
    entry(c, "fmi2SetFMUstate", mask::FMU_STATE, |inst| {
        if FMUstate.is_null() {
            return null_arg(inst, "fmi2SetFMUstate");
        }
        let snap = unsafe { &*(FMUstate as *const Snapshot) };
        inst.restore(snap)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    entry(c, "fmi2FreeFMUstate", mask::FMU_STATE, |_inst| {
        if !FMUstate.is_null() {
            let slot = unsafe { &mut *FMUstate };
            if !slot.is_null() {
                drop(unsafe { Box::from_raw(*slot as *mut Snapshot) });
                *slot = std::ptr::null_mut();
            }
        }
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(c: fmi2Component, FMUstate: fmi2FMUstate, size: *mut usize) -> fmi2Status {
    entry(c, "fmi2SerializedFMUstateSize", mask::FMU_STATE, |inst| {
        if FMUstate.is_null() || size.is_null() {
            return null_arg(inst, "fmi2SerializedFMUstateSize");
        }
        let snap = unsafe { &*(FMUstate as *const Snapshot) };
        unsafe { *size = inst.serialize(snap).len() };
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    serializedState: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    entry(c, "fmi2SerializeFMUstate", mask::FMU_STATE, |inst| {
        if FMUstate.is_null() || serializedState.is_null() {
            return null_arg(inst, "fmi2SerializeFMUstate");
        }
        let snap = unsafe { &*(FMUstate as *const Snapshot) };
        let bytes = inst.serialize(snap);
        if bytes.len() > size {
            let msg = format!("fmi2SerializeFMUstate: the buffer holds {size} bytes, the state needs {}", bytes.len());
            return inst.fail(Status::Error, &msg);
        }
        let out = unsafe { std::slice::from_raw_parts_mut(serializedState as *mut u8, size) };
        out[..bytes.len()].copy_from_slice(&bytes);
        out[bytes.len()..].fill(b' ');
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    serializedState: *const fmi2Byte,
    size: usize,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    entry(c, "fmi2DeSerializeFMUstate", mask::FMU_STATE, |inst| {
        let Some(bytes) = (unsafe { slice(serializedState as *const u8, size) }) else {
            return null_arg(inst, "fmi2DeSerializeFMUstate");
        };
        if FMUstate.is_null() {
            return null_arg(inst, "fmi2DeSerializeFMUstate");
        }
        match inst.deserialize(bytes) {
            Ok(snap) => {
                let slot = unsafe { &mut *FMUstate };
                if !slot.is_null() {
                    drop(unsafe { Box::from_raw(*slot as *mut Snapshot) });
                }
                *slot = Box::into_raw(Box::new(snap)) as fmi2FMUstate;
                Status::Ok
            }
            Err(s) => s,
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    vUnknown_ref: *const fmi2ValueReference,
    nUnknown: usize,
    vKnown_ref: *const fmi2ValueReference,
    nKnown: usize,
    dvKnown: *const fmi2Real,
    dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    entry(c, "fmi2GetDirectionalDerivative", mask::DIRECTIONAL_DERIVATIVE, |inst| {
        match unsafe { (slice(vUnknown_ref, nUnknown), slice(vKnown_ref, nKnown), slice(dvKnown, nKnown), slice_mut(dvUnknown, nUnknown)) }
        {
            (Some(u), Some(k), Some(dk), Some(out)) => inst.directional_derivative(u, k, dk, out),
            _ => null_arg(inst, "fmi2GetDirectionalDerivative"),
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    entry(c, "fmi2SetRealInputDerivatives", mask::SET_INPUT_DERIVATIVES, |inst| {
        inst.fail(Status::Error, "fmi2SetRealInputDerivatives: this FMU does not interpolate inputs (canInterpolateInputs = false)")
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    entry(c, "fmi2GetRealOutputDerivatives", mask::GET_OUTPUT_DERIVATIVES, |inst| {
        inst.fail(Status::Error, "fmi2GetRealOutputDerivatives: this FMU provides no output derivatives (maxOutputDerivativeOrder = 0)")
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    entry(c, "fmi2DoStep", mask::DO_STEP, |inst| inst.do_step(currentCommunicationPoint, communicationStepSize))
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    entry(c, "fmi2CancelStep", mask::CANCEL_STEP, |_| Status::Error)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(c: fmi2Component, s: fmi2StatusKind, value: *mut fmi2Status) -> fmi2Status {
    entry(c, "fmi2GetStatus", mask::GET_STATUS, |inst| {
        if value.is_null() {
            return null_arg(inst, "fmi2GetStatus");
        }
        if s == fmi2StatusKind_fmi2DoStepStatus {
            // Steps are synchronous: the last one is finished, and its status was returned.
            unsafe { *value = if inst.state == State::StepFailed { fmi2Status_fmi2Discard } else { fmi2Status_fmi2OK } };
            Status::Ok
        } else {
            Status::Discard
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(c: fmi2Component, s: fmi2StatusKind, value: *mut fmi2Real) -> fmi2Status {
    entry(c, "fmi2GetRealStatus", mask::GET_STATUS, |inst| {
        if value.is_null() {
            return null_arg(inst, "fmi2GetRealStatus");
        }
        if s == fmi2StatusKind_fmi2LastSuccessfulTime {
            unsafe { *value = inst.last_successful_time };
            Status::Ok
        } else {
            Status::Discard
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(c: fmi2Component, _s: fmi2StatusKind, _value: *mut fmi2Integer) -> fmi2Status {
    entry(c, "fmi2GetIntegerStatus", mask::GET_STATUS, |_| Status::Discard)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: fmi2Component, s: fmi2StatusKind, value: *mut fmi2Boolean) -> fmi2Status {
    entry(c, "fmi2GetBooleanStatus", mask::GET_STATUS, |inst| {
        if value.is_null() {
            return null_arg(inst, "fmi2GetBooleanStatus");
        }
        if s == fmi2StatusKind_fmi2Terminated {
            unsafe { *value = 0 };
            Status::Ok
        } else {
            Status::Discard
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(c: fmi2Component, _s: fmi2StatusKind, _value: *mut fmi2String) -> fmi2Status {
    entry(c, "fmi2GetStringStatus", mask::GET_STATUS, |_| Status::Discard)
}

// Model Exchange.

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterEventMode(c: fmi2Component) -> fmi2Status {
    entry(c, "fmi2EnterEventMode", mask::ENTER_EVENT_MODE, |i| {
        i.state = State::EventMode;
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2NewDiscreteStates(c: fmi2Component, info: *mut fmi2EventInfo) -> fmi2Status {
    entry(c, "fmi2NewDiscreteStates", mask::NEW_DISCRETE_STATES, |inst| {
        if info.is_null() {
            return null_arg(inst, "fmi2NewDiscreteStates");
        }
        // No state events; time events where a built-in road has a kink. The feature states
        // change at completed steps, not at events.
        let next = inst.next_time_event();
        let e = unsafe { &mut *info };
        e.newDiscreteStatesNeeded = 0;
        e.terminateSimulation = 0;
        e.nominalsOfContinuousStatesChanged = 0;
        e.valuesOfContinuousStatesChanged = 0;
        e.nextEventTimeDefined = next.is_some() as fmi2Boolean;
        e.nextEventTime = next.unwrap_or(0.0);
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterContinuousTimeMode(c: fmi2Component) -> fmi2Status {
    entry(c, "fmi2EnterContinuousTimeMode", mask::ENTER_CONTINUOUS_TIME_MODE, |i| {
        i.state = State::ContinuousTimeMode;
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CompletedIntegratorStep(
    c: fmi2Component,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
    enterEventMode: *mut fmi2Boolean,
    terminateSimulation: *mut fmi2Boolean,
) -> fmi2Status {
    entry(c, "fmi2CompletedIntegratorStep", mask::COMPLETED_INTEGRATOR_STEP, |inst| {
        if enterEventMode.is_null() || terminateSimulation.is_null() {
            return null_arg(inst, "fmi2CompletedIntegratorStep");
        }
        unsafe {
            *enterEventMode = 0;
            *terminateSimulation = 0;
        }
        inst.completed_integrator_step()
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetTime(c: fmi2Component, time: fmi2Real) -> fmi2Status {
    entry(c, "fmi2SetTime", mask::SET_TIME, |i| i.set_time(time))
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetContinuousStates(c: fmi2Component, x: *const fmi2Real, nx: usize) -> fmi2Status {
    entry(c, "fmi2SetContinuousStates", mask::SET_CONTINUOUS_STATES, |inst| match unsafe { slice(x, nx) } {
        Some(x) => inst.set_continuous_states(x),
        None => null_arg(inst, "fmi2SetContinuousStates"),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetDerivatives(c: fmi2Component, derivatives: *mut fmi2Real, nx: usize) -> fmi2Status {
    entry(c, "fmi2GetDerivatives", mask::GET_ME, |inst| match unsafe { slice_mut(derivatives, nx) } {
        Some(o) => inst.get_states("fmi2GetDerivatives", true, o),
        None => null_arg(inst, "fmi2GetDerivatives"),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetEventIndicators(c: fmi2Component, _eventIndicators: *mut fmi2Real, ni: usize) -> fmi2Status {
    entry(c, "fmi2GetEventIndicators", mask::GET_ME, |inst| {
        if ni != 0 {
            return inst.fail(Status::Error, &format!("fmi2GetEventIndicators: ni = {ni}, but this model has no event indicators"));
        }
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetContinuousStates(c: fmi2Component, x: *mut fmi2Real, nx: usize) -> fmi2Status {
    entry(c, "fmi2GetContinuousStates", mask::GET_ME, |inst| match unsafe { slice_mut(x, nx) } {
        Some(o) => inst.get_states("fmi2GetContinuousStates", false, o),
        None => null_arg(inst, "fmi2GetContinuousStates"),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetNominalsOfContinuousStates(c: fmi2Component, x_nominal: *mut fmi2Real, nx: usize) -> fmi2Status {
    entry(c, "fmi2GetNominalsOfContinuousStates", mask::GET_NOMINALS, |inst| {
        if nx != inst.state_len() {
            let msg = format!("fmi2GetNominalsOfContinuousStates: nx = {nx}, but this model has {} continuous states", inst.state_len());
            return inst.fail(Status::Error, &msg);
        }
        match unsafe { slice_mut(x_nominal, nx) } {
            Some(o) => {
                o.fill(1.0);
                Status::Ok
            }
            None => null_arg(inst, "fmi2GetNominalsOfContinuousStates"),
        }
    })
}

// Compile-time proof that every export has the type the FMI 2.0 header declares.
const _: fmi2GetTypesPlatformTYPE = Some(fmi2GetTypesPlatform);
const _: fmi2GetVersionTYPE = Some(fmi2GetVersion);
const _: fmi2SetDebugLoggingTYPE = Some(fmi2SetDebugLogging);
const _: fmi2InstantiateTYPE = Some(fmi2Instantiate);
const _: fmi2FreeInstanceTYPE = Some(fmi2FreeInstance);
const _: fmi2SetupExperimentTYPE = Some(fmi2SetupExperiment);
const _: fmi2EnterInitializationModeTYPE = Some(fmi2EnterInitializationMode);
const _: fmi2ExitInitializationModeTYPE = Some(fmi2ExitInitializationMode);
const _: fmi2TerminateTYPE = Some(fmi2Terminate);
const _: fmi2ResetTYPE = Some(fmi2Reset);
const _: fmi2GetRealTYPE = Some(fmi2GetReal);
const _: fmi2GetIntegerTYPE = Some(fmi2GetInteger);
const _: fmi2GetBooleanTYPE = Some(fmi2GetBoolean);
const _: fmi2GetStringTYPE = Some(fmi2GetString);
const _: fmi2SetRealTYPE = Some(fmi2SetReal);
const _: fmi2SetIntegerTYPE = Some(fmi2SetInteger);
const _: fmi2SetBooleanTYPE = Some(fmi2SetBoolean);
const _: fmi2SetStringTYPE = Some(fmi2SetString);
const _: fmi2GetFMUstateTYPE = Some(fmi2GetFMUstate);
const _: fmi2SetFMUstateTYPE = Some(fmi2SetFMUstate);
const _: fmi2FreeFMUstateTYPE = Some(fmi2FreeFMUstate);
const _: fmi2SerializedFMUstateSizeTYPE = Some(fmi2SerializedFMUstateSize);
const _: fmi2SerializeFMUstateTYPE = Some(fmi2SerializeFMUstate);
const _: fmi2DeSerializeFMUstateTYPE = Some(fmi2DeSerializeFMUstate);
const _: fmi2GetDirectionalDerivativeTYPE = Some(fmi2GetDirectionalDerivative);
const _: fmi2SetRealInputDerivativesTYPE = Some(fmi2SetRealInputDerivatives);
const _: fmi2GetRealOutputDerivativesTYPE = Some(fmi2GetRealOutputDerivatives);
const _: fmi2DoStepTYPE = Some(fmi2DoStep);
const _: fmi2CancelStepTYPE = Some(fmi2CancelStep);
const _: fmi2GetStatusTYPE = Some(fmi2GetStatus);
const _: fmi2GetRealStatusTYPE = Some(fmi2GetRealStatus);
const _: fmi2GetIntegerStatusTYPE = Some(fmi2GetIntegerStatus);
const _: fmi2GetBooleanStatusTYPE = Some(fmi2GetBooleanStatus);
const _: fmi2GetStringStatusTYPE = Some(fmi2GetStringStatus);
const _: fmi2EnterEventModeTYPE = Some(fmi2EnterEventMode);
const _: fmi2NewDiscreteStatesTYPE = Some(fmi2NewDiscreteStates);
const _: fmi2EnterContinuousTimeModeTYPE = Some(fmi2EnterContinuousTimeMode);
const _: fmi2CompletedIntegratorStepTYPE = Some(fmi2CompletedIntegratorStep);
const _: fmi2SetTimeTYPE = Some(fmi2SetTime);
const _: fmi2SetContinuousStatesTYPE = Some(fmi2SetContinuousStates);
const _: fmi2GetDerivativesTYPE = Some(fmi2GetDerivatives);
const _: fmi2GetEventIndicatorsTYPE = Some(fmi2GetEventIndicators);
const _: fmi2GetContinuousStatesTYPE = Some(fmi2GetContinuousStates);
const _: fmi2GetNominalsOfContinuousStatesTYPE = Some(fmi2GetNominalsOfContinuousStates);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fmu::{FmuError, FmuModel};
    use std::sync::{Arc, Mutex};

    /// A model whose every call panics.
    #[derive(Clone)]
    struct Panics;
    impl FmuModel for Panics {
        fn set_real(&mut self, _: u32, _: f64) -> Result<(), FmuError> {
            panic!("set_real")
        }
        fn get_real(&mut self, _: u32) -> Result<f64, FmuError> {
            panic!("the model's own bug")
        }
        fn set_string(&mut self, _: u32, _: &str) -> Result<(), FmuError> {
            panic!("set_string")
        }
        fn get_string(&mut self, _: u32) -> Result<String, FmuError> {
            panic!("get_string")
        }
        fn setup(&mut self, _: f64) {}
        fn exit_initialization(&mut self) -> Result<Vec<String>, FmuError> {
            Ok(vec![])
        }
        fn do_step(&mut self, _: f64, _: f64) -> Result<(), FmuError> {
            panic!("do_step")
        }
        fn partial(&mut self, _: u32, _: u32) -> Result<f64, FmuError> {
            panic!("partial")
        }
        fn set_model_exchange(&mut self) {}
        fn set_time(&mut self, _: f64) {
            panic!("set_time")
        }
        fn set_states(&mut self, _: &[f64]) -> Result<(), FmuError> {
            panic!("set_states")
        }
        fn completed_step(&mut self) -> Result<(), FmuError> {
            panic!("completed_step")
        }
        fn take_warnings(&mut self) -> Vec<String> {
            vec![]
        }
        fn boxed_clone(&self) -> Box<dyn FmuModel> {
            Box::new(self.clone())
        }
        fn serialize(&self) -> serde_json::Value {
            serde_json::Value::Null
        }
        fn deserialize(&mut self, _: &serde_json::Value) -> Result<(), FmuError> {
            Ok(())
        }
    }

    #[test]
    fn a_panic_becomes_fatal_with_a_message_and_fatal_is_final() {
        let log = Arc::new(Mutex::new(Vec::<String>::new()));
        let sink = log.clone();
        let info = registry::MODELS[0];
        let inst = Box::new(Instance::new(
            "p".into(),
            &info,
            false,
            Box::new(Panics),
            Box::new(move |_, _, m| sink.lock().unwrap().push(m.to_string())),
            true,
            false,
        ));
        let c = Box::into_raw(inst) as fmi2Component;
        unsafe {
            assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), fmi2Status_fmi2OK);
            assert_eq!(fmi2EnterInitializationMode(c), fmi2Status_fmi2OK);
            assert_eq!(fmi2ExitInitializationMode(c), fmi2Status_fmi2OK);
            let (vr, mut x) = ([registry::damper::real::F], [0.0]);
            assert_eq!(fmi2GetReal(c, vr.as_ptr(), 1, x.as_mut_ptr()), fmi2Status_fmi2Fatal);
            assert!(log.lock().unwrap().iter().any(|m| m.contains("fmi2GetReal: internal error (panic): the model's own bug")));
            // After Fatal every call but fmi2FreeInstance returns Fatal, and Reset revives nothing.
            let before = log.lock().unwrap().len();
            assert_eq!(fmi2DoStep(c, 0.0, 0.1, 0), fmi2Status_fmi2Fatal);
            assert_eq!(fmi2Reset(c), fmi2Status_fmi2Fatal);
            assert_eq!(fmi2GetReal(c, vr.as_ptr(), 1, x.as_mut_ptr()), fmi2Status_fmi2Fatal);
            assert_eq!(fmi2Terminate(c), fmi2Status_fmi2Fatal);
            assert_eq!((*(c as *mut Instance)).state, State::Fatal);
            assert_eq!(log.lock().unwrap().len(), before, "nothing more is done or logged");
            fmi2FreeInstance(c);
        }
    }
}
