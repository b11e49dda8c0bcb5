//! A subset of a kernel's rows: the rows of a term that a place needs.
//!
//! A refinement point of a path term needs only the rows that were violated
//! between the samples there (a speed bound, not the whole flight envelope);
//! [`Select`] keeps those rows of a [`Kernel`] and evaluates the rest only as
//! the inner kernel must. Values, the Jacobian block and the weighted
//! Hessian are the inner kernel's, restricted (Hessian weights of the rows
//! left out are zero), so the derivatives are exactly the inner kernel's.

use crate::term::Kernel;
use crate::trace::Traced;

/// The rows `rows` (local indices of `inner`, increasing) of `inner`.
pub struct Select {
    inner: Box<dyn Kernel>,
    rows: Vec<usize>,
}

impl Select {
    /// Keep rows `rows` of `inner`; `None` unless they are increasing and
    /// within its outputs.
    pub fn new(inner: Box<dyn Kernel>, rows: Vec<usize>) -> Option<Self> {
        let n = inner.outputs();
        let ok = rows.windows(2).all(|w| w[0] < w[1]) && rows.iter().all(|&r| r < n);
        ok.then_some(Self { inner, rows })
    }

    /// The kernel keeping `rows` of `inner`: `inner` itself when they are
    /// all of its rows.
    pub fn boxed(inner: Box<dyn Kernel>, rows: Vec<usize>) -> Option<Box<dyn Kernel>> {
        if rows.len() == inner.outputs() && rows.iter().enumerate().all(|(i, &r)| i == r) {
            return Some(inner);
        }
        Self::new(inner, rows).map(|s| Box::new(s) as Box<dyn Kernel>)
    }
}

impl Kernel for Select {
    fn vars(&self) -> &[usize] {
        self.inner.vars()
    }

    fn outputs(&self) -> usize {
        self.rows.len()
    }

    fn value(&self, x: &[f64], out: &mut [f64]) {
        scratch(self.inner.outputs(), |full| {
            self.inner.value(x, full);
            for (o, &r) in out.iter_mut().zip(&self.rows) {
                *o = full[r];
            }
        })
    }

    fn jacobian(&self, x: &[f64], out: &mut [f64], jac: &mut [f64]) {
        let (no, nv) = (self.inner.outputs(), self.inner.vars().len());
        scratch(no * (nv + 1), |buf| {
            let (full, fj) = buf.split_at_mut(no);
            self.inner.jacobian(x, full, fj);
            for (i, &r) in self.rows.iter().enumerate() {
                out[i] = full[r];
                jac[i * nv..(i + 1) * nv].copy_from_slice(&fj[r * nv..(r + 1) * nv]);
            }
        })
    }

    fn hessian_add(&self, x: &[f64], w: &[f64], hess: &mut [f64]) {
        scratch(self.inner.outputs(), |wf| {
            for (&wi, &r) in w.iter().zip(&self.rows) {
                wf[r] = wi;
            }
            self.inner.hessian_add(x, wf, hess);
        })
    }

    fn linear(&self) -> bool {
        self.inner.linear()
    }

    fn record(&self, x: &[Traced], out: &mut [Traced]) -> bool {
        let mut full = vec![Traced::constant(0.0); self.inner.outputs()];
        if !self.inner.record(x, &mut full) {
            return false;
        }
        for (o, &r) in out.iter_mut().zip(&self.rows) {
            *o = full[r];
        }
        true
    }
}

/// Zeroed scratch of `len` values for `f`: on the stack when small (the
/// rows and Jacobian of a path term at one place), so that evaluation
/// allocates nothing there.
fn scratch<R>(len: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    const STACK: usize = 512;
    if len <= STACK {
        let mut a = [0.0; STACK];
        f(&mut a[..len])
    } else {
        f(&mut vec![0.0; len])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::term::{Out, Scalar, Term, TermBlock};

    /// Three rows of two variables, each curved.
    struct Three;
    impl Term<2> for Three {
        fn outputs(&self) -> usize {
            3
        }
        fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
            out.set(0, x[0] * x[1]);
            out.set(1, x[0].sin() + x[1] * x[1]);
            out.set(2, (x[0] * 0.5).exp() - x[1]);
        }
    }

    fn inner() -> Box<dyn Kernel> {
        Box::new(TermBlock::new(Three, [1, 3]))
    }

    #[test]
    fn the_selected_rows_are_the_inner_rows_with_their_derivatives() {
        let x = [0.0, 0.7, 0.0, -1.3];
        let sel = Select::new(inner(), vec![1, 2]).unwrap();
        assert_eq!(sel.outputs(), 2);
        assert_eq!(sel.vars(), &[1, 3]);
        let (mut full, mut fj) = ([0.0; 3], [0.0; 6]);
        inner().jacobian(&x, &mut full, &mut fj);
        let (mut v, mut j) = ([0.0; 2], [0.0; 4]);
        sel.jacobian(&x, &mut v, &mut j);
        assert_eq!(v, [full[1], full[2]]);
        assert_eq!(j, [fj[2], fj[3], fj[4], fj[5]]);
        let mut vv = [0.0; 2];
        sel.value(&x, &mut vv);
        assert_eq!(vv, v);
        // Jacobian against central differences
        let h = 1e-6;
        for (c, &var) in [1usize, 3].iter().enumerate() {
            let (mut xp, mut xm) = (x, x);
            xp[var] += h;
            xm[var] -= h;
            let (mut vp, mut vm) = ([0.0; 2], [0.0; 2]);
            sel.value(&xp, &mut vp);
            sel.value(&xm, &mut vm);
            for r in 0..2 {
                let fd = (vp[r] - vm[r]) / (2.0 * h);
                assert!((fd - j[r * 2 + c]).abs() < 1e-7, "row {r} var {var}");
            }
        }
        // the weighted Hessian is the inner one with the other rows at 0
        let (mut hs, mut hi) = ([0.0; 3], [0.0; 3]);
        sel.hessian_add(&x, &[2.0, -0.5], &mut hs);
        inner().hessian_add(&x, &[0.0, 2.0, -0.5], &mut hi);
        assert_eq!(hs, hi);
        assert!(hs.iter().any(|&e| e != 0.0));
    }

    #[test]
    fn all_rows_keep_the_kernel_and_bad_rows_are_refused() {
        assert_eq!(Select::boxed(inner(), vec![0, 1, 2]).unwrap().outputs(), 3);
        assert!(Select::new(inner(), vec![2, 1]).is_none());
        assert!(Select::new(inner(), vec![3]).is_none());
        assert_eq!(Select::boxed(inner(), vec![0]).unwrap().outputs(), 1);
    }
}
