//! The FMI 3.0 C API of both FMUs, co-simulation and Model Exchange, exported from the same
//! cdylib beside the FMI 2.0 one.
//!
//! The models, the state machine, the causality and range checks and the saved states are
//! the FMI 2.0 layer's ([`crate::fmi2::instance::Instance`], in safe Rust); this file only
//! translates. FMI 3.0 names every variable by one value reference: here that is the
//! variable's 1-based position in the model description's ModelVariables (so FMI 2.0's
//! `derivative` and `dependencies` indices carry over unchanged), and 0 is the independent
//! variable `time`. As in the FMI 2.0 layer, every call checks its pointers once and runs inside
//! `catch_unwind`: a panic becomes `fmi3Fatal` with a logged message.
#![allow(non_snake_case, clippy::missing_safety_doc, clippy::too_many_arguments)]

// the pointer and string helpers are the FMI 2.0 layer's (FMI 3.0's types are the same C types)
use crate::fmi2::instance::{mask, Instance, LogFn, Snapshot, State, Status};
use crate::fmi2::{panic_message, slice, slice_mut, text};
use crate::registry::{self, Kind, ModelInfo, Role, Variable};
use fmi_sys::fmi3::*;
use std::ffi::{c_char, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

/// The value reference of the independent variable.
pub const TIME_VR: u32 = 0;

/// An FMI 3.0 instance: the shared instance and the model it serves (for the value references).
pub struct Fmu3 {
    inst: Instance,
    info: &'static ModelInfo,
}

/// The master's logger (FMI 3.0: no instance name, and the message is not a format string).
struct Logger {
    f: unsafe extern "C" fn(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String),
    env: fmi3InstanceEnvironment,
}

// The FMI standard lets an instance be used from any one thread at a time; the logger and its
// environment belong to the instance.
unsafe impl Send for Logger {}

impl Logger {
    fn call(&self, status: Status, category: &str, msg: &str) {
        let msg = CString::new(msg.replace('\0', " ")).unwrap_or_default();
        let cat = CString::new(category).unwrap_or_default();
        unsafe { (self.f)(self.env, status as fmi3Status, cat.as_ptr(), msg.as_ptr()) };
    }
}

/// Runs `body` on the instance behind `c` if the call is allowed in its state.
fn entry(c: fmi3Instance, function: &str, allowed: u32, body: impl FnOnce(&mut Fmu3) -> Status) -> fmi3Status {
    if c.is_null() {
        return fmi3Status_fmi3Error;
    }
    let ptr = c as *mut Fmu3;
    let result = catch_unwind(AssertUnwindSafe(|| {
        let fmu = unsafe { &mut *ptr };
        if fmu.inst.state == State::Fatal {
            return Status::Fatal;
        }
        if !fmu.inst.allowed(function, allowed) {
            return Status::Error;
        }
        body(fmu)
    }));
    match result {
        Ok(s) => s as fmi3Status,
        Err(p) => {
            let msg = format!("{function}: internal error (panic): {}", panic_message(p));
            let fmu = unsafe { &mut *ptr };
            let _ = catch_unwind(AssertUnwindSafe(|| fmu.inst.fail(Status::Fatal, &msg)));
            fmu.inst.state = State::Fatal;
            fmi3Status_fmi3Fatal
        }
    }
}

/// Writes through an out-pointer the caller gave (checked non-null by the caller).
unsafe fn put<T>(p: *mut T, v: T) {
    unsafe { *p = v };
}

fn null_arg(inst: &mut Instance, function: &str) -> Status {
    inst.fail(Status::Error, &format!("{function}: a required pointer argument is NULL"))
}

/// What FMI 3.0 calls a variable of this registry kind.
fn type_name(v: &Variable) -> &'static str {
    match (v.kind, v.enumeration) {
        (Kind::Real, _) => "Float64",
        (Kind::Integer, false) => "Int32",
        (Kind::Integer, true) => "Enumeration (Int64)",
        (Kind::Boolean, _) => "Boolean",
        (Kind::String, _) => "String",
    }
}

impl Fmu3 {
    /// The variable an FMI 3.0 value reference names, if it is of the type the call reads.
    fn variable(&mut self, function: &str, vr: u32, want: &str) -> Result<&'static Variable, Status> {
        let v = (vr as usize).checked_sub(1).and_then(|i| self.info.variables.get(i));
        match v {
            Some(v) if type_name(v) == want => Ok(v),
            Some(v) => {
                let msg = format!("{function}: value reference {vr} is {} ({}), not a {want} variable", v.name, type_name(v));
                Err(self.inst.fail(Status::Error, &msg))
            }
            None if vr == TIME_VR => {
                let msg = format!("{function}: value reference 0 is the independent variable time (Float64), not a {want} variable");
                Err(self.inst.fail(Status::Error, &msg))
            }
            None => Err(self.inst.fail(Status::Error, &format!("{function}: no variable with value reference {vr}"))),
        }
    }

    /// The FMI 2.0 value references behind FMI 3.0 ones of one type.
    fn vrs2(&mut self, function: &str, vrs: &[u32], want: &str) -> Result<Vec<u32>, Status> {
        vrs.iter().map(|&vr| self.variable(function, vr, want).map(|v| v.vr)).collect()
    }

    /// Scalars only: one value per value reference.
    fn counts(&mut self, function: &str, nvr: usize, nvalues: usize) -> Result<(), Status> {
        if nvr != nvalues {
            let msg = format!("{function}: nValues = {nvalues} but nValueReferences = {nvr} (every variable of this FMU is a scalar)");
            return Err(self.inst.fail(Status::Error, &msg));
        }
        Ok(())
    }

    /// The Float64 unknowns or knowns of a derivative call, as FMI 2.0 Real value references.
    fn real_vrs(&mut self, function: &str, vrs: &[u32]) -> Result<Vec<u32>, Status> {
        self.vrs2(function, vrs, "Float64")
    }

    /// The dependencies that hold now: in initialization the initial unknowns', else the
    /// outputs' and derivatives' (a variable that is only an initial unknown keeps those).
    fn dependencies(&mut self, function: &str, vr: u32) -> Result<&'static [u32], Status> {
        let s = self.info.structure;
        let init = self.inst.state == State::InitializationMode;
        let pick = |role: &dyn Fn(Role) -> bool| s.iter().find(|u| u.index == vr && role(u.role)).map(|u| u.dependencies);
        let found = if init {
            pick(&|r| r == Role::Initial).or_else(|| pick(&|r| r != Role::Initial))
        } else {
            pick(&|r| r != Role::Initial).or_else(|| pick(&|r| r == Role::Initial))
        };
        found.ok_or_else(|| {
            let msg = format!(
                "{function}: value reference {vr} is not an output, a state derivative or an initial unknown (ModelStructure lists no dependencies for it)"
            );
            self.inst.fail(Status::Error, &msg)
        })
    }
}

unsafe fn instantiate(
    function: &str,
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    loggingOn: fmi3Boolean,
    me: bool,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
) -> fmi3Instance {
    let Some(logf) = logMessage else {
        return std::ptr::null_mut();
    };
    let logger = Logger { f: logf, env: instanceEnvironment };
    let result = catch_unwind(AssertUnwindSafe(|| -> Result<Box<Fmu3>, String> {
        let name = unsafe { text(instanceName) }.map_err(|why| format!("{function}: instanceName {why}"))?.to_string();
        if name.is_empty() {
            return Err(format!("{function}: instanceName must be a non-empty string"));
        }
        let token = unsafe { text(instantiationToken) }.map_err(|why| format!("{function}: instantiationToken {why}"))?;
        let path = unsafe { text(resourcePath) }.map_err(|why| format!("{function}: resourcePath {why}; the FMU needs its resources"))?;
        // FMI 3.0 passes a native path; a file: URI (an FMI 2.0 habit of some masters) is taken too.
        let resources: PathBuf = if path.starts_with("file:") {
            crate::fmu::uri_to_path(path).ok_or_else(|| format!("{function}: cannot use the resource path '{path}'"))?
        } else {
            PathBuf::from(path)
        };
        let Some(info) = registry::by_guid(token) else {
            let known: Vec<String> = registry::MODELS.iter().map(|m| format!("{} {}", m.id, m.guid)).collect();
            return Err(format!("{function}: instantiationToken '{token}' does not match this binary's models ({})", known.join(", ")));
        };
        let model = crate::fmu::instantiate(info.id, &resources).map_err(|e| format!("{function}: {e}"))?;
        let inner = Logger { f: logger.f, env: logger.env };
        let log: LogFn = Box::new(move |s, c, m| inner.call(s, c, m));
        Ok(Box::new(Fmu3 { inst: Instance::new(name, info, me, model, log, loggingOn, true), info }))
    }));
    match result {
        Ok(Ok(fmu)) => Box::into_raw(fmu) as fmi3Instance,
        Ok(Err(msg)) => {
            logger.call(Status::Error, "logStatusError", &msg);
            std::ptr::null_mut()
        }
        Err(p) => {
            logger.call(Status::Fatal, "logStatusError", &format!("{function}: internal error (panic): {}", panic_message(p)));
            std::ptr::null_mut()
        }
    }
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    fmi3Version.as_ptr() as *const c_char
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    _visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
) -> fmi3Instance {
    unsafe {
        instantiate(
            "fmi3InstantiateModelExchange",
            instanceName,
            instantiationToken,
            resourcePath,
            loggingOn,
            true,
            instanceEnvironment,
            logMessage,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    _visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    _eventModeUsed: fmi3Boolean,
    _earlyReturnAllowed: fmi3Boolean,
    _requiredIntermediateVariables: *const fmi3ValueReference,
    _nRequiredIntermediateVariables: usize,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    _intermediateUpdate: fmi3IntermediateUpdateCallback,
) -> fmi3Instance {
    // hasEventMode is false and no intermediate update is provided: the FMU steps without
    // events (its time events are the built-in roads' kinks, which it integrates through).
    unsafe {
        instantiate(
            "fmi3InstantiateCoSimulation",
            instanceName,
            instantiationToken,
            resourcePath,
            loggingOn,
            false,
            instanceEnvironment,
            logMessage,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _instanceName: fmi3String,
    _instantiationToken: fmi3String,
    _resourcePath: fmi3String,
    _visible: fmi3Boolean,
    _loggingOn: fmi3Boolean,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    _clockUpdate: fmi3ClockUpdateCallback,
    _lockPreemption: fmi3LockPreemptionCallback,
    _unlockPreemption: fmi3UnlockPreemptionCallback,
) -> fmi3Instance {
    if let Some(f) = logMessage {
        let l = Logger { f, env: instanceEnvironment };
        let _ = catch_unwind(AssertUnwindSafe(|| {
            l.call(
                Status::Error,
                "logStatusError",
                "fmi3InstantiateScheduledExecution: this FMU supports Model Exchange and co-simulation only",
            )
        }));
    }
    std::ptr::null_mut()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeInstance(c: fmi3Instance) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(c as *mut Fmu3) })));
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    c: fmi3Instance,
    loggingOn: fmi3Boolean,
    nCategories: usize,
    categories: *const fmi3String,
) -> fmi3Status {
    entry(c, "fmi3SetDebugLogging", mask::SET_DEBUG_LOGGING, |f| {
        let Some(cats) = (unsafe { slice(categories, nCategories) }) else {
            return null_arg(&mut f.inst, "fmi3SetDebugLogging");
        };
        let mut names = Vec::new();
        for &p in cats {
            match unsafe { text(p) } {
                Ok(s) => names.push(s.to_string()),
                Err(_) => return null_arg(&mut f.inst, "fmi3SetDebugLogging"),
            }
        }
        f.inst.set_debug_logging(loggingOn, names)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    c: fmi3Instance,
    _toleranceDefined: fmi3Boolean,
    _tolerance: fmi3Float64,
    startTime: fmi3Float64,
    stopTimeDefined: fmi3Boolean,
    stopTime: fmi3Float64,
) -> fmi3Status {
    entry(c, "fmi3EnterInitializationMode", mask::ENTER_INITIALIZATION_MODE, |f| {
        match f.inst.setup_experiment(startTime, stopTimeDefined.then_some(stopTime)) {
            Status::Ok => f.inst.enter_initialization_mode(),
            s => s,
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3ExitInitializationMode(c: fmi3Instance) -> fmi3Status {
    entry(c, "fmi3ExitInitializationMode", mask::EXIT_INITIALIZATION_MODE, |f| f.inst.exit_initialization_mode())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterEventMode(c: fmi3Instance) -> fmi3Status {
    entry(c, "fmi3EnterEventMode", mask::ENTER_EVENT_MODE, |f| {
        f.inst.state = State::EventMode;
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Terminate(c: fmi3Instance) -> fmi3Status {
    entry(c, "fmi3Terminate", mask::TERMINATE, |f| f.inst.terminate())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Reset(c: fmi3Instance) -> fmi3Status {
    entry(c, "fmi3Reset", mask::RESET, |f| f.inst.reset())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFloat64(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetFloat64";
    entry(c, F, mask::GET, |f| {
        if let Err(s) = f.counts(F, nValueReferences, nValues) {
            return s;
        }
        let (Some(vrs), Some(out)) = (unsafe { (slice(valueReferences, nValueReferences), slice_mut(values, nValues)) }) else {
            return null_arg(&mut f.inst, F);
        };
        let mut status = Status::Ok;
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            if *vr == TIME_VR {
                *o = f.inst.time;
                continue;
            }
            let vr2 = match f.variable(F, *vr, "Float64") {
                Ok(v) => v.vr,
                Err(s) => return s,
            };
            match f.inst.get_real(&[vr2], std::slice::from_mut(o)) {
                s @ (Status::Ok | Status::Warning) => status = status.max(s),
                s => return s,
            }
        }
        status
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFloat64(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3SetFloat64";
    entry(c, F, mask::SET, |f| {
        if let Err(s) = f.counts(F, nValueReferences, nValues) {
            return s;
        }
        let (Some(vrs), Some(x)) = (unsafe { (slice(valueReferences, nValueReferences), slice(values, nValues)) }) else {
            return null_arg(&mut f.inst, F);
        };
        if vrs.contains(&TIME_VR) {
            return f.inst.fail(
                Status::Error,
                &format!("{F}: time (value reference 0) is the independent variable: fmi3SetTime or fmi3DoStep moves it"),
            );
        }
        match f.vrs2(F, vrs, "Float64") {
            Ok(v2) => f.inst.set_real(&v2, x),
            Err(s) => s,
        }
    })
}

/// Int32 and Enumeration (Int64) reads: both are the FMI 2.0 layer's Integers.
fn get_ints<T: Copy>(f: &mut Fmu3, function: &str, want: &str, vrs: &[u32], out: &mut [T], from: impl Fn(i32) -> T) -> Status {
    let v2 = match f.vrs2(function, vrs, want) {
        Ok(v) => v,
        Err(s) => return s,
    };
    let mut buf = vec![0i32; v2.len()];
    let s = f.inst.get_integer(&v2, &mut buf);
    if s <= Status::Warning {
        for (o, b) in out.iter_mut().zip(buf) {
            *o = from(b);
        }
    }
    s
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetInt32(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Int32,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetInt32";
    entry(c, F, mask::GET, |f| {
        if let Err(s) = f.counts(F, nValueReferences, nValues) {
            return s;
        }
        match unsafe { (slice(valueReferences, nValueReferences), slice_mut(values, nValues)) } {
            (Some(vrs), Some(out)) => get_ints(f, F, "Int32", vrs, out, |x| x),
            _ => null_arg(&mut f.inst, F),
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetInt64(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Int64,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetInt64";
    entry(c, F, mask::GET, |f| {
        if let Err(s) = f.counts(F, nValueReferences, nValues) {
            return s;
        }
        match unsafe { (slice(valueReferences, nValueReferences), slice_mut(values, nValues)) } {
            (Some(vrs), Some(out)) => get_ints(f, F, "Enumeration (Int64)", vrs, out, i64::from),
            _ => null_arg(&mut f.inst, F),
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetInt32(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Int32,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3SetInt32";
    entry(c, F, mask::SET, |f| {
        if let Err(s) = f.counts(F, nValueReferences, nValues) {
            return s;
        }
        let (Some(vrs), Some(x)) = (unsafe { (slice(valueReferences, nValueReferences), slice(values, nValues)) }) else {
            return null_arg(&mut f.inst, F);
        };
        match f.vrs2(F, vrs, "Int32") {
            Ok(v2) => f.inst.set_integer(&v2, x),
            Err(s) => s,
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetInt64(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Int64,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3SetInt64";
    entry(c, F, mask::SET, |f| {
        if let Err(s) = f.counts(F, nValueReferences, nValues) {
            return s;
        }
        let (Some(vrs), Some(x)) = (unsafe { (slice(valueReferences, nValueReferences), slice(values, nValues)) }) else {
            return null_arg(&mut f.inst, F);
        };
        let v2 = match f.vrs2(F, vrs, "Enumeration (Int64)") {
            Ok(v) => v,
            Err(s) => return s,
        };
        let mut narrow = Vec::with_capacity(x.len());
        for (vr, &v) in vrs.iter().zip(x) {
            match i32::try_from(v) {
                Ok(n) => narrow.push(n),
                Err(_) => {
                    let name = f.info.variables[*vr as usize - 1].name;
                    return f.inst.fail(Status::Error, &format!("{F}: {name} = {v} is beyond its declared items"));
                }
            }
        }
        f.inst.set_integer(&v2, &narrow)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetBoolean(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    _values: *mut fmi3Boolean,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetBoolean";
    entry(c, F, mask::GET, |f| no_variable(f, F, "Boolean", valueReferences, nValueReferences, nValues))
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetBoolean(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    _values: *const fmi3Boolean,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3SetBoolean";
    entry(c, F, mask::SET, |f| no_variable(f, F, "Boolean", valueReferences, nValueReferences, nValues))
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetString(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3String,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetString";
    entry(c, F, mask::GET, |f| {
        if let Err(s) = f.counts(F, nValueReferences, nValues) {
            return s;
        }
        let (Some(vrs), Some(out)) = (unsafe { (slice(valueReferences, nValueReferences), slice_mut(values, nValues)) }) else {
            return null_arg(&mut f.inst, F);
        };
        let v2 = match f.vrs2(F, vrs, "String") {
            Ok(v) => v,
            Err(s) => return s,
        };
        match f.inst.get_string(&v2) {
            Ok(strings) => {
                f.inst.string_buf = strings.into_iter().map(|s| CString::new(s).unwrap_or_default()).collect();
                for (o, s) in out.iter_mut().zip(&f.inst.string_buf) {
                    *o = s.as_ptr();
                }
                Status::Ok
            }
            Err(s) => s,
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetString(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3String,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3SetString";
    entry(c, F, mask::SET, |f| {
        if let Err(s) = f.counts(F, nValueReferences, nValues) {
            return s;
        }
        let (Some(vrs), Some(x)) = (unsafe { (slice(valueReferences, nValueReferences), slice(values, nValues)) }) else {
            return null_arg(&mut f.inst, F);
        };
        let v2 = match f.vrs2(F, vrs, "String") {
            Ok(v) => v,
            Err(s) => return s,
        };
        let mut strings = Vec::with_capacity(x.len());
        for &p in x {
            match unsafe { text(p) } {
                Ok(s) => strings.push(s.to_string()),
                Err(why) => return f.inst.fail(Status::Error, &format!("{F}: a value {why}")),
            }
        }
        f.inst.set_string(&v2, &strings)
    })
}

/// A get or set of a type this FMU has no variable of: fine for none, an error naming the
/// first value reference otherwise.
fn no_variable(f: &mut Fmu3, function: &str, ty: &str, vrs: *const fmi3ValueReference, nvr: usize, nvalues: usize) -> Status {
    if let Err(s) = f.counts(function, nvr, nvalues) {
        return s;
    }
    match unsafe { slice(vrs, nvr) } {
        Some([]) => Status::Ok,
        Some([vr, ..]) => {
            let what = match (*vr as usize).checked_sub(1).and_then(|i| f.info.variables.get(i)) {
                Some(v) => format!("value reference {vr} is {} ({})", v.name, type_name(v)),
                None if *vr == TIME_VR => "value reference 0 is time (Float64)".to_string(),
                None => format!("no variable has value reference {vr}"),
            };
            f.inst.fail(Status::Error, &format!("{function}: this FMU has no {ty} variables; {what}"))
        }
        None => null_arg(&mut f.inst, function),
    }
}

/// Get and set of the types this FMU has no variables of.
macro_rules! absent_type {
    ($get:ident, $set:ident, $t:ty, $name:literal) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $get(
            c: fmi3Instance,
            valueReferences: *const fmi3ValueReference,
            nValueReferences: usize,
            _values: *mut $t,
            nValues: usize,
        ) -> fmi3Status {
            entry(c, stringify!($get), mask::GET, |f| no_variable(f, stringify!($get), $name, valueReferences, nValueReferences, nValues))
        }

        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $set(
            c: fmi3Instance,
            valueReferences: *const fmi3ValueReference,
            nValueReferences: usize,
            _values: *const $t,
            nValues: usize,
        ) -> fmi3Status {
            entry(c, stringify!($set), mask::SET, |f| no_variable(f, stringify!($set), $name, valueReferences, nValueReferences, nValues))
        }
    };
}

absent_type!(fmi3GetFloat32, fmi3SetFloat32, fmi3Float32, "Float32");
absent_type!(fmi3GetInt8, fmi3SetInt8, fmi3Int8, "Int8");
absent_type!(fmi3GetUInt8, fmi3SetUInt8, fmi3UInt8, "UInt8");
absent_type!(fmi3GetInt16, fmi3SetInt16, fmi3Int16, "Int16");
absent_type!(fmi3GetUInt16, fmi3SetUInt16, fmi3UInt16, "UInt16");
absent_type!(fmi3GetUInt32, fmi3SetUInt32, fmi3UInt32, "UInt32");
absent_type!(fmi3GetUInt64, fmi3SetUInt64, fmi3UInt64, "UInt64");

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetBinary(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    _valueSizes: *mut usize,
    _values: *mut fmi3Binary,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetBinary";
    entry(c, F, mask::GET, |f| no_variable(f, F, "Binary", valueReferences, nValueReferences, nValues))
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetBinary(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    _valueSizes: *const usize,
    _values: *const fmi3Binary,
    nValues: usize,
) -> fmi3Status {
    const F: &str = "fmi3SetBinary";
    entry(c, F, mask::SET, |f| no_variable(f, F, "Binary", valueReferences, nValueReferences, nValues))
}

/// The functions of capabilities this FMU does not declare (clocks, configuration mode,
/// scheduled execution, output derivatives): an error that says so.
fn unsupported(c: fmi3Instance, function: &'static str, why: &'static str) -> fmi3Status {
    entry(c, function, !0, |f| f.inst.fail(Status::Error, &format!("{function}: {why}")))
}

const NO_CLOCKS: &str = "this FMU has no clocks";

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetClock(c: fmi3Instance, _vr: *const fmi3ValueReference, _n: usize, _values: *mut fmi3Clock) -> fmi3Status {
    unsupported(c, "fmi3GetClock", NO_CLOCKS)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetClock(c: fmi3Instance, _vr: *const fmi3ValueReference, _n: usize, _values: *const fmi3Clock) -> fmi3Status {
    unsupported(c, "fmi3SetClock", NO_CLOCKS)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetIntervalDecimal(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _intervals: *mut fmi3Float64,
    _qualifiers: *mut fmi3IntervalQualifier,
) -> fmi3Status {
    unsupported(c, "fmi3GetIntervalDecimal", NO_CLOCKS)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetIntervalFraction(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _counters: *mut fmi3UInt64,
    _resolutions: *mut fmi3UInt64,
    _qualifiers: *mut fmi3IntervalQualifier,
) -> fmi3Status {
    unsupported(c, "fmi3GetIntervalFraction", NO_CLOCKS)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetShiftDecimal(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _shifts: *mut fmi3Float64,
) -> fmi3Status {
    unsupported(c, "fmi3GetShiftDecimal", NO_CLOCKS)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetShiftFraction(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _counters: *mut fmi3UInt64,
    _resolutions: *mut fmi3UInt64,
) -> fmi3Status {
    unsupported(c, "fmi3GetShiftFraction", NO_CLOCKS)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetIntervalDecimal(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _intervals: *const fmi3Float64,
) -> fmi3Status {
    unsupported(c, "fmi3SetIntervalDecimal", NO_CLOCKS)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetIntervalFraction(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _counters: *const fmi3UInt64,
    _resolutions: *const fmi3UInt64,
) -> fmi3Status {
    unsupported(c, "fmi3SetIntervalFraction", NO_CLOCKS)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetShiftDecimal(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _shifts: *const fmi3Float64,
) -> fmi3Status {
    unsupported(c, "fmi3SetShiftDecimal", NO_CLOCKS)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetShiftFraction(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _counters: *const fmi3UInt64,
    _resolutions: *const fmi3UInt64,
) -> fmi3Status {
    unsupported(c, "fmi3SetShiftFraction", NO_CLOCKS)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3ActivateModelPartition(c: fmi3Instance, _clock: fmi3ValueReference, _t: fmi3Float64) -> fmi3Status {
    unsupported(c, "fmi3ActivateModelPartition", "this FMU does not support scheduled execution")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterConfigurationMode(c: fmi3Instance) -> fmi3Status {
    unsupported(c, "fmi3EnterConfigurationMode", "this FMU has no structural parameters")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3ExitConfigurationMode(c: fmi3Instance) -> fmi3Status {
    unsupported(c, "fmi3ExitConfigurationMode", "this FMU has no structural parameters")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EvaluateDiscreteStates(c: fmi3Instance) -> fmi3Status {
    unsupported(c, "fmi3EvaluateDiscreteStates", "this FMU does not provide it (providesEvaluateDiscreteStates = false)")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetOutputDerivatives(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _orders: *const fmi3Int32,
    _values: *mut fmi3Float64,
    _nValues: usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetOutputDerivatives", "this FMU provides no output derivatives (maxOutputDerivativeOrder = 0)")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetNumberOfVariableDependencies(
    c: fmi3Instance,
    valueReference: fmi3ValueReference,
    nDependencies: *mut usize,
) -> fmi3Status {
    const F: &str = "fmi3GetNumberOfVariableDependencies";
    entry(c, F, mask::FMU_STATE, |f| {
        if nDependencies.is_null() {
            return null_arg(&mut f.inst, F);
        }
        match f.dependencies(F, valueReference) {
            Ok(d) => {
                unsafe { put(nDependencies, d.len()) };
                Status::Ok
            }
            Err(s) => s,
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetVariableDependencies(
    c: fmi3Instance,
    dependent: fmi3ValueReference,
    elementIndicesOfDependent: *mut usize,
    independents: *mut fmi3ValueReference,
    elementIndicesOfIndependents: *mut usize,
    dependencyKinds: *mut fmi3DependencyKind,
    nDependencies: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetVariableDependencies";
    entry(c, F, mask::FMU_STATE, |f| {
        let deps = match f.dependencies(F, dependent) {
            Ok(d) => d,
            Err(s) => return s,
        };
        if nDependencies != deps.len() {
            let msg = format!("{F}: nDependencies = {nDependencies}, but value reference {dependent} has {} dependencies", deps.len());
            return f.inst.fail(Status::Error, &msg);
        }
        let out = unsafe {
            (
                slice_mut(elementIndicesOfDependent, nDependencies),
                slice_mut(independents, nDependencies),
                slice_mut(elementIndicesOfIndependents, nDependencies),
                slice_mut(dependencyKinds, nDependencies),
            )
        };
        let (Some(ed), Some(ind), Some(ei), Some(kinds)) = out else {
            return null_arg(&mut f.inst, F);
        };
        for (k, &d) in deps.iter().enumerate() {
            // scalars: element index 0; the kind the model description implies (dependent)
            ed[k] = 0;
            ind[k] = d;
            ei[k] = 0;
            kinds[k] = fmi3DependencyKind_fmi3Dependent;
        }
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFMUState(c: fmi3Instance, FMUState: *mut fmi3FMUState) -> fmi3Status {
    entry(c, "fmi3GetFMUState", mask::FMU_STATE, |f| {
        if FMUState.is_null() {
            return null_arg(&mut f.inst, "fmi3GetFMUState");
        }
        let snap = f.inst.snapshot();
        let slot = unsafe { &mut *FMUState };
        if slot.is_null() {
            *slot = Box::into_raw(Box::new(snap)) as fmi3FMUState;
        } else {
            unsafe { *(*slot as *mut Snapshot) = snap };
        }
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFMUState(c: fmi3Instance, FMUState: fmi3FMUState) -> fmi3Status {
    entry(c, "fmi3SetFMUState", mask::FMU_STATE, |f| {
        if FMUState.is_null() {
            return null_arg(&mut f.inst, "fmi3SetFMUState");
        }
        let snap = unsafe { &*(FMUState as *const Snapshot) };
        f.inst.restore(snap)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeFMUState(c: fmi3Instance, FMUState: *mut fmi3FMUState) -> fmi3Status {
    entry(c, "fmi3FreeFMUState", mask::FMU_STATE, |_| {
        if !FMUState.is_null() {
            let slot = unsafe { &mut *FMUState };
            if !slot.is_null() {
                drop(unsafe { Box::from_raw(*slot as *mut Snapshot) });
                *slot = std::ptr::null_mut();
            }
        }
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(c: fmi3Instance, FMUState: fmi3FMUState, size: *mut usize) -> fmi3Status {
    entry(c, "fmi3SerializedFMUStateSize", mask::FMU_STATE, |f| {
        if FMUState.is_null() || size.is_null() {
            return null_arg(&mut f.inst, "fmi3SerializedFMUStateSize");
        }
        let snap = unsafe { &*(FMUState as *const Snapshot) };
        unsafe { put(size, f.inst.serialize(snap).len()) };
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializeFMUState(
    c: fmi3Instance,
    FMUState: fmi3FMUState,
    serializedState: *mut fmi3Byte,
    size: usize,
) -> fmi3Status {
    const F: &str = "fmi3SerializeFMUState";
    entry(c, F, mask::FMU_STATE, |f| {
        if FMUState.is_null() || serializedState.is_null() {
            return null_arg(&mut f.inst, F);
        }
        let snap = unsafe { &*(FMUState as *const Snapshot) };
        let bytes = f.inst.serialize(snap);
        if bytes.len() > size {
            return f.inst.fail(Status::Error, &format!("{F}: the buffer holds {size} bytes, the state needs {}", bytes.len()));
        }
        let out = unsafe { std::slice::from_raw_parts_mut(serializedState, size) };
        out[..bytes.len()].copy_from_slice(&bytes);
        out[bytes.len()..].fill(b' ');
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    c: fmi3Instance,
    serializedState: *const fmi3Byte,
    size: usize,
    FMUState: *mut fmi3FMUState,
) -> fmi3Status {
    const F: &str = "fmi3DeserializeFMUState";
    entry(c, F, mask::FMU_STATE, |f| {
        let Some(bytes) = (unsafe { slice(serializedState, size) }) else {
            return null_arg(&mut f.inst, F);
        };
        if FMUState.is_null() {
            return null_arg(&mut f.inst, F);
        }
        match f.inst.deserialize(bytes) {
            Ok(snap) => {
                let slot = unsafe { &mut *FMUState };
                if !slot.is_null() {
                    drop(unsafe { Box::from_raw(*slot as *mut Snapshot) });
                }
                *slot = Box::into_raw(Box::new(snap)) as fmi3FMUState;
                Status::Ok
            }
            Err(s) => s,
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetDirectionalDerivative(
    c: fmi3Instance,
    unknowns: *const fmi3ValueReference,
    nUnknowns: usize,
    knowns: *const fmi3ValueReference,
    nKnowns: usize,
    seed: *const fmi3Float64,
    nSeed: usize,
    sensitivity: *mut fmi3Float64,
    nSensitivity: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetDirectionalDerivative";
    entry(c, F, mask::DIRECTIONAL_DERIVATIVE, |f| {
        if nSeed != nKnowns || nSensitivity != nUnknowns {
            let msg = format!(
                "{F}: nSeed = {nSeed} and nSensitivity = {nSensitivity} must equal nKnowns = {nKnowns} and nUnknowns = {nUnknowns}"
            );
            return f.inst.fail(Status::Error, &msg);
        }
        let args =
            unsafe { (slice(unknowns, nUnknowns), slice(knowns, nKnowns), slice(seed, nSeed), slice_mut(sensitivity, nSensitivity)) };
        let (Some(u), Some(k), Some(s), Some(out)) = args else {
            return null_arg(&mut f.inst, F);
        };
        match (f.real_vrs(F, u), f.real_vrs(F, k)) {
            (Ok(u2), Ok(k2)) => f.inst.directional_derivative(&u2, &k2, s, out),
            (Err(s), _) | (_, Err(s)) => s,
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetAdjointDerivative(
    c: fmi3Instance,
    unknowns: *const fmi3ValueReference,
    nUnknowns: usize,
    knowns: *const fmi3ValueReference,
    nKnowns: usize,
    seed: *const fmi3Float64,
    nSeed: usize,
    sensitivity: *mut fmi3Float64,
    nSensitivity: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetAdjointDerivative";
    entry(c, F, mask::DIRECTIONAL_DERIVATIVE, |f| {
        if nSeed != nUnknowns || nSensitivity != nKnowns {
            let msg = format!(
                "{F}: nSeed = {nSeed} and nSensitivity = {nSensitivity} must equal nUnknowns = {nUnknowns} and nKnowns = {nKnowns}"
            );
            return f.inst.fail(Status::Error, &msg);
        }
        let args =
            unsafe { (slice(unknowns, nUnknowns), slice(knowns, nKnowns), slice(seed, nSeed), slice_mut(sensitivity, nSensitivity)) };
        let (Some(u), Some(k), Some(s), Some(out)) = args else {
            return null_arg(&mut f.inst, F);
        };
        match (f.real_vrs(F, u), f.real_vrs(F, k)) {
            (Ok(u2), Ok(k2)) => f.inst.adjoint_derivative(&u2, &k2, s, out),
            (Err(s), _) | (_, Err(s)) => s,
        }
    })
}

// Co-simulation.

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterStepMode(c: fmi3Instance) -> fmi3Status {
    entry(c, "fmi3EnterStepMode", mask::b(State::EventMode), |f| {
        f.inst.fail(Status::Error, "fmi3EnterStepMode: this FMU has no event mode in co-simulation (hasEventMode = false)")
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DoStep(
    c: fmi3Instance,
    currentCommunicationPoint: fmi3Float64,
    communicationStepSize: fmi3Float64,
    _noSetFMUStatePriorToCurrentPoint: fmi3Boolean,
    eventHandlingNeeded: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    earlyReturn: *mut fmi3Boolean,
    lastSuccessfulTime: *mut fmi3Float64,
) -> fmi3Status {
    const F: &str = "fmi3DoStep";
    entry(c, F, mask::DO_STEP, |f| {
        if eventHandlingNeeded.is_null() || terminateSimulation.is_null() || earlyReturn.is_null() || lastSuccessfulTime.is_null() {
            return null_arg(&mut f.inst, F);
        }
        let s = f.inst.do_step(currentCommunicationPoint, communicationStepSize);
        // A discarded step stays where it began (FMI 3.0 has no StepFailed state; the
        // instance refuses a further step until the state is restored, as in FMI 2.0).
        unsafe {
            put(eventHandlingNeeded, false);
            put(terminateSimulation, false);
            put(earlyReturn, false);
            put(lastSuccessfulTime, f.inst.last_successful_time);
        }
        s
    })
}

// Model Exchange.

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3UpdateDiscreteStates(
    c: fmi3Instance,
    discreteStatesNeedUpdate: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    nominalsOfContinuousStatesChanged: *mut fmi3Boolean,
    valuesOfContinuousStatesChanged: *mut fmi3Boolean,
    nextEventTimeDefined: *mut fmi3Boolean,
    nextEventTime: *mut fmi3Float64,
) -> fmi3Status {
    const F: &str = "fmi3UpdateDiscreteStates";
    entry(c, F, mask::NEW_DISCRETE_STATES, |f| {
        let outs = [
            discreteStatesNeedUpdate,
            terminateSimulation,
            nominalsOfContinuousStatesChanged,
            valuesOfContinuousStatesChanged,
            nextEventTimeDefined,
        ];
        if outs.iter().any(|p| p.is_null()) || nextEventTime.is_null() {
            return null_arg(&mut f.inst, F);
        }
        // No state events; time events where a built-in road has a kink. The feature states
        // change at completed steps, not at events.
        let next = f.inst.next_time_event();
        unsafe {
            for p in &outs[..4] {
                put(*p, false);
            }
            put(nextEventTimeDefined, next.is_some());
            put(nextEventTime, next.unwrap_or(0.0));
        }
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterContinuousTimeMode(c: fmi3Instance) -> fmi3Status {
    entry(c, "fmi3EnterContinuousTimeMode", mask::ENTER_CONTINUOUS_TIME_MODE, |f| {
        f.inst.state = State::ContinuousTimeMode;
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3CompletedIntegratorStep(
    c: fmi3Instance,
    _noSetFMUStatePriorToCurrentPoint: fmi3Boolean,
    enterEventMode: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
) -> fmi3Status {
    entry(c, "fmi3CompletedIntegratorStep", mask::COMPLETED_INTEGRATOR_STEP, |f| {
        if enterEventMode.is_null() || terminateSimulation.is_null() {
            return null_arg(&mut f.inst, "fmi3CompletedIntegratorStep");
        }
        unsafe {
            put(enterEventMode, false);
            put(terminateSimulation, false);
        }
        f.inst.completed_integrator_step()
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetTime(c: fmi3Instance, time: fmi3Float64) -> fmi3Status {
    entry(c, "fmi3SetTime", mask::SET_TIME, |f| f.inst.set_time(time))
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetContinuousStates(
    c: fmi3Instance,
    continuousStates: *const fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    entry(c, "fmi3SetContinuousStates", mask::SET_CONTINUOUS_STATES, |f| match unsafe { slice(continuousStates, nContinuousStates) } {
        Some(x) => f.inst.set_continuous_states(x),
        None => null_arg(&mut f.inst, "fmi3SetContinuousStates"),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetContinuousStateDerivatives(
    c: fmi3Instance,
    derivatives: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetContinuousStateDerivatives";
    entry(c, F, mask::GET_ME, |f| match unsafe { slice_mut(derivatives, nContinuousStates) } {
        Some(o) => f.inst.get_states(F, true, o),
        None => null_arg(&mut f.inst, F),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetContinuousStates(
    c: fmi3Instance,
    continuousStates: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetContinuousStates";
    entry(c, F, mask::GET_ME, |f| match unsafe { slice_mut(continuousStates, nContinuousStates) } {
        Some(o) => f.inst.get_states(F, false, o),
        None => null_arg(&mut f.inst, F),
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetNominalsOfContinuousStates(
    c: fmi3Instance,
    nominals: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    const F: &str = "fmi3GetNominalsOfContinuousStates";
    entry(c, F, mask::GET_NOMINALS, |f| {
        if nContinuousStates != f.inst.state_len() {
            let msg = format!("{F}: nContinuousStates = {nContinuousStates}, but this model has {} continuous states", f.inst.state_len());
            return f.inst.fail(Status::Error, &msg);
        }
        match unsafe { slice_mut(nominals, nContinuousStates) } {
            Some(o) => {
                o.fill(1.0);
                Status::Ok
            }
            None => null_arg(&mut f.inst, F),
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetEventIndicators(
    c: fmi3Instance,
    _eventIndicators: *mut fmi3Float64,
    nEventIndicators: usize,
) -> fmi3Status {
    entry(c, "fmi3GetEventIndicators", mask::GET_ME, |f| {
        if nEventIndicators != 0 {
            let msg = format!("fmi3GetEventIndicators: nEventIndicators = {nEventIndicators}, but this model has no event indicators");
            return f.inst.fail(Status::Error, &msg);
        }
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetNumberOfEventIndicators(c: fmi3Instance, nEventIndicators: *mut usize) -> fmi3Status {
    entry(c, "fmi3GetNumberOfEventIndicators", !0, |f| {
        if nEventIndicators.is_null() {
            return null_arg(&mut f.inst, "fmi3GetNumberOfEventIndicators");
        }
        unsafe { put(nEventIndicators, 0) };
        Status::Ok
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetNumberOfContinuousStates(c: fmi3Instance, nContinuousStates: *mut usize) -> fmi3Status {
    entry(c, "fmi3GetNumberOfContinuousStates", !0, |f| {
        if nContinuousStates.is_null() {
            return null_arg(&mut f.inst, "fmi3GetNumberOfContinuousStates");
        }
        unsafe { put(nContinuousStates, f.inst.state_len()) };
        Status::Ok
    })
}

// Compile-time proof that every export has the type the FMI 3.0 header declares.
const _: fmi3GetVersionTYPE = Some(fmi3GetVersion);
const _: fmi3SetDebugLoggingTYPE = Some(fmi3SetDebugLogging);
const _: fmi3InstantiateModelExchangeTYPE = Some(fmi3InstantiateModelExchange);
const _: fmi3InstantiateCoSimulationTYPE = Some(fmi3InstantiateCoSimulation);
const _: fmi3InstantiateScheduledExecutionTYPE = Some(fmi3InstantiateScheduledExecution);
const _: fmi3FreeInstanceTYPE = Some(fmi3FreeInstance);
const _: fmi3EnterInitializationModeTYPE = Some(fmi3EnterInitializationMode);
const _: fmi3ExitInitializationModeTYPE = Some(fmi3ExitInitializationMode);
const _: fmi3EnterEventModeTYPE = Some(fmi3EnterEventMode);
const _: fmi3TerminateTYPE = Some(fmi3Terminate);
const _: fmi3ResetTYPE = Some(fmi3Reset);
const _: fmi3GetFloat32TYPE = Some(fmi3GetFloat32);
const _: fmi3GetFloat64TYPE = Some(fmi3GetFloat64);
const _: fmi3GetInt8TYPE = Some(fmi3GetInt8);
const _: fmi3GetUInt8TYPE = Some(fmi3GetUInt8);
const _: fmi3GetInt16TYPE = Some(fmi3GetInt16);
const _: fmi3GetUInt16TYPE = Some(fmi3GetUInt16);
const _: fmi3GetInt32TYPE = Some(fmi3GetInt32);
const _: fmi3GetUInt32TYPE = Some(fmi3GetUInt32);
const _: fmi3GetInt64TYPE = Some(fmi3GetInt64);
const _: fmi3GetUInt64TYPE = Some(fmi3GetUInt64);
const _: fmi3GetBooleanTYPE = Some(fmi3GetBoolean);
const _: fmi3GetStringTYPE = Some(fmi3GetString);
const _: fmi3GetBinaryTYPE = Some(fmi3GetBinary);
const _: fmi3GetClockTYPE = Some(fmi3GetClock);
const _: fmi3SetFloat32TYPE = Some(fmi3SetFloat32);
const _: fmi3SetFloat64TYPE = Some(fmi3SetFloat64);
const _: fmi3SetInt8TYPE = Some(fmi3SetInt8);
const _: fmi3SetUInt8TYPE = Some(fmi3SetUInt8);
const _: fmi3SetInt16TYPE = Some(fmi3SetInt16);
const _: fmi3SetUInt16TYPE = Some(fmi3SetUInt16);
const _: fmi3SetInt32TYPE = Some(fmi3SetInt32);
const _: fmi3SetUInt32TYPE = Some(fmi3SetUInt32);
const _: fmi3SetInt64TYPE = Some(fmi3SetInt64);
const _: fmi3SetUInt64TYPE = Some(fmi3SetUInt64);
const _: fmi3SetBooleanTYPE = Some(fmi3SetBoolean);
const _: fmi3SetStringTYPE = Some(fmi3SetString);
const _: fmi3SetBinaryTYPE = Some(fmi3SetBinary);
const _: fmi3SetClockTYPE = Some(fmi3SetClock);
const _: fmi3GetNumberOfVariableDependenciesTYPE = Some(fmi3GetNumberOfVariableDependencies);
const _: fmi3GetVariableDependenciesTYPE = Some(fmi3GetVariableDependencies);
const _: fmi3GetFMUStateTYPE = Some(fmi3GetFMUState);
const _: fmi3SetFMUStateTYPE = Some(fmi3SetFMUState);
const _: fmi3FreeFMUStateTYPE = Some(fmi3FreeFMUState);
const _: fmi3SerializedFMUStateSizeTYPE = Some(fmi3SerializedFMUStateSize);
const _: fmi3SerializeFMUStateTYPE = Some(fmi3SerializeFMUState);
const _: fmi3DeserializeFMUStateTYPE = Some(fmi3DeserializeFMUState);
const _: fmi3GetDirectionalDerivativeTYPE = Some(fmi3GetDirectionalDerivative);
const _: fmi3GetAdjointDerivativeTYPE = Some(fmi3GetAdjointDerivative);
const _: fmi3EnterConfigurationModeTYPE = Some(fmi3EnterConfigurationMode);
const _: fmi3ExitConfigurationModeTYPE = Some(fmi3ExitConfigurationMode);
const _: fmi3GetIntervalDecimalTYPE = Some(fmi3GetIntervalDecimal);
const _: fmi3GetIntervalFractionTYPE = Some(fmi3GetIntervalFraction);
const _: fmi3GetShiftDecimalTYPE = Some(fmi3GetShiftDecimal);
const _: fmi3GetShiftFractionTYPE = Some(fmi3GetShiftFraction);
const _: fmi3SetIntervalDecimalTYPE = Some(fmi3SetIntervalDecimal);
const _: fmi3SetIntervalFractionTYPE = Some(fmi3SetIntervalFraction);
const _: fmi3SetShiftDecimalTYPE = Some(fmi3SetShiftDecimal);
const _: fmi3SetShiftFractionTYPE = Some(fmi3SetShiftFraction);
const _: fmi3EvaluateDiscreteStatesTYPE = Some(fmi3EvaluateDiscreteStates);
const _: fmi3UpdateDiscreteStatesTYPE = Some(fmi3UpdateDiscreteStates);
const _: fmi3EnterContinuousTimeModeTYPE = Some(fmi3EnterContinuousTimeMode);
const _: fmi3CompletedIntegratorStepTYPE = Some(fmi3CompletedIntegratorStep);
const _: fmi3SetTimeTYPE = Some(fmi3SetTime);
const _: fmi3SetContinuousStatesTYPE = Some(fmi3SetContinuousStates);
const _: fmi3GetContinuousStateDerivativesTYPE = Some(fmi3GetContinuousStateDerivatives);
const _: fmi3GetEventIndicatorsTYPE = Some(fmi3GetEventIndicators);
const _: fmi3GetContinuousStatesTYPE = Some(fmi3GetContinuousStates);
const _: fmi3GetNominalsOfContinuousStatesTYPE = Some(fmi3GetNominalsOfContinuousStates);
const _: fmi3GetNumberOfEventIndicatorsTYPE = Some(fmi3GetNumberOfEventIndicators);
const _: fmi3GetNumberOfContinuousStatesTYPE = Some(fmi3GetNumberOfContinuousStates);
const _: fmi3EnterStepModeTYPE = Some(fmi3EnterStepMode);
const _: fmi3GetOutputDerivativesTYPE = Some(fmi3GetOutputDerivatives);
const _: fmi3DoStepTYPE = Some(fmi3DoStep);
const _: fmi3ActivateModelPartitionTYPE = Some(fmi3ActivateModelPartition);
