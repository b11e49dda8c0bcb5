//! Dense Cholesky for the SQP's Hessian model (faer, sequential: the result
//! is the same bit for bit run after run).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::{Mat, MatRef, Par, Side};

mod reduced;
pub use reduced::{modify_reduced, ReducedPart};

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
    let blocks = pattern_blocks(h, n);
    let (mut count, mut added) = (0usize, 0.0f64);
    for idx in &blocks {
        let mut a = gather_block(h, n, idx);
        let (c, add) = modify_block(&mut a, idx.len(), floor);
        if c == 0 {
            continue;
        }
        count += c;
        added = added.max(add);
        scatter_block(h, n, idx, &a, |_, v| v);
    }
    (count, added)
}

/// The block `idx` of the dense `h` (row-major `n x n`), row-major.
fn gather_block(h: &[f64], n: usize, idx: &[usize]) -> Vec<f64> {
    let k = idx.len();
    (0..k * k).map(|p| h[idx[p / k] * n + idx[p % k]]).collect()
}

/// Write the block `a` (row-major, of `idx`) back into `h`: each entry
/// becomes `f(old, a_ij)`.
fn scatter_block(h: &mut [f64], n: usize, idx: &[usize], a: &[f64], f: impl Fn(f64, f64) -> f64) {
    let k = idx.len();
    for (i, &gi) in idx.iter().enumerate() {
        for (j, &gj) in idx.iter().enumerate() {
            h[gi * n + gj] = f(h[gi * n + gj], a[i * k + j]);
        }
    }
}

/// Make the blocks of the dense symmetric `h` (row-major `n x n`) whose
/// Cholesky fails positive definite by adding `rho M_b`, where `M_b` sums
/// `a a'` over the `normals` (sparse rows: columns, values) that lie
/// entirely in the block and the unit vectors of the `unit` variables in
/// it. `rho` is the smallest of `scale_b 10^k`, `k = -2..=4`, `scale_b`
/// the block's largest diagonal over `M_b`'s, that makes every such block
/// pass the Cholesky test with pivots above `min_pivot` (the largest over
/// the blocks: a larger `rho` keeps a block positive definite). On the
/// null space of the normals the curvature stays exact, so a QP whose
/// active rows are these normals has the exact Hessian's step.
///
/// Returns `rho` and the indices of the normals and unit variables used,
/// or `None` with `h` unchanged when some failing block has no normal or
/// is not positive definite for any `rho` of the sweep.
pub fn convexify_blocks(
    h: &mut [f64],
    n: usize,
    min_pivot: f64,
    normals: &[(Vec<usize>, Vec<f64>)],
    unit: &[usize],
) -> Option<(f64, Vec<usize>, Vec<usize>)> {
    assert_eq!(h.len(), n * n);
    let blocks = pattern_blocks(h, n);
    let mut block_of = vec![0usize; n];
    for (b, idx) in blocks.iter().enumerate() {
        for &i in idx {
            block_of[i] = b;
        }
    }
    // the normals of each block (in their order), once for all blocks
    let mut normals_of: Vec<Vec<usize>> = vec![Vec::new(); blocks.len()];
    for (r, (cols, _)) in normals.iter().enumerate() {
        if let Some(&c0) = cols.first() {
            if cols.iter().all(|&c| block_of[c] == block_of[c0]) {
                normals_of[block_of[c0]].push(r);
            }
        }
    }
    // (block, its M_b, its rho) of the failing blocks
    let mut fixes: Vec<(usize, Vec<f64>, f64)> = Vec::new();
    let (mut used_normals, mut used_unit) = (Vec::new(), Vec::new());
    for (b, idx) in blocks.iter().enumerate() {
        let k = idx.len();
        let a = gather_block(h, n, idx);
        let mut chol = Cholesky::new(k);
        if chol.factor(&a, 0.0, min_pivot) {
            continue;
        }
        let local = |j: usize| idx.binary_search(&j).expect("in its block");
        let mut m = vec![0.0; k * k];
        for &r in &normals_of[b] {
            let (cols, vals) = &normals[r];
            used_normals.push(r);
            for (&ci, &vi) in cols.iter().zip(vals) {
                for (&cj, &vj) in cols.iter().zip(vals) {
                    m[local(ci) * k + local(cj)] += vi * vj;
                }
            }
        }
        for &j in unit.iter().filter(|&&j| block_of[j] == b) {
            used_unit.push(j);
            m[local(j) * k + local(j)] += 1.0;
        }
        let mmax = (0..k).map(|i| m[i * k + i]).fold(0.0f64, f64::max);
        if mmax <= 0.0 {
            return None;
        }
        let hmax = (0..k).map(|i| a[i * k + i].abs()).fold(0.0f64, f64::max);
        let scale = hmax.max(1e-8) / mmax;
        let mut trial = vec![0.0; k * k];
        let rho = (-2..=4).map(|e| scale * 10f64.powi(e)).find(|&rho| {
            for p in 0..k * k {
                trial[p] = a[p] + rho * m[p];
            }
            chol.factor(&trial, 0.0, min_pivot)
        })?;
        fixes.push((b, m, rho));
    }
    let rho = fixes.iter().map(|f| f.2).fold(0.0f64, f64::max);
    for (b, m, _) in &fixes {
        scatter_block(h, n, &blocks[*b], m, |old, mij| old + rho * mij);
    }
    used_normals.sort_unstable();
    used_unit.sort_unstable();
    Some((rho, used_normals, used_unit))
}

/// The connected blocks of the nonzeros of the dense symmetric `h`.
fn pattern_blocks(h: &[f64], n: usize) -> Vec<Vec<usize>> {
    connected_blocks(
        n,
        (0..n)
            .flat_map(|r| (r + 1..n).map(move |c| (r, c)))
            .filter(|&(r, c)| h[r * n + c] != 0.0 || h[c * n + r] != 0.0),
    )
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
    fn convexification_adds_rho_a_a_on_the_failing_blocks_only() {
        // blocks {0, 1}: [[1, 0.5], [0.5, -1]] (indefinite) and {2}: [4]
        let h0 = vec![1.0, 0.5, 0.0, 0.5, -1.0, 0.0, 0.0, 0.0, 4.0];
        let mut h = h0.clone();
        // normal 0 = e_1 (pins the negative direction), normal 1 reads
        // both blocks (left out), normal 2 = e_2 (a positive block)
        let normals = vec![
            (vec![1], vec![1.0]),
            (vec![0, 2], vec![1.0, 1.0]),
            (vec![2], vec![2.0]),
        ];
        let (rho, used, unit) = convexify_blocks(&mut h, 3, 1e-12, &normals, &[]).unwrap();
        assert_eq!((used, unit), (vec![0], vec![]));
        // the sweep scale * 10^k (scale = max diagonal 1 / 1): the first
        // rho above 1.25 (-1 - 0.25 / 1 + rho > 0) is 10
        assert_eq!(rho, 10.0);
        let want = [1.0, 0.5, 0.0, 0.5, 9.0, 0.0, 0.0, 0.0, 4.0];
        assert_eq!(h, want.to_vec());
        assert!(Cholesky::new(3).factor(&h, 0.0, 1e-12));
        // a normal along the positive direction cannot fix the block: None,
        // and h unchanged
        let mut h = h0.clone();
        let along = vec![(vec![0], vec![1.0])];
        assert!(convexify_blocks(&mut h, 3, 1e-12, &along, &[]).is_none());
        assert_eq!(h, h0);
        // a bound (unit vector) works like a normal
        let mut h = h0.clone();
        let (rho, used, unit) = convexify_blocks(&mut h, 3, 1e-12, &[], &[1]).unwrap();
        assert_eq!((rho, used, unit), (10.0, vec![], vec![1]));
        assert_eq!(h, want.to_vec());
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
