//! `loli bench`: LOLIMOT training time against the number of samples, and the quarter car's
//! Newton-solved internal steps per second. Figures, not assertions: they go to the report.

use crate::features::{Base, Feature};
use crate::fmi2::instance::{Instance, Status};
use crate::fmu::quarter_car::QuarterCarFmu;
use crate::lolimot::{Dataset, LolimotParams};
use crate::pipeline::Prepared;
use crate::rig::{self, Excitation, RigConfig};
use crate::signal::{Differentiator, Record};
use anyhow::Result;
use std::path::Path;
use std::time::Instant;

/// Rig data of `n` samples (1 kHz, random excitation) as (v, a, F) columns.
pub fn damper_data(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let dur = n as f64 / 1000.0;
    let out = rig::simulate(&RigConfig { seed, ..Default::default() }, Excitation::Random { duration: dur, v_rms: 0.15 });
    let r = Record { path: "bench".into(), t: out.t, l: out.l, f: out.f, fs: 1000.0, extra_names: vec![], extra: vec![], skipped: vec![], notes: vec![] };
    let p = Prepared::new(&r, &Differentiator::default()).expect("long enough");
    let cols = p.columns(&[Feature::raw(Base::V), Feature::raw(Base::A)]);
    let mut it = cols.into_iter();
    let v = it.next().unwrap();
    let a = it.next().unwrap();
    let mut f = p.f;
    f.truncate(n);
    (v[..n].to_vec(), a[..n].to_vec(), f)
}

/// Timings of training 21 models on (v, a) → F for every prefix length in `sizes`, `reps(n)`
/// each. The sizes take turns, so a burst of load on the machine spreads over all of them
/// instead of spoiling one.
pub fn training_times(v: &[f64], a: &[f64], f: &[f64], sizes: &[usize], reps: impl Fn(usize) -> usize) -> Vec<Vec<f64>> {
    let params = LolimotParams::new().max_models(21).check().unwrap();
    let sets: Vec<Dataset> = sizes.iter().map(|&n| Dataset::new(vec!["v".into(), "a".into()], vec![&v[..n], &a[..n]], &f[..n])).collect();
    let mut times = vec![Vec::new(); sizes.len()];
    let most = sizes.iter().map(|&n| reps(n)).max().unwrap_or(0);
    for round in 0..most {
        for (i, ds) in sets.iter().enumerate() {
            if round < reps(sizes[i]) {
                let t = Instant::now();
                let fit = params.fit(ds, None).unwrap();
                std::hint::black_box(fit.model().n_models());
                times[i].push(t.elapsed().as_secs_f64());
            }
        }
    }
    times
}

/// (median, minimum).
fn median_min(t: &[f64]) -> (f64, f64) {
    let mut t = t.to_vec();
    t.sort_by(|a, b| a.total_cmp(b));
    (t[t.len() / 2], t[0])
}

/// Repetitions per size: many where a run is short and the machine's noise large, few where a
/// run takes seconds.
fn reps_for(n: usize) -> usize {
    match n {
        0..=100_000 => 11,
        100_001..=200_000 => 5,
        _ => 3,
    }
}

/// Least-squares slope of log t against log N: the exponent of t ∝ N^b.
pub fn scaling_exponent(points: &[(f64, f64)]) -> f64 {
    let m = points.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|(n, t)| (n.ln(), t.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / m, ly.iter().sum::<f64>() / m);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

/// Quarter car through the FMI instance: (internal steps per second, mean and max Newton
/// iterations per solve, local models).
pub fn time_quarter_car(resources: &Path, seconds: f64) -> Result<(f64, f64, usize, usize)> {
    let model = QuarterCarFmu::new(resources).map_err(anyhow::Error::msg)?;
    let mut inst = Instance::new(
        "bench".into(),
        crate::md::quarter_car::GUID,
        crate::md::quarter_car::VARIABLES,
        Box::new(model),
        Box::new(|_, _, m| eprintln!("{m}")),
        false,
    );
    inst.setup_experiment(0.0, None);
    inst.enter_initialization_mode();
    if inst.exit_initialization_mode() > Status::Warning {
        anyhow::bail!("quarter car did not initialize");
    }
    let h = 1e-3;
    let steps = (seconds / h) as usize;
    let t0 = Instant::now();
    for k in 0..steps {
        if inst.do_step(k as f64 * h, h) > Status::Warning {
            anyhow::bail!("step failed at {}", k as f64 * h);
        }
    }
    let el = t0.elapsed().as_secs_f64();
    let mut mean = [0.0];
    inst.get_real(&[crate::md::quarter_car::real::NEWTON_ITERATIONS_MEAN], &mut mean);
    let internal = seconds / 1e-4; // default internal step
    let damper = crate::params::Damper::load(&resources.join(crate::fmu::DEFAULT_PARAMS))?;
    Ok((internal / el, mean[0], max_iterations_seen(resources, seconds)?, damper.model.n_models()))
}

fn max_iterations_seen(resources: &Path, seconds: f64) -> Result<usize> {
    let damper = crate::params::Damper::load(&resources.join(crate::fmu::DEFAULT_PARAMS))?;
    let mut qc = crate::quarter_car::QuarterCar::new(Default::default(), damper)?;
    qc.advance(seconds)?;
    Ok(qc.state.max_iterations)
}

pub fn run(quick: bool, json: Option<&Path>) -> Result<()> {
    let sizes: Vec<usize> = if quick { vec![10_000, 20_000, 50_000, 100_000, 200_000] } else { vec![10_000, 20_000, 50_000, 100_000, 200_000, 500_000, 1_000_000] };
    let nmax = *sizes.last().unwrap();
    let (v, a, f) = damper_data(nmax, 7);
    let mut rows = Vec::new();
    println!("LOLIMOT, 2 inputs, 21 local models (threads: {})", rayon::current_num_threads());
    let mut points = Vec::new();
    for (&n, t) in sizes.iter().zip(training_times(&v, &a, &f, &sizes, reps_for)) {
        let (s, min) = median_min(&t);
        let reps = t.len();
        println!("  N = {n:>8}: median {s:.4} s, min {min:.4} s of {reps}  ({:.2} µs per sample)", s / n as f64 * 1e6);
        rows.push(serde_json::json!({"n": n, "seconds": s, "min_seconds": min, "repetitions": reps}));
        points.push((n as f64, s));
    }
    let at50 = |key: &str| rows.iter().find(|r| r["n"] == 50_000).and_then(|r| r[key].as_f64()).unwrap_or(f64::NAN);
    let (t50, t50_min) = (at50("seconds"), at50("min_seconds"));
    let scaling = scaling_exponent(&points);
    println!("  time ∝ N^{scaling:.2} (least squares over 10k to {nmax})");
    let res = Path::new(env!("CARGO_MANIFEST_DIR")).join("resources");
    let qc = time_quarter_car(&res, if quick { 5.0 } else { 20.0 });
    let qc_json = match &qc {
        Ok((sps, mean, max, m)) => {
            println!("quarter car ({m}-model damper): {:.3e} Newton-solved internal steps/s (each 4 RK4 stages), Newton iterations mean {mean:.2}, max {max}", sps);
            serde_json::json!({"internal_steps_per_second": sps, "newton_mean": mean, "newton_max": max, "local_models": m})
        }
        Err(e) => {
            println!("quarter car: {e}");
            serde_json::Value::Null
        }
    };
    if let Some(p) = json {
        let j = serde_json::json!({
            "training": rows, "training_seconds_50k": t50, "training_min_seconds_50k": t50_min, "scaling_exponent": scaling,
            "threads": rayon::current_num_threads(), "quarter_car": qc_json,
        });
        crate::io::write_atomic(p, serde_json::to_string_pretty(&j)?.as_bytes())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaling_exponent_recovers_a_power_law() {
        let pts: Vec<(f64, f64)> = [1e4, 3e4, 1e5, 1e6].iter().map(|&n: &f64| (n, 2e-7 * n.powf(1.12))).collect();
        assert!((scaling_exponent(&pts) - 1.12).abs() < 1e-12);
        // Noise at one end moves the fit less than it moves a two-point estimate.
        let mut noisy = pts.clone();
        noisy[0].1 *= 1.3;
        let two_point = (noisy[3].1 / noisy[0].1).ln() / (noisy[3].0 / noisy[0].0).ln();
        assert!((scaling_exponent(&noisy) - 1.12).abs() < (two_point - 1.12).abs());
    }
}
