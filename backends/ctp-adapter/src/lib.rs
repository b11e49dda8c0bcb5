//! # ctp-adapter — what an adapter of an external NLP solver to ctp needs
//!
//! An external solver becomes a ctp backend by implementing
//! [`ctp_solvers::Solver`] for any [`Nlp`]. The solver's own stopping tests
//! differ from ctp's (OpEn: a fixed-point residual of PANOC and a multiplier
//! change; NLopt: relative changes of `f` and `x`), and some solvers return
//! no multipliers. This crate gives every adapter the same final judgement
//! of what the solver returned, so that a status means the same for every
//! backend:
//!
//! * [`Evaluator`]: the NLP's functions with evaluation counts and time
//!   ([`ctp_solvers::EvalStats`]), a cache of the last point's rows and
//!   Jacobian (solvers often ask for both at one point in two calls), and
//!   the evaluation budget ([`Settings::budget`]:
//!   [`Evaluator::budget_reached`], which an adapter tests before each
//!   evaluation it passes on, so that it stops its solver there);
//! * [`measures`]: at a point, the objective, the largest violation, the
//!   multipliers (the solver's, or a least-squares estimate on the active
//!   rows and bounds), the KKT stationarity residual and its scaling;
//! * [`verdict`]: the [`ctp_solvers::Status`] from the solver's own claim and those
//!   measures: a stop at a limit stays `IterationLimit` / `TimeLimit`,
//!   `Converged` only when the final point is feasible and stationary
//!   within the [`Settings`] tolerances;
//! * [`options`]: typed `KEY=VALUE` options through ctp's option policy;
//! * `testing` (cargo feature `testing`): what the adapters' tests share.
//!
//! The stationarity test is the one of ctp's built-in SQP and ALM (Ipopt's
//! scaling, A. Wächter and L. T. Biegler, *On the implementation of an
//! interior-point filter line-search algorithm*, Math. Prog. 106, 2006,
//! eq. (5)): `||grad f + J^T lambda + z||_inf <= optimality_tol * s_d` with
//! `s_d = max(100, (||lambda||_1 + ||z||_1) / (m + n)) / 100`.

pub mod measures;
pub mod options;
#[cfg(feature = "testing")]
pub mod testing;

pub use measures::{measures, measures_at, verdict, Claim, Measures};

use ctp_solvers::{EvalBudget, EvalStats, Nlp, Settings, SolverError};
use std::cell::{Cell, RefCell};
use std::time::Instant;

/// The NLP's functions, counted and timed, with the last point's rows and
/// Jacobian kept (a second request at the same point is not evaluated
/// again and not counted).
pub struct Evaluator<'a> {
    /// The problem.
    pub nlp: &'a dyn Nlp,
    counts: [Cell<usize>; 5],
    eval_time: Cell<f64>,
    g_cache: RefCell<(Vec<f64>, Vec<f64>)>,
    j_cache: RefCell<(Vec<f64>, Vec<f64>)>,
    budget: EvalBudget,
}

impl<'a> Evaluator<'a> {
    /// Counters at zero, empty caches.
    pub fn new(nlp: &'a dyn Nlp) -> Self {
        Self {
            nlp,
            counts: Default::default(),
            eval_time: Cell::new(0.0),
            g_cache: RefCell::new((Vec::new(), Vec::new())),
            j_cache: RefCell::new((Vec::new(), Vec::new())),
            budget: EvalBudget::default(),
        }
    }

    /// Counters at zero, empty caches, under `budget`.
    pub fn with_budget(nlp: &'a dyn Nlp, budget: &EvalBudget) -> Self {
        Self {
            budget: budget.clone(),
            ..Self::new(nlp)
        }
    }

    /// The first kind whose count has reached its budget, if any (then the
    /// adapter passes no further evaluation on to its solver).
    pub fn budget_reached(&self) -> Option<&'static str> {
        self.budget
            .reached_counts(&std::array::from_fn(|k| self.counts[k].get()))
    }

    /// The message of a stop at the budget (counts so far).
    pub fn budget_message(&self, kind: &str) -> String {
        self.budget.stop_message(kind, &self.stats(0.0))
    }

    fn timed<R>(&self, k: usize, f: impl FnOnce() -> R) -> R {
        let t = Instant::now();
        let r = f();
        self.eval_time
            .set(self.eval_time.get() + t.elapsed().as_secs_f64());
        self.counts[k].set(self.counts[k].get() + 1);
        r
    }

    /// `f(x)`.
    pub fn objective(&self, x: &[f64]) -> f64 {
        self.timed(0, || self.nlp.objective(x))
    }

    /// `grad f(x)` into `out`.
    pub fn gradient(&self, x: &[f64], out: &mut [f64]) {
        self.timed(1, || self.nlp.gradient(x, out))
    }

    /// `g(x)` into `out` (from the cache when `x` is the last point).
    pub fn constraints(&self, x: &[f64], out: &mut [f64]) {
        let mut c = self.g_cache.borrow_mut();
        if c.0.as_slice() != x {
            c.1.resize(self.nlp.num_cons(), 0.0);
            let (cx, cg) = &mut *c;
            self.timed(2, || self.nlp.constraints(x, cg));
            cx.clear();
            cx.extend_from_slice(x);
        }
        out.copy_from_slice(&c.1);
    }

    /// Jacobian values (structure order) into `out`, cached like
    /// [`Evaluator::constraints`].
    pub fn jacobian(&self, x: &[f64], out: &mut [f64]) {
        let mut c = self.j_cache.borrow_mut();
        if c.0.as_slice() != x {
            c.1.resize(self.nlp.jacobian_structure().nnz(), 0.0);
            let (cx, cj) = &mut *c;
            self.timed(3, || self.nlp.jacobian_values(x, cj));
            cx.clear();
            cx.extend_from_slice(x);
        }
        out.copy_from_slice(&c.1);
    }

    /// `out = J(x)^T d` (one Jacobian evaluation unless cached).
    pub fn jacobian_t_times(&self, x: &[f64], d: &[f64], out: &mut [f64]) {
        self.jacobian_t_times_rows(x, d, None, out)
    }

    /// `out = J_R(x)^T d` over the rows `rows` (`d[k]` belongs to row
    /// `rows[k]`; every row when `None`).
    pub fn jacobian_t_times_rows(
        &self,
        x: &[f64],
        d: &[f64],
        rows: Option<&RowMap>,
        out: &mut [f64],
    ) {
        let mut c = self.j_cache.borrow_mut();
        if c.0.as_slice() != x {
            c.1.resize(self.nlp.jacobian_structure().nnz(), 0.0);
            let (cx, cj) = &mut *c;
            self.timed(3, || self.nlp.jacobian_values(x, cj));
            cx.clear();
            cx.extend_from_slice(x);
        }
        out.iter_mut().for_each(|v| *v = 0.0);
        let s = self.nlp.jacobian_structure();
        for (k, &v) in c.1.iter().enumerate() {
            let r = match rows {
                None => Some(s.rows[k]),
                Some(map) => map.local(s.rows[k]),
            };
            if let Some(r) = r {
                out[s.cols[k]] += v * d[r];
            }
        }
    }

    /// Evaluation counts and time; `total_s` is the solve's wall time.
    pub fn stats(&self, total_s: f64) -> EvalStats {
        let c = |k: usize| self.counts[k].get();
        let eval = self.eval_time.get();
        EvalStats {
            objective: c(0),
            gradient: c(1),
            constraints: c(2),
            jacobian: c(3),
            hessian: c(4),
            eval_time_s: eval,
            linalg_time_s: (total_s - eval).max(0.0),
            total_time_s: total_s,
        }
    }
}

/// A subset of the rows, numbered `0..len` in the order given.
#[derive(Clone, Debug)]
pub struct RowMap {
    local: Vec<Option<usize>>,
    /// The global row of each local one.
    pub global: Vec<usize>,
}

impl RowMap {
    /// The rows `global` of an NLP with `m` rows.
    pub fn new(m: usize, global: Vec<usize>) -> Self {
        let mut local = vec![None; m];
        for (k, &r) in global.iter().enumerate() {
            local[r] = Some(k);
        }
        Self { local, global }
    }
    /// The local number of global row `r`, if it is in the subset.
    pub fn local(&self, r: usize) -> Option<usize> {
        self.local[r]
    }
    /// Number of rows in the subset.
    pub fn len(&self) -> usize {
        self.global.len()
    }
    /// No row.
    pub fn is_empty(&self) -> bool {
        self.global.is_empty()
    }
}

/// Check sizes and bounds of `nlp` (the error names the first bad item).
pub fn validate_problem(nlp: &dyn Nlp) -> Result<(), SolverError> {
    let n = nlp.num_vars();
    let m = nlp.num_cons();
    let (xl, xu) = nlp.var_bounds();
    let (gl, gu) = nlp.con_bounds();
    if xl.len() != n || xu.len() != n || gl.len() != m || gu.len() != m {
        return Err(SolverError::InvalidProblem(
            "bound lengths do not match the problem size".into(),
        ));
    }
    if nlp.initial_point().len() != n {
        return Err(SolverError::InvalidProblem(format!(
            "the initial point has {} entries, the problem {n} variables",
            nlp.initial_point().len()
        )));
    }
    for (what, lo, hi) in [("variable", xl, xu), ("row", gl, gu)] {
        for i in 0..lo.len() {
            if lo[i].is_nan() || hi[i].is_nan() || lo[i] > hi[i] {
                let name = if what == "row" {
                    nlp.con_name(i)
                } else {
                    nlp.var_name(i)
                };
                return Err(SolverError::InvalidProblem(format!(
                    "{what} {i} ({name}) has bounds [{}, {}]",
                    lo[i], hi[i]
                )));
            }
        }
    }
    let js = nlp.jacobian_structure();
    if js.rows.iter().any(|&r| r >= m) || js.cols.iter().any(|&c| c >= n) {
        return Err(SolverError::InvalidProblem(
            "Jacobian structure out of range".into(),
        ));
    }
    Ok(())
}

/// The warm-start multipliers to use, if `settings.warm_start` asks for
/// them; an error when their sizes do not fit the problem.
pub fn warm_lambda<'w>(
    nlp: &dyn Nlp,
    settings: &Settings,
    warm: Option<&'w ctp_solvers::WarmStart>,
) -> Result<Option<&'w [f64]>, SolverError> {
    match warm {
        Some(w) if settings.warm_start => {
            if w.lambda.len() != nlp.num_cons() {
                return Err(SolverError::InvalidProblem(format!(
                    "warm start has {} row multipliers, the problem {} rows",
                    w.lambda.len(),
                    nlp.num_cons()
                )));
            }
            Ok(Some(&w.lambda))
        }
        _ => Ok(None),
    }
}

/// `true` when every entry is finite.
pub fn finite(v: &[f64]) -> bool {
    v.iter().all(|a| a.is_finite())
}

/// Largest absolute entry (infinity for a NaN).
pub fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, &b| {
        if b.is_nan() {
            f64::INFINITY
        } else {
            a.max(b.abs())
        }
    })
}

/// The message of a caught panic.
pub fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}
