//! The ALM's inner step: the projected Newton direction on the
//! piecewise-quadratic model of the augmented Lagrangian (Bertsekas 1982;
//! module docs of [`super`], "Inner solver"): the eigenvalue modification
//! of `H_L`, the generalized Hessian of a pass, its shifted sparse
//! Cholesky factorization, and the damped passes over the active rows.

// Index loops over several parallel arrays read more clearly here.
#![allow(clippy::needless_range_loop)]

use super::cache::Cache;
use super::project;
use crate::eval::all_finite;

/// Most active-set passes of the step model in [`Cache::newton_dir`].
const MODEL_PASSES: usize = 15;

impl Cache {
    /// `hessian_modification = eigen`: every connected block of the
    /// nonzeros of `H_L` (within a block of its structure; e.g. aircraft
    /// whose separation rows carry no multiplier fall apart) whose Cholesky
    /// fails gets its eigenvalues below `1e-8` of the largest diagonal
    /// raised to their absolute value ([`crate::dense::modify_eigen`]), so
    /// the step model is convex and every direction of positive curvature
    /// keeps its exact curvature (a shift `tau I` perturbs them all).
    pub(super) fn modify_eigen(&mut self) {
        self.eig_count = 0;
        self.eig_added = 0.0;
        if self.eig_blocks.is_empty() {
            return;
        }
        let hmax = self.hl.diag_max();
        let floor = 1e-8 * hmax.max(1.0);
        for (b, pos) in self.eig_pos.iter().enumerate() {
            let k = self.eig_blocks[b].len();
            let a = &mut self.eig_a[..k * k];
            for (e, &p) in pos.iter().enumerate() {
                a[e] = self.hl.val[p];
            }
            let (c, add) = crate::dense::modify_eigen(a, k, floor);
            if c == 0 {
                continue;
            }
            self.eig_count += c;
            self.eig_added = self.eig_added.max(add);
            for (e, &p) in pos.iter().enumerate() {
                self.hl.val[p] = a[e];
            }
        }
    }

    /// The generalized Hessian of the current pass into `mm`: `H_L` plus
    /// `rho J_i' J_i` for the rows with a bound in `bnd`, with an identity
    /// row and column for every non-free variable (no shift yet).
    fn assemble(&mut self, rho: f64) {
        let mm = &mut self.mm;
        mm.val.fill(0.0);
        for (q, &p) in self.hl_in_mm.iter().enumerate() {
            mm.val[p] += self.hl.val[q];
        }
        for i in 0..self.m {
            if self.bnd[i].is_nan() {
                continue;
            }
            let set = self.row_set[i];
            let l = self.set_cols[set].len();
            // The row's values merged per distinct column (a column may
            // appear twice in a row), so the clique of the set is the
            // outer product u u': an off-diagonal upper entry (a < b) stands
            // for both (a, b) and (b, a) and gets u_a u_b once.
            let u = &mut self.u[..l];
            u.fill(0.0);
            for (e, &(_, ka)) in self.rows[i].iter().enumerate() {
                u[self.row_slot[i][e]] += self.jac[ka];
            }
            let pos = &self.set_pos[set];
            let mut e = 0;
            for a in 0..l {
                let va = rho * u[a];
                for b in a..l {
                    mm.val[pos[e] as usize] += va * u[b];
                    e += 1;
                }
            }
        }
        // Non-free variables: identity rows and columns.
        for c in 0..self.n {
            let free_c = self.is_free[c];
            for p in mm.col_ptr[c]..mm.col_ptr[c + 1] {
                let r = mm.row_idx[p];
                if !free_c || !self.is_free[r] {
                    mm.val[p] = if r == c { 1.0 } else { 0.0 };
                }
            }
        }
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
    /// the first shift of Ipopt's schedule for which the sparse Cholesky
    /// factorization succeeds. Returns false if no shift up to 1e40 works
    /// (then `d` is the scaled steepest-descent direction).
    pub(super) fn newton_dir(&mut self, y: &[f64], rho: f64) -> bool {
        let eps = self.proj_grad().min(1e-3);
        self.rows_at_x(y, rho);
        self.free_set(eps);
        // The model reads `dn` in full n-space: zero off the free set.
        self.dn.fill(0.0);
        let mut q_cur = 0.0;
        // Later passes start from the shift that worked in the previous one.
        let mut tau_pass = 0.0;
        self.passes = 0;
        for pass in 0..MODEL_PASSES {
            self.passes = pass + 1;
            self.assemble(rho);
            let Some(tau) = self.factor_shifted(tau_pass) else {
                self.steepest(0.0);
                self.tau = f64::INFINITY;
                return false;
            };
            tau_pass = tau;
            if !self.piece_minimizer(rho) {
                return false;
            }
            // Damped step of the model from the current d_F towards the
            // minimizer of the current piece: q decreases monotonically, so
            // the passes cannot cycle and the final d has q(d) < q(0).
            let line = self.model_line(rho, tau);
            let Some(t) = self.model_decrease(&line, rho, &mut q_cur) else {
                break;
            };
            for &i in &self.free {
                self.d[i] += t * self.seg[i];
                self.dn[i] = self.d[i];
            }
            let changed = self.update_rows();
            if !changed && t >= 1.0 {
                break;
            }
        }
        if q_cur >= 0.0 {
            // The model does not decrease along its own Newton steps
            // (nonconvex): scaled steepest descent.
            self.steepest(self.tau);
            return false;
        }
        true
    }

    /// `d = -grad_i / (H_ii + shift)` (diagonally scaled steepest descent;
    /// a diagonal up to `1e-8` counts as 1), on every variable.
    pub(super) fn steepest(&mut self, shift: f64) {
        for i in 0..self.n {
            let hii = self.diag[i] + shift;
            self.d[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
        }
    }

    /// The rows active at `x` (`sh = g + y/rho` outside its interval, or an
    /// equality; the bound each is at in `bnd`) and the diagonal of the
    /// generalized Hessian with them.
    fn rows_at_x(&mut self, y: &[f64], rho: f64) {
        let (n, m) = (self.n, self.m);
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
            self.diag[i] = self.hl.val[self.hl.diag_pos(i)];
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
    }

    /// The free set: every variable but those within `eps` of a bound with
    /// the gradient pointing outward, which get the scaled steepest-descent
    /// step; `d = 0` on the free set.
    fn free_set(&mut self, eps: f64) {
        self.free.clear();
        for i in 0..self.n {
            let at_lo = self.x[i] <= self.xl[i] + eps && self.grad[i] > 0.0;
            let at_hi = self.x[i] >= self.xu[i] - eps && self.grad[i] < 0.0;
            self.is_free[i] = !(at_lo || at_hi);
            let hii = self.diag[i];
            if self.is_free[i] {
                self.pos[i] = self.free.len();
                self.free.push(i);
            } else {
                self.pos[i] = usize::MAX;
                self.d[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
            }
        }
        for &i in &self.free {
            self.d[i] = 0.0;
        }
    }

    /// Factor the assembled `mm` plus `tau I` on the free set, from
    /// `tau_pass` on through Ipopt's schedule (0, then 1e-4 or a third of
    /// the last successful shift, then x100 / x8): the first shift that
    /// factors (kept in `tau`, `tau_last`), or `None` past 1e40.
    fn factor_shifted(&mut self, tau_pass: f64) -> Option<f64> {
        let mut tau = tau_pass;
        let mut tries = usize::from(tau > 0.0);
        loop {
            self.mv.copy_from_slice(&self.mm.val);
            if tau > 0.0 {
                for &i in &self.free {
                    self.mv[self.mm.diag_pos(i)] += tau;
                }
            }
            self.factors += 1;
            if self.chol.factor(&self.mv) {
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
                return None;
            }
        }
        if tau > 0.0 {
            self.tau_last = tau;
        }
        self.tau = tau;
        Some(tau)
    }

    /// The minimizer of the current quadratic piece into `w`:
    /// `-(grad f + rho J_A^T (s_A - b_A))` on the free set (zeros off it,
    /// where the factor has identity rows) through the factor. False if
    /// not finite.
    fn piece_minimizer(&mut self, rho: f64) -> bool {
        for i in 0..self.n {
            self.w[i] = if self.is_free[i] { -self.gf[i] } else { 0.0 };
        }
        for i in 0..self.m {
            if self.bnd[i].is_nan() {
                continue;
            }
            let c = rho * (self.sh[i] - self.bnd[i]);
            for &(a, ka) in &self.rows[i] {
                if self.is_free[a] {
                    self.w[a] -= c * self.jac[ka];
                }
            }
        }
        self.chol.solve(&mut self.w);
        all_finite(&self.w)
    }

    /// Backtracking on the step model along `line` (halving `t` from 1, at
    /// most 30 times): the first `t` whose model value is below `q_cur`
    /// (which it lowers to it), or `None`.
    fn model_decrease(&self, line: &[f64; 4], rho: f64, q_cur: &mut f64) -> Option<f64> {
        let mut t = 1.0;
        for _ in 0..30 {
            let qn = self.model_at(line, rho, t);
            if qn < *q_cur {
                *q_cur = qn;
                return Some(t);
            }
            t *= 0.5;
        }
        None
    }

    /// The rows the model puts outside their intervals at `d` into `bnd`;
    /// whether any changed.
    fn update_rows(&mut self) -> bool {
        let mut changed = false;
        for i in 0..self.m {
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
        changed
    }

    /// The step model of [`Cache::newton_dir`] (minus its value at 0) on
    /// the segment `d + t (w - d)` of the free set, as
    /// `q(t) = c0 + c1 t + c2 t^2 + sum_i rho/2 dist(a_i + t b_i, [l_i, u_i])^2
    /// - sum_i rho/2 dist(s_i, [l_i, u_i])^2`: returns `[c0, c1, c2, const]`
    /// and leaves `a_i`, `b_i` in `row_at`, `row_slope` and `w - d` in
    /// `seg`. [`Cache::model_at`] evaluates it.
    fn model_line(&mut self, rho: f64, tau: f64) -> [f64; 4] {
        self.dn.fill(0.0);
        self.seg.fill(0.0);
        for &i in &self.free {
            self.dn[i] = self.d[i];
            self.seg[i] = self.w[i] - self.d[i];
        }
        self.hl.mul(&self.dn, &mut self.hd);
        let (mut c0, mut c1, mut c2) = (0.0, 0.0, 0.5 * self.hl.quad(&self.seg));
        for &i in &self.free {
            let (di, ei) = (self.dn[i], self.seg[i]);
            c0 += self.gf[i] * di + 0.5 * di * self.hd[i] + 0.5 * tau * di * di;
            c1 += self.gf[i] * ei + ei * self.hd[i] + tau * di * ei;
            c2 += 0.5 * tau * ei * ei;
        }
        let mut base = 0.0;
        for i in 0..self.m {
            let s0 = self.sh[i];
            let (mut a, mut b) = (s0, 0.0);
            for &(c, kc) in &self.rows[i] {
                if self.pos[c] != usize::MAX {
                    a += self.jac[kc] * self.dn[c];
                    b += self.jac[kc] * self.seg[c];
                }
            }
            self.row_at[i] = a;
            self.row_slope[i] = b;
            let d0 = s0 - project(s0, self.gl[i], self.gu[i]);
            base += 0.5 * rho * d0 * d0;
        }
        [c0, c1, c2, base]
    }

    /// The step model at `d + t (w - d)`, from [`Cache::model_line`].
    fn model_at(&self, line: &[f64; 4], rho: f64, t: f64) -> f64 {
        let [c0, c1, c2, base] = *line;
        let mut q = c0 + t * (c1 + t * c2) - base;
        for i in 0..self.m {
            let r = self.row_at[i] + t * self.row_slope[i];
            let d1 = r - project(r, self.gl[i], self.gu[i]);
            q += 0.5 * rho * d1 * d1;
        }
        q
    }
}
