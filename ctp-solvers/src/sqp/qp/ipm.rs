//! The plain QP by the sparse primal-dual interior-point method of
//! [`crate::ipm_qp`] over screened rows (the caller's row generation adds
//! the omitted rows its step violates): the dense path's cold QP (no
//! active set to start from), the sparse path's plain QP with
//! `sparse_qp = ipm`, and every plain QP of `qp = ipm`.

use super::{rows_of, step_bounds, true_bound_multipliers, QpData, QpSol};
use crate::dual_qp::DualQpError;
use crate::sparse::SpSym;
use crate::sqp::hessian::Model;

/// The plain QP over `rows` by the interior-point method (a sparse model;
/// a dense one is taken on its nonzero pattern). An error when it fails.
pub(in crate::sqp) fn solve(q: &QpData<'_>, rows: &[usize]) -> Result<QpSol, DualQpError> {
    let Model::Sparse(h) = q.h else {
        return Err(DualQpError::NotConvex);
    };
    let (lo, hi) = (q.row_lo(), q.row_hi());
    let (dl, du) = step_bounds(q);
    let qrows = rows_of(q, &lo, &hi);
    let sol = crate::ipm_qp::solve(h, q.grad, &qrows, rows, &dl, &du)?;
    let z = true_bound_multipliers(q, sol.z);
    Ok(q.step(&sol.d, rows.iter().copied(), sol.lambda, z, sol.iterations))
}

/// The dense model `h` on its nonzero pattern (upper triangle), for the
/// interior-point method.
pub(in crate::sqp) fn sparse_of(h: &[f64], n: usize) -> Model {
    let nz = (0..n).flat_map(|c| (0..=c).map(move |r| (r, c)));
    let mut sp = SpSym::pattern(n, nz.filter(|&(r, c)| h[r * n + c] != 0.0));
    for c in 0..n {
        for p in sp.col_ptr[c]..sp.col_ptr[c + 1] {
            sp.val[p] = h[sp.row_idx[p] * n + c];
        }
    }
    Model::Sparse(sp)
}
