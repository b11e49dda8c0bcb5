//! The shared problem suite, the limits, determinism, options and
//! scenario 1 through the pipeline, for the `slsqp` and `auglag` backends.

use ctp_nlopt::{Auglag, Slsqp, AUGLAG_OPTIONS, SLSQP_OPTIONS};
use ctp_solvers::suite::{self, check};
use ctp_solvers::{Nlp, Settings, Solver, Status};

const SOLVERS: &[&dyn Solver] = &[&Slsqp, &Auglag];

/// Suite problems SLSQP cannot pass, and why (each still has to end with a
/// truthful status: never `Converged` where the check fails).
const SLSQP_CANNOT: &[(&str, &str)] = &[
    ("hs039", "SLSQP stops on its relative change of f (ftol_rel 1e-12) with a KKT residual of about 7e-6 by the least-squares multipliers: stalled"),
    ("hs040", "as hs039 (KKT residual about 6e-6)"),
    ("hs071", "as hs039 (KKT residual about 6e-6)"),
    ("infeasible_disk_halfplane", "SLSQP has no infeasibility phase: it stops (roundoff limited) at a point that is not stationary for the violation: stalled"),
];

/// Suite problems AUGLAG cannot pass, and why.
const AUGLAG_CANNOT: &[(&str, &str)] = &[(
    "infeasible_disk_halfplane",
    "NLopt's AUGLAG has no infeasibility detection: it ends (NLopt failure) at a point that is not stationary for the violation: stalled",
)];

fn run_suite(solver: &dyn Solver, cannot: &[(&str, &str)]) {
    let settings = Settings::default();
    let mut failures = Vec::new();
    for p in suite::problems() {
        let out = solver.solve(&p.problem, &settings, None).expect("solve");
        let verdict = check(&out, &p.expected);
        println!(
            "{} {:28} {:18} it {:3} f = {:+.10e} viol {:.1e} kkt {:.1e} {}",
            solver.name(),
            p.name,
            out.status.to_string(),
            out.iterations,
            out.objective,
            out.max_violation,
            out.kkt_residual,
            if verdict.is_ok() { "passes" } else { "fails" }
        );
        assert_eq!(out.history.first().map(|r| r.iter), Some(0), "{}", p.name);
        assert_eq!(out.history.last().map(|r| r.iter), Some(out.iterations));
        assert!(out.stats.objective > 0 && out.stats.total_time_s > 0.0);
        assert_eq!(out.x.len(), p.problem.num_vars());
        assert_eq!(out.lambda.len(), p.problem.num_cons());
        let excused = cannot.iter().any(|(n, _)| *n == p.name);
        match verdict {
            Ok(()) => {}
            Err(e) if excused => assert_ne!(out.status, Status::Converged, "{}: {e}", p.name),
            Err(e) => failures.push(format!("{}: {e}", p.name)),
        }
    }
    assert!(failures.is_empty(), "failures:\n{}", failures.join("\n"));
}

#[test]
fn shared_problem_suite_slsqp() {
    run_suite(&Slsqp, SLSQP_CANNOT);
}

#[test]
fn shared_problem_suite_auglag() {
    run_suite(&Auglag, AUGLAG_CANNOT);
}

#[test]
fn deterministic() {
    for s in [&Slsqp as &dyn Solver, &Auglag] {
        for name in ["hs071", "hs076"] {
            let p = suite::problem(name).unwrap();
            let a = s.solve(&p.problem, &Settings::default(), None).unwrap();
            let b = s.solve(&p.problem, &Settings::default(), None).unwrap();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.x), bits(&b.x), "{} {name}", s.name());
            assert_eq!(bits(&a.lambda), bits(&b.lambda), "{} {name}", s.name());
            assert_eq!(a.stats.objective, b.stats.objective);
        }
    }
}

#[test]
fn multipliers_follow_the_api_convention() {
    // hs076: three inequality rows, x3 >= 0 active
    let p = suite::problem("hs076").unwrap();
    let out = Slsqp.solve(&p.problem, &Settings::default(), None).unwrap();
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    assert!(out.kkt_residual <= 1e-6);
    // rows are `>= 0`: an active one has lambda <= 0 (Lagrangian f + lambda g)
    assert!(out.lambda.iter().all(|&l| l <= 0.0), "{:?}", out.lambda);
    assert!(out.lambda.iter().any(|&l| l < -1e-3), "{:?}", out.lambda);
    // one record per SLSQP iteration
    assert_eq!(out.history.len(), out.iterations + 1);
    assert_eq!(out.counters["inequalities"], 3);
}

#[test]
fn limits_are_never_convergence() {
    for s in [&Slsqp as &dyn Solver, &Auglag] {
        let p = suite::problem("hs071").unwrap();
        let out = s
            .solve(
                &p.problem,
                &Settings::default().with_max_iterations(3),
                None,
            )
            .unwrap();
        assert_eq!(out.status, Status::IterationLimit, "{}", out.message);
        if s.name() == "slsqp" {
            // maxeval = 3, plus the adapter's final measure
            assert_eq!(out.stats.objective, 3 + 1);
        } else {
            // AUGLAG's outer loop evaluates a few points beyond maxeval
            assert!(out.stats.objective <= 3 + 4, "{}", out.stats.objective);
        }
        let p = suite::problem("rosenbrock_ext10").unwrap();
        let out = s
            .solve(&p.problem, &Settings::default().with_time_limit(1e-9), None)
            .unwrap();
        assert_eq!(
            out.status,
            Status::TimeLimit,
            "{} {}",
            s.name(),
            out.message
        );
    }
}

#[test]
fn options_are_checked() {
    ctp_adapter::options::check_table(SLSQP_OPTIONS).unwrap();
    ctp_adapter::options::check_table(AUGLAG_OPTIONS).unwrap();
    let e = Slsqp
        .check_settings(&Settings::default().with_option("lbfgs_memory", "5"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unknown slsqp option `lbfgs_memory`") && e.contains("ftol_rel"),
        "{e}"
    );
    let e = Auglag
        .check_settings(&Settings::default().with_option("ftol_rel", "-1"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("ftol_rel") && e.contains("real >= 0"), "{e}");
    assert!(Auglag
        .check_settings(&Settings::default().with_option("lbfgs_memory", "5"))
        .is_ok());
}

/// A panic in an evaluation must not cross NLopt's C frames: it becomes an
/// internal error.
#[test]
fn a_panic_in_an_evaluation_is_an_error() {
    struct Boom<'a>(&'a dyn Nlp, std::sync::atomic::AtomicUsize);
    impl Nlp for Boom<'_> {
        fn num_vars(&self) -> usize {
            self.0.num_vars()
        }
        fn num_cons(&self) -> usize {
            self.0.num_cons()
        }
        fn var_bounds(&self) -> (&[f64], &[f64]) {
            self.0.var_bounds()
        }
        fn con_bounds(&self) -> (&[f64], &[f64]) {
            self.0.con_bounds()
        }
        fn initial_point(&self) -> &[f64] {
            self.0.initial_point()
        }
        fn objective(&self, x: &[f64]) -> f64 {
            if self.1.fetch_add(1, std::sync::atomic::Ordering::Relaxed) == 3 {
                panic!("deliberate panic in the objective");
            }
            self.0.objective(x)
        }
        fn gradient(&self, x: &[f64], g: &mut [f64]) {
            self.0.gradient(x, g)
        }
        fn constraints(&self, x: &[f64], g: &mut [f64]) {
            self.0.constraints(x, g)
        }
        fn jacobian_structure(&self) -> &ctp_solvers::Sparsity {
            self.0.jacobian_structure()
        }
        fn jacobian_values(&self, x: &[f64], v: &mut [f64]) {
            self.0.jacobian_values(x, v)
        }
        fn hessian_structure(&self) -> &ctp_solvers::Sparsity {
            self.0.hessian_structure()
        }
        fn hessian_values(&self, x: &[f64], s: f64, l: &[f64], v: &mut [f64]) {
            self.0.hessian_values(x, s, l, v)
        }
    }
    let p = suite::problem("hs071").unwrap();
    let boom = Boom(&p.problem, Default::default());
    let e = Slsqp
        .solve(&boom, &Settings::default(), None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("slsqp failed") && e.contains("deliberate panic"),
        "{e}"
    );
}

/// Scenario 1 through the whole pipeline by name from a registry (a
/// truthful status; docs/backends-external.md says why it does not verify
/// within the time limit).
#[test]
fn scenario1_through_the_pipeline() {
    ctp_adapter::testing::scenario1_through_the_pipeline(Box::new(Slsqp), 4.0);
}

/// The evaluation budget stops the backend (the contract's check).
#[test]
fn stops_at_the_evaluation_budget() {
    for s in SOLVERS {
        ctp_solvers::suite::run_check(*s, "evaluation_limit", &Settings::default()).unwrap();
    }
}
