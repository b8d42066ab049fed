//! The loop on a rig family the project's own rig is not (a soft top mount, k_s = 0.3 MN/m, a
//! linear valve, more noise): the effect switched on is found and named; the effect-free record
//! gives at most its own relaxation (compliance), never friction, position, thermal or control.
//! Thermal fade here is the test of the heat held against cooling: over a 40 s record the
//! soft family's oil cools noticeably, raw energy loses to time, and only `energy:leak(τ)`
//! names the effect thermal.

use loli_cli::idloop::{run, Kind, LoopOptions};
use loli_cli::pipeline::Prepared;
use loli_cli::record::{Differentiator, Record};
use loli_cli::rig::{self, Effects, Excitation, RigConfig, Valve};
use loli_cli::window;

fn record(effects: Effects) -> Prepared {
    let cfg = RigConfig {
        k_series: 0.3e6,
        valve: Valve::linear(3000.0),
        noise_length: 20e-6,
        noise_force: 10.0,
        effects,
        seed: 21,
        ..Default::default()
    };
    let out = rig::simulate(&cfg, Excitation::Random { duration: 40.0, v_rms: 0.15 });
    let names = out.columns.iter().map(|c| c.0.clone()).collect();
    let r = Record::uniform("rig", out.t, out.l, out.f, cfg.fs, names, out.columns.into_iter().map(|c| c.1).collect());
    // as `loli loop` does by default: the window chosen on the record
    let base = Prepared::new(&r, &Differentiator::default()).unwrap();
    let w = window::choose(&r, &base).unwrap();
    base.rewindow(&r, &Differentiator { window_s: w.window_ms * 1e-3, ..Default::default() }).unwrap()
}

/// The loop without its final stage: this family tests what the effects find and how much of
/// the error they cut; the final stage (a third of a loop's time) is tested in `idloop` and
/// `loop_excitations`.
fn effects_only() -> LoopOptions {
    LoopOptions { final_models_max: None, ..Default::default() }
}

/// The effects found (signal, kind, description) and the test NRMSE before and after them.
fn found(effects: Effects) -> (Vec<(String, Kind, String)>, f64, f64) {
    let o = run(&record(effects), None, &effects_only()).unwrap();
    (o.effects.iter().map(|e| (e.signal.clone(), e.kind, e.description.clone())).collect(), o.baseline.nrmse_test, o.final_model.nrmse_test)
}

/// The switched-on effect is found and cuts the error; the soft mount's own relaxation may
/// come first, a position effect is named by its shape in l. One test per effect, so that the
/// harness spreads the six loops over its threads.
fn names(name: &str, fx: Effects, kind: Kind, shape: &str) {
    let (effects, before, after) = found(fx);
    eprintln!("{name}: {effects:?}, test NRMSE {before:.4} -> {after:.4}");
    assert!(effects.iter().any(|e| e.1 == kind && e.2.contains(shape)), "{name}: {effects:?}");
    assert!(after < 0.7 * before, "{name}: {before} -> {after}");
}

#[test]
fn soft_mount_gas_spring_is_a_position_effect() {
    names("gas", Effects { gas: Some(Default::default()), ..Default::default() }, Kind::Position, "gas spring");
}

#[test]
fn soft_mount_end_stop_is_a_position_effect() {
    names("end stop", Effects { end_stop: Some(Default::default()), ..Default::default() }, Kind::Position, "end stop");
}

#[test]
fn soft_mount_semi_active_valve_is_control() {
    names("semi-active", Effects { semi_active: Some(Default::default()), ..Default::default() }, Kind::Control, "");
}

#[test]
fn soft_mount_thermal_fade_is_heat_held_against_cooling() {
    names("thermal", Effects { thermal: Some(Default::default()), ..Default::default() }, Kind::Thermal, "cooling with time constant");
}

#[test]
fn soft_mount_sensor_drift_is_a_drift() {
    names("sensor drift", Effects { sensor_drift: Some(5.0), ..Default::default() }, Kind::Drift, "");
}

#[test]
fn soft_mount_effect_free_record_gives_at_most_its_own_relaxation() {
    let o = run(&record(Effects::default()), None, &effects_only()).unwrap();
    for e in &o.effects {
        assert!(e.kind == Kind::Compliance, "effect-free: {} is {}", e.signal, e.kind);
    }
    eprintln!("effect-free: {:?}", o.effects.iter().map(|e| (e.signal.clone(), e.kind)).collect::<Vec<_>>());
}
