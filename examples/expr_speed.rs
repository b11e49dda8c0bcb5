//! Bench hook: evaluation time of expression terms (`ctp::model::expr`)
//! against the same terms written in Rust as `VehicleTerm`s, through the
//! flat transcription's kernel (Jacobian and Hessian, the solver's
//! per-iteration work); `ctp bench` reports the same table (section e).
//! Then the time to answer a large term: parse, compile and evaluate a
//! flat sum of products (50 000 by default, about 400 KB of text, as code
//! that generates a term writes), in `f64` and through the flat kernel.
//!
//! Run: `cargo run --release --example expr_speed [iterations] [products]`

use ctp::model::bspline::Knots;
use ctp::model::declare::VehicleAt;
use ctp::model::expr::{compile_spec, declare_compiled, parse, TermHandle, TermSpec};
use std::time::Instant;

fn main() {
    let arg = |i: usize, default: usize| {
        std::env::args()
            .nth(i)
            .map(|s| s.parse().expect("a count"))
            .unwrap_or(default)
    };
    let (iters, products) = (arg(1, 20_000), arg(2, 50_000));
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
    large_term(products);
}

/// Parse, compile and evaluate a flat sum of `n` products.
fn large_term(n: usize) {
    let terms: Vec<String> = (0..n).map(|i| format!("{}.5*v*h/1000", i % 10)).collect();
    let text = terms.join(" + ");
    println!("\na flat sum of {n} products ({} bytes):", text.len());
    let t = Instant::now();
    let ast = parse(&text).expect("parses");
    let parsed = t.elapsed();
    drop(ast);
    let t = Instant::now();
    let spec = TermSpec::path("large", &text, Some(0.0), None, "m/s");
    let c = compile_spec(&spec, &["UCAV1"], 9.81).expect("compiles");
    let compiled = t.elapsed();
    let mut s = VehicleAt::<f64>::nan(0.5);
    (s.v, s.pos[2]) = (200.0, 3000.0);
    let t = Instant::now();
    let v = c.expr.eval(&s);
    let f64_eval = t.elapsed();
    let ops = c.expr.len();
    let TermHandle::Vehicle(term) = declare_compiled(c) else {
        unreachable!("a path term")
    };
    let basis = Knots::new(8).basis_at(0.37);
    let kernel = term.flat_kernel(0, basis, 0.37, 9.81, 1.0, std::array::from_fn(|i| i));
    let x: Vec<f64> = (0..13).map(|i| 1.0 + 0.1 * i as f64).collect();
    let (mut out, mut jac, mut hess) = (vec![0.0; 1], vec![0.0; 13], vec![0.0; 91]);
    let t = Instant::now();
    kernel.jacobian(&x, &mut out, &mut jac);
    kernel.hessian_add(&x, &[1.0], &mut hess);
    let kernel_eval = t.elapsed();
    println!("  parse (text to tree)        {:>10.1} ms", ms(parsed));
    println!("  parse + compile ({ops} ops) {:>10.1} ms", ms(compiled));
    println!(
        "  evaluate, f64               {:>10.1} ms  (value {v:.6e})",
        ms(f64_eval)
    );
    println!(
        "  flat kernel Jacobian + Hessian {:>7.1} ms",
        ms(kernel_eval)
    );
}

fn ms(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e3
}
