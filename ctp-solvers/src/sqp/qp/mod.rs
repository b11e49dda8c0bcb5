//! The QP subproblem of one SQP iteration and the choice of its solver.
//!
//! `min 1/2 d'Hd + g'd` subject to the linearized rows and
//! `x_l <= x + d <= x_u` intersected with the step box `|d|_inf <= radius`.
//! Which solver takes a QP ([`SqpRun::solve_qp`]; option `qp`, the table
//! in docs/solvers.md, "QP method"):
//!
//! 1. the plain QP (no elastic slacks) unless the QP is a steering QP of
//!    an iterate whose plain QP was inconsistent (`try_plain`) or
//!    `qp = clarabel`; with `qp = auto`:
//!    * dense path, no active set to start from (the first QP of a cold
//!      start), from `cold_qp_min_vars` variables on: the solver of
//!      option `cold_qp` (the sparse interior-point method, [`ipm`], or
//!      clarabel, [`elastic::solve_plain`]) with row generation; its
//!      active set starts the next QP;
//!    * dense path (or the sparse path's exact tail): the dual active-set
//!      method ([`active_set`], block by block on fleets);
//!    * sparse path: the solver of option `sparse_qp` (clarabel,
//!      [`elastic::solve_plain`], or the interior-point method, [`ipm`])
//!      with row generation, on the sparse model and Jacobian as they are;
//!
//!    `qp = active_set` takes the dual active-set method for every plain
//!    QP (on the sparse path on the dense copy of the model: the exact
//!    tail from the start), `qp = ipm` the interior-point method;
//! 2. when the plain QP is inconsistent or its method fails: the elastic
//!    QP ([`elastic`], clarabel) over the rows within reach of its step
//!    bound, with row generation.

pub(super) mod active_set;
pub(super) mod elastic;
pub(super) mod ipm;
pub mod record;

use super::hessian::Model;
use super::observe::{Event, QpSolver};
use super::options::{ColdQp, QpChoice, SparseQp};
use super::rows::{row_viol, Csr};
use super::SqpRun;
use crate::dual_qp::{Con, DualQpError, Rows};

/// One QP: the model, the linearization at `x` and the step box.
#[derive(Clone, Copy)]
pub(super) struct QpData<'a> {
    pub(super) n: usize,
    /// Positive definite Hessian model.
    pub(super) h: &'a Model,
    pub(super) grad: &'a [f64],
    /// Constraint constants per row (all rows; only selected ones are read).
    pub(super) c: &'a [f64],
    pub(super) jac: &'a [f64],
    pub(super) csr: &'a Csr,
    pub(super) gl: &'a [f64],
    pub(super) gu: &'a [f64],
    pub(super) x: &'a [f64],
    pub(super) xl: &'a [f64],
    pub(super) xu: &'a [f64],
    /// Step-size box `|d|_inf <= radius` (infinite: none).
    pub(super) radius: f64,
    /// Seconds left of the solve's time limit (clarabel's time limit: one
    /// elastic QP of 32 aircraft with every separation row kept ran for
    /// minutes past the solve's 60 s).
    pub(super) time_left: f64,
}

impl QpData<'_> {
    /// The [`QpSol`] of the raw QP step `raw`: the step clipped so that the
    /// iterate stays exactly within the bounds (a solver may overshoot one by
    /// roundoff; fixed variables keep their value), and its measures over
    /// `rows`.
    pub(super) fn step(
        &self,
        raw: &[f64],
        rows: impl IntoIterator<Item = usize>,
        lambda: Vec<f64>,
        z: Vec<f64>,
        iterations: u32,
    ) -> QpSol {
        let n = self.n;
        let d: Vec<f64> = (0..n)
            .map(|j| (self.x[j] + raw[j]).max(self.xl[j]).min(self.xu[j]) - self.x[j])
            .collect();
        let mut lin_viol = 0.0;
        for i in rows {
            let v = self.c[i] + self.csr.row_dot(i, self.jac, &d);
            lin_viol += row_viol(v, self.gl[i], self.gu[i]);
        }
        let gd: f64 = self.grad.iter().zip(&d).map(|(a, b)| a * b).sum();
        let dhd = self.h.quad(&d);
        QpSol {
            d,
            lambda,
            z,
            lin_viol,
            gd,
            dhd,
            iterations,
            elastic: false,
        }
    }
    /// Lower bounds of the linearized rows `J d`: `g_l - c`.
    fn row_lo(&self) -> Vec<f64> {
        self.gl.iter().zip(self.c).map(|(b, c)| b - c).collect()
    }
    /// Upper bounds of the linearized rows `J d`: `g_u - c`.
    fn row_hi(&self) -> Vec<f64> {
        self.gu.iter().zip(self.c).map(|(b, c)| b - c).collect()
    }
}

/// The rows of `q` with bounds `lo`, `hi` on `J d`, as the QP solvers read
/// them.
fn rows_of<'a>(q: &QpData<'a>, lo: &'a [f64], hi: &'a [f64]) -> Rows<'a> {
    Rows {
        ptr: &q.csr.ptr,
        col: &q.csr.col,
        src: &q.csr.src,
        val: q.jac,
        lo,
        hi,
    }
}

/// A QP's solution.
pub(super) struct QpSol {
    pub(super) d: Vec<f64>,
    /// Row multipliers, full length `m` (zero for rows not in the QP).
    pub(super) lambda: Vec<f64>,
    /// Bound multipliers.
    pub(super) z: Vec<f64>,
    /// l1 violation of the linearized rows at `d` (selected rows).
    pub(super) lin_viol: f64,
    /// `g'd`.
    pub(super) gd: f64,
    /// `d'Hd`.
    pub(super) dhd: f64,
    pub(super) iterations: u32,
    /// The step of the elastic QP (clarabel), not of the plain QP.
    pub(super) elastic: bool,
}

/// Bounds of the step: `x_l <= x + d <= x_u` within the box
/// `|d|_inf <= radius`; fixed variables `d_j = 0`.
fn step_bounds(q: &QpData<'_>) -> (Vec<f64>, Vec<f64>) {
    let n = q.n;
    let r = q.radius;
    let mut dl = vec![0.0; n];
    let mut du = vec![0.0; n];
    for j in 0..n {
        if q.xl[j] == q.xu[j] {
            continue;
        }
        dl[j] = (q.xl[j] - q.x[j]).min(0.0).max(-r);
        du[j] = (q.xu[j] - q.x[j]).max(0.0).min(r);
    }
    (dl, du)
}

/// Bound multipliers with the step-box sides dropped (they are not bound
/// multipliers).
fn true_bound_multipliers(q: &QpData<'_>, mut z: Vec<f64>) -> Vec<f64> {
    let r = q.radius;
    for j in 0..q.n {
        let true_bound = q.xl[j] == q.xu[j]
            || (z[j] < 0.0 && (q.x[j] - q.xl[j]).max(0.0) <= r)
            || (z[j] > 0.0 && (q.xu[j] - q.x[j]).max(0.0) <= r);
        if !true_bound {
            z[j] = 0.0;
        }
    }
    z
}

/// The [`Event::Qp`] of a plain QP's result.
fn plain_event<T>(solver: QpSolver, r: &Result<T, DualQpError>) -> Event<'static> {
    Event::Qp {
        solver,
        failure: r.as_ref().err().map(|e| format!("{e:?}")),
        infeasible: matches!(r, Err(DualQpError::Infeasible)),
    }
}

/// What the QPs of a solve carry from one to the next.
#[derive(Default)]
pub(super) struct QpState {
    /// Active set of the last dual active-set QP (its next QP starts there).
    pub(super) active: Vec<Con>,
    /// Accept inaccurate elastic QP solutions (set on the last QP retry).
    pub(super) accept_inaccurate: bool,
    /// The sparse path's exact tail: from the first nearly feasible,
    /// nearly stationary iterate on, the plain QP is solved by the dual
    /// active-set method (exact on degenerate faces) instead of the
    /// interior-point method.
    pub(super) exact_tail: bool,
    /// In the exact tail, the dense copy of this iteration's (sparse)
    /// Hessian model, made once per iteration for every QP it solves
    /// (steering, second-order corrections).
    pub(super) tail_dense: Option<Model>,
    /// The QP recorder of `CTP_QP_DUMP` ([`record`]).
    pub(super) record: record::Recorder,
}

impl SqpRun<'_> {
    /// The QP at the current iterate with model `h`, objective gradient
    /// `grad`, row constants `c`, over `rows` (screened; omitted rows the
    /// step violates are added) and elastic weight `nu`, by the solver the
    /// module docs choose. `try_plain`: try the plain QP first (the
    /// steering QPs of an iterate whose plain QP was inconsistent skip
    /// it: it does not depend on the penalty).
    pub(super) fn solve_qp(
        &mut self,
        h: &Model,
        grad: &[f64],
        c: &[f64],
        rows: &mut Vec<usize>,
        nu: f64,
        try_plain: bool,
    ) -> Result<QpSol, String> {
        if !self.qp.record.on() {
            return self.route_qp(h, grad, c, rows, nu, try_plain);
        }
        let before = self.obs.borrow().counters.counts.clone();
        let (rows0, warm) = (rows.clone(), self.qp.active.clone());
        let start = std::time::Instant::now();
        let r = self.route_qp(h, grad, c, rows, nu, try_plain);
        let seconds = start.elapsed().as_secs_f64();
        let taken = record::Taken {
            h,
            grad,
            c,
            rows: rows0,
            warm,
            nu,
            try_plain,
            before,
            seconds,
        };
        self.record_qp(taken, &r);
        r
    }

    /// [`Self::solve_qp`] without the recorder.
    fn route_qp(
        &mut self,
        h: &Model,
        grad: &[f64],
        c: &[f64],
        rows: &mut Vec<usize>,
        nu: f64,
        try_plain: bool,
    ) -> Result<QpSol, String> {
        // (no QP past the time limit: each of the steering QPs would take
        // at least one factorization; the loop then stops at the limit)
        if self.elapsed() > self.settings.time_limit_s {
            return Err("time limit reached".into());
        }
        let (gl, gu) = self.nlp.con_bounds();
        let (xl, xu) = self.nlp.var_bounds();
        let data = QpData {
            n: self.n,
            h,
            grad,
            c,
            jac: &self.jac,
            csr: &self.csr,
            gl,
            gu,
            x: &self.x,
            xl,
            xu,
            radius: self.tr_radius,
            time_left: (self.settings.time_limit_s - self.elapsed()).max(1e-3),
        };
        let sparse = matches!(h, Model::Sparse(_));
        let choice = self.opts.qp;
        let mut plain = choice != QpChoice::Clarabel && try_plain;
        let on_dense = match (choice, self.cold_qp()) {
            (QpChoice::Ipm, _) | (_, Some(ColdQp::Ipm)) => Some(QpSolver::Ipm),
            (_, Some(ColdQp::Clarabel)) => Some(QpSolver::Clarabel),
            _ => None,
        };
        if let Some(solver) = on_dense.filter(|_| plain && !sparse) {
            match self.plain_on_dense(&data, rows, solver) {
                Ok((sol, active)) => {
                    self.qp.active = active;
                    return Ok(sol);
                }
                // (the dual active-set method would only say so again: on
                // 32 generated aircraft with every separation row, after
                // more than 30 s)
                Err(DualQpError::Infeasible) => plain = false,
                // (`qp = ipm`: no other plain method)
                Err(_) => plain = choice == QpChoice::Auto,
            }
        }
        let active_set = match choice {
            QpChoice::Auto => !sparse || self.qp.exact_tail,
            QpChoice::ActiveSet => true,
            QpChoice::Ipm | QpChoice::Clarabel => false,
        };
        if plain && active_set {
            if let Some((sol, active)) = self.active_set_qp(&data) {
                self.qp.active = active;
                return Ok(sol);
            }
        }
        let on_sparse = match (choice, self.opts.sparse_qp) {
            (QpChoice::Ipm, _) | (QpChoice::Auto, SparseQp::Ipm) => Some(QpSolver::Ipm),
            (QpChoice::Auto, SparseQp::Clarabel) => Some(QpSolver::Clarabel),
            _ => None,
        };
        self.generated_qp(&data, rows, nu, on_sparse.filter(|_| plain && sparse))
    }

    /// The solver of this QP when it is the dense path's cold QP (no
    /// active set to start from: the first QP of a cold start) and
    /// `qp = auto` sends it to an interior-point method: option `cold_qp`
    /// from `cold_qp_min_vars` variables on (docs/solvers.md, "Cold QP").
    fn cold_qp(&self) -> Option<ColdQp> {
        let cold = self.opts.qp == QpChoice::Auto
            && self.n >= self.opts.cold_qp_min_vars
            && self.qp.active.is_empty();
        Some(self.opts.cold_qp).filter(|&s| cold && s != ColdQp::ActiveSet)
    }

    /// The plain QP by an interior-point method on the dense model
    /// (`solver`: the sparse interior-point method on the model's sparse
    /// pattern, or clarabel; the cold first QP of `qp = auto`, every QP of
    /// `qp = ipm`), over `rows` plus the omitted rows its step violates;
    /// its active set (the sides with nonzero multipliers) starts the next
    /// dual active-set QP. An error when it fails (the caller goes on with
    /// the dual active-set method, or, when the QP is infeasible or
    /// `qp = ipm`, with the elastic QP).
    fn plain_on_dense(
        &self,
        data: &QpData<'_>,
        rows: &mut Vec<usize>,
        solver: QpSolver,
    ) -> Result<(QpSol, Vec<Con>), DualQpError> {
        let Model::Dense(hd) = data.h else {
            return Err(DualQpError::NotConvex);
        };
        let model = (solver == QpSolver::Ipm).then(|| ipm::sparse_of(hd, self.n));
        let q = QpData {
            h: model.as_ref().unwrap_or(data.h),
            ..*data
        };
        let sol = self.with_row_generation(rows, data.c, |rows, _| {
            let r = match solver {
                QpSolver::Ipm => ipm::solve(&q, rows),
                _ => elastic::solve_plain(&q, rows, self.m),
            };
            self.emit(plain_event(solver, &r));
            r
        })?;
        if self.opts.qp == QpChoice::Auto {
            self.emit(Event::ColdQp(solver));
        }
        let (gl, gu) = self.nlp.con_bounds();
        let (xl, xu) = self.nlp.var_bounds();
        let active = active_set::active_sides(gl, gu, xl, xu, &sol.lambda, &sol.z, 0.0);
        Ok((sol, active))
    }

    /// The plain QP by the dual active-set method from the last QP's
    /// active set (in the sparse path's exact tail on the dense copy of
    /// the model); `None` when it fails.
    fn active_set_qp(&self, data: &QpData<'_>) -> Option<(QpSol, Vec<Con>)> {
        let warm = if self.opts.warm_active_set {
            &self.qp.active[..]
        } else {
            &[]
        };
        let (blocks, lam) = (self.opts.qp_blocks, &self.lambda[..]);
        let solved = match (data.h, &self.qp.tail_dense) {
            (Model::Sparse(_), Some(dense)) => {
                active_set::solve(&QpData { h: dense, ..*data }, self.m, warm, blocks, lam)
            }
            _ => active_set::solve(data, self.m, warm, blocks, lam),
        };
        if solved.by_blocks {
            self.emit(Event::BlockQp);
        }
        self.emit(plain_event(QpSolver::ActiveSet, &solved.result));
        solved.result.ok()
    }

    /// The QP with row generation: the plain QP by `plain` first (the
    /// sparse path's solver: the interior-point method or clarabel), by
    /// the elastic QP (clarabel) when that fails or is not asked for,
    /// within the elastic step bound and over the rows within its reach.
    fn generated_qp(
        &self,
        data: &QpData<'_>,
        rows: &mut Vec<usize>,
        nu: f64,
        mut plain: Option<QpSolver>,
    ) -> Result<QpSol, String> {
        let mut trimmed = false;
        self.with_row_generation(rows, data.c, |rows, in_qp| {
            if let Some(solver) = plain {
                let r = match solver {
                    QpSolver::Ipm => ipm::solve(data, rows),
                    _ => elastic::solve_plain(data, rows, self.m),
                };
                self.emit(plain_event(solver, &r));
                match r {
                    Ok(s) => return Ok(s),
                    Err(_) => plain = None,
                }
            }
            // (the elastic QP's step within its own bound: see
            // docs/solvers.md, "Bounded elastic steps")
            let elastic = QpData {
                radius: data.radius.min(self.opts.elastic_radius),
                ..*data
            };
            if !trimmed && self.opts.reach_trim {
                // (once: a row the step violates is added back for good)
                self.keep_within_box(rows, in_qp, data.c, elastic.radius);
                trimmed = true;
            }
            let r = elastic::solve(&elastic, rows, nu, self.m, self.qp.accept_inaccurate);
            self.emit(Event::Qp {
                solver: QpSolver::Elastic,
                failure: r.as_ref().err().cloned(),
                infeasible: false,
            });
            r
        })
    }
}
