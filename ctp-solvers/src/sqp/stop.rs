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
//!   stationary point of the violation: [`Status::LocallyInfeasible`]. The
//!   message names the rows that carry the infeasibility ([`Blame`]): the
//!   rows whose elastic slack stays positive in the feasibility-biased QP
//!   (largest first, in the NLP's scaled units) and the rows and bounds
//!   whose multipliers in that QP, relative to its penalty, hold them
//!   there (the certificate `sum y_i grad c_i = 0` of an l1-stationary
//!   point, with `|y_i| = 1` on the violated rows).
//! * **Evaluation errors**: non-finite values at a trial point are
//!   backtracked (also when the gradient or Jacobian of an accepted point
//!   is non-finite); [`Status::EvaluationError`] only when the starting
//!   point, the current Hessian, or every backtracked point is non-finite.

use super::qp::QpSol;
use super::rows::row_viol;
use super::SqpRun;
use crate::api::{max_violation, Status};
use crate::eval::norm_inf;
use ctp_autodiff::Nlp;

/// Rows named in a locally infeasible stop.
const BLAME_ROWS: usize = 6;

/// The rows that carry an infeasibility: violated rows with their slack,
/// rows (`Ok`) and bounds (`Err`) with their relative multiplier.
#[derive(Clone, Debug, Default)]
pub(super) struct Blame {
    pub(super) violated: Vec<(usize, f64)>,
    pub(super) holding: Vec<(Result<usize, usize>, f64)>,
}

impl Blame {
    /// For people: `violated: a (slack s), ...; held by: b (y), ...`.
    pub(super) fn describe(&self, nlp: &dyn Nlp) -> String {
        if self.violated.is_empty() {
            return String::new();
        }
        let v: Vec<String> = self
            .violated
            .iter()
            .map(|&(i, s)| format!("{} ({s:.3e})", nlp.con_name(i)))
            .collect();
        let mut out = format!("; rows that stay violated: {}", v.join(", "));
        if !self.holding.is_empty() {
            let h: Vec<String> = self
                .holding
                .iter()
                .map(|&(k, y)| match k {
                    Ok(i) => format!("{} ({y:.2})", nlp.con_name(i)),
                    Err(j) => format!("bound of {} ({y:.2})", nlp.var_name(j)),
                })
                .collect();
            out.push_str(&format!("; held there by: {}", h.join(", ")));
        }
        out
    }
}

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
    /// `rows`: [`Blame::describe`].
    Infeasible {
        viol: f64,
        viol_l1: f64,
        rows: String,
    },
    /// The line search failed at an infeasible point with a maximal (or
    /// steering-raised) penalty.
    InfeasibleSearch { viol: f64, rows: String },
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
            Stop::Infeasible {
                viol,
                viol_l1,
                rows,
            } => format!(
                "the linearized constraint violation cannot be reduced (violation {viol:.3e}, l1 {viol_l1:.3e}){rows}"
            ),
            Stop::InfeasibleSearch { viol, rows } => {
                format!("line search failed at a point with violation {viol:.3e}{rows}")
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

    /// The rows that carry the infeasibility at the feasibility-biased QP
    /// step `sol` over `rows` with penalty `nu`: the largest linearized
    /// violations at its step, and the largest multipliers relative to
    /// `nu` of the rows and bounds that are not violated.
    pub(super) fn blame(&self, sol: &QpSol, rows: &[usize], nu: f64) -> Blame {
        let (gl, gu) = self.nlp.con_bounds();
        let tol = self.settings.feasibility_tol;
        let mut violated = Vec::new();
        let mut holding = Vec::new();
        for &i in rows {
            let s = row_viol(
                self.c[i] + self.csr.row_dot(i, &self.jac, &sol.d),
                gl[i],
                gu[i],
            );
            if s > tol {
                violated.push((i, s));
            } else if sol.lambda[i].abs() > 1e-3 * nu {
                holding.push((Ok(i), sol.lambda[i] / nu));
            }
        }
        for (j, &z) in sol.z.iter().enumerate() {
            if z.abs() > 1e-3 * nu {
                holding.push((Err(j), z / nu));
            }
        }
        let key = |a: &f64, b: &f64| b.abs().total_cmp(&a.abs());
        violated.sort_by(|a, b| key(&a.1, &b.1));
        holding.sort_by(|a, b| key(&a.1, &b.1));
        violated.truncate(BLAME_ROWS);
        holding.truncate(BLAME_ROWS);
        Blame { violated, holding }
    }

    /// The rows named at a locally infeasible stop: those of the last
    /// feasibility-biased QP, else the most violated rows at the point.
    pub(super) fn blame_text(&self) -> String {
        if let Some(b) = &self.blame {
            return b.describe(self.nlp);
        }
        let (gl, gu) = self.nlp.con_bounds();
        let mut violated: Vec<(usize, f64)> = (0..self.m)
            .map(|i| (i, row_viol(self.c[i], gl[i], gu[i])))
            .filter(|&(_, s)| s > self.settings.feasibility_tol)
            .collect();
        violated.sort_by(|a, b| b.1.total_cmp(&a.1));
        violated.truncate(BLAME_ROWS);
        Blame {
            violated,
            holding: Vec::new(),
        }
        .describe(self.nlp)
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
