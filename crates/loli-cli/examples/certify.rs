//! Times the well-posedness proof on synthetic dampers: `cargo run --release --example certify -- 21 1000`.
fn main() {
    let sizes: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    for r in loli_cli::bench::certify_times(&sizes) {
        println!("{:>7} models: {:.4} s, {} boxes, bound {:.4}", r.models, r.seconds, r.boxes, r.bound);
    }
}
