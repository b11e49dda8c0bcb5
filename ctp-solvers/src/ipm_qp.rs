//! Sparse primal-dual interior-point method for the SQP's convex QP.
//!
//! Solves
//!
//! ```text
//! min 1/2 d'Hd + g'd   s.t.  lo_i <= a_i'd <= hi_i  (rows i in `sel`),
//!                            dl_j <= d_j <= du_j
//! ```
//!
//! with `H` symmetric positive definite and sparse ([`SpSym`]). Every finite
//! inequality side is `c_k'd >= b_k` with slack `s_k > 0` and multiplier
//! `y_k > 0`; rows with `lo == hi` are equalities, variables with
//! `dl == du` are fixed (eliminated). Mehrotra's predictor-corrector: each
//! iteration factors the sparse `M = H + C' (Y/S) C` once (faer's sparse
//! Cholesky; the symbolic analysis of the pattern of `H` and the row cliques
//! is done once per solve) and handles the equalities by the small dense
//! Schur complement `A_E M^{-1} A_E'`. Nothing is dense in `n`: with `H`
//! block diagonal per aircraft (plus the pairs with active separation rows)
//! and sparse rows, the cost grows with the nonzeros, not with `n^2`.
//!
//! At the end inactive sides (`s_k > y_k`) get a zero multiplier, so the
//! SQP's multipliers (and the next Hessian) stay sparse. Multipliers follow
//! the convention of [`crate::dual_qp`]: `H d + g + A' lambda + z = 0`.

// Index-coupled loops over constraints, columns and Schur entries.
#![allow(clippy::needless_range_loop)]

use crate::dual_qp::{DualQpError, DualQpSol, Rows};
use crate::eval::norm_inf;
use crate::sparse::SpSym;
use kkt::Kkt;

mod kkt;

/// Most interior-point iterations.
const MAX_ITER: u32 = 100;
/// Relative tolerance of the residuals and of the complementarity. The
/// scale includes the largest multiplier, which the SQP's penalty steering
/// can make 1e5 or more: at 1e-10 the steps were off by up to 1% of their
/// length against the dual active-set method's (16 generated aircraft,
/// N_c = 25), enough to turn the SQP into a walk of short steps (300+
/// iterations); at 1e-13 it converges in 137 (the dense path: 124).
const TOL: f64 = 1e-13;
/// Residuals within this factor of [`TOL`] are accepted when the method
/// stalls (roundoff).
const ACCEPT: f64 = 100.0;
/// Iterative-refinement steps per Newton direction.
const REFINE: usize = 1;

/// One inequality side `sign * a'd >= b`: row or variable.
#[derive(Clone, Copy)]
enum Side {
    Row(usize),
    Var(usize),
}

/// The QP's sides (module docs): every finite inequality side
/// `sign_k c_k'd >= b_k` of the rows `sel` and of the step bounds, the
/// equality rows with their right-hand sides, and the fixed variables.
struct Qp<'a> {
    h: &'a SpSym,
    g: &'a [f64],
    rows: &'a Rows<'a>,
    n: usize,
    fixed: Vec<bool>,
    side: Vec<Side>,
    sign: Vec<f64>,
    b: Vec<f64>,
    eqs: Vec<usize>,
    b_e: Vec<f64>,
    /// `A_E'` columns restricted to free variables: sparse (column, value).
    ae: Vec<Vec<(usize, f64)>>,
}

impl<'a> Qp<'a> {
    fn new(
        h: &'a SpSym,
        g: &'a [f64],
        rows: &'a Rows<'a>,
        sel: &[usize],
        dl: &[f64],
        du: &[f64],
    ) -> Self {
        let n = g.len();
        let fixed: Vec<bool> = (0..n).map(|j| dl[j] == du[j]).collect();
        let mut side: Vec<Side> = Vec::new();
        let mut sign: Vec<f64> = Vec::new();
        let mut b: Vec<f64> = Vec::new();
        let mut eqs: Vec<usize> = Vec::new();
        for &i in sel {
            let (lo, hi) = (rows.lo[i], rows.hi[i]);
            if lo == hi {
                if lo.is_finite() {
                    eqs.push(i);
                }
                continue;
            }
            if lo.is_finite() {
                side.push(Side::Row(i));
                sign.push(1.0);
                b.push(lo);
            }
            if hi.is_finite() {
                side.push(Side::Row(i));
                sign.push(-1.0);
                b.push(-hi);
            }
        }
        for j in 0..n {
            if fixed[j] {
                continue;
            }
            if dl[j].is_finite() {
                side.push(Side::Var(j));
                sign.push(1.0);
                b.push(dl[j]);
            }
            if du[j].is_finite() {
                side.push(Side::Var(j));
                sign.push(-1.0);
                b.push(-du[j]);
            }
        }
        let b_e: Vec<f64> = eqs.iter().map(|&i| rows.lo[i]).collect();
        let ae: Vec<Vec<(usize, f64)>> = eqs
            .iter()
            .map(|&i| {
                (rows.ptr[i]..rows.ptr[i + 1])
                    .filter(|&p| !fixed[rows.col[p]])
                    .map(|p| (rows.col[p], rows.val[rows.src[p]]))
                    .collect()
            })
            .collect();
        Qp {
            h,
            g,
            rows,
            n,
            fixed,
            side,
            sign,
            b,
            eqs,
            b_e,
            ae,
        }
    }

    /// Inequality sides.
    fn nk(&self) -> usize {
        self.side.len()
    }

    /// Equality rows.
    fn ne(&self) -> usize {
        self.eqs.len()
    }

    /// `a_i'x`.
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let rows = self.rows;
        let mut s = 0.0;
        for k in rows.ptr[i]..rows.ptr[i + 1] {
            s += rows.val[rows.src[k]] * x[rows.col[k]];
        }
        s
    }

    /// `c_k'x`.
    fn con_dot(&self, k: usize, x: &[f64]) -> f64 {
        match self.side[k] {
            Side::Row(i) => self.sign[k] * self.row_dot(i, x),
            Side::Var(j) => self.sign[k] * x[j],
        }
    }

    /// `out += t * c_k` (skipping fixed columns when `free_only`).
    fn con_axpy(&self, k: usize, t: f64, out: &mut [f64], free_only: bool) {
        let rows = self.rows;
        match self.side[k] {
            Side::Row(i) => {
                for p in rows.ptr[i]..rows.ptr[i + 1] {
                    let c = rows.col[p];
                    if !(free_only && self.fixed[c]) {
                        out[c] += t * self.sign[k] * rows.val[rows.src[p]];
                    }
                }
            }
            Side::Var(j) => out[j] += t * self.sign[k],
        }
    }

    /// `out -= sum_e w_e a_e` over the equality rows.
    fn sub_eq_rows(&self, w: &[f64], out: &mut [f64]) {
        let rows = self.rows;
        for e in 0..self.ne() {
            let i = self.eqs[e];
            for p in rows.ptr[i]..rows.ptr[i + 1] {
                out[rows.col[p]] -= w[e] * rows.val[rows.src[p]];
            }
        }
    }

    /// Zero the fixed variables' components.
    fn zero_fixed(&self, v: &mut [f64]) {
        for j in 0..self.n {
            if self.fixed[j] {
                v[j] = 0.0;
            }
        }
    }
}

/// The primal-dual iterate: step `d`, equality multipliers `w`, slacks `s`
/// and multipliers `y` of the inequality sides.
#[derive(Clone)]
struct Point {
    d: Vec<f64>,
    w: Vec<f64>,
    s: Vec<f64>,
    y: Vec<f64>,
}

/// The residuals at a point and the merit they make.
struct Residuals {
    /// Dual: `H d + g - C'y - A_E'w` (zero on fixed variables).
    rd: Vec<f64>,
    /// Inequalities: `C d - b - s`.
    rp: Vec<f64>,
    /// Equalities: `A_E d - b_E`.
    re: Vec<f64>,
    /// Complementarity `s'y / nk`.
    mu: f64,
    ynorm: f64,
    /// Largest residual relative to its tolerance: converged at <= 1.
    merit: f64,
}

/// Solve the QP over the rows `sel` (see the module docs): a starting
/// point, Mehrotra iterations until the residuals are within [`TOL`] (or
/// the best iterate within [`ACCEPT`] of it when the method stops), the
/// multipliers in the SQP's convention.
pub fn solve(
    h: &SpSym,
    g: &[f64],
    rows: &Rows<'_>,
    sel: &[usize],
    dl: &[f64],
    du: &[f64],
) -> Result<DualQpSol, DualQpError> {
    if h.val.iter().chain(g).any(|v| !v.is_finite())
        || sel
            .iter()
            .any(|&i| (rows.ptr[i]..rows.ptr[i + 1]).any(|k| !rows.val[rows.src[k]].is_finite()))
        || dl.iter().chain(du).any(|v| v.is_nan())
    {
        return Err(DualQpError::NonFinite);
    }
    let q = Qp::new(h, g, rows, sel, dl, du);
    let mut kkt = Kkt::new(&q)?;
    let mut p = start(&q, &mut kkt, dl)?;
    let iterations = iterate(&q, &mut kkt, &mut p)?;
    if p.d.iter().any(|v| !v.is_finite()) {
        return Err(DualQpError::NonFinite);
    }
    let (lambda, z) = multipliers(&q, &p);
    Ok(DualQpSol {
        d: p.d,
        lambda,
        z,
        iterations,
        active: Vec::new(),
    })
}

/// The starting point: `d` minimizes `1/2 d'(H + C'C)d + g'd - sum_k b_k
/// c_k'd` subject to `A_E d = b_E` (the matrix with `D = 1`), the slacks
/// shifted positive, `y = 1`.
fn start(q: &Qp<'_>, kkt: &mut Kkt, dl: &[f64]) -> Result<Point, DualQpError> {
    let (rows, n, nk, ne) = (q.rows, q.n, q.nk(), q.ne());
    let mut d: Vec<f64> = (0..n)
        .map(|j| if q.fixed[j] { dl[j] } else { 0.0 })
        .collect();
    let dk0 = vec![1.0; nk];
    kkt.assemble(q, &dk0);
    if !kkt.factor(q) {
        return Err(DualQpError::NotConvex);
    }
    if !kkt.factor_schur(q) {
        return Err(DualQpError::Infeasible);
    }
    let mut r1: Vec<f64> = q.g.iter().map(|v| -v).collect();
    for k in 0..nk {
        q.con_axpy(k, q.b[k], &mut r1, true);
    }
    q.zero_fixed(&mut r1);
    // constants of the fixed variables in the equalities
    let r2: Vec<f64> = (0..ne)
        .map(|e| {
            let i = q.eqs[e];
            let mut s = q.b_e[e];
            for p in rows.ptr[i]..rows.ptr[i + 1] {
                let c = rows.col[p];
                if q.fixed[c] {
                    s -= rows.val[rows.src[p]] * d[c];
                }
            }
            s
        })
        .collect();
    let (dd, w) = kkt.solve(q, &r1, &r2);
    for j in 0..n {
        if !q.fixed[j] {
            d[j] = dd[j];
        }
    }
    let mut s: Vec<f64> = (0..nk).map(|k| q.con_dot(k, &d) - q.b[k]).collect();
    let smin = s.iter().copied().fold(f64::INFINITY, f64::min);
    let shift = if smin.is_finite() && smin < 0.0 {
        -1.5 * smin
    } else {
        0.0
    };
    let scale = (1.0 + norm_inf(&q.b)).min(1e3) * 1e-2;
    for v in s.iter_mut() {
        *v = (*v + shift).max(scale);
    }
    Ok(Point {
        d,
        w,
        s,
        y: vec![1.0; nk],
    })
}

/// The residuals at `p` and their merit (scaled by the gradient's,
/// right-hand sides' and multipliers' norms).
fn residuals(q: &Qp<'_>, p: &Point, gnorm: f64, bnorm: f64) -> Residuals {
    let (n, nk, ne) = (q.n, q.nk(), q.ne());
    let (mut hd, mut rd) = (vec![0.0; n], vec![0.0; n]);
    q.h.mul(&p.d, &mut hd);
    for j in 0..n {
        rd[j] = hd[j] + q.g[j];
    }
    for k in 0..nk {
        q.con_axpy(k, -p.y[k], &mut rd, false);
    }
    q.sub_eq_rows(&p.w, &mut rd);
    q.zero_fixed(&mut rd);
    let rp: Vec<f64> = (0..nk)
        .map(|k| q.con_dot(k, &p.d) - q.b[k] - p.s[k])
        .collect();
    let re: Vec<f64> = (0..ne)
        .map(|e| q.row_dot(q.eqs[e], &p.d) - q.b_e[e])
        .collect();
    let mu = if nk > 0 {
        p.s.iter().zip(&p.y).map(|(a, c)| a * c).sum::<f64>() / nk as f64
    } else {
        0.0
    };
    let ynorm = norm_inf(&p.y).max(norm_inf(&p.w)) + 1.0;
    let merit = (norm_inf(&rd) / (TOL * gnorm.max(ynorm)))
        .max(norm_inf(&rp).max(norm_inf(&re)) / (TOL * bnorm))
        .max(if nk > 0 {
            mu / (TOL * ynorm.max(bnorm))
        } else {
            0.0
        });
    Residuals {
        rd,
        rp,
        re,
        mu,
        ynorm,
        merit,
    }
}

/// Mehrotra iterations from `p` until the merit is at most 1; when the
/// method stops (iteration limit, diverging multipliers, roundoff, a
/// factorization failing) the best iterate within [`ACCEPT`] is the
/// solution, else the error. Returns the iterations.
fn iterate(q: &Qp<'_>, kkt: &mut Kkt, p: &mut Point) -> Result<u32, DualQpError> {
    let nk = q.nk();
    let gnorm = norm_inf(q.g) + 1.0;
    let bnorm = norm_inf(&q.b).max(norm_inf(&q.b_e)) + 1.0;
    let mut dk = vec![0.0; nk];
    let mut iterations = 0u32;
    let mut best: Option<(f64, Point)> = None;
    loop {
        let r = residuals(q, p, gnorm, bnorm);
        let merit = r.merit;
        if merit <= 1.0 {
            return Ok(iterations);
        }
        if merit.is_finite() && best.as_ref().is_none_or(|b| merit < b.0) {
            best = Some((merit, p.clone()));
        }
        let best_merit = best.as_ref().map_or(f64::INFINITY, |b| b.0);
        // Stop: iteration limit, diverging multipliers (inconsistent
        // constraints), or roundoff taking over (the residuals grow far
        // above the best seen).
        let mut fail = if iterations >= MAX_ITER {
            Some(DualQpError::IterationLimit)
        } else if !merit.is_finite() || r.ynorm > 1e20 {
            Some(DualQpError::Infeasible)
        } else if merit > 1e6 * best_merit {
            Some(DualQpError::IterationLimit)
        } else {
            None
        };
        if fail.is_none() {
            iterations += 1;
            for k in 0..nk {
                dk[k] = p.y[k] / p.s[k];
            }
            kkt.assemble(q, &dk);
            if !kkt.factor(q) || !kkt.factor_schur(q) {
                fail = Some(DualQpError::NotConvex);
            }
        }
        if let Some(e) = fail {
            // an iterate close to the tolerance is still the solution (to
            // ACCEPT times the tolerance)
            return match best.take() {
                Some((bm, bp)) if bm <= ACCEPT => {
                    *p = bp;
                    Ok(iterations)
                }
                _ => Err(e),
            };
        }
        predictor_corrector(q, kkt, p, &r);
    }
}

/// One Mehrotra step: the affine direction, the centring `sigma = (mu_aff
/// / mu)^3`, the corrected direction, 0.995 of the largest step keeping
/// `s, y > 0`.
fn predictor_corrector(q: &Qp<'_>, kkt: &mut Kkt, p: &mut Point, r: &Residuals) {
    let (n, nk, ne) = (q.n, q.nk(), q.ne());
    let (s, y) = (&p.s, &p.y);
    let max_step = |ds: &[f64], dy: &[f64]| -> f64 {
        let mut a = 1.0f64;
        for k in 0..nk {
            if ds[k] < 0.0 {
                a = a.min(-s[k] / ds[k]);
            }
            if dy[k] < 0.0 {
                a = a.min(-y[k] / dy[k]);
            }
        }
        a
    };
    // Predictor.
    let rc_aff: Vec<f64> = (0..nk).map(|k| s[k] * y[k]).collect();
    let (_, _, ds_a, dy_a) = direction(q, kkt, p, r, &rc_aff);
    let a_aff = max_step(&ds_a, &dy_a);
    let mu_aff = if nk > 0 {
        (0..nk)
            .map(|k| (s[k] + a_aff * ds_a[k]) * (y[k] + a_aff * dy_a[k]))
            .sum::<f64>()
            / nk as f64
    } else {
        0.0
    };
    let mu = r.mu;
    let sigma = if mu > 0.0 {
        (mu_aff / mu).powi(3).min(1.0)
    } else {
        0.0
    };
    // Corrector.
    let rc: Vec<f64> = (0..nk)
        .map(|k| s[k] * y[k] + ds_a[k] * dy_a[k] - sigma * mu)
        .collect();
    let (dd, dw, ds, dy) = direction(q, kkt, p, r, &rc);
    let alpha = (0.995 * max_step(&ds, &dy)).min(1.0);
    for j in 0..n {
        p.d[j] += alpha * dd[j];
    }
    for e in 0..ne {
        p.w[e] += alpha * dw[e];
    }
    for k in 0..nk {
        p.s[k] = (p.s[k] + alpha * ds[k]).max(1e-300);
        p.y[k] = (p.y[k] + alpha * dy[k]).max(1e-300);
    }
}

/// The Newton direction `(dd, dw, ds, dy)` for the complementarity
/// target `r_c = s y - target`, with [`REFINE`] steps of iterative
/// refinement on the unreduced system: the reduced matrix is
/// ill-conditioned near the end (`y/s` over many orders) and possibly
/// regularized; only the first block row and the equalities carry an
/// error.
fn direction(
    q: &Qp<'_>,
    kkt: &mut Kkt,
    p: &Point,
    r: &Residuals,
    rc: &[f64],
) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let (n, nk, ne) = (q.n, q.nk(), q.ne());
    let (s, y) = (&p.s, &p.y);
    let (rd, rp, re) = (&r.rd, &r.rp, &r.re);
    let mut r1: Vec<f64> = rd.iter().map(|v| -v).collect();
    for k in 0..nk {
        let t = (rc[k] + y[k] * rp[k]) / s[k];
        q.con_axpy(k, -t, &mut r1, true);
    }
    q.zero_fixed(&mut r1);
    let r2: Vec<f64> = re.iter().map(|v| -v).collect();
    let (mut dd, mut dw) = kkt.solve(q, &r1, &r2);
    let mut ds: Vec<f64> = (0..nk).map(|k| q.con_dot(k, &dd) + rp[k]).collect();
    let mut dy: Vec<f64> = (0..nk).map(|k| -(rc[k] + y[k] * ds[k]) / s[k]).collect();
    for _ in 0..REFINE {
        let mut e = vec![0.0; n];
        q.h.mul(&dd, &mut e);
        for j in 0..n {
            e[j] += rd[j];
        }
        for k in 0..nk {
            q.con_axpy(k, -dy[k], &mut e, false);
        }
        q.sub_eq_rows(&dw, &mut e);
        for j in 0..n {
            e[j] = if q.fixed[j] { 0.0 } else { -e[j] };
        }
        let e2: Vec<f64> = (0..ne)
            .map(|i| -(q.row_dot(q.eqs[i], &dd) + re[i]))
            .collect();
        let (cd, cw) = kkt.solve(q, &e, &e2);
        for j in 0..n {
            dd[j] += cd[j];
        }
        for i in 0..ne {
            dw[i] += cw[i];
        }
        for k in 0..nk {
            let cs = q.con_dot(k, &cd);
            ds[k] += cs;
            dy[k] -= y[k] * cs / s[k];
        }
    }
    (dd, dw, ds, dy)
}

/// Multipliers in the SQP convention (`H d + g + A' lambda + z = 0`);
/// inactive sides (`s_k >= y_k`) get zero; fixed variables' `z_j` from
/// stationarity.
fn multipliers(q: &Qp<'_>, p: &Point) -> (Vec<f64>, Vec<f64>) {
    let (rows, n, m) = (q.rows, q.n, q.rows.lo.len());
    let mut lambda = vec![0.0; m];
    let mut z = vec![0.0; n];
    for k in 0..q.nk() {
        if p.y[k] <= p.s[k] {
            continue;
        }
        match q.side[k] {
            Side::Row(i) => lambda[i] -= q.sign[k] * p.y[k],
            Side::Var(j) => z[j] -= q.sign[k] * p.y[k],
        }
    }
    for e in 0..q.ne() {
        lambda[q.eqs[e]] -= p.w[e];
    }
    if q.fixed.iter().any(|&f| f) {
        let mut r = vec![0.0; n];
        q.h.mul(&p.d, &mut r);
        for j in 0..n {
            r[j] += q.g[j] + z[j];
        }
        for i in 0..m {
            if lambda[i] != 0.0 {
                for k in rows.ptr[i]..rows.ptr[i + 1] {
                    r[rows.col[k]] += lambda[i] * rows.val[rows.src[k]];
                }
            }
        }
        for j in 0..n {
            if q.fixed[j] {
                z[j] = -r[j];
            }
        }
    }
    (lambda, z)
}

#[cfg(test)]
mod tests;
