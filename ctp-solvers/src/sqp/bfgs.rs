//! The damped BFGS model (`HessianMode::DampedBfgs`): Powell's damping
//! (theta = 0.8 rule; Nocedal and Wright, procedure 18.2) and Shanno-Phua
//! scaling of the initial identity, reset on QP or line-search failure.

use super::globalize::Accepted;
use super::rows::jt_mul;
use super::SqpRun;
use crate::eval::all_finite;

/// The dense damped-BFGS matrix (row-major `n x n`) and whether it is the
/// identity it started from.
pub(super) struct Bfgs {
    n: usize,
    pub(super) b: Vec<f64>,
    pub(super) fresh: bool,
}

impl Bfgs {
    pub(super) fn identity(n: usize) -> Self {
        let mut q = Bfgs {
            n,
            b: vec![0.0; n * n],
            fresh: true,
        };
        q.reset();
        q
    }
    pub(super) fn reset(&mut self) {
        self.b.fill(0.0);
        for i in 0..self.n {
            self.b[i * self.n + i] = 1.0;
        }
        self.fresh = true;
    }
}

impl SqpRun<'_> {
    /// Powell-damped BFGS update with the new multipliers.
    pub(super) fn bfgs_update(&self, quasi: &mut Bfgs, lambda: &[f64], acc: &Accepted) {
        let n = self.n;
        let js = self.nlp.jacobian_structure();
        let mut jl_old = vec![0.0; n];
        let mut jl_new = vec![0.0; n];
        jt_mul(&js.rows, &js.cols, &self.jac, lambda, &mut jl_old);
        jt_mul(&js.rows, &js.cols, &acc.jac, lambda, &mut jl_new);
        let s: Vec<f64> = (0..n).map(|j| acc.x[j] - self.x[j]).collect();
        let y: Vec<f64> = (0..n)
            .map(|j| acc.grad[j] + jl_new[j] - self.grad[j] - jl_old[j])
            .collect();
        damped_bfgs_update(&mut quasi.b, n, &s, &y, &mut quasi.fresh);
    }
}

/// Powell-damped BFGS update of the dense `b` (row-major, `n x n`).
fn damped_bfgs_update(b: &mut [f64], n: usize, s: &[f64], y: &[f64], fresh: &mut bool) {
    let ss: f64 = s.iter().map(|a| a * a).sum();
    if ss == 0.0 || !all_finite(y) {
        return;
    }
    let sy: f64 = s.iter().zip(y).map(|(a, b)| a * b).sum();
    if *fresh {
        // Scale the initial identity (Shanno-Phua) when curvature is positive.
        let yy: f64 = y.iter().map(|a| a * a).sum();
        if sy > 0.0 && yy > 0.0 {
            let scale = (yy / sy).clamp(1e-6, 1e6);
            for i in 0..n {
                for j in 0..n {
                    b[i * n + j] = if i == j { scale } else { 0.0 };
                }
            }
        }
        *fresh = false;
    }
    let bs: Vec<f64> = (0..n)
        .map(|i| (0..n).map(|j| b[i * n + j] * s[j]).sum())
        .collect();
    let sbs: f64 = s.iter().zip(&bs).map(|(a, b)| a * b).sum();
    if sbs <= 0.0 || sbs.is_nan() {
        return;
    }
    let theta = if sy >= 0.2 * sbs {
        1.0
    } else {
        0.8 * sbs / (sbs - sy)
    };
    let r: Vec<f64> = (0..n)
        .map(|i| theta * y[i] + (1.0 - theta) * bs[i])
        .collect();
    let sr: f64 = s.iter().zip(&r).map(|(a, b)| a * b).sum();
    if sr <= 0.0 || sr.is_nan() {
        return;
    }
    for i in 0..n {
        for j in 0..n {
            b[i * n + j] += -bs[i] * bs[j] / sbs + r[i] * r[j] / sr;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::Cholesky;
    use crate::sqp::hessian::cholesky_ok;

    #[test]
    fn damped_bfgs_stays_positive_definite() {
        let n = 3;
        let mut b = vec![0.0; n * n];
        for i in 0..n {
            b[i * n + i] = 1.0;
        }
        let mut fresh = true;
        let mut work = Cholesky::new(0);
        // Negative curvature pairs are damped, not taken.
        let pairs = [
            ([1.0, 0.0, 0.0], [-2.0, 0.5, 0.0]),
            ([0.0, 1.0, 1.0], [0.1, 3.0, -1.0]),
            ([1.0, -1.0, 0.5], [0.0, 0.0, 0.0]),
            ([0.3, 0.2, -0.7], [1.0, 1.0, -4.0]),
        ];
        for (s, y) in pairs {
            damped_bfgs_update(&mut b, n, &s, &y, &mut fresh);
            assert!(cholesky_ok(&b, n, 0.0, 1e-14, &mut work), "{b:?}");
            for i in 0..n {
                for j in 0..n {
                    assert!((b[i * n + j] - b[j * n + i]).abs() < 1e-12);
                }
            }
        }
        // A pair with positive curvature (y = B s + 0.7 s: no damping)
        // satisfies the secant equation B+ s = y.
        let s = [0.5, 0.1, -0.2];
        let bs0: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| b[i * n + j] * s[j]).sum())
            .collect();
        let y: Vec<f64> = (0..n).map(|i| bs0[i] + 0.7 * s[i]).collect();
        damped_bfgs_update(&mut b, n, &s, &y, &mut fresh);
        let bs: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| b[i * n + j] * s[j]).sum())
            .collect();
        for i in 0..n {
            assert!((bs[i] - y[i]).abs() < 1e-10, "{bs:?} vs {y:?}");
        }
    }
}
