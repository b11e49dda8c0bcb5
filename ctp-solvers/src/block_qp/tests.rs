//! Unit tests of [`super`].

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

/// A fleet-like QP: `nb` blocks of `k` variables, a positive definite
/// Hessian per block, local rows (inequalities and one equality per
/// block), a box, the last variable of every block tied to block 0's
/// by an equality (simultaneous arrival), and inequalities between
/// neighbouring blocks (separation).
struct Qp {
    h: Vec<f64>,
    g: Vec<f64>,
    ptr: Vec<usize>,
    col: Vec<usize>,
    src: Vec<usize>,
    val: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    dl: Vec<f64>,
    du: Vec<f64>,
}

impl Qp {
    fn new(seed: u64, nb: usize, k: usize, cross: usize) -> Qp {
        let mut rng = Rng::new(seed);
        let n = nb * k;
        let mut h = vec![0.0; n * n];
        for b in 0..nb {
            let o = b * k;
            let a: Vec<f64> = (0..k * k).map(|_| rng.next()).collect();
            for i in 0..k {
                for j in 0..k {
                    let mut v: f64 = (0..k).map(|l| a[i * k + l] * a[j * k + l]).sum();
                    if i == j {
                        v += 1.0;
                    }
                    h[(o + i) * n + o + j] = v / k as f64;
                }
            }
        }
        let g: Vec<f64> = (0..n).map(|_| 3.0 * rng.next()).collect();
        let mut q = Qp {
            h,
            g,
            ptr: vec![0],
            col: vec![],
            src: vec![],
            val: vec![],
            lo: vec![],
            hi: vec![],
            dl: vec![-2.0; n],
            du: vec![2.0; n],
        };
        let push = |q: &mut Qp, entries: &[(usize, f64)], lo: f64, hi: f64| {
            for &(c, v) in entries {
                q.col.push(c);
                q.src.push(q.val.len());
                q.val.push(v);
            }
            q.ptr.push(q.col.len());
            q.lo.push(lo);
            q.hi.push(hi);
        };
        for b in 0..nb {
            let o = b * k;
            for r in 0..k / 2 {
                let mut e: Vec<(usize, f64)> = (0..4)
                    .map(|t| (o + (r * 3 + t * 5) % (k - 1), rng.next()))
                    .collect();
                e.sort_by_key(|p| p.0);
                e.dedup_by_key(|p| p.0);
                let c = 0.3 * rng.next();
                push(&mut q, &e, c - 0.5, c + 0.5);
            }
            push(&mut q, &[(o, 1.0), (o + 1, 1.0)], 0.2, 0.2);
        }
        for b in 1..nb {
            let c = 0.1 * rng.next();
            push(&mut q, &[(k - 1, -1.0), (b * k + k - 1, 1.0)], c, c);
        }
        for t in 0..cross {
            let b = 1 + t % (nb - 1);
            let (i, j) = ((b - 1) * k + t % (k - 1), b * k + (t + 2) % (k - 1));
            push(&mut q, &[(i, 1.0), (j, 1.0)], -0.6, f64::INFINITY);
        }
        q
    }

    fn rows(&self) -> Rows<'_> {
        Rows {
            ptr: &self.ptr,
            col: &self.col,
            src: &self.src,
            val: &self.val,
            lo: &self.lo,
            hi: &self.hi,
        }
    }

    /// Largest KKT residual of `s`: stationarity `H d + g + A'lambda +
    /// z`, feasibility, and multiplier signs.
    fn kkt(&self, s: &DualQpSol) -> f64 {
        let n = self.g.len();
        let mut st: Vec<f64> = (0..n)
            .map(|i| {
                let hd: f64 = (0..n).map(|j| self.h[i * n + j] * s.d[j]).sum();
                hd + self.g[i] + s.z[i]
            })
            .collect();
        let rows = self.rows();
        let mut worst = 0.0f64;
        for i in 0..self.lo.len() {
            for p in self.ptr[i]..self.ptr[i + 1] {
                st[self.col[p]] += self.val[p] * s.lambda[i];
            }
            let v = rows.dot(i, &s.d);
            worst = worst.max(self.lo[i] - v).max(v - self.hi[i]);
            if s.lambda[i] > 1e-9 {
                worst = worst.max((v - self.hi[i]).abs());
            } else if s.lambda[i] < -1e-9 {
                worst = worst.max((v - self.lo[i]).abs());
            }
        }
        for j in 0..n {
            worst = worst.max(self.dl[j] - s.d[j]).max(s.d[j] - self.du[j]);
        }
        st.iter().fold(worst, |a, v| a.max(v.abs()))
    }
}

#[test]
fn blocks_give_the_dense_solution() {
    let (mut by_blocks_warm, mut merges) = (0, 0);
    for seed in 1..=12u64 {
        let q = Qp::new(seed * 7919, 8, 30, 6);
        let rows = q.rows();
        let dense = dual_qp::solve(&q.h, &q.g, &rows, &q.dl, &q.du, &[]).unwrap();
        let (cold, _) = solve(&q.h, &q.g, &rows, &q.dl, &q.du, &[], &[]);
        let cold = cold.unwrap();
        // warm: the dense solution's active set and multipliers, as the
        // SQP passes the last QP's
        let (warm, used_warm) = solve(
            &q.h,
            &q.g,
            &rows,
            &q.dl,
            &q.du,
            &dense.active,
            &dense.lambda,
        );
        let warm = warm.unwrap();
        // the active separation rows merge their blocks; at most two
        // keep every block within half the variables
        let m = q.lo.len();
        let merged = dense.lambda[m - 6..].iter().filter(|v| **v != 0.0).count();
        assert!(
            used_warm || merged > 2,
            "seed {seed}: the warm-started QP fell back"
        );
        by_blocks_warm += used_warm as usize;
        merges += (used_warm && merged > 0) as usize;
        for s in [&cold, &warm] {
            assert!(q.kkt(s) < 1e-8, "seed {seed}: KKT residual {}", q.kkt(s));
            let dd = s.d.iter().zip(&dense.d).map(|(a, b)| (a - b).abs());
            let dd = dd.fold(0.0f64, f64::max);
            assert!(dd < 1e-7, "seed {seed}: |d - d_dense| = {dd}");
        }
    }
    // (cold starts, from zero coupling multipliers, mostly fall back:
    // their answer is checked above either way)
    assert!(
        by_blocks_warm >= 6 && merges > 0,
        "{by_blocks_warm} {merges}"
    );
}

#[test]
fn small_or_coupled_qps_go_dense() {
    // below MIN_VARS
    let q = Qp::new(3, 4, 30, 2);
    let (s, used) = solve(&q.h, &q.g, &q.rows(), &q.dl, &q.du, &[], &[]);
    assert!(!used);
    assert!(q.kkt(&s.unwrap()) < 1e-8);
    // one block: couple every block's Hessian to the next
    let mut q = Qp::new(5, 8, 30, 2);
    let n = q.g.len();
    for b in 1..8 {
        let (i, j) = (b * 30 - 1, b * 30);
        q.h[i * n + j] = 1e-3;
        q.h[j * n + i] = 1e-3;
    }
    let (s, used) = solve(&q.h, &q.g, &q.rows(), &q.dl, &q.du, &[], &[]);
    assert!(!used);
    assert!(q.kkt(&s.unwrap()) < 1e-8);
}

#[test]
fn non_finite_data_is_reported() {
    let mut q = Qp::new(13, 8, 30, 2);
    let last = q.val.len() - 1;
    q.val[last] = f64::NAN; // a separation row across blocks
    let (s, used) = solve(&q.h, &q.g, &q.rows(), &q.dl, &q.du, &[], &[]);
    assert_eq!(s.unwrap_err(), DualQpError::NonFinite);
    assert!(!used);
}

#[test]
fn an_infeasible_block_is_reported() {
    let mut q = Qp::new(11, 8, 30, 2);
    // block 3's equality d_90 + d_91 = 0.2 against a box of width 0.01
    for j in 90..92 {
        q.dl[j] = -0.005;
        q.du[j] = 0.005;
    }
    let (s, used) = solve(&q.h, &q.g, &q.rows(), &q.dl, &q.du, &[], &[]);
    assert_eq!(s.unwrap_err(), DualQpError::Infeasible);
    assert!(used);
}
