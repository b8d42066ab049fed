//! The real MR damper record (tests/data, read through column mapping and unit options,
//! never edited): v reconstruction against the authors' velocity column. The loop on it is
//! tested through `loli loop` itself (tests/python/test_loop_models_in_quarter_car.py), which
//! runs it once for its findings and for the quarter car.

use loli_cli::pipeline::Prepared;
use loli_cli::record::{read_csv, ColumnMap, Differentiator};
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
