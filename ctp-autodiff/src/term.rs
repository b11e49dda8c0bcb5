//! Terms: small functions generic over the scalar, and their exact derivatives.

use crate::trace::Traced;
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
    /// Whether every row is affine in `x`: the term then adds no entries to
    /// the Hessian structure of the problem and is skipped when the
    /// Hessian is evaluated (a term that reads two aircraft's variables
    /// would otherwise couple their Hessian blocks). [`crate::check::check_term`]
    /// holds a term that says so to a zero Hessian.
    fn linear(&self) -> bool {
        false
    }
    /// Optionally, the weighted Hessian `h += sum_i w_i d^2 row_i / dx^2`
    /// (full, symmetric) by a term that knows a cheaper way than dual
    /// numbers of size `N` (e.g. rows that are sums of functions of a few
    /// variables each, with [`second_order`] for the pieces). Returns
    /// `false` (the default) to let the framework use dual numbers
    /// ([`dual_hessian`]); a term that returns `true` must give the same
    /// matrix to rounding, which its tests check against [`dual_hessian`].
    fn hessian(&self, x: &[f64; N], w: &[f64], h: &mut [[f64; N]; N]) -> bool {
        let _ = (x, w, h);
        false
    }
}

/// `h += sum_i w_i d^2 row_i / dx^2` of a [`Term`] by dual numbers of size
/// `N` (what [`TermBlock`] does unless the term gives [`Term::hessian`]).
/// Returns whether any row had second derivatives.
pub fn dual_hessian<T: Term<N>, const N: usize>(
    term: &T,
    x0: &[f64; N],
    w: &[f64],
    h: &mut [[f64; N]; N],
) -> bool {
    weighted_dual_hessian(x0, w, h, |x, out| term.eval(x, out))
}

/// `h += sum_i w_i d^2 row_i / dx^2` of the rows `eval` writes, by dual
/// numbers of size `K` at `x0`; whether any row had second derivatives.
fn weighted_dual_hessian<const K: usize>(
    x0: &[f64; K],
    w: &[f64],
    h: &mut [[f64; K]; K],
    eval: impl FnOnce(&[Dual2SVec64<K>; K], &mut Out<'_, Dual2SVec64<K>>),
) -> bool {
    let x: [Dual2SVec64<K>; K] = std::array::from_fn(|i| Dual2SVec64::from_re(x0[i]).derivative(i));
    let mut any = false;
    let mut sink = |i: usize, v: Dual2SVec64<K>| {
        let wi = w[i];
        if wi == 0.0 {
            return;
        }
        if let Derivative(Some(m)) = &v.v2 {
            any = true;
            for (a, row) in h.iter_mut().enumerate() {
                for (b, e) in row.iter_mut().enumerate() {
                    *e += wi * m[(a, b)];
                }
            }
        }
    };
    eval(&x, &mut Out::new(&mut sink));
    any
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
    /// Every row is affine ([`Term::linear`]): no Hessian entries.
    fn linear(&self) -> bool {
        false
    }
    /// Record the rows as expressions of the global variables `x` (the
    /// recording scalar of [`crate::trace`]) into `out`; `false` when the
    /// kernel cannot (the default: a kernel not written over [`Scalar`]).
    fn record(&self, x: &[Traced], out: &mut [Traced]) -> bool {
        let _ = (x, out);
        false
    }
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

    fn linear(&self) -> bool {
        self.term.linear()
    }

    fn record(&self, x: &[Traced], out: &mut [Traced]) -> bool {
        let local: [Traced; N] = std::array::from_fn(|i| x[self.vars[i]]);
        let mut sink = |i: usize, v: Traced| out[i] = v;
        self.term.eval(&local, &mut Out::new(&mut sink));
        true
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
        let local: [f64; N] = std::array::from_fn(|i| x[self.vars[i]]);
        let mut h = [[0.0; N]; N];
        if !self.term.hessian(&local, w, &mut h) {
            // (the lower triangle straight from the dual numbers: no N x N
            // copy on the common path)
            let xd: [Dual2SVec64<N>; N] =
                std::array::from_fn(|i| Dual2SVec64::from_re(local[i]).derivative(i));
            let mut sink = |i: usize, v: Dual2SVec64<N>| {
                let wi = w[i];
                if wi == 0.0 {
                    return;
                }
                if let Derivative(Some(m)) = &v.v2 {
                    let mut k = 0;
                    for a in 0..N {
                        for b in 0..=a {
                            hess[k] += wi * m[(a, b)];
                            k += 1;
                        }
                    }
                }
            };
            self.term.eval(&xd, &mut Out::new(&mut sink));
            return;
        }
        let mut k = 0;
        for (a, row) in h.iter().enumerate() {
            for &v in &row[..=a] {
                hess[k] += v;
                k += 1;
            }
        }
    }
}

/// A term that reads its `N` variables only through `K < N` fixed linear
/// combinations `u = A x` (e.g. a spline's position and derivatives at a
/// fixed parameter, which are linear in the control points). The framework
/// differentiates `eval` with respect to `u` (dual numbers of size `K`, so a
/// Hessian costs `(K/N)^2` of the plain term's) and maps back exactly:
/// `J_x = J_u A`, `H_x = A' H_u A`.
///
/// A term whose map is only *piecewise* constant (e.g. the four control
/// points of the spline span a moving parameter falls in: the others have
/// zero derivatives there) has several `pieces`, each a fixed map, and says
/// at each point which one holds ([`LinearTerm::piece`]); the chain rule
/// holds wherever the piece is locally constant, which is exactly where such
/// a term is smooth.
pub trait LinearTerm<const N: usize, const K: usize>: Send + Sync + 'static {
    /// Number of rows the term produces (1 for an objective term).
    fn outputs(&self) -> usize;
    /// The rows of `A` of piece 0: `u[k] = sum_i a[k][i] x[i]`.
    fn inputs(&self) -> [[f64; N]; K];
    /// Number of pieces (1: the map is fixed).
    fn pieces(&self) -> usize {
        1
    }
    /// The map of piece `p` (`p < pieces()`).
    fn inputs_of(&self, p: usize) -> [[f64; N]; K] {
        let _ = p;
        self.inputs()
    }
    /// The piece that holds at the local point `x`.
    fn piece(&self, x: &[f64; N]) -> usize {
        let _ = x;
        0
    }
    /// Evaluate the rows at the inputs `u`.
    fn eval<S: Scalar>(&self, u: &[S; K], out: &mut Out<'_, S>);
    /// Optionally, the weighted Hessian with respect to `u`,
    /// `hu += sum_i w_i d^2 row_i / du^2`, by a term that knows a cheaper
    /// way than dual numbers of size `K` (typically a second-order chain
    /// rule through a few intermediate quantities, with [`second_order`]
    /// for the pieces). Returns `false` (the default) to let the framework
    /// use dual numbers ([`dual_hessian_u`]); a term that returns `true`
    /// must give the same matrix to rounding, which its tests check
    /// against [`dual_hessian_u`].
    fn hessian_u(&self, u: &[f64; K], w: &[f64], hu: &mut [[f64; K]; K]) -> bool {
        let _ = (u, w, hu);
        false
    }
    /// The rows as functions of the `N` variables that hold at every point,
    /// also off the piece that holds at a given one: what the export
    /// records ([`crate::trace`]). The default composes [`LinearTerm::eval`]
    /// with the map of a term of one piece, and returns `false` (cannot)
    /// for a term of several pieces, which overrides it to say how it
    /// switches between them (with [`crate::trace::select_less`]).
    fn eval_x<S: Scalar>(&self, x: &[S; N], out: &mut Out<'_, S>) -> bool {
        if self.pieces() > 1 {
            return false;
        }
        let a = self.inputs();
        self.eval(&apply_map(&a, x), out);
        true
    }
}

/// `u = A x` in scalars, summed in the order of `x` over the nonzeros of
/// each row (what [`Composed`] and [`LinearBlock`] compute).
fn apply_map<S: Scalar, const N: usize, const K: usize>(a: &[[f64; N]; K], x: &[S; N]) -> [S; K] {
    std::array::from_fn(|k| {
        let mut s = S::from(0.0);
        for (ai, xi) in a[k].iter().zip(x) {
            if *ai != 0.0 {
                s += *xi * *ai;
            }
        }
        s
    })
}

/// `hu += sum_i w_i d^2 row_i / du^2` of a [`LinearTerm`] by dual numbers of
/// size `K` (what [`LinearBlock`] does unless the term gives
/// [`LinearTerm::hessian_u`]). Returns whether any row had second
/// derivatives.
pub fn dual_hessian_u<T: LinearTerm<N, K>, const N: usize, const K: usize>(
    term: &T,
    u0: &[f64; K],
    w: &[f64],
    hu: &mut [[f64; K]; K],
) -> bool {
    weighted_dual_hessian(u0, w, hu, |u, out| term.eval(u, out))
}

/// Value, gradient and Hessian of one row with respect to `M` inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SecondOrder<const M: usize> {
    /// Value.
    pub value: f64,
    /// Gradient.
    pub grad: [f64; M],
    /// Hessian (symmetric, full).
    pub hess: [[f64; M]; M],
}

impl<const M: usize> Default for SecondOrder<M> {
    fn default() -> Self {
        Self {
            value: 0.0,
            grad: [0.0; M],
            hess: [[0.0; M]; M],
        }
    }
}

/// Evaluates `f` at `z` with dual numbers of size `M` and hands each row's
/// [`SecondOrder`] to `row(i, ..)`: the pieces of a second-order chain rule
/// ([`LinearTerm::hessian_u`]) without touching the dual-number types.
pub fn second_order<const M: usize>(
    z: &[f64; M],
    f: impl FnOnce(&[Dual2SVec64<M>; M], &mut Out<'_, Dual2SVec64<M>>),
    mut row: impl FnMut(usize, &SecondOrder<M>),
) {
    let zd: [Dual2SVec64<M>; M] = std::array::from_fn(|k| Dual2SVec64::from_re(z[k]).derivative(k));
    let mut sink = |i: usize, v: Dual2SVec64<M>| {
        let mut r = SecondOrder::<M> {
            value: v.re,
            ..SecondOrder::default()
        };
        if let Derivative(Some(g)) = &v.v1 {
            for (k, e) in r.grad.iter_mut().enumerate() {
                *e = g[k];
            }
        }
        if let Derivative(Some(h)) = &v.v2 {
            for (p, hrow) in r.hess.iter_mut().enumerate() {
                for (q, e) in hrow.iter_mut().enumerate() {
                    *e = h[(p, q)];
                }
            }
        }
        row(i, &r);
    };
    f(&zd, &mut Out::new(&mut sink));
}

/// A [`LinearTerm`] seen as an ordinary [`Term`] of its `N` variables
/// (differentiated through all `N`): the reference the fast path is tested
/// against, and a way to use such a term wherever a [`Term`] is expected.
pub struct Composed<T, const K: usize>(pub T);

impl<T: LinearTerm<N, K>, const N: usize, const K: usize> Term<N> for Composed<T, K> {
    fn outputs(&self) -> usize {
        self.0.outputs()
    }
    fn eval<S: Scalar>(&self, x: &[S; N], out: &mut Out<'_, S>) {
        let a = self.0.inputs_of(self.0.piece(&x.map(|v| v.real())));
        self.0.eval(&apply_map(&a, x), out);
    }
}

/// The nonzeros `(k, i, a_ki)` of one map, by row `k`.
struct SparseMap {
    entries: Vec<(usize, usize, f64)>,
}

impl SparseMap {
    fn new<const N: usize, const K: usize>(a: &[[f64; N]; K]) -> Self {
        let mut entries = Vec::new();
        for (k, row) in a.iter().enumerate() {
            for (i, &v) in row.iter().enumerate() {
                if v != 0.0 {
                    entries.push((k, i, v));
                }
            }
        }
        SparseMap { entries }
    }
    /// `u = A x` (summed in the order of `x`, like [`Composed`]).
    fn apply<const K: usize>(&self, x: &[f64]) -> [f64; K] {
        let mut u = [0.0; K];
        for &(k, i, a) in &self.entries {
            u[k] += x[i] * a;
        }
        u
    }
}

/// A [`LinearTerm`] bound to the global variables it reads.
pub struct LinearBlock<T, const N: usize, const K: usize> {
    term: T,
    vars: [usize; N],
    maps: Vec<SparseMap>,
}

impl<T: LinearTerm<N, K>, const N: usize, const K: usize> LinearBlock<T, N, K> {
    /// Bind `term` to global variables `vars` (reads its maps once).
    pub fn new(term: T, vars: [usize; N]) -> Self {
        let maps = (0..term.pieces().max(1))
            .map(|p| SparseMap::new(&term.inputs_of(p)))
            .collect();
        Self { term, vars, maps }
    }

    /// The map and the inputs at the global point `x`.
    fn map_at(&self, x: &[f64]) -> (&SparseMap, [f64; K]) {
        let local: [f64; N] = std::array::from_fn(|i| x[self.vars[i]]);
        let map = if self.maps.len() > 1 {
            &self.maps[self.term.piece(&local).min(self.maps.len() - 1)]
        } else {
            &self.maps[0]
        };
        (map, map.apply(&local))
    }
}

impl<T: LinearTerm<N, K>, const N: usize, const K: usize> Kernel for LinearBlock<T, N, K> {
    fn vars(&self) -> &[usize] {
        &self.vars
    }

    fn outputs(&self) -> usize {
        self.term.outputs()
    }

    fn record(&self, x: &[Traced], out: &mut [Traced]) -> bool {
        let local: [Traced; N] = std::array::from_fn(|i| x[self.vars[i]]);
        let mut sink = |i: usize, v: Traced| out[i] = v;
        self.term.eval_x(&local, &mut Out::new(&mut sink))
    }

    fn value(&self, x: &[f64], out: &mut [f64]) {
        let (_, u) = self.map_at(x);
        let mut sink = |i: usize, v: f64| out[i] = v;
        self.term.eval(&u, &mut Out::new(&mut sink));
    }

    fn jacobian(&self, x: &[f64], out: &mut [f64], jac: &mut [f64]) {
        let (map, u0) = self.map_at(x);
        let u: [DualSVec64<K>; K] =
            std::array::from_fn(|k| DualSVec64::from_re(u0[k]).derivative(k));
        let mut sink = |i: usize, v: DualSVec64<K>| {
            out[i] = v.re;
            let row = &mut jac[i * N..(i + 1) * N];
            row.fill(0.0);
            if let Some(g) = &v.eps.0 {
                for &(k, col, a) in &map.entries {
                    row[col] += g[k] * a;
                }
            }
        };
        self.term.eval(&u, &mut Out::new(&mut sink));
    }

    fn hessian_add(&self, x: &[f64], w: &[f64], hess: &mut [f64]) {
        let (map, u0) = self.map_at(x);
        // Weighted Hessian with respect to u, then A' H_u A.
        let mut hu = [[0.0; K]; K];
        let any =
            self.term.hessian_u(&u0, w, &mut hu) || dual_hessian_u(&self.term, &u0, w, &mut hu);
        if !any {
            return;
        }
        // t = H_u A  (K x N), then H_x[a][b] = sum_p A[p][a] t[p][b]
        let mut t = [[0.0; N]; K];
        for &(q, col, a) in &map.entries {
            for p in 0..K {
                t[p][col] += hu[p][q] * a;
            }
        }
        for &(p, ia, a) in &map.entries {
            let base = ia * (ia + 1) / 2;
            for (ib, h) in hess[base..=base + ia].iter_mut().enumerate() {
                *h += a * t[p][ib];
            }
        }
    }
}
