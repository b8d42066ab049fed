//! The exported FMI 3.0 C API called in-process, as a C master would: the same results as the
//! FMI 2.0 API, Model Exchange's call sequence, the stubs of undeclared capabilities, NULL
//! pointers, the value-reference space and saved states.

use fmi_sys::fmi3::*;
use loli_fmu::fmi3::*;
use std::collections::HashMap;
use std::ffi::{c_void, CStr, CString};
use std::sync::Mutex;

static LOG: Mutex<Vec<(usize, String)>> = Mutex::new(Vec::new());
/// The messages logged with status fmi3Warning.
static WARNED: Mutex<Vec<(usize, String)>> = Mutex::new(Vec::new());

/// The FMI 3.0 logger: the instance environment is the leaked name of the instance.
unsafe extern "C" fn log3(env: fmi3InstanceEnvironment, status: fmi3Status, _category: fmi3String, message: fmi3String) {
    let msg = unsafe { CStr::from_ptr(message) }.to_string_lossy().into_owned();
    if status == fmi3Status_fmi3Warning {
        WARNED.lock().unwrap().push((env as usize, msg.clone()));
    }
    LOG.lock().unwrap().push((env as usize, msg));
}

struct Inst {
    c: fmi3Instance,
    env: usize,
}

impl Inst {
    fn messages(&self) -> String {
        LOG.lock().unwrap().iter().filter(|(e, _)| *e == self.env).map(|(_, m)| m.clone()).collect::<Vec<_>>().join("\n")
    }
}

impl Drop for Inst {
    fn drop(&mut self) {
        unsafe { fmi3FreeInstance(self.c) };
    }
}

fn resources() -> String {
    format!("{}/resources/", env!("CARGO_MANIFEST_DIR"))
}

fn instantiate(name: &str, token: &str, me: bool) -> Inst {
    let env = Box::leak(CString::new(name).unwrap().into_boxed_c_str()).as_ptr() as *mut c_void;
    let (n, t, r) = (CString::new(name).unwrap(), CString::new(token).unwrap(), CString::new(resources()).unwrap());
    let c = unsafe {
        if me {
            fmi3InstantiateModelExchange(n.as_ptr(), t.as_ptr(), r.as_ptr(), false, true, env, Some(log3))
        } else {
            fmi3InstantiateCoSimulation(
                n.as_ptr(),
                t.as_ptr(),
                r.as_ptr(),
                false,
                true,
                false,
                false,
                std::ptr::null(),
                0,
                env,
                Some(log3),
                None,
            )
        }
    };
    Inst { c, env: env as usize }
}

/// FMI 3.0 value references by name: 1-based positions in ModelVariables, 0 is time.
fn vr3(model: &loli_fmu::registry::ModelInfo) -> HashMap<&'static str, u32> {
    model.variables.iter().enumerate().map(|(k, v)| (v.name, k as u32 + 1)).collect()
}

fn model(id: &str) -> &'static loli_fmu::registry::ModelInfo {
    loli_fmu::registry::MODELS.iter().find(|m| m.id == id).unwrap()
}

const QC: &str = loli_fmu::registry::quarter_car::GUID;
const DAMPER: &str = loli_fmu::registry::damper::GUID;
const OK: fmi3Status = fmi3Status_fmi3OK;
const ERROR: fmi3Status = fmi3Status_fmi3Error;

fn init(i: &Inst) {
    unsafe {
        assert_eq!(fmi3EnterInitializationMode(i.c, false, 0.0, 0.0, false, 0.0), OK, "{}", i.messages());
        assert_eq!(fmi3ExitInitializationMode(i.c), OK, "{}", i.messages());
    }
}

/// An input beyond the training box: the logger gets a Warning once, the calls return OK
/// (PyFMI raises on any other status).
#[test]
fn an_extrapolating_input_is_a_logged_warning_and_the_call_is_ok() {
    let dm = model("damper");
    let i = instantiate("warn3", DAMPER, false);
    init(&i);
    let (v, f) = ([vr3(dm)["v"]], [vr3(dm)["F"]]);
    let mut out = [f64::NAN];
    unsafe {
        for k in 0..3 {
            assert_eq!(fmi3SetFloat64(i.c, v.as_ptr(), 1, [50.0 + k as f64].as_ptr(), 1), OK);
            assert_eq!(fmi3GetFloat64(i.c, f.as_ptr(), 1, out.as_mut_ptr(), 1), OK, "{}", i.messages());
            assert!(out[0].is_finite());
        }
    }
    let warned: Vec<String> = WARNED.lock().unwrap().iter().filter(|(e, _)| *e == i.env).map(|(_, m)| m.clone()).collect();
    assert!(warned.len() == 1 && warned[0].contains("outside the training box"), "{warned:?}");
}

#[test]
fn fmi3_co_simulation_is_fmi2_co_simulation_bit_for_bit() {
    use loli_fmu::fmi2 as f2;
    let qc = model("quarter_car");
    let names = ["z1", "z2", "l_ddot", "F_d", "E_damper", "W_road", "wellposedness_margin"];
    let v3: Vec<u32> = names.iter().map(|n| vr3(qc)[n]).collect();
    let v2: Vec<u32> = names.iter().map(|n| qc.variables.iter().find(|v| v.name == *n).unwrap().vr).collect();
    let i = instantiate("cs3", QC, false);
    assert!(!i.c.is_null(), "{}", i.messages());
    init(&i);
    let c2 = super::instantiate("cs2", QC, &super::uri(&super::resources()));
    super::init(c2);
    let (mut a, mut b) = (vec![0.0; names.len()], vec![0.0; names.len()]);
    let h = 1e-3;
    for k in 0..500 {
        let t = k as f64 * h;
        let (mut event, mut terminate, mut early, mut last) = (true, true, true, 0.0);
        unsafe {
            assert_eq!(fmi3DoStep(i.c, t, h, true, &mut event, &mut terminate, &mut early, &mut last), OK);
            assert_eq!(f2::fmi2DoStep(c2, t, h, 1), 0);
            assert_eq!(fmi3GetFloat64(i.c, v3.as_ptr(), v3.len(), a.as_mut_ptr(), a.len()), OK);
            assert_eq!(f2::fmi2GetReal(c2, v2.as_ptr(), v2.len(), b.as_mut_ptr()), 0);
            let (t_vr, mut now) = ([TIME_VR], [0.0]);
            assert_eq!(fmi3GetFloat64(i.c, t_vr.as_ptr(), 1, now.as_mut_ptr(), 1), OK);
            assert!((now[0] - (t + h)).abs() < 1e-12 && (last - (t + h)).abs() < 1e-12);
        }
        assert!(!event && !terminate && !early);
        assert_eq!(a, b, "t = {t}");
    }
    assert!(a[1].abs() > 1e-5, "the body moved: z2 = {}", a[1]);
    unsafe { f2::fmi2FreeInstance(c2) };
}

#[test]
fn model_exchange_call_sequence_and_derivatives() {
    let qc = model("quarter_car");
    let v = vr3(qc);
    let i = instantiate("me3", QC, true);
    unsafe {
        let (mut event, mut term, mut last) = (false, false, 0.0);
        let mut early = false;
        // a Model Exchange instance does not step
        assert_eq!(fmi3DoStep(i.c, 0.0, 1e-3, true, &mut event, &mut term, &mut early, &mut last), ERROR);
        assert!(i.messages().contains("fmi3DoStep: Illegal call sequence"), "{}", i.messages());
        assert_eq!(fmi3Reset(i.c), OK);
        init(&i);
        let (mut need, mut terminate, mut nominals, mut values, mut defined, mut next) = (true, true, true, true, true, 1.0);
        assert_eq!(fmi3UpdateDiscreteStates(i.c, &mut need, &mut terminate, &mut nominals, &mut values, &mut defined, &mut next), OK);
        assert!(!need && !terminate && !nominals && !values && !defined, "the harmonic road has no time events");
        assert_eq!(fmi3EnterContinuousTimeMode(i.c), OK);
        let mut nx = 0usize;
        assert_eq!(fmi3GetNumberOfContinuousStates(i.c, &mut nx), OK);
        assert_eq!(nx, qc.states.len());
        let mut ni = 7usize;
        assert_eq!(fmi3GetNumberOfEventIndicators(i.c, &mut ni), OK);
        assert_eq!(ni, 0);
        let x = vec![0.001, -0.002, 0.01, 0.003, 0.0, 0.0];
        assert_eq!(x.len(), nx);
        assert_eq!(fmi3SetTime(i.c, 0.05), OK);
        assert_eq!(fmi3SetContinuousStates(i.c, x.as_ptr(), nx), OK);
        let mut dx = vec![0.0; nx];
        assert_eq!(fmi3GetContinuousStateDerivatives(i.c, dx.as_mut_ptr(), nx), OK);
        // the derivatives are the variables the model structure names as such
        let ders: Vec<u32> = qc
            .states
            .iter()
            .map(|&(_, d)| qc.variables.iter().position(|w| w.kind == loli_fmu::registry::Kind::Real && w.vr == d).unwrap() as u32 + 1)
            .collect();
        let mut via_get = vec![0.0; nx];
        assert_eq!(fmi3GetFloat64(i.c, ders.as_ptr(), nx, via_get.as_mut_ptr(), nx), OK);
        assert_eq!(dx, via_get);
        assert_eq!(dx[0], x[2], "der(z1) = z1_dot");
        let mut back = vec![0.0; nx];
        assert_eq!(fmi3GetContinuousStates(i.c, back.as_mut_ptr(), nx), OK);
        assert_eq!(back, x);
        // the wrong count is an error that says so
        assert_eq!(fmi3GetContinuousStateDerivatives(i.c, dx.as_mut_ptr(), 3), ERROR);
        assert!(i.messages().contains("nx = 3, but this model has 6 continuous states"), "{}", i.messages());
        let _ = v;
    }
}

#[test]
fn value_references_types_and_counts_are_checked() {
    let d = model("damper");
    let v = vr3(d);
    let i = instantiate("vr3", DAMPER, false);
    init(&i);
    unsafe {
        let mut x = [0.0; 2];
        let bad = [v["v"], 999];
        assert_eq!(fmi3GetFloat64(i.c, bad.as_ptr(), 2, x.as_mut_ptr(), 2), ERROR);
        assert!(i.messages().contains("fmi3GetFloat64: no variable with value reference 999"), "{}", i.messages());
    }
    let i = instantiate("vr3b", DAMPER, false);
    init(&i);
    unsafe {
        let (mut x, vrs) = ([0.0; 1], [v["v"], v["a"]]);
        assert_eq!(fmi3GetFloat64(i.c, vrs.as_ptr(), 2, x.as_mut_ptr(), 1), ERROR);
        assert!(i.messages().contains("nValues = 1 but nValueReferences = 2"), "{}", i.messages());
    }
    let i = instantiate("vr3c", DAMPER, false);
    init(&i);
    unsafe {
        let mut k = [0i32];
        let fp = [v["damper_fingerprint"]];
        assert_eq!(fmi3GetInt32(i.c, fp.as_ptr(), 1, k.as_mut_ptr(), 1), OK);
        assert!(k[0] > 0);
        let mut e = [0i64];
        let choice = [v["damper"]];
        assert_eq!(fmi3GetInt64(i.c, choice.as_ptr(), 1, e.as_mut_ptr(), 1), OK);
        assert_eq!(e[0], 1, "the packed default damper");
        // an Enumeration is not an Int32
        assert_eq!(fmi3GetInt32(i.c, choice.as_ptr(), 1, k.as_mut_ptr(), 1), ERROR);
        assert!(i.messages().contains("is damper (Enumeration (Int64)), not a Int32 variable"), "{}", i.messages());
    }
    // types the FMU has none of: fine for none, an error otherwise; NULL out-pointers are errors
    let i = instantiate("vr3d", DAMPER, false);
    init(&i);
    unsafe {
        let mut f = [0.0f32];
        assert_eq!(fmi3GetFloat32(i.c, std::ptr::null(), 0, f.as_mut_ptr(), 0), OK);
        let one = [v["v"]];
        assert_eq!(fmi3GetFloat32(i.c, one.as_ptr(), 1, f.as_mut_ptr(), 1), ERROR);
        assert!(i.messages().contains("this FMU has no Float32 variables; value reference 1 is v (Float64)"), "{}", i.messages());
    }
    let i = instantiate("vr3e", DAMPER, false);
    unsafe {
        let (out, mut x) = ([v["F"]], [0.0]);
        assert_eq!(fmi3GetFloat64(i.c, out.as_ptr(), 1, x.as_mut_ptr(), 1), ERROR, "Instantiated: an output is not yet readable");
        assert!(i.messages().contains("F (Output) has no value before initialization"), "{}", i.messages());
        assert_eq!(fmi3Reset(i.c), OK);
        let one = [v["v"]];
        assert_eq!(fmi3GetFloat64(i.c, one.as_ptr(), 1, x.as_mut_ptr(), 1), OK, "Instantiated: an input reads its start");
        assert_eq!(x[0], 0.0);
        init(&i);
        assert_eq!(fmi3GetFloat64(i.c, one.as_ptr(), 1, std::ptr::null_mut(), 1), ERROR);
        assert!(i.messages().contains("NULL"), "{}", i.messages());
        assert_eq!(fmi3GetFloat64(std::ptr::null_mut(), one.as_ptr(), 1, std::ptr::null_mut(), 1), ERROR);
    }
}

#[test]
fn undeclared_capabilities_are_errors_with_a_reason_and_bad_instantiation_is_null() {
    let i = instantiate("stubs", DAMPER, false);
    init(&i);
    unsafe {
        assert_eq!(fmi3EnterConfigurationMode(i.c), ERROR);
        assert!(i.messages().contains("fmi3EnterConfigurationMode: this FMU has no structural parameters"), "{}", i.messages());
    }
    let i = instantiate("stubs2", DAMPER, false);
    unsafe {
        let mut clk = [false];
        let vrs = [1u32];
        assert_eq!(fmi3GetClock(i.c, vrs.as_ptr(), 1, clk.as_mut_ptr()), ERROR);
        assert!(i.messages().contains("no clocks"));
        assert_eq!(CStr::from_ptr(fmi3GetVersion()).to_str().unwrap(), "3.0");
    }
    let bad = instantiate("bad_token", "{nope}", false);
    assert!(bad.c.is_null());
    assert!(bad.messages().contains("instantiationToken '{nope}' does not match"), "{}", bad.messages());
    let se = unsafe {
        let n = CString::new("se").unwrap();
        let t = CString::new(DAMPER).unwrap();
        let r = CString::new(resources()).unwrap();
        fmi3InstantiateScheduledExecution(
            n.as_ptr(),
            t.as_ptr(),
            r.as_ptr(),
            false,
            false,
            std::ptr::null_mut(),
            Some(log3),
            None,
            None,
            None,
        )
    };
    assert!(se.is_null());
}

#[test]
fn a_serialized_state_restores_and_a_foreign_one_is_refused() {
    let i = instantiate("st3", QC, false);
    init(&i);
    let z2 = [vr3(model("quarter_car"))["z2"]];
    let run = |from: usize, n: usize| -> Vec<f64> {
        let mut out = Vec::new();
        for k in from..from + n {
            let (mut e, mut t, mut r, mut l) = (false, false, false, 0.0);
            let mut x = [0.0];
            unsafe {
                assert_eq!(fmi3DoStep(i.c, k as f64 * 1e-3, 1e-3, false, &mut e, &mut t, &mut r, &mut l), OK);
                assert_eq!(fmi3GetFloat64(i.c, z2.as_ptr(), 1, x.as_mut_ptr(), 1), OK);
            }
            out.push(x[0]);
        }
        out
    };
    run(0, 100);
    unsafe {
        let mut st: fmi3FMUState = std::ptr::null_mut();
        assert_eq!(fmi3GetFMUState(i.c, &mut st), OK);
        let mut size = 0;
        assert_eq!(fmi3SerializedFMUStateSize(i.c, st, &mut size), OK);
        let mut buf = vec![0u8; size];
        assert_eq!(fmi3SerializeFMUState(i.c, st, buf.as_mut_ptr(), size), OK);
        let first = run(100, 50);
        let mut st2: fmi3FMUState = std::ptr::null_mut();
        assert_eq!(fmi3DeserializeFMUState(i.c, buf.as_ptr(), size, &mut st2), OK);
        assert_eq!(fmi3SetFMUState(i.c, st2), OK);
        assert_eq!(run(100, 50), first);
        let junk = b"{\"format\": \"loli-fmu-state\", \"guid\": \"other\"}";
        let mut st3: fmi3FMUState = std::ptr::null_mut();
        assert_eq!(fmi3DeserializeFMUState(i.c, junk.as_ptr(), junk.len(), &mut st3), ERROR);
        assert!(i.messages().contains("fmi3DeserializeFMUState: the serialized state belongs to another FMU"), "{}", i.messages());
        fmi3FreeFMUState(i.c, &mut st);
        fmi3FreeFMUState(i.c, &mut st2);
        assert!(st.is_null() && st2.is_null());
    }
}
