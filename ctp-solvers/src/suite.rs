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
mod problems;
pub use contract::{
    contract, contract_with, run_check, ContractReport, Exemption, BUDGET_OVERSHOOT, CHECKS,
};
use ctp_autodiff::Problem;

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

/// Every problem of the suite, in a fixed order.
pub fn problems() -> Vec<SuiteProblem> {
    problems::problems()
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
