//! The linearized rows: row-wise access to the COO Jacobian, violations,
//! and which rows enter a QP (screening by reach, row generation).

use super::observe::Event;
use super::options::SPARSE_MAX_RADIUS;
use super::qp::QpSol;
use super::SqpRun;
use crate::eval::norm_inf;

// ---------------------------------------------------------------------------
// Row-wise access to the COO Jacobian.

pub(super) struct Csr {
    pub(super) ptr: Vec<usize>,
    pub(super) col: Vec<usize>,
    /// Index of each entry in the COO value array.
    pub(super) src: Vec<usize>,
}

impl Csr {
    pub(super) fn new(m: usize, rows: &[usize], cols: &[usize]) -> Self {
        let mut count = vec![0usize; m + 1];
        for &r in rows {
            count[r + 1] += 1;
        }
        for i in 0..m {
            count[i + 1] += count[i];
        }
        let ptr = count.clone();
        let mut next = count;
        let mut col = vec![0; rows.len()];
        let mut src = vec![0; rows.len()];
        for (k, &r) in rows.iter().enumerate() {
            let p = next[r];
            col[p] = cols[k];
            src[p] = k;
            next[r] += 1;
        }
        Csr { ptr, col, src }
    }
    pub(super) fn row_dot(&self, i: usize, vals: &[f64], d: &[f64]) -> f64 {
        let mut s = 0.0;
        for p in self.ptr[i]..self.ptr[i + 1] {
            s += vals[self.src[p]] * d[self.col[p]];
        }
        s
    }
    pub(super) fn row_norm1(&self, i: usize, vals: &[f64]) -> f64 {
        (self.ptr[i]..self.ptr[i + 1])
            .map(|p| vals[self.src[p]].abs())
            .sum()
    }
}

/// Whether row `i` of the Jacobian values `jac` (constant `ci`, bounds
/// `lo`, `hi`) is an equality, is violated, or lies within reach of a step
/// `|d|_inf <= radius`: a row farther than `|a_i|_1 radius` from its bounds
/// stays strictly inside them for every such step.
pub(super) fn within_reach(
    csr: &Csr,
    jac: &[f64],
    i: usize,
    ci: f64,
    (lo, hi): (f64, f64),
    radius: f64,
) -> bool {
    !radius.is_finite()
        || is_eq(lo, hi)
        || row_viol(ci, lo, hi) > 0.0
        || (ci - lo).min(hi - ci) <= csr.row_norm1(i, jac) * radius
}

/// `out = J' lambda` (dense).
pub(super) fn jt_mul(
    rows: &[usize],
    cols: &[usize],
    vals: &[f64],
    lambda: &[f64],
    out: &mut [f64],
) {
    out.fill(0.0);
    for k in 0..vals.len() {
        out[cols[k]] += vals[k] * lambda[rows[k]];
    }
}

/// Violation of one row value against its bounds.
#[inline]
pub(super) fn row_viol(v: f64, lo: f64, hi: f64) -> f64 {
    if v.is_nan() {
        return f64::INFINITY;
    }
    (lo - v).max(0.0) + (v - hi).max(0.0)
}

// ---------------------------------------------------------------------------
// Dense symmetric positive-definiteness test (Cholesky).

/// An equality row (`lo == hi`).
pub(super) fn is_eq(lo: f64, hi: f64) -> bool {
    lo == hi
}

impl SqpRun<'_> {
    pub(super) fn viol_l1(&self, c: &[f64]) -> f64 {
        let (gl, gu) = self.nlp.con_bounds();
        (0..self.m).map(|i| row_viol(c[i], gl[i], gu[i])).sum()
    }

    /// `J' lambda` at the current point.
    pub(super) fn jt_times(&self, lambda: &[f64]) -> Vec<f64> {
        let js = self.nlp.jacobian_structure();
        let mut r = vec![0.0; self.n];
        jt_mul(&js.rows, &js.cols, &self.jac, lambda, &mut r);
        r
    }

    /// Rows entering the QP. The sparse path always screens (its row
    /// generation makes the result the full QP's),  with a radius of at
    /// most [`SPARSE_MAX_RADIUS`].
    pub(super) fn select_rows(&self, sparse: bool) -> Vec<usize> {
        let (gl, gu) = self.nlp.con_bounds();
        let radius = if sparse {
            self.radius.min(SPARSE_MAX_RADIUS)
        } else {
            self.radius
        };
        let screening = self.opts.screening || sparse;
        // Interior-point multipliers of inactive rows are tiny, not zero.
        let lam_thresh = 1e-6 * norm_inf(&self.lambda).max(1.0);
        let mut rows = Vec::new();
        for i in 0..self.m {
            let (lo, hi) = (gl[i], gu[i]);
            if !lo.is_finite() && !hi.is_finite() {
                continue;
            }
            let take = !screening
                || self.lambda[i].abs() > lam_thresh
                || within_reach(&self.csr, &self.jac, i, self.c[i], (lo, hi), radius);
            if take {
                rows.push(i);
            }
        }
        rows
    }

    /// Keep of `rows` those within reach of the elastic QP's step box
    /// `|d|_inf <= radius` ([`within_reach`], with a margin of 1 %):
    /// the others can be neither active nor violated, and leaving them out
    /// changes nothing of the QP's solution but its cost. The rows dropped
    /// are unmarked in `in_qp` (the row generation checks them as usual).
    /// (docs/solvers.md, "Within-reach trimming").
    pub(super) fn keep_within_box(
        &self,
        rows: &mut Vec<usize>,
        in_qp: &mut [bool],
        c: &[f64],
        radius: f64,
    ) {
        if !radius.is_finite() {
            return;
        }
        let (gl, gu) = self.nlp.con_bounds();
        rows.retain(|&i| {
            let keep = within_reach(&self.csr, &self.jac, i, c[i], (gl[i], gu[i]), 1.01 * radius);
            in_qp[i] = keep;
            keep
        });
    }

    /// Mark the rows outside the QP (`in_qp` false) that the linearized
    /// step `d` violates; their number.
    pub(super) fn add_violated(
        &self,
        in_qp: &mut [bool],
        gl: &[f64],
        gu: &[f64],
        c: &[f64],
        d: &[f64],
    ) -> usize {
        let mut added = 0;
        for i in 0..self.m {
            if in_qp[i] || (!gl[i].is_finite() && !gu[i].is_finite()) {
                continue;
            }
            let v = c[i] + self.csr.row_dot(i, &self.jac, d);
            let tol = 1e-12 * (1.0 + v.abs());
            if row_viol(v, gl[i], gu[i]) > tol {
                in_qp[i] = true;
                added += 1;
            }
        }
        if added > 0 {
            self.emit(Event::RowsAdded(added));
        }
        added
    }

    /// Solve a QP over `rows` by `solve` (called with the rows and their
    /// marks in a full-length mask; it may drop rows from both), adding the
    /// omitted rows its linearized step violates and solving again until
    /// none is: the step is then the full QP's.
    pub(super) fn with_row_generation<E>(
        &self,
        rows: &mut Vec<usize>,
        c: &[f64],
        mut solve: impl FnMut(&mut Vec<usize>, &mut [bool]) -> Result<QpSol, E>,
    ) -> Result<QpSol, E> {
        let (gl, gu) = self.nlp.con_bounds();
        let mut in_qp = vec![false; self.m];
        for &i in rows.iter() {
            in_qp[i] = true;
        }
        loop {
            let sol = solve(rows, &mut in_qp)?;
            if self.add_violated(&mut in_qp, gl, gu, c, &sol.d) == 0 {
                return Ok(sol);
            }
            rows.clear();
            rows.extend((0..self.m).filter(|&i| in_qp[i]));
        }
    }
}
