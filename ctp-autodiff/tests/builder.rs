//! The Hessian pattern is the same whichever index the builder uses (a dense
//! table up to 2048 variables, a hash map beyond): positions in order of
//! first appearance, every block mapped onto them.

use ctp_autodiff::check::check_nlp;
use ctp_autodiff::{Nlp, Out, ProblemBuilder, RowSpec, Scalar, Term, VarSpec};

struct Link;

impl Term<2> for Link {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        out.set(0, (x[0] * x[1]).sin() + x[1] * x[1] * x[0]);
    }
}

fn chain(n: usize) -> impl Nlp {
    let mut b = ProblemBuilder::new();
    for i in 0..n {
        b.add_var(VarSpec {
            name: format!("x{i}"),
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
            start: 0.1 + 0.001 * i as f64,
        });
    }
    // later variable first, so that blocks also read (r, c) with r < c
    for i in 0..n - 1 {
        b.add_constraint(
            format!("link{i}"),
            Link,
            [i + 1, i],
            vec![RowSpec::ge(format!("link{i}"), 0.0)],
        );
    }
    b.add_objective("end", Link, [0, n - 1]);
    b.build().unwrap()
}

#[test]
fn hessian_pattern_is_the_same_on_both_sides_of_the_dense_limit() {
    for n in [50usize, 2100] {
        let p = chain(n);
        let h = p.hessian_structure();
        // the objective's block comes first: (0,0), (n-1,0), (n-1,n-1)
        assert_eq!((h.rows[0], h.cols[0]), (0, 0));
        assert_eq!((h.rows[1], h.cols[1]), (n - 1, 0));
        assert_eq!((h.rows[2], h.cols[2]), (n - 1, n - 1));
        // then the chain: each link adds (i+1,i+1) and (i+1,i) once
        assert_eq!(h.nnz(), 3 + 2 * (n - 2) + 1);
        let mut seen = std::collections::HashSet::new();
        for k in 0..h.nnz() {
            assert!(h.rows[k] >= h.cols[k], "lower triangle");
            assert!(seen.insert((h.rows[k], h.cols[k])), "no duplicates");
        }
        let x: Vec<f64> = (0..n).map(|i| 0.2 + 0.01 * (i % 7) as f64).collect();
        let lambda: Vec<f64> = (0..n - 1).map(|i| 1.0 + (i % 3) as f64).collect();
        let vars: Vec<usize> = vec![0, 1, n / 2, n - 2, n - 1];
        let rep = check_nlp(&p, &x, 1.0, &lambda, 1e-6, Some(&vars));
        assert!(rep.max() < 1e-6, "n = {n}: {rep:?}");
    }
}

/// `x0 - 2 x1`, declared affine (or, to test the check, a term that says
/// so wrongly).
struct Affine {
    claims_linear: bool,
    curved: bool,
}

impl Term<2> for Affine {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        let v = x[0] - x[1] * 2.0;
        out.set(0, if self.curved { v + x[0] * x[1] } else { v });
    }
    fn linear(&self) -> bool {
        self.claims_linear
    }
}

#[test]
fn a_linear_term_adds_no_hessian_entries_and_the_check_holds_it_to_that() {
    use ctp_autodiff::check::check_term;
    use ctp_autodiff::{Kernel, TermBlock};
    let build = |claims_linear: bool| {
        let mut b = ProblemBuilder::new();
        for i in 0..3 {
            b.add_var(VarSpec {
                name: format!("x{i}"),
                lo: f64::NEG_INFINITY,
                hi: f64::INFINITY,
                start: 0.5,
            });
        }
        b.add_objective("end", Link, [0, 1]);
        let t = Affine {
            claims_linear,
            curved: false,
        };
        // reads x0 and x2: couples them only if it has Hessian entries
        b.add_constraint("aff", t, [0, 2], vec![RowSpec::ge("aff", 0.0)]);
        b.build().unwrap()
    };
    let (declared, plain) = (build(true), build(false));
    let pairs = |p: &dyn Nlp| {
        let h = p.hessian_structure();
        (0..h.nnz())
            .map(|k| (h.rows[k], h.cols[k]))
            .collect::<Vec<_>>()
    };
    assert!(pairs(&plain).contains(&(2, 0)));
    assert!(!pairs(&declared).iter().any(|&(r, c)| r == 2 || c == 2));
    // the same Hessian values on the common pattern, and both pass the
    // whole-problem check
    let (x, lambda) = (vec![0.3, -0.7, 1.1], vec![2.5]);
    for p in [&declared, &plain] {
        let rep = check_nlp(p, &x, 1.0, &lambda, 1e-6, None);
        assert!(rep.max() < 1e-6, "{rep:?}");
    }
    // the term check holds a term declared linear to a zero Hessian
    let honest = TermBlock::new(
        Affine {
            claims_linear: true,
            curved: false,
        },
        [0, 2],
    );
    assert!(honest.linear());
    assert!(check_term(&honest, &x, &[1.0]).max() < 1e-8);
    let liar = TermBlock::new(
        Affine {
            claims_linear: true,
            curved: true,
        },
        [0, 2],
    );
    let rep = check_term(&liar, &x, &[1.0]);
    assert!(rep.hessian > 0.1, "{rep:?}");
    let truthful = TermBlock::new(
        Affine {
            claims_linear: false,
            curved: true,
        },
        [0, 2],
    );
    assert!(check_term(&truthful, &x, &[1.0]).max() < 1e-6);
}
