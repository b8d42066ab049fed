//! Accuracy and speed of the quarter car's integrators against a tiny fixed-step reference.
use loli_model::params::Damper;
use loli_model::quarter_car::{Integrator, QcParams, QuarterCar, EDAMP, WROAD, Z1, Z2};
use std::time::Instant;

fn run(p: QcParams, d: &Damper, secs: f64, h: f64) -> (Vec<f64>, f64, f64, u64) {
    let mut qc = QuarterCar::new(p, d.clone()).unwrap();
    let t0 = Instant::now();
    let mut z = Vec::new();
    let n = (secs / h).round() as usize;
    for _ in 0..n {
        qc.advance(h).unwrap();
        z.push(qc.state.y[Z1]);
    }
    let el = t0.elapsed().as_secs_f64();
    let w = qc.state.y[WROAD];
    let bal = (w - qc.stored_energy() - (qc.state.y[EDAMP] - qc.f_d0() * (qc.state.y[Z2] - qc.state.y[Z1]))) / w;
    (z, el, bal, qc.state.total_steps)
}

fn main() {
    let d = Damper::load(std::path::Path::new("resources/damper.json")).unwrap();
    for f in [2.0, 5.0] {
        let base = QcParams { road_frequency: f, ..Default::default() };
        let (zr, _, _, _) = run(QcParams { integrator: Integrator::FixedRk4, internal_step: 1e-5, ..base.clone() }, &d, 2.0, 1e-3);
        let scale = zr.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = |z: &[f64]| z.iter().zip(&zr).fold(0.0f64, |m, (a, b)| m.max((a - b).abs())) / scale;
        let (z, t, b, n) = run(QcParams { integrator: Integrator::FixedRk4, internal_step: 1e-4, ..base.clone() }, &d, 2.0, 1e-3);
        println!("{f} Hz fixed 1e-4: err {:.2e} balance {:.1e} {:.4} s {} steps", err(&z), b, t, n);
        for rtol in [1e-5, 1e-6, 1e-7, 1e-8] {
            let (z, t, b, n) = run(QcParams { rtol, atol: rtol * 1e-3, ..base.clone() }, &d, 2.0, 1e-3);
            println!("{f} Hz adaptive rtol {rtol:e}: err {:.2e} balance {:.1e} {:.4} s {} steps", err(&z), b, t, n);
        }
    }
}
