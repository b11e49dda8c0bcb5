//! What the adapters' tests share (cargo feature `testing`): scenario 1
//! through the whole pipeline (multiresolution, refinement, the fine-grid
//! check) by name from a registry, as the CLI runs it.

use ctp_pipeline::pipeline::{solve, SolveOptions, SolveReport};
use ctp_solvers::{Registry, Solver, Status};

/// Scenario 1 through the pipeline with `solver` registered next to the
/// built-in backends, under a run time limit of `time_limit_s`; prints the
/// run and each stage. Asserts a truthful report: the backend's name, at
/// least one stage, and every converged stage feasible at its tolerance
/// (the coarse grids' is 1e-2).
pub fn scenario1_through_the_pipeline(solver: Box<dyn Solver>, time_limit_s: f64) -> SolveReport {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/scenario1.json"
    );
    let scenario = ctp_model::scenario::Scenario::load(path).expect("scenario 1");
    let name = solver.name();
    let mut registry = Registry::builtin();
    registry.register(solver).expect("a new backend name");
    let opts = SolveOptions {
        solver: name.into(),
        registry,
        time_limit_s,
        ..SolveOptions::default()
    };
    let t = std::time::Instant::now();
    let rep = solve(&scenario, &opts).expect("the pipeline runs");
    println!(
        "scenario 1, {name}: {} ({}), {} iterations, J = {:.8}, check holds {}, {:.1} s",
        rep.status,
        rep.verdict(),
        rep.iterations(),
        rep.check.objective,
        rep.check.holds(),
        t.elapsed().as_secs_f64()
    );
    for st in &rep.stages {
        println!(
            "  stage {:4} vars {:4} rows: {} it {}, J {:.8}, viol {:.1e}: {}",
            st.variables,
            st.constraints,
            st.status,
            st.iterations,
            st.objective,
            st.max_violation,
            st.message
        );
    }
    assert_eq!(rep.solver, name);
    assert!(!rep.stages.is_empty());
    for st in &rep.stages {
        if st.status == Status::Converged {
            assert!(st.max_violation <= 1e-2, "{}", st.message);
        }
    }
    if rep.status == Status::Converged {
        assert!(rep.success() || !rep.check.holds());
    }
    rep
}
