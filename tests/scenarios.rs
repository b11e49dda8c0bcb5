//! The paper's scenarios (N_c = 100, m = 20, multiresolution of MODEL.md)
//! are solved by every compiled backend from the straight-line start to a
//! point that passes the independent fine-grid check.

use ctp::model::scenario::Scenario;
use ctp::pipeline::{solve, SolveOptions};

fn run(name: &str, solver: &str) {
    let sc = Scenario::load(format!(
        "{}/scenarios/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let opts = SolveOptions {
        solver: solver.into(),
        ..SolveOptions::default()
    };
    let r = solve(&sc, &opts).unwrap();
    let c = &r.check;
    eprintln!(
        "{name} / {solver}: status {}, {} iterations, J = {:.6}, fine-grid violation {:.2e}, {} refinement points, {:.1} s",
        r.status,
        r.iterations(),
        c.objective,
        c.max_violation,
        r.refinement_points,
        r.solve_time_s
    );
    assert!(
        r.status.is_success(),
        "{name} / {solver}: {} ({})",
        r.status,
        r.stages.last().unwrap().message
    );
    assert!(
        c.holds(),
        "{name} / {solver}: fine-grid check fails: {:?}",
        &c.violations[..c.violations.len().min(5)]
    );
    assert!(c.min_separation_m >= sc.safety_radius - 1e-3);
    assert_eq!(c.collocation_intervals, 100);
    assert!(c.max_integration_deviation_m < 1.0);
    // the same point as the solver reports, and a sensible mission
    for v in &c.vehicles {
        assert!(
            v.arrival_s > 60.0 && v.arrival_s < v.gamma_s,
            "{}: T = {}",
            v.name,
            v.arrival_s
        );
        assert!(v.damage > 0.5, "{}: damage {}", v.name, v.damage);
        assert!((0.0..1.0).contains(&v.mean_detection));
    }
    assert!((r.stages.last().unwrap().objective - c.objective).abs() < 1e-6);
}

#[test]
fn scenario1_sqp() {
    run("scenario1", "sqp");
}

#[test]
fn scenario2_sqp() {
    run("scenario2", "sqp");
}

#[test]
fn scenario1_alm() {
    run("scenario1", "alm");
}

#[test]
fn scenario2_alm() {
    run("scenario2", "alm");
}

#[cfg(feature = "ipopt")]
#[test]
fn scenario1_ipopt() {
    run("scenario1", "ipopt");
}

#[cfg(feature = "ipopt")]
#[test]
fn scenario2_ipopt() {
    run("scenario2", "ipopt");
}
