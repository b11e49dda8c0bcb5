//! The built-in SQP backend.
//!
//! A line-search SQP method with elastic (Sl1QP-style) convex QP subproblems:
//!
//! * **Hessian** ([`HessianMode::Exact`]): the exact Hessian of the
//!   Lagrangian `H`. If its dense Cholesky fails, by default (option
//!   `hessian_modification = eigen`, dense path) its eigenvalues below
//!   `1e-8` of the largest diagonal are raised to their absolute value, per
//!   connected block of its pattern ([`crate::dense::modify_eigen`]): the
//!   directions of positive curvature keep their exact curvature. With
//!   `hessian_modification = shift` (and always on the sparse path), first
//!   `H + rho * (J_A'J_A + sum_{j in V} e_j e_j')` is tried for increasing
//!   `rho`, with `A` the equality rows and the rows carrying a multiplier and
//!   `V` the fixed variables and bounds carrying a multiplier: on the active
//!   face this only adds a constant to the QP objective, so when the active
//!   set is right the step is the Newton step of the original QP (fast local
//!   convergence where only the *reduced* Hessian is positive definite, which
//!   is what Ipopt's inertia test checks); the QP multipliers are corrected
//!   for the shift. If no `rho` works, `delta * I` is added on top (Ipopt's
//!   schedule 1e-4 / x100 / x8 / last/3, the bracket then narrowed
//!   geometrically) until the Cholesky succeeds, i.e. the model is always
//!   positive definite. Option `convexify = false` gives plain `H + delta I`.
//!   [`HessianMode::DampedBfgs`]: dense BFGS with Powell damping
//!   (theta = 0.8 rule), Shanno-Phua initial scaling, reset on QP failure.
//! * **Subproblem**: first the plain QP `min 1/2 d'Hd + g'd` subject to the
//!   linearized rows and `x_l <= x + d <= x_u` (intersected with the step
//!   box), by the dense dual active-set method of [`crate::dual_qp`]
//!   (Goldfarb-Idnani): exact, over every row, and cheap where thousands of
//!   rows are inactive, because a row that never becomes violated costs one
//!   sparse dot product per active-set change; each QP starts from the
//!   last one's active set (the first QP of a warm-started solve from the
//!   rows and bounds whose warm multipliers are nonzero). On fleets (from
//!   200 variables, option `qp_blocks`) the same QP is solved block by
//!   block where the Hessian is block diagonal, the blocks tied by a dual
//!   Newton method on the timing rows ([`crate::block_qp`]; the dense
//!   method when it does not converge within its budget). Its step is the
//!   step of the
//!   elastic QP below for every `nu >= |lambda|_inf`, and `nu` is raised to
//!   that. When the linearization is inconsistent (or the method fails) the
//!   step comes from the elastic QP
//!   `min 1/2 d'Hd + g'd + nu * sum(t)` subject to the linearized rows relaxed
//!   by nonnegative elastic slacks `t` on the rows violated at `d = 0` (one
//!   per inequality row, two per equality row; equalities in clarabel's
//!   zero cone), the other rows and the bounds hard, solved by clarabel: the
//!   iterates stay inside the bounds, so `d = 0` with the slacks at the
//!   violations is feasible and that QP is feasible and bounded at every
//!   iterate, and its value is the l1-penalty model. Option
//!   `qp = clarabel` uses the elastic QP only. Rows and bounds with an
//!   infinite side skip that side; fixed variables (`x_l == x_u`) are
//!   equalities `d_j = 0`.
//! * **Globalization**: backtracking line search with the filter of Waechter
//!   and Biegler (theta = l1 violation; switching condition, Armijo on `f`
//!   for f-type steps, filter augmented on h-type steps), falling back on
//!   the l1 exact penalty `f + nu * ||viol||_1` (Armijo) when the filter
//!   search fails; option `line_search = merit` uses the merit test only.
//!   The filter matters on the trajectory problems: rows with very different
//!   scales (speed rows ~1e4, obstacles ~1) make a single-`nu` merit reject
//!   good Newton steps for second-order violations of rows with tiny
//!   multipliers. When the full step is rejected with no decrease of the
//!   violation, up to four second-order corrections (re-linearizing at the
//!   trial point) are tried (Maratos effect). After a backtracking search
//!   the next QP gets a step box `|d|_inf <= radius` (twice the accepted
//!   step, at most a factor 4 smaller than before, doubled after full steps
//!   that reach it, dropped when large); box multipliers are not reported
//!   as bound multipliers.
//! * **Penalty** (QP slack weight and merit): steering rule (Byrd, Nocedal,
//!   Waltz): when the QP leaves slacks nonzero, a QP with a very large
//!   penalty measures the best achievable linearized decrease of the
//!   violation, and `nu` is raised by factors of 10 until the step achieves
//!   all of it (consistent linearization) or a tenth of it (inconsistent);
//!   also `nu >= 1.1 ||lambda_QP||_inf`. `nu` never decreases.
//! * **Row screening**: only rows that are equalities, violated, carry a
//!   multiplier, or lie within `||J_i||_1 * r` of a bound (`r` = three times
//!   the last QP step; 1 at iteration 0) enter the QP. After each QP
//!   every omitted row is checked against the linearization at the step;
//!   violated ones are added and the QP re-solved, so the reduced QP has the
//!   solution of the full QP. Merit, filter and convergence test always use
//!   all rows.
//! * **Stopping** ([`stop`]): convergence (Ipopt-scaled KKT test, with the
//!   current and with the QP multipliers), local infeasibility, evaluation
//!   errors, limits: one [`stop::Stop`] per exit.
//! * **Linear algebra** (option `linear_algebra`, `dense`/`sparse`/`auto`,
//!   default `auto` = sparse from 4000 variables on): the dense path above,
//!   or the sparse path for fleets: the Hessian of the Lagrangian is kept
//!   on its numerical nonzeros (block diagonal per aircraft plus the pairs
//!   whose separation rows carry a multiplier), the positive-definiteness
//!   tests of the convexification and of the `delta I` schedule are sparse
//!   Cholesky factorizations ([`crate::sparse`], faer, one symbolic analysis
//!   per iteration), and the plain QP is solved by clarabel on the sparse
//!   model and Jacobian (option `sparse_qp`; or by the sparse primal-dual
//!   interior-point method of [`crate::ipm_qp`]) over screened rows
//!   (radius at most 0.01) with the same row generation as the elastic QP,
//!   so that its step is the full QP's; it falls back on the elastic QP
//!   like the dual active-set method. Nothing of size `n x n` is formed
//!   before the exact tail.
//!
//! Backend-specific options (`Settings::options`): `qp` (the plain QP's
//! method, [`qp`]), `linear_algebra`, `screening` (of the clarabel QP's
//! rows), `second_order_correction`, `convexify`, `line_search`,
//! `penalty_init`, `penalty_max`, `elastic_step_bound`, ...; the table
//! with their values and defaults is [`crate::options::SQP`] (the defaults:
//! `Options::default` in [`options`]), and an unknown key or a bad value is an error
//! listing the known keys. The backend is deterministic
//! (no hashing, threads or randomness; clarabel runs single-threaded).
//!
//! The modules follow the phases of one iteration: [`options`] (options
//! and constants), [`hessian`] (and [`bfgs`]), [`rows`] (screening, row
//! generation), [`qp`] (solver choice, elastic QP), [`penalty`]
//! (steering), [`globalize`] (filter / merit line search, second-order
//! corrections), [`stop`], and [`observe`] (events: the printed table and
//! the counters of [`Outcome::counters`]).

// Dense and index-coupled numerical loops read clearer with indices.
#![allow(clippy::needless_range_loop)]

mod bfgs;
mod globalize;
mod hessian;
pub mod observe;
mod options;
mod penalty;
mod qp;
mod rows;
mod stop;
pub use qp::record;

use crate::api::*;
use crate::dense::Cholesky;
use crate::eval::{all_finite, check_problem, norm_inf, Evaluator};
use bfgs::Bfgs;
use ctp_autodiff::Nlp;
use hessian::{Model, Reg};
use observe::{Counters, Event, Observer, Printer};
use options::{LinAlg, Options, QpChoice, FEASIBILITY_STEP_MAX_VIOL};
use options::{SPARSE_AUTO_N, TAIL_STAT, TAIL_VIOL};
use qp::{QpSol, QpState};
use rows::Csr;
use std::cell::RefCell;
use std::time::Instant;
use stop::{Kkt, Stop};

/// The built-in SQP backend (name `sqp`).
pub struct Sqp;

impl Solver for Sqp {
    fn name(&self) -> &'static str {
        "sqp"
    }

    fn enforces_budget(&self) -> bool {
        true
    }

    fn check_settings(&self, settings: &Settings) -> Result<(), SolverError> {
        settings.validate()?;
        Options::parse(settings).map(|_| ())
    }

    fn solve(
        &self,
        nlp: &dyn Nlp,
        settings: &Settings,
        warm: Option<&WarmStart>,
    ) -> Result<Outcome, SolverError> {
        self.solve_observed(nlp, settings, warm, None)
    }
}

impl Sqp {
    /// [`Solver::solve`] with an observer of its own that receives every
    /// iteration and event of the solve (besides the printer of
    /// `print_level` and the counters of [`Outcome::counters`]).
    pub fn solve_observed<'a>(
        &self,
        nlp: &'a dyn Nlp,
        settings: &'a Settings,
        warm: Option<&WarmStart>,
        observer: Option<&'a mut dyn Observer>,
    ) -> Result<Outcome, SolverError> {
        settings.validate()?;
        let opts = Options::parse(settings)?;
        check_problem(nlp)?;
        if settings.warm_start {
            if let Some(w) = warm {
                if w.lambda.len() != nlp.num_cons() || w.z.len() != nlp.num_vars() {
                    return Err(SolverError::InvalidProblem(format!(
                        "warm start has {} constraint and {} bound multipliers, the problem has {} rows and {} variables",
                        w.lambda.len(),
                        w.z.len(),
                        nlp.num_cons(),
                        nlp.num_vars()
                    )));
                }
            }
        }
        let warm = if settings.warm_start { warm } else { None };
        SqpRun::new(nlp, settings, opts, warm, observer).run()
    }
}

/// The observers of one solve: the printer, the counters and the caller's.
struct Observers<'o> {
    printer: Printer,
    counters: Counters,
    user: Option<&'o mut dyn Observer>,
}

/// One SQP solve: the problem, the current iterate and what the phases
/// carry from one iteration to the next.
struct SqpRun<'a> {
    nlp: &'a dyn Nlp,
    settings: &'a Settings,
    opts: Options,
    ev: Evaluator<'a>,
    obs: RefCell<Observers<'a>>,
    start: Instant,
    n: usize,
    m: usize,
    csr: Csr,
    // The iterate: point, values, derivatives, multipliers.
    x: Vec<f64>,
    f: f64,
    grad: Vec<f64>,
    c: Vec<f64>,
    jac: Vec<f64>,
    lambda: Vec<f64>,
    z: Vec<f64>,
    /// Exact-penalty weight ([`penalty`]).
    nu: f64,
    history: Vec<IterRecord>,
    /// Screening radius (infinite: all rows; option
    /// `initial_screening_radius` before the first step).
    radius: f64,
    /// The last diagonal shift of the Hessian model (its schedule's start).
    delta_last: f64,
    /// Step-size box of the QP (infinite until a line search backtracks).
    tr_radius: f64,
    /// Filter entries `(theta, f)` and the filter's bounds.
    filter: Vec<(f64, f64)>,
    theta_max: f64,
    theta_min: f64,
    /// What the QPs carry from one to the next.
    qp: QpState,
    /// KKT measures of the current iterate and multipliers, from `record`.
    kkt_cache: Option<Kkt>,
    /// The rows of the last candidate infeasible stationary point.
    blame: Option<stop::Blame>,
}

/// The Hessian model's buffers across iterations.
struct ModelState {
    /// The model of this iteration.
    h: Model,
    /// The damped BFGS matrix (`HessianMode::DampedBfgs`).
    quasi: Option<Bfgs>,
    /// Dense Cholesky workspace.
    work: Cholesky,
    /// Sparse linear algebra.
    sparse: bool,
}

impl ModelState {
    /// Dense `n x n` buffers only where used.
    fn new(n: usize, bfgs: bool, sparse: bool) -> Self {
        ModelState {
            h: Model::default(),
            quasi: bfgs.then(|| Bfgs::identity(n)),
            work: Cholesky::new(if sparse { 0 } else { n }),
            sparse,
        }
    }
}

/// Consecutive-iteration counts that decide stops and retries.
#[derive(Default)]
struct Streaks {
    /// Iterates in a row that are candidate infeasible stationary points.
    infeasible: usize,
    /// Negligible steps in a row.
    tiny: usize,
    /// Failed line searches in a row.
    search_failed: usize,
    /// Failed QPs of this iteration (each retry shifts the model further).
    qp_retry: usize,
}

/// What the loop does after a failed phase.
enum Next {
    /// Start the iteration again (a stronger model, a reset BFGS matrix,
    /// a larger penalty).
    Retry,
    /// Stop.
    Stop(Stop),
}

impl<'a> SqpRun<'a> {
    fn new(
        nlp: &'a dyn Nlp,
        settings: &'a Settings,
        opts: Options,
        warm: Option<&WarmStart>,
        user: Option<&'a mut dyn Observer>,
    ) -> Self {
        let n = nlp.num_vars();
        let m = nlp.num_cons();
        let js = nlp.jacobian_structure();
        let csr = Csr::new(m, &js.rows, &js.cols);
        let (xl, xu) = nlp.var_bounds();
        let x: Vec<f64> = nlp
            .initial_point()
            .iter()
            .enumerate()
            .map(|(i, &v)| v.max(xl[i]).min(xu[i]))
            .collect();
        let (lambda, z) = match warm {
            Some(w) => (w.lambda.clone(), w.z.clone()),
            None => (vec![0.0; m], vec![0.0; n]),
        };
        let active = match warm {
            Some(w) if opts.warm_active_set => qp::active_set::active_guess(nlp, w),
            _ => Vec::new(),
        };
        let radius = opts.initial_radius;
        let nu = opts
            .penalty_init
            .max(1.1 * norm_inf(&lambda))
            .min(opts.penalty_max);
        let obs = Observers {
            printer: Printer {
                level: settings.print_level,
            },
            counters: Counters::default(),
            user,
        };
        SqpRun {
            nlp,
            settings,
            opts,
            ev: Evaluator::with_budget(nlp, &settings.budget),
            obs: RefCell::new(obs),
            start: Instant::now(),
            n,
            m,
            csr,
            x,
            f: f64::NAN,
            grad: vec![0.0; n],
            c: vec![0.0; m],
            jac: vec![0.0; js.rows.len()],
            lambda,
            z,
            nu,
            history: Vec::new(),
            radius,
            delta_last: 0.0,
            tr_radius: f64::INFINITY,
            filter: Vec::new(),
            theta_max: f64::INFINITY,
            theta_min: 0.0,
            qp: QpState {
                active,
                ..QpState::default()
            },
            kkt_cache: None,
            blame: None,
        }
    }

    /// The SQP loop: evaluate (at the start, then at each accepted point)
    /// -> stop test -> Hessian model -> QP with penalty steering ->
    /// globalization (line search) -> accept the step.
    fn run(mut self) -> Result<Outcome, SolverError> {
        if !self.start_point() {
            return self.finish(Stop::StartNotFinite, 0);
        }
        let bfgs = self.settings.hessian == HessianMode::DampedBfgs;
        let sparse = self.sparse_linalg(bfgs);
        let mut model = ModelState::new(self.n, bfgs, sparse);
        let mut streaks = Streaks::default();
        let mut iter = 0usize;
        loop {
            // Stop test with the current multipliers (measured by `record`
            // when the iterate has not changed since), and the limits.
            let k = (self.kkt_cache.take()).unwrap_or_else(|| self.kkt(&self.lambda, &self.z));
            if let Some(stop) = self.stop_test(&k, iter, sparse) {
                return self.finish(stop, iter);
            }
            // Hessian model.
            let reg = match self.hessian_model(&mut model, streaks.qp_retry) {
                Ok(r) => r,
                Err(e) => return self.finish(Stop::Hessian(e), iter),
            };
            // QP with penalty steering; a feasibility step's with the
            // gradient of `stationary_gradient` in place of the objective's.
            let feasibility = !bfgs && self.feasibility_step(&k);
            let grad = match feasibility {
                true => self.stationary_gradient(),
                false => self.grad.clone(),
            };
            let viol0 = self.viol_l1(&self.c);
            let rows = self.select_rows(sparse);
            let qp = self.steered_qp(&model.h, &grad, rows, viol0, streaks.infeasible);
            let (mut sol, rows) = match qp {
                Ok((sol, rows, count)) => {
                    (streaks.infeasible, streaks.qp_retry) = (count, 0);
                    self.qp.accept_inaccurate = false;
                    (sol, rows)
                }
                Err(e) => match self.qp_failed(&e, &mut model, &mut streaks) {
                    Next::Retry => continue,
                    Next::Stop(s) => return self.finish(s, iter),
                },
            };
            self.adopt_qp(&mut sol, &reg, feasibility.then_some(&k));
            // Stop test with the QP multipliers at the current point.
            let kq = self.kkt(&sol.lambda, &sol.z);
            if let Some(stop) = self.qp_stop_test(&kq, &sol, &streaks, viol0) {
                (self.lambda, self.z) = (sol.lambda, sol.z);
                return self.finish(stop, iter);
            }
            // Globalization, and the derivatives at the accepted point.
            let mut ls = self.line_search(&sol, &rows, viol0, &model.h);
            let Some(acc) = ls.accepted.take() else {
                match self.search_failed(&ls, &kq, &mut model, &mut streaks) {
                    Next::Retry => continue,
                    Next::Stop(s) => {
                        if !matches!(s, Stop::SearchFailed { .. }) {
                            (self.lambda, self.z) = (sol.lambda, sol.z);
                        }
                        return self.finish(s, iter);
                    }
                }
            };
            streaks.search_failed = 0;
            // Accept the step.
            if let Some(quasi) = &mut model.quasi {
                self.bfgs_update(quasi, &sol.lambda, &acc);
            }
            iter += 1;
            let alpha = self.accept(acc, sol, (&ls, rows.len(), viol0), &mut streaks);
            self.record(iter, alpha, &reg);
            if streaks.tiny >= 3 {
                let stop = self.negligible_steps();
                return self.finish(stop, iter);
            }
        }
    }

    /// The stop test with the current multipliers, and the limits (the
    /// sparse path's exact tail starts here too).
    fn stop_test(&mut self, k: &Kkt, iter: usize, sparse: bool) -> Option<Stop> {
        if self.converged(k) {
            return Some(Stop::Converged);
        }
        self.enter_exact_tail(sparse, k);
        if iter >= self.settings.max_iterations {
            return Some(Stop::IterationLimit);
        }
        if self.elapsed() > self.settings.time_limit_s {
            return Some(Stop::TimeLimit);
        }
        if let Some(kind) = self.ev.budget_reached() {
            return Some(Stop::EvaluationLimit(kind));
        }
        None
    }

    /// Every QP of the iteration failed with `e`: retry with a stronger
    /// (better conditioned) model, up to three times, or with a reset
    /// BFGS matrix; else stop.
    fn qp_failed(&mut self, e: &str, model: &mut ModelState, streaks: &mut Streaks) -> Next {
        if model.quasi.is_none() && streaks.qp_retry < 3 {
            streaks.qp_retry += 1;
            self.qp.accept_inaccurate = streaks.qp_retry == 3;
            self.emit(Event::QpRetry(e));
            return Next::Retry;
        }
        if let Some(quasi) = model.quasi.as_mut().filter(|q| !q.fresh) {
            quasi.reset();
            return Next::Retry;
        }
        Next::Stop(Stop::QpFailed(e.to_string()))
    }

    /// The stop test with the QP's multipliers `kq` at the current point
    /// (convergence, or local infeasibility after three candidate
    /// iterates in a row).
    fn qp_stop_test(&self, kq: &Kkt, sol: &QpSol, streaks: &Streaks, viol0: f64) -> Option<Stop> {
        if self.observer_level() >= 2 {
            self.emit_qp_kkt(kq, sol);
        }
        if self.converged(kq) {
            return Some(Stop::Converged);
        }
        if kq.viol > self.settings.feasibility_tol && streaks.infeasible >= 3 {
            return Some(Stop::Infeasible {
                viol: kq.viol,
                viol_l1: viol0,
                rows: self.blame_text(),
            });
        }
        None
    }

    /// The line search found no point: stop on non-finite values; retry
    /// with a reset BFGS matrix, or (infeasible point) with a penalty ten
    /// times larger, up to three times; stop as locally infeasible when
    /// the penalty cannot help, else as stalled.
    fn search_failed(
        &mut self,
        ls: &globalize::Search,
        kq: &Kkt,
        model: &mut ModelState,
        streaks: &mut Streaks,
    ) -> Next {
        if ls.nonfinite_seen {
            return Next::Stop(Stop::BacktrackNotFinite);
        }
        streaks.search_failed += 1;
        if let Some(quasi) = model.quasi.as_mut().filter(|q| !q.fresh) {
            quasi.reset();
            return Next::Retry;
        }
        let (infeasible, pmax) = (
            kq.viol > self.settings.feasibility_tol,
            self.opts.penalty_max,
        );
        if infeasible && (self.nu >= pmax || streaks.infeasible > 0) {
            return Next::Stop(Stop::InfeasibleSearch {
                viol: kq.viol,
                rows: self.blame_text(),
            });
        }
        if infeasible && self.nu < pmax && streaks.search_failed < 3 {
            self.nu = (self.nu * 10.0).min(pmax);
            return Next::Retry;
        }
        Next::Stop(Stop::SearchFailed {
            dnorm: ls.dnorm,
            dphi: ls.dphi,
            viol: kq.viol,
            stat: kq.stat_scaled,
        })
    }

    /// Take the accepted point and the QP's multipliers (the QP over
    /// `rows` rows, violation `viol0` before the step); the step box and
    /// the screening radius follow the step. Returns the step length.
    fn accept(
        &mut self,
        acc: globalize::Accepted,
        sol: QpSol,
        (ls, rows, viol0): (&globalize::Search, usize, f64),
        streaks: &mut Streaks,
    ) -> f64 {
        let step = Event::Step {
            rows,
            m: self.m,
            qp_iterations: sol.iterations,
            dnorm: ls.dnorm,
            viol0,
            lin_viol: sol.lin_viol,
        };
        let step_norm = (0..self.n)
            .map(|j| (acc.x[j] - self.x[j]).abs())
            .fold(0.0f64, f64::max);
        if step_norm <= 1e-14 * (1.0 + ls.xnorm) {
            streaks.tiny += 1;
        } else {
            streaks.tiny = 0;
        }
        self.update_radii(acc.alpha, ls.dnorm, ls.xnorm);
        self.x = acc.x;
        self.f = acc.f;
        self.c = acc.c;
        self.grad = acc.grad;
        self.jac = acc.jac;
        self.lambda = sol.lambda;
        self.z = sol.z;
        self.emit(step);
        acc.alpha
    }

    /// The QP step's measures and multipliers as the rest of the iteration
    /// reads them: a feasibility step's `g'd` with the objective's
    /// gradient (`feasibility`: the KKT measures that called for it), the
    /// multipliers corrected for a convexification, and the penalty at
    /// least `1.1 |lambda_QP|_inf`.
    fn adopt_qp(&mut self, sol: &mut QpSol, reg: &Reg, feasibility: Option<&Kkt>) {
        if let Some(k) = feasibility {
            sol.gd = self.grad.iter().zip(&sol.d).map(|(a, b)| a * b).sum();
            let (stat_scaled, viol) = (k.stat_scaled, k.viol);
            self.emit(Event::FeasibilityStep { stat_scaled, viol });
        }
        self.unshift_multipliers(reg, sol);
        self.nu = self
            .nu
            .max((1.1 * norm_inf(&sol.lambda)).min(self.opts.penalty_max));
    }

    /// After three consecutive negligible steps: converged if the point is
    /// a KKT point, else stalled.
    fn negligible_steps(&self) -> Stop {
        let k = self.kkt(&self.lambda, &self.z);
        if self.converged(&k) {
            return Stop::Converged;
        }
        Stop::NegligibleSteps {
            viol: k.viol,
            stat: k.stat_scaled,
        }
    }

    fn elapsed(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// The outcome of the stop `stop` after `iterations` iterations.
    fn finish(mut self, stop: Stop, iterations: usize) -> Result<Outcome, SolverError> {
        let k = self.kkt(&self.lambda, &self.z);
        let total = self.elapsed();
        self.ev.stats.total_time_s = total;
        self.ev.stats.linalg_time_s = (total - self.ev.stats.eval_time_s).max(0.0);
        let (status, message) = (stop.status(), stop.message());
        let qp_solves = self.obs.borrow().counters.get("qp_solves");
        self.emit(Event::Finished {
            status,
            iterations,
            qp_solves,
            seconds: total,
            message: &message,
        });
        Ok(Outcome {
            solver: "sqp".into(),
            status,
            objective: self.f,
            max_violation: k.viol,
            kkt_residual: k.stat,
            x: self.x,
            lambda: self.lambda,
            z: self.z,
            iterations,
            history: self.history,
            stats: self.ev.stats,
            message,
            counters: self.obs.into_inner().counters.counts,
        })
    }

    /// The functions and derivatives at the starting point and the
    /// filter's bounds; `false` if a value is not finite.
    fn start_point(&mut self) -> bool {
        let x = self.x.clone();
        let (mut c, mut g, mut j) = (
            vec![0.0; self.m],
            vec![0.0; self.n],
            vec![0.0; self.jac.len()],
        );
        let f = self.ev.objective(&x);
        self.ev.constraints(&x, &mut c);
        let ok = f.is_finite() && all_finite(&c) && {
            self.ev.gradient(&x, &mut g);
            self.ev.jacobian(&x, &mut j);
            all_finite(&g) && all_finite(&j)
        };
        (self.f, self.c, self.grad, self.jac) = (f, c, g, j);
        self.record(0, 0.0, &Reg::None);
        if !ok {
            return false;
        }
        let theta0 = self.viol_l1(&self.c);
        self.theta_max = 1e4 * theta0.max(1.0);
        self.theta_min = 1e-4 * theta0.max(1.0);
        self.emit(Event::Problem {
            n: self.n,
            m: self.m,
            nnz_jac: self.nlp.jacobian_structure().nnz(),
            nnz_hess: self.nlp.hessian_structure().nnz(),
        });
        true
    }

    /// Sparse or dense linear algebra (option `linear_algebra`; the
    /// quasi-Newton matrix is dense).
    fn sparse_linalg(&self, bfgs: bool) -> bool {
        let sparse = !bfgs
            && match self.opts.linalg {
                LinAlg::Dense => false,
                LinAlg::Sparse => true,
                LinAlg::Auto => self.n >= SPARSE_AUTO_N,
            };
        self.emit(Event::LinearAlgebra { sparse });
        sparse
    }

    /// The objective's gradient less the stationarity residual at the
    /// current multipliers, `g - (g + J'lambda + z) = -(J'lambda + z)`: a
    /// QP with it has the current multipliers as its own at `d = 0` when
    /// the point is feasible, so its active set is the last QP's and the
    /// dual active-set method starts where it ends.
    fn stationary_gradient(&self) -> Vec<f64> {
        let mut r = self.jt_times(&self.lambda);
        for (rj, zj) in r.iter_mut().zip(&self.z) {
            *rj = -(*rj + zj);
        }
        r
    }

    /// Whether this iteration takes a feasibility step (option
    /// `feasibility_steps`; docs/solvers.md): the QP with the gradient of
    /// [`Self::stationary_gradient`] instead of the objective's, whose step
    /// corrects the violation and leaves out what the stationarity
    /// residual would gain, at an iterate that is stationary and
    /// complementary within the tolerances but not feasible (violation at
    /// most [`FEASIBILITY_STEP_MAX_VIOL`]).
    fn feasibility_step(&self, k: &Kkt) -> bool {
        let tol = self.settings.optimality_tol;
        self.opts.feasibility_steps
            && k.viol > self.settings.feasibility_tol
            && k.viol <= FEASIBILITY_STEP_MAX_VIOL
            && k.stat_scaled <= tol
            && k.compl <= tol * k.s_d
    }

    /// The sparse path's exact tail starts at the first nearly feasible,
    /// nearly stationary iterate (`qp = auto`), at the start
    /// (`qp = active_set`), or never.
    fn enter_exact_tail(&mut self, sparse: bool, k: &Kkt) {
        let due = match self.opts.qp {
            QpChoice::Auto => k.viol <= TAIL_VIOL && k.stat_scaled <= TAIL_STAT,
            QpChoice::ActiveSet => true,
            QpChoice::Ipm | QpChoice::Clarabel => false,
        };
        if sparse && !self.qp.exact_tail && due {
            self.qp.exact_tail = true;
            self.emit(Event::ExactTail);
        }
    }
}

#[cfg(test)]
mod tests;
