//! What the built-in backends (SQP and ALM) share around an [`Nlp`]: its
//! evaluations counted and timed ([`Evaluator`], into [`EvalStats`]) and the
//! vector helpers both read (finiteness, infinity norm).

use crate::api::{EvalBudget, EvalStats, SolverError};
use ctp_autodiff::Nlp;
use std::time::Instant;

/// Counting, timing wrapper around the NLP: every call adds one to its
/// counter in [`EvalStats`] and its wall time to `eval_time_s`.
pub struct Evaluator<'a> {
    /// The problem evaluated.
    pub nlp: &'a dyn Nlp,
    /// Evaluations and their time so far.
    pub stats: EvalStats,
    /// The solve's evaluation budget ([`crate::Settings::budget`]).
    pub budget: EvalBudget,
}

impl<'a> Evaluator<'a> {
    /// An evaluator with zero counts.
    pub fn new(nlp: &'a dyn Nlp) -> Self {
        Evaluator {
            nlp,
            stats: EvalStats::default(),
            budget: EvalBudget::default(),
        }
    }
    /// An evaluator with zero counts under `budget`.
    pub fn with_budget(nlp: &'a dyn Nlp, budget: &EvalBudget) -> Self {
        Evaluator {
            budget: budget.clone(),
            ..Self::new(nlp)
        }
    }
    /// The first kind whose count has reached its budget, if any (the
    /// backends test it at their iteration boundaries).
    pub fn budget_reached(&self) -> Option<&'static str> {
        self.budget.reached(&self.stats)
    }
    fn timed<R>(&mut self, f: impl FnOnce(&dyn Nlp) -> R) -> R {
        let t = Instant::now();
        let r = f(self.nlp);
        self.stats.eval_time_s += t.elapsed().as_secs_f64();
        r
    }
    /// `f(x)`.
    pub fn objective(&mut self, x: &[f64]) -> f64 {
        self.stats.objective += 1;
        self.timed(|p| p.objective(x))
    }
    /// `grad f(x)` into `out`.
    pub fn gradient(&mut self, x: &[f64], out: &mut [f64]) {
        self.stats.gradient += 1;
        self.timed(|p| p.gradient(x, out))
    }
    /// The row values `g(x)` into `out` (no call for a problem without rows).
    pub fn constraints(&mut self, x: &[f64], out: &mut [f64]) {
        self.stats.constraints += 1;
        if out.is_empty() {
            return;
        }
        self.timed(|p| p.constraints(x, out))
    }
    /// The Jacobian values (COO, the problem's structure) into `out`.
    pub fn jacobian(&mut self, x: &[f64], out: &mut [f64]) {
        self.stats.jacobian += 1;
        if out.is_empty() {
            return;
        }
        self.timed(|p| p.jacobian_values(x, out))
    }
    /// The Hessian of the Lagrangian `grad^2 f + sum lambda_i grad^2 g_i`
    /// (objective factor 1; COO, the problem's structure) into `out`.
    pub fn hessian(&mut self, x: &[f64], lambda: &[f64], out: &mut [f64]) {
        self.stats.hessian += 1;
        self.timed(|p| p.hessian_values(x, 1.0, lambda, out))
    }
}

/// Every entry finite.
pub fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|a| a.is_finite())
}

/// `max_i |v_i|` (0 for an empty vector; NaN entries are skipped).
pub fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, &b| a.max(b.abs()))
}

/// The structural checks of a problem before a solve: sizes of the bounds
/// and the start, ordered bounds (no NaN, no `+inf` lower or `-inf` upper
/// bound), Jacobian and Hessian structures in range.
pub fn check_problem(nlp: &dyn Nlp) -> Result<(), SolverError> {
    let n = nlp.num_vars();
    let m = nlp.num_cons();
    let (xl, xu) = nlp.var_bounds();
    let (gl, gu) = nlp.con_bounds();
    if xl.len() != n || xu.len() != n || nlp.initial_point().len() != n {
        return Err(SolverError::InvalidProblem(
            "variable bounds / initial point do not match num_vars".into(),
        ));
    }
    if gl.len() != m || gu.len() != m {
        return Err(SolverError::InvalidProblem(
            "row bounds do not match num_cons".into(),
        ));
    }
    for i in 0..n {
        if xl[i].is_nan()
            || xu[i].is_nan()
            || xl[i] > xu[i]
            || xl[i] == f64::INFINITY
            || xu[i] == f64::NEG_INFINITY
        {
            return Err(SolverError::InvalidProblem(format!(
                "variable {} has bounds [{}, {}]",
                nlp.var_name(i),
                xl[i],
                xu[i]
            )));
        }
    }
    for i in 0..m {
        if gl[i].is_nan()
            || gu[i].is_nan()
            || gl[i] > gu[i]
            || gl[i] == f64::INFINITY
            || gu[i] == f64::NEG_INFINITY
        {
            return Err(SolverError::InvalidProblem(format!(
                "row {} has bounds [{}, {}]",
                nlp.con_name(i),
                gl[i],
                gu[i]
            )));
        }
    }
    let js = nlp.jacobian_structure();
    if js.rows.len() != js.cols.len()
        || js.rows.iter().any(|&r| r >= m)
        || js.cols.iter().any(|&c| c >= n)
    {
        return Err(SolverError::InvalidProblem(
            "Jacobian structure out of range".into(),
        ));
    }
    let hs = nlp.hessian_structure();
    if hs.rows.len() != hs.cols.len()
        || hs.rows.iter().any(|&r| r >= n)
        || hs.cols.iter().any(|&c| c >= n)
    {
        return Err(SolverError::InvalidProblem(
            "Hessian structure out of range".into(),
        ));
    }
    Ok(())
}
