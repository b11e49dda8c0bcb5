//! The nonlinear-program interface every solver backend consumes.

/// A fixed sparsity pattern in coordinate form (0-based).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Sparsity {
    /// Row index of each nonzero.
    pub rows: Vec<usize>,
    /// Column index of each nonzero.
    pub cols: Vec<usize>,
}

impl Sparsity {
    /// Number of stored nonzeros.
    pub fn nnz(&self) -> usize {
        self.rows.len()
    }
}

/// A smooth nonlinear program
///
/// ```text
///   min f(x)   s.t.   x_l <= x <= x_u,   g_l <= g(x) <= g_u
/// ```
///
/// with exact sparse derivatives. Equalities have `g_l == g_u`; missing bounds
/// are `±f64::INFINITY`. The Hessian is that of the Lagrangian
/// `sigma f(x) + sum_i lambda_i g_i(x)`, lower triangle only (`row >= col`).
///
/// Evaluations never panic on non-finite input; they return non-finite
/// values, which the backends detect and report as an evaluation error.
pub trait Nlp: Send + Sync {
    /// Number of variables.
    fn num_vars(&self) -> usize;
    /// Number of constraint rows.
    fn num_cons(&self) -> usize;
    /// Variable bounds `(x_l, x_u)`.
    fn var_bounds(&self) -> (&[f64], &[f64]);
    /// Constraint bounds `(g_l, g_u)`.
    fn con_bounds(&self) -> (&[f64], &[f64]);
    /// The starting point.
    fn initial_point(&self) -> &[f64];
    /// Objective value.
    fn objective(&self, x: &[f64]) -> f64;
    /// Dense objective gradient.
    fn gradient(&self, x: &[f64], grad: &mut [f64]);
    /// Constraint values.
    fn constraints(&self, x: &[f64], g: &mut [f64]);
    /// Jacobian sparsity (fixed).
    fn jacobian_structure(&self) -> &Sparsity;
    /// Jacobian values in the order of [`Nlp::jacobian_structure`].
    fn jacobian_values(&self, x: &[f64], vals: &mut [f64]);
    /// Lower-triangular Hessian-of-the-Lagrangian sparsity (fixed).
    fn hessian_structure(&self) -> &Sparsity;
    /// Hessian values of `sigma f + lambda^T g` in structure order.
    fn hessian_values(&self, x: &[f64], sigma: f64, lambda: &[f64], vals: &mut [f64]);
    /// Human-readable name of variable `i`.
    fn var_name(&self, i: usize) -> String {
        format!("x[{i}]")
    }
    /// Human-readable name of constraint row `i`.
    fn con_name(&self, i: usize) -> String {
        format!("g[{i}]")
    }
}
