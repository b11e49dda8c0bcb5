//! When the SQP stops: the KKT measures and the convergence test, and the
//! one [`Stop`] every exit of the loop is.
//!
//! * **Convergence**: `max_violation <= feasibility_tol`, Ipopt-scaled
//!   stationarity `||grad f + J'lambda + z||_inf / s_d <= optimality_tol`
//!   with `s_d = max(100, (||lambda||_1 + ||z||_1) / (m + n)) / 100`
//!   (Waechter and Biegler 2006, eq. 5), and complementarity (multiplier
//!   times distance to its bound, wrong-sign multipliers counted in full)
//!   `<= optimality_tol * s_d`. Checked with the current multipliers and
//!   again with the QP multipliers at the current point.
//! * **Infeasibility**: when the linearization is inconsistent and the best
//!   achievable linearized decrease of the violation is (relatively) zero
//!   at three consecutive iterates with violation above tolerance, or the
//!   line search fails there with a maximal penalty, the point is a
//!   stationary point of the violation: [`Status::LocallyInfeasible`].
//! * **Evaluation errors**: non-finite values at a trial point are
//!   backtracked (also when the gradient or Jacobian of an accepted point
//!   is non-finite); [`Status::EvaluationError`] only when the starting
//!   point, the current Hessian, or every backtracked point is non-finite.

use super::SqpRun;
use crate::api::{max_violation, Status};
use crate::eval::norm_inf;

/// The KKT measures of a point and multipliers.
#[derive(Clone)]
pub(super) struct Kkt {
    pub(super) viol: f64,
    pub(super) stat: f64,
    pub(super) stat_scaled: f64,
    pub(super) compl: f64,
    pub(super) s_d: f64,
}

/// Why the SQP stopped (every exit of its loop).
pub(super) enum Stop {
    /// The KKT conditions hold (with the current or the QP multipliers).
    Converged,
    /// `max_iterations` iterations made.
    IterationLimit,
    /// The time limit passed.
    TimeLimit,
    /// A count of the evaluation budget was used up (its kind).
    EvaluationLimit(&'static str),
    /// Non-finite values at the starting point.
    StartNotFinite,
    /// The Hessian model could not be made (non-finite Hessian, failed
    /// inertia correction).
    Hessian(String),
    /// Every QP retry failed.
    QpFailed(String),
    /// The linearized violation cannot be reduced at three iterates in a
    /// row (`viol`: max violation, `viol_l1`: its l1 norm).
    Infeasible { viol: f64, viol_l1: f64 },
    /// The line search failed at an infeasible point with a maximal (or
    /// steering-raised) penalty.
    InfeasibleSearch { viol: f64 },
    /// Every backtracked point was non-finite.
    BacktrackNotFinite,
    /// The line search failed at a feasible (or not penalizable) point.
    SearchFailed {
        dnorm: f64,
        dphi: f64,
        viol: f64,
        stat: f64,
    },
    /// Three consecutive negligible steps at a point that is not a KKT
    /// point.
    NegligibleSteps { viol: f64, stat: f64 },
}

impl Stop {
    /// The status reported.
    pub(super) fn status(&self) -> Status {
        match self {
            Stop::Converged => Status::Converged,
            Stop::IterationLimit => Status::IterationLimit,
            Stop::TimeLimit => Status::TimeLimit,
            Stop::EvaluationLimit(_) => Status::EvaluationLimit,
            Stop::StartNotFinite | Stop::Hessian(_) | Stop::BacktrackNotFinite => {
                Status::EvaluationError
            }
            Stop::Infeasible { .. } | Stop::InfeasibleSearch { .. } => Status::LocallyInfeasible,
            Stop::QpFailed(_) | Stop::SearchFailed { .. } | Stop::NegligibleSteps { .. } => {
                Status::Stalled
            }
        }
    }

    /// The message reported.
    pub(super) fn message(&self) -> String {
        match self {
            Stop::Converged => "KKT conditions satisfied".into(),
            Stop::IterationLimit => "iteration limit reached".into(),
            Stop::TimeLimit => "time limit reached".into(),
            Stop::EvaluationLimit(kind) => format!("evaluation limit: the {kind} budget is used up"),
            Stop::StartNotFinite => {
                "non-finite function or derivative values at the starting point".into()
            }
            Stop::Hessian(e) => e.clone(),
            Stop::QpFailed(e) => format!("QP subproblem failed: {e}"),
            Stop::Infeasible { viol, viol_l1 } => format!(
                "the linearized constraint violation cannot be reduced (violation {viol:.3e}, l1 {viol_l1:.3e})"
            ),
            Stop::InfeasibleSearch { viol } => {
                format!("line search failed at a point with violation {viol:.3e}")
            }
            Stop::BacktrackNotFinite => {
                "backtracking could not reach a point with finite function values".into()
            }
            Stop::SearchFailed {
                dnorm,
                dphi,
                viol,
                stat,
            } => format!(
                "line search failed (|d| = {dnorm:.3e}, merit slope {dphi:.3e}, violation {viol:.3e}, stationarity {stat:.3e})"
            ),
            Stop::NegligibleSteps { viol, stat } => format!(
                "three consecutive negligible steps (violation {viol:.3e}, stationarity {stat:.3e})"
            ),
        }
    }
}

impl SqpRun<'_> {
    /// KKT measures at the current point for multipliers `lambda`, `z`.
    pub(super) fn kkt(&self, lambda: &[f64], z: &[f64]) -> Kkt {
        let nlp = self.nlp;
        let mut r = self.jt_times(lambda);
        for j in 0..self.n {
            r[j] += self.grad[j] + z[j];
        }
        let stat = norm_inf(&r);
        let (gl, gu) = nlp.con_bounds();
        let (xl, xu) = nlp.var_bounds();
        let mut compl: f64 = 0.0;
        for i in 0..self.m {
            compl = compl.max(side(lambda[i], self.c[i], gl[i], gu[i]));
        }
        for j in 0..self.n {
            compl = compl.max(side(z[j], self.x[j], xl[j], xu[j]));
        }
        let l1: f64 =
            lambda.iter().map(|a| a.abs()).sum::<f64>() + z.iter().map(|a| a.abs()).sum::<f64>();
        let s_max = 100.0;
        let s_d = (l1 / ((self.m + self.n).max(1) as f64)).max(s_max) / s_max;
        let viol = max_violation(nlp, &self.x, &self.c);
        Kkt {
            viol,
            stat,
            stat_scaled: stat / s_d,
            compl,
            s_d,
        }
    }

    /// The convergence test of the module docs.
    pub(super) fn converged(&self, k: &Kkt) -> bool {
        k.viol <= self.settings.feasibility_tol
            && k.stat_scaled <= self.settings.optimality_tol
            && k.compl <= self.settings.optimality_tol * k.s_d
    }
}

/// Complementarity of one side: the multiplier times the distance to the
/// bound its sign says (in full where that bound is infinite).
fn side(mult: f64, v: f64, lo: f64, hi: f64) -> f64 {
    if mult > 0.0 {
        if hi.is_finite() {
            mult * (hi - v).abs()
        } else {
            mult
        }
    } else if mult < 0.0 {
        if lo.is_finite() {
            -mult * (v - lo).abs()
        } else {
            -mult
        }
    } else {
        0.0
    }
}
