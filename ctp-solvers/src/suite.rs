//! The shared problem suite every backend must pass (in the spirit of Drake's
//! shared optimization examples).
//!
//! Each [`SuiteProblem`] is a small NLP written with exact derivatives
//! ([`Term`]s, no finite differences) and an [`Expected`] result. A backend's
//! test solves every problem of [`problems`] and calls [`check`] on the
//! outcome; [`contract`] runs every problem and the backend contract's
//! other checks (determinism, limits, NaN handling, settings) over one
//! backend, the built-in ones and external adapters alike.
//!
//! The Hock–Schittkowski (HS) problems follow W. Hock, K. Schittkowski, *Test
//! Examples for Nonlinear Programming Codes*, Lecture Notes in Economics and
//! Mathematical Systems 187, Springer 1981: same functions, bounds, starting
//! points and optimal values as the book (the optima are also those of the
//! CUTEst `HS*` SIF files).
//!
//! | name | n | m | what it exercises | f* |
//! |---|---|---|---|---|
//! | `hs001` | 2 | 0 | Rosenbrock, inactive bound `x2 >= -1.5` | 0 |
//! | `hs004` | 2 | 0 | two active lower bounds | 8/3 |
//! | `hs006` | 2 | 1 eq | equality, Rosenbrock-like | 0 |
//! | `hs007` | 2 | 1 eq | nonlinear equality | -sqrt(3) |
//! | `hs013` | 2 | 1 ineq | **degenerate**: LICQ/MFCQ fail at the solution, no KKT multipliers exist | 1 |
//! | `hs021` | 2 | 1 ineq | active bound `x1 >= 2` | -99.96 |
//! | `hs035` | 3 | 1 ineq | convex QP, active linear inequality | 1/9 |
//! | `hs038` | 4 | 0 | Colville (Wood) function with box | 0 |
//! | `hs039` | 4 | 2 eq | nonlinear equalities | -1 |
//! | `hs040` | 4 | 3 eq | nonlinear equalities | -0.25 |
//! | `hs071` | 4 | 1 ineq + 1 eq | the Ipopt tutorial problem, active bound `x1 >= 1` | 17.0140173 |
//! | `hs076` | 4 | 3 ineq | QP, active inequality and active bound `x3 >= 0` | -4.6818181818 |
//! | `dependent_rows` | 2 | 2 ineq | **degenerate**: two identical (scaled) active rows, LICQ fails, multipliers not unique | 0.5 |
//! | `rosenbrock_2d` | 2 | 0 | unconstrained Rosenbrock from (-1.2, 1) | 0 |
//! | `rosenbrock_ext10` | 10 | 0 | extended Rosenbrock (Moré–Garbow–Hillstrom #21), N = 10 | 0 |
//! | `rosenbrock_box` | 2 | 0 | Rosenbrock with active bound `x1 <= 0.5` | 0.25 |
//! | `infeasible_disk_halfplane` | 2 | 2 ineq | disk `x1²+x2² <= 1` and half-plane `x1+x2 >= 3` do not meet | — |
//! | `nan_log` | 2 | 0 | `-ln(x1)` is NaN for `x1 < 0`; the first Newton step from `x1 = 10` lands there | 2.8710779 |
//!
//! Tolerances: objectives are compared with `|f - f*| <= f_tol * max(1, |f*|)`
//! (relative, with a floor of 1 so that `f* = 0` works), `x` entries with
//! `|x_i - x*_i| <= x_tol * max(1, |x*_i|)`. The default is `f_tol = 1e-6`,
//! `x_tol = 1e-4`. `x` is only checked where the solution is known in closed
//! form or to enough digits, and is unique.
//!
//! `hs013` is a cusp: at `x* = (1, 0)` the constraint gradient is `(0, -1)`
//! and the bound `x2 >= 0` has gradient `(0, 1)`: the active gradients are
//! linearly dependent and no multiplier satisfies stationarity (the objective
//! gradient is `(-2, 0)`). Worse, the constraint `(1 - x1)³ - x2 >= 0` is
//! cubic in `x1`: a violation of only `v` lets `x1` exceed 1 by `v^(1/3)`,
//! and the objective drops below f* = 1 by about twice that. At the default
//! `feasibility_tol = 1e-6` that is `x1 = 1.01`, `f = 0.98`; Ipopt, for
//! example, stops at `x1 = 1.0027`, `f = 0.99458` with a violation of 2e-8.
//! So `hs013` is checked to what is attainable, `2e-2` on the objective and
//! on `x`, and expects [`Expected::Degenerate`]: `Converged` near the optimum,
//! or a non-success status (`Stalled`, `IterationLimit`, ...) whose final
//! point is feasible and within that tolerance. It is never allowed to be
//! `LocallyInfeasible` or `EvaluationError`, nor to panic.
//!
//! In `dependent_rows` multipliers exist (MFCQ holds) but are not unique; the
//! optimum is attainable to full accuracy and checked with the default
//! tolerance.

use crate::api::{Outcome, Status};

mod contract;
pub use contract::{
    contract, contract_with, run_check, ContractReport, Exemption, BUDGET_OVERSHOOT, CHECKS,
};
use ctp_autodiff::{Out, Problem, ProblemBuilder, RowSpec, Scalar, Term, VarSpec};

/// What a backend must achieve on a [`SuiteProblem`].
#[derive(Clone, Debug, PartialEq)]
pub enum Expected {
    /// A (local) optimum known from the literature or in closed form.
    /// Status must be [`Status::Converged`], the objective within `f_tol`
    /// relative (floor 1) of `objective`, the final point within `x_tol`
    /// (relative, floor 1) of `x` where given, and the reported
    /// `max_violation` at most [`FEAS_TOL`].
    Optimum {
        /// Known optimal objective value.
        objective: f64,
        /// Known optimal point, if it is unique and known precisely.
        x: Option<Vec<f64>>,
        /// Relative objective tolerance (floor 1).
        f_tol: f64,
        /// Relative point tolerance (floor 1).
        x_tol: f64,
    },
    /// A degenerate problem (no KKT point at the optimum): either
    /// [`Status::Converged`] or a non-success status other than
    /// `LocallyInfeasible` / `EvaluationError`, and in every case the final
    /// point feasible (to `FEAS_TOL`) and within the tolerances of the
    /// optimum.
    Degenerate {
        /// Known optimal objective value.
        objective: f64,
        /// Known optimal point.
        x: Option<Vec<f64>>,
        /// Relative objective tolerance (floor 1).
        f_tol: f64,
        /// Relative point tolerance (floor 1).
        x_tol: f64,
    },
    /// The constraints cannot be satisfied: status must be
    /// [`Status::LocallyInfeasible`]; `Converged` is a failure, and so is any
    /// other status.
    Infeasible,
    /// The functions return NaN in a region the iterates may enter. Either
    /// [`Status::Converged`] at the optimum (checked like
    /// [`Expected::Optimum`] with default tolerances) or
    /// [`Status::EvaluationError`]. A panic fails the test by itself.
    NanRegion {
        /// Known optimal objective value.
        objective: f64,
        /// Known optimal point.
        x: Option<Vec<f64>>,
    },
}

/// Largest `max_violation` [`check`] accepts for a converged outcome.
pub const FEAS_TOL: f64 = 1e-5;
/// Default relative objective tolerance.
pub const F_TOL: f64 = 1e-6;
/// Default relative point tolerance.
pub const X_TOL: f64 = 1e-4;

/// One problem of the suite.
pub struct SuiteProblem {
    /// Short name, e.g. `hs071`.
    pub name: &'static str,
    /// The NLP (its `initial_point()` is the literature starting point).
    pub problem: Problem,
    /// What a backend must achieve.
    pub expected: Expected,
}

fn optimum(objective: f64, x: Option<Vec<f64>>) -> Expected {
    Expected::Optimum {
        objective,
        x,
        f_tol: F_TOL,
        x_tol: X_TOL,
    }
}

/// `e <= tol`, false for NaN.
fn within(e: f64, tol: f64) -> bool {
    e <= tol
}

fn check_point(
    outcome: &Outcome,
    objective: f64,
    x: &Option<Vec<f64>>,
    f_tol: f64,
    x_tol: f64,
) -> Result<(), String> {
    let f = outcome.objective;
    let err = (f - objective).abs();
    if !within(err, f_tol * objective.abs().max(1.0)) {
        return Err(format!(
            "objective {f:.12e} differs from the optimum {objective:.12e} by {err:.3e} (tolerance {f_tol:.1e} relative)"
        ));
    }
    if let Some(xs) = x {
        if outcome.x.len() != xs.len() {
            return Err(format!(
                "x has length {}, expected {}",
                outcome.x.len(),
                xs.len()
            ));
        }
        for (i, (&a, &b)) in outcome.x.iter().zip(xs).enumerate() {
            let e = (a - b).abs();
            if !within(e, x_tol * b.abs().max(1.0)) {
                return Err(format!(
                    "x[{i}] = {a:.10e} differs from the optimum {b:.10e} by {e:.3e} (tolerance {x_tol:.1e})"
                ));
            }
        }
    }
    if !within(outcome.max_violation, FEAS_TOL) {
        return Err(format!(
            "max_violation {:.3e} exceeds {FEAS_TOL:.1e}",
            outcome.max_violation
        ));
    }
    Ok(())
}

/// Check `outcome` against `expected`; the error says what is wrong.
pub fn check(outcome: &Outcome, expected: &Expected) -> Result<(), String> {
    let ctx = |e: String| {
        format!(
            "{e} [solver {}, status {}, {} iterations, f = {:.10e}, viol = {:.2e}, message: {}]",
            outcome.solver,
            outcome.status,
            outcome.iterations,
            outcome.objective,
            outcome.max_violation,
            outcome.message
        )
    };
    match expected {
        Expected::Optimum {
            objective,
            x,
            f_tol,
            x_tol,
        } => {
            if outcome.status != Status::Converged {
                return Err(ctx(format!(
                    "status {} but expected converged",
                    outcome.status
                )));
            }
            check_point(outcome, *objective, x, *f_tol, *x_tol).map_err(ctx)
        }
        Expected::Degenerate {
            objective,
            x,
            f_tol,
            x_tol,
        } => match outcome.status {
            Status::LocallyInfeasible | Status::EvaluationError => Err(ctx(format!(
                "status {} on a feasible degenerate problem",
                outcome.status
            ))),
            _ => check_point(outcome, *objective, x, *f_tol, *x_tol).map_err(ctx),
        },
        Expected::Infeasible => match outcome.status {
            Status::LocallyInfeasible => Ok(()),
            Status::Converged => Err(ctx("converged on an infeasible problem".into())),
            s => Err(ctx(format!("status {s} but expected locally infeasible"))),
        },
        Expected::NanRegion { objective, x } => match outcome.status {
            Status::EvaluationError => Ok(()),
            Status::Converged => check_point(outcome, *objective, x, F_TOL, X_TOL).map_err(ctx),
            s => Err(ctx(format!(
                "status {s} but expected converged or evaluation error"
            ))),
        },
    }
}

// ---------------------------------------------------------------------------
// Terms. Each is a plain struct implementing `Term<N>`; the macro only removes
// the boilerplate. The body uses num-dual arithmetic (`x * 2.0`, `powi`, ...).

macro_rules! term {
    ($(#[$m:meta])* $name:ident, $n:literal, $outs:literal, |$x:ident, $out:ident| $body:block) => {
        $(#[$m])*
        struct $name;
        impl Term<$n> for $name {
            fn outputs(&self) -> usize {
                $outs
            }
            fn eval<S: Scalar>(&self, $x: &[S; $n], $out: &mut Out<'_, S>) $body
        }
    };
}

fn c<S: Scalar>(v: f64) -> S {
    S::from(v)
}

term!(
    /// `100 (x2 - x1²)² + (1 - x1)²`
    Rosen2, 2, 1, |x, out| {
        let [a, b] = *x;
        out.set(0, (b - a * a).powi(2) * 100.0 + (c::<S>(1.0) - a).powi(2));
    }
);

term!(
    /// HS004 objective `(x1 + 1)³ / 3 + x2`
    Hs004F, 2, 1, |x, out| {
        out.set(0, (x[0] + 1.0).powi(3) / 3.0 + x[1]);
    }
);

term!(
    /// HS006 objective `(1 - x1)²`
    Hs006F, 1, 1, |x, out| {
        out.set(0, (c::<S>(1.0) - x[0]).powi(2));
    }
);

term!(
    /// HS006 constraint `10 (x2 - x1²) = 0`
    Hs006G, 2, 1, |x, out| {
        out.set(0, (x[1] - x[0] * x[0]) * 10.0);
    }
);

term!(
    /// HS007 objective `ln(1 + x1²) - x2`
    Hs007F, 2, 1, |x, out| {
        out.set(0, (x[0] * x[0] + 1.0).ln() - x[1]);
    }
);

term!(
    /// HS007 constraint `(1 + x1²)² + x2² - 4 = 0`
    Hs007G, 2, 1, |x, out| {
        out.set(0, (x[0] * x[0] + 1.0).powi(2) + x[1] * x[1] - 4.0);
    }
);

term!(
    /// HS013 objective `(x1 - 2)² + x2²`
    Hs013F, 2, 1, |x, out| {
        out.set(0, (x[0] - 2.0).powi(2) + x[1] * x[1]);
    }
);

term!(
    /// HS013 constraint `(1 - x1)³ - x2 >= 0`
    Hs013G, 2, 1, |x, out| {
        out.set(0, (c::<S>(1.0) - x[0]).powi(3) - x[1]);
    }
);

term!(
    /// HS021 objective `0.01 x1² + x2² - 100`
    Hs021F, 2, 1, |x, out| {
        out.set(0, x[0] * x[0] * 0.01 + x[1] * x[1] - 100.0);
    }
);

term!(
    /// HS021 constraint `10 x1 - x2 - 10 >= 0`
    Hs021G, 2, 1, |x, out| {
        out.set(0, x[0] * 10.0 - x[1] - 10.0);
    }
);

term!(
    /// HS035 objective
    /// `9 - 8x1 - 6x2 - 4x3 + 2x1² + 2x2² + x3² + 2x1x2 + 2x1x3`
    Hs035F, 3, 1, |x, out| {
        let [a, b, d] = *x;
        out.set(
            0,
            c::<S>(9.0) - a * 8.0 - b * 6.0 - d * 4.0 + a * a * 2.0 + b * b * 2.0 + d * d
                + a * b * 2.0
                + a * d * 2.0,
        );
    }
);

term!(
    /// HS035 constraint `3 - x1 - x2 - 2 x3 >= 0`
    Hs035G, 3, 1, |x, out| {
        out.set(0, c::<S>(3.0) - x[0] - x[1] - x[2] * 2.0);
    }
);

term!(
    /// HS038 (Colville) objective
    Hs038F, 4, 1, |x, out| {
        let [a, b, d, e] = *x;
        out.set(
            0,
            (b - a * a).powi(2) * 100.0
                + (c::<S>(1.0) - a).powi(2)
                + (e - d * d).powi(2) * 90.0
                + (c::<S>(1.0) - d).powi(2)
                + ((b - 1.0).powi(2) + (e - 1.0).powi(2)) * 10.1
                + (b - 1.0) * (e - 1.0) * 19.8,
        );
    }
);

term!(
    /// HS039 objective `-x1`
    Hs039F, 1, 1, |x, out| {
        out.set(0, -x[0]);
    }
);

term!(
    /// HS039 constraints `x2 - x1³ - x3² = 0`, `x1² - x2 - x4² = 0`
    Hs039G, 4, 2, |x, out| {
        let [a, b, d, e] = *x;
        out.set(0, b - a.powi(3) - d * d);
        out.set(1, a * a - b - e * e);
    }
);

term!(
    /// HS040 objective `-x1 x2 x3 x4`
    Hs040F, 4, 1, |x, out| {
        out.set(0, -(x[0] * x[1] * x[2] * x[3]));
    }
);

term!(
    /// HS040 constraints `x1³ + x2² - 1 = 0`, `x1² x4 - x3 = 0`, `x4² - x2 = 0`
    Hs040G, 4, 3, |x, out| {
        let [a, b, d, e] = *x;
        out.set(0, a.powi(3) + b * b - 1.0);
        out.set(1, a * a * e - d);
        out.set(2, e * e - b);
    }
);

term!(
    /// HS071 objective `x1 x4 (x1 + x2 + x3) + x3`
    Hs071F, 4, 1, |x, out| {
        let [a, b, d, e] = *x;
        out.set(0, a * e * (a + b + d) + d);
    }
);

term!(
    /// HS071 constraints `x1 x2 x3 x4 >= 25`, `x1² + x2² + x3² + x4² = 40`
    Hs071G, 4, 2, |x, out| {
        let [a, b, d, e] = *x;
        out.set(0, a * b * d * e);
        out.set(1, a * a + b * b + d * d + e * e);
    }
);

term!(
    /// HS076 objective
    /// `x1² + 0.5x2² + x3² + 0.5x4² - x1x3 + x3x4 - x1 - 3x2 + x3 - x4`
    Hs076F, 4, 1, |x, out| {
        let [a, b, d, e] = *x;
        out.set(
            0,
            a * a + b * b * 0.5 + d * d + e * e * 0.5 - a * d + d * e - a - b * 3.0 + d - e,
        );
    }
);

term!(
    /// HS076 constraints (all `>= 0`):
    /// `5 - x1 - 2x2 - x3 - x4`, `4 - 3x1 - x2 - 2x3 + x4`, `x2 + 4x3 - 1.5`
    Hs076G, 4, 3, |x, out| {
        let [a, b, d, e] = *x;
        out.set(0, c::<S>(5.0) - a - b * 2.0 - d - e);
        out.set(1, c::<S>(4.0) - a * 3.0 - b - d * 2.0 + e);
        out.set(2, b + d * 4.0 - 1.5);
    }
);

term!(
    /// `x1² + x2²`
    SumSq2, 2, 1, |x, out| {
        out.set(0, x[0] * x[0] + x[1] * x[1]);
    }
);

term!(
    /// `x1 + x2` and `2 x1 + 2 x2` (the same row, scaled)
    DepRows, 2, 2, |x, out| {
        out.set(0, x[0] + x[1]);
        out.set(1, x[0] * 2.0 + x[1] * 2.0);
    }
);

term!(
    /// `x1² + x2²` (disk) and `x1 + x2` (half-plane)
    DiskHalf, 2, 2, |x, out| {
        out.set(0, x[0] * x[0] + x[1] * x[1]);
        out.set(1, x[0] + x[1]);
    }
);

term!(
    /// `(x1 + 1)² + (x2 - 1)² - ln(x1)`: NaN for `x1 < 0`
    NanLog, 2, 1, |x, out| {
        out.set(0, (x[0] + 1.0).powi(2) + (x[1] - 1.0).powi(2) - x[0].ln());
    }
);

// ---------------------------------------------------------------------------

const INF: f64 = f64::INFINITY;

fn vars(b: &mut ProblemBuilder, spec: &[(f64, f64, f64)]) {
    for (i, &(lo, hi, start)) in spec.iter().enumerate() {
        b.add_var(VarSpec {
            name: format!("x{}", i + 1),
            lo,
            hi,
            start,
        });
    }
}

fn free(starts: &[f64]) -> Vec<(f64, f64, f64)> {
    starts.iter().map(|&s| (-INF, INF, s)).collect()
}

fn build(b: ProblemBuilder, name: &str) -> Problem {
    match b.build() {
        Ok(p) => p,
        // The suite is fixed code: a build error is a bug in this file.
        Err(e) => panic!("suite problem {name} does not build: {e}"),
    }
}

fn hs001() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(-INF, INF, -2.0), (-1.5, INF, 1.0)]);
    b.add_objective("f", Rosen2, [0, 1]);
    SuiteProblem {
        name: "hs001",
        problem: build(b, "hs001"),
        expected: optimum(0.0, Some(vec![1.0, 1.0])),
    }
}

fn hs004() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(1.0, INF, 1.125), (0.0, INF, 0.125)]);
    b.add_objective("f", Hs004F, [0, 1]);
    SuiteProblem {
        name: "hs004",
        problem: build(b, "hs004"),
        expected: optimum(8.0 / 3.0, Some(vec![1.0, 0.0])),
    }
}

fn hs006() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[-1.2, 1.0]));
    b.add_objective("f", Hs006F, [0]);
    b.add_constraint("g", Hs006G, [0, 1], vec![RowSpec::eq("g1", 0.0)]);
    SuiteProblem {
        name: "hs006",
        problem: build(b, "hs006"),
        expected: optimum(0.0, Some(vec![1.0, 1.0])),
    }
}

fn hs007() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[2.0, 2.0]));
    b.add_objective("f", Hs007F, [0, 1]);
    b.add_constraint("g", Hs007G, [0, 1], vec![RowSpec::eq("g1", 0.0)]);
    SuiteProblem {
        name: "hs007",
        problem: build(b, "hs007"),
        expected: optimum(-(3.0f64.sqrt()), Some(vec![0.0, 3.0f64.sqrt()])),
    }
}

fn hs013() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(0.0, INF, -2.0), (0.0, INF, -2.0)]);
    b.add_objective("f", Hs013F, [0, 1]);
    b.add_constraint("g", Hs013G, [0, 1], vec![RowSpec::ge("g1", 0.0)]);
    SuiteProblem {
        name: "hs013",
        problem: build(b, "hs013"),
        expected: Expected::Degenerate {
            objective: 1.0,
            x: Some(vec![1.0, 0.0]),
            f_tol: 2e-2,
            x_tol: 2e-2,
        },
    }
}

fn hs021() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(2.0, 50.0, -1.0), (-50.0, 50.0, -1.0)]);
    b.add_objective("f", Hs021F, [0, 1]);
    b.add_constraint("g", Hs021G, [0, 1], vec![RowSpec::ge("g1", 0.0)]);
    SuiteProblem {
        name: "hs021",
        problem: build(b, "hs021"),
        expected: optimum(-99.96, Some(vec![2.0, 0.0])),
    }
}

fn hs035() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(0.0, INF, 0.5), (0.0, INF, 0.5), (0.0, INF, 0.5)]);
    b.add_objective("f", Hs035F, [0, 1, 2]);
    b.add_constraint("g", Hs035G, [0, 1, 2], vec![RowSpec::ge("g1", 0.0)]);
    SuiteProblem {
        name: "hs035",
        problem: build(b, "hs035"),
        expected: optimum(1.0 / 9.0, Some(vec![4.0 / 3.0, 7.0 / 9.0, 4.0 / 9.0])),
    }
}

fn hs038() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(
        &mut b,
        &[
            (-10.0, 10.0, -3.0),
            (-10.0, 10.0, -1.0),
            (-10.0, 10.0, -3.0),
            (-10.0, 10.0, -1.0),
        ],
    );
    b.add_objective("f", Hs038F, [0, 1, 2, 3]);
    SuiteProblem {
        name: "hs038",
        problem: build(b, "hs038"),
        expected: optimum(0.0, Some(vec![1.0; 4])),
    }
}

fn hs039() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[2.0; 4]));
    b.add_objective("f", Hs039F, [0]);
    b.add_constraint(
        "g",
        Hs039G,
        [0, 1, 2, 3],
        vec![RowSpec::eq("g1", 0.0), RowSpec::eq("g2", 0.0)],
    );
    SuiteProblem {
        name: "hs039",
        problem: build(b, "hs039"),
        expected: optimum(-1.0, Some(vec![1.0, 1.0, 0.0, 0.0])),
    }
}

fn hs040() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[0.8; 4]));
    b.add_objective("f", Hs040F, [0, 1, 2, 3]);
    b.add_constraint(
        "g",
        Hs040G,
        [0, 1, 2, 3],
        vec![
            RowSpec::eq("g1", 0.0),
            RowSpec::eq("g2", 0.0),
            RowSpec::eq("g3", 0.0),
        ],
    );
    let p = |e: f64| 2.0f64.powf(e);
    SuiteProblem {
        name: "hs040",
        problem: build(b, "hs040"),
        expected: optimum(
            -0.25,
            Some(vec![p(-1.0 / 3.0), p(-0.5), p(-11.0 / 12.0), p(-0.25)]),
        ),
    }
}

fn hs071() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(
        &mut b,
        &[
            (1.0, 5.0, 1.0),
            (1.0, 5.0, 5.0),
            (1.0, 5.0, 5.0),
            (1.0, 5.0, 1.0),
        ],
    );
    b.add_objective("f", Hs071F, [0, 1, 2, 3]);
    b.add_constraint(
        "g",
        Hs071G,
        [0, 1, 2, 3],
        vec![RowSpec::ge("prod", 25.0), RowSpec::eq("sumsq", 40.0)],
    );
    SuiteProblem {
        name: "hs071",
        problem: build(b, "hs071"),
        expected: optimum(
            17.0140173,
            Some(vec![1.0, 4.74299963, 3.82114998, 1.37940829]),
        ),
    }
}

fn hs076() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(0.0, INF, 0.5); 4]);
    b.add_objective("f", Hs076F, [0, 1, 2, 3]);
    b.add_constraint(
        "g",
        Hs076G,
        [0, 1, 2, 3],
        vec![
            RowSpec::ge("g1", 0.0),
            RowSpec::ge("g2", 0.0),
            RowSpec::ge("g3", 0.0),
        ],
    );
    SuiteProblem {
        name: "hs076",
        problem: build(b, "hs076"),
        expected: optimum(
            -103.0 / 22.0,
            Some(vec![3.0 / 11.0, 23.0 / 11.0, 0.0, 6.0 / 11.0]),
        ),
    }
}

fn dependent_rows() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[2.0, -1.0]));
    b.add_objective("f", SumSq2, [0, 1]);
    b.add_constraint(
        "g",
        DepRows,
        [0, 1],
        vec![RowSpec::ge("g1", 1.0), RowSpec::ge("g2", 2.0)],
    );
    SuiteProblem {
        name: "dependent_rows",
        problem: build(b, "dependent_rows"),
        expected: optimum(0.5, Some(vec![0.5, 0.5])),
    }
}

fn rosenbrock_2d() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[-1.2, 1.0]));
    b.add_objective("f", Rosen2, [0, 1]);
    SuiteProblem {
        name: "rosenbrock_2d",
        problem: build(b, "rosenbrock_2d"),
        expected: optimum(0.0, Some(vec![1.0, 1.0])),
    }
}

fn rosenbrock_ext10() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    let starts: Vec<f64> = (0..10)
        .map(|i| if i % 2 == 0 { -1.2 } else { 1.0 })
        .collect();
    vars(&mut b, &free(&starts));
    for k in 0..5 {
        b.add_objective(format!("f{k}"), Rosen2, [2 * k, 2 * k + 1]);
    }
    SuiteProblem {
        name: "rosenbrock_ext10",
        problem: build(b, "rosenbrock_ext10"),
        expected: optimum(0.0, Some(vec![1.0; 10])),
    }
}

fn rosenbrock_box() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(-INF, 0.5, -1.2), (-INF, INF, 1.0)]);
    b.add_objective("f", Rosen2, [0, 1]);
    SuiteProblem {
        name: "rosenbrock_box",
        problem: build(b, "rosenbrock_box"),
        expected: optimum(0.25, Some(vec![0.5, 0.25])),
    }
}

fn infeasible() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[0.5, 0.0]));
    b.add_objective("f", SumSq2, [0, 1]);
    b.add_constraint(
        "g",
        DiskHalf,
        [0, 1],
        vec![RowSpec::le("disk", 1.0), RowSpec::ge("halfplane", 3.0)],
    );
    SuiteProblem {
        name: "infeasible_disk_halfplane",
        problem: build(b, "infeasible_disk_halfplane"),
        expected: Expected::Infeasible,
    }
}

/// `min (x1+1)² + (x2-1)² - ln(x1)` from `(10, 1)`, no bounds: the Newton
/// step from `x1 = 10` is `-21.9 / 2.01 = -10.9`, to `x1 = -0.9` where `ln`
/// is NaN (and a trust region of the size of `x0`, 10.05, still ends at
/// `x1 = -0.05`). Stationarity `2(x1+1) = 1/x1` gives `x1* = (sqrt(3) - 1) / 2`,
/// `x2* = 1`, `f* = (x1*+1)² - ln(x1*) = 1 + sqrt(3)/2 - ln(x1*)`
/// (= 2.87107791...).
fn nan_log() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[10.0, 1.0]));
    b.add_objective("f", NanLog, [0, 1]);
    let x1 = (3.0f64.sqrt() - 1.0) / 2.0;
    let f = (x1 + 1.0).powi(2) - x1.ln();
    SuiteProblem {
        name: "nan_log",
        problem: build(b, "nan_log"),
        expected: Expected::NanRegion {
            objective: f,
            x: Some(vec![x1, 1.0]),
        },
    }
}

/// Every problem of the suite, in a fixed order.
pub fn problems() -> Vec<SuiteProblem> {
    vec![
        hs001(),
        hs004(),
        hs006(),
        hs007(),
        hs013(),
        hs021(),
        hs035(),
        hs038(),
        hs039(),
        hs040(),
        hs071(),
        hs076(),
        dependent_rows(),
        rosenbrock_2d(),
        rosenbrock_ext10(),
        rosenbrock_box(),
        infeasible(),
        nan_log(),
    ]
}

/// The suite problem called `name`.
pub fn problem(name: &str) -> Option<SuiteProblem> {
    problems().into_iter().find(|p| p.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctp_autodiff::check::check_nlp;
    use ctp_autodiff::Nlp;

    #[test]
    fn names_unique_and_sizes_consistent() {
        let ps = problems();
        assert!(ps.len() >= 18);
        let mut names: Vec<_> = ps.iter().map(|p| p.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), ps.len());
    }

    #[test]
    fn known_optima_evaluate_to_the_stated_objective_and_are_feasible() {
        for p in problems() {
            let (obj, x, ftol) = match &p.expected {
                Expected::Optimum {
                    objective,
                    x: Some(x),
                    ..
                } => (*objective, x.clone(), 1e-7),
                Expected::Degenerate {
                    objective,
                    x: Some(x),
                    ..
                } => (*objective, x.clone(), 1e-12),
                Expected::NanRegion {
                    objective,
                    x: Some(x),
                } => (*objective, x.clone(), 1e-12),
                _ => continue,
            };
            let nlp = &p.problem;
            let f = nlp.objective(&x);
            assert!(
                (f - obj).abs() <= ftol * obj.abs().max(1.0),
                "{}: f(x*) = {f}, stated {obj}",
                p.name
            );
            let mut g = vec![0.0; nlp.num_cons()];
            nlp.constraints(&x, &mut g);
            let v = crate::api::max_violation(nlp, &x, &g);
            assert!(v <= 1e-6, "{}: x* violates constraints by {v}", p.name);
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        for p in problems() {
            let x0: Vec<f64> = p.problem.initial_point().to_vec();
            // Move off any bound-clipped start and the NaN region.
            let x: Vec<f64> = x0.iter().map(|v| v.abs() * 0.9 + 0.3).collect();
            let lambda: Vec<f64> = (0..p.problem.num_cons()).map(|i| 0.5 + i as f64).collect();
            let r = check_nlp(&p.problem, &x, 1.0, &lambda, 1e-5, None);
            assert!(r.max() < 1e-5, "{}: {:?}", p.name, r);
        }
    }

    fn outcome(status: Status, x: Vec<f64>, f: f64, v: f64) -> Outcome {
        Outcome {
            solver: "test".into(),
            status,
            x,
            lambda: vec![],
            z: vec![],
            objective: f,
            max_violation: v,
            kkt_residual: 0.0,
            iterations: 1,
            history: vec![],
            stats: Default::default(),
            message: String::new(),
            counters: Default::default(),
        }
    }

    #[test]
    fn check_accepts_and_rejects() {
        let e = optimum(2.0, Some(vec![1.0]));
        assert!(check(&outcome(Status::Converged, vec![1.0], 2.0 + 1e-7, 0.0), &e).is_ok());
        assert!(check(&outcome(Status::Converged, vec![1.0], 2.0 + 1e-4, 0.0), &e).is_err());
        assert!(check(&outcome(Status::Converged, vec![1.1], 2.0, 0.0), &e).is_err());
        assert!(check(&outcome(Status::Converged, vec![1.0], 2.0, 1e-3), &e).is_err());
        assert!(check(&outcome(Status::Stalled, vec![1.0], 2.0, 0.0), &e).is_err());
        let inf = Expected::Infeasible;
        assert!(check(
            &outcome(Status::LocallyInfeasible, vec![0.0], 0.0, 1.0),
            &inf
        )
        .is_ok());
        assert!(check(&outcome(Status::Converged, vec![0.0], 0.0, 0.0), &inf).is_err());
        assert!(check(&outcome(Status::IterationLimit, vec![0.0], 0.0, 1.0), &inf).is_err());
        let nan = Expected::NanRegion {
            objective: 1.0,
            x: None,
        };
        assert!(check(
            &outcome(Status::EvaluationError, vec![0.0], f64::NAN, 0.0),
            &nan
        )
        .is_ok());
        assert!(check(&outcome(Status::Converged, vec![0.0], 1.0, 0.0), &nan).is_ok());
        assert!(check(&outcome(Status::Converged, vec![0.0], 1.5, 0.0), &nan).is_err());
        assert!(check(&outcome(Status::Stalled, vec![0.0], 1.0, 0.0), &nan).is_err());
        let deg = Expected::Degenerate {
            objective: 1.0,
            x: None,
            f_tol: 1e-3,
            x_tol: 1e-2,
        };
        assert!(check(&outcome(Status::Stalled, vec![0.0], 1.0005, 0.0), &deg).is_ok());
        assert!(check(&outcome(Status::Stalled, vec![0.0], 1.01, 0.0), &deg).is_err());
        assert!(check(
            &outcome(Status::LocallyInfeasible, vec![0.0], 1.0, 0.0),
            &deg
        )
        .is_err());
    }
}
