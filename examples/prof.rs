fn main() {
    let (v, a, f) = loli::bench::damper_data(50_000, 7);
    let t = std::time::Instant::now();
    for _ in 0..20 { std::hint::black_box(loli::bench::time_training(&v, &a, &f, 1)); }
    println!("per training {:.4} s", t.elapsed().as_secs_f64() / 20.0);
}
