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

use crate::dense::Cholesky;
use crate::dual_qp::{DualQpError, DualQpSol, Rows};
use crate::sparse::{SpSym, SparseChol};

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

/// A saved iterate: merit, d, w, s, y.
type Iterate = (f64, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

/// One inequality side `sign * a'd >= b`: row or variable.
#[derive(Clone, Copy)]
enum Side {
    Row(usize),
    Var(usize),
}

/// Solve the QP over the rows `sel` (see the module docs).
pub fn solve(
    h: &SpSym,
    g: &[f64],
    rows: &Rows<'_>,
    sel: &[usize],
    dl: &[f64],
    du: &[f64],
) -> Result<DualQpSol, DualQpError> {
    let n = g.len();
    let m = rows.lo.len();
    if h.val.iter().chain(g).any(|v| !v.is_finite())
        || sel
            .iter()
            .any(|&i| (rows.ptr[i]..rows.ptr[i + 1]).any(|k| !rows.val[rows.src[k]].is_finite()))
        || dl.iter().chain(du).any(|v| v.is_nan())
    {
        return Err(DualQpError::NonFinite);
    }
    let fixed: Vec<bool> = (0..n).map(|j| dl[j] == du[j]).collect();
    let row_dot = |i: usize, x: &[f64]| -> f64 {
        let mut s = 0.0;
        for k in rows.ptr[i]..rows.ptr[i + 1] {
            s += rows.val[rows.src[k]] * x[rows.col[k]];
        }
        s
    };
    // Constraints.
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
    let nk = side.len();
    let ne = eqs.len();
    let b_e: Vec<f64> = eqs.iter().map(|&i| rows.lo[i]).collect();

    // Pattern of M: H, the cliques of the inequality rows, the diagonal.
    let mut pat: Vec<(usize, usize)> = Vec::new();
    for c in 0..n {
        for p in h.col_ptr[c]..h.col_ptr[c + 1] {
            pat.push((h.row_idx[p], c));
        }
    }
    let mut last_row = usize::MAX;
    for k in 0..nk {
        if let Side::Row(i) = side[k] {
            if i == last_row {
                continue;
            }
            last_row = i;
            for p in rows.ptr[i]..rows.ptr[i + 1] {
                for q in p..rows.ptr[i + 1] {
                    let (a, c) = (rows.col[p], rows.col[q]);
                    if !fixed[a] && !fixed[c] {
                        pat.push((a, c));
                    }
                }
            }
        }
    }
    let mut mm = SpSym::pattern(n, pat);
    // Positions: H entries, clique entries of each row side (once per row).
    let h_pos: Vec<usize> = (0..n)
        .flat_map(|c| (h.col_ptr[c]..h.col_ptr[c + 1]).map(move |p| (p, c)))
        .map(|(p, c)| mm.find(h.row_idx[p], c).expect("in pattern"))
        .collect();
    // clique positions per inequality row, usize::MAX for fixed columns
    let mut clique_start = vec![0usize; nk + 1];
    let mut clique: Vec<usize> = Vec::new();
    for k in 0..nk {
        if let Side::Row(i) = side[k] {
            for p in rows.ptr[i]..rows.ptr[i + 1] {
                for q in p..rows.ptr[i + 1] {
                    let (a, c) = (rows.col[p], rows.col[q]);
                    clique.push(if fixed[a] || fixed[c] {
                        usize::MAX
                    } else {
                        mm.find(a, c).expect("in pattern")
                    });
                }
            }
        }
        clique_start[k + 1] = clique.len();
    }
    let mut chol = SparseChol::analyze(&mm).map_err(|_| DualQpError::NotConvex)?;

    // c_k'x
    let con_dot = |k: usize, x: &[f64]| -> f64 {
        match side[k] {
            Side::Row(i) => sign[k] * row_dot(i, x),
            Side::Var(j) => sign[k] * x[j],
        }
    };
    // out += t * c_k (skipping fixed columns when `free_only`)
    let con_axpy = |k: usize, t: f64, out: &mut [f64], free_only: bool| match side[k] {
        Side::Row(i) => {
            for p in rows.ptr[i]..rows.ptr[i + 1] {
                let c = rows.col[p];
                if !(free_only && fixed[c]) {
                    out[c] += t * sign[k] * rows.val[rows.src[p]];
                }
            }
        }
        Side::Var(j) => out[j] += t * sign[k],
    };

    // Factor M = H + C' D C (fixed columns: identity).
    let assemble = |mm: &mut SpSym, dk: &[f64]| {
        mm.val.fill(0.0);
        for (q, &p) in h_pos.iter().enumerate() {
            mm.val[p] += h.val[q];
        }
        for k in 0..nk {
            match side[k] {
                Side::Row(i) => {
                    let mut e = clique_start[k];
                    for p in rows.ptr[i]..rows.ptr[i + 1] {
                        let vp = rows.val[rows.src[p]];
                        for q in p..rows.ptr[i + 1] {
                            let pos = clique[e];
                            e += 1;
                            if pos == usize::MAX {
                                continue;
                            }
                            let vq = rows.val[rows.src[q]];
                            // an off-diagonal clique entry (p != q) stands
                            // for both (a, c) and (c, a): once in the upper
                            // triangle; a repeated column is a diagonal
                            // entry hit twice
                            let same = rows.col[p] == rows.col[q];
                            let f = if p != q && same { 2.0 } else { 1.0 };
                            mm.val[pos] += f * dk[k] * vp * vq;
                        }
                    }
                }
                Side::Var(j) => {
                    let pos = mm.diag_pos(j);
                    mm.val[pos] += dk[k];
                }
            }
        }
        for j in 0..n {
            if fixed[j] {
                for p in mm.col_ptr[j]..mm.col_ptr[j + 1] {
                    mm.val[p] = 0.0;
                }
                let pos = mm.diag_pos(j);
                mm.val[pos] = 1.0;
            }
        }
        // zero the fixed rows (entries (j, c) with j fixed, c free)
        for c in 0..n {
            for p in mm.col_ptr[c]..mm.col_ptr[c + 1] {
                let r = mm.row_idx[p];
                if r != c && fixed[r] {
                    mm.val[p] = 0.0;
                }
            }
        }
    };
    // A_E' columns restricted to free variables: sparse (column, value).
    let ae: Vec<Vec<(usize, f64)>> = eqs
        .iter()
        .map(|&i| {
            (rows.ptr[i]..rows.ptr[i + 1])
                .filter(|&p| !fixed[rows.col[p]])
                .map(|p| (rows.col[p], rows.val[rows.src[p]]))
                .collect()
        })
        .collect();
    let sp_dot = |a: &[(usize, f64)], x: &[f64]| -> f64 { a.iter().map(|&(c, v)| v * x[c]).sum() };
    // M^{-1} A_E', column-major n x ne
    let mut minv_ae: Vec<f64> = vec![0.0; n * ne];
    let mut schur_a = vec![0.0; ne * ne];
    let mut schur = Cholesky::new(ne);

    // Solve [M -A_E'; A_E 0] [dd; dw] = [r1; r2] (fixed components of r1
    // must be zero).
    let kkt_solve = |chol: &mut SparseChol,
                     schur: &mut Cholesky,
                     minv_ae: &[f64],
                     r1: &[f64],
                     r2: &[f64]|
     -> (Vec<f64>, Vec<f64>) {
        let mut dd = r1.to_vec();
        chol.solve(&mut dd);
        if ne == 0 {
            return (dd, Vec::new());
        }
        // S dw = r2 - A_E M^{-1} r1
        let mut rhs: Vec<f64> = (0..ne).map(|e| r2[e] - sp_dot(&ae[e], &dd)).collect();
        chol_solve_dense(schur, &mut rhs);
        for e in 0..ne {
            for (x, v) in dd.iter_mut().zip(&minv_ae[e * n..e * n + n]) {
                *x += rhs[e] * v;
            }
        }
        (dd, rhs)
    };

    // Starting point: M with D = 1, least-squares-like d.
    let mut d: Vec<f64> = (0..n).map(|j| if fixed[j] { dl[j] } else { 0.0 }).collect();
    let mut w = vec![0.0; ne];
    let dk0 = vec![1.0; nk];
    assemble(&mut mm, &dk0);
    if !factor_regularized(&mut chol, &mut mm, &fixed) {
        return Err(DualQpError::NotConvex);
    }
    let factor_schur = |chol: &mut SparseChol,
                        schur: &mut Cholesky,
                        schur_a: &mut [f64],
                        minv_ae: &mut [f64]|
     -> bool {
        minv_ae.fill(0.0);
        for e in 0..ne {
            for &(c, v) in &ae[e] {
                minv_ae[e * n + c] += v;
            }
        }
        chol.solve_many(minv_ae, ne);
        for e in 0..ne {
            for f in 0..ne {
                schur_a[e * ne + f] = sp_dot(&ae[e], &minv_ae[f * n..f * n + n]);
            }
        }
        // symmetrize (roundoff)
        for e in 0..ne {
            for f in 0..e {
                let v = 0.5 * (schur_a[e * ne + f] + schur_a[f * ne + e]);
                schur_a[e * ne + f] = v;
                schur_a[f * ne + e] = v;
            }
        }
        // (dependent or nearly dependent equalities on the face of the
        // active inequalities: a small shift, refined away by the
        // iterative refinement where the system is consistent)
        let smax = (0..ne)
            .map(|e| schur_a[e * ne + e].abs())
            .fold(0.0, f64::max);
        if ne == 0 {
            return true;
        }
        let floor = 1e-300f64.max(1e-16 * smax);
        let mut eps = 0.0;
        loop {
            if schur.factor(schur_a, eps, floor) {
                return true;
            }
            eps = if eps == 0.0 {
                1e-12 * smax
            } else {
                eps * 100.0
            };
            if eps > 1e-4 * smax || !eps.is_finite() || eps == 0.0 {
                return false;
            }
        }
    };
    if !factor_schur(&mut chol, &mut schur, &mut schur_a, &mut minv_ae) {
        return Err(DualQpError::Infeasible);
    }
    {
        // min 1/2 d'(H + C'C)d + g'd - sum_k b_k c_k'd s.t. A_E d = b_E
        let mut r1: Vec<f64> = g.iter().map(|v| -v).collect();
        for k in 0..nk {
            con_axpy(k, b[k], &mut r1, true);
        }
        for j in 0..n {
            if fixed[j] {
                r1[j] = 0.0;
            }
        }
        // constants of the fixed variables in the equalities
        let r2: Vec<f64> = (0..ne)
            .map(|e| {
                let i = eqs[e];
                let mut s = b_e[e];
                for p in rows.ptr[i]..rows.ptr[i + 1] {
                    let c = rows.col[p];
                    if fixed[c] {
                        s -= rows.val[rows.src[p]] * d[c];
                    }
                }
                s
            })
            .collect();
        let (dd, dw) = kkt_solve(&mut chol, &mut schur, &minv_ae, &r1, &r2);
        for j in 0..n {
            if !fixed[j] {
                d[j] = dd[j];
            }
        }
        w = dw;
    }
    let mut s: Vec<f64> = (0..nk).map(|k| con_dot(k, &d) - b[k]).collect();
    let smin = s.iter().copied().fold(f64::INFINITY, f64::min);
    let shift = if smin.is_finite() && smin < 0.0 {
        -1.5 * smin
    } else {
        0.0
    };
    let scale = (1.0 + norm_inf(&b)).min(1e3) * 1e-2;
    for v in s.iter_mut() {
        *v = (*v + shift).max(scale);
    }
    let mut y = vec![1.0; nk];

    let gnorm = norm_inf(g) + 1.0;
    let bnorm = norm_inf(&b).max(norm_inf(&b_e)) + 1.0;
    let mut hd = vec![0.0; n];
    let mut rd = vec![0.0; n];
    let mut dk = vec![0.0; nk];
    let mut iterations = 0u32;
    // best iterate: (merit, d, w, s, y)
    let mut best: Option<Iterate> = None;
    loop {
        // Residuals.
        h.mul(&d, &mut hd);
        for j in 0..n {
            rd[j] = hd[j] + g[j];
        }
        for k in 0..nk {
            con_axpy(k, -y[k], &mut rd, false);
        }
        for e in 0..ne {
            let i = eqs[e];
            for p in rows.ptr[i]..rows.ptr[i + 1] {
                rd[rows.col[p]] -= w[e] * rows.val[rows.src[p]];
            }
        }
        for j in 0..n {
            if fixed[j] {
                rd[j] = 0.0;
            }
        }
        let rp: Vec<f64> = (0..nk).map(|k| con_dot(k, &d) - b[k] - s[k]).collect();
        let re: Vec<f64> = (0..ne).map(|e| row_dot(eqs[e], &d) - b_e[e]).collect();
        let mu = if nk > 0 {
            s.iter().zip(&y).map(|(a, c)| a * c).sum::<f64>() / nk as f64
        } else {
            0.0
        };
        let ynorm = norm_inf(&y).max(norm_inf(&w)) + 1.0;
        // largest residual relative to its tolerance: converged at <= 1
        let merit = (norm_inf(&rd) / (TOL * gnorm.max(ynorm)))
            .max(norm_inf(&rp).max(norm_inf(&re)) / (TOL * bnorm))
            .max(if nk > 0 {
                mu / (TOL * ynorm.max(bnorm))
            } else {
                0.0
            });
        if merit <= 1.0 {
            break;
        }
        if merit.is_finite() && best.as_ref().is_none_or(|b| merit < b.0) {
            best = Some((merit, d.clone(), w.clone(), s.clone(), y.clone()));
        }
        let best_merit = best.as_ref().map_or(f64::INFINITY, |b| b.0);
        // Stop: iteration limit, diverging multipliers (inconsistent
        // constraints), or roundoff taking over (the residuals grow far
        // above the best seen).
        let fail = if iterations >= MAX_ITER {
            Some(DualQpError::IterationLimit)
        } else if !merit.is_finite() || ynorm > 1e20 {
            Some(DualQpError::Infeasible)
        } else if merit > 1e6 * best_merit {
            Some(DualQpError::IterationLimit)
        } else {
            None
        };
        let mut fail = fail;
        if fail.is_none() {
            iterations += 1;
            for k in 0..nk {
                dk[k] = y[k] / s[k];
            }
            assemble(&mut mm, &dk);
            if !factor_regularized(&mut chol, &mut mm, &fixed)
                || !factor_schur(&mut chol, &mut schur, &mut schur_a, &mut minv_ae)
            {
                fail = Some(DualQpError::NotConvex);
            }
        }
        if let Some(e) = fail {
            // an iterate close to the tolerance is still the solution (to
            // ACCEPT times the tolerance)
            match best.take() {
                Some((bm, bd, bw, bs, by)) if bm <= ACCEPT => {
                    (d, w, s, y) = (bd, bw, bs, by);
                    break;
                }
                _ => return Err(e),
            }
        }
        // Newton direction for complementarity target r_c = s y - target.
        let direction = |chol: &mut SparseChol,
                         schur: &mut Cholesky,
                         rc: &[f64]|
         -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
            let mut r1: Vec<f64> = rd.iter().map(|v| -v).collect();
            for k in 0..nk {
                let t = (rc[k] + y[k] * rp[k]) / s[k];
                con_axpy(k, -t, &mut r1, true);
            }
            for j in 0..n {
                if fixed[j] {
                    r1[j] = 0.0;
                }
            }
            let r2: Vec<f64> = re.iter().map(|v| -v).collect();
            let (mut dd, mut dw) = kkt_solve(chol, schur, &minv_ae, &r1, &r2);
            let mut ds: Vec<f64> = (0..nk).map(|k| con_dot(k, &dd) + rp[k]).collect();
            let mut dy: Vec<f64> = (0..nk).map(|k| -(rc[k] + y[k] * ds[k]) / s[k]).collect();
            // Iterative refinement on the unreduced system: the reduced
            // matrix is ill-conditioned near the end (y/s over many
            // orders) and possibly regularized; only the first block
            // row and the equalities carry an error.
            for _ in 0..REFINE {
                let mut e = vec![0.0; n];
                h.mul(&dd, &mut e);
                for j in 0..n {
                    e[j] += rd[j];
                }
                for k in 0..nk {
                    con_axpy(k, -dy[k], &mut e, false);
                }
                for q in 0..ne {
                    let i = eqs[q];
                    for p in rows.ptr[i]..rows.ptr[i + 1] {
                        e[rows.col[p]] -= dw[q] * rows.val[rows.src[p]];
                    }
                }
                for j in 0..n {
                    e[j] = if fixed[j] { 0.0 } else { -e[j] };
                }
                let e2: Vec<f64> = (0..ne).map(|q| -(row_dot(eqs[q], &dd) + re[q])).collect();
                let (cd, cw) = kkt_solve(chol, schur, &minv_ae, &e, &e2);
                for j in 0..n {
                    dd[j] += cd[j];
                }
                for q in 0..ne {
                    dw[q] += cw[q];
                }
                for k in 0..nk {
                    let cs = con_dot(k, &cd);
                    ds[k] += cs;
                    dy[k] -= y[k] * cs / s[k];
                }
            }
            (dd, dw, ds, dy)
        };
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
        let (_, _, ds_a, dy_a) = direction(&mut chol, &mut schur, &rc_aff);
        let a_aff = max_step(&ds_a, &dy_a);
        let mu_aff = if nk > 0 {
            (0..nk)
                .map(|k| (s[k] + a_aff * ds_a[k]) * (y[k] + a_aff * dy_a[k]))
                .sum::<f64>()
                / nk as f64
        } else {
            0.0
        };
        let sigma = if mu > 0.0 {
            (mu_aff / mu).powi(3).min(1.0)
        } else {
            0.0
        };
        // Corrector.
        let rc: Vec<f64> = (0..nk)
            .map(|k| s[k] * y[k] + ds_a[k] * dy_a[k] - sigma * mu)
            .collect();
        let (dd, dw, ds, dy) = direction(&mut chol, &mut schur, &rc);
        let alpha = (0.995 * max_step(&ds, &dy)).min(1.0);
        for j in 0..n {
            d[j] += alpha * dd[j];
        }
        for e in 0..ne {
            w[e] += alpha * dw[e];
        }
        for k in 0..nk {
            s[k] = (s[k] + alpha * ds[k]).max(1e-300);
            y[k] = (y[k] + alpha * dy[k]).max(1e-300);
        }
    }
    if d.iter().any(|v| !v.is_finite()) {
        return Err(DualQpError::NonFinite);
    }
    // Multipliers in the SQP convention; inactive sides get zero.
    let mut lambda = vec![0.0; m];
    let mut z = vec![0.0; n];
    for k in 0..nk {
        if y[k] <= s[k] {
            continue;
        }
        match side[k] {
            Side::Row(i) => lambda[i] -= sign[k] * y[k],
            Side::Var(j) => z[j] -= sign[k] * y[k],
        }
    }
    for e in 0..ne {
        lambda[eqs[e]] -= w[e];
    }
    // Fixed variables: z_j from stationarity.
    if fixed.iter().any(|&f| f) {
        let mut r = vec![0.0; n];
        h.mul(&d, &mut r);
        for j in 0..n {
            r[j] += g[j] + z[j];
        }
        for i in 0..m {
            if lambda[i] != 0.0 {
                for p in rows.ptr[i]..rows.ptr[i + 1] {
                    r[rows.col[p]] += lambda[i] * rows.val[rows.src[p]];
                }
            }
        }
        for j in 0..n {
            if fixed[j] {
                z[j] = -r[j];
            }
        }
    }
    Ok(DualQpSol {
        d,
        lambda,
        z,
        iterations,
        active: Vec::new(),
    })
}

/// Factor `M`; when roundoff makes the (positive definite, but with
/// multipliers over slacks spanning many orders, ill-conditioned) `M` fail,
/// add `eps I` on the free variables, `eps = 1e-12 (1 + max diag)`,
/// growing by 100 up to `1e-4 (1 + max diag)`: a slightly damped Newton
/// direction, still a descent direction of the barrier problem.
fn factor_regularized(chol: &mut SparseChol, mm: &mut SpSym, fixed: &[bool]) -> bool {
    if chol.factor(&mm.val) {
        return true;
    }
    let scale = 1.0 + mm.diag_max();
    let mut eps = 1e-12 * scale;
    let mut added = 0.0;
    while eps <= 1e-4 * scale {
        for j in 0..mm.n {
            if !fixed[j] {
                let p = mm.diag_pos(j);
                mm.val[p] += eps - added;
            }
        }
        added = eps;
        if chol.factor(&mm.val) {
            return true;
        }
        eps *= 100.0;
    }
    false
}

fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, &b| a.max(b.abs()))
}

/// Solve with the dense Cholesky factor `L` of [`Cholesky`] in place.
fn chol_solve_dense(c: &Cholesky, b: &mut [f64]) {
    let n = b.len();
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= c.l[(i, k)] * b[k];
        }
        b[i] = s / c.l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= c.l[(k, i)] * b[k];
        }
        b[i] = s / c.l[(i, i)];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seeded pseudo-random numbers in [-1, 1) (the workspace's `rand`).
    struct Rng(rand::rngs::Xoshiro256PlusPlus);
    impl Rng {
        fn new(seed: u64) -> Self {
            Rng(rand::SeedableRng::seed_from_u64(seed))
        }
        fn next(&mut self) -> f64 {
            rand::RngExt::random_range(&mut self.0, -1.0..1.0)
        }
    }

    /// A random sparse convex QP: banded H, rows with 3 nonzeros (some
    /// equalities, some ranges, some one-sided), bounds on every variable
    /// and one fixed variable.
    #[allow(clippy::type_complexity)]
    fn random_qp(
        seed: u64,
        n: usize,
        m: usize,
    ) -> (
        SpSym,
        Vec<f64>,
        (Vec<usize>, Vec<usize>, Vec<usize>, Vec<f64>),
        Vec<f64>,
        Vec<f64>,
        Vec<f64>,
        Vec<f64>,
    ) {
        let mut r = Rng::new(seed);
        let mut h = SpSym::pattern(n, (1..n).map(|j| (j - 1, j)));
        for j in 0..n {
            let p = h.diag_pos(j);
            h.val[p] = 3.0 + r.next();
            if j > 0 {
                let q = h.find(j - 1, j).unwrap();
                h.val[q] = 0.5 * r.next();
            }
        }
        let g: Vec<f64> = (0..n).map(|_| 2.0 * r.next()).collect();
        let (mut ptr, mut col, mut src, mut val) = (vec![0], Vec::new(), Vec::new(), Vec::new());
        let (mut lo, mut hi) = (Vec::new(), Vec::new());
        for i in 0..m {
            let mut cols: Vec<usize> = (0..3)
                .map(|k| (i * 7 + k * 5 + (r.next().abs() * 3.0) as usize) % n)
                .collect();
            cols.sort_unstable();
            cols.dedup();
            for c in cols {
                col.push(c);
                src.push(val.len());
                val.push(r.next());
            }
            ptr.push(col.len());
            let b = 0.1 * r.next();
            match i % 4 {
                0 if i < 8 => {
                    lo.push(b);
                    hi.push(b);
                }
                1 => {
                    lo.push(b - 0.2);
                    hi.push(b + 0.1);
                }
                2 => {
                    lo.push(b);
                    hi.push(f64::INFINITY);
                }
                _ => {
                    lo.push(f64::NEG_INFINITY);
                    hi.push(b);
                }
            }
        }
        let mut dl = vec![-0.4; n];
        let mut du = vec![0.5; n];
        dl[n / 2] = 0.0;
        du[n / 2] = 0.0;
        (h, g, (ptr, col, src, val), lo, hi, dl, du)
    }

    #[test]
    fn matches_the_dual_active_set_method() {
        let mut solved = 0;
        for seed in 1..=40 {
            let (n, m) = (14, 24);
            let (h, g, (ptr, col, src, val), lo, hi, dl, du) = random_qp(seed, n, m);
            let rows = Rows {
                ptr: &ptr,
                col: &col,
                src: &src,
                val: &val,
                lo: &lo,
                hi: &hi,
            };
            let all: Vec<usize> = (0..m).collect();
            let a = solve(&h, &g, &rows, &all, &dl, &du);
            let b = crate::dual_qp::solve(&h.to_dense(), &g, &rows, &dl, &du, &[]);
            let (a, b) = match (a, b) {
                (Ok(a), Ok(b)) => (a, b),
                (Err(_), Err(DualQpError::Infeasible)) => continue,
                (a, b) => panic!("seed {seed}: IPM {a:?}, dual active set {b:?}"),
            };
            solved += 1;
            for j in 0..n {
                assert!(
                    (a.d[j] - b.d[j]).abs() < 1e-5,
                    "seed {seed} d: {:?} vs {:?}",
                    a.d,
                    b.d
                );
                assert!(
                    (a.z[j] - b.z[j]).abs() < 1e-4,
                    "seed {seed} z: {:?} vs {:?}",
                    a.z,
                    b.z
                );
            }
            for i in 0..m {
                assert!(
                    (a.lambda[i] - b.lambda[i]).abs() < 1e-4,
                    "seed {seed} lambda {i}: {} vs {}",
                    a.lambda[i],
                    b.lambda[i]
                );
            }
            // Inactive sides have exactly zero multipliers.
            for i in 0..m {
                let v: f64 = (ptr[i]..ptr[i + 1])
                    .map(|p| val[src[p]] * a.d[col[p]])
                    .sum();
                if v > lo[i] + 1e-6 && v < hi[i] - 1e-6 {
                    assert_eq!(a.lambda[i], 0.0);
                }
            }
            // Bit-identical on a second run.
            let a2 = solve(&h, &g, &rows, &all, &dl, &du).unwrap();
            assert_eq!(
                a.d.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                a2.d.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
        }
        assert!(solved >= 6, "only {solved} feasible random QPs");
    }

    #[test]
    fn inconsistent_rows_are_reported() {
        // d_0 >= 1 and d_0 <= -1.
        let h = {
            let mut h = SpSym::pattern(2, []);
            h.shift(1.0);
            h
        };
        let (ptr, col, src, val) = (vec![0, 1, 2], vec![0, 0], vec![0, 1], vec![1.0, 1.0]);
        let (lo, hi) = (vec![1.0, f64::NEG_INFINITY], vec![f64::INFINITY, -1.0]);
        let rows = Rows {
            ptr: &ptr,
            col: &col,
            src: &src,
            val: &val,
            lo: &lo,
            hi: &hi,
        };
        let inf = vec![f64::INFINITY; 2];
        let ninf = vec![f64::NEG_INFINITY; 2];
        let r = solve(&h, &[0.0, 0.0], &rows, &[0, 1], &ninf, &inf);
        assert!(r.is_err(), "{r:?}");
    }
}
