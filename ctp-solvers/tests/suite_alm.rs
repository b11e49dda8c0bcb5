//! ALM-specific checks (the shared suite and the backend contract run over
//! every backend in `tests/contract.rs`).

use ctp_autodiff::Nlp;
use ctp_solvers::alm::Alm;
use ctp_solvers::suite::{self, check};
use ctp_solvers::{Settings, Solver, SolverError, Status, WarmStart};

#[test]
fn multipliers_follow_the_api_convention() {
    let p = suite::problem("hs071").unwrap();
    let out = Alm.solve(&p.problem, &Settings::default(), None).unwrap();
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    // x1 at its lower bound: z = z_u - z_l < 0; product row active at its
    // lower bound: lambda < 0 (Lagrangian f + lambda^T g).
    assert!(out.z[0] < -1e-3, "z = {:?}", out.z);
    assert!(out.lambda[0] < 0.0, "lambda = {:?}", out.lambda);
    assert!(out.kkt_residual < 1e-5, "kkt {}", out.kkt_residual);
    // Penalty recorded per outer iteration, never decreasing.
    assert!(out.history.windows(2).all(|w| w[1].penalty >= w[0].penalty));
}

#[test]
fn warm_start_multipliers_are_used() {
    let mut p = suite::problem("hs071").unwrap();
    let cold = Alm.solve(&p.problem, &Settings::default(), None).unwrap();
    assert_eq!(cold.status, Status::Converged);
    p.problem.set_initial_point(&cold.x);
    let warm = WarmStart {
        lambda: cold.lambda.clone(),
        z: cold.z.clone(),
    };
    let s = Settings {
        warm_start: true,
        ..Settings::default()
    };
    let hot = Alm.solve(&p.problem, &s, Some(&warm)).unwrap();
    println!(
        "alm cold {} outer, warm {} outer",
        cold.iterations, hot.iterations
    );
    check(&hot, &p.expected).unwrap();
    assert!(hot.iterations < cold.iterations);
}

#[test]
fn iteration_and_time_limits() {
    let p = suite::problem("hs071").unwrap();
    let out = Alm
        .solve(
            &p.problem,
            &Settings::default().with_max_iterations(1),
            None,
        )
        .unwrap();
    assert_eq!(out.status, Status::IterationLimit);
    assert_eq!(out.iterations, 1);
    let out = Alm
        .solve(
            &p.problem,
            &Settings::default().with_time_limit(1e-12),
            None,
        )
        .unwrap();
    assert_eq!(out.status, Status::TimeLimit);
}

#[test]
fn max_iterations_bounds_the_inner_iterations() {
    // Rosenbrock in 10 variables: one outer iteration (no rows) whose inner
    // solve takes more than 15 projected Newton iterations.
    let p = suite::problem("rosenbrock_ext10").unwrap();
    let full = Alm.solve(&p.problem, &Settings::default(), None).unwrap();
    assert_eq!(full.status, Status::Converged, "{}", full.message);
    let inner = full.counters["inner_iterations"];
    assert!(inner > 15, "{inner} inner iterations");
    let cut = Alm
        .solve(
            &p.problem,
            &Settings::default().with_max_iterations(15),
            None,
        )
        .unwrap();
    assert_eq!(cut.status, Status::IterationLimit, "{}", cut.message);
    assert_eq!(cut.counters["inner_iterations"], 15, "{}", cut.message);
    assert!(cut.iterations <= 15 && cut.iterations == cut.history.len() - 1);
    // with rows: the total over the outer iterations
    let p = suite::problem("hs071").unwrap();
    let full = Alm.solve(&p.problem, &Settings::default(), None).unwrap();
    let inner = full.counters["inner_iterations"] as usize;
    assert!(
        full.iterations > 1 && inner > full.iterations,
        "{}",
        full.message
    );
    let limit = inner / 2;
    let cut = Alm
        .solve(
            &p.problem,
            &Settings::default().with_max_iterations(limit),
            None,
        )
        .unwrap();
    assert_eq!(cut.status, Status::IterationLimit, "{}", cut.message);
    assert!(cut.counters["inner_iterations"] as usize <= limit);
}

#[test]
fn options_are_checked() {
    let p = suite::problem("hs035").unwrap();
    let ok = Settings::default()
        .with_option("rho_init", "100")
        .with_option("inner_max_iter", "50");
    let out = Alm.solve(&p.problem, &ok, None).unwrap();
    assert!(check(&out, &p.expected).is_ok());
    assert_eq!(out.history[0].penalty, 100.0);
    let bad = Settings::default().with_option("no_such_option", "1");
    assert!(matches!(
        Alm.solve(&p.problem, &bad, None),
        Err(SolverError::InvalidSetting { .. })
    ));
}

/// Without the `ipopt` feature the registry explains how to get Ipopt.
#[cfg(not(feature = "ipopt"))]
#[test]
fn ipopt_unavailable_without_feature() {
    match ctp_solvers::backend("ipopt") {
        Err(SolverError::Unavailable(msg)) => assert!(msg.contains("--features ipopt"), "{msg}"),
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("ipopt available without the feature"),
    }
}

/// Delegates to a problem and counts non-finite objective values.
struct Probe<'a> {
    inner: &'a dyn Nlp,
    nonfinite: std::sync::atomic::AtomicUsize,
}

impl Nlp for Probe<'_> {
    fn num_vars(&self) -> usize {
        self.inner.num_vars()
    }
    fn num_cons(&self) -> usize {
        self.inner.num_cons()
    }
    fn var_bounds(&self) -> (&[f64], &[f64]) {
        self.inner.var_bounds()
    }
    fn con_bounds(&self) -> (&[f64], &[f64]) {
        self.inner.con_bounds()
    }
    fn initial_point(&self) -> &[f64] {
        self.inner.initial_point()
    }
    fn objective(&self, x: &[f64]) -> f64 {
        let v = self.inner.objective(x);
        if !v.is_finite() {
            self.nonfinite
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        v
    }
    fn gradient(&self, x: &[f64], grad: &mut [f64]) {
        self.inner.gradient(x, grad)
    }
    fn constraints(&self, x: &[f64], g: &mut [f64]) {
        self.inner.constraints(x, g)
    }
    fn jacobian_structure(&self) -> &ctp_autodiff::Sparsity {
        self.inner.jacobian_structure()
    }
    fn jacobian_values(&self, x: &[f64], vals: &mut [f64]) {
        self.inner.jacobian_values(x, vals)
    }
    fn hessian_structure(&self) -> &ctp_autodiff::Sparsity {
        self.inner.hessian_structure()
    }
    fn hessian_values(&self, x: &[f64], sigma: f64, lambda: &[f64], vals: &mut [f64]) {
        self.inner.hessian_values(x, sigma, lambda, vals)
    }
}

#[test]
fn nan_region_is_entered_and_left() {
    let p = suite::problem("nan_log").unwrap();
    let probe = Probe {
        inner: &p.problem,
        nonfinite: Default::default(),
    };
    let out = Alm.solve(&probe, &Settings::default(), None).unwrap();
    let hits = probe.nonfinite.load(std::sync::atomic::Ordering::Relaxed);
    assert!(
        hits > 0,
        "the first Newton step should land in the NaN region"
    );
    assert_eq!(out.status, Status::Converged);
    check(&out, &p.expected).unwrap();
}

struct LogTerm;
impl ctp_autodiff::Term<1> for LogTerm {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: ctp_autodiff::Scalar>(&self, x: &[S; 1], out: &mut ctp_autodiff::Out<'_, S>) {
        out.set(0, (x[0] - 2.0).powi(2) + x[0].ln());
    }
}

#[test]
fn nan_at_the_start_is_an_evaluation_error() {
    let mut b = ctp_autodiff::ProblemBuilder::new();
    b.add_var(ctp_autodiff::VarSpec {
        name: "x".into(),
        lo: -5.0,
        hi: -1.0,
        start: -2.0,
    });
    b.add_objective("f", LogTerm, [0]);
    let p = b.build().unwrap();
    let out = Alm.solve(&p, &Settings::default(), None).unwrap();
    assert_eq!(out.status, Status::EvaluationError, "{}", out.message);
    assert!(out.history.is_empty());
}

/// Solve the coarsest grid (N_c = 25) of `scenarios/<name>.json` from the
/// straight-line start and require convergence.
fn coarse_grid(name: &str) {
    use ctp_model::problems::Problem1;
    let path = format!("{}/../scenarios/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let scenario = ctp_model::scenario::Scenario::load(path).unwrap();
    let mission = ctp_model::Mission::from_scenario(&scenario);
    let d = mission.discretization.clone();
    let mut p4 = Problem1::new(mission)
        .to_virtual_time()
        .to_flat_outputs()
        .discretize(d)
        .unwrap();
    p4.set_collocation(25);
    let nlp = p4.build(&p4.initial_guess()).unwrap();
    let s = Settings::default()
        .with_max_iterations(3000)
        .with_print_level(
            std::env::var("ALM_PRINT")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(1),
        );
    let t = std::time::Instant::now();
    let out = Alm.solve(&nlp, &s, None).unwrap();
    println!(
        "{name} N_c=25: {} after {} outer iterations in {:.1} s, f = {:.8}, viol = {:.1e}, {}",
        out.status,
        out.iterations,
        t.elapsed().as_secs_f64(),
        out.objective,
        out.max_violation,
        out.message
    );
    assert_eq!(out.status, Status::Converged, "{}", out.message);
}

/// The coarsest trajectory NLP of `scenarios/scenario1.json` (N_c = 25, 122
/// variables, 837 rows): a real, nonconvex problem of this project. Ignored by
/// default (the full pipeline runs in the root crate's `tests/scenarios.rs`);
/// run with `--ignored --nocapture`. Converges in 7 outer / about 600 inner
/// iterations (about 3 s on a loaded machine) to f = 0.339878, feasible to
/// 1e-11 (Ipopt: f = 0.339885 in 56 iterations). The earlier
/// bounded-slack trust-region inner solver hit its iteration limit here.
#[test]
#[ignore]
fn scenario1_coarse_grid() {
    coarse_grid("scenario1");
}

/// The same for scenario 2 (N_c = 25, 183 variables, 1241 rows; three
/// vehicles): 8 outer / about 1260 inner iterations (about 15 s on a loaded
/// machine), f = 0.532074, feasible to 1e-11.
#[test]
#[ignore]
fn scenario2_coarse_grid() {
    coarse_grid("scenario2");
}

#[test]
fn check_settings_uses_the_option_table() {
    assert!(Alm
        .check_settings(&Settings::default().with_option("rho_factor", "2"))
        .is_ok());
    for (k, v) in [("rho_factor", "1"), ("inner_max_iter", "0"), ("qp", "dual")] {
        let e = Alm
            .check_settings(&Settings::default().with_option(k, v))
            .unwrap_err()
            .to_string();
        assert!(e.contains("rho_init"), "{k}={v}: {e}");
    }
}
