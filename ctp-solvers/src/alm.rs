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
//! the factor 0.25, `rho <- 10 rho` (up to 1e12). The inner tolerance starts at
//! 0.1 and falls by 10 per outer iteration down to `optimality_tol` (at once
//! when there are no rows, with a warm start, or as soon as a subproblem
//! solution meets the feasibility target); it is scaled by the `s_d` of the
//! current multipliers like the outer stationarity test. The initial penalty
//! is `rho = 10`; every subproblem starts from the previous solution.
//!
//! Converged requires all of: the true `max_violation <= 0.1 feasibility_tol`,
//! `V <= 0.1 feasibility_tol` (which also enforces complementarity; see
//! [`FEAS_TARGET`] for the factor 0.1 and its fallback) and the projected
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
//! value `s_i` lies outside its interval; equality rows always). The problems
//! of this project are small (`n <= ~500`) and `H` is formed dense. Each
//! inner iteration (Bertsekas' projected Newton method):
//!
//! 1. `eps = min(1e-3, ||x - P(x - grad psi)||_inf)`; the active set holds
//!    the variables within `eps` of a bound whose gradient points outward;
//!    they get the diagonally scaled steepest-descent step
//!    `-grad_i / H_ii`.
//! 2. On the free set `F`, `d_F` approximately minimizes the piecewise
//!    quadratic model `q(d) = grad f . d + 1/2 d^T (H_L + tau I) d +
//!    sum_i rho/2 dist(s_i + J_i d, [l_i, u_i])^2` (rows linearized inside
//!    the distance): starting from `d = 0` and the rows active at `x`, each
//!    pass solves the quadratic piece of the current row set by a dense
//!    Cholesky factorization (its matrix is the generalized Hessian above
//!    plus the rows the model has switched on), moves towards that solution
//!    with backtracking on `q` (so `q` decreases monotonically and cannot
//!    cycle) and recomputes the row set from `s + J d`; at most
//!    [`MODEL_PASSES`] passes. The first pass is the plain generalized Newton
//!    step; the later ones anticipate the rows the step switches on or off.
//!    Without them Newton's method zig-zagged across the kinks of `psi` on
//!    the trajectory NLPs (the active rows alternating between two sets and
//!    every other step cut to a few percent). `tau >= 0` is the first shift
//!    of Ipopt's inertia-correction schedule (0, then 1e-4 or a third of the
//!    last shift, then x100 / x8) for which the factorization succeeds; if
//!    the model still does not decrease, the scaled steepest-descent
//!    direction is used.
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
//! quadratically once the active rows settle. All buffers (dense Hessian,
//! Cholesky factor, trial point, Jacobian values, ...) live in one cache
//! allocated once per solve and reused by every inner iteration.
//!
//! # Reporting
//!
//! `history` has one [`IterRecord`] per **outer** iteration (record 0 is the
//! starting point): objective, true `max_violation`, projected gradient of the
//! Lagrangian, the infinity norm of the outer step `x_k - x_{k-1}` as
//! `step_length`, and the `rho` used in that subproblem as `penalty`.
//! `iterations` counts outer iterations (`Settings::max_iterations` limits
//! them); the message reports the total of inner iterations. Bound
//! multipliers: `z_i = -(grad f + J^T lambda)_i` at an active bound when the
//! sign is right (`z = z_u - z_l`), else 0.
//!
//! `EvaluationError`: the functions are non-finite at the starting point, or
//! their derivatives are non-finite at an accepted point, or a line search
//! ends without an acceptable point after meeting non-finite values.
//!
//! Options (`Settings::options`): `rho_init` (10), `rho_max` (1e12),
//! `rho_factor` (10, > 1), `decrease_factor` (0.25, in (0, 1]),
//! `inner_max_iter` (500); the table is [`crate::options::ALM`], and an
//! unknown key or a bad value is an error listing the known keys.
//!
//! The method is deterministic: no randomness, no threads, no hashing.

// Index loops over several parallel arrays read more clearly here.
#![allow(clippy::needless_range_loop)]

use crate::api::*;
use ctp_autodiff::Nlp;
use std::time::Instant;

/// The outer loop aims at `FEAS_TARGET * feasibility_tol` for the violation
/// and `V`: the objective error of an ALM iterate is about `|lambda| *
/// violation`, and the multiplier iteration converges only linearly, so
/// stopping right at the tolerance leaves the objective visibly inexact. If
/// the loop ends (iteration limit, stall) at an iterate that meets the
/// tolerances themselves, it still reports `Converged`.
const FEAS_TARGET: f64 = 0.1;

/// Most active-set passes of the step model in [`Cache::newton_dir`].
const MODEL_PASSES: usize = 15;

/// The augmented-Lagrangian backend.
pub struct Alm;

/// Tunable constants (defaults documented in the module docs).
#[derive(Clone, Debug)]
struct Params {
    rho_init: f64,
    rho_max: f64,
    rho_factor: f64,
    decrease_factor: f64,
    inner_max_iter: usize,
}

impl Params {
    fn from_settings(s: &Settings) -> Result<Self, SolverError> {
        let mut p = Params {
            rho_init: 10.0,
            rho_max: 1e12,
            rho_factor: 10.0,
            decrease_factor: 0.25,
            inner_max_iter: 500,
        };
        for (spec, v) in crate::options::parse("alm", &s.options)? {
            match spec.name {
                "rho_init" => p.rho_init = v.as_f64(),
                "rho_max" => p.rho_max = v.as_f64(),
                "rho_factor" => p.rho_factor = v.as_f64(),
                "decrease_factor" => p.decrease_factor = v.as_f64(),
                "inner_max_iter" => p.inner_max_iter = v.as_f64() as usize,
                other => unreachable!("alm option table and parser disagree on `{other}`"),
            }
        }
        p.inner_max_iter = p.inner_max_iter.max(1);
        Ok(p)
    }
}

/// Counting, timing wrapper around the NLP.
struct Ev<'a> {
    nlp: &'a dyn Nlp,
    stats: EvalStats,
}

impl Ev<'_> {
    fn f(&mut self, x: &[f64]) -> f64 {
        let t = Instant::now();
        let v = self.nlp.objective(x);
        self.stats.objective += 1;
        self.stats.eval_time_s += t.elapsed().as_secs_f64();
        v
    }
    fn grad(&mut self, x: &[f64], out: &mut [f64]) {
        let t = Instant::now();
        self.nlp.gradient(x, out);
        self.stats.gradient += 1;
        self.stats.eval_time_s += t.elapsed().as_secs_f64();
    }
    fn cons(&mut self, x: &[f64], out: &mut [f64]) {
        let t = Instant::now();
        self.nlp.constraints(x, out);
        self.stats.constraints += 1;
        self.stats.eval_time_s += t.elapsed().as_secs_f64();
    }
    fn jac(&mut self, x: &[f64], out: &mut [f64]) {
        let t = Instant::now();
        self.nlp.jacobian_values(x, out);
        self.stats.jacobian += 1;
        self.stats.eval_time_s += t.elapsed().as_secs_f64();
    }
    fn hess(&mut self, x: &[f64], lambda: &[f64], out: &mut [f64]) {
        let t = Instant::now();
        self.nlp.hessian_values(x, 1.0, lambda, out);
        self.stats.hessian += 1;
        self.stats.eval_time_s += t.elapsed().as_secs_f64();
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|a| a.is_finite())
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, a| m.max(a.abs()))
}

/// Why an inner solve stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Inner {
    Converged,
    IterLimit,
    Stalled,
    EvalError,
    TimeLimit,
}

/// Everything the inner and outer loops need, allocated once per solve.
struct Cache {
    n: usize,
    m: usize,
    xl: Vec<f64>,
    xu: Vec<f64>,
    gl: Vec<f64>,
    gu: Vec<f64>,
    /// Jacobian entries of each row: `(column, index into jac values)`.
    rows: Vec<Vec<(usize, usize)>>,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    hess_rows: Vec<usize>,
    hess_cols: Vec<usize>,
    /// Current point and its data: constraint values, `psi` (without its
    /// constant), objective gradient, `grad psi = grad f + J^T yhat`,
    /// Jacobian values, multiplier estimate `yhat`.
    x: Vec<f64>,
    g: Vec<f64>,
    psi: f64,
    gf: Vec<f64>,
    grad: Vec<f64>,
    jac: Vec<f64>,
    yhat: Vec<f64>,
    /// Trial point and its constraint values.
    xt: Vec<f64>,
    gt: Vec<f64>,
    /// Sparse Hessian values; dense generalized Hessian of `psi`
    /// (row-major, full); Cholesky factor of the free block (row-major,
    /// `k x k` in the first `k*k` entries).
    hv: Vec<f64>,
    h: Vec<f64>,
    chol: Vec<f64>,
    /// Newton direction; scratch vector.
    d: Vec<f64>,
    w: Vec<f64>,
    free: Vec<usize>,
    is_free: Vec<bool>,
    /// Shifted row values `g + y/rho`; the bound each row is outside of in
    /// the step model (NaN: inside); diagonal of the generalized Hessian;
    /// position of each variable in `free` (`usize::MAX`: not free); model
    /// passes of the last direction.
    sh: Vec<f64>,
    bnd: Vec<f64>,
    /// Trial direction of the step model.
    dn: Vec<f64>,
    diag: Vec<f64>,
    pos: Vec<usize>,
    passes: usize,
    /// Shift of the last successful factorization (Ipopt-style memory).
    tau_last: f64,
    /// Shift used for the current direction.
    tau: f64,
    inner_iters: usize,
    /// Print one line per inner iteration (print level 2).
    debug: bool,
    /// Rows in the generalized Hessian at the last inner iteration.
    n_active: usize,
}

fn project(v: f64, lo: f64, hi: f64) -> f64 {
    // Bounds are validated (lo <= hi, not NaN); NaN `v` stays NaN.
    v.max(lo).min(hi)
}

/// In-place dense Cholesky `A = L L^T` of the leading `k x k` row-major block
/// of `a` (lower triangle read and overwritten). False if a pivot is not
/// positive (relative to `dmax`, the largest diagonal magnitude) or not
/// finite.
fn cholesky(a: &mut [f64], k: usize, dmax: f64) -> bool {
    let tiny = 1e-14 * dmax.max(f64::MIN_POSITIVE);
    for j in 0..k {
        let mut s = a[j * k + j];
        for p in 0..j {
            s -= a[j * k + p] * a[j * k + p];
        }
        if !(s > tiny && s.is_finite()) {
            return false;
        }
        let ljj = s.sqrt();
        a[j * k + j] = ljj;
        for i in (j + 1)..k {
            let mut s = a[i * k + j];
            for p in 0..j {
                s -= a[i * k + p] * a[j * k + p];
            }
            a[i * k + j] = s / ljj;
        }
    }
    true
}

/// Solve `L L^T v = b` in place (`b` overwritten by `v`) with the factor of
/// [`cholesky`].
fn chol_solve(l: &[f64], k: usize, b: &mut [f64]) {
    for i in 0..k {
        let mut s = b[i];
        for p in 0..i {
            s -= l[i * k + p] * b[p];
        }
        b[i] = s / l[i * k + i];
    }
    for i in (0..k).rev() {
        let mut s = b[i];
        for p in (i + 1)..k {
            s -= l[p * k + i] * b[p];
        }
        b[i] = s / l[i * k + i];
    }
}

impl Cache {
    fn new(nlp: &dyn Nlp) -> Self {
        let n = nlp.num_vars();
        let m = nlp.num_cons();
        let (xl, xu) = nlp.var_bounds();
        let (gl, gu) = nlp.con_bounds();
        let js = nlp.jacobian_structure();
        let hs = nlp.hessian_structure();
        let mut rows = vec![Vec::new(); m];
        for k in 0..js.nnz() {
            rows[js.rows[k]].push((js.cols[k], k));
        }
        let x: Vec<f64> = nlp
            .initial_point()
            .iter()
            .enumerate()
            .map(|(i, &v)| project(v, xl[i], xu[i]))
            .collect();
        Cache {
            n,
            m,
            xl: xl.to_vec(),
            xu: xu.to_vec(),
            gl: gl.to_vec(),
            gu: gu.to_vec(),
            rows,
            jac_rows: js.rows.clone(),
            jac_cols: js.cols.clone(),
            hess_rows: hs.rows.clone(),
            hess_cols: hs.cols.clone(),
            xt: x.clone(),
            x,
            g: vec![0.0; m],
            psi: f64::NAN,
            gf: vec![0.0; n],
            grad: vec![0.0; n],
            jac: vec![0.0; js.nnz()],
            yhat: vec![0.0; m],
            gt: vec![0.0; m],
            hv: vec![0.0; hs.nnz()],
            h: vec![0.0; n * n],
            chol: vec![0.0; n * n],
            d: vec![0.0; n],
            w: vec![0.0; n],
            free: Vec::with_capacity(n),
            is_free: vec![true; n],
            sh: vec![0.0; m],
            dn: vec![0.0; n],
            bnd: vec![f64::NAN; m],
            diag: vec![0.0; n],
            pos: vec![0; n],
            passes: 0,
            tau_last: 0.0,
            tau: 0.0,
            inner_iters: 0,
            debug: false,
            n_active: 0,
        }
    }

    /// `psi(x) - f(x) + sum_i y_i^2 / (2 rho)`, i.e. the penalty part
    /// `sum_i rho/2 dist(g_i + y_i/rho, [l_i, u_i])^2` (the constant is left
    /// out: it does not change the minimizer and only costs digits).
    fn penalty(&self, g: &[f64], y: &[f64], rho: f64) -> f64 {
        let mut v = 0.0;
        for i in 0..self.m {
            let s = g[i] + y[i] / rho;
            let d = s - project(s, self.gl[i], self.gu[i]);
            v += 0.5 * rho * d * d;
        }
        v
    }

    /// `psi` at the trial point `xt` (constraints into `gt`); NaN if the
    /// functions are not finite there.
    fn trial_psi(&mut self, ev: &mut Ev<'_>, y: &[f64], rho: f64) -> f64 {
        let f = ev.f(&self.xt);
        if !f.is_finite() {
            return f64::NAN;
        }
        ev.cons(&self.xt, &mut self.gt);
        if !finite(&self.gt) {
            return f64::NAN;
        }
        f + self.penalty(&self.gt, y, rho)
    }

    /// `g` and `psi` at the current point. False if non-finite.
    fn eval_point(&mut self, ev: &mut Ev<'_>, y: &[f64], rho: f64) -> bool {
        let f = ev.f(&self.x);
        ev.cons(&self.x, &mut self.g);
        if !f.is_finite() || !finite(&self.g) {
            return false;
        }
        self.psi = f + self.penalty(&self.g, y, rho);
        self.psi.is_finite()
    }

    /// `yhat = rho (s - P(s))` with `s = g + y/rho`, `grad f`, the Jacobian
    /// and `grad psi = grad f + J^T yhat` at the current point (with `g`
    /// current). False if non-finite.
    fn eval_grad(&mut self, ev: &mut Ev<'_>, y: &[f64], rho: f64) -> bool {
        for i in 0..self.m {
            let s = self.g[i] + y[i] / rho;
            self.yhat[i] = rho * (s - project(s, self.gl[i], self.gu[i]));
        }
        ev.grad(&self.x, &mut self.gf);
        ev.jac(&self.x, &mut self.jac);
        self.grad.copy_from_slice(&self.gf);
        for k in 0..self.jac.len() {
            self.grad[self.jac_cols[k]] += self.yhat[self.jac_rows[k]] * self.jac[k];
        }
        finite(&self.grad) && finite(&self.jac)
    }

    /// Dense Hessian of the Lagrangian `H_L(x, yhat)` into `h` (needs
    /// `eval_grad` first); the Gauss–Newton terms of the generalized Hessian
    /// are added per step in [`Cache::newton_dir`]. False if non-finite.
    fn eval_hess(&mut self, ev: &mut Ev<'_>) -> bool {
        let n = self.n;
        ev.hess(&self.x, &self.yhat, &mut self.hv);
        self.h.fill(0.0);
        for k in 0..self.hv.len() {
            let (r, c, v) = (self.hess_rows[k], self.hess_cols[k], self.hv[k]);
            self.h[r * n + c] += v;
            if r != c {
                self.h[c * n + r] += v;
            }
        }
        finite(&self.h)
    }

    /// `||x - P(x - grad)||_inf` for the gradient in `grad` (at a multiplier
    /// estimate `yhat`, the projected gradient of the Lagrangian).
    fn proj_grad(&self) -> f64 {
        let mut v: f64 = 0.0;
        for i in 0..self.n {
            let p = project(self.x[i] - self.grad[i], self.xl[i], self.xu[i]);
            v = v.max((self.x[i] - p).abs());
        }
        v
    }

    /// Projected Newton direction into `d` (Bertsekas): variables within
    /// `eps` of a bound with the gradient pointing outward form the active
    /// set and get the diagonally scaled steepest-descent step. On the free
    /// set `F`, `d_F` minimizes the piecewise-quadratic model
    ///
    /// ```text
    ///   q(d) = grad f . d + 1/2 d^T (H_L + tau I) d + sum_i rho/2 dist(s_i + J_i d, [l_i, u_i])^2
    /// ```
    ///
    /// (`s = g + y/rho`; the rows linearized inside the distance) by a few
    /// passes of an active-set iteration on the rows: with the rows `A` the
    /// model puts outside their interval (each at the bound `b_i` it
    /// crosses), `(H_L + rho J_A^T J_A + tau I) d = -(grad f + rho J_A^T
    /// (s_A - b_A))`; then `A` is recomputed from `s + J d`, until it repeats
    /// (at most [`MODEL_PASSES`] passes). Starting from the rows active at
    /// `x`, the first pass is the plain generalized Newton step; the later
    /// ones anticipate the rows the step switches on or off, which otherwise
    /// makes Newton's method zig-zag across the kinks of `psi`. `tau >= 0` is
    /// the first shift of Ipopt's schedule for which the dense Cholesky
    /// factorization succeeds. Returns false if no shift up to 1e40 works
    /// (then `d` is the scaled steepest-descent direction).
    fn newton_dir(&mut self, y: &[f64], rho: f64) -> bool {
        let n = self.n;
        let m = self.m;
        let eps = self.proj_grad().min(1e-3);
        // Rows active at x and the diagonal of the generalized Hessian.
        for i in 0..m {
            let s = self.g[i] + y[i] / rho;
            self.sh[i] = s;
            self.bnd[i] = if s < self.gl[i] || self.gl[i] == self.gu[i] {
                self.gl[i]
            } else if s > self.gu[i] {
                self.gu[i]
            } else {
                f64::NAN
            };
        }
        for i in 0..n {
            self.diag[i] = self.h[i * n + i];
        }
        self.n_active = 0;
        for i in 0..m {
            if !self.bnd[i].is_nan() {
                self.n_active += 1;
                for &(a, ka) in &self.rows[i] {
                    self.diag[a] += rho * self.jac[ka] * self.jac[ka];
                }
            }
        }
        self.free.clear();
        let mut dmax: f64 = 0.0;
        for i in 0..n {
            let at_lo = self.x[i] <= self.xl[i] + eps && self.grad[i] > 0.0;
            let at_hi = self.x[i] >= self.xu[i] - eps && self.grad[i] < 0.0;
            self.is_free[i] = !(at_lo || at_hi);
            let hii = self.diag[i];
            if self.is_free[i] {
                self.pos[i] = self.free.len();
                self.free.push(i);
                dmax = dmax.max(hii.abs());
            } else {
                self.pos[i] = usize::MAX;
                self.d[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
            }
        }
        let k = self.free.len();
        for &i in &self.free {
            self.d[i] = 0.0;
        }
        let mut q_cur = 0.0;
        // Later passes start from the shift that worked in the previous one.
        let mut tau_pass = 0.0;
        self.passes = 0;
        for pass in 0..MODEL_PASSES {
            self.passes = pass + 1;
            let mut tau = tau_pass;
            let mut tries = usize::from(tau > 0.0);
            loop {
                self.chol[..k * k].fill(0.0);
                for (a, &i) in self.free.iter().enumerate() {
                    let src = &self.h[i * n..i * n + n];
                    let dst = &mut self.chol[a * k..a * k + k];
                    for (b, &j) in self.free.iter().enumerate() {
                        dst[b] = src[j];
                    }
                    dst[a] += tau;
                }
                for i in 0..m {
                    if self.bnd[i].is_nan() {
                        continue;
                    }
                    let row = &self.rows[i];
                    for &(a, ka) in row {
                        let pa = self.pos[a];
                        if pa == usize::MAX {
                            continue;
                        }
                        let va = rho * self.jac[ka];
                        for &(b, kb) in row {
                            let pb = self.pos[b];
                            if pb != usize::MAX {
                                self.chol[pa * k + pb] += va * self.jac[kb];
                            }
                        }
                    }
                }
                if cholesky(&mut self.chol, k, dmax + tau) {
                    break;
                }
                tries += 1;
                tau = if tries == 1 {
                    if self.tau_last == 0.0 {
                        1e-4
                    } else {
                        (self.tau_last / 3.0).max(1e-20)
                    }
                } else if self.tau_last == 0.0 && tries == 2 {
                    tau * 100.0
                } else {
                    tau * 8.0
                };
                if tau > 1e40 {
                    for i in 0..n {
                        let hii = self.diag[i];
                        self.d[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
                    }
                    self.tau = f64::INFINITY;
                    return false;
                }
            }
            if tau > 0.0 {
                self.tau_last = tau;
            }
            self.tau = tau;
            tau_pass = tau;
            // Right-hand side -(grad f + rho J_A^T (s_A - b_A)) on F.
            for (a, &i) in self.free.iter().enumerate() {
                self.w[a] = -self.gf[i];
            }
            for i in 0..m {
                if self.bnd[i].is_nan() {
                    continue;
                }
                let c = rho * (self.sh[i] - self.bnd[i]);
                for &(a, ka) in &self.rows[i] {
                    let pa = self.pos[a];
                    if pa != usize::MAX {
                        self.w[pa] -= c * self.jac[ka];
                    }
                }
            }
            chol_solve(&self.chol, k, &mut self.w[..k]);
            if !finite(&self.w[..k]) {
                return false;
            }
            // Damped step of the model from the current d_F towards the
            // minimizer of the current piece: q decreases monotonically, so
            // the passes cannot cycle and the final d has q(d) < q(0).
            let mut t = 1.0;
            let mut took = false;
            for _ in 0..30 {
                for (a, &i) in self.free.iter().enumerate() {
                    self.dn[i] = self.d[i] + t * (self.w[a] - self.d[i]);
                }
                let qn = self.model(rho, tau);
                if qn < q_cur {
                    q_cur = qn;
                    took = true;
                    break;
                }
                t *= 0.5;
            }
            if !took {
                break;
            }
            for &i in &self.free {
                self.d[i] = self.dn[i];
            }
            // The rows the model puts outside their intervals at d.
            let mut changed = false;
            for i in 0..m {
                let mut r = self.sh[i];
                for &(a, ka) in &self.rows[i] {
                    if self.pos[a] != usize::MAX {
                        r += self.jac[ka] * self.d[a];
                    }
                }
                let b = if r < self.gl[i] || self.gl[i] == self.gu[i] {
                    self.gl[i]
                } else if r > self.gu[i] {
                    self.gu[i]
                } else {
                    f64::NAN
                };
                let same = (b.is_nan() && self.bnd[i].is_nan()) || b == self.bnd[i];
                if !same {
                    changed = true;
                    self.bnd[i] = b;
                }
            }
            if t < 1.0 {
                changed = true;
            }
            if !changed {
                break;
            }
        }
        if q_cur >= 0.0 {
            // The model does not decrease along its own Newton steps
            // (nonconvex): scaled steepest descent.
            for i in 0..n {
                let hii = self.diag[i] + self.tau;
                self.d[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
            }
            return false;
        }
        true
    }

    /// The step model of [`Cache::newton_dir`] at `dn` (free part; `sh`,
    /// `h`, `pos` current), minus its value at 0.
    fn model(&self, rho: f64, tau: f64) -> f64 {
        let n = self.n;
        let mut q = 0.0;
        for &i in &self.free {
            let di = self.dn[i];
            if di == 0.0 {
                continue;
            }
            let row = &self.h[i * n..i * n + n];
            let mut hd = tau * di;
            for &j in &self.free {
                hd += row[j] * self.dn[j];
            }
            q += self.gf[i] * di + 0.5 * di * hd;
        }
        for i in 0..self.m {
            let s0 = self.sh[i];
            let mut r = s0;
            for &(a, ka) in &self.rows[i] {
                if self.pos[a] != usize::MAX {
                    r += self.jac[ka] * self.dn[a];
                }
            }
            let d1 = r - project(r, self.gl[i], self.gu[i]);
            let d0 = s0 - project(s0, self.gl[i], self.gu[i]);
            q += 0.5 * rho * (d1 * d1 - d0 * d0);
        }
        q
    }

    /// Minimize `psi` over the bounds from the current point, to projected
    /// gradient `omega`. On return `g`, `grad`, `yhat` are those of `x`.
    fn inner(
        &mut self,
        ev: &mut Ev<'_>,
        y: &[f64],
        rho: f64,
        omega: f64,
        max_iter: usize,
        deadline: &dyn Fn() -> bool,
    ) -> (Inner, String) {
        if !self.eval_point(ev, y, rho) {
            return (
                Inner::EvalError,
                "non-finite function values at the current point".into(),
            );
        }
        if !self.eval_grad(ev, y, rho) {
            return (
                Inner::EvalError,
                "non-finite derivatives at the current point".into(),
            );
        }
        let n = self.n;
        for _ in 0..max_iter {
            let pg = self.proj_grad();
            if pg <= omega {
                return (Inner::Converged, String::new());
            }
            if deadline() {
                return (Inner::TimeLimit, String::new());
            }
            if !self.eval_hess(ev) {
                return (
                    Inner::EvalError,
                    "non-finite Hessian at an accepted point".into(),
                );
            }
            let mut newton = self.newton_dir(y, rho);
            // Projected Armijo search along the arc x(a) = P(x + a d): the
            // decrease must be at least 1e-4 of the linear prediction
            // grad . (x(a) - x) (negative for the projected Newton
            // direction, see `newton_dir`). Non-finite trial values cut the
            // step by 4, insufficient decrease by 2.
            let noise = 10.0 * f64::EPSILON * self.psi.abs().max(1.0);
            let xnorm = inf_norm(&self.x);
            let mut alpha = 1.0;
            let mut accepted = false;
            let mut saw_nonfinite = false;
            for _ in 0..100 {
                let mut lin = 0.0;
                let mut moved: f64 = 0.0;
                for i in 0..n {
                    let t = project(self.x[i] + alpha * self.d[i], self.xl[i], self.xu[i]);
                    self.xt[i] = t;
                    lin += self.grad[i] * (t - self.x[i]);
                    moved = moved.max((t - self.x[i]).abs());
                }
                if moved <= 1e-16 * (1.0 + xnorm) {
                    break;
                }
                if lin >= 0.0 {
                    if newton {
                        // Projection destroyed descent: fall back on the
                        // scaled steepest-descent direction (descent under
                        // projection component by component).
                        for i in 0..n {
                            let hii = self.diag[i] + self.tau.min(1e300);
                            self.d[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
                        }
                        newton = false;
                        alpha = 1.0;
                        continue;
                    }
                    break;
                }
                let pt = self.trial_psi(ev, y, rho);
                if !pt.is_finite() {
                    saw_nonfinite = true;
                    alpha *= 0.25;
                    continue;
                }
                if pt <= self.psi + 1e-4 * lin || (-lin <= noise && pt <= self.psi + noise) {
                    std::mem::swap(&mut self.x, &mut self.xt);
                    std::mem::swap(&mut self.g, &mut self.gt);
                    self.psi = pt;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                if saw_nonfinite {
                    return (
                        Inner::EvalError,
                        "every trial step had non-finite function values".into(),
                    );
                }
                return (Inner::Stalled, "no step gives sufficient decrease".into());
            }
            self.inner_iters += 1;
            if self.debug {
                println!(
                    "    inner {:5}  psi {:+.10e}  pg {:.2e}  free {}/{}  rows {} -> {} ({} passes)  tau {:.1e}  alpha {:.2e}{}",
                    self.inner_iters,
                    self.psi,
                    pg,
                    self.free.len(),
                    self.n,
                    self.n_active,
                    (0..self.m)
                        .filter(|&i| {
                            let s = self.g[i] + y[i] / rho;
                            self.gl[i] == self.gu[i] || s < self.gl[i] || s > self.gu[i]
                        })
                        .count(),
                    self.passes,
                    self.tau,
                    alpha,
                    if newton { "" } else { "  (gradient)" }
                );
            }
            if !self.eval_grad(ev, y, rho) {
                return (
                    Inner::EvalError,
                    "non-finite derivatives at an accepted point".into(),
                );
            }
        }
        if self.proj_grad() <= omega {
            (Inner::Converged, String::new())
        } else {
            (Inner::IterLimit, String::new())
        }
    }

    /// `V = ||g - P(g + y/rho)||_inf` at the current `g`.
    fn v_measure(&self, y: &[f64], rho: f64) -> f64 {
        let mut v: f64 = 0.0;
        for i in 0..self.m {
            let s = self.g[i] + y[i] / rho;
            v = v.max((self.g[i] - project(s, self.gl[i], self.gu[i])).abs());
        }
        v
    }

    /// Stationarity of the infeasibility `1/2 ||g - P(g)||^2` over the bounds,
    /// relative: `||x - P(x - J^T r)|| / (||r|| max(1, ||J||_max))`.
    fn infeasibility_stationarity(&mut self) -> f64 {
        let n = self.n;
        // Reuse w as J^T r.
        self.w[..n].fill(0.0);
        let mut rmax: f64 = 0.0;
        for k in 0..self.jac.len() {
            let i = self.jac_rows[k];
            let r = self.g[i] - project(self.g[i], self.gl[i], self.gu[i]);
            self.w[self.jac_cols[k]] += r * self.jac[k];
        }
        for i in 0..self.m {
            rmax = rmax.max((self.g[i] - project(self.g[i], self.gl[i], self.gu[i])).abs());
        }
        let mut s: f64 = 0.0;
        for i in 0..n {
            let p = project(self.x[i] - self.w[i], self.xl[i], self.xu[i]);
            s = s.max((self.x[i] - p).abs());
        }
        let jmax = inf_norm(&self.jac).max(1.0);
        if rmax > 0.0 {
            s / (rmax * jmax)
        } else {
            f64::INFINITY
        }
    }

    /// Ipopt-style scaling of the stationarity test (as in the SQP backend):
    /// `s_d = max(100, (||y||_1 + ||z||_1) / (m + n)) / 100`, with `z` the
    /// bound multipliers implied by `grad` at the current point.
    fn s_d(&self, y: &[f64]) -> f64 {
        let mut l1: f64 = y.iter().map(|a| a.abs()).sum();
        for i in 0..self.n {
            let at_lo = self.x[i] <= self.xl[i] && self.grad[i] > 0.0;
            let at_hi = self.x[i] >= self.xu[i] && self.grad[i] < 0.0;
            if at_lo || at_hi {
                l1 += self.grad[i].abs();
            }
        }
        (l1 / ((self.m + self.n).max(1) as f64)).max(100.0) / 100.0
    }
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

impl Solver for Alm {
    fn name(&self) -> &'static str {
        "alm"
    }

    fn check_settings(&self, settings: &Settings) -> Result<(), SolverError> {
        settings.validate()?;
        Params::from_settings(settings).map(|_| ())
    }

    fn solve(
        &self,
        nlp: &dyn Nlp,
        settings: &Settings,
        warm: Option<&WarmStart>,
    ) -> Result<Outcome, SolverError> {
        settings.validate()?;
        validate_problem(nlp)?;
        let params = Params::from_settings(settings)?;
        let start = Instant::now();
        let deadline = || start.elapsed().as_secs_f64() > settings.time_limit_s;
        let mut ev = Ev {
            nlp,
            stats: EvalStats::default(),
        };
        let mut c = Cache::new(nlp);
        c.debug = settings.print_level >= 2;
        let (n, m) = (c.n, c.m);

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
        let (feas_tol, opt_tol) = (settings.feasibility_tol, settings.optimality_tol);
        let mut rho = params.rho_init;
        // Inner tolerance: 0.1, falling; at once the final one without rows
        // or with a warm start.
        let warm_started = settings.warm_start && warm.is_some();
        let mut omega = if m == 0 || warm_started {
            opt_tol
        } else {
            opt_tol.max(1e-1)
        };
        let mut v_prev = f64::INFINITY;
        let mut history = Vec::new();
        let mut status = Status::IterationLimit;
        let mut message = String::new();
        let mut iterations = 0;
        let mut stalls = 0;
        let mut lambda = y.clone();
        // Whether the last outer iterate met the tolerances themselves.
        let mut met_tol = false;

        // Record 0: the (projected) starting point.
        let f0 = ev.f(&c.x);
        ev.cons(&c.x, &mut c.g);
        if !f0.is_finite() || !finite(&c.g) {
            status = Status::EvaluationError;
            message = "non-finite function values at the starting point".into();
        } else {
            history.push(IterRecord {
                iter: 0,
                objective: f0,
                primal_infeasibility: max_violation(nlp, &c.x, &c.g),
                dual_infeasibility: f64::NAN,
                step_length: 0.0,
                penalty: rho,
                elapsed_s: start.elapsed().as_secs_f64(),
            });
        }
        let mut x_prev = c.x.clone();

        if status != Status::EvaluationError {
            for k in 1..=settings.max_iterations {
                iterations = k;
                // The inner tolerance is scaled like the outer stationarity
                // test (s_d of the current multipliers).
                let sd_y = (y.iter().map(|a| a.abs()).sum::<f64>() / ((m + n).max(1) as f64))
                    .max(100.0)
                    / 100.0;
                let (inner, why) = c.inner(
                    &mut ev,
                    &y,
                    rho,
                    omega * sd_y,
                    params.inner_max_iter,
                    &deadline,
                );
                match inner {
                    Inner::EvalError => {
                        status = Status::EvaluationError;
                        message = why;
                        break;
                    }
                    Inner::TimeLimit => {
                        status = Status::TimeLimit;
                        break;
                    }
                    Inner::Stalled => stalls += 1,
                    Inner::Converged | Inner::IterLimit => stalls = 0,
                }
                // Outer update. `c.g`, `c.yhat`, `c.grad` belong to `c.x`.
                let v = c.v_measure(&y, rho);
                for i in 0..m {
                    y[i] = c.yhat[i].clamp(-1e12, 1e12);
                }
                lambda.copy_from_slice(&y);
                let f = ev.f(&c.x);
                let viol = max_violation(nlp, &c.x, &c.g);
                let pg = c.proj_grad();
                let step =
                    c.x.iter()
                        .zip(&x_prev)
                        .fold(0.0f64, |a, (p, q)| a.max((p - q).abs()));
                x_prev.copy_from_slice(&c.x);
                history.push(IterRecord {
                    iter: k,
                    objective: f,
                    primal_infeasibility: viol,
                    dual_infeasibility: pg,
                    step_length: step,
                    penalty: rho,
                    elapsed_s: start.elapsed().as_secs_f64(),
                });
                if settings.print_level > 0 {
                    println!(
                        "alm {k:4}  f {f:+.8e}  viol {viol:.2e}  V {v:.2e}  pg {pg:.2e}  rho {rho:.1e}  omega {omega:.1e}  inner {:?} ({} total)",
                        inner, c.inner_iters
                    );
                }
                let s_d = c.s_d(&y);
                let stationary = pg <= opt_tol * s_d;
                met_tol = viol <= feas_tol && v <= feas_tol && stationary;
                if viol <= FEAS_TARGET * feas_tol && v <= FEAS_TARGET * feas_tol && stationary {
                    status = Status::Converged;
                    break;
                }
                if v > feas_tol && rho >= 1e8 && v > 0.9 * v_prev && !met_tol {
                    let s = c.infeasibility_stationarity();
                    if s <= 1e-3 {
                        status = Status::LocallyInfeasible;
                        message = format!(
                            "constraint violation {viol:.3e} stopped decreasing at rho = {rho:.1e}; the point is stationary for the infeasibility (relative {s:.1e})"
                        );
                        break;
                    }
                    if rho >= params.rho_max {
                        status = Status::Stalled;
                        message = format!(
                            "penalty at its cap {:.1e}, violation {viol:.3e} not decreasing",
                            params.rho_max
                        );
                        break;
                    }
                }
                if stalls >= 3 {
                    status = Status::Stalled;
                    message = why;
                    break;
                }
                if v > FEAS_TARGET * feas_tol && v > params.decrease_factor * v_prev {
                    rho = (rho * params.rho_factor).min(params.rho_max);
                }
                v_prev = v;
                // Once the subproblem solution is feasible to the target,
                // solve the next one to the final accuracy.
                omega = if v <= FEAS_TARGET * feas_tol {
                    opt_tol
                } else {
                    (omega * 0.1).max(opt_tol)
                };
                if deadline() {
                    status = Status::TimeLimit;
                    break;
                }
            }
        }

        if met_tol && matches!(status, Status::IterationLimit | Status::Stalled) {
            // The stricter internal target was not reached, the requested
            // tolerances were.
            status = Status::Converged;
        }

        // Final quantities on the original problem at the final point.
        let x = c.x.clone();
        let objective = ev.f(&x);
        ev.cons(&x, &mut c.g);
        let max_viol = if objective.is_finite() && finite(&c.g) {
            max_violation(nlp, &x, &c.g)
        } else {
            f64::INFINITY
        };
        // grad f + J^T lambda, and z from the active bounds.
        let mut r = vec![0.0; n];
        ev.grad(&x, &mut r);
        ev.jac(&x, &mut c.jac);
        for k in 0..c.jac.len() {
            r[c.jac_cols[k]] += lambda[c.jac_rows[k]] * c.jac[k];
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
        let total = start.elapsed().as_secs_f64();
        ev.stats.total_time_s = total;
        ev.stats.linalg_time_s = (total - ev.stats.eval_time_s).max(0.0);
        let summary = format!(
            "{} outer / {} inner iterations, rho = {rho:.1e}",
            iterations, c.inner_iters
        );
        let message = if message.is_empty() {
            summary
        } else {
            format!("{message}; {summary}")
        };
        Ok(Outcome {
            solver: "alm".into(),
            status,
            x,
            lambda,
            z,
            objective,
            max_violation: max_viol,
            kkt_residual: kkt,
            iterations,
            history,
            stats: ev.stats,
            message,
        })
    }
}
