//! Bench hook: evaluation time of expression terms (`ctp::model::expr`)
//! against the same terms written in Rust as `VehicleTerm`s, through the
//! flat transcription's kernel (Jacobian and Hessian, the solver's
//! per-iteration work); `ctp bench` reports the same table (section e).
//!
//! Run: `cargo run --release --example expr_speed [iterations]`

fn main() {
    let iters: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("iterations"))
        .unwrap_or(20_000);
    println!("flat kernel, Jacobian + Hessian, best of 5 x {iters}:");
    println!(
        "{:<12} {:>12} {:>12} {:>8}",
        "term", "expr (ns)", "Rust (ns)", "ratio"
    );
    for r in ctp::bench_expr::rows(iters) {
        println!(
            "{:<12} {:>12.1} {:>12.1} {:>8.3}",
            r.term,
            r.expr_ns,
            r.rust_ns,
            r.expr_ns / r.rust_ns
        );
    }
}
