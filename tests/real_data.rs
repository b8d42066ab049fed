//! The real MR damper record (../shared/data, read through column mapping and unit options,
//! never edited): v reconstruction against the authors' velocity column, and the loop target.

use loli::features::{Base, Feature};
use loli::idloop::{run, LoopOptions};
use loli::pipeline::Prepared;
use loli::signal::{read_csv, ColumnMap, Differentiator};
use std::path::PathBuf;

fn record_path() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/mr_damper_ranran_50.csv");
    if p.exists() {
        Some(p)
    } else {
        eprintln!("note: {} is not here; the real-record tests have nothing to read", p.display());
        None
    }
}

fn map(fs: Option<f64>) -> ColumnMap {
    ColumnMap { time: "t".into(), length: "D".into(), force: "F".into(), length_scale: 0.01, force_scale: 1.0, fs }
}

#[test]
fn reads_the_rig_file_as_it_is_and_reconstructs_its_velocity() {
    let Some(p) = record_path() else { return };
    let r = read_csv(&p, &map(Some(3004.8))).unwrap();
    assert_eq!(r.len(), 74_068);
    assert_eq!(r.extra_names, vec!["A", "Y", "V"]);
    assert_eq!(r.skipped[0].0, "fs");
    // Without --fs the rate is estimated from the quantised time column.
    let r2 = read_csv(&p, &map(None)).unwrap();
    assert!((r2.fs - 3004.8).abs() < 0.5, "{}", r2.fs);
    let prep = Prepared::new(&r, &Differentiator::default()).unwrap();
    let v_ref: Vec<f64> = r.extra("V").unwrap().iter().map(|v| v * 0.01).collect();
    let nrmse = loli::lolimot::nrmse(&v_ref, &prep.v);
    assert!(nrmse < 0.1, "velocity NRMSE against the authors' V column: {nrmse}");
}

#[test]
fn the_loop_finds_the_coil_voltage_through_a_lag_and_meets_the_target() {
    let Some(p) = record_path() else { return };
    let r = read_csv(&p, &map(Some(3004.8))).unwrap();
    let prep = Prepared::new(&r, &Differentiator::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let rep = run(&prep, None, &LoopOptions::default(), dir.path()).unwrap();
    let first = Feature::parse(&rep.effects[0]).unwrap();
    assert_eq!(first.base, Base::External("Y".into()));
    assert!(matches!(first.transform, loli::features::Transform::Lowpass(t) if (0.001..0.03).contains(&t)));
    assert!(rep.baseline_validation > 0.35, "{}", rep.baseline_validation);
    assert!(rep.final_validation <= 0.19, "final validation NRMSE {}", rep.final_validation);
    // V and A echo the kinematics and are left out, not ranked as effects.
    let cands = rep.json["candidates"].as_array().unwrap();
    let v = cands.iter().find(|c| c["signal"] == "V").unwrap();
    assert!(v["excluded"].as_str().unwrap_or("").contains("echoes"), "{v}");
}
