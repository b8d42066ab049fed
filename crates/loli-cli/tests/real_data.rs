//! The real MR damper record (tests/data, read through column mapping and unit options,
//! never edited): v reconstruction against the authors' velocity column, and the loop target.

use loli_cli::idloop::{run_with_window, LoopOptions};
use loli_cli::pipeline::Prepared;
use loli_cli::record::{read_csv, ColumnMap, Differentiator};
use loli_model::features::{Base, Feature, Transform};
use loli_model::params::Provenance;
use std::path::PathBuf;

/// The record: `$LOLI_MR_DATA`, or the repository's own copy in `tests/data/`.
/// Missing, the tests fail: a real-record test that passes on no data proves nothing.
fn record_path() -> PathBuf {
    let p = std::env::var_os("LOLI_MR_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/mr_damper_ranran_50.csv"));
    assert!(p.exists(), "the measured record is expected at {} (set LOLI_MR_DATA to its path)", p.display());
    p
}

fn map(fs: Option<f64>) -> ColumnMap {
    ColumnMap { time: "t".into(), length: "D".into(), force: "F".into(), length_scale: 0.01, force_scale: 1.0, fs }
}

#[test]
fn reads_the_rig_file_as_it_is_and_reconstructs_its_velocity() {
    let p = record_path();
    let r = read_csv(&p, &map(Some(3004.8))).unwrap();
    assert_eq!(r.len(), 74_068);
    assert_eq!(r.extra_names, vec!["A", "Y", "V"]);
    assert_eq!(r.skipped[0].0, "fs");
    // Without --fs the rate is estimated from the quantised time column.
    let r2 = read_csv(&p, &map(None)).unwrap();
    assert!((r2.fs - 3004.8).abs() < 0.5, "{}", r2.fs);
    let prep = Prepared::new(&r, &Differentiator::default()).unwrap();
    let v_ref: Vec<f64> = r.extra("V").unwrap().iter().map(|v| v * 0.01).collect();
    let nrmse = lolimot::nrmse(&v_ref, &prep.v);
    assert!(nrmse < 0.1, "velocity NRMSE against the authors' V column: {nrmse}");
}

#[test]
fn the_loop_finds_the_coil_voltage_through_a_lag_then_the_fluid_yield() {
    let p = record_path();
    let r = read_csv(&p, &map(Some(3004.8))).unwrap();
    // As `loli loop` does: the window chosen by cross-validation first, and chosen again by the
    // final stage for the final inputs (by CV on the training part only).
    let base = Prepared::new(&r, &Differentiator::default()).unwrap();
    let scan = loli_cli::window::choose(&r, &base).unwrap();
    let at = |ms: f64| Prepared::new(&r, &Differentiator { window_s: ms * 1e-3, ..Default::default() });
    let prep = at(scan.window_ms).unwrap();
    let opts = LoopOptions::default();
    let mut prepare = |ms: f64| -> Result<_, Box<dyn std::error::Error>> { Ok((at(ms)?, None)) };
    let (rep, refit) = run_with_window(&prep, None, &opts, Some((scan.window_ms, &mut prepare))).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let final_data = refit.as_ref().map(|(p, v)| (p, v.as_ref()));
    let json = loli_cli::report::loop_report::write(&rep, &prep, None, &opts, Provenance::default(), dir.path(), final_data).unwrap();
    let first = Feature::parse(&rep.effects[0].signal).unwrap();
    assert_eq!(first.base, Base::External("Y".into()));
    assert!(matches!(first.transform, Transform::Lowpass(t) if (0.001..0.03).contains(&t)));
    assert!(rep.baseline.nrmse_validation > 0.35, "{}", rep.baseline.nrmse_validation);
    // The yield of MR fluid: a velocity-sign term, by a time or a travel lag.
    assert!(rep.effects.iter().any(|e| e.signal.starts_with("vsign")), "{:?}", rep.effect_names());
    // V and A echo the kinematics and are left out, not ranked as effects.
    let cands = json["candidates"].as_array().unwrap();
    let v = cands.iter().find(|c| c["signal"] == "V").unwrap();
    assert!(v["excluded"].as_str().unwrap_or("").contains("echoes"), "{v}");
    // The final stage: a shorter window and more local models, accepted by the paired test,
    // and the test part (never seen) reaches the goal of 0.095.
    let w = rep.final_window.clone().expect("the final window is reported");
    let best = w.scan.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert_eq!(best.0, w.window_ms, "{w:?}");
    assert!(w.window_ms < scan.window_ms && refit.is_some(), "{w:?}");
    let fs = &rep.final_stage;
    assert!(fs.accepted && fs.models > 21, "{fs:?}");
    let after_last = rep.effects.last().unwrap().nrmse_test_after;
    let final_test = rep.final_model.nrmse_test;
    assert!(final_test <= 0.095 && final_test < after_last, "final test NRMSE {final_test} (after the last effect {after_last})");
    assert_eq!(json["final_stage"]["nrmse_test_after"].as_f64().unwrap(), final_test);
    for key in ["ranking", "acceptance", "final_stage", "total"] {
        assert!(json["seconds"][key].as_f64().unwrap() > 0.0, "{key}");
    }
}
