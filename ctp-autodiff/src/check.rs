//! Derivative checks against central finite differences (tests only: no
//! finite difference is used in any solve path).

use crate::nlp::Nlp;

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
