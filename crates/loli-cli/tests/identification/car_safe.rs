//! `--car-safe` on rig families: a damper the quarter car refuses at a wheel is made well-posed
//! there by construction, and what it costs on an unseen record is measured.

use loli_cli::coupling::{check, make_safe};
use loli_cli::pipeline::{train, Prepared, Split};
use loli_cli::record::{Differentiator, Record};
use loli_cli::rig::{self, Excitation, GasSpring, RigConfig, Valve};
use loli_model::features::Feature;
use loli_model::params::Damper;
use loli_model::quarter_car::{Guarantee, QcParams, QuarterCar, MIN_MARGIN};
use lolimot::LolimotParams;

fn prepared(cfg: &RigConfig, ex: Excitation, seed: u64) -> Prepared {
    let out = rig::simulate(&RigConfig { seed, ..cfg.clone() }, ex);
    let r = Record::uniform("rig", out.t, out.l, out.f, cfg.fs, vec![], vec![]);
    Prepared::new(&r, &Differentiator::default()).unwrap()
}

/// On rig families with other valves, compliances and noise, with and without a gas
/// spring: a large tree is refused at a wheel lighter than its proven one; made car-safe
/// there, it initializes with the box proven, at a stated cost on an unseen record. One test
/// per family, so that the harness spreads them over its threads.
#[test]
fn a_default_rig_damper_made_car_safe_initializes_at_the_stated_wheel_and_costs_little_on_unseen_data() {
    made_car_safe("default", RigConfig::default(), "v,a");
}

#[test]
fn a_soft_mount_linear_valve_damper_made_car_safe_initializes_at_the_stated_wheel_and_costs_little_on_unseen_data() {
    let soft = RigConfig { k_series: 0.3e6, valve: Valve::linear(3000.0), noise_length: 20e-6, noise_force: 10.0, ..Default::default() };
    made_car_safe("soft mount, linear valve", soft, "v,a");
}

#[test]
fn a_gas_spring_damper_made_car_safe_initializes_at_the_stated_wheel_and_costs_little_on_unseen_data() {
    let mut gas = RigConfig::default();
    gas.effects.gas = Some(GasSpring::default());
    made_car_safe("gas spring", gas, "v,a,l");
}

fn made_car_safe(name: &str, cfg: RigConfig, inputs: &str) {
    let features: Vec<Feature> = loli_cli::pipeline::parse_inputs(inputs).unwrap();
    let tr = prepared(&cfg, Excitation::Training, 1);
    let te = prepared(&cfg, Excitation::Random { duration: 20.0, v_rms: 0.15 }, 2);
    let split = Split::two(&tr, &te, &features);
    let params = LolimotParams::new().max_models(80).check().unwrap();
    let trained = train(&split, &features, &params, |_| {}).unwrap();
    let damper = trained.params_file(Default::default()).to_damper(std::path::Path::new("t")).unwrap();
    let c = check(&damper, Some(&split.train_x));
    // half the lightest proven wheel, at most the default wheel
    let m1 = c.min_wheel_mass_box.map_or(QcParams::default().m1, |m| (0.5 * m).min(QcParams::default().m1));
    let m2 = QcParams::default().m2;
    let car = |d: &Damper| QuarterCar::new(QcParams { m1, ..Default::default() }, d.clone());
    // the car refuses the damper as grown at that wheel (its proof is cached per masses,
    // so where m1 is the default this is the refusal `check` met)
    assert!(car(&damper).is_err(), "{name}: {c}");
    let (safe, report) =
        make_safe(&damper, &trained.fitted, (&split.train_x, &split.train_y), Some((&split.val_x, &split.val_y)), m1, m2).unwrap();
    // proven by the car itself at initialization, not by the report's word
    let qc = car(&safe).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert!(matches!(qc.guarantee(), Guarantee::Box), "{name}: {report}");
    let bound = qc.certificate().expect("a box proof").bound;
    assert!(bound > MIN_MARGIN && Some(bound) == report.margin_bound, "{name}: {bound} vs {report}");
    assert_eq!(report.models_after, safe.model.n_models());
    assert!(report.proofs >= 2 && report.models_after < report.models_before, "{name}: {report}");
    // the cost on the unseen record, computed here, not taken from the report
    let vx: Vec<&[f64]> = split.val_x.iter().map(|c| c.as_slice()).collect();
    let (before, after) = (
        lolimot::nrmse(&split.val_y, &lolimot::predict(&damper.model, &vx)),
        lolimot::nrmse(&split.val_y, &lolimot::predict(&safe.model, &vx)),
    );
    println!("{name}: m1 = {m1:.1} kg: {report}");
    assert!((report.nrmse_test_after.unwrap() - after).abs() < 1e-12 && (report.nrmse_test_before.unwrap() - before).abs() < 1e-12);
    assert!(after <= 1.5 * before + 0.005, "{name}: test NRMSE {before} → {after}");
    // a wheel so light that no affine damper the data allow is well-posed is refused,
    // with the figures
    match make_safe(&damper, &trained.fitted, (&split.train_x, &split.train_y), None, 1e-3, m2) {
        Err(e) => assert!(e.contains("cannot be made well-posed for m1 = 0.001 kg"), "{e}"),
        Ok((d, r)) => {
            // possible only if ∂F/∂a ≥ 0 everywhere in the tree kept: then the car agrees
            assert!(QuarterCar::new(QcParams { m1: 1e-3, ..Default::default() }, d).is_ok(), "{r}")
        }
    }
}
