//! The problems of the suite (the table in [`super`]): their terms with
//! exact derivatives and their builders, as in Hock and Schittkowski.

use super::{optimum, Expected, SuiteProblem};
use ctp_autodiff::{Out, Problem, ProblemBuilder, RowSpec, Scalar, Term, VarSpec};

// ---------------------------------------------------------------------------
// Terms. Each is a plain struct implementing `Term<N>`; the macro only removes
// the boilerplate. The body uses num-dual arithmetic (`x * 2.0`, `powi`, ...).

macro_rules! term {
    ($(#[$m:meta])* $name:ident, $n:literal, $outs:literal, |$x:ident, $out:ident| $body:block) => {
        $(#[$m])*
        struct $name;
        impl Term<$n> for $name {
            fn outputs(&self) -> usize {
                $outs
            }
            fn eval<S: Scalar>(&self, $x: &[S; $n], $out: &mut Out<'_, S>) $body
        }
    };
}

fn c<S: Scalar>(v: f64) -> S {
    S::from(v)
}

term!(
    /// `100 (x2 - x1²)² + (1 - x1)²`
    Rosen2, 2, 1, |x, out| {
        let [a, b] = *x;
        out.set(0, (b - a * a).powi(2) * 100.0 + (c::<S>(1.0) - a).powi(2));
    }
);

term!(
    /// HS004 objective `(x1 + 1)³ / 3 + x2`
    Hs004F, 2, 1, |x, out| {
        out.set(0, (x[0] + 1.0).powi(3) / 3.0 + x[1]);
    }
);

term!(
    /// HS006 objective `(1 - x1)²`
    Hs006F, 1, 1, |x, out| {
        out.set(0, (c::<S>(1.0) - x[0]).powi(2));
    }
);

term!(
    /// HS006 constraint `10 (x2 - x1²) = 0`
    Hs006G, 2, 1, |x, out| {
        out.set(0, (x[1] - x[0] * x[0]) * 10.0);
    }
);

term!(
    /// HS007 objective `ln(1 + x1²) - x2`
    Hs007F, 2, 1, |x, out| {
        out.set(0, (x[0] * x[0] + 1.0).ln() - x[1]);
    }
);

term!(
    /// HS007 constraint `(1 + x1²)² + x2² - 4 = 0`
    Hs007G, 2, 1, |x, out| {
        out.set(0, (x[0] * x[0] + 1.0).powi(2) + x[1] * x[1] - 4.0);
    }
);

term!(
    /// HS013 objective `(x1 - 2)² + x2²`
    Hs013F, 2, 1, |x, out| {
        out.set(0, (x[0] - 2.0).powi(2) + x[1] * x[1]);
    }
);

term!(
    /// HS013 constraint `(1 - x1)³ - x2 >= 0`
    Hs013G, 2, 1, |x, out| {
        out.set(0, (c::<S>(1.0) - x[0]).powi(3) - x[1]);
    }
);

term!(
    /// HS021 objective `0.01 x1² + x2² - 100`
    Hs021F, 2, 1, |x, out| {
        out.set(0, x[0] * x[0] * 0.01 + x[1] * x[1] - 100.0);
    }
);

term!(
    /// HS021 constraint `10 x1 - x2 - 10 >= 0`
    Hs021G, 2, 1, |x, out| {
        out.set(0, x[0] * 10.0 - x[1] - 10.0);
    }
);

term!(
    /// HS035 objective
    /// `9 - 8x1 - 6x2 - 4x3 + 2x1² + 2x2² + x3² + 2x1x2 + 2x1x3`
    Hs035F, 3, 1, |x, out| {
        let [a, b, d] = *x;
        out.set(
            0,
            c::<S>(9.0) - a * 8.0 - b * 6.0 - d * 4.0 + a * a * 2.0 + b * b * 2.0 + d * d
                + a * b * 2.0
                + a * d * 2.0,
        );
    }
);

term!(
    /// HS035 constraint `3 - x1 - x2 - 2 x3 >= 0`
    Hs035G, 3, 1, |x, out| {
        out.set(0, c::<S>(3.0) - x[0] - x[1] - x[2] * 2.0);
    }
);

term!(
    /// HS038 (Colville) objective
    Hs038F, 4, 1, |x, out| {
        let [a, b, d, e] = *x;
        out.set(
            0,
            (b - a * a).powi(2) * 100.0
                + (c::<S>(1.0) - a).powi(2)
                + (e - d * d).powi(2) * 90.0
                + (c::<S>(1.0) - d).powi(2)
                + ((b - 1.0).powi(2) + (e - 1.0).powi(2)) * 10.1
                + (b - 1.0) * (e - 1.0) * 19.8,
        );
    }
);

term!(
    /// HS039 objective `-x1`
    Hs039F, 1, 1, |x, out| {
        out.set(0, -x[0]);
    }
);

term!(
    /// HS039 constraints `x2 - x1³ - x3² = 0`, `x1² - x2 - x4² = 0`
    Hs039G, 4, 2, |x, out| {
        let [a, b, d, e] = *x;
        out.set(0, b - a.powi(3) - d * d);
        out.set(1, a * a - b - e * e);
    }
);

term!(
    /// HS040 objective `-x1 x2 x3 x4`
    Hs040F, 4, 1, |x, out| {
        out.set(0, -(x[0] * x[1] * x[2] * x[3]));
    }
);

term!(
    /// HS040 constraints `x1³ + x2² - 1 = 0`, `x1² x4 - x3 = 0`, `x4² - x2 = 0`
    Hs040G, 4, 3, |x, out| {
        let [a, b, d, e] = *x;
        out.set(0, a.powi(3) + b * b - 1.0);
        out.set(1, a * a * e - d);
        out.set(2, e * e - b);
    }
);

term!(
    /// HS071 objective `x1 x4 (x1 + x2 + x3) + x3`
    Hs071F, 4, 1, |x, out| {
        let [a, b, d, e] = *x;
        out.set(0, a * e * (a + b + d) + d);
    }
);

term!(
    /// HS071 constraints `x1 x2 x3 x4 >= 25`, `x1² + x2² + x3² + x4² = 40`
    Hs071G, 4, 2, |x, out| {
        let [a, b, d, e] = *x;
        out.set(0, a * b * d * e);
        out.set(1, a * a + b * b + d * d + e * e);
    }
);

term!(
    /// HS076 objective
    /// `x1² + 0.5x2² + x3² + 0.5x4² - x1x3 + x3x4 - x1 - 3x2 + x3 - x4`
    Hs076F, 4, 1, |x, out| {
        let [a, b, d, e] = *x;
        out.set(
            0,
            a * a + b * b * 0.5 + d * d + e * e * 0.5 - a * d + d * e - a - b * 3.0 + d - e,
        );
    }
);

term!(
    /// HS076 constraints (all `>= 0`):
    /// `5 - x1 - 2x2 - x3 - x4`, `4 - 3x1 - x2 - 2x3 + x4`, `x2 + 4x3 - 1.5`
    Hs076G, 4, 3, |x, out| {
        let [a, b, d, e] = *x;
        out.set(0, c::<S>(5.0) - a - b * 2.0 - d - e);
        out.set(1, c::<S>(4.0) - a * 3.0 - b - d * 2.0 + e);
        out.set(2, b + d * 4.0 - 1.5);
    }
);

term!(
    /// `x1² + x2²`
    SumSq2, 2, 1, |x, out| {
        out.set(0, x[0] * x[0] + x[1] * x[1]);
    }
);

term!(
    /// `x1 + x2` and `2 x1 + 2 x2` (the same row, scaled)
    DepRows, 2, 2, |x, out| {
        out.set(0, x[0] + x[1]);
        out.set(1, x[0] * 2.0 + x[1] * 2.0);
    }
);

term!(
    /// `x1² + x2²` (disk) and `x1 + x2` (half-plane)
    DiskHalf, 2, 2, |x, out| {
        out.set(0, x[0] * x[0] + x[1] * x[1]);
        out.set(1, x[0] + x[1]);
    }
);

term!(
    /// `(x1 + 1)² + (x2 - 1)² - ln(x1)`: NaN for `x1 < 0`
    NanLog, 2, 1, |x, out| {
        out.set(0, (x[0] + 1.0).powi(2) + (x[1] - 1.0).powi(2) - x[0].ln());
    }
);

// ---------------------------------------------------------------------------

const INF: f64 = f64::INFINITY;

fn vars(b: &mut ProblemBuilder, spec: &[(f64, f64, f64)]) {
    for (i, &(lo, hi, start)) in spec.iter().enumerate() {
        b.add_var(VarSpec {
            name: format!("x{}", i + 1),
            lo,
            hi,
            start,
        });
    }
}

fn free(starts: &[f64]) -> Vec<(f64, f64, f64)> {
    starts.iter().map(|&s| (-INF, INF, s)).collect()
}

fn build(b: ProblemBuilder, name: &str) -> Problem {
    match b.build() {
        Ok(p) => p,
        // The suite is fixed code: a build error is a bug in this file.
        Err(e) => panic!("suite problem {name} does not build: {e}"),
    }
}

fn hs001() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(-INF, INF, -2.0), (-1.5, INF, 1.0)]);
    b.add_objective("f", Rosen2, [0, 1]);
    SuiteProblem {
        name: "hs001",
        problem: build(b, "hs001"),
        expected: optimum(0.0, Some(vec![1.0, 1.0])),
    }
}

fn hs004() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(1.0, INF, 1.125), (0.0, INF, 0.125)]);
    b.add_objective("f", Hs004F, [0, 1]);
    SuiteProblem {
        name: "hs004",
        problem: build(b, "hs004"),
        expected: optimum(8.0 / 3.0, Some(vec![1.0, 0.0])),
    }
}

fn hs006() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[-1.2, 1.0]));
    b.add_objective("f", Hs006F, [0]);
    b.add_constraint("g", Hs006G, [0, 1], vec![RowSpec::eq("g1", 0.0)]);
    SuiteProblem {
        name: "hs006",
        problem: build(b, "hs006"),
        expected: optimum(0.0, Some(vec![1.0, 1.0])),
    }
}

fn hs007() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[2.0, 2.0]));
    b.add_objective("f", Hs007F, [0, 1]);
    b.add_constraint("g", Hs007G, [0, 1], vec![RowSpec::eq("g1", 0.0)]);
    SuiteProblem {
        name: "hs007",
        problem: build(b, "hs007"),
        expected: optimum(-(3.0f64.sqrt()), Some(vec![0.0, 3.0f64.sqrt()])),
    }
}

fn hs013() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(0.0, INF, -2.0), (0.0, INF, -2.0)]);
    b.add_objective("f", Hs013F, [0, 1]);
    b.add_constraint("g", Hs013G, [0, 1], vec![RowSpec::ge("g1", 0.0)]);
    SuiteProblem {
        name: "hs013",
        problem: build(b, "hs013"),
        expected: Expected::Degenerate {
            objective: 1.0,
            x: Some(vec![1.0, 0.0]),
            f_tol: 2e-2,
            x_tol: 2e-2,
        },
    }
}

fn hs021() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(2.0, 50.0, -1.0), (-50.0, 50.0, -1.0)]);
    b.add_objective("f", Hs021F, [0, 1]);
    b.add_constraint("g", Hs021G, [0, 1], vec![RowSpec::ge("g1", 0.0)]);
    SuiteProblem {
        name: "hs021",
        problem: build(b, "hs021"),
        expected: optimum(-99.96, Some(vec![2.0, 0.0])),
    }
}

fn hs035() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(0.0, INF, 0.5), (0.0, INF, 0.5), (0.0, INF, 0.5)]);
    b.add_objective("f", Hs035F, [0, 1, 2]);
    b.add_constraint("g", Hs035G, [0, 1, 2], vec![RowSpec::ge("g1", 0.0)]);
    SuiteProblem {
        name: "hs035",
        problem: build(b, "hs035"),
        expected: optimum(1.0 / 9.0, Some(vec![4.0 / 3.0, 7.0 / 9.0, 4.0 / 9.0])),
    }
}

fn hs038() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(
        &mut b,
        &[
            (-10.0, 10.0, -3.0),
            (-10.0, 10.0, -1.0),
            (-10.0, 10.0, -3.0),
            (-10.0, 10.0, -1.0),
        ],
    );
    b.add_objective("f", Hs038F, [0, 1, 2, 3]);
    SuiteProblem {
        name: "hs038",
        problem: build(b, "hs038"),
        expected: optimum(0.0, Some(vec![1.0; 4])),
    }
}

fn hs039() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[2.0; 4]));
    b.add_objective("f", Hs039F, [0]);
    b.add_constraint(
        "g",
        Hs039G,
        [0, 1, 2, 3],
        vec![RowSpec::eq("g1", 0.0), RowSpec::eq("g2", 0.0)],
    );
    SuiteProblem {
        name: "hs039",
        problem: build(b, "hs039"),
        expected: optimum(-1.0, Some(vec![1.0, 1.0, 0.0, 0.0])),
    }
}

fn hs040() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[0.8; 4]));
    b.add_objective("f", Hs040F, [0, 1, 2, 3]);
    b.add_constraint(
        "g",
        Hs040G,
        [0, 1, 2, 3],
        vec![
            RowSpec::eq("g1", 0.0),
            RowSpec::eq("g2", 0.0),
            RowSpec::eq("g3", 0.0),
        ],
    );
    let p = |e: f64| 2.0f64.powf(e);
    SuiteProblem {
        name: "hs040",
        problem: build(b, "hs040"),
        expected: optimum(
            -0.25,
            Some(vec![p(-1.0 / 3.0), p(-0.5), p(-11.0 / 12.0), p(-0.25)]),
        ),
    }
}

fn hs071() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(
        &mut b,
        &[
            (1.0, 5.0, 1.0),
            (1.0, 5.0, 5.0),
            (1.0, 5.0, 5.0),
            (1.0, 5.0, 1.0),
        ],
    );
    b.add_objective("f", Hs071F, [0, 1, 2, 3]);
    b.add_constraint(
        "g",
        Hs071G,
        [0, 1, 2, 3],
        vec![RowSpec::ge("prod", 25.0), RowSpec::eq("sumsq", 40.0)],
    );
    SuiteProblem {
        name: "hs071",
        problem: build(b, "hs071"),
        expected: optimum(
            17.0140173,
            Some(vec![1.0, 4.74299963, 3.82114998, 1.37940829]),
        ),
    }
}

fn hs076() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(0.0, INF, 0.5); 4]);
    b.add_objective("f", Hs076F, [0, 1, 2, 3]);
    b.add_constraint(
        "g",
        Hs076G,
        [0, 1, 2, 3],
        vec![
            RowSpec::ge("g1", 0.0),
            RowSpec::ge("g2", 0.0),
            RowSpec::ge("g3", 0.0),
        ],
    );
    SuiteProblem {
        name: "hs076",
        problem: build(b, "hs076"),
        expected: optimum(
            -103.0 / 22.0,
            Some(vec![3.0 / 11.0, 23.0 / 11.0, 0.0, 6.0 / 11.0]),
        ),
    }
}

fn dependent_rows() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[2.0, -1.0]));
    b.add_objective("f", SumSq2, [0, 1]);
    b.add_constraint(
        "g",
        DepRows,
        [0, 1],
        vec![RowSpec::ge("g1", 1.0), RowSpec::ge("g2", 2.0)],
    );
    SuiteProblem {
        name: "dependent_rows",
        problem: build(b, "dependent_rows"),
        expected: optimum(0.5, Some(vec![0.5, 0.5])),
    }
}

fn rosenbrock_2d() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[-1.2, 1.0]));
    b.add_objective("f", Rosen2, [0, 1]);
    SuiteProblem {
        name: "rosenbrock_2d",
        problem: build(b, "rosenbrock_2d"),
        expected: optimum(0.0, Some(vec![1.0, 1.0])),
    }
}

fn rosenbrock_ext10() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    let starts: Vec<f64> = (0..10)
        .map(|i| if i % 2 == 0 { -1.2 } else { 1.0 })
        .collect();
    vars(&mut b, &free(&starts));
    for k in 0..5 {
        b.add_objective(format!("f{k}"), Rosen2, [2 * k, 2 * k + 1]);
    }
    SuiteProblem {
        name: "rosenbrock_ext10",
        problem: build(b, "rosenbrock_ext10"),
        expected: optimum(0.0, Some(vec![1.0; 10])),
    }
}

fn rosenbrock_box() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &[(-INF, 0.5, -1.2), (-INF, INF, 1.0)]);
    b.add_objective("f", Rosen2, [0, 1]);
    SuiteProblem {
        name: "rosenbrock_box",
        problem: build(b, "rosenbrock_box"),
        expected: optimum(0.25, Some(vec![0.5, 0.25])),
    }
}

fn infeasible() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[0.5, 0.0]));
    b.add_objective("f", SumSq2, [0, 1]);
    b.add_constraint(
        "g",
        DiskHalf,
        [0, 1],
        vec![RowSpec::le("disk", 1.0), RowSpec::ge("halfplane", 3.0)],
    );
    SuiteProblem {
        name: "infeasible_disk_halfplane",
        problem: build(b, "infeasible_disk_halfplane"),
        expected: Expected::Infeasible,
    }
}

/// `min (x1+1)² + (x2-1)² - ln(x1)` from `(10, 1)`, no bounds: the Newton
/// step from `x1 = 10` is `-21.9 / 2.01 = -10.9`, to `x1 = -0.9` where `ln`
/// is NaN (and a trust region of the size of `x0`, 10.05, still ends at
/// `x1 = -0.05`). Stationarity `2(x1+1) = 1/x1` gives `x1* = (sqrt(3) - 1) / 2`,
/// `x2* = 1`, `f* = (x1*+1)² - ln(x1*) = 1 + sqrt(3)/2 - ln(x1*)`
/// (= 2.87107791...).
fn nan_log() -> SuiteProblem {
    let mut b = ProblemBuilder::new();
    vars(&mut b, &free(&[10.0, 1.0]));
    b.add_objective("f", NanLog, [0, 1]);
    let x1 = (3.0f64.sqrt() - 1.0) / 2.0;
    let f = (x1 + 1.0).powi(2) - x1.ln();
    SuiteProblem {
        name: "nan_log",
        problem: build(b, "nan_log"),
        expected: Expected::NanRegion {
            objective: f,
            x: Some(vec![x1, 1.0]),
        },
    }
}

/// Every problem of the suite, in a fixed order.
pub(super) fn problems() -> Vec<SuiteProblem> {
    vec![
        hs001(),
        hs004(),
        hs006(),
        hs007(),
        hs013(),
        hs021(),
        hs035(),
        hs038(),
        hs039(),
        hs040(),
        hs071(),
        hs076(),
        dependent_rows(),
        rosenbrock_2d(),
        rosenbrock_ext10(),
        rosenbrock_box(),
        infeasible(),
        nan_log(),
    ]
}
