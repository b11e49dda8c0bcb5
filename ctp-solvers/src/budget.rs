//! The evaluation budget ([`Settings::budget`]) for a backend that does not
//! enforce it itself ([`Solver::enforces_budget`] is `false`): [`Enforced`]
//! runs the backend on a [`Counted`] view of the problem, which counts
//! every evaluation and, once a count has reached its limit, answers each
//! further request of that kind with NaN *without evaluating*. A backend
//! then gives up (an evaluation error, a failed line search or its own
//! limit); [`Enforced`] reports the stop as [`Status::EvaluationLimit`]
//! at the backend's returned point (or, when that point is not finite, the
//! last point evaluated within the budget), with the objective and the
//! violation there measured on the problem itself.
//!
//! The counts of the outcome are then those of [`Counted`]: evaluations
//! actually made, never more than the budget (a refused request is counted
//! apart, in the counter `budget_refused`).

use crate::api::{
    max_violation, EvalBudget, EvalStats, Outcome, Settings, Solver, SolverError, Status, WarmStart,
};
use ctp_autodiff::{Nlp, Sparsity};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// A backend behind the evaluation budget (see the module documentation).
pub struct Enforced(pub Arc<dyn Solver>);

impl Solver for Enforced {
    fn name(&self) -> &'static str {
        self.0.name()
    }
    fn check_settings(&self, settings: &Settings) -> Result<(), SolverError> {
        self.0.check_settings(settings)
    }
    fn enforces_budget(&self) -> bool {
        true
    }
    fn solve(
        &self,
        nlp: &dyn Nlp,
        settings: &Settings,
        warm: Option<&WarmStart>,
    ) -> Result<Outcome, SolverError> {
        if settings.budget.is_unlimited() || self.0.enforces_budget() {
            return self.0.solve(nlp, settings, warm);
        }
        settings.validate()?;
        let counted = Counted::new(nlp, settings.budget.clone());
        let mut out = self.0.solve(&counted, settings, warm)?;
        counted.finish(&mut out);
        Ok(out)
    }
}

/// The problem with counted evaluations, refused (NaN) past the budget.
pub struct Counted<'a> {
    nlp: &'a dyn Nlp,
    limits: [Option<usize>; 5],
    budget: EvalBudget,
    counts: [AtomicUsize; 5],
    refused: AtomicUsize,
    /// The first kind refused.
    stopped: Mutex<Option<&'static str>>,
    any_refused: AtomicBool,
    /// The last point whose objective was evaluated.
    last_x: Mutex<Vec<f64>>,
}

const OBJ: usize = 0;
const GRAD: usize = 1;
const CONS: usize = 2;
const JAC: usize = 3;
const HESS: usize = 4;

impl<'a> Counted<'a> {
    /// `nlp` under `budget`.
    pub fn new(nlp: &'a dyn Nlp, budget: EvalBudget) -> Self {
        Self {
            nlp,
            limits: budget.limits(),
            budget,
            counts: Default::default(),
            refused: AtomicUsize::new(0),
            stopped: Mutex::new(None),
            any_refused: AtomicBool::new(false),
            last_x: Mutex::new(nlp.initial_point().to_vec()),
        }
    }

    /// Whether one more evaluation of kind `k` is within the budget (and
    /// if so, count it).
    fn allow(&self, k: usize) -> bool {
        let n = self.counts[k].load(Ordering::Relaxed);
        if self.limits[k].is_some_and(|l| n >= l) {
            self.refused.fetch_add(1, Ordering::Relaxed);
            if !self.any_refused.swap(true, Ordering::Relaxed) {
                *self.stopped.lock().unwrap_or_else(|e| e.into_inner()) =
                    Some(EvalBudget::KINDS[k]);
            }
            return false;
        }
        self.counts[k].fetch_add(1, Ordering::Relaxed);
        true
    }

    /// Evaluations made so far, in [`EvalBudget::KINDS`] order.
    pub fn counts(&self) -> [usize; 5] {
        std::array::from_fn(|k| self.counts[k].load(Ordering::Relaxed))
    }

    /// The first kind a request was refused for, if any.
    pub fn stopped(&self) -> Option<&'static str> {
        *self.stopped.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Make `out` tell the truth about the budget: the counts made, and,
    /// when a request was refused, the status [`Status::EvaluationLimit`]
    /// at a finite point with its objective and violation measured.
    pub fn finish(&self, out: &mut Outcome) {
        let c = self.counts();
        let time = (
            out.stats.eval_time_s,
            out.stats.linalg_time_s,
            out.stats.total_time_s,
        );
        out.stats = EvalStats {
            objective: c[OBJ],
            gradient: c[GRAD],
            constraints: c[CONS],
            jacobian: c[JAC],
            hessian: c[HESS],
            eval_time_s: time.0,
            linalg_time_s: time.1,
            total_time_s: time.2,
        };
        let refused = self.refused.load(Ordering::Relaxed) as u64;
        out.counters.insert("budget_refused".into(), refused);
        let Some(kind) = self.stopped() else {
            return;
        };
        let n = self.nlp.num_vars();
        if out.x.len() != n || !out.x.iter().all(|v| v.is_finite()) {
            out.x = self
                .last_x
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .clone();
        }
        let mut g = vec![0.0; self.nlp.num_cons()];
        out.objective = self.nlp.objective(&out.x);
        self.nlp.constraints(&out.x, &mut g);
        out.max_violation = if out.objective.is_finite() && g.iter().all(|v| v.is_finite()) {
            max_violation(self.nlp, &out.x, &g)
        } else {
            f64::INFINITY
        };
        let said = format!(
            "{} (the backend then stopped: {}{}{})",
            self.budget.stop_message(kind, &out.stats),
            out.status,
            if out.message.is_empty() { "" } else { ", " },
            out.message
        );
        out.status = Status::EvaluationLimit;
        out.message = said;
        if out.lambda.len() != self.nlp.num_cons() {
            out.lambda = vec![0.0; self.nlp.num_cons()];
        }
        if out.z.len() != n {
            out.z = vec![0.0; n];
        }
    }
}

impl Nlp for Counted<'_> {
    fn num_vars(&self) -> usize {
        self.nlp.num_vars()
    }
    fn num_cons(&self) -> usize {
        self.nlp.num_cons()
    }
    fn var_bounds(&self) -> (&[f64], &[f64]) {
        self.nlp.var_bounds()
    }
    fn con_bounds(&self) -> (&[f64], &[f64]) {
        self.nlp.con_bounds()
    }
    fn initial_point(&self) -> &[f64] {
        self.nlp.initial_point()
    }
    fn objective(&self, x: &[f64]) -> f64 {
        if !self.allow(OBJ) {
            return f64::NAN;
        }
        let f = self.nlp.objective(x);
        if f.is_finite() {
            let mut last = self.last_x.lock().unwrap_or_else(|e| e.into_inner());
            last.clear();
            last.extend_from_slice(x);
        }
        f
    }
    fn gradient(&self, x: &[f64], grad: &mut [f64]) {
        if self.allow(GRAD) {
            self.nlp.gradient(x, grad)
        } else {
            grad.fill(f64::NAN)
        }
    }
    fn constraints(&self, x: &[f64], g: &mut [f64]) {
        if self.allow(CONS) {
            self.nlp.constraints(x, g)
        } else {
            g.fill(f64::NAN)
        }
    }
    fn jacobian_structure(&self) -> &Sparsity {
        self.nlp.jacobian_structure()
    }
    fn jacobian_values(&self, x: &[f64], vals: &mut [f64]) {
        if self.allow(JAC) {
            self.nlp.jacobian_values(x, vals)
        } else {
            vals.fill(f64::NAN)
        }
    }
    fn hessian_structure(&self) -> &Sparsity {
        self.nlp.hessian_structure()
    }
    fn hessian_values(&self, x: &[f64], sigma: f64, lambda: &[f64], vals: &mut [f64]) {
        if self.allow(HESS) {
            self.nlp.hessian_values(x, sigma, lambda, vals)
        } else {
            vals.fill(f64::NAN)
        }
    }
    fn var_name(&self, i: usize) -> String {
        self.nlp.var_name(i)
    }
    fn con_name(&self, i: usize) -> String {
        self.nlp.con_name(i)
    }
}
