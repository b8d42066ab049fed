//! The identification loop on rig data whose effect it is not told: it must name the effect,
//! and cut the validation error; on effect-free data it must find nothing.

use loli_cli::idloop::{run, Kind, LoopOptions, LoopOutcome};
use loli_cli::pipeline::Prepared;
use loli_cli::record::{Differentiator, Record};
use loli_cli::rig::{self, Effects, Excitation, RigConfig};
use loli_model::features::{Base, Feature};
use loli_model::params::Provenance;
use std::path::Path;

/// The loop and its report, as `loli loop` runs them.
fn run_loop(p: &Prepared, dir: &Path) -> (LoopOutcome, serde_json::Value) {
    run_loop_with(p, dir, LoopOptions::default())
}

/// The loop without its final stage (`final_models_max: None`), for the tests that assert on
/// the effects alone: the final stage is a third of a loop's time, and it is tested by every
/// `check` here, by `loop_excitations` and on the measured record.
fn run_effects(p: &Prepared, dir: &Path) -> (LoopOutcome, serde_json::Value) {
    run_loop_with(p, dir, LoopOptions { final_models_max: None, ..Default::default() })
}

fn run_loop_with(p: &Prepared, dir: &Path, opts: LoopOptions) -> (LoopOutcome, serde_json::Value) {
    let o = run(p, None, &opts).unwrap();
    let j = loli_cli::report::loop_report::write(&o, p, None, &opts, Provenance::default(), dir, None).unwrap();
    (o, j)
}

fn record(effects: Effects, seed: u64) -> Prepared {
    let out = rig::simulate(&RigConfig { effects, seed, ..Default::default() }, Excitation::Random { duration: 40.0, v_rms: 0.15 });
    let names = out.columns.iter().map(|c| c.0.clone()).collect();
    let r = Record::uniform("rig", out.t, out.l, out.f, 1000.0, names, out.columns.into_iter().map(|c| c.1).collect());
    Prepared::new(&r, &Differentiator::default()).unwrap()
}

/// The test part's NRMSE, recomputed from the record: of the final model and of the model
/// after the last effect (independent of the figures the loop reports).
fn test_errors(o: &LoopOutcome, p: &Prepared) -> (f64, f64) {
    let opts = LoopOptions::default();
    let d = loli_cli::idloop::loop_data(p, None, &opts);
    let err = |t: &loli_cli::pipeline::Trained| {
        let sp = d.split(&t.features);
        let x: Vec<&[f64]> = sp.val_x.iter().map(|c| c.as_slice()).collect();
        lolimot::nrmse(&sp.val_y, &lolimot::predict(t.fitted.model(), &x))
    };
    (err(o.final_trained()), err(o.effects.last().unwrap().after()))
}

/// A region of what the `which` model ("baseline", "final") still misses, by its name's start.
fn region<'j>(json: &'j serde_json::Value, which: &str, name: &str) -> &'j serde_json::Value {
    let rs = json["misses"][which]["regions"].as_array().unwrap();
    rs.iter().find(|r| r["name"].as_str().unwrap().starts_with(name)).unwrap_or_else(|| panic!("{which}: no {name} in {rs:?}"))
}

/// The region where the `which` model's test error gathers most.
fn most<'j>(json: &'j serde_json::Value, which: &str) -> &'j str {
    let m = &json["misses"][which];
    m["regions"][m["most"].as_u64().unwrap() as usize]["name"].as_str().unwrap()
}

/// Runs the loop on a rig record with `effects`; returns the first effect's description and
/// the loop's JSON.
fn check(effects: Effects, expect: &[(Base, Kind)]) -> (String, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let p = record(effects, 3);
    let (rep, json) = run_loop(&p, dir.path());
    assert!(!rep.effects.is_empty(), "no effect found");
    let first = Feature::parse(&rep.effects[0].signal).unwrap();
    let expect_base = first.base.clone();
    assert!(
        expect.iter().any(|(b, k)| *b == first.base && *k == rep.effects[0].kind),
        "found {:?} ({})",
        rep.effect_names(),
        rep.effects[0].kind
    );
    // Accepted by statistics: significant after the correction, better in every fold.
    let e = &json["effects"][0];
    assert!(e["p_value"].as_f64().unwrap() < 0.05, "{e}");
    assert_eq!(e["folds_improved"], "5/5");
    assert!(e["nrmse_cv_after"].as_f64().unwrap() < e["nrmse_cv_before"].as_f64().unwrap());
    assert!(e["nrmse_test_after"].as_f64().unwrap() < e["nrmse_test_before"].as_f64().unwrap());
    // The test figures are the test part's: the final model's error recomputed there.
    let (final_test, after_last) = test_errors(&rep, &p);
    assert!((json["final"]["nrmse_test"].as_f64().unwrap() - final_test).abs() < 1e-9, "{final_test}");
    let last = rep.effects.last().unwrap();
    assert!((last.nrmse_test_after - after_last).abs() < 1e-9, "{after_last}");
    // What the final model still misses is its test residual: its RMS is the test NRMSE times
    // the test force's spread, and its regions' squared errors add up to it.
    let d = loli_cli::idloop::loop_data(&p, None, &LoopOptions::default());
    let y = d.split(&[]).val_y;
    let spread = (y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64 - (y.iter().sum::<f64>() / y.len() as f64).powi(2)).sqrt();
    let fin = &json["misses"]["final"];
    let rms = fin["residual_rms"].as_f64().unwrap();
    assert!((rms - final_test * spread).abs() < 1e-6 * rms, "{rms} against {}", final_test * spread);
    let in_time: f64 = fin["regions"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["group"] == "time")
        .map(|r| r["rms"].as_f64().unwrap().powi(2) * r["samples"].as_f64().unwrap())
        .sum();
    assert!((in_time / y.len() as f64 - rms * rms).abs() < 1e-6 * rms * rms, "{fin}");
    assert!(
        rep.final_model.nrmse_validation <= 0.5 * rep.baseline.nrmse_validation,
        "{} -> {}",
        rep.baseline.nrmse_validation,
        rep.final_model.nrmse_validation
    );
    // The final size: the smallest count within one standard error of the best, the standard
    // error recomputed from the folds' errors at the best count.
    let m = &json["model_size"];
    let scan: Vec<(u64, f64)> = m["scan"].as_array().unwrap().iter().map(|p| (p[0].as_u64().unwrap(), p[1].as_f64().unwrap())).collect();
    let folds: Vec<f64> = m["fold_mse_best"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let k = folds.len() as f64;
    let mu = folds.iter().sum::<f64>() / k;
    let se = (folds.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (k - 1.0) / k).sqrt();
    let var = m["force_variance"].as_f64().unwrap();
    let (best, e_best) = scan.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert_eq!(m["best"].as_u64().unwrap(), best);
    let thr = (e_best.powi(2) + se / var).sqrt();
    assert!((m["nrmse_threshold"].as_f64().unwrap() - thr).abs() < 1e-12 * thr, "{m}");
    let first_within = scan.iter().find(|p| p.1 <= thr).unwrap().0;
    assert_eq!(m["chosen"].as_u64().unwrap(), first_within, "{m}");
    // The final stage is accepted like an effect, or the model after the last effect stays.
    let fs = &json["final_stage"];
    let accepted = fs["accepted"].as_bool().unwrap();
    assert_eq!(
        accepted,
        fs["p_value"].as_f64().unwrap() < 0.05 && fs["nrmse_cv_after"].as_f64().unwrap() <= 0.97 * fs["nrmse_cv_before"].as_f64().unwrap(),
        "{fs}"
    );
    let n_final = rep.final_trained().fitted.model().n_models() as u64;
    assert_eq!(n_final, if accepted { first_within } else { 21 }, "{fs}");
    assert_eq!(fs["nrmse_test_before"], json["effects"][rep.effects.len() - 1]["nrmse_test_after"]);
    assert_eq!(fs["nrmse_test_after"], json["final"]["nrmse_test"]);
    // The report contract.
    let j = &json;
    for key in ["baseline", "candidates", "effects", "final", "params"] {
        assert!(!j[key].is_null(), "{key}");
    }
    assert_eq!(j["baseline"]["inputs"], serde_json::json!(["v", "a"]));
    let c = j["candidates"].as_array().unwrap();
    // Best first: the scored candidates by validation NRMSE, then the excluded ones.
    let scored: Vec<f64> = c.iter().take_while(|x| x["excluded"].is_null()).map(|x| x["nrmse_validation"].as_f64().unwrap()).collect();
    assert!(scored.windows(2).all(|w| w[0] <= w[1]));
    assert!(c[scored.len()..].iter().all(|x| !x["excluded"].is_null()));
    assert!(dir.path().join("report.md").exists() && dir.path().join("force_velocity.png").exists());
    // The final parameter file is a valid damper with the found input.
    let d = loli_model::params::Damper::load(std::path::Path::new(j["params"].as_str().unwrap())).unwrap();
    assert!(d.features.iter().any(|f| f.base == expect_base));
    (rep.effects[0].description.clone(), json)
}

#[test]
fn effect_free_data_yields_no_physical_effect_but_at_most_its_own_relaxation() {
    // The rig damper has a series compliance (k_s = 1 MN/m): its force lags the kinematics.
    // That may be found, as compliance; friction, position, thermal, drift or control may not.
    for seed in [3, 4] {
        let dir = tempfile::tempdir().unwrap();
        let (rep, json) = run_effects(&record(Effects::default(), seed), dir.path());
        for e in &rep.effects {
            assert!(e.kind == Kind::Compliance, "seed {seed}: {} is {}", e.signal, e.kind);
        }
        // it stopped for want of a significant effect, and names the tries that failed
        assert_eq!(json["stop"]["reason"], "not_significant", "{}", json["stop"]);
        let text = json["stop"]["text"].as_str().unwrap();
        let rounds = json["rounds"].as_array().unwrap();
        let failed: Vec<&str> = rounds.iter().rev().take_while(|r| r["accepted"] == false).map(|r| r["best"].as_str().unwrap()).collect();
        assert!(!failed.is_empty() && failed.iter().all(|b| text.contains(&format!("`{b}`"))), "{text}");
        if let Some(e) = rep.effects.iter().find(|e| e.signal.starts_with("vsign")) {
            assert!(e.description.contains("not friction"), "{}", e.description);
            assert_eq!(json["effects"][0]["competitor"]["kind"], "friction");
        }
    }
}

#[test]
fn gas_spring_is_traced_to_the_length() {
    let (d, _) = check(Effects { gas: Some(Default::default()), ..Default::default() }, &[(Base::L, Kind::Position)]);
    assert!(d.contains("gas spring (smooth in l)"), "{d}");
}

#[test]
fn end_stop_is_traced_to_the_length() {
    let (d, j) = check(Effects { end_stop: Some(Default::default()), ..Default::default() }, &[(Base::L, Kind::Position)]);
    assert!(d.contains("end stop (threshold-like in l)"), "{d}");
    // what F(v, a) missed gathered at the ends of the stroke, and the loop cut it there by
    // more than half
    assert!(most(&j, "baseline").starts_with("ends of the stroke"), "{}", j["misses"]["baseline"]);
    let (b, f) = (region(&j, "baseline", "ends")["rms"].as_f64().unwrap(), region(&j, "final", "ends")["rms"].as_f64().unwrap());
    assert!(f <= 0.5 * b, "ends of the stroke: {b} -> {f} N");
}

#[test]
fn thermal_fade_without_temperature_is_traced_to_the_dissipated_energy() {
    let (_, j) = check(Effects { thermal: Some(Default::default()), ..Default::default() }, &[(Base::Energy, Kind::Thermal)]);
    // the fade grows through the record: F(v, a) misses more late in the test part than early
    let (first, last) =
        (region(&j, "baseline", "first third")["rms"].as_f64().unwrap(), region(&j, "baseline", "last third")["rms"].as_f64().unwrap());
    assert!(last > first, "baseline: first third {first} N, last third {last} N");
}

#[test]
fn thermal_fade_with_a_temperature_column_is_traced_to_that_column() {
    // the measured temperature or the dissipated energy that heats the oil: the same physics
    check(
        Effects { thermal: Some(Default::default()), temperature_column: true, ..Default::default() },
        &[(Base::External("T_oil".into()), Kind::Temperature), (Base::Energy, Kind::Thermal)],
    );
}

/// The rivals of thermal fade: an offset that grows in time (force-sensor zero drift) is named
/// a drift, not thermal, though the dissipated heat grows through the record as time does.
#[test]
fn force_sensor_drift_is_a_drift_not_thermal_fade() {
    let (d, _) = check(Effects { sensor_drift: Some(5.0), ..Default::default() }, &[(Base::Time, Kind::Drift)]);
    assert!(d.contains("time fits significantly better than energy") || d.contains("is an offset"), "{d}");
}

// The semi-active damper (control column through a lag) is tested on this record through
// `loli loop` itself, once, by tests/python/test_improved_model_fmus.py, which runs the model
// it writes in both FMUs.

#[test]
fn a_column_that_echoes_the_velocity_cannot_win() {
    // Add a scaled, slightly noisy copy of the true velocity as a column.
    let mut p = record(Effects::default(), 5);
    let echo: Vec<f64> = p.v.iter().enumerate().map(|(k, v)| 100.0 * v + 0.01 * ((k * 7919 % 13) as f64 - 6.0)).collect();
    p.ext_names.push("V".into());
    p.ext.push(echo);
    let dir = tempfile::tempdir().unwrap();
    let (rep, json) = run_effects(&p, dir.path());
    assert!(!rep.effects.iter().any(|e| e.signal == "V"), "{:?}", rep.effect_names());
    let cands = json["candidates"].as_array().unwrap();
    let v = cands.iter().find(|c| c["signal"] == "V").unwrap();
    assert!(v["excluded"].as_str().unwrap().contains("echoes"));
}

/// A length sensor whose zero jumps by 4 mm at 40 % of a gas-spring record and stays there:
/// the screen flags the shifted stretch to the end as a `jump`, and the loop then finds what it
/// finds on the record cut off at the jump by hand, within 10 % of its test error.
#[test]
fn a_length_jump_to_the_end_costs_what_cutting_it_off_by_hand_costs() {
    let out = rig::simulate(
        &RigConfig { effects: Effects { gas: Some(Default::default()), ..Default::default() }, seed: 3, ..Default::default() },
        Excitation::Random { duration: 40.0, v_rms: 0.15 },
    );
    let at = 16_000;
    let mut jumped = out.l.clone();
    jumped[at..].iter_mut().for_each(|x| *x += 0.004);
    let prepared = |t: &[f64], l: &[f64], f: &[f64]| {
        Prepared::new(&Record::uniform("rig", t.to_vec(), l.to_vec(), f.to_vec(), 1000.0, vec![], vec![]), &Differentiator::default())
            .unwrap()
    };
    let faulty = prepared(&out.t, &jumped, &out.f);
    let flags: Vec<_> = faulty.quality.flags.iter().filter(|f| f.kind == "jump").collect();
    assert!(
        flags.len() == 1 && (flags[0].t_start - out.t[at]).abs() < 2e-3 && flags[0].t_end == out.t[out.t.len() - 1],
        "{:?}",
        faulty.quality.flags
    );
    let cut = prepared(&out.t[..at], &out.l[..at], &out.f[..at]);
    assert!(cut.quality.flags.is_empty(), "{:?}", cut.quality.flags);
    let dir = tempfile::tempdir().unwrap();
    // the effects alone (the final stage is tested elsewhere): both records alike
    let (a, _) = run_effects(&faulty, dir.path());
    let (b, _) = run_effects(&cut, dir.path());
    let kinds = |o: &LoopOutcome| o.effects.iter().map(|e| e.kind).collect::<Vec<Kind>>();
    assert_eq!(kinds(&a).first(), Some(&Kind::Position), "{:?}", kinds(&a));
    assert_eq!(kinds(&a), kinds(&b));
    let (ea, eb) = (a.final_stage.nrmse_test_after, b.final_stage.nrmse_test_after);
    assert!(ea.is_finite() && ea <= 1.1 * eb, "jumped {ea} against cut by hand {eb}");
}

/// The test part is the record's last 30 % in time: a stretch cut out of the record by hand
/// (its rows deleted, a gap in the stamps) leaves the split at the time it has on the whole
/// record, so the training part is the same whether the stretch is cut out or flagged and left
/// in; without gaps the split is the sample count's; stamps that jump far ahead (more time
/// missing than the samples cover: a logger's clock) leave the split to the sample count.
#[test]
fn the_test_part_starts_at_the_same_time_with_a_stretch_cut_out_by_hand() {
    let out = rig::simulate(&RigConfig { seed: 6, ..Default::default() }, Excitation::Random { duration: 40.0, v_rms: 0.15 });
    let n = out.t.len();
    let prepared = |keep: &dyn Fn(usize) -> bool, shift: &dyn Fn(usize) -> f64| {
        let rows: Vec<usize> = (0..n).filter(|&k| keep(k)).collect();
        let pick = |x: &[f64]| rows.iter().map(|&k| x[k]).collect::<Vec<f64>>();
        let mut r = Record::uniform(
            "rig",
            (0..rows.len()).map(|k| k as f64 / 1000.0).collect(),
            pick(&out.l),
            pick(&out.f),
            1000.0,
            vec![],
            vec![],
        );
        r.raw_t = rows.iter().map(|&k| out.t[k] + shift(k)).collect();
        (Prepared::new(&r, &Differentiator::default()).unwrap(), rows)
    };
    let fraction = LoopOptions::default().validation_fraction;
    let (whole, _) = prepared(&|_| true, &|_| 0.0);
    let at = loli_cli::idloop::training_end(&whole, fraction);
    assert_eq!(at, (0.7 * n as f64).round() as usize);
    // 0.8 s cut out of the test part, and out of the training part
    for cut in [33_000..33_800, 12_000..12_800] {
        let (p, rows) = prepared(&|k| !cut.contains(&k), &|_| 0.0);
        assert!(p.quality.flags.iter().any(|f| f.kind == "gap"), "{:?}", p.quality.flags);
        let s = loli_cli::idloop::training_end(&p, fraction);
        assert_eq!(rows[s], at, "cut {cut:?}: the test part starts at sample {} of the whole record, not {at}", rows[s]);
    }
    // a clock that jumps 1000 s ahead at 5 s: the samples split the record
    let (p, _) = prepared(&|_| true, &|k| if k >= 5000 { 1000.0 } else { 0.0 });
    assert_eq!(loli_cli::idloop::training_end(&p, fraction), at);
}
