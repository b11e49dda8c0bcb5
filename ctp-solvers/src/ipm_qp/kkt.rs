//! The reduced KKT system of the interior-point QP ([`super`]): the
//! sparse `M = H + C' D C` with its sparse Cholesky factor (symbolic
//! analysis once per solve, a regularized refactorization when roundoff
//! makes it fail) and the equalities' dense Schur complement
//! `A_E M^{-1} A_E'`.

// Index-coupled loops over constraints, columns and Schur entries.
#![allow(clippy::needless_range_loop)]

use super::{Qp, Side};
use crate::dense::Cholesky;
use crate::dual_qp::DualQpError;
use crate::sparse::{SpSym, SparseChol};

/// The reduced KKT system: `M = H + C' D C` (sparse; fixed columns
/// identity) with its sparse Cholesky factor, and the equalities' Schur
/// complement `A_E M^{-1} A_E'` with its dense factor.
pub(super) struct Kkt {
    mm: SpSym,
    /// Position in `mm` of each entry of `H`.
    h_pos: Vec<usize>,
    /// Clique positions in `mm` per inequality side (row sides only;
    /// `usize::MAX` for fixed columns), side `k`'s from `clique_start[k]`.
    clique_start: Vec<usize>,
    clique: Vec<usize>,
    chol: SparseChol,
    /// `M^{-1} A_E'`, column-major `n x ne`.
    minv_ae: Vec<f64>,
    schur_a: Vec<f64>,
    schur: Cholesky,
}

impl Kkt {
    /// The pattern of `M` (`H`, the cliques of the inequality rows, the
    /// diagonal), the positions in it, its symbolic analysis.
    pub(super) fn new(q: &Qp<'_>) -> Result<Self, DualQpError> {
        let (h, rows, n, nk, ne) = (q.h, q.rows, q.n, q.nk(), q.ne());
        let fixed = &q.fixed;
        let mut pat: Vec<(usize, usize)> = Vec::new();
        for c in 0..n {
            for p in h.col_ptr[c]..h.col_ptr[c + 1] {
                pat.push((h.row_idx[p], c));
            }
        }
        let mut last_row = usize::MAX;
        for k in 0..nk {
            if let Side::Row(i) = q.side[k] {
                if i == last_row {
                    continue;
                }
                last_row = i;
                for p in rows.ptr[i]..rows.ptr[i + 1] {
                    for r in p..rows.ptr[i + 1] {
                        let (a, c) = (rows.col[p], rows.col[r]);
                        if !fixed[a] && !fixed[c] {
                            pat.push((a, c));
                        }
                    }
                }
            }
        }
        let mm = SpSym::pattern(n, pat);
        let h_pos: Vec<usize> = (0..n)
            .flat_map(|c| (h.col_ptr[c]..h.col_ptr[c + 1]).map(move |p| (p, c)))
            .map(|(p, c)| mm.find(h.row_idx[p], c).expect("in pattern"))
            .collect();
        let mut clique_start = vec![0usize; nk + 1];
        let mut clique: Vec<usize> = Vec::new();
        for k in 0..nk {
            if let Side::Row(i) = q.side[k] {
                for p in rows.ptr[i]..rows.ptr[i + 1] {
                    for r in p..rows.ptr[i + 1] {
                        let (a, c) = (rows.col[p], rows.col[r]);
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
        let chol = SparseChol::analyze(&mm).map_err(|_| DualQpError::NotConvex)?;
        Ok(Kkt {
            mm,
            h_pos,
            clique_start,
            clique,
            chol,
            minv_ae: vec![0.0; n * ne],
            schur_a: vec![0.0; ne * ne],
            schur: Cholesky::new(ne),
        })
    }

    /// `M = H + C' D C` with `D = diag(dk)` (fixed columns: identity).
    pub(super) fn assemble(&mut self, q: &Qp<'_>, dk: &[f64]) {
        let (rows, n) = (q.rows, q.n);
        let mm = &mut self.mm;
        mm.val.fill(0.0);
        for (r, &p) in self.h_pos.iter().enumerate() {
            mm.val[p] += q.h.val[r];
        }
        for k in 0..q.nk() {
            match q.side[k] {
                Side::Row(i) => {
                    let mut e = self.clique_start[k];
                    for p in rows.ptr[i]..rows.ptr[i + 1] {
                        let vp = rows.val[rows.src[p]];
                        for r in p..rows.ptr[i + 1] {
                            let pos = self.clique[e];
                            e += 1;
                            if pos == usize::MAX {
                                continue;
                            }
                            let vq = rows.val[rows.src[r]];
                            // an off-diagonal clique entry (p != r) stands
                            // for both (a, c) and (c, a): once in the upper
                            // triangle; a repeated column is a diagonal
                            // entry hit twice
                            let same = rows.col[p] == rows.col[r];
                            let f = if p != r && same { 2.0 } else { 1.0 };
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
            if q.fixed[j] {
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
                if r != c && q.fixed[r] {
                    mm.val[p] = 0.0;
                }
            }
        }
    }

    /// Factor `M` ([`factor_regularized`]).
    pub(super) fn factor(&mut self, q: &Qp<'_>) -> bool {
        factor_regularized(&mut self.chol, &mut self.mm, &q.fixed)
    }

    /// `M^{-1} A_E'` and the factor of the Schur complement `A_E M^{-1}
    /// A_E'` (with a small shift on dependent or nearly dependent
    /// equalities); false when no shift up to `1e-4` of its diagonal works.
    pub(super) fn factor_schur(&mut self, q: &Qp<'_>) -> bool {
        let (n, ne, ae) = (q.n, q.ne(), &q.ae);
        let (minv_ae, schur_a) = (&mut self.minv_ae, &mut self.schur_a);
        minv_ae.fill(0.0);
        for e in 0..ne {
            for &(c, v) in &ae[e] {
                minv_ae[e * n + c] += v;
            }
        }
        self.chol.solve_many(minv_ae, ne);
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
            if self.schur.factor(schur_a, eps, floor) {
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
    }

    /// Solve `[M -A_E'; A_E 0] [dd; dw] = [r1; r2]` (fixed components of
    /// `r1` must be zero).
    pub(super) fn solve(&mut self, q: &Qp<'_>, r1: &[f64], r2: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (n, ne) = (q.n, q.ne());
        let mut dd = r1.to_vec();
        self.chol.solve(&mut dd);
        if ne == 0 {
            return (dd, Vec::new());
        }
        // S dw = r2 - A_E M^{-1} r1
        let mut rhs: Vec<f64> = (0..ne).map(|e| r2[e] - sp_dot(&q.ae[e], &dd)).collect();
        chol_solve_dense(&self.schur, &mut rhs);
        for e in 0..ne {
            for (x, v) in dd.iter_mut().zip(&self.minv_ae[e * n..e * n + n]) {
                *x += rhs[e] * v;
            }
        }
        (dd, rhs)
    }
}

/// `a'x` for a sparse `a`.
fn sp_dot(a: &[(usize, f64)], x: &[f64]) -> f64 {
    a.iter().map(|&(c, v)| v * x[c]).sum()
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
