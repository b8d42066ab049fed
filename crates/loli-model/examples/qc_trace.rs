use loli_model::params::Damper;
use loli_model::quarter_car::{QcParams, QuarterCar};
use std::path::Path;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let d = Damper::load(Path::new(&path)).unwrap();
    let mut qc = QuarterCar::new(QcParams::default(), d).unwrap();
    for k in 0..2000 {
        if let Err(e) = qc.advance(1e-3) {
            println!("fail at step {k}: {e}");
            break;
        }
        if k % 5 == 0 || k > 95 {
            if let Ok(o) = qc.outputs() {
                println!(
                    "{:.3} l {:.5} ldot {:.4} lddot {:.3} F {:.1} x {:?}",
                    qc.state.t,
                    o.l,
                    o.l_dot,
                    o.l_ddot,
                    o.f_d,
                    qc.model_inputs(o.l_ddot).iter().map(|v| format!("{v:.3e}")).collect::<Vec<_>>()
                );
            }
        }
    }
}
