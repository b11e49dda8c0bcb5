//! Evaluation work of the scenario-2 NLP at its start (for callgrind):
//! `eval_count none|jac|hess`.
use ctp::autodiff::Nlp;
use ctp::model::scenario::Scenario;
use ctp::pipeline::{problem4, SolveOptions};

fn main() {
    let which = std::env::args().nth(1).unwrap_or_default();
    let sc = Scenario::load("scenarios/scenario2.json").unwrap();
    let p4 = problem4(&sc, &SolveOptions::default()).unwrap();
    let nlp = p4.build(&p4.initial_guess()).unwrap();
    let x = nlp.initial_point().to_vec();
    let lambda = vec![1.0; nlp.num_cons()];
    let mut j = vec![0.0; nlp.jacobian_structure().nnz()];
    let mut h = vec![0.0; nlp.hessian_structure().nnz()];
    let reps = 10;
    for _ in 0..reps {
        match which.as_str() {
            "jac" => nlp.jacobian_values(&x, &mut j),
            "hess" => nlp.hessian_values(&x, 1.0, &lambda, &mut h),
            _ => {}
        }
    }
    eprintln!(
        "{} vars, {} rows, jac nnz {}, hess nnz {}, {}",
        nlp.num_vars(),
        nlp.num_cons(),
        j.len(),
        h.len(),
        j.iter().chain(&h).sum::<f64>()
    );
}
