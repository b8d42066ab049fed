//! The exported C API called in-process, as a master would: call sequences legal and illegal,
//! NULL pointers, NaN, resource-location forms, states, and many instances in threads.
// This file is a C master: it calls the exported FMI functions as a host would.
#![allow(unsafe_code)]

use fmi_sys::fmi2::*;
use loli_fmu::fmi2::*;
use std::ffi::{CStr, CString};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// Collects what the FMUs log (through fmi-sys' C logger shim and the `log` crate), each
/// message after its status as the shim's level (`WARN` for fmi2Warning).
struct Capture(Mutex<Vec<(String, String)>>);
impl log::Log for Capture {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }
    fn log(&self, r: &log::Record) {
        self.0.lock().unwrap().push((r.target().to_string(), format!("{} {}", r.level(), r.args())));
    }
    fn flush(&self) {}
}
fn capture() -> &'static Capture {
    static C: OnceLock<&'static Capture> = OnceLock::new();
    C.get_or_init(|| {
        let c: &'static Capture = Box::leak(Box::new(Capture(Mutex::new(Vec::new()))));
        log::set_logger(c).unwrap();
        log::set_max_level(log::LevelFilter::Trace);
        c
    })
}
fn messages(instance: &str) -> String {
    capture().0.lock().unwrap().iter().filter(|(t, _)| t == instance).map(|(_, m)| m.clone()).collect::<Vec<_>>().join("\n")
}

fn callbacks() -> fmi2CallbackFunctions {
    capture();
    fmi2CallbackFunctions {
        logger: Some(fmi_sys::fmi2::logger::callback_logger_handler),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: std::ptr::null_mut(),
    }
}

fn resources() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("resources")
}

fn instantiate(name: &str, guid: &str, location: &str) -> fmi2Component {
    instantiate_as(fmi2Type_fmi2CoSimulation, name, guid, location)
}

/// A quarter car for Model Exchange, with the packed resources.
fn instantiate_me(name: &str) -> fmi2Component {
    instantiate_as(fmi2Type_fmi2ModelExchange, name, QC, &uri(&resources()))
}

fn instantiate_as(kind: fmi2Type, name: &str, guid: &str, location: &str) -> fmi2Component {
    let cb = Box::leak(Box::new(callbacks()));
    let n = CString::new(name).unwrap();
    let g = CString::new(guid).unwrap();
    let l = CString::new(location).unwrap();
    unsafe { fmi2Instantiate(n.as_ptr(), kind, g.as_ptr(), l.as_ptr(), cb, 0, 1) }
}

fn uri(p: &Path) -> String {
    format!("file://{}", p.display())
}

fn init(c: fmi2Component) {
    unsafe {
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), fmi2Status_fmi2OK);
        assert_eq!(fmi2EnterInitializationMode(c), fmi2Status_fmi2OK);
        assert_eq!(fmi2ExitInitializationMode(c), fmi2Status_fmi2OK);
    }
}

const DAMPER: &str = loli_fmu::registry::damper::GUID;
const QC: &str = loli_fmu::registry::quarter_car::GUID;

#[test]
fn wrong_guid_and_null_arguments_give_null_with_a_message() {
    let c = instantiate("wrong_guid", "{not-it}", &uri(&resources()));
    assert!(c.is_null());
    assert!(messages("wrong_guid").contains("does not match"), "{}", messages("wrong_guid"));
    let cb = callbacks();
    let g = CString::new(DAMPER).unwrap();
    let l = CString::new(uri(&resources())).unwrap();
    unsafe {
        assert!(fmi2Instantiate(std::ptr::null(), fmi2Type_fmi2CoSimulation, g.as_ptr(), l.as_ptr(), &cb, 0, 0).is_null());
        let n = CString::new("x").unwrap();
        assert!(fmi2Instantiate(n.as_ptr(), fmi2Type_fmi2CoSimulation, g.as_ptr(), l.as_ptr(), std::ptr::null(), 0, 0).is_null());
        assert!(fmi2Instantiate(n.as_ptr(), 7, g.as_ptr(), l.as_ptr(), &cb, 0, 0).is_null());
        // Calls on a NULL instance are errors, not crashes.
        assert_eq!(fmi2DoStep(std::ptr::null_mut(), 0.0, 0.1, 0), fmi2Status_fmi2Error);
        fmi2FreeInstance(std::ptr::null_mut());
    }
}

#[test]
fn resource_location_forms_are_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let res = dir.path().join("my res+dir");
    std::fs::create_dir(&res).unwrap();
    std::fs::copy(resources().join("damper.json"), res.join("damper.json")).unwrap();
    let enc = res.display().to_string().replace(' ', "%20").replace('+', "%2B");
    for (i, loc) in
        [format!("file://{enc}"), format!("file://{enc}/"), format!("file:{enc}"), format!("file://localhost{enc}")].iter().enumerate()
    {
        let c = instantiate(&format!("loc{i}"), DAMPER, loc);
        assert!(!c.is_null(), "{loc}: {}", messages(&format!("loc{i}")));
        unsafe { fmi2FreeInstance(c) };
    }
    let c = instantiate("missing_res", DAMPER, &uri(dir.path()));
    assert!(c.is_null());
    let m = messages("missing_res");
    assert!(m.contains("damper.json") && m.contains("cannot read"), "{m}");
}

#[test]
fn illegal_sequences_null_pointers_and_nan_are_errors() {
    let c = instantiate("seq", DAMPER, &uri(&resources()));
    unsafe {
        assert_eq!(fmi2DoStep(c, 0.0, 0.1, 0), fmi2Status_fmi2Error);
        assert!(messages("seq").contains("fmi2DoStep: Illegal call sequence"));
        assert_eq!(fmi2Reset(c), fmi2Status_fmi2OK);
        init(c);
        let vr = [loli_fmu::registry::damper::real::F];
        assert_eq!(fmi2GetReal(c, vr.as_ptr(), 1, std::ptr::null_mut()), fmi2Status_fmi2Error);
        assert!(messages("seq").contains("NULL"));
        assert_eq!(fmi2Reset(c), fmi2Status_fmi2OK);
        init(c);
        // Outputs cannot be set.
        let x = [1.0];
        assert_eq!(fmi2SetReal(c, vr.as_ptr(), 1, x.as_ptr()), fmi2Status_fmi2Error);
        assert!(messages("seq").contains("variable F (Output) cannot be set"));
        assert_eq!(fmi2Reset(c), fmi2Status_fmi2OK);
        init(c);
        let vin = [loli_fmu::registry::damper::real::V];
        let nan = [f64::NAN];
        assert_eq!(fmi2SetReal(c, vin.as_ptr(), 1, nan.as_ptr()), fmi2Status_fmi2Error);
        assert!(messages("seq").contains("input v = NaN is not a finite number"));
        // After an error only reset or free are useful; doStep is refused.
        assert_eq!(fmi2DoStep(c, 0.0, 0.1, 0), fmi2Status_fmi2Error);
        assert_eq!(fmi2Reset(c), fmi2Status_fmi2OK);
        init(c);
        assert_eq!(fmi2DoStep(c, 0.0, -0.1, 0), fmi2Status_fmi2Error);
        assert!(messages("seq").contains("must be > 0"));
        fmi2FreeInstance(c);
    }
}

#[test]
fn percent_in_messages_is_escaped_for_printf_style_loggers() {
    let dir = tempfile::tempdir().unwrap();
    let c = instantiate("pct", DAMPER, &uri(&resources()));
    let vr = [loli_fmu::registry::damper::string::PARAMETER_FILE];
    let bad = dir.path().join("100%d_%s.json");
    let s = CString::new(bad.display().to_string()).unwrap();
    let ptrs = [s.as_ptr()];
    unsafe {
        assert_eq!(fmi2SetString(c, vr.as_ptr(), 1, ptrs.as_ptr()), fmi2Status_fmi2Error);
        fmi2FreeInstance(c);
    }
    assert!(messages("pct").contains("100%d_%s.json"), "{}", messages("pct"));
}

fn run_quarter_car(name: &str, steps: usize) -> Vec<f64> {
    let c = instantiate(name, QC, &uri(&resources()));
    assert!(!c.is_null(), "{}", messages(name));
    init(c);
    let vr = [loli_fmu::registry::quarter_car::real::Z2, loli_fmu::registry::quarter_car::real::F_D];
    let mut out = Vec::new();
    let mut v = [0.0; 2];
    unsafe {
        for k in 0..steps {
            assert_eq!(fmi2DoStep(c, k as f64 * 1e-3, 1e-3, 1), fmi2Status_fmi2OK);
            assert_eq!(fmi2GetReal(c, vr.as_ptr(), 2, v.as_mut_ptr()), fmi2Status_fmi2OK);
            out.extend_from_slice(&v);
        }
        assert_eq!(fmi2Terminate(c), fmi2Status_fmi2OK);
        fmi2FreeInstance(c);
    }
    out
}

#[test]
fn many_instances_in_threads_give_identical_results() {
    let reference = run_quarter_car("qc_ref", 300);
    let handles: Vec<_> = (0..4).map(|i| std::thread::spawn(move || run_quarter_car(&format!("qc_t{i}"), 300))).collect();
    for h in handles {
        assert_eq!(h.join().unwrap(), reference);
    }
    assert!(reference.iter().all(|v| v.is_finite()));
}

#[test]
fn fmu_state_round_trip_and_foreign_state_is_refused() {
    let c = instantiate("state", QC, &uri(&resources()));
    init(c);
    unsafe {
        let mut st: fmi2FMUstate = std::ptr::null_mut();
        // Saving at t = 0, before any step, works too.
        assert_eq!(fmi2GetFMUstate(c, &mut st), fmi2Status_fmi2OK);
        let mut size = 0usize;
        assert_eq!(fmi2SerializedFMUstateSize(c, st, &mut size), fmi2Status_fmi2OK);
        let mut buf = vec![0 as fmi2Byte; size];
        assert_eq!(fmi2SerializeFMUstate(c, st, buf.as_mut_ptr(), size), fmi2Status_fmi2OK);
        let mut st2: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2DeSerializeFMUstate(c, buf.as_ptr(), size, &mut st2), fmi2Status_fmi2OK);
        assert_eq!(fmi2SetFMUstate(c, st2), fmi2Status_fmi2OK);
        let junk = b"{\"format\": \"loli-fmu-state\", \"guid\": \"other\"}";
        let mut st3: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2DeSerializeFMUstate(c, junk.as_ptr() as *const fmi2Byte, junk.len(), &mut st3), fmi2Status_fmi2Error);
        assert!(messages("state").contains("belongs to another FMU"));
        fmi2FreeFMUstate(c, &mut st);
        fmi2FreeFMUstate(c, &mut st2);
        assert!(st.is_null());
        fmi2FreeInstance(c);
    }
}

#[test]
fn version_and_platform() {
    unsafe {
        assert_eq!(CStr::from_ptr(fmi2GetVersion()).to_str().unwrap(), "2.0");
        assert_eq!(CStr::from_ptr(fmi2GetTypesPlatform()).to_str().unwrap(), "default");
    }
}

/// The XML is the source of truth: every variable it declares is served by the model code.
#[test]
fn every_declared_variable_is_served() {
    use loli_fmu::registry::{Causality, Kind};
    for (guid, vars) in [(DAMPER, loli_fmu::registry::damper::VARIABLES), (QC, loli_fmu::registry::quarter_car::VARIABLES)] {
        let name = format!("all_{}", &guid[1..9]);
        let c = instantiate(&name, guid, &uri(&resources()));
        init(c);
        for v in vars {
            let vr = [v.vr];
            unsafe {
                let st = match v.kind {
                    Kind::Real => {
                        let mut x = [f64::NAN];
                        let s = fmi2GetReal(c, vr.as_ptr(), 1, x.as_mut_ptr());
                        assert!(x[0].is_finite(), "{}", v.name);
                        if let (Causality::Input, Some(start)) = (v.causality, v.start) {
                            assert_eq!(x[0], start.parse::<f64>().unwrap(), "{} start", v.name);
                        }
                        s
                    }
                    Kind::Integer => {
                        let mut x = [0];
                        fmi2GetInteger(c, vr.as_ptr(), 1, x.as_mut_ptr())
                    }
                    Kind::String => {
                        let mut p: [fmi2String; 1] = [std::ptr::null()];
                        let s = fmi2GetString(c, vr.as_ptr(), 1, p.as_mut_ptr());
                        assert_eq!(CStr::from_ptr(p[0]).to_str().unwrap(), v.start.unwrap());
                        s
                    }
                    Kind::Boolean => fmi2Status_fmi2OK,
                };
                assert_eq!(st, fmi2Status_fmi2OK, "{}: {}", v.name, messages(&name));
            }
        }
        unsafe { fmi2FreeInstance(c) };
    }
}

/// A corrupted (hand-edited) serialized state — no feature histories, or the inputs swapped —
/// is refused at fmi2DeSerializeFMUstate with the reason, and the instance keeps working.
#[test]
fn a_corrupted_state_is_refused_with_the_reason() {
    let c = instantiate("panic", DAMPER, &uri(&resources()));
    init(c);
    unsafe {
        let mut st: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(c, &mut st), fmi2Status_fmi2OK);
        let mut size = 0usize;
        fmi2SerializedFMUstateSize(c, st, &mut size);
        let mut buf = vec![0 as fmi2Byte; size];
        fmi2SerializeFMUstate(c, st, buf.as_mut_ptr(), size);
        let bytes: Vec<u8> = buf.iter().map(|b| *b as u8).collect();
        let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        let mut st2: fmi2FMUstate = std::ptr::null_mut();
        let mut refused = |edit: &dyn Fn(&mut serde_json::Value), why: &str| {
            let mut w = v.clone();
            edit(&mut w);
            let bad = serde_json::to_vec(&w).unwrap();
            assert_eq!(fmi2DeSerializeFMUstate(c, bad.as_ptr() as *const fmi2Byte, bad.len(), &mut st2), fmi2Status_fmi2Error);
            assert!(messages("panic").contains(why), "{why}: {}", messages("panic"));
            fmi2Reset(c);
        };
        refused(&|w| w["model"]["dyn"]["features"]["tstates"] = serde_json::json!([]), "feature histories for 2 inputs");
        refused(
            &|w| {
                let f = w["model"]["dyn"]["features"]["features"].as_array_mut().unwrap();
                f.swap(0, 1);
            },
            "the state is for the inputs [a, v], the damper has [v, a]",
        );
        refused(&|w| w["model"]["damper"]["params"]["local_models"][0]["weights"][0] = 1.0.into(), "fingerprint");
        refused(&|w| w["version"] = 1.into(), "format version 1, this FMU reads version 3");
        fmi2FreeFMUstate(c, &mut st);
        fmi2FreeInstance(c);
    }
}

#[test]
fn a_state_is_refused_by_an_instance_that_runs_another_damper() {
    let dir = tempfile::tempdir().unwrap();
    // the packed damper with one weight changed: another damper, another fingerprint
    let mut file: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(resources().join("damper.json")).unwrap()).unwrap();
    let w = file["local_models"][0]["weights"][0].as_f64().unwrap();
    file["local_models"][0]["weights"][0] = (w + 1.0).into();
    let other = dir.path().join("other.json");
    std::fs::write(&other, serde_json::to_string(&file).unwrap()).unwrap();
    let a = instantiate("fp_a", QC, &uri(&resources()));
    let b = instantiate("fp_b", QC, &uri(&resources()));
    let vr = [loli_fmu::registry::quarter_car::string::PARAMETER_FILE];
    let s = CString::new(other.display().to_string()).unwrap();
    unsafe {
        assert_eq!(fmi2SetString(b, vr.as_ptr(), 1, [s.as_ptr()].as_ptr()), fmi2Status_fmi2OK);
    }
    init(a);
    init(b);
    unsafe {
        let mut st: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(b, &mut st), fmi2Status_fmi2OK);
        assert_eq!(fmi2SetFMUstate(a, st), fmi2Status_fmi2Error);
        let m = messages("fp_a");
        assert!(m.contains("saved with the damper of fingerprint") && m.contains("this instance runs the damper of fingerprint"), "{m}");
        // its own state it takes back
        let mut own: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(b, &mut own), fmi2Status_fmi2OK);
        assert_eq!(fmi2SetFMUstate(b, own), fmi2Status_fmi2OK);
        fmi2FreeFMUstate(b, &mut st);
        fmi2FreeFMUstate(b, &mut own);
        fmi2FreeInstance(a);
        fmi2FreeInstance(b);
    }
}

#[test]
fn a_state_saved_by_the_other_interface_is_refused_naming_both() {
    let me = instantiate_me("me_state");
    let cs = instantiate("cs_state", QC, &uri(&resources()));
    init(me);
    init(cs);
    unsafe {
        let mut st: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(cs, &mut st), fmi2Status_fmi2OK);
        // the co-simulation state into Model Exchange, as the state and as its bytes
        assert_eq!(fmi2SetFMUstate(me, st), fmi2Status_fmi2Error);
        assert!(messages("me_state").contains("saved by a co-simulation instance, this one is Model Exchange"), "{}", messages("me_state"));
        let mut size = 0usize;
        assert_eq!(fmi2SerializedFMUstateSize(cs, st, &mut size), fmi2Status_fmi2OK);
        let mut buf = vec![0 as fmi2Byte; size];
        assert_eq!(fmi2SerializeFMUstate(cs, st, buf.as_mut_ptr(), size), fmi2Status_fmi2OK);
        let me2 = instantiate_me("me_state");
        init(me2);
        let mut st2: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2DeSerializeFMUstate(me2, buf.as_ptr(), size, &mut st2), fmi2Status_fmi2Error);
        // and the reverse: a Model Exchange state into co-simulation
        let mut sm: fmi2FMUstate = std::ptr::null_mut();
        let me3 = instantiate_me("me_state");
        init(me3);
        assert_eq!(fmi2GetFMUstate(me3, &mut sm), fmi2Status_fmi2OK);
        let cs2 = instantiate("cs_state2", QC, &uri(&resources()));
        init(cs2);
        assert_eq!(fmi2SetFMUstate(cs2, sm), fmi2Status_fmi2Error);
        assert!(messages("cs_state2").contains("saved by a Model Exchange instance, this one is co-simulation"));
        fmi2FreeFMUstate(cs, &mut st);
        fmi2FreeFMUstate(me3, &mut sm);
        for c in [me, cs, me2, me3, cs2] {
            fmi2FreeInstance(c);
        }
    }
}

#[test]
fn model_exchange_runs_its_own_call_sequence_and_refuses_the_other() {
    let c = instantiate_me("me_seq");
    assert!(!c.is_null());
    let nx = loli_fmu::registry::quarter_car::STATES.len();
    assert_eq!(nx, 6);
    unsafe {
        // legal before set-up, and it leaves the instance as it was
        let mut nominal = vec![0.0; nx];
        assert_eq!(fmi2GetNominalsOfContinuousStates(c, nominal.as_mut_ptr(), nx), fmi2Status_fmi2OK);
        assert_eq!(nominal, vec![1.0; nx]);
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), fmi2Status_fmi2OK);
        assert_eq!(fmi2EnterInitializationMode(c), fmi2Status_fmi2OK);
        assert_eq!(fmi2ExitInitializationMode(c), fmi2Status_fmi2OK);
        let mut info = std::mem::zeroed::<fmi2EventInfo>();
        assert_eq!(fmi2NewDiscreteStates(c, &mut info), fmi2Status_fmi2OK);
        assert_eq!(info.nextEventTimeDefined, 0, "a harmonic road has no time events");
        assert_eq!(fmi2EnterContinuousTimeMode(c), fmi2Status_fmi2OK);
        let mut x = vec![0.0; nx];
        assert_eq!(fmi2GetContinuousStates(c, x.as_mut_ptr(), nx), fmi2Status_fmi2OK);
        assert_eq!(x, vec![0.0; nx], "static equilibrium");
        // a quarter period on, the harmonic road has risen: the tyre pushes the wheel up
        assert_eq!(fmi2SetTime(c, 0.125), fmi2Status_fmi2OK);
        let mut dx = vec![0.0; nx];
        // the road's jump from rest drives the damper beyond its training box: the logger
        // gets a Warning, the call returns OK (PyFMI stops at any other status)
        assert_eq!(fmi2GetDerivatives(c, dx.as_mut_ptr(), nx), fmi2Status_fmi2OK);
        let m = messages("me_seq");
        assert!(m.lines().any(|l| l.starts_with("WARN") && l.contains("outside the training box")), "{m}");
        let z0 = 0.005 * (2.0 * std::f64::consts::PI * 2.0 * 0.125).sin();
        let vr = [loli_fmu::registry::quarter_car::real::Z1_DDOT];
        let mut z1dd = [0.0];
        assert_eq!(fmi2GetReal(c, vr.as_ptr(), 1, z1dd.as_mut_ptr()), fmi2Status_fmi2OK);
        assert_eq!(dx[2], z1dd[0]);
        assert!(dx[2] > 0.0 && z0 > 0.0);
        // a state set through fmi2SetReal is the state fmi2SetContinuousStates sets
        let z1 = [loli_fmu::registry::quarter_car::real::Z1];
        assert_eq!(fmi2SetReal(c, z1.as_ptr(), 1, [1e-3].as_ptr()), fmi2Status_fmi2OK);
        let mut by_vr = vec![0.0; nx];
        assert_eq!(fmi2GetContinuousStates(c, by_vr.as_mut_ptr(), nx), fmi2Status_fmi2OK);
        let i = loli_fmu::registry::quarter_car::STATES.iter().position(|s| s.0 == z1[0]).unwrap();
        let mut by_states = x.clone();
        by_states[i] = 1e-3;
        assert_eq!(by_vr, by_states);
        let mut dx_vr = vec![0.0; nx];
        assert_eq!(fmi2GetDerivatives(c, dx_vr.as_mut_ptr(), nx), fmi2Status_fmi2OK);
        assert_eq!(fmi2SetContinuousStates(c, by_states.as_ptr(), nx), fmi2Status_fmi2OK);
        let mut dx_states = vec![0.0; nx];
        assert_eq!(fmi2GetDerivatives(c, dx_states.as_mut_ptr(), nx), fmi2Status_fmi2OK);
        assert_eq!(dx_vr, dx_states);
        assert!(dx_vr[2] < dx[2], "raised by 1 mm, the wheel is pushed up less");
        assert_eq!(fmi2SetContinuousStates(c, x.as_ptr(), nx), fmi2Status_fmi2OK);
        let (mut enter, mut term) = (1, 1);
        assert_eq!(fmi2CompletedIntegratorStep(c, 1, &mut enter, &mut term), fmi2Status_fmi2OK);
        assert_eq!((enter, term), (0, 0));
        // the other interface's calls and a wrong state count are errors with a message
        assert_eq!(fmi2GetDerivatives(c, dx.as_mut_ptr(), 3), fmi2Status_fmi2Error);
        assert!(messages("me_seq").contains("nx = 3, but this model has 6 continuous states"));
        fmi2FreeInstance(c);
    }
    let c = instantiate_me("me_seq");
    init(c);
    unsafe {
        assert_eq!(fmi2DoStep(c, 0.0, 0.1, 0), fmi2Status_fmi2Error);
        assert!(messages("me_seq").contains("fmi2DoStep: Illegal call sequence: not allowed in state EventMode"));
        fmi2FreeInstance(c);
    }
    let cs = instantiate("cs_seq", QC, &uri(&resources()));
    init(cs);
    unsafe {
        assert_eq!(fmi2SetTime(cs, 0.1), fmi2Status_fmi2Error);
        assert!(messages("cs_seq").contains("fmi2SetTime: Illegal call sequence: not allowed in state StepComplete"));
        fmi2FreeInstance(cs);
    }
    // in co-simulation a state is an output like any other: not to be set
    let cs = instantiate("cs_state", QC, &uri(&resources()));
    init(cs);
    unsafe {
        let z1 = [loli_fmu::registry::quarter_car::real::Z1];
        assert_eq!(fmi2SetReal(cs, z1.as_ptr(), 1, [1e-3].as_ptr()), fmi2Status_fmi2Error);
        assert!(messages("cs_state").contains("variable z1 (Output) cannot be set"), "{}", messages("cs_state"));
        fmi2FreeInstance(cs);
    }
}

/// Before initialization parameters and inputs read their values (PyFMI users read them right
/// after `load_fmu`), an output is an error that names why, and a read leaves the instance
/// usable.
#[test]
fn parameters_and_inputs_are_readable_before_initialization() {
    use loli_fmu::registry::quarter_car::{integer, real, string};
    let c = instantiate("read0", QC, &uri(&resources()));
    unsafe {
        let (m, mut x) = ([real::M2, real::Z0], [0.0; 2]);
        assert_eq!(fmi2SetReal(c, m.as_ptr(), 1, [400.0].as_ptr()), fmi2Status_fmi2OK);
        assert_eq!(fmi2GetReal(c, m.as_ptr(), 2, x.as_mut_ptr()), fmi2Status_fmi2OK, "{}", messages("read0"));
        assert_eq!(x, [400.0, 0.0]);
        let (r, mut k) = ([integer::ROAD], [0]);
        assert_eq!(fmi2GetInteger(c, r.as_ptr(), 1, k.as_mut_ptr()), fmi2Status_fmi2OK);
        assert_eq!(k[0], 1, "the harmonic road, the start value");
        let (p, mut sp) = ([string::PARAMETER_FILE], [std::ptr::null::<std::ffi::c_char>()]);
        assert_eq!(fmi2GetString(c, p.as_ptr(), 1, sp.as_mut_ptr()), fmi2Status_fmi2OK);
        assert_eq!(CStr::from_ptr(sp[0]).to_str().unwrap(), "");
        // the run after the reads is the run without them
        init(c);
        assert_eq!(fmi2DoStep(c, 0.0, 0.01, 1), fmi2Status_fmi2OK, "{}", messages("read0"));
        fmi2FreeInstance(c);
        let c = instantiate("read1", QC, &uri(&resources()));
        let z1 = [real::Z1];
        assert_eq!(fmi2GetReal(c, z1.as_ptr(), 1, x.as_mut_ptr()), fmi2Status_fmi2Error);
        let m = messages("read1");
        assert!(m.contains("z1 (Output) has no value before initialization"), "{m}");
        fmi2FreeInstance(c);
    }
}

/// The same checks through the FMI 3.0 exports (one test binary for both APIs).
#[path = "c_api/fmi3.rs"]
mod fmi3;
