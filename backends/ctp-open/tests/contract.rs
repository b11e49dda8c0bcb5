//! The shared problem suite, the limits, determinism, options and
//! scenario 1 through the pipeline, for the `open` backend.

use ctp_open::{Open, OPTIONS};
use ctp_solvers::suite::{self, check};
use ctp_solvers::{Settings, Solver, Status, WarmStart};

const SOLVERS: &[&dyn Solver] = &[&Open];

/// Suite problems OpEn cannot pass, and why (each still has to end with a
/// truthful status: never `Converged` where the check fails).
const CANNOT: &[(&str, &str)] = &[
    ("hs001", "PANOC is first-order: on the curved Rosenbrock valley it needs more than 500 iterations for a 1e-6 KKT residual"),
    ("rosenbrock_2d", "as hs001"),
    ("rosenbrock_ext10", "as hs001"),
    ("hs006", "the penalty grows by 5 per outer iteration without a cap until the cost overflows: the outer iteration limit"),
    ("hs007", "OpEn's tolerance is on gamma times the fixed-point residual; with the penalty at 1e8 and more the unscaled KKT residual stays above 1e-6 even after the restarts"),
    ("hs035", "as hs007"),
    ("hs039", "as hs007"),
    ("hs071", "as hs007"),
    ("hs076", "as hs007"),
    ("dependent_rows", "as hs007 (an inner solve stops at inner_max_iter)"),
    ("hs040", "the penalty overflows (c = 5^k without a cap) before the rows are met"),
    ("infeasible_disk_halfplane", "OpEn has no infeasibility detection: it stops at its outer iteration limit"),
];

fn run_suite(solver: &dyn Solver, cannot: &[(&str, &str)]) {
    let settings = Settings::default();
    let mut failures = Vec::new();
    for p in suite::problems() {
        let out = solver.solve(&p.problem, &settings, None).expect("solve");
        let verdict = check(&out, &p.expected);
        println!(
            "{:28} {:18} it {:3} f = {:+.10e} viol {:.1e} kkt {:.1e} {}",
            p.name,
            out.status.to_string(),
            out.iterations,
            out.objective,
            out.max_violation,
            out.kkt_residual,
            if verdict.is_ok() { "passes" } else { "fails" }
        );
        assert_eq!(out.history.first().map(|r| r.iter), Some(0), "{}", p.name);
        assert!(out.stats.objective > 0 && out.stats.total_time_s > 0.0);
        assert_eq!(out.x.len(), ctp_solvers::Nlp::num_vars(&p.problem));
        let excused = cannot.iter().any(|(n, _)| *n == p.name);
        match verdict {
            Ok(()) => {}
            Err(e) if excused => {
                // a failure it cannot avoid, but never a false success
                assert_ne!(out.status, Status::Converged, "{}: {e}", p.name);
            }
            Err(e) => failures.push(format!("{}: {e}", p.name)),
        }
    }
    assert!(failures.is_empty(), "failures:\n{}", failures.join("\n"));
}

#[test]
fn shared_problem_suite() {
    run_suite(&Open, CANNOT);
}

#[test]
fn deterministic() {
    for name in ["hs071", "hs021", "rosenbrock_box"] {
        let p = suite::problem(name).unwrap();
        let a = Open.solve(&p.problem, &Settings::default(), None).unwrap();
        let b = Open.solve(&p.problem, &Settings::default(), None).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.x), bits(&b.x), "{name}");
        assert_eq!(a.iterations, b.iterations, "{name}");
        assert_eq!(a.stats.objective, b.stats.objective, "{name}");
    }
}

#[test]
fn history_per_outer_iteration_and_multiplier_signs() {
    let p = suite::problem("hs021").unwrap();
    let out = Open.solve(&p.problem, &Settings::default(), None).unwrap();
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    assert_eq!(out.history.len(), out.iterations + 1);
    assert!(out.history.windows(2).all(|w| w[1].iter == w[0].iter + 1));
    assert!(out.history.windows(2).all(|w| w[1].penalty >= w[0].penalty));
    assert!(out.counters["inner_iterations"] >= out.iterations as u64);
    // x1 >= 2 active: z <= 0; the row 10 x1 - x2 >= 10 is inactive
    assert!(out.z[0] < 0.0, "z = {:?}", out.z);
    assert!(out.kkt_residual <= 1e-6);
}

#[test]
fn limits_are_never_convergence() {
    let p = suite::problem("hs071").unwrap();
    let out = Open
        .solve(
            &p.problem,
            &Settings::default().with_max_iterations(2),
            None,
        )
        .unwrap();
    assert_eq!(out.status, Status::IterationLimit, "{}", out.message);
    assert_eq!(out.iterations, 2);
    let out = Open
        .solve(&p.problem, &Settings::default().with_time_limit(1e-9), None)
        .unwrap();
    assert_eq!(out.status, Status::TimeLimit, "{}", out.message);
    let p = suite::problem("rosenbrock_2d").unwrap();
    let out = Open
        .solve(
            &p.problem,
            &Settings::default().with_max_iterations(3),
            None,
        )
        .unwrap();
    assert_eq!(out.status, Status::IterationLimit, "{}", out.message);
    assert_eq!(out.iterations, 3);
}

#[test]
fn options_are_checked_and_used() {
    ctp_adapter::options::check_table(OPTIONS).unwrap();
    for (k, v, needle) in [
        ("nonsense", "1", "unknown open option `nonsense`"),
        ("inner_max_iter", "0", "integer >= 1"),
        ("equalities", "maybe", "alm|penalty"),
    ] {
        let e = Open
            .check_settings(&Settings::default().with_option(k, v))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(needle) && e.contains("lbfgs_memory"),
            "{k}={v}: {e}"
        );
    }
    // equality rows as OpEn's penalty rows F2
    let p = suite::problem("hs006").unwrap();
    let s = Settings::default().with_option("equalities", "penalty");
    let out = Open.solve(&p.problem, &s, None).unwrap();
    assert_eq!(out.counters["f2_rows"], 1);
    assert_eq!(out.counters["f1_rows"], 0);
}

#[test]
fn warm_start_multipliers_must_fit() {
    let p = suite::problem("hs071").unwrap();
    let s = Settings {
        warm_start: true,
        ..Settings::default()
    };
    let bad = WarmStart {
        lambda: vec![0.0; 5],
        z: vec![],
    };
    let e = Open
        .solve(&p.problem, &s, Some(&bad))
        .unwrap_err()
        .to_string();
    assert!(e.contains("5 row multipliers"), "{e}");
}

/// Scenario 1 through the whole pipeline by name from a registry (a
/// truthful status; docs/backends-external.md says why it does not verify
/// within the time limit).
#[test]
fn scenario1_through_the_pipeline() {
    ctp_adapter::testing::scenario1_through_the_pipeline(Box::new(Open), 4.0);
}

/// The evaluation budget stops the backend (the contract's check).
#[test]
fn stops_at_the_evaluation_budget() {
    for s in SOLVERS {
        ctp_solvers::suite::run_check(*s, "evaluation_limit", &Settings::default()).unwrap();
    }
}
