//! Dense Cholesky for the SQP's Hessian model (faer, sequential: the result
//! is the same bit for bit run after run).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::{Mat, MatRef, Par, Side};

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

/// Make the dense symmetric `h` (row-major `n x n`) positive definite by
/// raising its eigenvalues below `floor` to `max(|lambda|, floor)`, in the
/// eigenvectors' directions only: every other direction keeps its exact
/// curvature, where a diagonal shift `delta I` perturbs all of them.
/// The eigendecompositions (faer, sequential) are per connected block of
/// the nonzero pattern (the SQP's Hessian is block diagonal per aircraft
/// but for the pairs with active separation rows), and only for blocks
/// whose Cholesky fails. Returns the number of eigenvalues raised and the
/// largest amount added (0 when `h` was positive definite).
pub fn modify_eigen(h: &mut [f64], n: usize, floor: f64) -> (usize, f64) {
    assert_eq!(h.len(), n * n);
    // connected blocks of the nonzeros
    let blocks = connected_blocks(
        n,
        (0..n)
            .flat_map(|r| (r + 1..n).map(move |c| (r, c)))
            .filter(|&(r, c)| h[r * n + c] != 0.0 || h[c * n + r] != 0.0),
    );
    let (mut count, mut added) = (0usize, 0.0f64);
    for idx in &blocks {
        let k = idx.len();
        // the block, row-major
        let mut a: Vec<f64> = (0..k * k).map(|p| h[idx[p / k] * n + idx[p % k]]).collect();
        let (c, add) = modify_block(&mut a, k, floor);
        if c == 0 {
            continue;
        }
        count += c;
        added = added.max(add);
        for (i, &gi) in idx.iter().enumerate() {
            for (j, &gj) in idx.iter().enumerate() {
                h[gi * n + gj] = a[i * k + j];
            }
        }
    }
    (count, added)
}

/// The connected blocks of a symmetric pattern on `n` variables (each
/// sorted; in order of their smallest variable).
pub fn connected_blocks(
    n: usize,
    entries: impl IntoIterator<Item = (usize, usize)>,
) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for (r, c) in entries {
        let (a, b) = (root(&mut parent, r), root(&mut parent, c));
        if a != b {
            parent[a.max(b)] = a.min(b);
        }
    }
    let mut blocks: Vec<Vec<usize>> = Vec::new();
    let mut block_of = vec![usize::MAX; n];
    for i in 0..n {
        let r = root(&mut parent, i);
        if block_of[r] == usize::MAX {
            block_of[r] = blocks.len();
            blocks.push(Vec::new());
        }
        blocks[block_of[r]].push(i);
    }
    blocks
}

/// One block of [`modify_eigen`]: the dense symmetric `a` (row-major
/// `k x k`, both triangles) is left as it is if its Cholesky has every
/// pivot above `floor`; otherwise its eigenvalues
/// below `floor` are raised to `max(|lambda|, floor)` along their
/// eigenvectors (faer, sequential), and `a` is made exactly symmetric.
/// Returns the number of eigenvalues raised and the largest amount added.
fn modify_block(a: &mut [f64], k: usize, floor: f64) -> (usize, f64) {
    assert_eq!(a.len(), k * k);
    if Cholesky::new(k).factor(a, 0.0, floor) {
        return (0, 0.0);
    }
    let (mut count, mut added) = (0usize, 0.0f64);
    let Ok(e) = MatRef::from_row_major_slice(a, k, k).self_adjoint_eigen(Side::Lower) else {
        // (no convergence: a shift of the block by its most negative
        // Gershgorin bound instead)
        let shift = (0..k)
            .map(|i| {
                let off: f64 = (0..k).filter(|&j| j != i).map(|j| a[i * k + j].abs()).sum();
                floor - (a[i * k + i] - off)
            })
            .fold(0.0f64, f64::max);
        for i in 0..k {
            a[i * k + i] += shift;
        }
        return (k, shift);
    };
    let (u, lam) = (e.U(), e.S());
    for q in 0..k {
        let l = lam[q];
        if l >= floor {
            break; // ascending
        }
        let add = l.abs().max(floor) - l;
        count += 1;
        added = added.max(add);
        for i in 0..k {
            let ui = add * u[(i, q)];
            for j in 0..k {
                a[i * k + j] += ui * u[(j, q)];
            }
        }
    }
    // exact symmetry (the rank-one terms are symmetric up to roundoff)
    for r in 0..k {
        for c in r + 1..k {
            let v = 0.5 * (a[r * k + c] + a[c * k + r]);
            a[r * k + c] = v;
            a[c * k + r] = v;
        }
    }
    (count, added)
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

    #[test]
    fn eigen_modification_keeps_positive_directions() {
        // two blocks: [[1, 2], [2, 1]] (eigenvalues 3, -1) and [4]
        let mut h = vec![1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 4.0];
        let (count, added) = modify_eigen(&mut h, 3, 1e-8);
        assert_eq!(count, 1);
        assert!((added - 2.0).abs() < 1e-12);
        // -1 becomes 1 along (1, -1)/sqrt 2: [[2, 1], [1, 2]]; 4 untouched
        let want = [2.0, 1.0, 0.0, 1.0, 2.0, 0.0, 0.0, 0.0, 4.0];
        for (a, b) in h.iter().zip(&want) {
            assert!((a - b).abs() < 1e-12, "{h:?}");
        }
        // positive definite input: unchanged
        let mut p = want.to_vec();
        assert_eq!(modify_eigen(&mut p, 3, 1e-8), (0, 0.0));
        assert_eq!(p, want.to_vec());
    }
}
