//! The loop when the training and test excitations differ: trained on the seed's sweep
//! (harmonic blocks) and tested on a separate random record, and the reverse. For gas spring,
//! end stop, thermal fade and control, the final stage never makes the untouched test worse
//! than the model after the last accepted effect, and the effect switched on at least halves
//! the test error it targets. That error is the part the effect adds: the test NRMSE in excess
//! (root-sum-square) of the floor the same records without the effect leave to the baseline
//! F(v, a) — the rig's mount compliance, friction and noise, which no thermal input can
//! remove (on the sweep-trained thermal record the total error falls by 46 %, from 0.089 to
//! 0.048, against a floor near 0.04). The random record does not reach the end stop's travel,
//! so a random-trained loop cannot see it: there only the final stage is checked.

use loli_cli::idloop::{run, Kind, LoopOptions, LoopOutcome};
use loli_cli::pipeline::Prepared;
use loli_cli::record::{Differentiator, Record};
use loli_cli::rig::{self, Effects, Excitation, RigConfig};

fn record(effects: &Effects, excitation: Excitation, seed: u64) -> Prepared {
    let cfg = RigConfig { effects: *effects, seed, ..Default::default() };
    let out = rig::simulate(&cfg, excitation);
    let names = out.columns.iter().map(|c| c.0.clone()).collect();
    let r = Record::uniform("rig", out.t, out.l, out.f, cfg.fs, names, out.columns.into_iter().map(|c| c.1).collect());
    Prepared::new(&r, &Differentiator::default()).unwrap()
}

fn check(name: &str, fx: Effects, kind: Kind, sweep_trained: bool, cut: Option<f64>) -> LoopOutcome {
    let sweep = Excitation::Training;
    let random = Excitation::Random { duration: 30.0, v_rms: 0.15 };
    let (tr, te) = if sweep_trained { (sweep, random) } else { (random, sweep) };
    let (train, test) = (record(&fx, tr, 11), record(&fx, te, 12));
    let o = run(&train, Some(&test), &LoopOptions::default()).unwrap();
    let dir = if sweep_trained { "sweep-trained" } else { "random-trained" };
    let found: Vec<(String, Kind, f64, f64)> =
        o.effects.iter().map(|e| (e.signal.clone(), e.kind, e.nrmse_test_before, e.nrmse_test_after)).collect();
    eprintln!("{name}, {dir}: {found:?}; final stage {:?}", o.final_stage);
    let last = o.effects.last().map_or(o.baseline.nrmse_test, |e| e.nrmse_test_after);
    if let Some(cut) = cut {
        let e = o.effects.iter().find(|e| e.kind == kind).unwrap_or_else(|| panic!("{name}, {dir}: no {kind} effect in {found:?}"));
        // the same records without the effect, the baseline alone
        let (plain_tr, plain_te) = (record(&Effects::default(), tr, 11), record(&Effects::default(), te, 12));
        let only_baseline = LoopOptions { max_effects: 0, final_models_max: None, ..Default::default() };
        let floor = run(&plain_tr, Some(&plain_te), &only_baseline).unwrap().baseline.nrmse_test;
        let targeted = |e: f64| (e * e - floor * floor).max(0.0).sqrt();
        let (before, after) = (targeted(e.nrmse_test_before), targeted(e.nrmse_test_after));
        eprintln!("{name}, {dir}: floor {floor:.4}; the error {} targets {before:.4} -> {after:.4}", e.signal);
        assert!(floor < e.nrmse_test_before, "{name}, {dir}: the records without the effect are no better ({floor})");
        assert!(
            after <= cut * before,
            "{name}, {dir}: {} {} -> {} over the floor {floor}: targeted {before} -> {after}",
            e.signal,
            e.nrmse_test_before,
            e.nrmse_test_after
        );
    }
    assert!(
        o.final_model.nrmse_test <= last,
        "{name}, {dir}: final {} above the last effect's {last} ({:?})",
        o.final_model.nrmse_test,
        o.final_stage
    );
    o
}

macro_rules! family {
    ($test:ident, $name:expr, $fx:expr, $kind:expr, $sweep_cut:expr, $random_cut:expr) => {
        #[test]
        fn $test() {
            check($name, $fx, $kind, true, $sweep_cut);
            check($name, $fx, $kind, false, $random_cut);
        }
    };
}

family!(
    gas_spring_sweep_and_random,
    "gas spring",
    Effects { gas: Some(Default::default()), ..Default::default() },
    Kind::Position,
    Some(0.5),
    Some(0.5)
);
family!(
    end_stop_sweep_and_random,
    "end stop",
    Effects { end_stop: Some(Default::default()), ..Default::default() },
    Kind::Position,
    Some(0.5),
    None
);
family!(
    thermal_sweep_and_random,
    "thermal",
    Effects { thermal: Some(Default::default()), ..Default::default() },
    Kind::Thermal,
    Some(0.5),
    Some(0.5)
);
family!(
    control_sweep_and_random,
    "control",
    Effects { semi_active: Some(Default::default()), ..Default::default() },
    Kind::Control,
    Some(0.5),
    Some(0.5)
);
