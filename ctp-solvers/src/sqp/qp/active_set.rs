//! The plain QP (no elastic slacks) by the dense dual active-set method of
//! [`crate::dual_qp`] (Goldfarb and Idnani 1983), block by block on fleets
//! ([`crate::block_qp`]), over every row: rows that never become violated
//! cost one sparse dot product per active-set change. Each QP starts from
//! the last one's active set; the first of a warm-started solve from the
//! rows and bounds whose warm multipliers are nonzero ([`active_guess`];
//! docs/solvers.md, "Warm-started active sets").

use super::{rows_of, step_bounds, true_bound_multipliers, QpData, QpSol};
use crate::api::WarmStart;
use crate::dual_qp::{Con, DualQpError};
use crate::eval::norm_inf;
use crate::sqp::hessian::Model;
use crate::sqp::rows::is_eq;
use ctp_autodiff::Nlp;

/// The plain QP's solution and its active set (the next QP's start), or
/// why the method gave up (then the elastic QP decides); and whether the
/// blocks solved it (block by block rather than as one dense QP).
pub(in crate::sqp) struct Solved {
    pub(in crate::sqp) result: Result<(QpSol, Vec<Con>), DualQpError>,
    pub(in crate::sqp) by_blocks: bool,
}

/// The plain QP over every row by the dual active-set method, from the
/// active set `warm`; `blocks`: block by block where the Hessian allows
/// (`lambda0` guesses the coupling rows' multipliers). When it succeeds
/// its step is the elastic QP's for any `nu >= |lambda|_inf` (the caller
/// raises `nu` to that).
pub(in crate::sqp) fn solve(
    q: &QpData<'_>,
    m: usize,
    warm: &[Con],
    blocks: bool,
    lambda0: &[f64],
) -> Solved {
    let (lo, hi) = (q.row_lo(), q.row_hi());
    let (dl, du) = step_bounds(q);
    let rows = rows_of(q, &lo, &hi);
    let Model::Dense(h) = q.h else {
        return Solved {
            result: Err(DualQpError::NotConvex),
            by_blocks: false,
        };
    };
    let (sol, by_blocks) = if blocks {
        crate::block_qp::solve(h, q.grad, &rows, &dl, &du, warm, lambda0)
    } else {
        (
            crate::dual_qp::solve(h, q.grad, &rows, &dl, &du, warm),
            false,
        )
    };
    let result = sol.map(|sol| {
        let z = true_bound_multipliers(q, sol.z);
        (
            q.step(&sol.d, 0..m, sol.lambda, z, sol.iterations),
            sol.active,
        )
    });
    Solved { result, by_blocks }
}

/// The first QP's active-set guess from warm-start multipliers (a
/// pipeline stage carries the last stage's): the inequality rows and the
/// bounds whose multiplier is above `1e-6` of the largest, on the side its
/// sign says (the convention of [`crate::dual_qp::DualQpSol`]).
pub(in crate::sqp) fn active_guess(nlp: &dyn Nlp, w: &WarmStart) -> Vec<Con> {
    let (gl, gu) = nlp.con_bounds();
    let (xl, xu) = nlp.var_bounds();
    active_sides(gl, gu, xl, xu, &w.lambda, &w.z, 1e-6)
}

/// The inequality rows and the bounds whose multiplier is above `rel` of
/// the largest, on the side its sign says (the convention of
/// [`crate::dual_qp::DualQpSol`]): an active set to start the dual
/// active-set method from.
pub(in crate::sqp) fn active_sides(
    gl: &[f64],
    gu: &[f64],
    xl: &[f64],
    xu: &[f64],
    lambda: &[f64],
    z: &[f64],
    rel: f64,
) -> Vec<Con> {
    let big = norm_inf(lambda).max(norm_inf(z));
    if !big.is_finite() || big == 0.0 {
        return Vec::new();
    }
    let thresh = rel * big;
    let side = |v: f64| if v > 0.0 { -1.0 } else { 1.0 };
    let rows = lambda
        .iter()
        .enumerate()
        .filter(|&(i, v)| i < gl.len() && !is_eq(gl[i], gu[i]) && v.abs() > thresh);
    let vars = z
        .iter()
        .enumerate()
        .filter(|&(j, v)| j < xl.len() && xl[j] != xu[j] && v.abs() > thresh);
    rows.map(|(i, &v)| Con::Row(i, side(v)))
        .chain(vars.map(|(j, &v)| Con::Var(j, side(v))))
        .collect()
}
