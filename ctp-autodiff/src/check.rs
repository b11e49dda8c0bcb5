//! Derivative checks against central finite differences (tests only: no
//! finite difference is used in any solve path).

use crate::nlp::Nlp;
use crate::term::Kernel;

/// Largest discrepancies found by [`check_nlp`].
#[derive(Clone, Debug, Default)]
pub struct DerivativeReport {
    /// Worst gradient entry: `|exact - fd| / max(1, |exact|)`.
    pub gradient: f64,
    /// Worst Jacobian entry, same measure.
    pub jacobian: f64,
    /// Worst Hessian entry, same measure.
    pub hessian: f64,
    /// Where the worst Jacobian entry is (row name, variable name).
    pub worst_jacobian: Option<(String, String)>,
    /// Where the worst Hessian entry is (variable names).
    pub worst_hessian: Option<(String, String)>,
}

impl DerivativeReport {
    /// Largest of the three.
    pub fn max(&self) -> f64 {
        self.gradient.max(self.jacobian).max(self.hessian)
    }
}

fn rel(exact: f64, fd: f64) -> f64 {
    let e = (exact - fd).abs() / exact.abs().max(1.0);
    if e.is_nan() {
        f64::INFINITY
    } else {
        e
    }
}

/// Dense Jacobian (row-major, `m x n`) from the sparse values.
pub fn dense_jacobian(nlp: &dyn Nlp, x: &[f64]) -> Vec<f64> {
    let (n, m) = (nlp.num_vars(), nlp.num_cons());
    let s = nlp.jacobian_structure();
    let mut vals = vec![0.0; s.nnz()];
    nlp.jacobian_values(x, &mut vals);
    let mut d = vec![0.0; m * n];
    for ((&r, &c), &v) in s.rows.iter().zip(&s.cols).zip(&vals) {
        d[r * n + c] += v;
    }
    d
}

/// Dense symmetric Hessian of the Lagrangian (`n x n`).
pub fn dense_hessian(nlp: &dyn Nlp, x: &[f64], sigma: f64, lambda: &[f64]) -> Vec<f64> {
    let n = nlp.num_vars();
    let s = nlp.hessian_structure();
    let mut vals = vec![0.0; s.nnz()];
    nlp.hessian_values(x, sigma, lambda, &mut vals);
    let mut d = vec![0.0; n * n];
    for ((&r, &c), &v) in s.rows.iter().zip(&s.cols).zip(&vals) {
        assert!(r >= c, "Hessian structure must be lower triangular");
        d[r * n + c] += v;
        if r != c {
            d[c * n + r] += v;
        }
    }
    d
}

/// Gradient of the Lagrangian `sigma grad f + J^T lambda`.
fn lagrangian_gradient(nlp: &dyn Nlp, x: &[f64], sigma: f64, lambda: &[f64]) -> Vec<f64> {
    let n = nlp.num_vars();
    let mut g = vec![0.0; n];
    nlp.gradient(x, &mut g);
    for v in g.iter_mut() {
        *v *= sigma;
    }
    let s = nlp.jacobian_structure();
    let mut vals = vec![0.0; s.nnz()];
    nlp.jacobian_values(x, &mut vals);
    for k in 0..s.nnz() {
        g[s.cols[k]] += lambda[s.rows[k]] * vals[k];
    }
    g
}

/// Compare gradient, Jacobian and Hessian of the Lagrangian (with weights
/// `sigma`, `lambda`) against central differences with step `h` (relative to
/// `max(1, |x_i|)`). Only the variables in `vars` are perturbed (all if
/// `None`), which keeps checks of large problems fast.
pub fn check_nlp(
    nlp: &dyn Nlp,
    x: &[f64],
    sigma: f64,
    lambda: &[f64],
    h: f64,
    vars: Option<&[usize]>,
) -> DerivativeReport {
    let (n, m) = (nlp.num_vars(), nlp.num_cons());
    let all: Vec<usize> = (0..n).collect();
    let vars = vars.unwrap_or(&all);
    let mut g = vec![0.0; n];
    nlp.gradient(x, &mut g);
    let jac = dense_jacobian(nlp, x);
    let hess = dense_hessian(nlp, x, sigma, lambda);
    let mut rep = DerivativeReport::default();
    let mut xp = x.to_vec();
    let mut cp = vec![0.0; m];
    let mut cm = vec![0.0; m];
    for &j in vars {
        let step = h * x[j].abs().max(1.0);
        xp[j] = x[j] + step;
        let fp = nlp.objective(&xp);
        nlp.constraints(&xp, &mut cp);
        let lp = lagrangian_gradient(nlp, &xp, sigma, lambda);
        xp[j] = x[j] - step;
        let fm = nlp.objective(&xp);
        nlp.constraints(&xp, &mut cm);
        let lm = lagrangian_gradient(nlp, &xp, sigma, lambda);
        xp[j] = x[j];
        rep.gradient = rep.gradient.max(rel(g[j], (fp - fm) / (2.0 * step)));
        for i in 0..m {
            let e = rel(jac[i * n + j], (cp[i] - cm[i]) / (2.0 * step));
            if e > rep.jacobian {
                rep.jacobian = e;
                rep.worst_jacobian = Some((nlp.con_name(i), nlp.var_name(j)));
            }
        }
        for i in 0..n {
            let e = rel(hess[i * n + j], (lp[i] - lm[i]) / (2.0 * step));
            if e > rep.hessian {
                rep.hessian = e;
                rep.worst_hessian = Some((nlp.var_name(i), nlp.var_name(j)));
            }
        }
    }
    rep
}

/// Result of [`check_term`]: the worst relative discrepancy of one term's
/// Jacobian and weighted Hessian against central differences, each entry
/// judged at its best step of the sweep.
#[derive(Clone, Debug, Default)]
pub struct TermReport {
    /// Worst Jacobian entry `|exact - fd| / max(1, |exact|)`.
    pub jacobian: f64,
    /// Where: (row, local variable).
    pub worst_jacobian: (usize, usize),
    /// Worst Hessian entry, same measure.
    pub hessian: f64,
    /// Where: (local variable, local variable).
    pub worst_hessian: (usize, usize),
    /// Any value, Jacobian or Hessian entry not finite.
    pub non_finite: bool,
}

impl TermReport {
    /// Largest of the two.
    pub fn max(&self) -> f64 {
        self.jacobian.max(self.hessian)
    }
}

/// The steps of [`check_term`]'s sweep (relative to `max(1, |x_i|)`).
pub const STEP_SWEEP: [f64; 5] = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7];

/// Check one term (a bound [`Kernel`]) against central finite
/// differences at the point `x` (indexed by the kernel's global variable
/// indices, so `x.len()` must exceed them): the Jacobian of its rows, and
/// the Hessian of `sum_k w[k] row_k` through differences of the exact
/// Jacobian. Each entry is compared at every step of [`STEP_SWEEP`] and
/// judged by its best agreement, which separates truncation error (large
/// steps) from cancellation (small ones) without tuning a step per term.
pub fn check_term(kernel: &dyn Kernel, x: &[f64], w: &[f64]) -> TermReport {
    let vars = kernel.vars().to_vec();
    let (n, m) = (vars.len(), kernel.outputs());
    let mut rep = TermReport::default();
    let mut val = vec![0.0; m];
    let mut jac = vec![0.0; m * n];
    kernel.jacobian(x, &mut val, &mut jac);
    let mut hess = vec![0.0; n * (n + 1) / 2];
    kernel.hessian_add(x, w, &mut hess);
    if kernel.linear() {
        // The problem uses a zero Hessian for a term declared linear: that
        // is what the differences are held to.
        hess.fill(0.0);
    }
    let finite = |v: &[f64]| v.iter().all(|e| e.is_finite());
    rep.non_finite = !(finite(&val) && finite(&jac) && finite(&hess));
    let h_at = |a: usize, b: usize| {
        let (a, b) = if a >= b { (a, b) } else { (b, a) };
        hess[a * (a + 1) / 2 + b]
    };
    let mut best_j = vec![f64::INFINITY; m * n];
    let mut best_h = vec![f64::INFINITY; n * n];
    let mut xp = x.to_vec();
    let (mut vp, mut vm) = (vec![0.0; m], vec![0.0; m]);
    let (mut jp, mut jm) = (vec![0.0; m * n], vec![0.0; m * n]);
    for &h in &STEP_SWEEP {
        for (b, &g) in vars.iter().enumerate() {
            let step = h * x[g].abs().max(1.0);
            xp[g] = x[g] + step;
            kernel.jacobian(&xp, &mut vp, &mut jp);
            xp[g] = x[g] - step;
            kernel.jacobian(&xp, &mut vm, &mut jm);
            xp[g] = x[g];
            for i in 0..m {
                let e = rel(jac[i * n + b], (vp[i] - vm[i]) / (2.0 * step));
                best_j[i * n + b] = best_j[i * n + b].min(e);
            }
            for a in 0..n {
                let fd: f64 = (0..m)
                    .map(|i| w[i] * (jp[i * n + a] - jm[i * n + a]) / (2.0 * step))
                    .sum();
                let e = rel(h_at(a, b), fd);
                best_h[a * n + b] = best_h[a * n + b].min(e);
            }
        }
    }
    for i in 0..m {
        for b in 0..n {
            if best_j[i * n + b] > rep.jacobian {
                rep.jacobian = best_j[i * n + b];
                rep.worst_jacobian = (i, b);
            }
        }
    }
    for a in 0..n {
        for b in 0..n {
            if best_h[a * n + b] > rep.hessian {
                rep.hessian = best_h[a * n + b];
                rep.worst_hessian = (a, b);
            }
        }
    }
    rep
}
