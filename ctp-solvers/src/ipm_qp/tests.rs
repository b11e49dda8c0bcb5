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
