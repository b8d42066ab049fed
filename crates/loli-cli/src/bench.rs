//! `loli bench`: LOLIMOT training time against the number of samples, and the quarter car's
//! Newton-solved internal steps per second. Figures, not assertions: they go to the report.

use crate::pipeline::Prepared;
use crate::record::{Differentiator, Record};
use crate::rig::{self, Excitation, RigConfig};
use loli_fmu::fmi2::instance::{Instance, Status};
use loli_fmu::fmu::{quarter_car::QuarterCarFmu, FmuError, DEFAULT_PARAMS};
use loli_fmu::registry;
use loli_model::features::{Base, Feature};
use loli_model::model::{LocalModel, LoliModel};
use loli_model::params::{Damper, ParamsError};
use loli_model::quarter_car::{Guarantee, Integrator, QcError, QcParams, QuarterCar, CERTIFY_BUDGET, EDAMP, MIN_MARGIN, WROAD, Z1, Z2};
use loli_model::wellposed;
use lolimot::{Dataset, LolimotParams};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum BenchError {
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error(transparent)]
    QuarterCar(#[from] QcError),
    #[error(transparent)]
    Fmu(#[from] FmuError),
    #[error("the quarter car did not initialize")]
    Init,
    #[error("the quarter-car step at t = {0} s failed")]
    Step(f64),
}

/// The quarter car's speed through the FMI instance.
#[derive(Debug, Clone, Serialize)]
pub struct QuarterCarTiming {
    pub internal_steps_per_second: f64,
    pub newton_mean: f64,
    pub newton_max: usize,
    pub local_models: usize,
}

/// One training size: median and fastest of its repetitions.
#[derive(Debug, Clone, Serialize)]
pub struct TrainingRow {
    pub n: usize,
    pub seconds: f64,
    pub min_seconds: f64,
    pub repetitions: usize,
}

/// The well-posedness proof's time for one model size.
#[derive(Debug, Clone, Serialize)]
pub struct CertifyRow {
    pub models: usize,
    pub seconds: f64,
    pub boxes: usize,
    pub bound: f64,
}

/// A LOLIMOT-like partition of the (v, a) box into `m` rectangles (always halving the largest
/// along its longer side), each with the tangent model of a smooth digressive damper
/// F = 1500·tanh(v/0.3 m/s) − 3 kg·a: a synthetic damper of any size for timing the proof.
pub fn synthetic_damper(m: usize) -> LoliModel {
    let (lo, hi) = ([-1.5, -100.0], [1.5, 100.0]);
    let mut rects = vec![([0.0, 0.0], [1.0, 1.0])];
    while rects.len() < m {
        let k = (0..rects.len())
            .max_by(|&x, &y| {
                let area = |r: &([f64; 2], [f64; 2])| (r.1[0] - r.0[0]) * (r.1[1] - r.0[1]);
                area(&rects[x]).total_cmp(&area(&rects[y])).then(y.cmp(&x))
            })
            .unwrap();
        let (l, h) = rects.swap_remove(k);
        let j = if h[0] - l[0] >= h[1] - l[1] { 0 } else { 1 };
        let mid = 0.5 * (l[j] + h[j]);
        let (mut h1, mut l2) = (h, l);
        h1[j] = mid;
        l2[j] = mid;
        rects.push((l, h1));
        rects.push((l2, h));
    }
    let locals = rects
        .iter()
        .map(|(l, h)| {
            let c = [0.5 * (l[0] + h[0]), 0.5 * (l[1] + h[1])];
            let v = lo[0] + (hi[0] - lo[0]) * c[0];
            let a = lo[1] + (hi[1] - lo[1]) * c[1];
            // Tangent plane at the centre, in scaled coordinates.
            let (f, dfdv) = (1500.0 * (v / 0.3).tanh(), 1500.0 / 0.3 / (v / 0.3).cosh().powi(2));
            let dfda = -3.0;
            let (wv, wa) = (dfdv * (hi[0] - lo[0]), dfda * (hi[1] - lo[1]));
            LocalModel {
                centre: c.to_vec(),
                sigma: vec![(h[0] - l[0]) / 3.0, (h[1] - l[1]) / 3.0],
                weights: vec![f + dfda * a - wv * c[0] - wa * c[1], wv, wa],
            }
        })
        .collect();
    LoliModel::new(lo.to_vec(), hi.to_vec(), locals).expect("a valid synthetic model")
}

/// Time of the well-posedness proof (40 kg wheel, 300 kg body) against the number of models.
pub fn certify_times(sizes: &[usize]) -> Vec<CertifyRow> {
    let mu = 1.0 / 40.0 + 1.0 / 300.0;
    sizes
        .iter()
        .map(|&m| {
            let model = synthetic_damper(m);
            let t = Instant::now();
            let c = wellposed::certify(&model, 1, mu, MIN_MARGIN, CERTIFY_BUDGET);
            CertifyRow { models: m, seconds: t.elapsed().as_secs_f64(), boxes: c.boxes, bound: c.bound }
        })
        .collect()
}

/// The quarter car with a damper of `inputs` inputs and `models` local models: what its
/// initialization costs, which guarantee holds, and the wall time per simulated second.
#[derive(Debug, Clone, Serialize)]
pub struct ScalingRow {
    pub inputs: usize,
    pub models: usize,
    pub init_seconds: f64,
    /// "box" (proven over the whole box at initialization) or "per solve"
    pub guarantee: String,
    /// wall seconds per simulated second (default road, 1 ms communication steps)
    pub seconds_per_simulated_second: f64,
    /// against the 2-input, 21-model damper of the same table
    pub ratio_to_smallest: f64,
    /// the per-solve certificate's share of the run's wall time (0 under the box guarantee)
    pub certificate_share: f64,
    pub solves: u64,
    /// blended models on the acceleration's line, the most of any solve (per solve only)
    pub line_models: usize,
}

/// The inputs of the scaling dampers, in order: v and a, then memory inputs (so that from
/// four inputs on the box proof meets combinations no trajectory reaches).
const SCALING_FEATURES: [&str; 8] = ["v", "a", "l", "v:lowpass(5ms)", "v:delay(10ms)", "vsign", "vsign:lowpass(3ms)", "v:delay(20ms)"];

/// A LOLIMOT-like partition of a `d`-input box into `m` boxes (always halving the largest along
/// its widest side), each with the tangent model of a smooth digressive damper
/// F = 1500·tanh(v/0.3 m/s) − 3 kg·a + 2000 N/m·l + 300 N·s/m·(each velocity memory input) +
/// 50 N·(each sign input): a damper of any size and input count for timing.
pub fn scaling_damper(d: usize, m: usize) -> Damper {
    let features: Vec<Feature> = SCALING_FEATURES[..d].iter().map(|n| Feature::parse(n).expect("a valid feature")).collect();
    let range = |f: &Feature| match f.base {
        Base::A => (-100.0, 100.0),
        Base::L => (-0.1, 0.1),
        Base::VSign => (-1.0, 1.0),
        _ => (-1.5, 1.5),
    };
    let (lo, hi): (Vec<f64>, Vec<f64>) = features.iter().map(range).unzip();
    let mut boxes = vec![(vec![0.0; d], vec![1.0; d])];
    while boxes.len() < m {
        let vol = |b: &(Vec<f64>, Vec<f64>)| b.0.iter().zip(&b.1).map(|(l, h)| h - l).product::<f64>();
        let k = (0..boxes.len()).max_by(|&x, &y| vol(&boxes[x]).total_cmp(&vol(&boxes[y])).then(y.cmp(&x))).unwrap();
        let (l, h) = boxes.swap_remove(k);
        let j = (0..d).max_by(|&x, &y| (h[x] - l[x]).total_cmp(&(h[y] - l[y])).then(y.cmp(&x))).unwrap();
        let mid = 0.5 * (l[j] + h[j]);
        let (mut h1, mut l2) = (h.clone(), l.clone());
        h1[j] = mid;
        l2[j] = mid;
        boxes.push((l, h1));
        boxes.push((l2, h));
    }
    let slope = |f: &Feature| match (&f.base, f.transform) {
        (Base::A, _) => -3.0,
        (Base::L, _) => 2000.0,
        (Base::VSign, _) => 50.0,
        _ => 300.0,
    };
    let locals = boxes
        .iter()
        .map(|(l, h)| {
            let c: Vec<f64> = l.iter().zip(h).map(|(l, h)| 0.5 * (l + h)).collect();
            let x: Vec<f64> = (0..d).map(|j| lo[j] + (hi[j] - lo[j]) * c[j]).collect();
            // value and gradient at the centre (physical), then the tangent plane in scaled units
            let mut f = 1500.0 * (x[0] / 0.3).tanh();
            let mut g = vec![1500.0 / 0.3 / (x[0] / 0.3).cosh().powi(2)];
            for j in 1..d {
                f += slope(&features[j]) * x[j];
                g.push(slope(&features[j]));
            }
            let ws: Vec<f64> = (0..d).map(|j| g[j] * (hi[j] - lo[j])).collect();
            let w0 = f - (0..d).map(|j| ws[j] * c[j]).sum::<f64>();
            let mut weights = vec![w0];
            weights.extend(ws);
            LocalModel { centre: c, sigma: l.iter().zip(h).map(|(l, h)| (h - l) / 3.0).collect(), weights }
        })
        .collect();
    let model = LoliModel::new(lo, hi, locals).expect("a valid scaling damper");
    let file = loli_model::params::ParamsFile::from_model(&features, &model, 1.0 / 3.0, Default::default());
    file.to_damper(Path::new("scaling")).expect("a valid scaling damper")
}

/// Initialization and run time against the inputs and the local models (`secs` simulated).
pub fn scaling_table(inputs: &[usize], models: &[usize], secs: f64) -> Vec<ScalingRow> {
    let mut rows: Vec<ScalingRow> = Vec::new();
    for &d in inputs {
        for &m in models {
            let damper = scaling_damper(d, m);
            let t0 = Instant::now();
            let qc = QuarterCar::new(QcParams::default(), damper);
            let init = t0.elapsed().as_secs_f64();
            let Ok(mut qc) = qc else { continue };
            let n = (secs / 1e-3).round() as usize;
            let t0 = Instant::now();
            let ok = (0..n).all(|_| qc.advance(1e-3).is_ok());
            let run = t0.elapsed().as_secs_f64();
            if !ok {
                continue;
            }
            let (guarantee, stats) = match qc.guarantee() {
                Guarantee::PerSolve(s) => ("per solve", Some(s)),
                Guarantee::Box => ("box", None),
                Guarantee::Explicit => ("explicit", None),
            };
            let per_sim = run / secs;
            let base = rows.first().map_or(per_sim, |r| r.seconds_per_simulated_second);
            rows.push(ScalingRow {
                inputs: d,
                models: m,
                init_seconds: init,
                guarantee: guarantee.into(),
                seconds_per_simulated_second: per_sim,
                ratio_to_smallest: per_sim / base,
                certificate_share: stats.map_or(0.0, |s| s.seconds / run),
                solves: qc.state.total_solves,
                line_models: stats.map_or(0, |s| s.max_line_models),
            });
        }
    }
    rows
}

/// One integrator setting on one road, against a reference run with a tiny fixed step.
#[derive(Debug, Clone, Serialize)]
pub struct IntegratorRow {
    pub road_frequency: f64,
    pub mode: String,
    /// max |z1 − z1_ref| / max |z1_ref| over the run
    pub z1_error: f64,
    pub internal_steps: u64,
    pub seconds: f64,
    /// simulated seconds per wall-clock second
    pub real_time_factor: f64,
    pub internal_steps_per_second: f64,
    /// relative closure of W_road = ΔE_stored + E_damper − F_d0·Δl
    pub energy_balance: f64,
}

/// The quarter car's integrators: accuracy, speed, and the fixed mode against its evaluation bound.
#[derive(Debug, Clone, Serialize)]
pub struct IntegratorFigures {
    pub communication_step: f64,
    pub simulated_seconds: f64,
    pub rows: Vec<IntegratorRow>,
    /// one damper evaluation with its gradient [s]
    pub eval_seconds: f64,
    /// 1 / (4 stages × 2 Newton evaluations × eval_seconds): what fixed RK4 could reach at best
    pub fixed_eval_bound_steps_per_second: f64,
    /// a 2 s-delay feature against none, same run: the time ratio
    pub delay_feature_time_ratio: f64,
}

fn timed_run(p: QcParams, d: &Damper, secs: f64, h: f64) -> Result<(Vec<f64>, f64, f64, u64), QcError> {
    let mut qc = QuarterCar::new(p, d.clone())?;
    let n = (secs / h).round() as usize;
    let mut z = Vec::with_capacity(n);
    let t0 = Instant::now();
    for _ in 0..n {
        qc.advance(h)?;
        z.push(qc.state.y[Z1]);
    }
    let el = t0.elapsed().as_secs_f64();
    let s = &qc.state;
    let w = s.y[WROAD];
    let bal = (w - qc.stored_energy() - (s.y[EDAMP] - qc.f_d0() * (s.y[Z2] - s.y[Z1]))) / w;
    Ok((z, el, bal, s.total_steps))
}

/// Fixed RK4 at 1e-4 s (the former default) and the adaptive default, for the seed's 2 Hz and
/// 5 Hz roads, against fixed RK4 at 1e-5 s; 1 ms communication steps as a master takes them.
pub fn integrator_figures(resources: &Path, secs: f64) -> Result<IntegratorFigures, BenchError> {
    let d = Damper::load(&resources.join(DEFAULT_PARAMS))?;
    let h = 1e-3;
    let mut rows = Vec::new();
    for f in [2.0, 5.0] {
        let base = QcParams { road_frequency: f, ..Default::default() };
        let fixed = |step: f64| QcParams { integrator: Integrator::FixedRk4, internal_step: step, ..base.clone() };
        let (zr, ..) = timed_run(fixed(1e-5), &d, secs, h)?;
        let scale = zr.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (mode, p) in [("fixed RK4, 1e-4 s".to_string(), fixed(1e-4)), ("adaptive DOPRI5, rtol 1e-6".to_string(), base.clone())] {
            let (z, el, bal, n) = timed_run(p, &d, secs, h)?;
            let err = z.iter().zip(&zr).fold(0.0f64, |m, (a, b)| m.max((a - b).abs())) / scale;
            rows.push(IntegratorRow {
                road_frequency: f,
                mode,
                z1_error: err,
                internal_steps: n,
                seconds: el,
                real_time_factor: secs / el,
                internal_steps_per_second: n as f64 / el,
                energy_balance: bal,
            });
        }
    }
    // One evaluation with its gradient, at points spread over the box.
    let pts: Vec<[f64; 2]> = (0..1000)
        .map(|k| {
            let s = k as f64 / 1000.0;
            let m = &d.model;
            [m.lo()[0] + (m.hi()[0] - m.lo()[0]) * s, m.lo()[1] + (m.hi()[1] - m.lo()[1]) * (1.0 - s)]
        })
        .collect();
    let mut g = [0.0; 2];
    let reps = 200;
    let t0 = Instant::now();
    let mut acc = 0.0;
    for _ in 0..reps {
        for x in &pts {
            acc += d.model.eval_grad(x, &mut g);
        }
    }
    std::hint::black_box(acc);
    let eval = t0.elapsed().as_secs_f64() / (reps * pts.len()) as f64;
    // The same run with a feature that remembers 2 s: its history must not slow a stage.
    let delayed = with_delay_feature(&d);
    let p = QcParams { integrator: Integrator::FixedRk4, ..Default::default() };
    let (_, plain, ..) = timed_run(p.clone(), &d, 2.0 * secs.max(1.0), h)?;
    let (_, with_delay, ..) = timed_run(p, &delayed, 2.0 * secs.max(1.0), h)?;
    Ok(IntegratorFigures {
        communication_step: h,
        simulated_seconds: secs,
        rows,
        eval_seconds: eval,
        fixed_eval_bound_steps_per_second: 1.0 / (8.0 * eval),
        delay_feature_time_ratio: with_delay / plain,
    })
}

/// The damper with a third input `v:delay(2s)` whose weight is zero: the same force, a 2 s history.
fn with_delay_feature(d: &Damper) -> Damper {
    let mut file = d.file.clone();
    let v = file.inputs[0].clone();
    file.inputs.push(loli_model::params::InputSpec { name: "v:delay(2s)".into(), ..v });
    for m in &mut file.local_models {
        m.centre.push(0.5);
        m.sigma.push(1.0);
        m.weights.push(0.0);
    }
    file.to_damper(Path::new("delay")).expect("a valid damper")
}

/// The figures of `loli bench` (the JSON the report reads).
#[derive(Debug, Clone, Serialize)]
pub struct BenchOutcome {
    pub training: Vec<TrainingRow>,
    pub training_seconds_50k: f64,
    pub training_min_seconds_50k: f64,
    pub scaling_exponent: f64,
    pub threads: usize,
    pub quarter_car: Option<QuarterCarTiming>,
    /// the well-posedness proof on synthetic dampers of growing size
    pub certify: Vec<CertifyRow>,
    pub integrators: Option<IntegratorFigures>,
    /// `--window-ms auto` against one training on the same record
    pub window_scan: Option<WindowScanTiming>,
    /// the quarter car's initialization and run time against the damper's inputs and models
    pub scaling: Vec<ScalingRow>,
    /// `--loop`: the identification loop against the record's length, and its exponent
    pub loop_scaling: Vec<LoopRow>,
    pub loop_exponent: Option<f64>,
    /// a deep fit's time with the lazy worst-leaf pick against every loss computed anew
    pub deep_fits: Vec<DeepFitRow>,
    #[serde(skip)]
    pub quarter_car_error: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct DeepFitRow {
    pub inputs: usize,
    pub samples: usize,
    pub models: usize,
    /// best of the repetitions, `fit` (the losses that may be the largest computed again)
    pub seconds: f64,
    /// best of the repetitions, `fit_eager` (every loss computed again after each split)
    pub eager_seconds: f64,
    /// whether both grew the same tree (they must)
    pub same_tree: bool,
}

/// A fit grown to `models` local models on the damper record's v and a, and `inputs − 2`
/// of their delayed copies, both ways, `reps` times each in turns.
pub fn deep_fit_times(inputs: usize, samples: usize, models: usize, reps: usize) -> DeepFitRow {
    let (v, a, f) = damper_data(samples + 1000, 11);
    let mut cols: Vec<&[f64]> = vec![&v[1000..], &a[1000..]];
    for j in 0..inputs.saturating_sub(2) {
        let lag = 5 * (j + 1);
        cols.push(if j % 2 == 0 { &v[1000 - lag..1000 - lag + samples] } else { &a[1000 - lag..1000 - lag + samples] });
    }
    let names = (0..cols.len()).map(|j| format!("x{j}")).collect();
    let ds = Dataset::new(names, cols, &f[1000..]);
    let params = LolimotParams::new().max_models(models).check().unwrap();
    let (mut lazy, mut eager) = (f64::INFINITY, f64::INFINITY);
    let mut same_tree = true;
    for _ in 0..reps {
        let t = Instant::now();
        let a = params.fit(&ds, None).unwrap();
        lazy = lazy.min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let b = params.fit_eager(&ds).unwrap();
        eager = eager.min(t.elapsed().as_secs_f64());
        same_tree &= a.model() == b.model();
    }
    DeepFitRow { inputs, samples, models, seconds: lazy, eager_seconds: eager, same_tree }
}

#[derive(Debug, Clone, Serialize)]
pub struct WindowScanTiming {
    pub samples: usize,
    pub scan_seconds: f64,
    pub training_seconds: f64,
    /// scan / training (the target: at most 3)
    pub ratio: f64,
    pub chosen_ms: f64,
}

/// The whole identification loop on one rig record.
#[derive(Debug, Clone, Serialize)]
pub struct LoopRow {
    pub samples: usize,
    pub seconds: crate::idloop::Seconds,
    pub effects: usize,
    pub final_models: usize,
    pub nrmse_test: f64,
}

/// The loop's cost against the record's length: `loli loop`'s defaults (at the fixed default
/// window, so that only the loop is timed) on semi-active rig records (1 kHz, random
/// excitation, one seed) of `sizes` samples, and the least-squares exponent of its seconds.
pub fn loop_scaling(sizes: &[usize]) -> (Vec<LoopRow>, Option<f64>) {
    let mut rows = Vec::new();
    for &n in sizes {
        let fx = rig::Effects { semi_active: Some(Default::default()), ..Default::default() };
        let out = rig::simulate(
            &RigConfig { effects: fx, seed: 3, ..Default::default() },
            Excitation::Random { duration: n as f64 / 1000.0, v_rms: 0.15 },
        );
        let names = out.columns.iter().map(|c| c.0.clone()).collect();
        let r = Record::uniform("bench", out.t, out.l, out.f, 1000.0, names, out.columns.into_iter().map(|c| c.1).collect());
        let Ok(p) = Prepared::new(&r, &Differentiator::default()) else { continue };
        let Ok(o) = crate::idloop::run(&p, None, &crate::idloop::LoopOptions::default()) else { continue };
        rows.push(LoopRow {
            samples: r.len(),
            seconds: o.seconds,
            effects: o.effects.len(),
            final_models: o.final_trained().fitted.model().n_models(),
            nrmse_test: o.final_model.nrmse_test,
        });
    }
    let pts: Vec<(f64, f64)> = rows.iter().map(|r| (r.samples as f64, r.seconds.total)).collect();
    let e = (pts.len() >= 2).then(|| scaling_exponent(&pts)).filter(|e| e.is_finite());
    (rows, e)
}

/// Times the window scan and one 21-model F(v, a) training on a 20 s rig record (medians of 5).
pub fn window_scan_timing() -> Option<WindowScanTiming> {
    let out = rig::simulate(&RigConfig { seed: 2, ..Default::default() }, Excitation::Random { duration: 20.0, v_rms: 0.15 });
    let r = Record::uniform("bench", out.t, out.l, out.f, 1000.0, vec![], vec![]);
    let base = Prepared::new(&r, &Differentiator::default()).ok()?;
    let features = [Feature::raw(Base::V), Feature::raw(Base::A)];
    let params = lolimot::LolimotParams::new().max_models(21).check().ok()?;
    let (mut scan_t, mut train_t, mut chosen) = (Vec::new(), Vec::new(), 0.0);
    for _ in 0..5 {
        let t0 = Instant::now();
        let s = crate::window::choose(&r, &base).ok()?;
        scan_t.push(t0.elapsed().as_secs_f64());
        chosen = s.window_ms;
        let p = base.rewindow(&r, &Differentiator { window_s: s.window_ms * 1e-3, ..Default::default() }).ok()?;
        let t0 = Instant::now();
        crate::pipeline::train(&crate::pipeline::Split::train_only(&p, &features), &features, &params, |_| {}).ok()?;
        train_t.push(t0.elapsed().as_secs_f64());
    }
    let (s, _) = median_min(&scan_t);
    let (t, _) = median_min(&train_t);
    Some(WindowScanTiming { samples: r.len(), scan_seconds: s, training_seconds: t, ratio: s / t, chosen_ms: chosen })
}

/// Rig data of `n` samples (1 kHz, random excitation) as (v, a, F) columns.
pub fn damper_data(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let dur = n as f64 / 1000.0;
    let out = rig::simulate(&RigConfig { seed, ..Default::default() }, Excitation::Random { duration: dur, v_rms: 0.15 });
    let r = Record::uniform("bench", out.t, out.l, out.f, 1000.0, vec![], vec![]);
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

/// Quarter car through the FMI instance (the default, adaptive integrator, 1 ms communication
/// steps), `seconds` of the default road.
pub fn time_quarter_car(resources: &Path, seconds: f64) -> Result<QuarterCarTiming, BenchError> {
    let model = QuarterCarFmu::new(resources)?;
    let mut inst = Instance::new(
        "bench".into(),
        registry::by_guid(registry::quarter_car::GUID).expect("the quarter car is registered"),
        false,
        Box::new(model),
        Box::new(|_, _, m| eprintln!("{m}")),
        false,
        false,
    );
    inst.setup_experiment(0.0, None);
    inst.enter_initialization_mode();
    if inst.exit_initialization_mode() > Status::Warning {
        return Err(BenchError::Init);
    }
    let h = 1e-3;
    let steps = (seconds / h) as usize;
    let t0 = Instant::now();
    for k in 0..steps {
        if inst.do_step(k as f64 * h, h) > Status::Warning {
            return Err(BenchError::Step(k as f64 * h));
        }
    }
    let el = t0.elapsed().as_secs_f64();
    let mut mean = [0.0];
    inst.get_real(&[registry::quarter_car::real::NEWTON_ITERATIONS_MEAN], &mut mean);
    let mut steps = [0];
    inst.get_integer(&[registry::quarter_car::integer::INTERNAL_STEPS], &mut steps);
    let internal = steps[0] as f64;
    let damper = Damper::load(&resources.join(DEFAULT_PARAMS))?;
    let local_models = damper.model.n_models();
    let mut qc = QuarterCar::new(Default::default(), damper)?;
    qc.advance(seconds)?;
    Ok(QuarterCarTiming {
        internal_steps_per_second: internal / el,
        newton_mean: mean[0],
        newton_max: qc.state.max_iterations,
        local_models,
    })
}

/// Training times against N (10 k … 200 k, or … 1 M without `quick`) and the quarter car with
/// the damper in `resources`.
pub fn run(quick: bool, with_loop: bool, resources: &Path) -> BenchOutcome {
    let sizes: Vec<usize> = if quick {
        vec![10_000, 20_000, 50_000, 100_000, 200_000]
    } else {
        vec![10_000, 20_000, 50_000, 100_000, 200_000, 500_000, 1_000_000]
    };
    let nmax = *sizes.last().unwrap();
    let (v, a, f) = damper_data(nmax, 7);
    let mut training = Vec::new();
    let mut points = Vec::new();
    for (&n, t) in sizes.iter().zip(training_times(&v, &a, &f, &sizes, reps_for)) {
        let (s, min) = median_min(&t);
        training.push(TrainingRow { n, seconds: s, min_seconds: min, repetitions: t.len() });
        points.push((n as f64, s));
    }
    let at50 = training.iter().find(|r| r.n == 50_000);
    let qc = time_quarter_car(resources, if quick { 5.0 } else { 20.0 });
    let loops = match (with_loop, quick) {
        (false, _) => (Vec::new(), None),
        (true, true) => loop_scaling(&[10_000, 20_000, 40_000]),
        (true, false) => loop_scaling(&[10_000, 20_000, 50_000, 100_000, 200_000, 500_000]),
    };
    BenchOutcome {
        training_seconds_50k: at50.map_or(f64::NAN, |r| r.seconds),
        training_min_seconds_50k: at50.map_or(f64::NAN, |r| r.min_seconds),
        training,
        scaling_exponent: scaling_exponent(&points),
        threads: rayon::current_num_threads(),
        certify: certify_times(if quick { &[21, 100, 1000, 10_000] } else { &[21, 100, 1000, 10_000, 100_000] }),
        integrators: integrator_figures(resources, if quick { 2.0 } else { 5.0 }).ok(),
        window_scan: window_scan_timing(),
        scaling: if quick {
            scaling_table(&[2, 4, 6, 8], &[21, 100, 240, 1000], 1.0)
        } else {
            scaling_table(&[2, 4, 6, 8], &[21, 100, 240, 1000], 5.0)
        },
        quarter_car_error: qc.as_ref().err().map(|e| e.to_string()),
        quarter_car: qc.ok(),
        loop_scaling: loops.0,
        loop_exponent: loops.1,
        deep_fits: [2, 5, 8]
            .iter()
            .map(|&d| deep_fit_times(d, if quick { 20_000 } else { 40_000 }, 240, if quick { 1 } else { 3 }))
            .collect(),
    }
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

    #[test]
    fn the_synthetic_damper_is_the_smooth_one_it_stands_for() {
        let m = super::synthetic_damper(64);
        assert_eq!(m.n_models(), 64);
        let mut g = [0.0; 2];
        for (v, a) in [(0.0, 0.0), (0.2, 30.0), (-0.7, -80.0)] {
            let f = m.eval_grad(&[v, a], &mut g);
            let want = 1500.0 * (v / 0.3f64).tanh() - 3.0 * a;
            assert!((f - want).abs() < 0.02 * 1500.0, "F({v}, {a}) = {f}, want {want}");
        }
    }

    #[test]
    fn the_proof_on_a_200_model_damper_lies_below_every_sampled_margin() {
        let m = super::synthetic_damper(200);
        let mu = 1.0 / 40.0 + 1.0 / 300.0;
        let c = loli_model::wellposed::certify(&m, 1, mu, 0.02, 200_000);
        let mut sampled = f64::INFINITY;
        let mut g = [0.0; 2];
        for i in 0..=300 {
            for k in 0..=300 {
                let x = [-1.5 + 3.0 * i as f64 / 300.0, -100.0 + 200.0 * k as f64 / 300.0];
                m.eval_grad(&x, &mut g);
                sampled = sampled.min(1.0 + mu * g[1]);
            }
        }
        assert!(c.proven, "{c:?}");
        assert!(c.bound <= sampled + 1e-12 && c.worst >= c.bound, "bound {} vs sampled {sampled}", c.bound);
        // Within a tenth of the way to the threshold, as the refinement promises.
        assert!(c.bound >= c.worst - 0.1 * (c.worst - 0.02) - 1e-3 * (1.0 + c.worst.abs()) - 1e-12, "{c:?}");
    }

    #[test]
    fn a_long_delay_feature_with_zero_weight_changes_nothing() {
        // The same quarter car with and without a 2 s history: the trajectories agree to rounding
        // (the extra validity factor is common to all models); the history is carried, never
        // copied into a stage, and the benchmark times it.
        let res = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../resources");
        let d = Damper::load(&res.join(DEFAULT_PARAMS)).unwrap();
        let delayed = super::with_delay_feature(&d);
        assert_eq!(delayed.features.last().unwrap().to_string(), "v:delay(2000ms)");
        for integrator in [Integrator::Adaptive, Integrator::FixedRk4] {
            let p = QcParams { integrator, ..Default::default() };
            let mut a = QuarterCar::new(p.clone(), d.clone()).unwrap();
            let mut b = QuarterCar::new(p, delayed.clone()).unwrap();
            for _ in 0..300 {
                a.advance(1e-3).unwrap();
                b.advance(1e-3).unwrap();
            }
            for (x, y) in a.state.y.iter().zip(&b.state.y) {
                assert!((x - y).abs() <= 1e-12 * x.abs().max(1e-9), "{integrator:?}: {:?} vs {:?}", a.state.y, b.state.y);
            }
        }
    }
}
