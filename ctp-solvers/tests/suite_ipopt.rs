//! Ipopt-specific checks (the shared suite and the backend contract run
//! over every backend in `tests/contract.rs`).
#![cfg(feature = "ipopt")]

use ctp_autodiff::Nlp;
use ctp_solvers::ipopt::Ipopt;
use ctp_solvers::suite::{self, check};
use ctp_solvers::{Settings, Solver, Status, WarmStart};

#[test]
fn history_and_multipliers_follow_the_api_convention() {
    let p = suite::problem("hs071").unwrap();
    let out = Ipopt.solve(&p.problem, &Settings::default(), None).unwrap();
    assert_eq!(out.status, Status::Converged);
    // One record per iteration, starting at 0, barrier parameter decreasing.
    assert_eq!(out.history[0].iter, 0);
    assert_eq!(out.history.last().unwrap().iter, out.iterations);
    assert!(out.history.last().unwrap().penalty < out.history[0].penalty);
    // x1 sits at its lower bound 1: z = z_U - z_L < 0 there, and
    // grad f + J^T lambda + z = 0.
    assert!(out.z[0] < -1e-3, "z = {:?}", out.z);
    assert!(out.kkt_residual < 1e-6, "kkt {}", out.kkt_residual);
    // Product constraint active at its lower bound: lambda <= 0 in f + lambda g.
    assert!(out.lambda[0] < 0.0, "lambda = {:?}", out.lambda);
}

#[test]
fn warm_start_reduces_iterations() {
    let mut p = suite::problem("hs071").unwrap();
    let cold = Ipopt.solve(&p.problem, &Settings::default(), None).unwrap();
    assert_eq!(cold.status, Status::Converged);
    // Restart from a slightly perturbed solution with its multipliers.
    let x0: Vec<f64> = cold.x.iter().map(|v| v * (1.0 + 1e-3)).collect();
    p.problem.set_initial_point(&x0);
    let cold2 = Ipopt.solve(&p.problem, &Settings::default(), None).unwrap();
    let warm = WarmStart {
        lambda: cold.lambda.clone(),
        z: cold.z.clone(),
    };
    let s = Settings {
        warm_start: true,
        ..Settings::default()
    };
    let hot = Ipopt.solve(&p.problem, &s, Some(&warm)).unwrap();
    println!(
        "cold {} / cold from near x* {} / warm {}",
        cold.iterations, cold2.iterations, hot.iterations
    );
    assert_eq!(hot.status, Status::Converged);
    assert!(check(&hot, &p.expected).is_ok());
    assert!(
        hot.iterations < cold2.iterations && hot.iterations < cold.iterations,
        "warm {} vs cold {} / {}",
        hot.iterations,
        cold.iterations,
        cold2.iterations
    );
}

#[test]
fn four_threads_at_once() {
    let names = ["hs071", "hs040", "rosenbrock_ext10", "hs076"];
    std::thread::scope(|sc| {
        let handles: Vec<_> = names
            .iter()
            .map(|&name| {
                sc.spawn(move || {
                    let mut results = Vec::new();
                    for _ in 0..5 {
                        let p = suite::problem(name).unwrap();
                        let out = Ipopt.solve(&p.problem, &Settings::default(), None).unwrap();
                        results.push(check(&out, &p.expected).map(|_| out.x));
                    }
                    (name, results)
                })
            })
            .collect();
        for h in handles {
            let (name, results) = h.join().expect("thread panicked");
            for r in &results {
                assert!(r.is_ok(), "{name}: {r:?}");
            }
            // Serialized solves are also identical to each other.
            assert!(results.windows(2).all(|w| w[0] == w[1]), "{name}");
        }
    });
}

#[test]
fn iteration_and_time_limits() {
    let p = suite::problem("rosenbrock_2d").unwrap();
    let out = Ipopt
        .solve(
            &p.problem,
            &Settings::default().with_max_iterations(3),
            None,
        )
        .unwrap();
    assert_eq!(out.status, Status::IterationLimit);
    assert_eq!(out.iterations, 3);
    let out = Ipopt
        .solve(&p.problem, &Settings::default().with_time_limit(1e-9), None)
        .unwrap();
    assert_eq!(out.status, Status::TimeLimit, "{}", out.message);
}

#[test]
fn pass_through_options() {
    let p = suite::problem("hs071").unwrap();
    let s = Settings::default()
        .with_option("mu_strategy", "adaptive")
        .with_option("max_iter", "4")
        .with_option("bound_push", "1e-2");
    let out = Ipopt.solve(&p.problem, &s, None).unwrap();
    assert_eq!(out.status, Status::IterationLimit);
    let bad = Settings::default().with_option("no_such_option", "1");
    assert!(Ipopt.solve(&p.problem, &bad, None).is_err());
}

#[test]
fn an_option_the_build_cannot_use_is_named() {
    // ctp's table accepts every Ipopt linear solver; Debian's Ipopt has
    // MUMPS only, so MA57 fails at solve time with Invalid_Option
    let p = suite::problem("hs071").unwrap();
    let s = Settings::default().with_option("linear_solver", "ma57");
    match Ipopt.solve(&p.problem, &s, None) {
        Err(e) => {
            let e = e.to_string();
            assert!(e.contains("linear_solver") && e.contains("ma57"), "{e}");
        }
        // (a build with HSL solves it)
        Ok(out) => assert_eq!(out.status, Status::Converged),
    }
}

/// Delegates to a problem, counts non-finite objective values and can panic.
struct Probe<'a> {
    inner: &'a dyn Nlp,
    nonfinite: std::sync::atomic::AtomicUsize,
    calls: std::sync::atomic::AtomicUsize,
    panic_after: Option<usize>,
}

impl<'a> Probe<'a> {
    fn new(inner: &'a dyn Nlp, panic_after: Option<usize>) -> Self {
        Self {
            inner,
            nonfinite: Default::default(),
            calls: Default::default(),
            panic_after,
        }
    }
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
        use std::sync::atomic::Ordering::Relaxed;
        let k = self.calls.fetch_add(1, Relaxed);
        if self.panic_after.is_some_and(|p| k >= p) {
            panic!("probe: deliberate panic in the objective");
        }
        let v = self.inner.objective(x);
        if !v.is_finite() {
            self.nonfinite.fetch_add(1, Relaxed);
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
    let probe = Probe::new(&p.problem, None);
    let out = Ipopt.solve(&probe, &Settings::default(), None).unwrap();
    let hits = probe.nonfinite.load(std::sync::atomic::Ordering::Relaxed);
    println!(
        "nan_log: {hits} NaN objective values, status {}",
        out.status
    );
    assert!(
        hits > 0,
        "the test problem should send Ipopt into the NaN region"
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
    let out = Ipopt.solve(&p, &Settings::default(), None).unwrap();
    assert_eq!(out.status, Status::EvaluationError, "{}", out.message);
}

#[test]
fn a_panic_in_a_callback_is_caught() {
    let p = suite::problem("hs071").unwrap();
    let probe = Probe::new(&p.problem, Some(3));
    match Ipopt.solve(&probe, &Settings::default(), None) {
        Err(ctp_solvers::SolverError::Internal { backend, reason }) => {
            assert_eq!(backend, "ipopt");
            assert!(reason.contains("deliberate panic"), "{reason}");
        }
        other => panic!("expected an internal error, got {other:?}"),
    }
    // Ipopt (and the lock) are still usable afterwards.
    let out = Ipopt.solve(&p.problem, &Settings::default(), None).unwrap();
    check(&out, &p.expected).unwrap();
}

/// The coarsest trajectory NLP of `scenarios/scenario1.json` (N_c = 25):
/// a real, nonconvex problem of this project; ignored by default (run with
/// `--ignored --nocapture`).
#[test]
#[ignore]
fn scenario1_coarse_grid() {
    use ctp_model::problems::Problem1;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/scenario1.json");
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
    let t = std::time::Instant::now();
    let out = Ipopt.solve(&nlp, &Settings::default(), None).unwrap();
    println!(
        "scenario1 N_c=25: {} after {} iterations in {:.2} s, f = {:.8}, viol = {:.1e}, {}",
        out.status,
        out.iterations,
        t.elapsed().as_secs_f64(),
        out.objective,
        out.max_violation,
        out.message
    );
    assert_eq!(out.status, Status::Converged, "{}", out.message);
}

#[test]
fn check_settings_rejects_unknown_and_mistyped_options_before_a_solve() {
    for (k, v, needle) in [
        ("nonsense", "1", "unknown ipopt option `nonsense`"),
        ("tol", "abc", "expected real > 0"),
        ("mu_strategy", "fast", "monotone|adaptive"),
        ("max_iter", "1.5", "integer"),
    ] {
        let e = Ipopt
            .check_settings(&Settings::default().with_option(k, v))
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{k}={v}: {e}");
        assert!(e.contains("mu_strategy"), "lists the known keys: {e}");
    }
    // a typed integer literal for a Number option is passed as a number
    let p = suite::problem("hs071").unwrap();
    let s = Settings::default()
        .with_option("tol", "1")
        .with_option("sb", "yes");
    assert!(Ipopt.check_settings(&s).is_ok());
    assert!(Ipopt.solve(&p.problem, &s, None).is_ok());
}
