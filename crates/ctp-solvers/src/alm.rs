//! Augmented-Lagrangian backend (`alm`): a LANCELOT / ALGENCAN / OpEn style
//! outer loop over a bound-constrained projected trust-region Newton inner
//! solver written for it.
//!
//! # Outer loop
//!
//! Every row `l_i <= g_i(x) <= u_i` (equalities have `l_i = u_i`, one-sided
//! rows an infinite bound) gets a bounded slack `l_i <= s_i <= u_i`
//! (LANCELOT's form; equality slacks are fixed) and the subproblem is
//!
//! ```text
//!   min_{x, s}  phi = f(x) + sum_i [ y_i c_i + rho/2 c_i^2 ],   c = g(x) - s,
//!   s.t.        x_l <= x <= x_u,   l <= s <= u.
//! ```
//!
//! Minimizing `phi` over `s` alone gives `s = P_[l,u](g + y/rho)` and the
//! shifted-penalty (Powell–Hestenes–Rockafellar, `max(0, ...)`) function; the
//! slacks are set to that value at the start of every subproblem and after
//! every accepted inner step (which only lowers `phi`). They are kept as
//! variables of the step computation because the PHR function is only once
//! differentiable: on the trajectory NLPs Newton steps kept flipping rows
//! across its kinks; with slacks, a row whose slack the step would push
//! through a bound is pinned there and the step recomputed (see below). The gradient is `grad f + J^T yhat`
//! (and `-yhat` for `s`) with the first-order multiplier estimate
//! `yhat = y + rho (g - s)` (sign convention of [`Outcome`]: Lagrangian
//! `f + lambda^T g`, so a row active at its upper bound has `lambda >= 0` and
//! one at its lower bound `lambda <= 0`).
//!
//! After each subproblem: `y <- yhat` (safeguarded to `|y| <= 1e12`), the
//! infeasibility-complementarity measure `V = ||g - P(g + y_old/rho)||_inf`
//! (ALGENCAN's) is compared with the previous one and, if it did not drop by
//! the factor 0.25, `rho <- 10 rho` (up to 1e12). The inner tolerance starts at
//! 0.1 and falls by 10 per outer iteration down to `optimality_tol` (at once
//! when there are no rows, with a warm start, or as soon as a subproblem
//! solution meets the feasibility target). The initial penalty is `rho = 10`.
//!
//! Converged requires all of: the true `max_violation <= 0.1 feasibility_tol`,
//! `V <= 0.1 feasibility_tol` (which also enforces complementarity; see
//! [`FEAS_TARGET`] for the factor 0.1 and its fallback) and the
//! projected gradient of the Lagrangian `<= optimality_tol * s_d` with
//! Ipopt's style of scaling `s_d = max(1, ||y||_inf / 100)`.
//!
//! `LocallyInfeasible` is reported when `V > feasibility_tol`, `rho >= 1e8`,
//! `V` stagnates (`V > 0.9 V_prev`) and the point is stationary for the
//! infeasibility itself: `||x - P_box(x - J^T r)||_inf <= 1e-3 ||r||_inf *
//! max(1, ||J||_max)` with `r = g - P_[l,u](g)`. When `rho` reaches its cap
//! without that, the status is `Stalled`.
//!
//! # Inner solver: projected trust-region Newton with the exact Hessian
//!
//! The choice: the problems of this project are small and dense enough
//! (`n <= ~300`) that forming the dense exact Hessian and eigen-decomposing
//! it is cheap, and it gives the fast local convergence that an L-BFGS-B
//! model lacks at large `rho` (where the augmented Lagrangian is badly
//! conditioned by construction). The slacks are eliminated from the Newton
//! system: a row whose slack is free drops out (its slack absorbs it), a row
//! whose slack is fixed or eps-active at a bound contributes
//! `yhat_i grad g_i` to the reduced gradient and `rho grad g_i grad g_i^T` to
//! the reduced Hessian `H_L(x, yhat) + rho sum grad g grad g^T`. A trust
//! region rather than a line search because the trajectory NLPs are
//! nonconvex: a line search on a shifted Newton step crawled along
//! negative-curvature directions there; the trust-region step uses them.
//! Each iteration:
//!
//! 1. `eps = min(1e-3, projected gradient in (x, s))`; the eps-active sets
//!    hold the variables and slacks within `eps` of a bound whose gradient
//!    pushes outward (Bertsekas' projected Newton); active variables get the
//!    scaled steepest-descent step `-grad_i / max(H_ii, 1e-8)` (shortened to
//!    the radius), active slacks `yhat_i / rho`.
//! 2. On the free set `F` the step minimizes the quadratic model with the
//!    unshifted `H_FF` in the ball `||d_F||_2 <= delta`, solved exactly in the
//!    eigenbasis of `H_FF` (Moré–Sorensen characterization, bisection on the
//!    multiplier, hard case included).
//! 3. Free slacks take the model's minimizer `grad g_i . dx + yhat_i / rho`.
//!    A free slack that this would carry out of its bounds is pinned at the
//!    bound (its row joins the reduced system with `yhat` taken there) and
//!    the step is recomputed, up to 3 times (a cheap stand-in for TRON's
//!    search along the projected path).
//!    the step is projected on the bounds, `(x+, s+) = P(x + dx, s + ds)`, and
//!    accepted when `phi` decreases by at least 1% of the decrease of the full
//!    quadratic model in `(x, s)` at the projected step; otherwise `delta` shrinks to a quarter of the step and the step is
//!    recomputed from the same decomposition. `delta` doubles after a good
//!    step on the boundary (ratio > 0.75) and shrinks after a poor one
//!    (< 0.25); it starts at `max(1, ||x0||_2)` and is kept across outer
//!    iterations. A non-finite trial value counts as a rejected step, so the
//!    radius shrinks out of regions where the functions are NaN.
//!
//! Stops when the projected gradient is below the inner tolerance. All
//! buffers (dense Hessian, trial points, Jacobian values, eigenbasis
//! vectors, ...) live in one cache allocated once per solve and reused by
//! every inner iteration; only nalgebra's symmetric eigen-decomposition
//! allocates its own workspace per inner iteration.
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
//! their derivatives are non-finite at an accepted point, or 100 successive
//! trial steps (each a quarter of the previous one) are all rejected and at
//! least one of them had non-finite values.
//!
//! Options (`Settings::options`): `rho_init` (10), `rho_max` (1e12),
//! `rho_factor` (10), `decrease_factor` (0.25), `inner_max_iter` (500).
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
        for (k, v) in &s.options {
            let num = || {
                v.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite() && *x > 0.0)
                    .ok_or_else(|| SolverError::InvalidSetting {
                        name: "options",
                        reason: format!("alm option `{k}` needs a positive number, got `{v}`"),
                    })
            };
            match k.as_str() {
                "rho_init" => p.rho_init = num()?,
                "rho_max" => p.rho_max = num()?,
                "rho_factor" => p.rho_factor = num()?.max(1.0 + 1e-9),
                "decrease_factor" => p.decrease_factor = num()?.min(1.0),
                "inner_max_iter" => p.inner_max_iter = num()? as usize,
                _ => {
                    return Err(SolverError::InvalidSetting {
                        name: "options",
                        reason: format!(
                            "unknown alm option `{k}` (known: rho_init, rho_max, rho_factor, decrease_factor, inner_max_iter)"
                        ),
                    })
                }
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
    /// Current point and its data.
    x: Vec<f64>,
    g: Vec<f64>,
    phi: f64,
    gf: Vec<f64>,
    grad: Vec<f64>,
    jac: Vec<f64>,
    yhat: Vec<f64>,
    /// Slacks `l <= s <= u` of the rows (`c = g - s`), trial slacks, the
    /// slack step, which slacks are free.
    sl: Vec<f64>,
    slt: Vec<f64>,
    ds: Vec<f64>,
    s_free: Vec<bool>,
    /// Slack pinned at a bound for the current step (NaN: not pinned).
    pin: Vec<f64>,
    /// Trial point.
    xt: Vec<f64>,
    gt_cons: Vec<f64>,
    /// Sparse Hessian values, the dense Hessian of the Lagrangian at `yhat`
    /// and the dense reduced Hessian (row-major), the reduced gradient.
    hv: Vec<f64>,
    hl: Vec<f64>,
    h: Vec<f64>,
    gred: Vec<f64>,
    /// Eigen-decomposition of the free block, the gradient in its basis,
    /// the step in its basis; scratch vector; the step and its eps-active
    /// part.
    eigval: Vec<f64>,
    eigvec: nalgebra::DMatrix<f64>,
    gt: Vec<f64>,
    coef: Vec<f64>,
    rhs: Vec<f64>,
    d: Vec<f64>,
    d_act: Vec<f64>,
    free: Vec<usize>,
    is_free: Vec<bool>,
    inner_iters: usize,
    /// Trust-region radius (kept across outer iterations).
    delta: f64,
    /// Print one line per inner iteration (print level 2).
    debug: bool,
}

fn project(v: f64, lo: f64, hi: f64) -> f64 {
    // Bounds are validated (lo <= hi, not NaN); NaN `v` stays NaN.
    v.max(lo).min(hi)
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
            phi: f64::NAN,
            gf: vec![0.0; n],
            grad: vec![0.0; n],
            jac: vec![0.0; js.nnz()],
            yhat: vec![0.0; m],
            sl: vec![0.0; m],
            slt: vec![0.0; m],
            ds: vec![0.0; m],
            s_free: vec![true; m],
            pin: vec![f64::NAN; m],
            gt_cons: vec![0.0; m],
            hv: vec![0.0; hs.nnz()],
            hl: vec![0.0; n * n],
            h: vec![0.0; n * n],
            gred: vec![0.0; n],
            eigval: Vec::with_capacity(n),
            eigvec: nalgebra::DMatrix::zeros(0, 0),
            gt: Vec::with_capacity(n),
            coef: Vec::with_capacity(n),
            rhs: vec![0.0; n],
            d: vec![0.0; n],
            d_act: vec![0.0; n],
            free: Vec::with_capacity(n),
            is_free: vec![true; n],
            inner_iters: 0,
            delta: 1.0,
            debug: false,
        }
    }

    /// Value of the augmented Lagrangian at `x` given `g = g(x)` and `f`.
    fn phi_value(&self, f: f64, g: &[f64], sl: &[f64], y: &[f64], rho: f64) -> f64 {
        let mut v = f;
        for i in 0..self.m {
            let c = g[i] - sl[i];
            v += y[i] * c + 0.5 * rho * c * c;
        }
        v
    }

    /// Evaluate `phi` at the trial point `xt` (into `gt`).
    fn trial_phi(&mut self, ev: &mut Ev<'_>, y: &[f64], rho: f64) -> f64 {
        let f = ev.f(&self.xt);
        if !f.is_finite() {
            return f64::NAN;
        }
        ev.cons(&self.xt, &mut self.gt_cons);
        if !finite(&self.gt_cons) {
            return f64::NAN;
        }
        self.phi_value(f, &self.gt_cons, &self.slt, y, rho)
    }

    /// `g` at the current point, the slacks reset to their optimal values
    /// `P(g + y/rho)`, and `phi`. False if non-finite.
    fn eval_point(&mut self, ev: &mut Ev<'_>, y: &[f64], rho: f64) -> bool {
        let f = ev.f(&self.x);
        ev.cons(&self.x, &mut self.g);
        if !f.is_finite() || !finite(&self.g) {
            return false;
        }
        for i in 0..self.m {
            self.sl[i] = project(self.g[i] + y[i] / rho, self.gl[i], self.gu[i]);
        }
        self.phi = self.phi_value(f, &self.g, &self.sl, y, rho);
        self.phi.is_finite()
    }

    /// `yhat`, `grad f`, Jacobian and `grad phi = grad f + J^T yhat` at the
    /// current point (with `g` already current). False if non-finite.
    fn eval_grad(&mut self, ev: &mut Ev<'_>, y: &[f64], rho: f64) -> bool {
        for i in 0..self.m {
            self.yhat[i] = y[i] + rho * (self.g[i] - self.sl[i]);
        }
        ev.grad(&self.x, &mut self.gf);
        ev.jac(&self.x, &mut self.jac);
        self.grad.copy_from_slice(&self.gf);
        for k in 0..self.jac.len() {
            self.grad[self.jac_cols[k]] += self.yhat[self.jac_rows[k]] * self.jac[k];
        }
        finite(&self.grad) && finite(&self.jac)
    }

    /// Dense Hessian of the Lagrangian at `yhat` (needs `eval_grad` first).
    /// False if non-finite.
    fn eval_hess(&mut self, ev: &mut Ev<'_>) -> bool {
        let n = self.n;
        ev.hess(&self.x, &self.yhat, &mut self.hv);
        self.hl.fill(0.0);
        for k in 0..self.hv.len() {
            let (r, c, v) = (self.hess_rows[k], self.hess_cols[k], self.hv[k]);
            self.hl[r * n + c] += v;
            if r != c {
                self.hl[c * n + r] += v;
            }
        }
        finite(&self.hl)
    }

    /// `||x - P(x - grad)||_inf` for the gradient in `grad`.
    fn proj_grad(&self) -> f64 {
        let mut v: f64 = 0.0;
        for i in 0..self.n {
            let p = project(self.x[i] - self.grad[i], self.xl[i], self.xu[i]);
            v = v.max((self.x[i] - p).abs());
        }
        v
    }

    /// Projected gradient of `phi` in `(x, s)`: `proj_grad` and
    /// `||s - P(s + yhat)||_inf`.
    fn proj_grad_inner(&self) -> f64 {
        let mut v = self.proj_grad();
        for i in 0..self.m {
            let p = project(self.sl[i] + self.yhat[i], self.gl[i], self.gu[i]);
            v = v.max((self.sl[i] - p).abs());
        }
        v
    }

    /// Identify the eps-active set, set the scaled steepest-descent part of
    /// `d` on it, and eigen-decompose the free block `H_FF` (needs `grad` and
    /// `h`). False if the decomposition is not finite.
    fn prepare(&mut self, rho: f64) -> bool {
        let n = self.n;
        let eps = self.proj_grad_inner().min(1e-3);
        // Slacks: fixed for equalities, eps-active when at a bound with the
        // gradient -yhat pushing outward. Rows with a free slack drop out of
        // the reduced system (their slack absorbs them); the others add
        // rho grad g grad g^T to the Hessian and yhat grad g to the gradient.
        self.h.copy_from_slice(&self.hl);
        self.gred.copy_from_slice(&self.gf);
        for i in 0..self.m {
            let fixed = self.gl[i] == self.gu[i];
            let at_lo = self.sl[i] <= self.gl[i] + eps && self.yhat[i] < 0.0;
            let at_hi = self.sl[i] >= self.gu[i] - eps && self.yhat[i] > 0.0;
            let pinned = !self.pin[i].is_nan();
            self.s_free[i] = !(fixed || at_lo || at_hi || pinned);
            if self.s_free[i] {
                continue;
            }
            // A pinned slack moves to its bound: its multiplier estimate is
            // taken there.
            let yi = if pinned {
                self.yhat[i] - rho * (self.pin[i] - self.sl[i])
            } else {
                self.yhat[i]
            };
            let row = &self.rows[i];
            for &(a, ka) in row {
                self.gred[a] += yi * self.jac[ka];
                let va = rho * self.jac[ka];
                for &(b, kb) in row {
                    self.h[a * n + b] += va * self.jac[kb];
                }
            }
        }
        self.free.clear();
        for i in 0..n {
            let at_lo = self.x[i] <= self.xl[i] + eps && self.grad[i] > 0.0;
            let at_hi = self.x[i] >= self.xu[i] - eps && self.grad[i] < 0.0;
            self.is_free[i] = !(at_lo || at_hi);
            if self.is_free[i] {
                self.free.push(i);
            } else {
                let hii = self.h[i * n + i];
                self.d_act[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
            }
        }
        let k = self.free.len();
        self.gt.clear();
        if k == 0 {
            self.eigval.clear();
            return true;
        }
        let (free, h) = (&self.free, &self.h);
        let mat = nalgebra::DMatrix::from_fn(k, k, |a, b| h[free[a] * n + free[b]]);
        let eig = nalgebra::SymmetricEigen::new(mat);
        self.eigval.clear();
        self.eigval.extend(eig.eigenvalues.iter().copied());
        self.eigvec = eig.eigenvectors;
        for j in 0..k {
            let mut t = 0.0;
            for (a, &i) in self.free.iter().enumerate() {
                t += self.eigvec[(a, j)] * self.gred[i];
            }
            self.gt.push(t);
        }
        finite(&self.eigval) && self.eigvec.iter().all(|v| v.is_finite()) && finite(&self.h)
    }

    /// The trust-region step of radius `delta` into `d` (after `prepare`):
    /// on the free block the exact minimizer of the quadratic model in the
    /// ball (Moré–Sorensen characterization, solved in the eigenbasis, hard
    /// case included); on the eps-active set the scaled steepest-descent
    /// part, shortened to `delta`. Returns the length of the free part.
    fn tr_step(&mut self, delta: f64) -> f64 {
        let k = self.free.len();
        for i in 0..self.n {
            self.d[i] = 0.0;
        }
        let mut act: f64 = 0.0;
        for i in 0..self.n {
            if !self.is_free[i] {
                act += self.d_act[i] * self.d_act[i];
            }
        }
        let act = act.sqrt();
        let scale = if act > delta { delta / act } else { 1.0 };
        for i in 0..self.n {
            if !self.is_free[i] {
                self.d[i] = scale * self.d_act[i];
            }
        }
        if k == 0 {
            return 0.0;
        }
        let lam_min = self.eigval.iter().fold(f64::INFINITY, |m, &v| m.min(v));
        let lam_scale = self.eigval.iter().fold(1.0f64, |m, &v| m.max(v.abs()));
        let gnorm = self.gt.iter().map(|v| v * v).sum::<f64>().sqrt();
        let norm_at = |lam: f64, eigval: &[f64], gt: &[f64]| -> f64 {
            let mut s = 0.0;
            for j in 0..eigval.len() {
                let den = eigval[j] + lam;
                s += (gt[j] / den).powi(2);
            }
            s.sqrt()
        };
        // coef[j]: component of the step along eigenvector j.
        self.coef.clear();
        self.coef.resize(k, 0.0);
        let tiny = 1e-12 * lam_scale;
        if lam_min > tiny && norm_at(0.0, &self.eigval, &self.gt) <= delta {
            for j in 0..k {
                self.coef[j] = -self.gt[j] / self.eigval[j];
            }
        } else {
            let lo = (-lam_min).max(0.0);
            // Hard case: the gradient has (almost) no component along the
            // eigenvectors of the smallest eigenvalue and even the step at
            // lambda = -lam_min is inside the ball.
            let mut rest = 0.0;
            let mut hard = lam_min <= tiny;
            for j in 0..k {
                if self.eigval[j] - lam_min <= tiny {
                    if self.gt[j].abs() > 1e-10 * gnorm.max(f64::MIN_POSITIVE) {
                        hard = false;
                    }
                } else {
                    rest += (self.gt[j] / (self.eigval[j] + lo)).powi(2);
                }
            }
            if hard && rest.sqrt() <= delta {
                let mut first = None;
                for j in 0..k {
                    if self.eigval[j] - lam_min <= tiny {
                        first.get_or_insert(j);
                    } else {
                        self.coef[j] = -self.gt[j] / (self.eigval[j] + lo);
                    }
                }
                if let Some(j) = first {
                    let t = (delta * delta - rest).max(0.0).sqrt();
                    self.coef[j] = if self.gt[j] > 0.0 { -t } else { t };
                }
            } else {
                // Bisection for ||p(lambda)|| = delta on (lo, hi].
                let mut a = lo;
                let mut b = lo + gnorm / delta + tiny.max(f64::MIN_POSITIVE);
                for _ in 0..200 {
                    let mid = 0.5 * (a + b);
                    if mid <= a || mid >= b {
                        break;
                    }
                    if norm_at(mid, &self.eigval, &self.gt) > delta {
                        a = mid;
                    } else {
                        b = mid;
                    }
                    if b - a <= 1e-12 * b {
                        break;
                    }
                }
                for j in 0..k {
                    self.coef[j] = -self.gt[j] / (self.eigval[j] + b);
                }
            }
        }
        let mut len = 0.0;
        for (a, &i) in self.free.iter().enumerate() {
            let mut t = 0.0;
            for j in 0..k {
                t += self.eigvec[(a, j)] * self.coef[j];
            }
            self.d[i] = t;
            len += t * t;
        }
        len.sqrt()
    }

    /// Minimize `phi` over the bounds from the current point, to projected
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
        for _ in 0..max_iter {
            if self.proj_grad_inner() <= omega {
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
            // Trust-region Newton: the step minimizes the quadratic model
            // (exact generalized Hessian) in a ball of radius `delta` on the
            // free variables, is projected on the bounds, and is accepted
            // when phi decreases by at least 1% of the model's prediction.
            let mut accepted = false;
            let mut saw_nonfinite = false;
            let mut ratio = 0.0;
            let mut step_len = 0.0;
            for _ in 0..100 {
                // Up to 4 passes: a free slack whose model step leaves its
                // bounds is pinned at that bound and the step recomputed
                // (a cheap stand-in for the subspace search of TRON).
                self.pin.fill(f64::NAN);
                let mut moved: f64 = 0.0;
                for pass in 0..4 {
                    if !self.prepare(rho) {
                        return (
                            Inner::EvalError,
                            "non-finite eigen-decomposition of the Hessian".into(),
                        );
                    }
                    step_len = self.tr_step(self.delta);
                    moved = 0.0;
                    for i in 0..self.n {
                        let t = project(self.x[i] + self.d[i], self.xl[i], self.xu[i]);
                        self.xt[i] = t;
                        // `rhs` holds the projected step dx = x+ - x.
                        self.rhs[i] = t - self.x[i];
                        moved = moved.max(self.rhs[i].abs());
                    }
                    // `ds` first holds J dx.
                    self.ds.fill(0.0);
                    for k in 0..self.jac.len() {
                        self.ds[self.jac_rows[k]] += self.jac[k] * self.rhs[self.jac_cols[k]];
                    }
                    if pass == 3 {
                        break;
                    }
                    let mut new_pins = 0;
                    for i in 0..self.m {
                        if self.s_free[i] {
                            let t = self.sl[i] + self.ds[i] + self.yhat[i] / rho;
                            if t < self.gl[i] {
                                self.pin[i] = self.gl[i];
                                new_pins += 1;
                            } else if t > self.gu[i] {
                                self.pin[i] = self.gu[i];
                                new_pins += 1;
                            }
                        }
                    }
                    if new_pins == 0 {
                        break;
                    }
                }
                let xnorm = inf_norm(&self.x);
                // Slack step: pinned slacks go to their bound, free ones to
                // the minimizer of the model (linearized optimal slack), the
                // others take the scaled steepest descent yhat/rho; all
                // projected on the row bounds.
                let mut lin = 0.0;
                let mut quad = 0.0;
                for i in 0..self.m {
                    let q = self.ds[i];
                    let step = if !self.pin[i].is_nan() {
                        self.pin[i] - self.sl[i]
                    } else if self.s_free[i] {
                        q + self.yhat[i] / rho
                    } else {
                        self.yhat[i] / rho
                    };
                    let t = project(self.sl[i] + step, self.gl[i], self.gu[i]);
                    self.slt[i] = t;
                    let dsi = t - self.sl[i];
                    moved = moved.max(dsi.abs());
                    lin -= self.yhat[i] * dsi;
                    quad += rho * (q - dsi) * (q - dsi);
                    self.ds[i] = dsi;
                }
                if moved <= 1e-16 * (1.0 + xnorm) {
                    break;
                }
                let n = self.n;
                for i in 0..n {
                    let si = self.rhs[i];
                    if si == 0.0 {
                        continue;
                    }
                    lin += self.grad[i] * si;
                    let row = &self.hl[i * n..(i + 1) * n];
                    let mut hs = 0.0;
                    for (j, &hij) in row.iter().enumerate() {
                        hs += hij * self.rhs[j];
                    }
                    quad += si * hs;
                }
                let pred = -(lin + 0.5 * quad);
                if pred > 0.0 {
                    let pt = self.trial_phi(ev, y, rho);
                    if !pt.is_finite() {
                        saw_nonfinite = true;
                    } else {
                        // Decreases at the level of rounding in phi count as
                        // agreeing with the model (so that Newton steps can
                        // still reduce the gradient near a solution).
                        let noise = 10.0 * f64::EPSILON * self.phi.abs().max(1.0);
                        ratio = if pred <= noise && pt <= self.phi + noise {
                            1.0
                        } else {
                            (self.phi - pt) / pred
                        };
                        if ratio >= 1e-2 {
                            std::mem::swap(&mut self.x, &mut self.xt);
                            std::mem::swap(&mut self.g, &mut self.gt_cons);
                            std::mem::swap(&mut self.sl, &mut self.slt);
                            self.phi = pt;
                            // Exact minimization over the slacks (only
                            // lowers phi).
                            let f = pt - self.phi_value(0.0, &self.g, &self.sl, y, rho);
                            for i in 0..self.m {
                                self.sl[i] =
                                    project(self.g[i] + y[i] / rho, self.gl[i], self.gu[i]);
                            }
                            self.phi = self.phi_value(f, &self.g, &self.sl, y, rho);
                            accepted = true;
                            break;
                        }
                    }
                }
                // Reject: shrink the region.
                let len = step_len.max(inf_norm(&self.rhs));
                self.delta = 0.25 * len.min(self.delta);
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
            if ratio < 0.25 {
                self.delta = 0.25 * step_len.max(1e-300).min(self.delta);
            } else if ratio > 0.75 && step_len >= 0.99 * self.delta {
                self.delta = (2.0 * self.delta).min(1e10);
            }
            self.inner_iters += 1;
            if self.debug {
                println!(
                    "    inner {:5}  phi {:+.10e}  pg {:.2e}  free {}/{}  act {}  min eig {:.1e}  delta {:.2e}  ratio {:.2}",
                    self.inner_iters,
                    self.phi,
                    self.proj_grad_inner(),
                    self.free.len(),
                    self.n,
                    self.s_free.iter().filter(|f| !**f).count(),
                    self.eigval.iter().fold(f64::INFINITY, |m, &v| m.min(v)),
                    self.delta,
                    ratio
                );
            }
            if !self.eval_grad(ev, y, rho) {
                return (
                    Inner::EvalError,
                    "non-finite derivatives at an accepted point".into(),
                );
            }
        }
        if self.proj_grad_inner() <= omega {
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
        // Reuse rhs as J^T r.
        self.rhs[..n].fill(0.0);
        let mut rmax: f64 = 0.0;
        for k in 0..self.jac.len() {
            let i = self.jac_rows[k];
            let r = self.g[i] - project(self.g[i], self.gl[i], self.gu[i]);
            self.rhs[self.jac_cols[k]] += r * self.jac[k];
        }
        for i in 0..self.m {
            rmax = rmax.max((self.g[i] - project(self.g[i], self.gl[i], self.gu[i])).abs());
        }
        let mut s: f64 = 0.0;
        for i in 0..n {
            let p = project(self.x[i] - self.rhs[i], self.xl[i], self.xu[i]);
            s = s.max((self.x[i] - p).abs());
        }
        let jmax = inf_norm(&self.jac).max(1.0);
        if rmax > 0.0 {
            s / (rmax * jmax)
        } else {
            f64::INFINITY
        }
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
        // Trust-region radius, kept across outer iterations; initially the
        // size of the starting point (at least 1).
        c.delta = c.x.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);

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
                let (inner, why) =
                    c.inner(&mut ev, &y, rho, omega, params.inner_max_iter, &deadline);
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
                let s_d = (inf_norm(&y) / 100.0).max(1.0);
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
