//! The eigenvalue modification that keeps the exact reduced Hessian: an
//! indefinite Hessian of the Lagrangian made positive definite by a term
//! that lives in the range of the active constraints' gradients only, so
//! that on their null space (the tangent space of the active face) the
//! model's curvature is the exact one.
//!
//! In an orthonormal basis `Q = [Z Y]` of the variables, with `Y` spanning
//! the active normals (rows and bounds) and `Z` their null space,
//! `Q'HQ = [[H_ZZ, H_ZY], [H_YZ, H_YY]]` is positive definite iff the
//! reduced Hessian `H_ZZ` and the Schur complement
//! `C = H_YY - H_YZ H_ZZ^-1 H_ZY` are. The modification raises the
//! eigenvalues of `C` below the floor to their absolute value
//! (`H_YY + M`, `M = C' - C`, positive semidefinite), and only where the
//! reduced Hessian itself is indefinite those of `H_ZZ` (the active set is
//! then not the one of a strict minimum). The added term `Y M Y'` is
//! constant on the affine set `J_A d = b`, so a QP whose active set is `A`
//! has the exact Hessian's step (Newton's, quadratically convergent where
//! only the reduced Hessian is positive definite), and its multipliers
//! differ from the exact QP's by the least-squares solution of
//! `J_A' mu = Y M Y' d` ([`ReducedPart::correction`]).
//!
//! This is the convexification `H + rho J_A'J_A` (Nocedal and Wright,
//! section 17.3) with the smallest such term instead of a swept `rho`: on
//! the trajectory problems the active rows at neighbouring samples are
//! nearly dependent and no moderate `rho` works; the Schur complement
//! form follows the reduced-Hessian (null-space) methods (Gill, Murray and
//! Wright 1981, section 5.1; Nocedal and Wright, section 16.2) and the
//! eigenvalue modification of modified Newton methods.

use super::{gather_block, modify_block, scatter_block, Cholesky};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par, Side};

/// Relative size (of the largest) below which an eigenvalue of
/// `sum a a'` over the normalized normals counts as null.
const NULL_TOL: f64 = 1e-10;

/// One connected block modified by [`modify_reduced`].
pub struct ReducedPart {
    /// The block's variables (sorted).
    pub idx: Vec<usize>,
    /// The normals (indices into the `normals` argument) and unit
    /// variables in the block.
    pub normals: Vec<usize>,
    pub unit: Vec<usize>,
    /// The added term on `Y` is `U diag(add) U'` (`U = Y R`, `R` the
    /// raised eigenvectors of the Schur complement); `P = Y S^-2 R`, `S^2`
    /// the eigenvalues of `sum a a'` on `Y`: the least-squares multipliers
    /// of the added term are `mu_i = a_i' G d / |a_i|^2` with
    /// `G = P diag(add) U'`.
    u: Mat<f64>,
    p: Mat<f64>,
    add: Vec<f64>,
    /// The reduced Hessian itself needed a modification.
    pub null_modified: bool,
}

impl ReducedPart {
    /// `G d` on the block's variables (`d` of all variables): normal `a`
    /// (columns, values) gets `a' (G d) / |a|^2`, unit variable `j` the
    /// entry of `j`.
    pub fn correction(&self, d: &[f64]) -> Vec<f64> {
        let k = self.idx.len();
        let w: Vec<f64> = (0..self.add.len())
            .map(|q| self.add[q] * (0..k).map(|i| self.u[(i, q)] * d[self.idx[i]]).sum::<f64>())
            .collect();
        (0..k)
            .map(|i| (0..w.len()).map(|q| self.p[(i, q)] * w[q]).sum())
            .collect()
    }

    /// The position of variable `j` in the block.
    pub fn local(&self, j: usize) -> Option<usize> {
        self.idx.binary_search(&j).ok()
    }
}

fn mat(a: &[f64], k: usize) -> MatRef<'_, f64> {
    MatRef::from_row_major_slice(a, k, k)
}

/// `a b`, dense.
fn mul(a: MatRef<f64>, b: MatRef<f64>) -> Mat<f64> {
    let mut out = Mat::zeros(a.nrows(), b.ncols());
    matmul(out.as_mut(), Accum::Replace, a, b, 1.0, Par::Seq);
    out
}

/// The eigenvalues of the symmetric `a` below `floor`, to be raised to
/// `max(|l|, floor)`: their eigenvectors (columns), the amounts and the
/// eigenvalues of `a` (`None`: no convergence).
fn raised(a: MatRef<f64>, floor: f64) -> Option<(Mat<f64>, Vec<f64>)> {
    let k = a.nrows();
    let e = a.self_adjoint_eigen(Side::Lower).ok()?;
    let (u, s) = (e.U(), e.S());
    // ascending
    let r = (0..k).take_while(|&q| s[q] < floor).count();
    let add = (0..r).map(|q| s[q].abs().max(floor) - s[q]).collect();
    Some((u.submatrix(0, 0, k, r).to_owned(), add))
}

/// `a += v diag(add) v'`.
fn add_low_rank(a: &mut Mat<f64>, v: MatRef<f64>, add: &[f64]) {
    let va = Mat::from_fn(v.nrows(), v.ncols(), |i, q| v[(i, q)] * add[q]);
    matmul(
        a.as_mut(),
        Accum::Add,
        va.as_ref(),
        v.transpose(),
        1.0,
        Par::Seq,
    );
}

/// Make the dense symmetric `h` (row-major `n x n`) positive definite per
/// connected block (of its pattern, tied by the `normals` across blocks)
/// whose Cholesky fails (pivots above `min_pivot`), keeping its reduced
/// Hessian on the null space of its `normals` (sparse rows: columns,
/// values) and `unit` variables exact where that is positive definite
/// (module docs); eigenvalues are raised to at least `floor`. A block
/// without normals gets the plain eigenvalue modification. The ties make
/// a fleet whose aircraft share timing rows one block (the cost of its
/// eigendecompositions: docs/solvers.md).
/// Returns the modified blocks and the largest amount added, or `None`
/// (with `h` partly modified) when an eigendecomposition did not converge.
pub fn modify_reduced(
    h: &mut [f64],
    n: usize,
    floor: f64,
    min_pivot: f64,
    normals: &[(Vec<usize>, Vec<f64>)],
    unit: &[usize],
) -> Option<(Vec<ReducedPart>, f64)> {
    assert_eq!(h.len(), n * n);
    let blocks = tied_blocks(h, n, normals);
    let mut block_of = vec![0usize; n];
    for (b, idx) in blocks.iter().enumerate() {
        for &i in idx {
            block_of[i] = b;
        }
    }
    let mut parts = Vec::new();
    let mut added = 0.0f64;
    for (b, idx) in blocks.iter().enumerate() {
        let k = idx.len();
        let mut a = gather_block(h, n, idx);
        if Cholesky::new(k).factor(&a, 0.0, min_pivot) {
            continue;
        }
        let rows: Vec<usize> = (0..normals.len())
            .filter(|&r| normals[r].0.first().is_some_and(|&c| block_of[c] == b))
            .collect();
        let vars: Vec<usize> = unit.iter().copied().filter(|&j| block_of[j] == b).collect();
        if rows.is_empty() && vars.is_empty() {
            let (_, add) = modify_block(&mut a, k, floor);
            added = added.max(add);
            scatter_block(h, n, idx, &a, |_, v| v);
            continue;
        }
        let part = reduced_block(&mut a, idx, floor, normals, (rows, vars))?;
        added = added.max(part.1);
        scatter_block(h, n, idx, &a, |_, v| v);
        parts.push(part.0);
    }
    Some((parts, added))
}

/// The connected blocks of the pattern of `h` tied by the normals across
/// them (linear rows, such as the timing rows of a fleet, add no Hessian
/// entry but pin directions across blocks).
fn tied_blocks(h: &[f64], n: usize, normals: &[(Vec<usize>, Vec<f64>)]) -> Vec<Vec<usize>> {
    let blocks = super::pattern_blocks(h, n);
    let chain = |idx: &Vec<usize>| idx.windows(2).map(|w| (w[0], w[1])).collect::<Vec<_>>();
    let ties = normals
        .iter()
        .flat_map(|(cols, _)| cols.iter().skip(1).map(move |&c| (cols[0], c)));
    super::connected_blocks(n, blocks.iter().flat_map(chain).chain(ties))
}

/// [`modify_reduced`] on one block `a` (row-major, of the variables
/// `idx`) with its normals and unit variables.
fn reduced_block(
    a: &mut [f64],
    idx: &[usize],
    floor: f64,
    normals: &[(Vec<usize>, Vec<f64>)],
    (rows, vars): (Vec<usize>, Vec<usize>),
) -> Option<(ReducedPart, f64)> {
    let k = idx.len();
    let local = |j: usize| idx.binary_search(&j).expect("in its block");
    // sum a a' over the normalized normals and the unit vectors
    let mut nn = vec![0.0; k * k];
    for &r in &rows {
        let (cols, vals) = &normals[r];
        let s2: f64 = vals.iter().map(|v| v * v).sum();
        if s2 <= 0.0 {
            continue;
        }
        for (&ci, &vi) in cols.iter().zip(vals) {
            for (&cj, &vj) in cols.iter().zip(vals) {
                nn[local(ci) * k + local(cj)] += vi * vj / s2;
            }
        }
    }
    for &j in &vars {
        nn[local(j) * k + local(j)] += 1.0;
    }
    let e = mat(&nn, k).self_adjoint_eigen(Side::Lower).ok()?;
    let (q, s) = (e.U(), e.S());
    let smax = s[k - 1].max(0.0);
    // eigenvalues ascending: Z the first z columns, Y the others
    let z = (0..k).take_while(|&i| s[i] <= NULL_TOL * smax).count();
    let y = k - z;
    let b = mul(q.transpose(), mul(mat(a, k), q).as_ref());
    // reduced Hessian: raised where indefinite
    let mut bzz = b.submatrix(0, 0, z, z).to_owned();
    let (vz, add_z) = raised(bzz.as_ref(), floor)?;
    add_low_rank(&mut bzz, vz.as_ref(), &add_z);
    // C = B_YY - B_YZ B_ZZ'^-1 B_ZY by the Cholesky of B_ZZ'
    let mut c = b.submatrix(z, z, y, y).to_owned();
    if z > 0 {
        let mut chol = Cholesky::new(z);
        let bz: Vec<f64> = (0..z * z).map(|p| bzz[(p / z, p % z)]).collect();
        if !chol.factor(&bz, 0.0, 0.0) {
            return None;
        }
        // W = L^-1 B_ZY: C -= W'W
        let mut w = b.submatrix(0, z, z, y).to_owned();
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            chol.l.as_ref(),
            w.as_mut(),
            Par::Seq,
        );
        matmul(
            c.as_mut(),
            Accum::Add,
            w.transpose(),
            w.as_ref(),
            -1.0,
            Par::Seq,
        );
    }
    let (ry, add_y) = raised(c.as_ref(), floor)?;
    // the block's model: a + (Y R) diag(add_y) (Y R)' + (Z V) diag(add_z) (Z V)'
    let qy = q.submatrix(0, z, k, y);
    let u = mul(qy, ry.as_ref());
    let uz = mul(q.submatrix(0, 0, k, z), vz.as_ref());
    let mut am = mat(a, k).to_owned();
    add_low_rank(&mut am, u.as_ref(), &add_y);
    add_low_rank(&mut am, uz.as_ref(), &add_z);
    for r in 0..k {
        for cc in 0..k {
            a[r * k + cc] = 0.5 * (am[(r, cc)] + am[(cc, r)]);
        }
    }
    let ys = Mat::from_fn(k, y, |i, j| qy[(i, j)] / s[z + j]);
    let part = ReducedPart {
        idx: idx.to_vec(),
        normals: rows,
        unit: vars,
        p: mul(ys.as_ref(), ry.as_ref()),
        u,
        add: add_y.clone(),
        null_modified: !add_z.is_empty(),
    };
    let mx = add_y.iter().chain(&add_z).copied().fold(0.0f64, f64::max);
    Some((part, mx))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn the_term_lives_on_the_active_normals_and_keeps_the_reduced_hessian() {
        // H = [[1, .5, 0], [.5, -1, .3], [0, .3, 2]] (indefinite), the
        // active normal 2 e_1: on its null space {e_0, e_2} H is
        // diag(1, 2); the Schur complement on e_1 is
        // -1 - .25 / 1 - .09 / 2 = -1.295, raised to 1.295: H_11 + 2.59
        let h0 = vec![1.0, 0.5, 0.0, 0.5, -1.0, 0.3, 0.0, 0.3, 2.0];
        let mut h = h0.clone();
        let normals = vec![(vec![1], vec![2.0])];
        let (parts, added) = modify_reduced(&mut h, 3, 1e-8, 1e-12, &normals, &[]).unwrap();
        assert_eq!(parts.len(), 1);
        assert!((added - 2.59).abs() < 1e-12, "{added}");
        let mut want = h0.clone();
        want[4] += 2.59;
        assert!(close(&h, &want, 1e-12), "{h:?}");
        assert!(Cholesky::new(3).factor(&h, 0.0, 1e-12));
        let p = &parts[0];
        assert!(!p.null_modified);
        assert_eq!((p.normals.clone(), p.unit.clone()), (vec![0], vec![]));
        // the added term's gradient at d is 2.59 d_1 e_1 = a mu with
        // a = 2 e_1: mu = a' (G d) / |a|^2 = 2.59 d_1 / 2
        let d = [0.3, -0.7, 1.1];
        let gd = p.correction(&d);
        let mu = 2.0 * gd[1] / 4.0;
        assert!((mu - 2.59 * d[1] / 2.0).abs() < 1e-12, "{gd:?}");
    }

    #[test]
    fn an_indefinite_reduced_hessian_and_a_block_without_normals() {
        // block {0, 1}: diag(-1, 1) with the bound on x_1 active: the
        // reduced Hessian (on e_0) is -1, raised to 1; block {2}: [-3]
        // without normals: the plain eigenvalue modification, 3
        let mut h = vec![-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -3.0];
        h[1] = 1e-3; // couple 0 and 1 into one block
        h[3] = 1e-3;
        let (parts, added) = modify_reduced(&mut h, 3, 1e-8, 1e-12, &[], &[1]).unwrap();
        assert_eq!(parts.len(), 1);
        assert!(parts[0].null_modified);
        assert!((added - 6.0).abs() < 1e-12, "{added}");
        assert!(
            (h[0] - 1.0).abs() < 1e-12 && (h[8] - 3.0).abs() < 1e-12,
            "{h:?}"
        );
        assert!(Cholesky::new(3).factor(&h, 0.0, 1e-12));
        // positive definite input: unchanged, no parts
        let mut p = vec![2.0, 0.5, 0.5, 1.0];
        let (parts, added) = modify_reduced(&mut p, 2, 1e-8, 1e-12, &[], &[0]).unwrap();
        assert!(parts.is_empty() && added == 0.0);
        assert_eq!(p, vec![2.0, 0.5, 0.5, 1.0]);
    }

    #[test]
    fn a_linear_row_ties_two_blocks_into_one() {
        // two 1 x 1 blocks [-1] and [2] tied by the normal e_0 - e_1 (a
        // linear row: no Hessian entry between them); its null space is
        // (1, 1)/sqrt 2 with curvature (-1 + 2) / 2 > 0: kept exact
        let mut h = vec![-1.0, 0.0, 0.0, 2.0];
        let normals = vec![(vec![0, 1], vec![1.0, -1.0])];
        let (parts, _) = modify_reduced(&mut h, 2, 1e-8, 1e-12, &normals, &[]).unwrap();
        assert_eq!(parts.len(), 1);
        assert_eq!(parts[0].idx, vec![0, 1]);
        let z = [std::f64::consts::FRAC_1_SQRT_2; 2];
        let zhz = |h: &[f64]| {
            (0..2)
                .map(|i| (0..2).map(|j| z[i] * h[i * 2 + j] * z[j]).sum::<f64>())
                .sum::<f64>()
        };
        assert!((zhz(&h) - 0.5).abs() < 1e-12, "{h:?}");
        assert!(Cholesky::new(2).factor(&h, 0.0, 1e-12));
    }
}
