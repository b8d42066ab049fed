//! Wall time per simulated second of the quarter car with a given damper file.
use loli_model::params::Damper;
use loli_model::quarter_car::{QcParams, QuarterCar};
use std::path::Path;
use std::time::Instant;

fn main() {
    let path = std::env::args().nth(1).expect("usage: qc_cost DAMPER.json [SECONDS]");
    let secs: f64 = std::env::args().nth(2).map_or(5.0, |s| s.parse().expect("seconds"));
    let d = Damper::load(Path::new(&path)).unwrap_or_else(|e| panic!("{e}"));
    let t0 = Instant::now();
    let mut qc = QuarterCar::new(QcParams::default(), d).unwrap_or_else(|e| panic!("{e}"));
    let init = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    for _ in 0..(secs / 1e-3) as usize {
        qc.advance(1e-3).unwrap_or_else(|e| panic!("{e}"));
    }
    let run = t0.elapsed().as_secs_f64();
    println!("init {init:.3} s, {:.4} s per simulated s, steps {}, {:?}", run / secs, qc.state.total_steps, qc.guarantee());
}
