//! Dense Cholesky for the SQP's Hessian model (faer, sequential: the result
//! is the same bit for bit run after run).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::{Mat, Par};

/// A reusable `L L'` factorization of a dense symmetric `n x n` matrix.
pub struct Cholesky {
    /// `L` in the lower triangle (column-major; the upper part is stale).
    pub l: Mat<f64>,
    buf: MemBuffer,
}

impl Cholesky {
    pub fn new(n: usize) -> Self {
        Cholesky {
            l: Mat::zeros(n, n),
            buf: MemBuffer::new(cholesky_in_place_scratch::<f64>(
                n,
                Par::Seq,
                Default::default(),
            )),
        }
    }

    pub fn dim(&self) -> usize {
        self.l.nrows()
    }

    /// Factor `a + delta I` (`a` row-major and symmetric; only its lower
    /// triangle is read). Success needs every pivot `L_jj^2` above
    /// `min_pivot`.
    pub fn factor(&mut self, a: &[f64], delta: f64, min_pivot: f64) -> bool {
        let n = self.dim();
        if a.len() != n * n {
            return false;
        }
        for j in 0..n {
            for i in j..n {
                // element (i, j) of the lower triangle, row-major in `a`
                self.l[(i, j)] = a[i * n + j];
            }
            self.l[(j, j)] += delta;
        }
        let stack = MemStack::new(&mut self.buf);
        let ok = cholesky_in_place(
            self.l.as_mut(),
            Default::default(),
            Par::Seq,
            stack,
            Default::default(),
        )
        .is_ok();
        ok && (0..n).all(|j| {
            let p = self.l[(j, j)] * self.l[(j, j)];
            p > min_pivot && p.is_finite()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factors_and_rejects() {
        let a = [4.0, 2.0, 0.0, 2.0, 5.0, 1.0, 0.0, 1.0, 3.0];
        let mut c = Cholesky::new(3);
        assert!(c.factor(&a, 0.0, 1e-12));
        // L L' = A
        for i in 0..3 {
            for j in 0..3 {
                let s: f64 = (0..=i.min(j)).map(|k| c.l[(i, k)] * c.l[(j, k)]).sum();
                assert!((s - a[i * 3 + j]).abs() < 1e-12);
            }
        }
        let b = [1.0, 2.0, 2.0, 1.0];
        let mut c2 = Cholesky::new(2);
        assert!(!c2.factor(&b, 0.0, 1e-12));
        assert!(c2.factor(&b, 1.5, 1e-12));
        assert!(!c2.factor(&[1.0, 0.0, 0.0, f64::NAN], 0.0, 1e-12));
    }
}
