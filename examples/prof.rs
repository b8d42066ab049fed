fn main() {
    let (v, a, f) = loli::bench::damper_data(50_000, 7);
    for _ in 0..30 { std::hint::black_box(loli::bench::time_training(&v, &a, &f, 1)); }
}
