//! Terms: small functions generic over the scalar, and their exact derivatives.

use num_dual::{Derivative, Dual2SVec64, DualNum, DualSVec64};

/// The scalar a term is written over: `f64`, or a (static) dual number.
///
/// Write terms as `fn eval<S: Scalar>(..)` and use the arithmetic of
/// [`num_dual::DualNum`] (`sqrt`, `atan2`, `exp`, `powi`, ...) and mixed
/// arithmetic with `f64` constants (`x * 2.0`, `x + 1.0`).
pub trait Scalar: DualNum<Primitive = f64> + Copy {
    /// The real part (the value without derivatives), e.g. to pick a
    /// B-spline span or a branch.
    fn real(&self) -> f64 {
        self.re()
    }
}
impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}

/// Where a term writes its rows. `out.set(i, v)` sets row `i` (0-based, local
/// to the term) to `v`. Every row in `0..outputs()` must be set exactly once.
pub struct Out<'a, S> {
    sink: &'a mut dyn FnMut(usize, S),
}

impl<'a, S> Out<'a, S> {
    /// Wrap a sink closure.
    pub fn new(sink: &'a mut dyn FnMut(usize, S)) -> Self {
        Self { sink }
    }
    /// Set row `i` to `v`.
    #[inline]
    pub fn set(&mut self, i: usize, v: S) {
        (self.sink)(i, v)
    }
}

/// A cost or constraint term reading `N` decision variables.
///
/// `N` is a compile-time constant so that the dual numbers used to
/// differentiate the term have static size (they are far faster than the
/// dynamic ones). The variables the term reads are given when it is added to a
/// [`crate::ProblemBuilder`]; `eval` receives their values in that order.
pub trait Term<const N: usize>: Send + Sync + 'static {
    /// Number of rows the term produces (1 for an objective term).
    fn outputs(&self) -> usize;
    /// Evaluate the rows at the local variables `x`.
    fn eval<S: Scalar>(&self, x: &[S; N], out: &mut Out<'_, S>);
}

/// The object-safe face of a term with its variables bound: what the
/// framework stores and evaluates. Implemented by [`TermBlock`]; backends
/// never see it.
pub trait Kernel: Send + Sync {
    /// Global indices of the variables the term reads (all distinct).
    fn vars(&self) -> &[usize];
    /// Number of rows.
    fn outputs(&self) -> usize;
    /// Row values at the global point `x`.
    fn value(&self, x: &[f64], out: &mut [f64]);
    /// Row values and the dense Jacobian block (row-major, `outputs x vars`).
    fn jacobian(&self, x: &[f64], out: &mut [f64], jac: &mut [f64]);
    /// Dense lower triangle (row-major packed: (0,0),(1,0),(1,1),(2,0),...)
    /// of the Hessian of `sum_k w[k] * row_k`, **added** into `hess`.
    fn hessian_add(&self, x: &[f64], w: &[f64], hess: &mut [f64]);
}

/// A [`Term`] bound to the global variables it reads.
pub struct TermBlock<T, const N: usize> {
    term: T,
    vars: [usize; N],
}

impl<T: Term<N>, const N: usize> TermBlock<T, N> {
    /// Bind `term` to global variables `vars`.
    pub fn new(term: T, vars: [usize; N]) -> Self {
        Self { term, vars }
    }
    /// The term.
    pub fn term(&self) -> &T {
        &self.term
    }
}

impl<T: Term<N>, const N: usize> Kernel for TermBlock<T, N> {
    fn vars(&self) -> &[usize] {
        &self.vars
    }

    fn outputs(&self) -> usize {
        self.term.outputs()
    }

    fn value(&self, x: &[f64], out: &mut [f64]) {
        let local: [f64; N] = std::array::from_fn(|i| x[self.vars[i]]);
        let mut sink = |i: usize, v: f64| out[i] = v;
        self.term.eval(&local, &mut Out::new(&mut sink));
    }

    fn jacobian(&self, x: &[f64], out: &mut [f64], jac: &mut [f64]) {
        let local: [DualSVec64<N>; N] =
            std::array::from_fn(|i| DualSVec64::from_re(x[self.vars[i]]).derivative(i));
        let mut sink = |i: usize, v: DualSVec64<N>| {
            out[i] = v.re;
            let row = &mut jac[i * N..(i + 1) * N];
            match &v.eps.0 {
                Some(g) => row.copy_from_slice(g.as_slice()),
                None => row.fill(0.0),
            }
        };
        self.term.eval(&local, &mut Out::new(&mut sink));
    }

    fn hessian_add(&self, x: &[f64], w: &[f64], hess: &mut [f64]) {
        let local: [Dual2SVec64<N>; N] =
            std::array::from_fn(|i| Dual2SVec64::from_re(x[self.vars[i]]).derivative(i));
        let mut sink = |i: usize, v: Dual2SVec64<N>| {
            let wi = w[i];
            if wi == 0.0 {
                return;
            }
            if let Derivative(Some(h)) = &v.v2 {
                let mut k = 0;
                for a in 0..N {
                    for b in 0..=a {
                        hess[k] += wi * h[(a, b)];
                        k += 1;
                    }
                }
            }
        };
        self.term.eval(&local, &mut Out::new(&mut sink));
    }
}
