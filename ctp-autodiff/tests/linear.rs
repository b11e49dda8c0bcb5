//! Linear-input terms: the fast path (duals over the K inputs, mapped back)
//! against the plain derivatives of the same term and finite differences.

use ctp_autodiff::check::{check_nlp, dense_hessian, dense_jacobian};
use ctp_autodiff::{Composed, LinearTerm, Nlp, Out, ProblemBuilder, RowSpec, Scalar, VarSpec};

/// Two rows of two inputs; the inputs are two different combinations of the
/// five variables on either side of `x[4] = 0` (two pieces).
#[derive(Clone)]
struct Bent;

impl LinearTerm<5, 2> for Bent {
    fn outputs(&self) -> usize {
        2
    }
    fn inputs(&self) -> [[f64; 5]; 2] {
        self.inputs_of(0)
    }
    fn pieces(&self) -> usize {
        2
    }
    fn inputs_of(&self, p: usize) -> [[f64; 5]; 2] {
        if p == 0 {
            [[1.0, 2.0, 0.0, 0.0, 0.5], [0.0, 0.0, 1.0, -1.0, 0.0]]
        } else {
            [[0.0, 1.0, 3.0, 0.0, 0.0], [1.0, 0.0, 0.0, 2.0, -0.5]]
        }
    }
    fn piece(&self, x: &[f64; 5]) -> usize {
        usize::from(x[4] > 0.0)
    }
    fn eval<S: Scalar>(&self, u: &[S; 2], out: &mut Out<'_, S>) {
        out.set(0, u[0].sin() * u[1] * u[1]);
        out.set(1, (u[0] * u[1]).exp() + u[1].powi(3));
    }
}

/// Five free variables starting at `x`.
fn free_vars(b: &mut ProblemBuilder, x: &[f64; 5]) -> [usize; 5] {
    std::array::from_fn(|i| {
        b.add_var(VarSpec {
            name: format!("x{i}"),
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
            start: x[i],
        })
    })
}

fn build(x: &[f64; 5]) -> impl Nlp {
    let mut b = ProblemBuilder::new();
    let vars = free_vars(&mut b, x);
    let rows = vec![RowSpec::ge("r0", 0.0), RowSpec::ge("r1", 0.0)];
    b.add_linear_constraint("bent", Bent, vars, rows);
    b.add_linear_objective("cost", Cost, vars);
    b.build().unwrap()
}

/// One objective input: a fixed combination.
#[derive(Clone)]
struct Cost;

impl LinearTerm<5, 1> for Cost {
    fn outputs(&self) -> usize {
        1
    }
    fn inputs(&self) -> [[f64; 5]; 1] {
        [[0.3, -0.2, 0.1, 0.0, 0.7]]
    }
    fn eval<S: Scalar>(&self, u: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, u[0].cosh());
    }
}

#[test]
fn linear_path_equals_plain_path_and_finite_differences() {
    for x in [
        [0.3, -0.7, 0.2, 0.9, -0.4],
        [0.3, -0.7, 0.2, 0.9, 0.4],
        [1.1, 0.2, -0.5, 0.1, 2.0],
    ] {
        let fast = build(&x);
        let lambda = [0.7, -1.3];
        let rep = check_nlp(&fast, &x, 1.0, &lambda, 1e-6, None);
        assert!(rep.max() < 1e-6, "{rep:?}");
        // the plain reference: the objective as a row (weight 1 like sigma)
        let mut b = ProblemBuilder::new();
        let vars = free_vars(&mut b, &x);
        b.add_constraint(
            "bent",
            Composed::<_, 2>(Bent),
            vars,
            vec![RowSpec::ge("r0", 0.0), RowSpec::ge("r1", 0.0)],
        );
        b.add_objective("cost", Composed::<_, 1>(Cost), vars);
        let plain = b.build().unwrap();
        let (mut c1, mut c2) = ([0.0; 2], [0.0; 2]);
        fast.constraints(&x, &mut c1);
        plain.constraints(&x, &mut c2);
        assert_eq!(c1, c2, "values are summed in the same order");
        assert_eq!(fast.objective(&x), plain.objective(&x));
        let close = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .all(|(p, q)| (p - q).abs() <= 1e-12 * (1.0 + q.abs()))
        };
        assert!(close(
            &dense_jacobian(&fast, &x),
            &dense_jacobian(&plain, &x)
        ));
        assert!(close(
            &dense_hessian(&fast, &x, 1.0, &lambda),
            &dense_hessian(&plain, &x, 1.0, &lambda)
        ));
        let (mut g1, mut g2) = ([0.0; 5], [0.0; 5]);
        fast.gradient(&x, &mut g1);
        plain.gradient(&x, &mut g2);
        assert!(close(&g1, &g2));
    }
}

#[test]
fn linear_terms_are_validated_like_plain_ones() {
    let mut b = ProblemBuilder::new();
    let v = b.add_var(VarSpec {
        name: "x".into(),
        lo: 0.0,
        hi: 1.0,
        start: 0.5,
    });
    // wrong number of row specs, duplicate variable
    b.add_linear_constraint("bent", Bent, [v, v, v, v, v], vec![RowSpec::ge("r", 0.0)]);
    assert!(b.build().is_err());
    let mut b = ProblemBuilder::new();
    let vars: [usize; 5] = std::array::from_fn(|i| {
        b.add_var(VarSpec {
            name: format!("x{i}"),
            lo: 0.0,
            hi: 1.0,
            start: 0.5,
        })
    });
    b.add_linear_objective("bent-as-cost", Bent, vars);
    assert!(b.build().is_err(), "a two-row term is not an objective");
}
