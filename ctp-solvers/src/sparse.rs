//! Sparse symmetric linear algebra for the SQP (faer's sparse Cholesky,
//! sequential: bit-identical results run after run).
//!
//! * [`SpSym`]: a symmetric matrix stored as its upper triangle in
//!   compressed columns (rows sorted within a column, the diagonal always
//!   present and last in its column).
//! * [`SparseChol`]: the symbolic analysis (AMD ordering) of one pattern,
//!   reused for every numeric `L L'` factorization of matrices with that
//!   pattern; a failed factorization means "not numerically positive
//!   definite" (the SQP's inertia test).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// Upper triangle of a symmetric `n x n` matrix in compressed columns.
#[derive(Clone, Debug, Default)]
pub struct SpSym {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
    pub val: Vec<f64>,
}

impl SpSym {
    /// The pattern of the entries `(r, c)` (either triangle; mapped to the
    /// upper one), plus the whole diagonal, with zero values.
    pub fn pattern(n: usize, entries: impl IntoIterator<Item = (usize, usize)>) -> Self {
        let mut e: Vec<(usize, usize)> = entries
            .into_iter()
            .map(|(r, c)| (c.max(r), c.min(r)))
            .chain((0..n).map(|j| (j, j)))
            .collect();
        e.sort_unstable();
        e.dedup();
        let mut col_ptr = vec![0usize; n + 1];
        for &(c, _) in &e {
            col_ptr[c + 1] += 1;
        }
        for j in 0..n {
            col_ptr[j + 1] += col_ptr[j];
        }
        let row_idx = e.iter().map(|&(_, r)| r).collect();
        SpSym {
            n,
            col_ptr,
            row_idx,
            val: vec![0.0; e.len()],
        }
    }

    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Position of entry `(r, c)` (either triangle), if in the pattern.
    pub fn find(&self, r: usize, c: usize) -> Option<usize> {
        let (r, c) = (r.min(c), r.max(c));
        let (a, b) = (self.col_ptr[c], self.col_ptr[c + 1]);
        self.row_idx[a..b].binary_search(&r).ok().map(|k| a + k)
    }

    /// Position of the diagonal entry of column `j`.
    #[inline]
    pub fn diag_pos(&self, j: usize) -> usize {
        self.col_ptr[j + 1] - 1
    }

    /// Add `delta` to every diagonal entry.
    pub fn shift(&mut self, delta: f64) {
        for j in 0..self.n {
            let p = self.diag_pos(j);
            self.val[p] += delta;
        }
    }

    /// Largest absolute diagonal entry.
    pub fn diag_max(&self) -> f64 {
        (0..self.n)
            .map(|j| self.val[self.diag_pos(j)].abs())
            .fold(0.0, f64::max)
    }

    /// `out = A x`.
    pub fn mul(&self, x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for c in 0..self.n {
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                let (r, v) = (self.row_idx[p], self.val[p]);
                out[r] += v * x[c];
                if r != c {
                    out[c] += v * x[r];
                }
            }
        }
    }

    /// `x' A x`.
    pub fn quad(&self, x: &[f64]) -> f64 {
        let mut s = 0.0;
        for c in 0..self.n {
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                let (r, v) = (self.row_idx[p], self.val[p]);
                s += if r == c {
                    v * x[c] * x[c]
                } else {
                    2.0 * v * x[r] * x[c]
                };
            }
        }
        s
    }

    /// The dense row-major copy.
    pub fn to_dense(&self) -> Vec<f64> {
        let n = self.n;
        let mut a = vec![0.0; n * n];
        for c in 0..n {
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                let r = self.row_idx[p];
                a[r * n + c] += self.val[p];
                if r != c {
                    a[c * n + r] += self.val[p];
                }
            }
        }
        a
    }
}

/// Symbolic analysis of one [`SpSym`] pattern and a numeric `L L'`.
pub struct SparseChol {
    symbolic: SymbolicCholesky<usize>,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    l: Vec<f64>,
    factor_buf: MemBuffer,
    solve_buf: MemBuffer,
    /// Right-hand sides `solve_buf` has room for.
    solve_cols: usize,
    ok: bool,
}

impl SparseChol {
    /// Analyse the pattern of `a` (AMD ordering).
    pub fn analyze(a: &SpSym) -> Result<Self, String> {
        let sym = SymbolicSparseColMatRef::new_checked(a.n, a.n, &a.col_ptr, None, &a.row_idx);
        let symbolic = factorize_symbolic_cholesky(
            sym,
            Side::Upper,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| format!("sparse symbolic Cholesky: {e:?}"))?;
        let factor_buf = MemBuffer::new(
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        );
        let solve_buf = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        let l = vec![0.0; symbolic.len_val()];
        Ok(SparseChol {
            symbolic,
            col_ptr: a.col_ptr.clone(),
            row_idx: a.row_idx.clone(),
            l,
            factor_buf,
            solve_buf,
            solve_cols: 1,
            ok: false,
        })
    }

    /// Stored values of `L`.
    pub fn len_l(&self) -> usize {
        self.l.len()
    }

    /// Whether `a` has the analysed pattern.
    pub fn matches(&self, a: &SpSym) -> bool {
        self.col_ptr == a.col_ptr && self.row_idx == a.row_idx
    }

    /// Factor `vals` (values on the analysed pattern). `false` when the
    /// matrix is not numerically positive definite (or not finite).
    pub fn factor(&mut self, vals: &[f64]) -> bool {
        self.ok = false;
        if vals.len() != self.row_idx.len() || vals.iter().any(|v| !v.is_finite()) {
            return false;
        }
        let n = self.col_ptr.len() - 1;
        let sym = SymbolicSparseColMatRef::new_checked(n, n, &self.col_ptr, None, &self.row_idx);
        let a = SparseColMatRef::new(sym, vals);
        let stack = MemStack::new(&mut self.factor_buf);
        let res = self.symbolic.factorize_numeric_llt(
            &mut self.l,
            a,
            Side::Upper,
            LltRegularization::default(),
            Par::Seq,
            stack,
            Default::default(),
        );
        self.ok = res.is_ok() && self.l.iter().all(|v| v.is_finite());
        self.ok
    }

    /// Solve `A x = b` in place with the last successful factorization.
    pub fn solve(&mut self, b: &mut [f64]) {
        self.solve_many(b, 1);
    }

    /// Solve `A X = B` in place for `k` right-hand sides (`b` column-major,
    /// `n x k`).
    pub fn solve_many(&mut self, b: &mut [f64], k: usize) {
        assert!(self.ok, "solve without a factorization");
        if k == 0 {
            return;
        }
        let n = self.col_ptr.len() - 1;
        assert_eq!(b.len(), n * k);
        if k > self.solve_cols {
            self.solve_buf =
                MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(k, Par::Seq));
            self.solve_cols = k;
        }
        let llt = LltRef::new(&self.symbolic, &self.l);
        let rhs = MatMut::from_column_major_slice_mut(b, n, k);
        let stack = MemStack::new(&mut self.solve_buf);
        llt.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, stack);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factors_solves_and_rejects() {
        // [[4, 1, 0], [1, 3, 1], [0, 1, 2]]
        let mut a = SpSym::pattern(3, [(0, 1), (2, 1)]);
        for (r, c, v) in [
            (0, 0, 4.0),
            (0, 1, 1.0),
            (1, 1, 3.0),
            (1, 2, 1.0),
            (2, 2, 2.0),
        ] {
            let p = a.find(r, c).unwrap();
            a.val[p] = v;
        }
        assert_eq!(a.find(0, 2), None);
        let mut ch = SparseChol::analyze(&a).unwrap();
        assert!(ch.matches(&a));
        assert!(ch.factor(&a.val));
        let x = [1.0, -2.0, 0.5];
        let mut b = vec![0.0; 3];
        a.mul(&x, &mut b);
        assert!((a.quad(&x) - b.iter().zip(&x).map(|(p, q)| p * q).sum::<f64>()).abs() < 1e-12);
        ch.solve(&mut b);
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-12, "{b:?}");
        }
        let dense = a.to_dense();
        assert_eq!(dense[1], 1.0);
        assert_eq!(dense[3], 1.0);
        // Indefinite: diagonal 1, 1, 1 with off-diagonal 2 in (0, 1).
        let mut b2 = a.clone();
        b2.val.fill(0.0);
        b2.shift(1.0);
        let p = b2.find(1, 0).unwrap();
        b2.val[p] = 2.0;
        assert!(!ch.factor(&b2.val));
        b2.shift(1.5);
        assert!(ch.factor(&b2.val));
        let mut nan = a.val.clone();
        nan[0] = f64::NAN;
        assert!(!ch.factor(&nan));
    }
}
