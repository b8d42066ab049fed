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

/// Median of `reps` timings of training 21 models on (v, a) → F.
pub fn time_training(v: &[f64], a: &[f64], f: &[f64], reps: usize) -> f64 {
    let params = LolimotParams::new().max_models(21).check().unwrap();
    let ds = Dataset::new(vec!["v".into(), "a".into()], vec![v, a], f);
    let mut times: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            let fit = params.fit(&ds, None).unwrap();
            std::hint::black_box(fit.model().n_models());
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    times[times.len() / 2]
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
    println!("LOLIMOT, 2 inputs, 21 local models (median of 3; threads: {})", rayon::current_num_threads());
    for &n in &sizes {
        let s = time_training(&v[..n], &a[..n], &f[..n], 3);
        println!("  N = {n:>8}: {:.4} s  ({:.2} µs per sample)", s, s / n as f64 * 1e6);
        rows.push(serde_json::json!({"n": n, "seconds": s}));
    }
    let t50 = rows.iter().find(|r| r["n"] == 50_000).and_then(|r| r["seconds"].as_f64()).unwrap_or(f64::NAN);
    let first = &rows[0];
    let last = rows.last().unwrap();
    let scaling = (last["seconds"].as_f64().unwrap() / first["seconds"].as_f64().unwrap()).ln() / ((nmax as f64) / 10_000.0).ln();
    println!("  time ∝ N^{scaling:.2} from 10k to {nmax}");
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
            "training": rows, "training_seconds_50k": t50, "scaling_exponent": scaling,
            "threads": rayon::current_num_threads(), "quarter_car": qc_json,
        });
        crate::io::write_atomic(p, serde_json::to_string_pretty(&j)?.as_bytes())?;
    }
    Ok(())
}
