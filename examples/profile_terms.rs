//! Hessian cost by term kind for a scenario (what `ctp bench` reports).
//! Run: `cargo run --release --example profile_terms [scenario.json]`
use ctp::autodiff::Nlp;
use ctp::model::scenario::Scenario;
use ctp::pipeline::{problem4, SolveOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "scenarios/scenario2.json".into());
    run(&path)
}

/// The example on the scenario at `path`.
pub fn run(path: &str) -> Result<(), Box<dyn std::error::Error>> {
    let sc = Scenario::load(path)?;
    let p4 = problem4(&sc, &SolveOptions::default())?;
    let nlp = p4.build(&p4.initial_guess())?;
    let x = nlp.initial_point().to_vec();
    let mut prof = nlp.profile_hessian(&x);
    for _ in 0..4 {
        for (a, b) in prof.iter_mut().zip(nlp.profile_hessian(&x)) {
            a.1 = a.1.min(b.1);
        }
    }
    prof.sort_by(|a, b| b.1.total_cmp(&a.1));
    let total: f64 = prof.iter().map(|p| p.1).sum();
    println!(
        "Hessian of {} ({} variables, {} rows): {:.2} ms",
        sc.name,
        nlp.num_vars(),
        nlp.num_cons(),
        total * 1e3
    );
    for (kind, t, n) in prof {
        println!(
            "{kind:>28} {n:>5} terms {:>9.3} ms {:>7.2} us/term",
            t * 1e3,
            t * 1e6 / n as f64
        );
    }
    Ok(())
}
