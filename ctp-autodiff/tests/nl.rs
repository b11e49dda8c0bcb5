//! Recording and `.nl` writing on small problems that use every operation
//! the tape knows: the file read back has the problem's values and first
//! derivatives; terms that cannot be recorded exactly are refused by name.

use ctp_autodiff::check::dense_jacobian;
use ctp_autodiff::nl::{write_nl, Branches, NlOptions};
use ctp_autodiff::nl_read::read_nl;
use ctp_autodiff::num_dual::Dual64;
use ctp_autodiff::trace::{atan2, select_less};
use ctp_autodiff::{
    LinearTerm, Nlp, Out, Problem, ProblemBuilder, RecordError, RowSpec, Scalar, Term, VarSpec,
};

/// Rows with every elementary function and a branch.
struct Everything;
impl Term<3> for Everything {
    fn outputs(&self) -> usize {
        4
    }
    fn eval<S: Scalar>(&self, x: &[S; 3], out: &mut Out<'_, S>) {
        let [a, b, c] = *x;
        out.set(
            0,
            (a * a + b * b).sqrt() + a.sin() * b.cos() - c.exp() / 3.0,
        );
        out.set(
            1,
            (a + 2.0).ln() + b.powi(3) - c.powf(1.5) + a.atan() * b.tanh(),
        );
        let ang = atan2(b, a).unwrap_or_else(|| b.atan2(a));
        out.set(2, ang + (a * b).recip() + a.sinh() - b.cosh() + c.log10());
        let br = select_less(a, b, || a * b - 1.0, || (a - b).powi(2));
        out.set(
            3,
            br + a.abs() + (c * 2.0).tan() + a.asin() * 0.1 + b.acos(),
        );
    }
}

/// An affine row with a constant.
struct Affine;
impl Term<2> for Affine {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        out.set(0, (x[0] * 3.0 - x[1]) / 2.0 + 7.0);
    }
    fn linear(&self) -> bool {
        true
    }
}

/// A term through a linear map.
struct Mapped;
impl LinearTerm<3, 2> for Mapped {
    fn outputs(&self) -> usize {
        1
    }
    fn inputs(&self) -> [[f64; 3]; 2] {
        [[1.0, 0.5, 0.0], [0.0, -1.0, 2.0]]
    }
    fn eval<S: Scalar>(&self, u: &[S; 2], out: &mut Out<'_, S>) {
        out.set(0, u[0] * u[1] + u[0].powi(2));
    }
}

/// Objective terms: nonlinear and affine.
struct Obj;
impl Term<2> for Obj {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        out.set(0, (x[0] - 0.3).powi(2) * (x[1] * x[1] + 1.0).sqrt());
    }
}
struct ObjLin;
impl Term<1> for ObjLin {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, x[0] * 0.25 + 1.0);
    }
}

fn var(name: &str, start: f64) -> VarSpec {
    VarSpec {
        name: name.into(),
        lo: -1.0,
        hi: 1.0,
        start,
    }
}

fn problem() -> Problem {
    let mut b = ProblemBuilder::new();
    let x: Vec<usize> = [0.3, 0.45, 0.2, -0.1]
        .iter()
        .enumerate()
        .map(|(i, &s)| b.add_var(var(&format!("x{i}"), s)))
        .collect();
    b.add_objective("obj", Obj, [x[0], x[1]]);
    b.add_objective("obj_lin", ObjLin, [x[3]]);
    b.add_constraint(
        "everything",
        Everything,
        [x[0], x[1], x[2]],
        (0..4).map(|i| RowSpec::le(format!("e{i}"), 10.0)).collect(),
    );
    b.add_constraint(
        "affine",
        Affine,
        [x[0], x[3]],
        vec![RowSpec::eq("aff", 7.0)],
    );
    b.add_linear_constraint(
        "mapped",
        Mapped,
        [x[1], x[2], x[3]],
        vec![RowSpec::range("map", -1.0, 1.0)],
    );
    b.build().unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

#[test]
fn the_file_has_the_problems_values_and_derivatives_on_both_sides_of_a_branch() {
    let p = problem();
    let rec = p.record().unwrap();
    for branches in [Branches::IfThenElse, Branches::Products] {
        let files = write_nl(
            &rec,
            &NlOptions {
                branches,
                name: "t".into(),
            },
        );
        assert_eq!(files.stats.branches, 1);
        assert_eq!(files.stats.nonlinear_rows, 5);
        let model = read_nl(&files.nl).unwrap();
        // the affine row's constant went into its bounds
        let fr = files.row_order.iter().position(|&r| r == 4).unwrap();
        assert_eq!(model.con_bounds[fr], (0.0, 0.0));
        // a < b at the start; then a > b
        for x in [[0.3, 0.45, 0.2, -0.1], [0.6, 0.1, 0.3, 0.4]] {
            let xf: Vec<f64> = files.var_order.iter().map(|&v| x[v]).collect();
            let (f, g) = model.eval(&xf);
            assert!(close(f, p.objective(&x)));
            let mut own = vec![0.0; p.num_cons()];
            p.constraints(&x, &mut own);
            let jac = dense_jacobian(&p, &x);
            let mut grad = vec![0.0; 4];
            p.gradient(&x, &mut grad);
            for (fr, &r) in files.row_order.iter().enumerate() {
                let g = g[fr] + files.row_constant[fr];
                assert!(close(g, own[r]), "row {r}: {g} {}", own[r]);
            }
            for (q, &v) in files.var_order.iter().enumerate() {
                let xd: Vec<Dual64> = xf
                    .iter()
                    .enumerate()
                    .map(|(k, &c)| {
                        let d = Dual64::from_re(c);
                        if k == q {
                            d.derivative()
                        } else {
                            d
                        }
                    })
                    .collect();
                let (fd, gd) = model.eval(&xd);
                assert!(close(fd.eps, grad[v]));
                for (fr, &r) in files.row_order.iter().enumerate() {
                    assert!(
                        close(gd[fr].eps, jac[r * 4 + v]),
                        "d row {r} / d x{v}: {} {}",
                        gd[fr].eps,
                        jac[r * 4 + v]
                    );
                }
            }
        }
    }
}

struct Branchy;
impl Term<1> for Branchy {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, if x[0].real() > 0.0 { x[0] } else { -x[0] });
    }
}

struct ReadsNaN;
impl Term<1> for ReadsNaN {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, x[0] * f64::NAN);
    }
}

struct Modulo;
impl Term<1> for Modulo {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, x[0] % 2.0);
    }
}

fn one_term<T: Term<1>>(t: T) -> Result<ctp_autodiff::Recorded, RecordError> {
    let mut b = ProblemBuilder::new();
    let v = b.add_var(var("x", 0.5));
    b.add_constraint("the_term", t, [v], vec![RowSpec::ge("r", 0.0)]);
    b.build().unwrap().record()
}

#[test]
fn terms_that_cannot_be_recorded_exactly_are_refused_by_name() {
    let e = one_term(Branchy).unwrap_err();
    assert_eq!(
        e,
        RecordError::Branches {
            term: "the_term".into()
        }
    );
    assert!(e.to_string().contains("the_term"));
    assert_eq!(
        one_term(ReadsNaN).unwrap_err(),
        RecordError::NonFinite {
            term: "the_term".into()
        }
    );
    assert!(matches!(
        one_term(Modulo).unwrap_err(),
        RecordError::Unsupported { term, .. } if term == "the_term"
    ));
}

#[test]
fn a_bad_file_is_an_error_naming_its_line() {
    let p = problem();
    let files = write_nl(&p.record().unwrap(), &NlOptions::default());
    let broken = files.nl.replacen("o2\n", "o99\n", 1);
    let e = read_nl(&broken).unwrap_err();
    assert!(e.message.contains("o99"), "{e}");
    assert!(read_nl("b3 1 1 0\n").is_err());
}
