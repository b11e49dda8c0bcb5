//! Progress of an SQP solve as events (in the manner of argmin's
//! observers): every iteration and every notable step reach the
//! [`Observer`]s of the solve. The iteration table and the diagnostics of
//! `print_level` are one formatter ([`Printer`]); the per-solve counters
//! of [`crate::Outcome::counters`] are another ([`Counters`]); a caller
//! adds its own with [`super::Sqp::solve_observed`].

use super::hessian::Reg;
use super::qp::QpSol;
use super::stop::Kkt;
use super::SqpRun;
use crate::api::{IterRecord, Status};
use std::collections::BTreeMap;

/// A QP solver the SQP called.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpSolver {
    /// The dense dual active-set method ([`crate::dual_qp`],
    /// [`crate::block_qp`]).
    ActiveSet,
    /// The sparse interior-point method ([`crate::ipm_qp`]).
    Ipm,
    /// The elastic QP (clarabel).
    Elastic,
    /// Clarabel on the plain QP (the sparse path's, `sparse_qp =
    /// clarabel`; the cold QP of `cold_qp = clarabel`).
    Clarabel,
}

impl QpSolver {
    /// The counter name (`<name>_qps`, `<name>_qp_failures`).
    pub fn name(self) -> &'static str {
        match self {
            QpSolver::ActiveSet => "active_set",
            QpSolver::Ipm => "ipm",
            QpSolver::Elastic => "elastic",
            QpSolver::Clarabel => "clarabel",
        }
    }
}

/// A notable step of the solve.
#[derive(Clone, Debug)]
pub enum Event<'a> {
    /// The problem's size, before the first iteration.
    Problem {
        n: usize,
        m: usize,
        nnz_jac: usize,
        nnz_hess: usize,
    },
    /// The linear algebra chosen (option `linear_algebra`).
    LinearAlgebra { sparse: bool },
    /// The sparse path enters its exact tail (the dual active-set QP).
    ExactTail,
    /// The Hessian model needed a modification (eigenvalues, shift or
    /// convexification) to be positive definite.
    HessianModified,
    /// The model kept the exact reduced Hessian on the active rows' null
    /// space (`hessian_modification = reduced`); `null_modified`: the
    /// reduced Hessian itself was indefinite and was modified too.
    ReducedHessian { null_modified: bool },
    /// One QP solved, or failed (`failure`: why; `infeasible`: its
    /// constraints admit no point).
    Qp {
        solver: QpSolver,
        failure: Option<String>,
        infeasible: bool,
    },
    /// The dual active-set QP went block by block.
    BlockQp,
    /// The cold QP (no active set to start from) was solved by this
    /// interior-point method (counter `cold_<solver>_qps`).
    ColdQp(QpSolver),
    /// Row generation: rows left out of the QP that its step violates.
    RowsAdded(usize),
    /// Every QP of the iteration failed; retried with a stronger model.
    QpRetry(&'a str),
    /// This iteration's QP is a feasibility step.
    FeasibilityStep { stat_scaled: f64, viol: f64 },
    /// The KKT measures with the QP's multipliers, and the row of worst
    /// complementarity.
    QpKkt {
        viol: f64,
        stat: f64,
        stat_scaled: f64,
        compl: f64,
        s_d: f64,
        step_box: f64,
        row: usize,
        row_name: String,
        lambda: f64,
        value: f64,
        lo: f64,
        hi: f64,
        jd: f64,
        lambda_prev: f64,
    },
    /// A trial point of the line search (`merit`: the merit test, else the
    /// filter).
    Trial {
        merit: bool,
        alpha: f64,
        f: f64,
        viol: f64,
        merit_value: f64,
        phi0: f64,
        slope: f64,
        rows_violated: usize,
        worst_row: String,
        worst_violation: f64,
    },
    /// A second-order correction's trial point.
    Soc {
        distance: f64,
        f: f64,
        viol: f64,
        merit: f64,
    },
    /// A second-order correction was accepted.
    SocAccepted,
    /// The step taken: the QP's rows, its iterations, `|d|_inf` and the
    /// linearized violation before and after.
    Step {
        rows: usize,
        m: usize,
        qp_iterations: u32,
        dnorm: f64,
        viol0: f64,
        lin_viol: f64,
    },
    /// The solve ended.
    Finished {
        status: Status,
        iterations: usize,
        qp_solves: u64,
        seconds: f64,
        message: &'a str,
    },
}

/// Receives the progress of a solve. Both methods default to nothing.
pub trait Observer {
    /// An iteration's record (iteration 0: the start) and the Hessian
    /// modification's label of the iteration table.
    fn iteration(&mut self, _record: &IterRecord, _regularization: &str) {}
    /// A notable step.
    fn event(&mut self, _event: &Event<'_>) {}
    /// The detail this observer wants: events of print level above it
    /// need not be built (0: iterations and counted events only).
    fn level(&self) -> u8 {
        0
    }
}

/// The iteration table and diagnostics on standard error, by print level
/// (1: the table and the final line; 2: per-iteration diagnostics; 3: line
/// search trial points).
pub struct Printer {
    /// The print level.
    pub level: u8,
}

impl Observer for Printer {
    fn level(&self) -> u8 {
        self.level
    }

    fn iteration(&mut self, r: &IterRecord, reg: &str) {
        if self.level < 1 {
            return;
        }
        if r.iter.is_multiple_of(10) {
            eprintln!(
                "{:>4}  {:>14} {:>9} {:>9} {:>6} {:>9} {:>9}",
                "iter", "objective", "inf_pr", "inf_du", "lg(rg)", "alpha", "penalty"
            );
        }
        eprintln!(
            "{:>4}  {:>14.7e} {:>9.2e} {:>9.2e} {:>6} {:>9.2e} {:>9.2e}",
            r.iter,
            r.objective,
            r.primal_infeasibility,
            r.dual_infeasibility,
            reg,
            r.step_length,
            r.penalty
        );
    }

    fn event(&mut self, e: &Event<'_>) {
        if let Some((level, line)) = describe(e) {
            if self.level >= level {
                eprintln!("{line}");
            }
        }
    }
}

/// The print level of an event and its line (`None`: not printed).
fn describe(e: &Event<'_>) -> Option<(u8, String)> {
    Some(match e {
        Event::Problem {
            n,
            m,
            nnz_jac,
            nnz_hess,
        } => (
            2,
            format!("sqp: n = {n}, m = {m}, nnz(J) = {nnz_jac}, nnz(H) = {nnz_hess}"),
        ),
        Event::LinearAlgebra { sparse } => (
            2,
            format!(
                "sqp: {} linear algebra",
                if *sparse { "sparse" } else { "dense" }
            ),
        ),
        Event::ExactTail => (
            2,
            "sqp:   exact tail: the dual active-set QP from here on".into(),
        ),
        Event::Qp {
            solver,
            failure: Some(why),
            ..
        } if *solver != QpSolver::Elastic => {
            let name = match solver {
                QpSolver::ActiveSet => "dual QP",
                QpSolver::Clarabel => "clarabel QP",
                _ => "sparse IPM QP",
            };
            (2, format!("sqp:   {name}: {why}; elastic QP instead"))
        }
        Event::BlockQp => (2, "sqp:   dual QP solved block by block".into()),
        Event::ColdQp(solver) => (
            2,
            match solver {
                QpSolver::Ipm => "sqp:   cold QP by the sparse interior-point method".into(),
                _ => "sqp:   cold QP by clarabel".into(),
            },
        ),
        Event::RowsAdded(k) => (
            2,
            format!("sqp:   screening: {k} omitted rows violated by the step, re-solving"),
        ),
        Event::QpRetry(e) => (
            2,
            format!("sqp:   QP failed ({e}); retrying with H + delta I"),
        ),
        Event::FeasibilityStep { stat_scaled, viol } => (
            2,
            format!(
                "sqp:   feasibility step: stationary within tolerance (scaled {stat_scaled:.3e}), violation {viol:.3e}"
            ),
        ),
        Event::QpKkt { .. } => (2, qp_kkt_lines(e)),
        Event::Trial { .. } => (3, trial_line(e)),
        Event::Soc {
            distance,
            f,
            viol,
            merit,
        } => (
            3,
            format!(
                "sqp:     SOC: |d_soc - d| = {distance:.3e}: f {f:.10e} viol {viol:.3e} merit {merit:.10e}"
            ),
        ),
        Event::SocAccepted => (2, "sqp:   second-order correction accepted".into()),
        Event::Step {
            rows,
            m,
            qp_iterations,
            dnorm,
            viol0,
            lin_viol,
        } => (
            2,
            format!(
                "sqp:   QP rows {rows}/{m}, {qp_iterations} QP iterations (active-set changes, or interior-point / clarabel iterations), |d| = {dnorm:.3e}, lin. violation {viol0:.3e} -> {lin_viol:.3e}"
            ),
        ),
        Event::Finished {
            status,
            iterations,
            qp_solves,
            seconds,
            message,
        } => (
            1,
            format!(
                "sqp: {status} after {iterations} iterations ({qp_solves} QP solves, {seconds:.3} s): {message}"
            ),
        ),
        Event::HessianModified | Event::ReducedHessian { .. } | Event::Qp { .. } => return None,
    })
}

/// The line of [`Event::Trial`].
fn trial_line(e: &Event<'_>) -> String {
    let Event::Trial {
        merit,
        alpha,
        f,
        viol,
        merit_value,
        phi0,
        slope,
        rows_violated,
        worst_row,
        worst_violation,
    } = e
    else {
        return String::new();
    };
    format!(
                "sqp:     {} alpha {alpha:.3e}: f {f:.10e} viol {viol:.3e} merit {merit_value:.10e} (phi0 {phi0:.10e}, slope {slope:.3e}); {rows_violated} rows violated, worst {worst_row} by {worst_violation:.2e}",
                if *merit { "Merit" } else { "Filter" }
            )
}

/// The two lines of [`Event::QpKkt`].
fn qp_kkt_lines(e: &Event<'_>) -> String {
    let Event::QpKkt {
        viol,
        stat,
        stat_scaled,
        compl,
        s_d,
        step_box,
        row,
        row_name,
        lambda,
        value,
        lo,
        hi,
        jd,
        lambda_prev,
    } = e
    else {
        return String::new();
    };
    format!(
        "sqp:   KKT with QP multipliers: viol {viol:.2e}, stationarity {stat:.2e} (scaled {stat_scaled:.2e}), complementarity {compl:.2e}, s_d {s_d:.2e}, box {step_box:.2e}\n\
         sqp:   worst complementarity row {row} ({row_name}): lambda {lambda:.3e}, g {value:.6e} in [{lo:.3e}, {hi:.3e}], J d {jd:.3e}, prev lambda {lambda_prev:.3e}"
    )
}

/// Per-solve counters by name, from the events: `qp_solves`, `<solver>_qps`,
/// `<solver>_qp_failures` and `<solver>_qp_infeasible` per [`QpSolver`], `block_qps`,
/// `cold_ipm_qps` and `cold_clarabel_qps`, `rows_added`, `qp_retries`, `feasibility_steps`,
/// `second_order_corrections` (tried) and `second_order_corrections_accepted`,
/// `hessian_modifications`, `exact_tail` (1 when entered).
#[derive(Default)]
pub struct Counters {
    /// The counts so far.
    pub counts: BTreeMap<String, u64>,
}

impl Counters {
    fn add(&mut self, name: &str, k: u64) {
        *self.counts.entry(name.to_string()).or_insert(0) += k;
    }
    /// The count of `name` (0 if never counted).
    pub fn get(&self, name: &str) -> u64 {
        self.counts.get(name).copied().unwrap_or(0)
    }
}

impl Observer for Counters {
    fn event(&mut self, e: &Event<'_>) {
        match e {
            Event::Qp {
                solver,
                failure,
                infeasible,
            } => {
                self.add("qp_solves", 1);
                self.add(&format!("{}_qps", solver.name()), 1);
                if failure.is_some() {
                    self.add(&format!("{}_qp_failures", solver.name()), 1);
                }
                if *infeasible {
                    self.add(&format!("{}_qp_infeasible", solver.name()), 1);
                }
            }
            Event::BlockQp => self.add("block_qps", 1),
            Event::ColdQp(solver) => self.add(&format!("cold_{}_qps", solver.name()), 1),
            Event::RowsAdded(k) => self.add("rows_added", *k as u64),
            Event::QpRetry(_) => self.add("qp_retries", 1),
            Event::FeasibilityStep { .. } => self.add("feasibility_steps", 1),
            Event::Soc { .. } => self.add("second_order_corrections", 1),
            Event::SocAccepted => self.add("second_order_corrections_accepted", 1),
            Event::HessianModified => self.add("hessian_modifications", 1),
            Event::ReducedHessian { null_modified } => {
                self.add("reduced_hessian_models", 1);
                if *null_modified {
                    self.add("reduced_hessian_null_modified", 1);
                }
            }
            Event::ExactTail => self.add("exact_tail", 1),
            _ => {}
        }
    }
}

impl SqpRun<'_> {
    /// An event to every observer.
    pub(super) fn emit(&self, e: Event<'_>) {
        let mut o = self.obs.borrow_mut();
        o.printer.event(&e);
        o.counters.event(&e);
        if let Some(u) = o.user.as_mut() {
            u.event(&e);
        }
    }

    /// The largest detail an observer wants (events above it are not
    /// built).
    pub(super) fn observer_level(&self) -> u8 {
        let o = self.obs.borrow();
        o.printer
            .level
            .max(o.user.as_ref().map_or(0, |u| u.level()))
    }

    /// The iteration's record (KKT measures cached for the next stop test)
    /// to the history and the observers.
    pub(super) fn record(&mut self, iter: usize, alpha: f64, reg: &Reg) {
        let k = self.kkt(&self.lambda, &self.z);
        let rec = IterRecord {
            iter,
            objective: self.f,
            primal_infeasibility: k.viol,
            dual_infeasibility: k.stat,
            step_length: alpha,
            penalty: self.nu,
            elapsed_s: self.elapsed(),
        };
        self.kkt_cache = Some(k);
        {
            let label = reg.label();
            let mut o = self.obs.borrow_mut();
            o.printer.iteration(&rec, &label);
            o.counters.iteration(&rec, &label);
            if let Some(u) = o.user.as_mut() {
                u.iteration(&rec, &label);
            }
        }
        self.history.push(rec);
    }

    /// Print level 2: the KKT measures with the QP's multipliers and the
    /// row of worst complementarity.
    pub(super) fn emit_qp_kkt(&self, kq: &Kkt, sol: &QpSol) {
        let (gl, gu) = self.nlp.con_bounds();
        let mut w = (0, 0.0);
        for i in 0..self.m {
            let gap = if sol.lambda[i] > 0.0 {
                gu[i] - self.c[i]
            } else {
                self.c[i] - gl[i]
            };
            let v = sol.lambda[i].abs() * if gap.is_finite() { gap.abs() } else { 1.0 };
            if v > w.1 {
                w = (i, v);
            }
        }
        let i = w.0;
        self.emit(Event::QpKkt {
            viol: kq.viol,
            stat: kq.stat,
            stat_scaled: kq.stat_scaled,
            compl: kq.compl,
            s_d: kq.s_d,
            step_box: self.tr_radius,
            row: i,
            row_name: self.nlp.con_name(i),
            lambda: sol.lambda[i],
            value: self.c[i],
            lo: gl[i],
            hi: gu[i],
            jd: self.csr.row_dot(i, &self.jac, &sol.d),
            lambda_prev: self.lambda[i],
        });
    }
}
