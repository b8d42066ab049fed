//! criterion: LOLIMOT training (50 k samples × 2 inputs × 21 models) and a second of the
//! quarter car with the default 21-model damper. `loli bench` prints the same figures against N.

use criterion::{criterion_group, criterion_main, Criterion};
use lolimot::{Dataset, LolimotParams};

fn training(c: &mut Criterion) {
    let (v, a, f) = loli_cli::bench::damper_data(50_000, 7);
    let params = LolimotParams::new().max_models(21).check().unwrap();
    let mut g = c.benchmark_group("lolimot");
    g.sample_size(10);
    g.bench_function("train_50k_2in_21models", |b| {
        b.iter(|| {
            let ds = Dataset::new(vec!["v".into(), "a".into()], vec![&v, &a], &f);
            params.fit(&ds, None).unwrap().model().n_models()
        })
    });
    g.finish();
}

fn quarter_car(c: &mut Criterion) {
    let res = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../resources/damper.json");
    let damper = loli_model::params::Damper::load(&res).unwrap();
    let mut g = c.benchmark_group("quarter_car");
    g.sample_size(10);
    g.bench_function("one_second_10k_internal_steps", |b| {
        b.iter(|| {
            let mut qc = loli_model::quarter_car::QuarterCar::new(Default::default(), damper.clone()).unwrap();
            qc.advance(1.0).unwrap();
            qc.state.y
        })
    });
    g.finish();
}

criterion_group!(benches, training, quarter_car);
criterion_main!(benches);
