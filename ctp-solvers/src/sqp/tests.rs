//! Unit tests of the SQP's row access and elastic QP.

use super::hessian::Model;
use super::qp::{active_set, elastic, QpData};
use super::rows::{jt_mul, row_viol, within_reach, Csr};

#[test]
fn csr_rows_and_violation() {
    // J = [[1, 0, 2], [0, 3, 0]] given column-major in COO.
    let rows = [0, 1, 0];
    let cols = [0, 1, 2];
    let vals = [1.0, 3.0, 2.0];
    let csr = Csr::new(2, &rows, &cols);
    let d = [1.0, 1.0, 1.0];
    assert_eq!(csr.row_dot(0, &vals, &d), 3.0);
    assert_eq!(csr.row_dot(1, &vals, &d), 3.0);
    assert_eq!(csr.row_norm1(0, &vals), 3.0);
    let mut out = [0.0; 3];
    jt_mul(&rows, &cols, &vals, &[1.0, -1.0], &mut out);
    assert_eq!(out, [1.0, -3.0, 2.0]);
    assert_eq!(row_viol(0.5, 1.0, f64::INFINITY), 0.5);
    assert_eq!(row_viol(2.0, f64::NEG_INFINITY, 1.5), 0.5);
    assert_eq!(row_viol(1.2, 1.0, 1.5), 0.0);
    assert_eq!(row_viol(f64::NAN, 1.0, 1.5), f64::INFINITY);
}

/// The elastic QP over the rows within reach of its step box is the QP
/// over every row: the rows left out are far from their bounds.
#[test]
fn rows_out_of_reach_do_not_change_the_elastic_step() {
    // min 1/2 |d|^2 - d_0 over |d|_inf <= 1 with (row by row)
    // 0: d_0 + d_1 >= 5 (violated at d = 0: elastic),
    // 1: -100 <= d_0 - d_1 <= 100 (2 x 1 away at most: out of reach),
    // 2: d_1 <= 0.25 (within reach; active at the solution),
    // 3: d_0 + 2 d_1 >= -2.5 (2.5 from its bound, |a|_1 = 3: within).
    let (rows, cols) = ([0, 0, 1, 1, 2, 3, 3], [0, 1, 0, 1, 1, 0, 1]);
    let jac = [1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 2.0];
    let csr = Csr::new(4, &rows, &cols);
    let (gl, gu) = (
        [5.0, -100.0, -f64::INFINITY, -2.5],
        [f64::INFINITY, 100.0, 0.25, f64::INFINITY],
    );
    let c = [0.0; 4];
    let h = Model::Dense(vec![1.0, 0.0, 0.0, 1.0]);
    let inf = [f64::INFINITY; 2];
    let q = QpData {
        n: 2,
        h: &h,
        grad: &[-1.0, 0.0],
        c: &c,
        jac: &jac,
        csr: &csr,
        gl: &gl,
        gu: &gu,
        x: &[0.0; 2],
        xl: &[-f64::INFINITY; 2],
        xu: &inf,
        radius: 1.0,
        time_left: 60.0,
    };
    let reach: Vec<usize> = (0..4)
        .filter(|&i| within_reach(&csr, &jac, i, c[i], (gl[i], gu[i]), 1.01 * q.radius))
        .collect();
    assert_eq!(reach, [0, 2, 3]);
    let all = elastic::solve(&q, &[0, 1, 2, 3], 10.0, 4, false).unwrap();
    let trimmed = elastic::solve(&q, &reach, 10.0, 4, false).unwrap();
    // the box and row 2 bind: d = (1, 0.25), row 0 stays elastic
    for (a, b) in all.d.iter().zip(&trimmed.d) {
        assert!((a - b).abs() < 1e-7, "{:?} vs {:?}", all.d, trimmed.d);
    }
    assert!(
        (all.d[0] - 1.0).abs() < 1e-6 && (all.d[1] - 0.25).abs() < 1e-6,
        "{:?}",
        all.d
    );
    assert!((all.lambda[2] - trimmed.lambda[2]).abs() < 1e-6);
    assert_eq!(trimmed.lambda[1], 0.0);
    assert!(all.lambda[1].abs() < 1e-7, "{}", all.lambda[1]);
}

/// Clarabel on the plain QP (the cold QP of `cold_qp = clarabel`) gives
/// the dual active-set method's step and multipliers, with zero
/// multipliers on the inactive sides (its active set starts the next QP),
/// and says `Infeasible` when the rows admit no point.
#[test]
fn the_plain_qp_by_clarabel_is_the_active_set_methods() {
    // min 1/2 |d|^2 - d_0 - d_1 over |d|_inf <= 2 with
    // 0: d_0 + d_1 <= 1 (active: d = (0.5, 0.5), lambda 0.5),
    // 1: d_0 - d_1 >= -3 (inactive).
    let (rows, cols) = ([0, 0, 1, 1], [0, 1, 0, 1]);
    let jac = [1.0, 1.0, 1.0, -1.0];
    let csr = Csr::new(2, &rows, &cols);
    let (gl, gu) = ([-f64::INFINITY, -3.0], [1.0, f64::INFINITY]);
    let c = [0.0; 2];
    let h = Model::Dense(vec![1.0, 0.0, 0.0, 1.0]);
    let q = QpData {
        n: 2,
        h: &h,
        grad: &[-1.0, -1.0],
        c: &c,
        jac: &jac,
        csr: &csr,
        gl: &gl,
        gu: &gu,
        x: &[0.0; 2],
        xl: &[-f64::INFINITY; 2],
        xu: &[f64::INFINITY; 2],
        radius: 2.0,
        time_left: 60.0,
    };
    let by_clarabel = elastic::solve_plain(&q, &[0, 1], 2).unwrap();
    let solved = active_set::solve(&q, 2, &[], false, &[0.0; 2]);
    let (by_dual, active) = solved.result.unwrap();
    for (a, b) in by_clarabel.d.iter().zip(&by_dual.d) {
        assert!(
            (a - b).abs() < 1e-7,
            "{:?} vs {:?}",
            by_clarabel.d,
            by_dual.d
        );
    }
    assert!((by_clarabel.lambda[0] - by_dual.lambda[0]).abs() < 1e-7);
    assert!((by_clarabel.lambda[0] - 0.5).abs() < 1e-7);
    assert_eq!(by_clarabel.lambda[1], 0.0);
    assert_eq!(by_clarabel.z, [0.0; 2]);
    assert!(!by_clarabel.elastic);
    assert_eq!(active.len(), 1);
    // d_0 + d_1 <= 1 and d_0 + d_1 >= 3 (as row 1: d_0 - d_1 >= -3 made
    // d_0 + d_1 >= 3)
    let jac2 = [1.0, 1.0, 1.0, 1.0];
    let gl2 = [-f64::INFINITY, 3.0];
    let infeasible = QpData {
        jac: &jac2,
        gl: &gl2,
        ..q
    };
    assert!(matches!(
        elastic::solve_plain(&infeasible, &[0, 1], 2),
        Err(crate::dual_qp::DualQpError::Infeasible)
    ));
}
