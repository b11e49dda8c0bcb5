//! The final measures of a point and the status they support.
//!
//! Multipliers follow [`ctp_solvers::Outcome`]'s convention (Lagrangian
//! `f + lambda^T g + z^T x`; a row or bound active at its upper end has a
//! multiplier `>= 0`, at its lower end `<= 0`). When the solver returns no
//! row multipliers they are estimated by linear least squares on the active
//! rows (those within `feasibility_tol` of a bound, or beyond it):
//! minimize `||(grad f + J_A^T lambda_A)_F||_2` over the components `F` of
//! the variables not at a bound, by SVD (rank-deficient active sets get
//! the minimum-norm estimate); a row whose estimate has the wrong sign is
//! dropped and the estimate repeated (at most [`SIGN_PASSES`] times). This
//! is the classical first-order multiplier estimate (J. Nocedal and
//! S. J. Wright, *Numerical Optimization*, 2nd ed., §18.3, eq. 18.21).

use crate::{finite, inf_norm, Evaluator};
use ctp_solvers::{max_violation, Settings, Status};
use nalgebra::{DMatrix, DVector};

/// Passes of the least-squares estimate that drop wrong-signed rows.
pub const SIGN_PASSES: usize = 5;

/// Largest active-set matrix (entries) the least-squares estimate forms;
/// beyond it the estimate is skipped and the multipliers are zero (the
/// stationarity test then fails unless the gradient vanishes).
pub const MAX_LS_ENTRIES: usize = 40_000_000;

/// What the final point measures.
#[derive(Clone, Debug)]
pub struct Measures {
    /// `f(x)`.
    pub objective: f64,
    /// Largest violation of rows and bounds.
    pub max_violation: f64,
    /// Row multipliers (the solver's or the least-squares estimate).
    pub lambda: Vec<f64>,
    /// Bound multipliers implied by the Lagrangian gradient.
    pub z: Vec<f64>,
    /// `||grad f + J^T lambda + z||_inf`.
    pub kkt_residual: f64,
    /// The stationarity scaling `s_d`.
    pub s_d: f64,
    /// The point is infeasible and stationary for the violation
    /// `||g - P_[l,u](g)||^2 / 2` over the box.
    pub infeasible_stationary: bool,
}

/// Measure `x`: objective, violation, multipliers (`lambda`, or the
/// least-squares estimate when `None`), bound multipliers, KKT residual.
pub fn measures(
    ev: &Evaluator<'_>,
    x: &[f64],
    lambda: Option<&[f64]>,
    settings: &Settings,
) -> Measures {
    let objective = ev.objective(x);
    let mut grad = vec![0.0; x.len()];
    ev.gradient(x, &mut grad);
    measures_at(ev, x, objective, grad, lambda, settings)
}

/// [`measures`] with the objective and its gradient at `x` already known
/// (not evaluated again).
pub fn measures_at(
    ev: &Evaluator<'_>,
    x: &[f64],
    objective: f64,
    grad: Vec<f64>,
    lambda: Option<&[f64]>,
    settings: &Settings,
) -> Measures {
    let nlp = ev.nlp;
    let (n, m) = (nlp.num_vars(), nlp.num_cons());
    let tol = settings.feasibility_tol;
    let mut g = vec![0.0; m];
    ev.constraints(x, &mut g);
    let max_viol = if objective.is_finite() && finite(&g) {
        max_violation(nlp, x, &g)
    } else {
        f64::INFINITY
    };
    let mut jac = vec![0.0; nlp.jacobian_structure().nnz()];
    ev.jacobian(x, &mut jac);
    let lambda = match lambda {
        Some(l) => l.to_vec(),
        None => estimate(ev, x, &g, &grad, &jac, tol),
    };
    let s = nlp.jacobian_structure();
    let mut r = grad;
    for k in 0..jac.len() {
        r[s.cols[k]] += lambda[s.rows[k]] * jac[k];
    }
    let (xl, xu) = nlp.var_bounds();
    let z = bound_multipliers(x, &r, xl, xu, tol);
    let kkt = r.iter().zip(&z).fold(0.0f64, |a, (p, q)| {
        if (p + q).is_nan() {
            f64::INFINITY
        } else {
            a.max((p + q).abs())
        }
    });
    let l1: f64 = lambda.iter().chain(&z).map(|v| v.abs()).sum();
    let s_d = (l1 / ((m + n).max(1) as f64)).max(100.0) / 100.0;
    let infeasible_stationary =
        max_viol > tol && max_viol.is_finite() && violation_stationary(ev, x, &g, &jac);
    Measures {
        objective,
        max_violation: max_viol,
        lambda,
        z,
        kkt_residual: kkt,
        s_d,
        infeasible_stationary,
    }
}

/// `z_i = -r_i` where `x_i` is at a bound (within `tol`) and the sign fits
/// (lower: `z <= 0`, upper: `z >= 0`), else 0.
fn bound_multipliers(x: &[f64], r: &[f64], xl: &[f64], xu: &[f64], tol: f64) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let at_lo = x[i] <= xl[i] + tol && r[i] > 0.0;
            let at_hi = x[i] >= xu[i] - tol && r[i] < 0.0;
            if at_lo || at_hi {
                -r[i]
            } else {
                0.0
            }
        })
        .collect()
}

/// The sign a row's multiplier must have: `Some(1.0)` (>= 0, upper end
/// active), `Some(-1.0)` (<= 0), `Some(0.0)` (free: equality or both ends),
/// `None` (inactive).
fn row_sign(g: f64, lo: f64, hi: f64, tol: f64) -> Option<f64> {
    let up = g >= hi - tol;
    let low = g <= lo + tol;
    match (low, up) {
        (true, true) => Some(0.0),
        (false, true) => Some(1.0),
        (true, false) => Some(-1.0),
        (false, false) => None,
    }
}

/// Least-squares row multipliers at `x` (see the module documentation).
fn estimate(
    ev: &Evaluator<'_>,
    x: &[f64],
    g: &[f64],
    grad: &[f64],
    jac: &[f64],
    tol: f64,
) -> Vec<f64> {
    let nlp = ev.nlp;
    let (n, m) = (nlp.num_vars(), nlp.num_cons());
    let (gl, gu) = nlp.con_bounds();
    let (xl, xu) = nlp.var_bounds();
    let mut lambda = vec![0.0; m];
    if !finite(g) || !finite(grad) || !finite(jac) {
        return lambda;
    }
    let free: Vec<usize> = (0..n)
        .filter(|&i| x[i] > xl[i] + tol && x[i] < xu[i] - tol)
        .collect();
    let mut col_of = vec![usize::MAX; n];
    for (k, &i) in free.iter().enumerate() {
        col_of[i] = k;
    }
    let mut active: Vec<(usize, f64)> = (0..m)
        .filter_map(|i| row_sign(g[i], gl[i], gu[i], tol).map(|s| (i, s)))
        .collect();
    let s = nlp.jacobian_structure();
    for _ in 0..SIGN_PASSES {
        if active.is_empty() || free.is_empty() || active.len() * free.len() > MAX_LS_ENTRIES {
            break;
        }
        let mut pos = vec![usize::MAX; m];
        for (k, &(i, _)) in active.iter().enumerate() {
            pos[i] = k;
        }
        let mut a = DMatrix::<f64>::zeros(free.len(), active.len());
        for k in 0..jac.len() {
            let (r, c) = (pos[s.rows[k]], col_of[s.cols[k]]);
            if r != usize::MAX && c != usize::MAX {
                a[(c, r)] += jac[k];
            }
        }
        let b = DVector::from_iterator(free.len(), free.iter().map(|&i| -grad[i]));
        let svd = a.svd(true, true);
        let eps = 1e-12 * svd.singular_values.max().max(1e-300);
        let Ok(sol) = svd.solve(&b, eps) else {
            break;
        };
        lambda.iter_mut().for_each(|v| *v = 0.0);
        for (k, &(i, _)) in active.iter().enumerate() {
            lambda[i] = sol[k];
        }
        let before = active.len();
        active.retain(|&(i, sign)| sign == 0.0 || lambda[i] * sign >= 0.0);
        if active.len() == before {
            return lambda;
        }
    }
    // the last pass dropped rows: their multipliers are not kept
    let keep: Vec<bool> = {
        let mut k = vec![false; m];
        for &(i, _) in &active {
            k[i] = true;
        }
        k
    };
    for (i, v) in lambda.iter_mut().enumerate() {
        if !keep[i] {
            *v = 0.0;
        }
    }
    lambda
}

/// Whether `x` is stationary for the violation: with `r = g - P_[l,u](g)`,
/// `||x - P_box(x - J^T r)||_inf <= 1e-3 ||r||_inf max(1, ||J||_max)` (the
/// test of ctp's built-in ALM).
fn violation_stationary(ev: &Evaluator<'_>, x: &[f64], g: &[f64], jac: &[f64]) -> bool {
    let nlp = ev.nlp;
    let (gl, gu) = nlp.con_bounds();
    let (xl, xu) = nlp.var_bounds();
    let r: Vec<f64> = (0..g.len())
        .map(|i| g[i] - g[i].clamp(gl[i], gu[i]))
        .collect();
    let rmax = inf_norm(&r);
    if rmax == 0.0 {
        return false;
    }
    let s = nlp.jacobian_structure();
    let mut d = vec![0.0; x.len()];
    for k in 0..jac.len() {
        d[s.cols[k]] += jac[k] * r[s.rows[k]];
    }
    let step = (0..x.len()).fold(0.0f64, |a, i| {
        a.max((x[i] - (x[i] - d[i]).clamp(xl[i], xu[i])).abs())
    });
    step <= 1e-3 * rmax * inf_norm(jac).max(1.0)
}

/// What the solver itself said when it stopped.
#[derive(Clone, Debug, PartialEq)]
pub enum Claim {
    /// Its own convergence test held.
    Converged,
    /// It stopped at its iteration or evaluation limit.
    IterationLimit,
    /// It stopped at its time limit.
    TimeLimit,
    /// It was stopped at the evaluation budget (the message says which
    /// count).
    EvaluationLimit(String),
    /// It stopped for another reason (the solver's words).
    Stopped(String),
    /// A function returned NaN or infinity and the solver gave up.
    EvaluationError(String),
}

/// The status of a solve from the solver's `claim` and the final
/// measures `m`:
///
/// * a stop at a limit is `IterationLimit` / `TimeLimit` /
///   `EvaluationLimit`, whatever the point (the message says the point's
///   objective, violation and KKT residual against the tolerances);
/// * non-finite values at the final point, or the solver's evaluation
///   error, are `EvaluationError`;
/// * otherwise `Converged` when `max_violation <= feasibility_tol` and
///   `kkt_residual <= optimality_tol * s_d`, `LocallyInfeasible` when the
///   point is infeasible and stationary for the violation, else `Stalled`
///   (the message says which test failed).
pub fn verdict(claim: &Claim, m: &Measures, settings: &Settings) -> (Status, String) {
    // a stop at a limit says where it left the point
    let at = || {
        format!(
            "objective {:.8e}, violation {:.3e} (feasibility_tol {:.1e}), KKT residual {:.3e} (optimality_tol * s_d = {:.1e})",
            m.objective,
            m.max_violation,
            settings.feasibility_tol,
            m.kkt_residual,
            settings.optimality_tol * m.s_d
        )
    };
    match claim {
        Claim::IterationLimit => {
            return (
                Status::IterationLimit,
                format!("iteration limit at {}", at()),
            )
        }
        Claim::TimeLimit => return (Status::TimeLimit, format!("time limit at {}", at())),
        Claim::EvaluationLimit(why) => {
            return (Status::EvaluationLimit, format!("{why}, at {}", at()))
        }
        Claim::EvaluationError(why) => return (Status::EvaluationError, why.clone()),
        _ => {}
    }
    if !m.objective.is_finite() || !m.max_violation.is_finite() {
        return (
            Status::EvaluationError,
            "non-finite objective or rows at the final point".into(),
        );
    }
    let said = match claim {
        Claim::Stopped(why) => format!("the solver stopped ({why})"),
        _ => "the solver reports convergence".into(),
    };
    let feasible = m.max_violation <= settings.feasibility_tol;
    let stat_tol = settings.optimality_tol * m.s_d;
    if feasible && m.kkt_residual <= stat_tol {
        let msg = match claim {
            Claim::Stopped(_) => format!("{said}; the final point meets both tolerances"),
            _ => String::new(),
        };
        return (Status::Converged, msg);
    }
    if !feasible && m.infeasible_stationary {
        return (
            Status::LocallyInfeasible,
            format!(
                "{said}; the point is stationary for the violation {:.3e}",
                m.max_violation
            ),
        );
    }
    let why = if !feasible {
        format!(
            "violation {:.3e} exceeds feasibility_tol {:.1e}",
            m.max_violation, settings.feasibility_tol
        )
    } else {
        format!(
            "KKT residual {:.3e} exceeds optimality_tol * s_d = {stat_tol:.1e}",
            m.kkt_residual
        )
    };
    (Status::Stalled, format!("{said}, but the {why}"))
}
