//! Augmented-Lagrangian backend (`alm`): a LANCELOT / ALGENCAN / OpEn style
//! outer loop (multiplier and penalty updates) over a bound-constrained
//! projected Newton inner solver written for it.
//!
//! # Outer loop
//!
//! The rows `l_i <= g_i(x) <= u_i` (equalities have `l_i = u_i`, one-sided
//! rows an infinite bound) enter the Powell–Hestenes–Rockafellar augmented
//! Lagrangian with the slacks eliminated analytically,
//!
//! ```text
//!   psi(x) = f(x) + sum_i [ rho/2 dist(g_i(x) + y_i/rho, [l_i, u_i])^2 - y_i^2/(2 rho) ],
//! ```
//!
//! which is once continuously differentiable with gradient
//! `grad f + J^T yhat`, `yhat_i = rho (s_i - P_[l_i,u_i](s_i))`,
//! `s_i = g_i + y_i/rho` (the first-order multiplier estimate; sign
//! convention of [`Outcome`]: Lagrangian `f + lambda^T g`, a row active at its
//! upper bound has `lambda >= 0`, at its lower bound `lambda <= 0`). Each
//! subproblem minimizes `psi` subject to the variable bounds only (the
//! constant `-y^2/(2 rho)` is left out of the computed value).
//!
//! After each subproblem: `y <- yhat` (safeguarded to `|y| <= 1e12`), the
//! infeasibility-complementarity measure `V = ||g - P(g + y_old/rho)||_inf`
//! (ALGENCAN's) is compared with the previous one and, if it did not drop by
//! the factor `decrease_factor`, `rho <- rho_factor rho` (up to `rho_max`;
//! the options' defaults: `Params::default`). The inner tolerance starts at
//! 0.1 and falls by 10 per outer iteration down to `optimality_tol` (at once
//! when there are no rows, with a warm start, or as soon as a subproblem
//! solution meets the feasibility target); it is scaled by the `s_d` of the
//! current multipliers like the outer stationarity test. The initial penalty
//! is `rho_init`; every subproblem starts from the previous solution.
//!
//! Converged requires all of: the true `max_violation <= 0.1 feasibility_tol`,
//! `V <= 0.1 feasibility_tol` (which also enforces complementarity; see
//! `FEAS_TARGET` for the factor 0.1 and its fallback) and the projected
//! gradient of the Lagrangian at `lambda = yhat`, i.e. the KKT stationarity
//! residual `||grad f + J^T lambda + z||_inf` with the bound multipliers `z`
//! it implies, `<= optimality_tol * s_d` with the SQP backend's (Ipopt's)
//! scaling `s_d = max(100, (||lambda||_1 + ||z||_1) / (m + n)) / 100`.
//!
//! `LocallyInfeasible` is reported when `V > feasibility_tol`, `rho >= 1e8`,
//! `V` stagnates (`V > 0.9 V_prev`) and the point is stationary for the
//! infeasibility itself: `||x - P_box(x - J^T r)||_inf <= 1e-3 ||r||_inf *
//! max(1, ||J||_max)` with `r = g - P_[l,u](g)`. When `rho` reaches its cap
//! without that, the status is `Stalled`.
//!
//! # Inner solver: projected Newton with the exact generalized Hessian
//!
//! `psi` is piecewise twice differentiable; its generalized Hessian is
//! `H = H_L(x, yhat) + rho sum_{i active} grad g_i grad g_i^T` (the
//! Hessian of the Lagrangian from [`Nlp::hessian_values`] with `sigma = 1`,
//! `lambda = yhat`, plus the Gauss–Newton terms of the rows whose shifted
//! value `s_i` lies outside its interval; equality rows always). `H` is
//! sparse ([`crate::sparse::SpSym`], upper triangle): its pattern is that of
//! `H_L` plus the clique of every row (any row can become active) plus the
//! diagonal, built once per solve (the cliques once per distinct column set
//! of the rows), with one symbolic analysis (AMD ordering) per solve; every
//! factorization re-assembles the values on that pattern and runs faer's
//! sequential sparse Cholesky ([`crate::sparse::SparseChol`]). Each inner
//! iteration (Bertsekas' projected Newton method):
//!
//! 1. `eps = min(1e-3, ||x - P(x - grad psi)||_inf)`; the active set holds
//!    the variables within `eps` of a bound whose gradient points outward;
//!    they get the diagonally scaled steepest-descent step
//!    `-grad_i / H_ii`.
//! 2. On the free set `F`, `d_F` approximately minimizes the piecewise
//!    quadratic model `q(d) = grad f . d + 1/2 d^T (H_L + tau I) d +
//!    sum_i rho/2 dist(s_i + J_i d, [l_i, u_i])^2` (rows linearized inside
//!    the distance): starting from `d = 0` and the rows active at `x`, each
//!    pass solves the quadratic piece of the current row set by a sparse
//!    Cholesky factorization (its matrix is the generalized Hessian above
//!    with the current row set, the variables outside `F` given identity
//!    rows and columns), moves towards that solution with backtracking on
//!    `q` (so `q` decreases monotonically and cannot cycle; along the
//!    segment `q` is a quadratic plus one distance term per row, whose
//!    linearized values and slopes are computed once per pass, so a trial
//!    costs O(m)) and recomputes
//!    the row set from `s + J d`; at most
//!    `MODEL_PASSES` passes. The first pass is the plain generalized Newton
//!    step; the later ones anticipate the rows the step switches on or off.
//!    Without them Newton's method zig-zagged across the kinks of `psi` on
//!    the trajectory NLPs (the active rows alternating between two sets and
//!    every other step cut to a few percent). By default
//!    (`hessian_modification = eigen`) `H_L` is made positive definite first,
//!    once per inner iteration: each connected block of its nonzeros whose
//!    Cholesky fails gets its eigenvalues below `1e-8` of the largest
//!    diagonal raised to their absolute value ([`crate::dense::modify_eigen`],
//!    as in the SQP backend), so every direction of positive curvature keeps
//!    its exact curvature. For that, the pattern of `H_L` holds every entry
//!    of each connected block of its structure (per aircraft, joined by
//!    pairwise terms; terms declared linear, such as the timing rows, add no
//!    entries); a block of more than `EIGEN_BLOCK_MAX` variables leaves the
//!    shift alone. Measured (2026-12-17, one N_c = 25 solve of the peer's
//!    NLP each, `ctp solve`, against `shift`): scenario 1 668 -> 147 inner
//!    iterations in its first stage, 1.71 -> 0.98 s; scenario 2 8.80 ->
//!    2.00 s (its J 0.5317 -> 0.5326, a neighbouring local optimum).
//!    Then (and with `hessian_modification = shift` alone) `tau >= 0` is the
//!    first shift of Ipopt's inertia-correction schedule (0, then 1e-4 or a
//!    third of the last shift, then x100 / x8) for which the factorization
//!    succeeds (no non-positive pivot); if the model still does not
//!    decrease, the scaled steepest-descent direction is used.
//! 3. Projected Armijo search along the arc `x(a) = P(x + a d)`:
//!    `psi(x(a)) <= psi(x) + 1e-4 grad psi . (x(a) - x)`, halving `a`
//!    (quartering it after non-finite values). Decreases at the rounding
//!    level of `psi` are accepted when the prediction is at that level too
//!    (so Newton can still reduce the gradient at large `rho`). If the
//!    projection destroys descent, the scaled steepest-descent direction on
//!    all variables is searched instead.
//!
//! Stops when the projected gradient is below the inner tolerance. Away from
//! the kinks of `psi` (rows changing between active and inactive) this is
//! Newton's method on a smooth function, so the inner solves converge
//! quadratically once the active rows settle. All buffers (sparse Hessian of
//! the Lagrangian, generalized Hessian pattern and values, symbolic and
//! numeric Cholesky factor, trial point, Jacobian values, ...; nothing
//! `n x n` dense) live in one cache
//! allocated once per solve and reused by every inner iteration.
//!
//! # Reporting
//!
//! `history` has one [`IterRecord`] per **outer** iteration (record 0 is the
//! starting point): objective, true `max_violation`, projected gradient of the
//! Lagrangian, the infinity norm of the outer step `x_k - x_{k-1}` as
//! `step_length`, and the `rho` used in that subproblem as `penalty`.
//! `iterations` counts outer iterations; `Settings::max_iterations` limits
//! the total of **inner** iterations over the solve (each inner solve also
//! stops at `inner_max_iter`), and at that total the solve stops with
//! `IterationLimit` (unless it converged); `counters` holds
//! `inner_iterations`, `model_passes` and `factorizations`, and the
//! message the totals too. Bound
//! multipliers: `z_i = -(grad f + J^T lambda)_i` at an active bound when the
//! sign is right (`z = z_u - z_l`), else 0.
//!
//! `EvaluationError`: the functions are non-finite at the starting point, or
//! their derivatives are non-finite at an accepted point, or a line search
//! ends without an acceptable point after meeting non-finite values.
//!
//! Options (`Settings::options`): `rho_init`, `rho_max`, `rho_factor`,
//! `decrease_factor`, `inner_max_iter`, `hessian_modification`; the table
//! (values; defaults: `Params::default`) is [`crate::options::ALM`], and an
//! unknown key or a bad value is an error listing the known keys.
//!
//! The method is deterministic: no randomness, no threads, no hashing.

// Index loops over several parallel arrays read more clearly here.
#![allow(clippy::needless_range_loop)]

mod cache;
mod inner;
mod newton;
#[cfg(test)]
mod tests;

use crate::api::*;
use crate::eval::{all_finite, Evaluator};
use cache::Cache;
use ctp_autodiff::Nlp;
use inner::Inner;
use std::time::Instant;

/// The outer loop aims at `FEAS_TARGET * feasibility_tol` for the violation
/// and `V`: the objective error of an ALM iterate is about `|lambda| *
/// violation`, and the multiplier iteration converges only linearly, so
/// stopping right at the tolerance leaves the objective visibly inexact. If
/// the loop ends (iteration limit, stall) at an iterate that meets the
/// tolerances themselves, it still reports `Converged`.
const FEAS_TARGET: f64 = 0.1;

/// The augmented-Lagrangian backend.
pub struct Alm;

/// Tunable constants (defaults documented in the module docs).
#[derive(Clone, Debug, PartialEq)]
struct Params {
    rho_init: f64,
    rho_max: f64,
    rho_factor: f64,
    decrease_factor: f64,
    inner_max_iter: usize,
    /// `hessian_modification = eigen` (else `shift`).
    eigen: bool,
}

/// The defaults: the only copy (the option table's default column is tested
/// against it).
impl Default for Params {
    fn default() -> Self {
        Params {
            rho_init: 10.0,
            rho_max: 1e12,
            rho_factor: 10.0,
            decrease_factor: 0.25,
            inner_max_iter: 500,
            eigen: true,
        }
    }
}

impl Params {
    fn from_settings(s: &Settings) -> Result<Self, SolverError> {
        let mut p = Params::default();
        for (spec, v) in crate::options::parse("alm", &s.options)? {
            match spec.name {
                "rho_init" => p.rho_init = v.as_f64(),
                "rho_max" => p.rho_max = v.as_f64(),
                "rho_factor" => p.rho_factor = v.as_f64(),
                "decrease_factor" => p.decrease_factor = v.as_f64(),
                "inner_max_iter" => p.inner_max_iter = v.as_f64() as usize,
                "hessian_modification" => p.eigen = v.as_str() == "eigen",
                other => unreachable!("alm option table and parser disagree on `{other}`"),
            }
        }
        p.inner_max_iter = p.inner_max_iter.max(1);
        Ok(p)
    }
}

fn project(v: f64, lo: f64, hi: f64) -> f64 {
    // Bounds are validated (lo <= hi, not NaN); NaN `v` stays NaN.
    v.max(lo).min(hi)
}

fn validate_problem(nlp: &dyn Nlp) -> Result<(), SolverError> {
    let n = nlp.num_vars();
    let m = nlp.num_cons();
    let (xl, xu) = nlp.var_bounds();
    let (gl, gu) = nlp.con_bounds();
    if xl.len() != n
        || xu.len() != n
        || nlp.initial_point().len() != n
        || gl.len() != m
        || gu.len() != m
    {
        return Err(SolverError::InvalidProblem(
            "bound / initial point lengths do not match the problem size".into(),
        ));
    }
    for (what, lo, hi) in [("variable", xl, xu), ("row", gl, gu)] {
        for i in 0..lo.len() {
            if lo[i].is_nan() || hi[i].is_nan() || lo[i] > hi[i] {
                return Err(SolverError::InvalidProblem(format!(
                    "{what} {i} has bounds [{}, {}]",
                    lo[i], hi[i]
                )));
            }
        }
    }
    let js = nlp.jacobian_structure();
    let hs = nlp.hessian_structure();
    if js.rows.iter().any(|&r| r >= m) || js.cols.iter().any(|&c| c >= n) {
        return Err(SolverError::InvalidProblem(
            "Jacobian structure out of range".into(),
        ));
    }
    if hs.rows.iter().zip(&hs.cols).any(|(&r, &c)| r >= n || c > r) {
        return Err(SolverError::InvalidProblem(
            "Hessian structure must be lower triangular and in range".into(),
        ));
    }
    Ok(())
}

/// The outer loop's state: the cache (current point and its data), the
/// multipliers, the penalty and the inner tolerance, the history.
struct Outer<'a> {
    nlp: &'a dyn Nlp,
    settings: &'a Settings,
    params: Params,
    start: Instant,
    ev: Evaluator<'a>,
    c: Cache,
    /// Multiplier estimates `y` (the outer iterate's) and their copy as
    /// the outcome's `lambda`.
    y: Vec<f64>,
    lambda: Vec<f64>,
    rho: f64,
    /// Inner tolerance (before its `s_d` scaling).
    omega: f64,
    /// `V` of the last outer iteration.
    v_prev: f64,
    /// Inner solves in a row that stalled.
    stalls: usize,
    /// Whether the last outer iterate met the tolerances themselves.
    met_tol: bool,
    x_prev: Vec<f64>,
    history: Vec<IterRecord>,
}

/// What one outer iteration measured at its new point.
struct Measured {
    v: f64,
    viol: f64,
    pg: f64,
}

/// Why the outer loop stopped, with the message.
type Stop = (Status, String);

impl<'a> Outer<'a> {
    fn new(
        nlp: &'a dyn Nlp,
        settings: &'a Settings,
        params: Params,
        warm: Option<&WarmStart>,
    ) -> Result<Self, SolverError> {
        let start = Instant::now();
        let mut c = Cache::new(nlp, params.eigen)?;
        c.debug = settings.print_level >= 2;
        if c.debug {
            print_problem(&c);
        }
        let m = c.m;
        let mut y = vec![0.0; m];
        if settings.warm_start {
            if let Some(w) = warm {
                if w.lambda.len() != m {
                    return Err(SolverError::InvalidProblem(format!(
                        "warm start has {} constraint multipliers, the problem {m}",
                        w.lambda.len()
                    )));
                }
                y.copy_from_slice(&w.lambda);
            }
        }
        // Inner tolerance: 0.1, falling; at once the final one without rows
        // or with a warm start.
        let opt_tol = settings.optimality_tol;
        let warm_started = settings.warm_start && warm.is_some();
        let omega = if m == 0 || warm_started {
            opt_tol
        } else {
            opt_tol.max(1e-1)
        };
        Ok(Outer {
            nlp,
            settings,
            rho: params.rho_init,
            params,
            start,
            ev: Evaluator::with_budget(nlp, &settings.budget),
            lambda: y.clone(),
            y,
            omega,
            v_prev: f64::INFINITY,
            stalls: 0,
            met_tol: false,
            x_prev: c.x.clone(),
            c,
            history: Vec::new(),
        })
    }

    fn elapsed(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Record 0: the (projected) starting point; a stop when its function
    /// values are not finite.
    fn record_start(&mut self) -> Option<Stop> {
        let f0 = self.ev.objective(&self.c.x);
        self.ev.constraints(&self.c.x, &mut self.c.g);
        if !f0.is_finite() || !all_finite(&self.c.g) {
            return Some((
                Status::EvaluationError,
                "non-finite function values at the starting point".into(),
            ));
        }
        self.history.push(IterRecord {
            iter: 0,
            objective: f0,
            primal_infeasibility: max_violation(self.nlp, &self.c.x, &self.c.g),
            dual_infeasibility: f64::NAN,
            step_length: 0.0,
            penalty: self.rho,
            elapsed_s: self.elapsed(),
        });
        None
    }

    /// One outer iteration `k` (as OpEn's ALM step): inner solve ->
    /// multiplier update -> stop test -> penalty and tolerance update.
    fn step(&mut self, k: usize) -> Option<Stop> {
        let (inner, why) = self.inner_solve();
        if let Some(stop) = self.inner_stop(inner, &why) {
            return Some(stop);
        }
        // `c.g`, `c.yhat`, `c.grad` belong to `c.x`.
        let v = self.c.v_measure(&self.y, self.rho);
        self.update_multipliers();
        let at = self.record(k, v, inner);
        if let Some(stop) = self.stop_test(&at, why) {
            return Some(stop);
        }
        let limit = self.settings.max_iterations;
        if self.c.inner_iters >= limit {
            return Some((
                Status::IterationLimit,
                format!(
                    "{} inner iterations, the limit max_iterations = {limit}",
                    self.c.inner_iters
                ),
            ));
        }
        self.update_penalty(v);
        if self.elapsed() > self.settings.time_limit_s {
            return Some((Status::TimeLimit, String::new()));
        }
        if let Some(kind) = self.ev.budget_reached() {
            let why = self.ev.budget.stop_message(kind, &self.ev.stats);
            return Some((Status::EvaluationLimit, why));
        }
        None
    }

    /// The bound-constrained subproblem from the current point, to the
    /// inner tolerance scaled like the outer stationarity test (`s_d` of
    /// the current multipliers), within `inner_max_iter` and what is left
    /// of `max_iterations` for the inner iterations of the whole solve.
    fn inner_solve(&mut self) -> (Inner, String) {
        let (n, m) = (self.c.n, self.c.m);
        let sd_y = (self.y.iter().map(|a| a.abs()).sum::<f64>() / ((m + n).max(1) as f64))
            .max(100.0)
            / 100.0;
        let (start, limit) = (self.start, self.settings.time_limit_s);
        let deadline = move || start.elapsed().as_secs_f64() > limit;
        self.c.inner(
            &mut self.ev,
            &self.y,
            self.rho,
            self.omega * sd_y,
            self.params
                .inner_max_iter
                .min(self.settings.max_iterations - self.c.inner_iters),
            &deadline,
        )
    }

    /// The stops an inner solve decides (non-finite values, the time
    /// limit); counts the stalled ones.
    fn inner_stop(&mut self, inner: Inner, why: &str) -> Option<Stop> {
        match inner {
            Inner::EvalError => return Some((Status::EvaluationError, why.to_string())),
            Inner::TimeLimit => return Some((Status::TimeLimit, String::new())),
            Inner::EvalLimit => return Some((Status::EvaluationLimit, why.to_string())),
            Inner::Stalled => self.stalls += 1,
            Inner::Converged | Inner::IterLimit => self.stalls = 0,
        }
        None
    }

    /// `y <- yhat`, safeguarded to `|y| <= 1e12`.
    fn update_multipliers(&mut self) {
        for i in 0..self.c.m {
            self.y[i] = self.c.yhat[i].clamp(-1e12, 1e12);
        }
        self.lambda.copy_from_slice(&self.y);
    }

    /// The history record of outer iteration `k` (and its printed line).
    fn record(&mut self, k: usize, v: f64, inner: Inner) -> Measured {
        let c = &self.c;
        let f = self.ev.objective(&c.x);
        let viol = max_violation(self.nlp, &c.x, &c.g);
        let pg = c.proj_grad();
        let step =
            c.x.iter()
                .zip(&self.x_prev)
                .fold(0.0f64, |a, (p, q)| a.max((p - q).abs()));
        self.x_prev.copy_from_slice(&c.x);
        let rho = self.rho;
        self.history.push(IterRecord {
            iter: k,
            objective: f,
            primal_infeasibility: viol,
            dual_infeasibility: pg,
            step_length: step,
            penalty: rho,
            elapsed_s: self.start.elapsed().as_secs_f64(),
        });
        if self.settings.print_level > 0 {
            let c = &self.c;
            println!(
                "alm {k:4}  f {f:+.8e}  viol {viol:.2e}  V {v:.2e}  pg {pg:.2e}  rho {rho:.1e}  omega {:.1e}  inner {:?} ({} total{})",
                self.omega,
                inner,
                c.inner_iters,
                if c.debug {
                    format!(", {} model passes, {} factorizations", c.passes_total, c.factors)
                } else {
                    String::new()
                }
            );
        }
        Measured { v, viol, pg }
    }

    /// Converged (at `FEAS_TARGET` of the tolerances), locally infeasible,
    /// or stalled (the penalty at its cap, or three stalled inner solves).
    fn stop_test(&mut self, at: &Measured, why: String) -> Option<Stop> {
        let (feas_tol, opt_tol) = (self.settings.feasibility_tol, self.settings.optimality_tol);
        let Measured { v, viol, pg } = *at;
        let rho = self.rho;
        let stationary = pg <= opt_tol * self.c.s_d(&self.y);
        self.met_tol = viol <= feas_tol && v <= feas_tol && stationary;
        if viol <= FEAS_TARGET * feas_tol && v <= FEAS_TARGET * feas_tol && stationary {
            return Some((Status::Converged, String::new()));
        }
        if v > feas_tol && rho >= 1e8 && v > 0.9 * self.v_prev && !self.met_tol {
            let s = self.c.infeasibility_stationarity();
            if s <= 1e-3 {
                return Some((
                    Status::LocallyInfeasible,
                    format!(
                        "constraint violation {viol:.3e} stopped decreasing at rho = {rho:.1e}; the point is stationary for the infeasibility (relative {s:.1e})"
                    ),
                ));
            }
            if rho >= self.params.rho_max {
                return Some((
                    Status::Stalled,
                    format!(
                        "penalty at its cap {:.1e}, violation {viol:.3e} not decreasing",
                        self.params.rho_max
                    ),
                ));
            }
        }
        if self.stalls >= 3 {
            return Some((Status::Stalled, why));
        }
        None
    }

    /// `rho <- rho_factor rho` (up to `rho_max`) when `V` did not drop by
    /// `decrease_factor`; the next inner tolerance (the final one once the
    /// subproblem solution is feasible to the target).
    fn update_penalty(&mut self, v: f64) {
        let (feas_tol, opt_tol) = (self.settings.feasibility_tol, self.settings.optimality_tol);
        let p = &self.params;
        if v > FEAS_TARGET * feas_tol && v > p.decrease_factor * self.v_prev {
            self.rho = (self.rho * p.rho_factor).min(p.rho_max);
        }
        self.v_prev = v;
        self.omega = if v <= FEAS_TARGET * feas_tol {
            opt_tol
        } else {
            (self.omega * 0.1).max(opt_tol)
        };
    }

    /// The outcome at the final point, measured on the original problem.
    fn finish(mut self, mut status: Status, mut message: String, iterations: usize) -> Outcome {
        let feas_tol = self.settings.feasibility_tol;
        if self.met_tol && matches!(status, Status::IterationLimit | Status::Stalled) {
            // The stricter internal target was not reached, the requested
            // tolerances were.
            status = Status::Converged;
        }
        let (n, c, ev) = (self.c.n, &mut self.c, &mut self.ev);
        let x = c.x.clone();
        let objective = ev.objective(&x);
        ev.constraints(&x, &mut c.g);
        let max_viol = if objective.is_finite() && all_finite(&c.g) {
            max_violation(self.nlp, &x, &c.g)
        } else {
            f64::INFINITY
        };
        // grad f + J^T lambda, and z from the active bounds.
        let mut r = vec![0.0; n];
        ev.gradient(&x, &mut r);
        ev.jacobian(&x, &mut c.jac);
        for k in 0..c.jac.len() {
            r[c.jac_cols[k]] += self.lambda[c.jac_rows[k]] * c.jac[k];
        }
        let mut z = vec![0.0; n];
        for i in 0..n {
            let at_lo = x[i] <= c.xl[i] && r[i] > 0.0;
            let at_hi = x[i] >= c.xu[i] && r[i] < 0.0;
            if at_lo || at_hi {
                z[i] = -r[i];
            }
        }
        let kkt = r.iter().zip(&z).fold(0.0f64, |a, (p, q)| {
            let v = (p + q).abs();
            if v.is_nan() {
                f64::INFINITY
            } else {
                a.max(v)
            }
        });
        if status == Status::Converged && (max_viol.is_nan() || max_viol > feas_tol) {
            // Never report success with violated constraints.
            status = Status::Stalled;
            message = format!("final violation {max_viol:.3e} exceeds feasibility_tol");
        }
        let total = self.start.elapsed().as_secs_f64();
        ev.stats.total_time_s = total;
        ev.stats.linalg_time_s = (total - ev.stats.eval_time_s).max(0.0);
        let summary = format!(
            "{} outer / {} inner iterations, rho = {:.1e}",
            iterations, c.inner_iters, self.rho
        );
        let message = if message.is_empty() {
            summary
        } else {
            format!("{message}; {summary}")
        };
        Outcome {
            solver: "alm".into(),
            status,
            x,
            lambda: self.lambda,
            z,
            objective,
            max_violation: max_viol,
            kkt_residual: kkt,
            iterations,
            history: self.history,
            stats: self.ev.stats,
            message,
            counters: self.c.counters(),
        }
    }
}

/// The problem's sizes and patterns (print level 2).
fn print_problem(c: &Cache) {
    println!(
        "alm: n {}, m {}, generalized Hessian pattern {} entries ({} distinct row column sets), Cholesky factor {} entries, {}",
        c.n,
        c.m,
        c.mm.nnz(),
        c.set_cols.len(),
        c.chol.len_l(),
        if c.eig_blocks.is_empty() {
            "shift tau I".to_string()
        } else {
            format!(
                "eigenvalue modification on {} block(s) of the Hessian of the Lagrangian (largest {})",
                c.eig_blocks.len(),
                c.eig_blocks.iter().map(|b| b.len()).max().unwrap_or(0)
            )
        }
    );
}

impl Solver for Alm {
    fn name(&self) -> &'static str {
        "alm"
    }

    fn enforces_budget(&self) -> bool {
        true
    }

    fn check_settings(&self, settings: &Settings) -> Result<(), SolverError> {
        settings.validate()?;
        Params::from_settings(settings).map(|_| ())
    }

    /// The outer loop (module docs): start, outer iterations until a stop,
    /// the outcome.
    fn solve(
        &self,
        nlp: &dyn Nlp,
        settings: &Settings,
        warm: Option<&WarmStart>,
    ) -> Result<Outcome, SolverError> {
        settings.validate()?;
        validate_problem(nlp)?;
        let params = Params::from_settings(settings)?;
        let mut run = Outer::new(nlp, settings, params, warm)?;
        if let Some((status, message)) = run.record_start() {
            return Ok(run.finish(status, message, 0));
        }
        for k in 1..=settings.max_iterations {
            if let Some((status, message)) = run.step(k) {
                return Ok(run.finish(status, message, k));
            }
        }
        let k = settings.max_iterations;
        Ok(run.finish(Status::IterationLimit, String::new(), k))
    }
}
