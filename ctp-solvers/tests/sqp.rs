//! Tests of the built-in SQP backend on small problems with exact derivatives.
//!
//! Longer than 800 lines: one test binary for the SQP's small problems and their terms (each binary costs CI a link).
#![allow(clippy::needless_range_loop)]

use ctp_autodiff::{Nlp, Out, Problem, ProblemBuilder, RowSpec, Scalar, Term, VarSpec};
use ctp_solvers::sqp::Sqp;
use ctp_solvers::{HessianMode, Outcome, Settings, Solver, SolverError, Status, WarmStart};

const INF: f64 = f64::INFINITY;

fn var(name: &str, lo: f64, hi: f64, start: f64) -> VarSpec {
    VarSpec {
        name: name.into(),
        lo,
        hi,
        start,
    }
}

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

fn solve(p: &Problem, s: &Settings) -> Outcome {
    let out = Sqp.solve(p, s, None).expect("solve returns an outcome");
    check_outcome_shape(p, &out);
    out
}

/// Invariants every outcome must satisfy.
fn check_outcome_shape(p: &Problem, out: &Outcome) {
    assert_eq!(out.solver, "sqp");
    assert_eq!(out.x.len(), p.num_vars());
    assert_eq!(out.lambda.len(), p.num_cons());
    assert_eq!(out.z.len(), p.num_vars());
    assert_eq!(
        out.history.len(),
        out.iterations + 1,
        "one record per iteration plus iteration 0"
    );
    for (k, r) in out.history.iter().enumerate() {
        assert_eq!(r.iter, k);
    }
    assert_eq!(out.history[0].step_length, 0.0);
    if out.status == Status::Converged {
        assert!(
            out.max_violation <= 1e-6,
            "converged with violation {}",
            out.max_violation
        );
    }
    assert!(out.stats.objective >= 1 && out.stats.constraints >= 1);
    assert!(out.stats.total_time_s >= out.stats.eval_time_s);
}

// ---------------------------------------------------------------------------
// Terms.

/// HS071 objective x1 x4 (x1 + x2 + x3) + x3.
struct Hs071Obj;
impl Term<4> for Hs071Obj {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 4], out: &mut Out<'_, S>) {
        out.set(0, x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]);
    }
}

/// HS071 rows: product (>= 25) and sum of squares (= 40).
struct Hs071Cons;
impl Term<4> for Hs071Cons {
    fn outputs(&self) -> usize {
        2
    }
    fn eval<S: Scalar>(&self, x: &[S; 4], out: &mut Out<'_, S>) {
        out.set(0, x[0] * x[1] * x[2] * x[3]);
        out.set(1, x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3]);
    }
}

fn hs071() -> Problem {
    let mut b = ProblemBuilder::new();
    let start = [1.0, 5.0, 5.0, 1.0];
    let v: Vec<usize> = (0..4)
        .map(|i| b.add_var(var(&format!("x{}", i + 1), 1.0, 5.0, start[i])))
        .collect();
    let vars = [v[0], v[1], v[2], v[3]];
    b.add_objective("obj", Hs071Obj, vars);
    b.add_constraint(
        "cons",
        Hs071Cons,
        vars,
        vec![RowSpec::ge("prod", 25.0), RowSpec::eq("sumsq", 40.0)],
    );
    b.build().unwrap()
}

const HS071_X: [f64; 4] = [
    1.0,
    4.742_999_637_093_15,
    3.821_149_977_923_53,
    1.379_408_293_289_97,
];
const HS071_F: f64 = 17.014_017_289_134_9;

/// Rosenbrock 100 (x2 - x1^2)^2 + (1 - x1)^2.
struct Rosen;
impl Term<2> for Rosen {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        let a = x[1] - x[0] * x[0];
        let b = -x[0] + 1.0;
        out.set(0, a * a * 100.0 + b * b);
    }
}

fn rosenbrock() -> Problem {
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -INF, INF, -1.2));
    let y = b.add_var(var("y", -INF, INF, 1.0));
    b.add_objective("rosen", Rosen, [x, y]);
    b.build().unwrap()
}

/// `sum_k w_k (x_k - t_k)^2` over two variables.
struct Quad2 {
    t: [f64; 2],
    w: [f64; 2],
}
impl Term<2> for Quad2 {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        let a = x[0] - self.t[0];
        let b = x[1] - self.t[1];
        out.set(0, a * a * self.w[0] + b * b * self.w[1]);
    }
}

/// One variable squared.
struct Square;
impl Term<1> for Square {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, x[0] * x[0]);
    }
}

/// The identity, `rows` times.
struct Ident(usize);
impl Term<1> for Ident {
    fn outputs(&self) -> usize {
        self.0
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        for i in 0..self.0 {
            out.set(i, x[0]);
        }
    }
}

/// `x - 2 sqrt(x)`: NaN for x < 0, minimum -1 at x = 1.
struct SqrtObj;
impl Term<1> for SqrtObj {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, x[0] - x[0].sqrt() * 2.0);
    }
}

/// Linear row `a x + b y`.
struct Lin2(f64, f64);
impl Term<2> for Lin2 {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        out.set(0, x[0] * self.0 + x[1] * self.1);
    }
}

/// Squared distance from `(cx, cy)`.
struct Dist2(f64, f64);
impl Term<2> for Dist2 {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        let a = x[0] - self.0;
        let b = x[1] - self.1;
        out.set(0, a * a + b * b);
    }
}

/// HS006 row 10 (x2 - x1^2).
struct Hs006Row;
impl Term<2> for Hs006Row {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        out.set(0, (x[1] - x[0] * x[0]) * 10.0);
    }
}

/// `(1 - x)^2`.
struct OneMinusSq;
impl Term<1> for OneMinusSq {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        let a = -x[0] + 1.0;
        out.set(0, a * a);
    }
}

// ---------------------------------------------------------------------------
// Tests.

#[test]
fn hs071_exact_hessian() {
    let p = hs071();
    let out = solve(&p, &Settings::default());
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    assert!(
        rel_close(out.objective, HS071_F, 1e-6),
        "f = {}",
        out.objective
    );
    for i in 0..4 {
        assert!(rel_close(out.x[i], HS071_X[i], 1e-6), "x = {:?}", out.x);
    }
    // Multiplier signs (Lagrangian f + lambda'g): the product row is active at
    // its lower bound, so its multiplier is <= 0; x1 sits at its lower bound.
    assert!(out.lambda[0] < 0.0, "lambda = {:?}", out.lambda);
    assert!(out.z[0] < 0.0, "z = {:?}", out.z);
    assert!(out.kkt_residual <= 1e-6);
    assert!(out.stats.hessian >= out.iterations);
    eprintln!("hs071 exact: {} iterations", out.iterations);
}

#[test]
fn hs071_damped_bfgs() {
    let p = hs071();
    let out = solve(
        &p,
        &Settings::default().with_hessian(HessianMode::DampedBfgs),
    );
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    assert!(
        rel_close(out.objective, HS071_F, 1e-6),
        "f = {}",
        out.objective
    );
    for i in 0..4 {
        assert!(rel_close(out.x[i], HS071_X[i], 1e-5), "x = {:?}", out.x);
    }
    assert_eq!(out.stats.hessian, 0, "BFGS mode evaluates no Hessian");
    eprintln!("hs071 bfgs: {} iterations", out.iterations);
}

#[test]
fn rosenbrock_unconstrained() {
    let p = rosenbrock();
    for mode in [HessianMode::Exact, HessianMode::DampedBfgs] {
        let out = solve(
            &p,
            &Settings::default()
                .with_hessian(mode)
                .with_optimality_tol(1e-9),
        );
        assert_eq!(out.status, Status::Converged, "{mode:?}: {}", out.message);
        assert!(
            (out.x[0] - 1.0).abs() < 1e-6 && (out.x[1] - 1.0).abs() < 1e-6,
            "{mode:?}: {:?}",
            out.x
        );
        assert!(out.objective < 1e-10);
        eprintln!("rosenbrock {mode:?}: {} iterations", out.iterations);
    }
}

#[test]
fn hs006_equality() {
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x1", -INF, INF, -1.2));
    let y = b.add_var(var("x2", -INF, INF, 1.0));
    b.add_objective("obj", OneMinusSq, [x]);
    b.add_constraint("c", Hs006Row, [x, y], vec![RowSpec::eq("c", 0.0)]);
    let p = b.build().unwrap();
    for mode in [HessianMode::Exact, HessianMode::DampedBfgs] {
        let out = solve(&p, &Settings::default().with_hessian(mode));
        assert_eq!(out.status, Status::Converged, "{mode:?}: {}", out.message);
        assert!(
            (out.x[0] - 1.0).abs() < 1e-6 && (out.x[1] - 1.0).abs() < 1e-6,
            "{:?}",
            out.x
        );
        eprintln!("hs006 {mode:?}: {} iterations", out.iterations);
    }
}

#[test]
fn infeasible_pair_is_locally_infeasible() {
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -INF, INF, 0.3));
    b.add_objective("x^2", Square, [x]);
    b.add_constraint(
        "pair",
        Ident(2),
        [x],
        vec![RowSpec::ge("x>=1", 1.0), RowSpec::le("x<=0", 0.0)],
    );
    let p = b.build().unwrap();
    for mode in [HessianMode::Exact, HessianMode::DampedBfgs] {
        let out = solve(&p, &Settings::default().with_hessian(mode));
        assert_eq!(
            out.status,
            Status::LocallyInfeasible,
            "{mode:?}: {} ({:?})",
            out.message,
            out.x
        );
        assert!(out.max_violation >= 0.5 - 1e-9, "{}", out.max_violation);
        // the rows that carry the infeasibility are named: both stay
        // violated at the l1-stationary point (x in [0, 1])
        assert!(
            out.message.contains("rows that stay violated")
                && out.message.contains("x>=1")
                && out.message.contains("x<=0"),
            "{mode:?}: {}",
            out.message
        );
        eprintln!(
            "infeasible {mode:?}: {} iterations, x = {:?}",
            out.iterations, out.x
        );
    }
}

#[test]
fn nonlinear_infeasible_is_locally_infeasible() {
    // |(x, y)|^2 <= 1 and x >= 2: the violation is minimized at x in [1, 2].
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -INF, INF, 0.0));
    let y = b.add_var(var("y", -INF, INF, 0.5));
    b.add_objective(
        "q",
        Quad2 {
            t: [0.0, 0.0],
            w: [1.0, 1.0],
        },
        [x, y],
    );
    b.add_constraint(
        "disk",
        Dist2(0.0, 0.0),
        [x, y],
        vec![RowSpec::le("disk", 1.0)],
    );
    b.add_constraint(
        "x>=2",
        Lin2(1.0, 0.0),
        [x, y],
        vec![RowSpec::ge("x>=2", 2.0)],
    );
    let p = b.build().unwrap();
    let out = solve(&p, &Settings::default());
    assert_eq!(
        out.status,
        Status::LocallyInfeasible,
        "{} ({:?})",
        out.message,
        out.x
    );
    assert!(out.max_violation > 1e-3);
    eprintln!(
        "nonlinear infeasible: {} iterations, x = {:?}",
        out.iterations, out.x
    );
}

#[test]
fn nan_trial_points_are_backtracked() {
    // Newton's full step from x = 4 lands at x = -4, where sqrt is NaN.
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -INF, INF, 4.0));
    b.add_objective("x - 2 sqrt x", SqrtObj, [x]);
    let p = b.build().unwrap();
    for mode in [HessianMode::Exact, HessianMode::DampedBfgs] {
        let out = solve(&p, &Settings::default().with_hessian(mode));
        assert_eq!(out.status, Status::Converged, "{mode:?}: {}", out.message);
        assert!(
            (out.x[0] - 1.0).abs() < 1e-6 && (out.objective + 1.0).abs() < 1e-9,
            "{:?}",
            out.x
        );
        eprintln!("sqrt {mode:?}: {} iterations", out.iterations);
    }
}

#[test]
fn nan_at_start_is_evaluation_error() {
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -INF, INF, -1.0));
    b.add_objective("x - 2 sqrt x", SqrtObj, [x]);
    let p = b.build().unwrap();
    let out = solve(&p, &Settings::default());
    assert_eq!(out.status, Status::EvaluationError);
    assert_eq!(out.iterations, 0);
}

#[test]
fn fixed_variables_and_one_sided_rows() {
    // min (x-1)^2 + (y-2)^2, y fixed at 3 (lb == ub), x + y <= 3.5, x - y >= -10.
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -INF, INF, 0.0));
    let y = b.add_var(var("y", 3.0, 3.0, 3.0));
    b.add_objective(
        "q",
        Quad2 {
            t: [1.0, 2.0],
            w: [1.0, 1.0],
        },
        [x, y],
    );
    b.add_constraint("sum", Lin2(1.0, 1.0), [x, y], vec![RowSpec::le("sum", 3.5)]);
    b.add_constraint(
        "diff",
        Lin2(1.0, -1.0),
        [x, y],
        vec![RowSpec::ge("diff", -10.0)],
    );
    b.add_constraint(
        "free",
        Lin2(1.0, 2.0),
        [x, y],
        vec![RowSpec::range("free", -INF, INF)],
    );
    let p = b.build().unwrap();
    let out = solve(&p, &Settings::default());
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    assert!(
        (out.x[0] - 0.5).abs() < 1e-7 && out.x[1] == 3.0,
        "{:?}",
        out.x
    );
    // Stationarity: d/dx: 2(x-1) + lambda_sum + lambda_diff = 0 -> lambda_sum = 1.
    assert!((out.lambda[0] - 1.0).abs() < 1e-6, "{:?}", out.lambda);
    assert!(out.lambda[1].abs() < 1e-6 && out.lambda[2].abs() < 1e-9);
    // d/dy: 2(y-2) + lambda_sum + z_y = 0 -> z_y = -3.
    assert!((out.z[1] + 3.0).abs() < 1e-6, "{:?}", out.z);
}

/// Many inactive rows (circles far away) plus one active circle: screening
/// must give the same answer as the full QP.
fn many_rows() -> Problem {
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -50.0, 50.0, -4.0));
    let y = b.add_var(var("y", -50.0, 50.0, 0.1));
    b.add_objective(
        "go east",
        Quad2 {
            t: [4.0, 0.0],
            w: [1.0, 1.0],
        },
        [x, y],
    );
    // The straight line from (-4, 0.1) to (4, 0) cuts the unit obstacle at the origin.
    b.add_constraint(
        "obst",
        Dist2(0.0, 0.0),
        [x, y],
        vec![RowSpec::ge("obst", 1.0)],
    );
    for k in 0..2000 {
        let a = k as f64 * 0.0031415;
        let (cx, cy) = (30.0 * a.cos(), 30.0 * a.sin() + 5.0);
        b.add_constraint(
            format!("far{k}"),
            Dist2(cx, cy),
            [x, y],
            vec![RowSpec::ge(format!("far{k}"), 1.0)],
        );
    }
    b.build().unwrap()
}

#[test]
fn screening_matches_full_qp() {
    let p = many_rows();
    let screened = solve(&p, &Settings::default());
    let full = solve(&p, &Settings::default().with_option("screening", "false"));
    assert_eq!(screened.status, Status::Converged, "{}", screened.message);
    assert_eq!(full.status, Status::Converged, "{}", full.message);
    for i in 0..2 {
        assert!(
            (screened.x[i] - full.x[i]).abs() < 1e-7,
            "{:?} vs {:?}",
            screened.x,
            full.x
        );
    }
    // The optimum is (4, 0): the obstacle is only in the way of the start.
    assert!(
        (screened.x[0] - 4.0).abs() < 1e-6 && screened.x[1].abs() < 1e-6,
        "{:?}",
        screened.x
    );
    eprintln!(
        "many rows: screened {} iterations ({:.3} s), full {} iterations ({:.3} s)",
        screened.iterations, screened.stats.total_time_s, full.iterations, full.stats.total_time_s
    );
}

#[test]
fn obstacle_active_at_optimum() {
    // Target inside the obstacle: the optimum lies on the circle, nearest point.
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -INF, INF, -3.0));
    let y = b.add_var(var("y", -INF, INF, 0.0));
    b.add_objective(
        "q",
        Quad2 {
            t: [0.6, 0.8],
            w: [1.0, 1.0],
        },
        [x, y],
    );
    b.add_constraint(
        "obst",
        Dist2(0.0, 0.0),
        [x, y],
        vec![RowSpec::ge("obst", 4.0)],
    );
    let p = b.build().unwrap();
    let out = solve(&p, &Settings::default());
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    assert!(
        (out.x[0] - 1.2).abs() < 1e-6 && (out.x[1] - 1.6).abs() < 1e-6,
        "{:?}",
        out.x
    );
    assert!((out.objective - 1.0).abs() < 1e-6);
    // lambda: 2(x - t) + lambda * 2x = 0 -> lambda = -(x - t)/x = -0.5.
    assert!((out.lambda[0] + 0.5).abs() < 1e-6, "{:?}", out.lambda);
}

fn history_without_time(o: &Outcome) -> Vec<(usize, u64, u64, u64, u64, u64)> {
    o.history
        .iter()
        .map(|r| {
            (
                r.iter,
                r.objective.to_bits(),
                r.primal_infeasibility.to_bits(),
                r.dual_infeasibility.to_bits(),
                r.step_length.to_bits(),
                r.penalty.to_bits(),
            )
        })
        .collect()
}

#[test]
fn deterministic() {
    for p in [hs071(), many_rows()] {
        for mode in [HessianMode::Exact, HessianMode::DampedBfgs] {
            let s = Settings::default().with_hessian(mode);
            let a = solve(&p, &s);
            let b = solve(&p, &s);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.x), bits(&b.x));
            assert_eq!(bits(&a.lambda), bits(&b.lambda));
            assert_eq!(bits(&a.z), bits(&b.z));
            assert_eq!(history_without_time(&a), history_without_time(&b));
            assert_eq!(a.status, b.status);
            assert_eq!(a.stats.objective, b.stats.objective);
        }
    }
}

#[test]
fn warm_start_from_solution() {
    let p = hs071();
    let cold = solve(&p, &Settings::default());
    assert_eq!(cold.status, Status::Converged);
    let mut p2 = hs071();
    p2.set_initial_point(&cold.x);
    let warm = WarmStart {
        lambda: cold.lambda.clone(),
        z: cold.z.clone(),
    };
    let s = Settings {
        warm_start: true,
        ..Settings::default()
    };
    let out = Sqp.solve(&p2, &s, Some(&warm)).unwrap();
    check_outcome_shape(&p2, &out);
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    assert!(
        out.iterations <= 1,
        "warm start took {} iterations",
        out.iterations
    );
    // Wrong sizes are rejected.
    let bad = WarmStart {
        lambda: vec![0.0; 1],
        z: vec![],
    };
    assert!(matches!(
        Sqp.solve(&p2, &s, Some(&bad)),
        Err(SolverError::InvalidProblem(_))
    ));
}

#[test]
fn limits_are_reported() {
    let p = rosenbrock();
    let out = solve(&p, &Settings::default().with_max_iterations(3));
    assert_eq!(out.status, Status::IterationLimit);
    assert_eq!(out.iterations, 3);
    let out = solve(&many_rows(), &Settings::default().with_time_limit(1e-9));
    assert_eq!(out.status, Status::TimeLimit);
}

#[test]
fn invalid_settings_are_errors() {
    let p = hs071();
    for s in [
        Settings::default().with_feasibility_tol(-1e-6),
        Settings::default().with_optimality_tol(0.0),
        Settings::default().with_optimality_tol(f64::NAN),
        Settings::default().with_max_iterations(0),
        Settings::default().with_time_limit(-1.0),
        Settings::default().with_option("penalty_init", "-3"),
        Settings::default().with_option("screening", "maybe"),
        // unknown keys and typos are errors too (they used to be ignored)
        Settings::default().with_option("nonsense", "1"),
        Settings::default().with_option("qpp", "dual"),
        Settings::default().with_option("tol", "abc"),
    ] {
        let e = Sqp.check_settings(&s).unwrap_err().to_string();
        assert!(
            e.contains("line_search") || s.options.is_empty(),
            "lists the known keys: {e}"
        );
        assert!(
            matches!(
                Sqp.solve(&p, &s, None),
                Err(SolverError::InvalidSetting { .. })
            ),
            "{s:?}"
        );
    }
    assert_eq!(Sqp.name(), "sqp");
    assert_eq!(ctp_solvers::backend("sqp").unwrap().name(), "sqp");
}

#[test]
fn prints_without_panicking() {
    let out = solve(&hs071(), &Settings::default().with_print_level(2));
    assert_eq!(out.status, Status::Converged);
}

/// Every problem of the shared suite, with the expected outcome of the suite.
fn run_suite(mode: HessianMode, qp: &str) {
    run_suite_with(mode, qp, "auto");
}

fn run_suite_with(mode: HessianMode, qp: &str, linalg: &str) {
    let mut failures = Vec::new();
    for sp in ctp_solvers::suite::problems() {
        let settings = Settings::default()
            .with_hessian(mode)
            .with_option("qp", qp)
            .with_option("linear_algebra", linalg);
        let out = Sqp
            .solve(&sp.problem, &settings, None)
            .expect("solve returns an outcome");
        check_outcome_shape(&sp.problem, &out);
        eprintln!(
            "suite {mode:?} qp={qp} linear_algebra={linalg} {:<26} {:<18} {:>4} iterations  f = {:.10e}  viol = {:.1e}",
            sp.name,
            out.status.to_string(),
            out.iterations,
            out.objective,
            out.max_violation
        );
        if let Err(e) = ctp_solvers::suite::check(&out, &sp.expected) {
            failures.push(format!("{}: {e}", sp.name));
        }
    }
    assert!(
        failures.is_empty(),
        "suite failures:\n{}",
        failures.join("\n")
    );
}

#[test]
fn suite_exact_hessian() {
    run_suite(HessianMode::Exact, "dual");
}

#[test]
fn suite_damped_bfgs() {
    run_suite(HessianMode::DampedBfgs, "dual");
}

/// The elastic clarabel QP alone (it is the fallback of the dual
/// active-set QP for inconsistent linearizations).
#[test]
fn suite_with_clarabel_qps_only() {
    run_suite(HessianMode::Exact, "clarabel");
    run_suite(HessianMode::DampedBfgs, "clarabel");
}

/// The sparse path (sparse Cholesky inertia tests, sparse interior-point
/// QP with row generation) and the dense path on every suite problem.
#[test]
fn suite_sparse_linear_algebra() {
    run_suite_with(HessianMode::Exact, "dual", "sparse");
    run_suite_with(HessianMode::Exact, "dual", "dense");
    run_suite_with(HessianMode::Exact, "clarabel", "sparse");
}

/// Sparse and dense paths reach the same point on the many-row problem and
/// on hs071; the sparse path is deterministic.
#[test]
fn sparse_path_matches_dense_and_is_deterministic() {
    for p in [hs071(), many_rows()] {
        let sp = Settings::default().with_option("linear_algebra", "sparse");
        let de = Settings::default().with_option("linear_algebra", "dense");
        let a = solve(&p, &sp);
        let b = solve(&p, &de);
        assert_eq!(a.status, Status::Converged, "{}", a.message);
        assert_eq!(b.status, Status::Converged, "{}", b.message);
        assert!(
            rel_close(a.objective, b.objective, 1e-6),
            "{} vs {}",
            a.objective,
            b.objective
        );
        for j in 0..a.x.len() {
            assert!(
                (a.x[j] - b.x[j]).abs() < 1e-4 * (1.0 + b.x[j].abs()),
                "x[{j}]"
            );
        }
        let a2 = solve(&p, &sp);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.x), bits(&a2.x));
        assert_eq!(bits(&a.lambda), bits(&a2.lambda));
        assert_eq!(history_without_time(&a), history_without_time(&a2));
    }
    let err = Sqp
        .solve(
            &hs071(),
            &Settings::default().with_option("linear_algebra", "banded"),
            None,
        )
        .unwrap_err();
    assert!(err.to_string().contains("linear_algebra"), "{err}");
}

#[test]
fn unknown_qp_option_is_rejected() {
    let err = Sqp
        .solve(
            &hs071(),
            &Settings::default().with_option("qp", "qpoases"),
            None,
        )
        .unwrap_err();
    assert!(err.to_string().contains("qp"), "{err}");
}

// ---------------------------------------------------------------------------
// A problem shaped like the real targets: a uniform cubic B-spline path in the
// plane (control points in km, duration in 100 s), thousands of mostly
// inactive obstacle and speed rows with 8-9 nonzeros each, a few equalities,
// and a straight-line start that cuts through obstacles.

fn bspline_weights(t: f64) -> [f64; 4] {
    let t2 = t * t;
    let t3 = t2 * t;
    [
        (1.0 - t).powi(3) / 6.0,
        (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
        (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
        t3 / 6.0,
    ]
}

fn bspline_dweights(t: f64) -> [f64; 4] {
    let t2 = t * t;
    [
        -(1.0 - t).powi(2) / 2.0,
        (9.0 * t2 - 12.0 * t) / 6.0,
        (-9.0 * t2 + 6.0 * t + 3.0) / 6.0,
        t2 / 2.0,
    ]
}

/// `|rho(t) - c|^2` for the point on segment with weights `w` (vars: x0..x3, y0..y3).
struct ObstacleRow {
    w: [f64; 4],
    c: [f64; 2],
}
impl Term<8> for ObstacleRow {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, v: &[S; 8], out: &mut Out<'_, S>) {
        let mut px = v[0] * self.w[0];
        let mut py = v[4] * self.w[0];
        for k in 1..4 {
            px += v[k] * self.w[k];
            py += v[4 + k] * self.w[k];
        }
        let dx = px - self.c[0];
        let dy = py - self.c[1];
        out.set(0, dx * dx + dy * dy);
    }
}

/// Speed margin `(vmax T)^2 - |rho'(t)|^2 * segs^2 >= 0` (vars: x0..x3, y0..y3, T).
struct SpeedRow {
    dw: [f64; 4],
    segs: f64,
    vmax: f64,
}
impl Term<9> for SpeedRow {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, v: &[S; 9], out: &mut Out<'_, S>) {
        let mut vx = v[0] * self.dw[0];
        let mut vy = v[4] * self.dw[0];
        for k in 1..4 {
            vx += v[k] * self.dw[k];
            vy += v[4 + k] * self.dw[k];
        }
        let s2 = (vx * vx + vy * vy) * (self.segs * self.segs);
        let vt = v[8] * self.vmax;
        out.set(0, vt * vt - s2);
    }
}

/// `w * |P_{i-1} - 2 P_i + P_{i+1}|^2` (vars: x_{i-1}, x_i, x_{i+1}, y_{i-1}, y_i, y_{i+1}).
struct Smooth(f64);
impl Term<6> for Smooth {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, v: &[S; 6], out: &mut Out<'_, S>) {
        let ax = v[0] - v[1] * 2.0 + v[2];
        let ay = v[3] - v[4] * 2.0 + v[5];
        out.set(0, (ax * ax + ay * ay) * self.0);
    }
}

/// The duration itself.
struct Duration;
impl Term<1> for Duration {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, v: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, v[0]);
    }
}

/// The circles `(center, radius)` the trajectory avoids.
const OBSTACLES: [([f64; 2], f64); 15] = [
    ([10.0, 1.0], 2.5),
    ([20.0, 2.5], 3.0),
    ([30.0, 3.0], 2.0),
    ([15.0, -8.0], 3.0),
    ([25.0, 10.0], 4.0),
    ([35.0, -6.0], 2.5),
    ([5.0, 12.0], 3.0),
    ([45.0, 15.0], 3.0),
    ([12.0, 20.0], 2.0),
    ([28.0, -18.0], 3.0),
    ([50.0, -10.0], 2.0),
    ([-5.0, -5.0], 2.0),
    ([38.0, 20.0], 3.0),
    ([22.0, -25.0], 2.0),
    ([8.0, -15.0], 2.5),
];

/// `m` control-point coordinates named `P[i].<axis>` within `bounds`,
/// starting on the straight line from `ends.0` to `ends.1`.
fn control_points(
    b: &mut ProblemBuilder,
    m: usize,
    axis: &str,
    bounds: (f64, f64),
    ends: (f64, f64),
) -> Vec<usize> {
    (0..m)
        .map(|i| {
            let s = i as f64 / (m - 1) as f64;
            b.add_var(var(
                &format!("P[{i}].{axis}"),
                bounds.0,
                bounds.1,
                ends.0 + s * (ends.1 - ends.0),
            ))
        })
        .collect()
}

fn trajectory_problem(m_ctrl: usize, n_coll: usize) -> Problem {
    let mut b = ProblemBuilder::new();
    let start = [0.0, 0.0];
    let goal = [40.0, 4.0];
    let xs = control_points(&mut b, m_ctrl, "x", (-10.0, 60.0), (start[0], goal[0]));
    let ys = control_points(&mut b, m_ctrl, "y", (-30.0, 30.0), (start[1], goal[1]));
    let t = b.add_var(var("T", 0.1, 50.0, 3.0));
    b.add_objective("duration", Duration, [t]);
    for i in 1..m_ctrl - 1 {
        b.add_objective(
            format!("smooth{i}"),
            Smooth(0.1),
            [xs[i - 1], xs[i], xs[i + 1], ys[i - 1], ys[i], ys[i + 1]],
        );
    }
    // Clamp the ends (first two and last two control points).
    for (k, &i) in [0usize, 1, m_ctrl - 2, m_ctrl - 1].iter().enumerate() {
        let p = if k < 2 { start } else { goal };
        b.add_constraint(
            format!("end{k}.x"),
            Ident(1),
            [xs[i]],
            vec![RowSpec::eq("x", p[0])],
        );
        b.add_constraint(
            format!("end{k}.y"),
            Ident(1),
            [ys[i]],
            vec![RowSpec::eq("y", p[1])],
        );
    }
    let segs = (m_ctrl - 3) as f64;
    for n in 0..=n_coll {
        let u = n as f64 / n_coll as f64 * segs;
        let j = (u.floor() as usize).min(m_ctrl - 4);
        let tl = u - j as f64;
        let w = bspline_weights(tl);
        let dw = bspline_dweights(tl);
        let v8 = [
            xs[j],
            xs[j + 1],
            xs[j + 2],
            xs[j + 3],
            ys[j],
            ys[j + 1],
            ys[j + 2],
            ys[j + 3],
        ];
        for (o, &(c, r)) in OBSTACLES.iter().enumerate() {
            b.add_constraint(
                format!("obs{o}[{n}]"),
                ObstacleRow { w, c },
                v8,
                vec![RowSpec::ge("obs", r * r)],
            );
        }
        let v9 = [v8[0], v8[1], v8[2], v8[3], v8[4], v8[5], v8[6], v8[7], t];
        b.add_constraint(
            format!("speed[{n}]"),
            SpeedRow {
                dw,
                segs,
                vmax: 20.0,
            },
            v9,
            vec![RowSpec::ge("speed", 0.0)],
        );
    }
    b.build().unwrap()
}

#[test]
fn trajectory_like_problem() {
    let p = trajectory_problem(50, 200);
    assert!(p.num_cons() > 3000 && p.num_vars() == 101);
    let a = solve(&p, &Settings::default());
    eprintln!(
        "trajectory exact: {} {} iterations, f = {:.8}, viol = {:.1e}, {:.2} s (eval {:.3} s), {} constraint evaluations",
        a.status,
        a.iterations,
        a.objective,
        a.max_violation,
        a.stats.total_time_s,
        a.stats.eval_time_s,
        a.stats.constraints
    );
    assert_eq!(a.status, Status::Converged, "{}", a.message);
    assert!(a.max_violation <= 1e-6);
    // Without screening: the same local solution.
    let b = solve(&p, &Settings::default().with_option("screening", "false"));
    eprintln!(
        "trajectory exact, no screening: {} {} iterations, f = {:.8}, {:.2} s",
        b.status, b.iterations, b.objective, b.stats.total_time_s
    );
    assert_eq!(b.status, Status::Converged, "{}", b.message);
    assert!(
        rel_close(a.objective, b.objective, 1e-6),
        "{} vs {}",
        a.objective,
        b.objective
    );
    let c = solve(
        &p,
        &Settings::default().with_hessian(HessianMode::DampedBfgs),
    );
    eprintln!(
        "trajectory bfgs: {} {} iterations, f = {:.8}, viol = {:.1e}, {:.2} s",
        c.status, c.iterations, c.objective, c.max_violation, c.stats.total_time_s
    );
    assert_eq!(c.status, Status::Converged, "{}", c.message);
}

/// x = 2 and y = -1 fixed by their bounds, `(x - 0)^2 + (y - 0)^2` and
/// the row `x + y` with bounds `sum`.
fn fixed_point(sum: RowSpec) -> Problem {
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", 2.0, 2.0, 0.0));
    let y = b.add_var(var("y", -1.0, -1.0, 5.0));
    b.add_objective(
        "q",
        Quad2 {
            t: [0.0, 0.0],
            w: [1.0, 1.0],
        },
        [x, y],
    );
    b.add_constraint("sum", Lin2(1.0, 1.0), [x, y], vec![sum]);
    b.build().unwrap()
}

#[test]
fn all_variables_fixed() {
    // Nothing to optimize: the fixed point is optimal if it is feasible...
    let p = fixed_point(RowSpec::le("sum", 3.0));
    let out = solve(&p, &Settings::default());
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    assert_eq!(out.x, vec![2.0, -1.0]);
    // Stationarity is carried by the bound multipliers: 2x + z = 0.
    assert!(
        (out.z[0] + 4.0).abs() < 1e-6 && (out.z[1] - 2.0).abs() < 1e-6,
        "{:?}",
        out.z
    );
    // ... and locally infeasible if it is not.
    let p = fixed_point(RowSpec::ge("sum", 3.0));
    let out = solve(&p, &Settings::default());
    assert_eq!(out.status, Status::LocallyInfeasible, "{}", out.message);
    assert!((out.max_violation - 2.0).abs() < 1e-12);
}

/// `sqrt(x)` as a row: NaN for x < 0, infinite derivative at 0.
struct SqrtRow;
impl Term<1> for SqrtRow {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, x[0].sqrt());
    }
}

#[test]
fn nan_in_constraints_is_backtracked() {
    // min x^2 s.t. sqrt(x) >= 1: the first QP step from x = 4 lands on x = 0,
    // where the row's derivative is infinite; beyond it the row is NaN.
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -INF, INF, 4.0));
    b.add_objective("x^2", Square, [x]);
    b.add_constraint("sqrt", SqrtRow, [x], vec![RowSpec::ge("sqrt", 1.0)]);
    let p = b.build().unwrap();
    for mode in [HessianMode::Exact, HessianMode::DampedBfgs] {
        let out = solve(&p, &Settings::default().with_hessian(mode));
        match out.status {
            Status::Converged => {
                assert!((out.x[0] - 1.0).abs() < 1e-6, "{mode:?}: {:?}", out.x);
                assert!(
                    (out.lambda[0] + 4.0).abs() < 1e-5,
                    "{mode:?}: {:?}",
                    out.lambda
                );
            }
            Status::EvaluationError => {}
            s => panic!("{mode:?}: unexpected status {s}: {}", out.message),
        }
        eprintln!(
            "sqrt row {mode:?}: {} after {} iterations",
            out.status, out.iterations
        );
    }
}

#[test]
fn empty_problem() {
    let p = ProblemBuilder::new().build().unwrap();
    let out = solve(&p, &Settings::default());
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    assert_eq!(out.iterations, 0);
    assert_eq!(out.objective, 0.0);
}

#[test]
fn unbounded_problem_does_not_converge() {
    // min x (no bounds, no rows): no minimizer; the iterates run off.
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -INF, INF, 0.0));
    b.add_objective("x", Duration, [x]);
    let p = b.build().unwrap();
    let out = solve(&p, &Settings::default().with_max_iterations(50));
    assert_ne!(out.status, Status::Converged);
    assert!(out.x[0] < -1e3, "{:?}", out.x);
    eprintln!(
        "unbounded: {} after {} iterations, x = {:?}",
        out.status, out.iterations, out.x
    );
}

/// `-x^2 + 3 x y + 2 y^2 - y`: indefinite (eigenvalues of its Hessian
/// `[[-2, 3], [3, 4]]` are `1 -+ sqrt 18`), positive curvature 8 along
/// `x - y = 1`.
struct Saddle;
impl Term<2> for Saddle {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        out.set(
            0,
            -x[0] * x[0] + x[0] * x[1] * 3.0 + x[1] * x[1] * 2.0 - x[1],
        );
    }
}

/// `x - y`.
struct Diff;
impl Term<2> for Diff {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        out.set(0, x[0] - x[1]);
    }
}

/// `hessian_modification = reduced`: the indefinite Hessian is made
/// positive definite by a term along the active row's normal only, so on
/// the row the QP is the exact one (one Newton step once feasible), and
/// the multiplier is corrected for the term: on `x - y = 1` the minimum
/// is `(1, 0)` with `f = -1` and `lambda = 2`.
#[test]
fn the_reduced_model_keeps_the_exact_curvature_along_the_active_rows() {
    let mut b = ProblemBuilder::new();
    let x = b.add_var(var("x", -INF, INF, 0.5));
    let y = b.add_var(var("y", -INF, INF, -0.5));
    b.add_objective("f", Saddle, [x, y]);
    b.add_constraint("c", Diff, [x, y], vec![RowSpec::eq("c", 1.0)]);
    let p = b.build().unwrap();
    let out = solve(
        &p,
        &Settings::default().with_option("hessian_modification", "reduced"),
    );
    assert_eq!(out.status, Status::Converged, "{}", out.message);
    assert!(
        (out.x[0] - 1.0).abs() < 1e-8 && out.x[1].abs() < 1e-8,
        "{:?}",
        out.x
    );
    assert!((out.objective + 1.0).abs() < 1e-12);
    assert!((out.lambda[0] - 2.0).abs() < 1e-8, "{:?}", out.lambda);
    assert_eq!(out.counters.get("reduced_hessian_models"), Some(&1));
    assert_eq!(out.counters.get("reduced_hessian_null_modified"), None);
    // feasible start, quadratic objective: the first QP is the exact one
    assert_eq!(out.iterations, 1, "{:?}", out.history);
    // the plain eigenvalue modification changes the curvature along the
    // row (convexification off: rho J'J would fix this small case)
    let eig = solve(&p, &Settings::default().with_option("convexify", "false"));
    assert_eq!(eig.status, Status::Converged, "{}", eig.message);
    assert!(eig.iterations > 1, "{:?}", eig.history);
    assert_eq!(eig.counters.get("reduced_hessian_models"), None);
}

/// The suite's problems with `hessian_modification = reduced`.
#[test]
fn suite_reduced_hessian_model() {
    let mut failures = Vec::new();
    for sp in ctp_solvers::suite::problems() {
        let settings = Settings::default().with_option("hessian_modification", "reduced");
        let out = Sqp.solve(&sp.problem, &settings, None).expect("an outcome");
        check_outcome_shape(&sp.problem, &out);
        if let Err(e) = ctp_solvers::suite::check(&out, &sp.expected) {
            failures.push(format!("{}: {e}", sp.name));
        }
    }
    assert!(
        failures.is_empty(),
        "suite failures:\n{}",
        failures.join("\n")
    );
}
