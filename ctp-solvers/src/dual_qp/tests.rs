//! Unit tests of [`super`].

use super::*;
use clarabel::algebra::CscMatrix;
use clarabel::solver::*;

/// Dense rows to the sparse layout.
struct Dense {
    ptr: Vec<usize>,
    col: Vec<usize>,
    src: Vec<usize>,
    val: Vec<f64>,
}
impl Dense {
    fn rows<'a>(&'a self, lo: &'a [f64], hi: &'a [f64]) -> Rows<'a> {
        Rows {
            ptr: &self.ptr,
            col: &self.col,
            src: &self.src,
            val: &self.val,
            lo,
            hi,
        }
    }
}

fn sparse(a: &[Vec<f64>]) -> Dense {
    let (mut ptr, mut col, mut src, mut val) = (vec![0], vec![], vec![], vec![]);
    for row in a {
        for (j, &v) in row.iter().enumerate() {
            if v != 0.0 {
                col.push(j);
                src.push(val.len());
                val.push(v);
            }
        }
        ptr.push(col.len());
    }
    Dense { ptr, col, src, val }
}

/// Reference solution by clarabel.
#[allow(clippy::too_many_arguments)]
fn reference(
    h: &[f64],
    g: &[f64],
    a: &[Vec<f64>],
    lo: &[f64],
    hi: &[f64],
    dl: &[f64],
    du: &[f64],
) -> Option<Vec<f64>> {
    let n = g.len();
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    for r in 0..n {
        for c in r..n {
            if h[r * n + c] != 0.0 {
                pi.push(r);
                pj.push(c);
                pv.push(h[r * n + c]);
            }
        }
    }
    let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
    let (mut ai, mut aj, mut av, mut b) = (vec![], vec![], vec![], vec![]);
    let mut nr = 0;
    let mut eq = 0;
    for (i, row) in a.iter().enumerate() {
        if lo[i] == hi[i] {
            for (j, &v) in row.iter().enumerate() {
                ai.push(nr);
                aj.push(j);
                av.push(v);
            }
            b.push(lo[i]);
            nr += 1;
            eq += 1;
        }
    }
    for (i, row) in a.iter().enumerate() {
        if lo[i] == hi[i] {
            continue;
        }
        for (sgn, bound) in [(-1.0, -lo[i]), (1.0, hi[i])] {
            if bound.is_finite() {
                for (j, &v) in row.iter().enumerate() {
                    ai.push(nr);
                    aj.push(j);
                    av.push(sgn * v);
                }
                b.push(bound);
                nr += 1;
            }
        }
    }
    for j in 0..n {
        for (sgn, bound) in [(-1.0, -dl[j]), (1.0, du[j])] {
            if bound.is_finite() {
                ai.push(nr);
                aj.push(j);
                av.push(sgn);
                b.push(bound);
                nr += 1;
            }
        }
    }
    let am = CscMatrix::new_from_triplets(nr, n, ai, aj, av);
    let mut cones = vec![];
    if eq > 0 {
        cones.push(SupportedConeT::ZeroConeT(eq));
    }
    if nr > eq {
        cones.push(SupportedConeT::NonnegativeConeT(nr - eq));
    }
    let st = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-11)
        .tol_gap_rel(1e-11)
        .tol_feas(1e-11)
        .build()
        .unwrap();
    let mut s = DefaultSolver::new(&p, g, &am, &b, &cones, st).unwrap();
    s.solve();
    matches!(s.solution.status, SolverStatus::Solved).then(|| s.solution.x.clone())
}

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

fn objective(h: &[f64], g: &[f64], x: &[f64]) -> f64 {
    let n = g.len();
    let mut f = 0.0;
    for r in 0..n {
        f += g[r] * x[r];
        for c in 0..n {
            f += 0.5 * x[r] * h[r * n + c] * x[c];
        }
    }
    f
}

#[test]
fn random_qps_match_clarabel_and_satisfy_kkt() {
    let mut rng = Rng::new(0x9e37_79b9_7f4a_7c15);
    let mut solved = 0;
    let mut warm_saved = 0u32;
    for case in 0..60 {
        let n = 3 + case % 9;
        let m = 2 + (case * 7) % 25;
        // H = B'B + 0.1 I
        let b: Vec<f64> = (0..n * n).map(|_| rng.next()).collect();
        let mut h = vec![0.0; n * n];
        for r in 0..n {
            for c in 0..n {
                h[r * n + c] = (0..n).map(|k| b[k * n + r] * b[k * n + c]).sum::<f64>()
                    + if r == c { 0.1 } else { 0.0 };
            }
        }
        let g: Vec<f64> = (0..n).map(|_| 3.0 * rng.next()).collect();
        let a: Vec<Vec<f64>> = (0..m)
            .map(|_| {
                (0..n)
                    .map(|_| {
                        let v = rng.next();
                        if v.abs() < 0.3 {
                            0.0
                        } else {
                            v
                        }
                    })
                    .collect()
            })
            .collect();
        // feasible by construction around a random point x0
        let x0: Vec<f64> = (0..n).map(|_| rng.next()).collect();
        let (mut lo, mut hi) = (vec![], vec![]);
        for (i, row) in a.iter().enumerate() {
            let v: f64 = row.iter().zip(&x0).map(|(p, q)| p * q).sum();
            match i % 4 {
                0 => {
                    lo.push(v - 0.2 * rng.next().abs());
                    hi.push(f64::INFINITY);
                }
                1 => {
                    lo.push(f64::NEG_INFINITY);
                    hi.push(v + 0.2 * rng.next().abs());
                }
                2 if i < 3 => {
                    lo.push(v);
                    hi.push(v);
                }
                _ => {
                    lo.push(v - 0.3 * rng.next().abs());
                    hi.push(v + 0.3 * rng.next().abs());
                }
            }
        }
        let dl: Vec<f64> = x0.iter().map(|v| v - 0.5).collect();
        let du: Vec<f64> = x0
            .iter()
            .enumerate()
            .map(|(j, v)| if j % 3 == 0 { f64::INFINITY } else { v + 0.5 })
            .collect();
        let s = sparse(&a);
        let rows = s.rows(&lo, &hi);
        let sol = solve(&h, &g, &rows, &dl, &du, &[]).expect("feasible QP");
        // warm starts from the right active set and from a wrong guess
        // (random sides of random rows and variables) solve the same QP
        let exact = solve(&h, &g, &rows, &dl, &du, &sol.active).expect("warm");
        let mut guess: Vec<Con> = Vec::new();
        for k in 0..a.len() + n {
            let (take, sign) = (rng.next() > 0.3, rng.next().signum());
            if take && k < a.len() {
                guess.push(Con::Row(k, sign));
            } else if take {
                guess.push(Con::Var(k - a.len(), sign));
            }
        }
        let wrong = solve(&h, &g, &rows, &dl, &du, &guess).expect("warm from a guess");
        for other in [&exact, &wrong] {
            let dev = other
                .d
                .iter()
                .zip(&sol.d)
                .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
            assert!(dev < 1e-7, "warm start moved the solution by {dev}");
        }
        let eqs = lo.iter().zip(&hi).filter(|(l, h)| l == h).count() as u32;
        assert!(
            exact.iterations <= eqs + sol.active.len() as u32,
            "warm start from the solution's active set: {} changes for {} + {}",
            exact.iterations,
            eqs,
            sol.active.len()
        );
        warm_saved += sol.iterations - exact.iterations.min(sol.iterations);
        // KKT: stationarity, feasibility, sign and complementarity
        let mut res: Vec<f64> = (0..n)
            .map(|r| g[r] + (0..n).map(|c| h[r * n + c] * sol.d[c]).sum::<f64>() + sol.z[r])
            .collect();
        for (i, row) in a.iter().enumerate() {
            for j in 0..n {
                res[j] += row[j] * sol.lambda[i];
            }
            let v: f64 = row.iter().zip(&sol.d).map(|(p, q)| p * q).sum();
            assert!(v >= lo[i] - 1e-9 && v <= hi[i] + 1e-9, "row {i} infeasible");
            if sol.lambda[i] > 1e-10 {
                assert!((v - hi[i]).abs() < 1e-8, "upper multiplier off the bound");
            }
            if sol.lambda[i] < -1e-10 {
                assert!((v - lo[i]).abs() < 1e-8, "lower multiplier off the bound");
            }
        }
        assert!(res.iter().all(|r| r.abs() < 1e-8), "stationarity {res:?}");
        if let Some(xr) = reference(&h, &g, &a, &lo, &hi, &dl, &du) {
            let (f1, f2) = (objective(&h, &g, &sol.d), objective(&h, &g, &xr));
            assert!((f1 - f2).abs() <= 1e-6 * (1.0 + f2.abs()), "{f1} vs {f2}");
            solved += 1;
        }
    }
    assert!(solved >= 50, "clarabel solved only {solved} references");
    assert!(warm_saved > 0, "warm starts never saved a change");
}

#[test]
fn infeasible_and_nonconvex_are_reported() {
    let h = vec![1.0, 0.0, 0.0, 1.0];
    let g = vec![0.0, 0.0];
    let s = sparse(&[vec![1.0, 1.0], vec![1.0, 1.0]]);
    let (lo, hi) = (vec![1.0, f64::NEG_INFINITY], vec![f64::INFINITY, 0.0]);
    let rows = s.rows(&lo, &hi);
    let inf = [f64::INFINITY; 2];
    let ninf = [f64::NEG_INFINITY; 2];
    assert_eq!(
        solve(&h, &g, &rows, &ninf, &inf, &[]).unwrap_err(),
        DualQpError::Infeasible
    );
    let hn = vec![1.0, 0.0, 0.0, -1.0];
    assert_eq!(
        solve(&hn, &g, &rows, &ninf, &inf, &[]).unwrap_err(),
        DualQpError::NotConvex
    );
}

/// Only the values the rows read must be finite (a block's rows read
/// a part of the whole Jacobian's value array).
#[test]
fn only_the_values_read_are_checked() {
    let h = vec![1.0, 0.0, 0.0, 1.0];
    let g = vec![-1.0, 0.0];
    let (ptr, col, src) = ([0, 1], [0], [1]);
    let (lo, hi) = ([f64::NEG_INFINITY], [0.5]);
    let inf = [f64::INFINITY; 2];
    let ninf = [f64::NEG_INFINITY; 2];
    let unread_nan = [f64::NAN, 1.0];
    let rows = |val| Rows {
        ptr: &ptr,
        col: &col,
        src: &src,
        val,
        lo: &lo,
        hi: &hi,
    };
    // d_0 <= 0.5 binds: d = (0.5, 0)
    let sol = solve(&h, &g, &rows(&unread_nan), &ninf, &inf, &[]).unwrap();
    assert!(
        (sol.d[0] - 0.5).abs() < 1e-12 && sol.d[1] == 0.0,
        "{:?}",
        sol.d
    );
    let read_nan = [1.0, f64::NAN];
    assert_eq!(
        solve(&h, &g, &rows(&read_nan), &ninf, &inf, &[]).unwrap_err(),
        DualQpError::NonFinite
    );
}

#[test]
fn dependent_consistent_equalities_are_accepted() {
    let h = vec![2.0, 0.0, 0.0, 2.0];
    let g = vec![-2.0, -5.0];
    let s = sparse(&[vec![1.0, 1.0], vec![2.0, 2.0]]);
    let (lo, hi) = (vec![1.0, 2.0], vec![1.0, 2.0]);
    let rows = s.rows(&lo, &hi);
    let inf = [f64::INFINITY; 2];
    let ninf = [f64::NEG_INFINITY; 2];
    let sol = solve(&h, &g, &rows, &ninf, &inf, &[]).unwrap();
    // min (x-1)^2 + (y-2.5)^2 on x + y = 1: x = -0.25, y = 1.25
    assert!((sol.d[0] + 0.25).abs() < 1e-12 && (sol.d[1] - 1.25).abs() < 1e-12);
}
