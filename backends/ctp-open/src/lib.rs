//! # ctp-open — the `open` backend: OpEn's augmented Lagrangian with PANOC
//!
//! [OpEn](https://alphaville.github.io/optimization-engine/) (crate
//! `optimization_engine`; P. Sopasakis, E. Fresk, P. Patrinos, *OpEn: Code
//! Generation for Embedded Nonconvex Optimization*, IFAC World Congress
//! 2020) solves
//!
//! ```text
//!   min f(u)   s.t.   u in U,   F1(u) in C,   F2(u) = 0
//! ```
//!
//! by an augmented Lagrangian method on `F1 in C` and a quadratic penalty on
//! `F2 = 0`, each subproblem (`min psi(u)` over `U`) solved by PANOC
//! (L. Stella, A. Themelis, P. Sopasakis, P. Patrinos, *A simple and
//! efficient algorithm for nonlinear model predictive control*, IEEE CDC
//! 2017), a first-order method with L-BFGS directions that needs only
//! `f`, `grad f`, the rows and Jacobian-transpose products: this backend
//! asks for no Hessian.
//!
//! ## How a ctp [`Nlp`] maps to OpEn
//!
//! * `U` is the variable box `[x_l, x_u]` (a [`Rectangle`](optimization_engine::constraints::Rectangle); infinite ends
//!   allowed): PANOC's iterates always satisfy the bounds.
//! * `F1 = g` over the rows with a finite bound and `C = [g_l, g_u]` (a
//!   [`Rectangle`](optimization_engine::constraints::Rectangle)): two-sided rows, one-sided rows (an infinite end) and,
//!   with the default option `equalities=alm`, equality rows (`g_l = g_u`)
//!   all get augmented-Lagrangian multipliers. With `equalities=penalty`
//!   the equality rows are `F2 = g - g_l` instead (OpEn's penalty method:
//!   no multipliers, feasibility only as the penalty grows). Rows with both
//!   ends infinite are left out.
//! * The multipliers are projected on `Y = [-M, M]^{n1}` (`max_multiplier`,
//!   1e12), the compact set OpEn's theory asks for.
//! * `lambda` of the [`Outcome`] is OpEn's final `y` on the `F1` rows and
//!   `c F2` on penalty rows; `z` comes from the Lagrangian gradient at the
//!   active bounds ([`ctp_adapter::measures`]).
//!
//! ## Settings
//!
//! * `max_iterations`: OpEn's `max_outer_iterations`, the number of outer
//!   (multiplier / penalty) iterations. Each outer iteration runs PANOC for
//!   at most `inner_max_iter` iterations (option, OpEn's
//!   `max_inner_iterations`); the total of PANOC iterations is the counter
//!   `inner_iterations`. Without any row OpEn's PANOC runs alone and
//!   `max_iterations` is its iteration limit.
//! * `feasibility_tol`: OpEn's `delta_tolerance`: it stops when
//!   `||y+ - y|| <= c delta` (which bounds the Euclidean distance of `F1`
//!   from `C`) and `||F2|| <= delta`.
//! * `optimality_tol`: OpEn's `epsilon_tolerance` and PANOC's fixed-point
//!   residual tolerance.
//! * `time_limit_s`: OpEn's `max_duration` (the whole solve).
//! * `warm_start`: the given row multipliers become OpEn's initial `y`.
//! * `budget`: tested before each evaluation OpEn asks for; once a count
//!   has reached its limit the callback returns an error, OpEn returns at
//!   once, and the status is `EvaluationLimit` at the last outer iterate.
//!
//! OpEn's own test uses its scaling (the fixed-point residual is
//! multiplied by PANOC's step `gamma`); the status is decided by ctp's one
//! test ([`ctp_adapter::verdict`]): `Converged` only when OpEn converged and
//! the final point is feasible to `feasibility_tol` and stationary to
//! `optimality_tol` in ctp's scaled measure; otherwise `Stalled` with the
//! failing test named. A stop at OpEn's outer or inner iteration limit is
//! `IterationLimit`, at its time limit `TimeLimit`.
//!
//! The evaluation counts (`Outcome.stats`) are OpEn's requests plus the
//! adapter's own: the objective, gradient and rows at the start, at each
//! outer iteration's end (for the history) and at the final point.
//!
//! ## Non-finite values
//!
//! OpEn stops with an error at the first non-finite cost or gradient (a
//! trial point of PANOC's line search where the model is undefined, e.g. a
//! zero speed). The adapter gives PANOC an extreme barrier there instead:
//! the cost [`BARRIER_COST`] and a zero gradient, so that its line search
//! rejects the point and backtracks (the counter `barrier_values`). A
//! final point with non-finite values is still an evaluation error.
//!
//! ## History
//!
//! One [`IterRecord`] per outer iteration (record 0 is the start): the
//! objective and violation at PANOC's solution, the stationarity residual
//! with the updated multipliers, the largest change of `u` as
//! `step_length`, and the penalty `c` used.

use ctp_adapter::options::Options;
use ctp_adapter::{inf_norm, measures, verdict, Evaluator, RowMap};
use ctp_solvers::options::{Kind, Spec};
use ctp_solvers::{
    max_violation, IterRecord, Nlp, Outcome, Settings, Solver, SolverError, WarmStart,
};
use optimization_engine::{FunctionCallResult, SolverError as OpenError};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

mod run;
use run::{run, Run};

/// The OpEn backend (name `open`).
#[derive(Clone, Copy, Debug, Default)]
pub struct Open;

/// The backend's name.
pub const NAME: &str = "open";

const COUNT1: Kind = Kind::Int {
    min: 1,
    max: i32::MAX as i64,
};
const POS: Kind = Kind::Real {
    min: 0.0,
    max: f64::MAX,
    open_min: true,
};
const FRACTION: Kind = Kind::Real {
    min: 0.0,
    max: 0.999,
    open_min: true,
};

/// Options of `open` (`--option KEY=VALUE`); the defaults are OpEn's.
pub const OPTIONS: &[Spec] = &[
    Spec {
        name: "inner_max_iter",
        kind: COUNT1,
        default: "5000",
        doc: "PANOC iterations per outer iteration (OpEn's max_inner_iterations)",
    },
    Spec {
        name: "lbfgs_memory",
        kind: Kind::Int { min: 1, max: 1000 },
        default: "10",
        doc: "L-BFGS memory of PANOC",
    },
    Spec {
        name: "initial_penalty",
        kind: POS,
        default: "10",
        doc: "the first penalty parameter c",
    },
    Spec {
        name: "penalty_update_factor",
        kind: Kind::Real {
            min: 1.0,
            max: f64::MAX,
            open_min: true,
        },
        default: "5",
        doc: "c grows by this factor when the infeasibility did not drop enough",
    },
    Spec {
        name: "sufficient_decrease",
        kind: FRACTION,
        default: "0.1",
        doc: "the infeasibility must drop by this factor per outer iteration, else c grows",
    },
    Spec {
        name: "initial_inner_tol",
        kind: POS,
        default: "0.1",
        doc: "PANOC's first tolerance (at least optimality_tol), then shrunk per outer iteration",
    },
    Spec {
        name: "inner_tol_update_factor",
        kind: FRACTION,
        default: "0.1",
        doc: "factor on PANOC's tolerance per outer iteration (down to optimality_tol)",
    },
    Spec {
        name: "equalities",
        kind: Kind::Choice(&["alm", "penalty"]),
        default: "alm",
        doc: "equality rows in F1 with multipliers (alm) or as OpEn's F2 = 0 penalty rows",
    },
    Spec {
        name: "restarts",
        kind: Kind::Int { min: 0, max: 100 },
        default: "3",
        doc: "re-runs of OpEn from its solution with a tighter tolerance while it converged in its own (gamma-scaled) measure but not in ctp's",
    },
    Spec {
        name: "max_multiplier",
        kind: POS,
        default: "1e12",
        doc: "multipliers are projected on [-max_multiplier, max_multiplier]",
    },
];

impl Solver for Open {
    fn name(&self) -> &'static str {
        NAME
    }

    fn enforces_budget(&self) -> bool {
        true
    }

    fn check_settings(&self, settings: &Settings) -> Result<(), SolverError> {
        settings.validate()?;
        Options::parse(NAME, OPTIONS, &settings.options).map(|_| ())
    }

    fn solve(
        &self,
        nlp: &dyn Nlp,
        settings: &Settings,
        warm: Option<&WarmStart>,
    ) -> Result<Outcome, SolverError> {
        settings.validate()?;
        let opts = Options::parse(NAME, OPTIONS, &settings.options)?;
        ctp_adapter::validate_problem(nlp)?;
        let y0 = ctp_adapter::warm_lambda(nlp, settings, warm)?;
        let start = Instant::now();
        let setup = Setup::new(nlp, &opts, &settings.budget);
        let trace = Trace::new(&setup, start);
        let run = catch_unwind(AssertUnwindSafe(|| {
            run(&setup, &trace, settings, &opts, y0, start)
        }))
        .map_err(|p| SolverError::Internal {
            backend: NAME,
            reason: format!("panic during the solve: {}", ctp_adapter::panic_text(&*p)),
        })?;
        finish(&setup, &trace, settings, run, start)
    }
}

/// The problem in OpEn's form.
struct Setup<'a> {
    ev: Evaluator<'a>,
    /// Rows of `F1` (in `C`).
    f1: RowMap,
    /// Rows of `F2` (penalty, `= 0`).
    f2: RowMap,
    c_lo: Vec<f64>,
    c_hi: Vec<f64>,
    f2_rhs: Vec<f64>,
    g: RefCell<Vec<f64>>,
}

impl<'a> Setup<'a> {
    fn new(nlp: &'a dyn Nlp, opts: &Options, budget: &ctp_solvers::EvalBudget) -> Self {
        let m = nlp.num_cons();
        let (gl, gu) = nlp.con_bounds();
        let penalty_eq = opts.word("equalities") == "penalty";
        let (mut r1, mut r2) = (Vec::new(), Vec::new());
        for i in 0..m {
            if gl[i] == gu[i] && penalty_eq {
                r2.push(i);
            } else if gl[i].is_finite() || gu[i].is_finite() {
                r1.push(i);
            }
        }
        Self {
            ev: Evaluator::with_budget(nlp, budget),
            c_lo: r1.iter().map(|&i| gl[i]).collect(),
            c_hi: r1.iter().map(|&i| gu[i]).collect(),
            f2_rhs: r2.iter().map(|&i| gl[i]).collect(),
            f1: RowMap::new(m, r1),
            f2: RowMap::new(m, r2),
            g: RefCell::new(vec![0.0; m]),
        }
    }

    /// OpEn's error once the evaluation budget is used up (OpEn then
    /// returns at once; [`failed`] makes it the stop at the budget).
    fn budget(&self) -> FunctionCallResult {
        match self.ev.budget_reached() {
            Some(_) => Err(OpenError::Cost("the evaluation budget is used up")),
            None => Ok(()),
        }
    }

    fn rows(&self, u: &[f64], map: &RowMap, shift: Option<&[f64]>, out: &mut [f64]) {
        let mut g = self.g.borrow_mut();
        self.ev.constraints(u, &mut g);
        for (k, &i) in map.global.iter().enumerate() {
            out[k] = g[i] - shift.map_or(0.0, |s| s[k]);
        }
    }

    fn f1(&self, u: &[f64], out: &mut [f64]) -> FunctionCallResult {
        self.budget()?;
        self.rows(u, &self.f1, None, out);
        Ok(())
    }

    fn f2(&self, u: &[f64], out: &mut [f64]) -> FunctionCallResult {
        self.budget()?;
        self.rows(u, &self.f2, Some(&self.f2_rhs), out);
        Ok(())
    }

    fn cost(&self, u: &[f64], out: &mut f64) -> FunctionCallResult {
        self.budget()?;
        *out = self.ev.objective(u);
        Ok(())
    }

    fn grad(&self, u: &[f64], out: &mut [f64]) -> FunctionCallResult {
        self.budget()?;
        self.ev.gradient(u, out);
        Ok(())
    }

    /// Full-length row multipliers from OpEn's `y` (F1) and `c F2`.
    fn lambda(&self, u: &[f64], y: Option<&[f64]>, c: f64) -> Vec<f64> {
        let m = self.ev.nlp.num_cons();
        let mut lambda = vec![0.0; m];
        if let Some(y) = y {
            for (k, &i) in self.f1.global.iter().enumerate() {
                lambda[i] = y[k];
            }
        }
        if !self.f2.is_empty() {
            let mut v = vec![0.0; self.f2.len()];
            self.rows(u, &self.f2, Some(&self.f2_rhs), &mut v);
            for (k, &i) in self.f2.global.iter().enumerate() {
                lambda[i] = c * v[k];
            }
        }
        lambda
    }
}

/// What PANOC is given for a non-finite cost: an extreme barrier (the
/// point is rejected by its line search), with a zero gradient.
pub const BARRIER_COST: f64 = 1e100;

/// The history, kept from inside OpEn's callbacks.
struct Trace {
    /// Non-finite costs and gradients replaced by the barrier.
    barriers: std::cell::Cell<u64>,
    records: RefCell<Vec<IterRecord>>,
    /// The last `xi = (c, y)` OpEn evaluated `psi` with.
    xi: RefCell<Vec<f64>>,
    last_u: RefCell<Vec<f64>>,
    start: Instant,
}

impl Trace {
    fn new(setup: &Setup<'_>, start: Instant) -> Self {
        let nlp = setup.ev.nlp;
        let x0 = nlp.initial_point().to_vec();
        let f = setup.ev.objective(&x0);
        let mut g = vec![0.0; nlp.num_cons()];
        setup.ev.constraints(&x0, &mut g);
        let rec = IterRecord {
            iter: 0,
            objective: f,
            primal_infeasibility: max_violation(nlp, &x0, &g),
            dual_infeasibility: 0.0,
            step_length: 0.0,
            penalty: 0.0,
            elapsed_s: start.elapsed().as_secs_f64(),
        };
        Self {
            barriers: std::cell::Cell::new(0),
            records: RefCell::new(vec![rec]),
            xi: RefCell::new(Vec::new()),
            last_u: RefCell::new(x0),
            start,
        }
    }

    fn barrier_cost(&self, cost: &mut f64) {
        if !cost.is_finite() {
            *cost = BARRIER_COST;
            self.barriers.set(self.barriers.get() + 1);
        }
    }

    fn barrier_grad(&self, grad: &mut [f64]) {
        if grad.iter().any(|g| !g.is_finite()) {
            grad.iter_mut().for_each(|g| *g = 0.0);
            self.barriers.set(self.barriers.get() + 1);
        }
    }

    /// Record the end of an outer iteration at PANOC's solution `u`.
    fn outer(&self, setup: &Setup<'_>, u: &[f64]) {
        let nlp = setup.ev.nlp;
        let xi = self.xi.borrow();
        let c = xi.first().copied().unwrap_or(0.0);
        // the multiplier update OpEn makes next: y + c (F1 - P_C(F1 + y/c))
        let y_plus: Vec<f64> = if setup.f1.is_empty() || c <= 0.0 {
            Vec::new()
        } else {
            let mut w = vec![0.0; setup.f1.len()];
            let _ = setup.f1(u, &mut w);
            (0..w.len())
                .map(|k| {
                    let y = xi[1 + k];
                    let p = (w[k] + y / c).clamp(setup.c_lo[k], setup.c_hi[k]);
                    y + c * (w[k] - p)
                })
                .collect()
        };
        let lambda = setup.lambda(u, (!y_plus.is_empty()).then_some(&y_plus[..]), c);
        let mut r = vec![0.0; u.len()];
        setup.ev.gradient(u, &mut r);
        let mut jt = vec![0.0; u.len()];
        setup.ev.jacobian_t_times(u, &lambda, &mut jt);
        let (xl, xu) = nlp.var_bounds();
        let dual = (0..u.len()).fold(0.0f64, |a, i| {
            let v = r[i] + jt[i];
            // projected: a bound that is active with the right sign absorbs v
            let v = if (u[i] <= xl[i] && v > 0.0) || (u[i] >= xu[i] && v < 0.0) {
                0.0
            } else {
                v
            };
            if v.is_nan() {
                f64::INFINITY
            } else {
                a.max(v.abs())
            }
        });
        let mut g = vec![0.0; nlp.num_cons()];
        setup.ev.constraints(u, &mut g);
        let mut last = self.last_u.borrow_mut();
        let step = inf_norm(
            &u.iter()
                .zip(last.iter())
                .map(|(a, b)| a - b)
                .collect::<Vec<_>>(),
        );
        last.copy_from_slice(u);
        let mut recs = self.records.borrow_mut();
        let iter = recs.len();
        recs.push(IterRecord {
            iter,
            objective: setup.ev.objective(u),
            primal_infeasibility: max_violation(nlp, u, &g),
            dual_infeasibility: dual,
            step_length: step,
            penalty: c,
            elapsed_s: self.start.elapsed().as_secs_f64(),
        });
    }
}

/// The outcome: ctp's measures and verdict at OpEn's final point.
fn finish(
    setup: &Setup<'_>,
    trace: &Trace,
    settings: &Settings,
    run: Result<(Run, usize), SolverError>,
    start: Instant,
) -> Result<Outcome, SolverError> {
    let (run, restarts) = run?;
    let lambda = setup.lambda(&run.x, run.y.as_deref(), run.penalty);
    let m = measures(&setup.ev, &run.x, Some(&lambda), settings);
    let (status, why) = verdict(&run.claim, &m, settings);
    let message = match (why.is_empty(), run.summary.is_empty()) {
        (true, _) => run.summary,
        (false, true) => why,
        (false, false) => format!("{why}; {}", run.summary),
    };
    let mut counters = BTreeMap::new();
    counters.insert("inner_iterations".to_string(), run.inner as u64);
    counters.insert("restarts".to_string(), restarts as u64);
    counters.insert("barrier_values".to_string(), trace.barriers.get());
    counters.insert("f1_rows".to_string(), setup.f1.len() as u64);
    counters.insert("f2_rows".to_string(), setup.f2.len() as u64);
    let total = start.elapsed().as_secs_f64();
    Ok(Outcome {
        solver: NAME.into(),
        status,
        x: run.x,
        lambda: m.lambda,
        z: m.z,
        objective: m.objective,
        max_violation: m.max_violation,
        kkt_residual: m.kkt_residual,
        iterations: run.outer,
        history: trace.records.take(),
        stats: setup.ev.stats(total),
        message,
        counters,
    })
}
