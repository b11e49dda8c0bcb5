//! A solve's result does not depend on the solves run before it in the same
//! process. MUMPS's SCOTCH ordering draws from a random state that lives in
//! the process; ctp's Ipopt backend resets it before each solve.

#![cfg(feature = "ipopt")]

use ctp::model::scenario::Scenario;
use ctp::pipeline::{solve, SolveOptions, SolveReport};

fn scenario(name: &str) -> Scenario {
    Scenario::load(format!(
        "{}/scenarios/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn run(sc: &Scenario, collocation: usize, order: &str) -> SolveReport {
    let mut opts = SolveOptions {
        solver: "ipopt".into(),
        collocation: Some(collocation),
        control_points: Some(8),
        multiresolution: false,
        refine: false,
        ..SolveOptions::default()
    };
    opts.settings = opts
        .settings
        .clone()
        .with_option("mumps_pivot_order", order);
    solve(sc, &opts).unwrap()
}

/// Every iterate's figures and the final variables, bit for bit.
fn fingerprint(r: &SolveReport) -> (Vec<u64>, Vec<u64>) {
    let stage = r.stages.last().unwrap();
    let history = stage
        .history
        .iter()
        .flat_map(|h| [h.objective.to_bits(), h.primal_infeasibility.to_bits()])
        .collect();
    let x = r
        .trajectories
        .iter()
        .flat_map(|t| {
            std::iter::once(t.duration.to_bits()).chain(
                t.spline
                    .control_points
                    .iter()
                    .flat_map(|p| p.iter().map(|v| v.to_bits())),
            )
        })
        .collect();
    (history, x)
}

#[test]
fn a_solve_does_not_depend_on_the_solves_before_it_in_the_process() {
    let s1 = scenario("scenario1");
    let s2 = scenario("scenario2");
    for order in ["7", "3"] {
        let first = fingerprint(&run(&s1, 10, order));
        eprintln!("{order}: {} iterations", first.0.len());
        // Other solves in between draw from any process-wide state.
        run(&s2, 25, order);
        run(&s1, 25, order);
        let again = fingerprint(&run(&s1, 10, order));
        eprintln!("{order}: {} iterations", again.0.len());
        assert_eq!(
            first.0.len(),
            again.0.len(),
            "mumps_pivot_order {order}: iteration counts differ"
        );
        assert!(
            first == again,
            "mumps_pivot_order {order}: the repeated solve differs"
        );
    }
}
