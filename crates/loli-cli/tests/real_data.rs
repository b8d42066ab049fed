//! The real MR damper record (tests/data, read through column mapping and unit options,
//! never edited): v reconstruction against the authors' velocity column, and the loop target.

use loli_cli::idloop::{run, LoopOptions, LoopOutcome};
use loli_cli::pipeline::Prepared;
use loli_cli::record::{read_csv, ColumnMap, Differentiator};
use loli_model::features::{Base, Feature, Transform};
use loli_model::params::Provenance;
use std::path::Path;
use std::path::PathBuf;

/// The loop and its report, as `loli loop` runs them.
fn run_loop(p: &Prepared, dir: &Path) -> (LoopOutcome, serde_json::Value) {
    let opts = LoopOptions::default();
    let o = run(p, None, &opts).unwrap();
    let j = loli_cli::report::loop_report::write(&o, p, None, &opts, Provenance::default(), dir, None).unwrap();
    (o, j)
}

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
    // As `loli loop` does: the window chosen by cross-validation first.
    let scan = loli_cli::window::choose(&r, &Prepared::new(&r, &Differentiator::default()).unwrap()).unwrap();
    let prep = Prepared::new(&r, &Differentiator { window_s: scan.window_ms * 1e-3, ..Default::default() }).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (mut rep, json) = run_loop(&prep, dir.path());
    let first = Feature::parse(&rep.effects[0].signal).unwrap();
    assert_eq!(first.base, Base::External("Y".into()));
    assert!(matches!(first.transform, Transform::Lowpass(t) if (0.001..0.03).contains(&t)));
    assert!(rep.baseline.nrmse_validation > 0.35, "{}", rep.baseline.nrmse_validation);
    // at the selection window: more than a fixed 21-model F(v, a, Y) reaches
    assert!(rep.final_model.nrmse_validation <= 0.115, "final validation NRMSE {}", rep.final_model.nrmse_validation);
    let at_selection = rep.final_model.nrmse_validation;
    // The yield of MR fluid: a velocity-sign term, by a time or a travel lag.
    assert!(rep.effects.iter().any(|e| e.signal.starts_with("vsign")), "{:?}", rep.effect_names());
    let size = &json["model_size"];
    assert!(size["chosen"].as_u64().unwrap() > 21, "{size}");
    // V and A echo the kinematics and are left out, not ranked as effects.
    let cands = json["candidates"].as_array().unwrap();
    let v = cands.iter().find(|c| c["signal"] == "V").unwrap();
    assert!(v["excluded"].as_str().unwrap_or("").contains("echoes"), "{v}");
    // The window chosen again for the final inputs, as `loli loop` does: by CV on the training
    // part only, and the test part (never seen) reaches the goal of 0.10.
    let opts = LoopOptions::default();
    let refit = loli_cli::idloop::rewindow_final(
        &mut rep,
        &opts,
        scan.window_ms,
        &loli_cli::window::GRID_MS,
        |ms| -> Result<_, Box<dyn std::error::Error>> {
            Ok((Prepared::new(&r, &Differentiator { window_s: ms * 1e-3, ..Default::default() })?, None))
        },
    )
    .unwrap();
    let w = rep.final_window.clone().expect("the final window is reported");
    let best = w.scan.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert_eq!(best.0, w.window_ms, "{w:?}");
    assert!(w.window_ms < scan.window_ms && refit.is_some(), "{w:?}");
    let final_test = rep.final_model.nrmse_validation;
    assert!(final_test <= 0.10 && final_test < at_selection, "final test NRMSE {final_test} (at the selection window {at_selection})");
}
