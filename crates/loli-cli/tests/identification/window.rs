//! `--window-ms auto` on rig families the project's own rig is not: other series compliance,
//! valve and noise. The chosen window must fit about as well on a separate validation record
//! as the best window of the grid chosen with hindsight.

use loli_cli::pipeline::{train, Prepared, Split};
use loli_cli::record::{Differentiator, Record};
use loli_cli::rig::{self, Excitation, RigConfig, Valve};
use loli_cli::window::{self, GRID_MS};
use loli_model::features::{Base, Feature};

fn record(cfg: &RigConfig, seed: u64, duration: f64) -> Record {
    let out = rig::simulate(&RigConfig { seed, ..cfg.clone() }, Excitation::Random { duration, v_rms: 0.15 });
    Record::uniform("rig", out.t, out.l, out.f, cfg.fs, vec![], vec![])
}

fn validation_nrmse(train_r: &Record, val_r: &Record, ms: f64) -> f64 {
    let diff = Differentiator { window_s: ms * 1e-3, ..Default::default() };
    let (p, v) = (Prepared::new(train_r, &diff).unwrap(), Prepared::new(val_r, &diff).unwrap());
    let features = [Feature::raw(Base::V), Feature::raw(Base::A)];
    let params = lolimot::LolimotParams::new().max_models(21).check().unwrap();
    train(&Split::two(&p, &v, &features), &features, &params, |_| {}).unwrap().nrmse_validation.unwrap()
}

#[test]
fn the_chosen_window_is_within_5_percent_of_the_best_fixed_one_on_other_rigs() {
    let families = [
        ("soft mount, noisy", RigConfig { k_series: 0.3e6, noise_length: 5e-6, noise_force: 10.0, ..Default::default() }),
        (
            "stiff, linear valve, quiet",
            RigConfig { k_series: 3e6, valve: Valve::linear(3000.0), noise_length: 1e-6, noise_force: 2.0, ..Default::default() },
        ),
        (
            "hard rebound, 2 kHz",
            RigConfig {
                fs: 2000.0,
                valve: Valve { c_rebound: 8000.0, c_compression: 1500.0, v0: 0.05 },
                noise_length: 20e-6,
                ..Default::default()
            },
        ),
    ];
    for (name, cfg) in families {
        let (tr, va) = (record(&cfg, 11, 20.0), record(&cfg, 12, 10.0));
        let base = Prepared::new(&tr, &Differentiator::default()).unwrap();
        let chosen = window::choose(&tr, &base).unwrap();
        let auto = validation_nrmse(&tr, &va, chosen.window_ms);
        let fixed: Vec<(f64, f64)> = GRID_MS.iter().map(|&ms| (ms, validation_nrmse(&tr, &va, ms))).collect();
        let best = fixed.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
        assert!(auto <= 1.05 * best, "{name}: auto {} ms gives {auto:.4}, the best fixed window {best:.4} ({fixed:?})", chosen.window_ms);
        // and the scan is no formality: the grid's ends are clearly worse
        assert!(fixed[0].1 > 1.1 * best || fixed[fixed.len() - 1].1 > 1.1 * best, "{name}: {fixed:?}");
        eprintln!("{name}: chose {} ms, validation {auto:.4}; best fixed {best:.4}", chosen.window_ms);
    }
}
