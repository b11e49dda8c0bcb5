//! The exact-penalty weight `nu` of the elastic QP and the merit: the
//! steering rule of Byrd, Nocedal and Waltz (2008). When the QP leaves
//! slacks nonzero, a QP with a very large penalty measures the best
//! achievable linearized decrease of the violation, and `nu` is raised by
//! factors of 10 until the step achieves all of it (consistent
//! linearization) or a tenth of it (inconsistent); also
//! `nu >= 1.1 ||lambda_QP||_inf` (in the main loop). `nu` never decreases.

use super::hessian::Model;
use super::qp::QpSol;
use super::SqpRun;

impl SqpRun<'_> {
    /// The QP with penalty steering: if the linearization cannot be met,
    /// a feasibility-biased QP (large penalty) says how much violation
    /// can be removed, and the penalty rises until the step removes a
    /// tenth of it. Returns the step, its rows and the new count of
    /// candidate infeasible stationary points (`infeas_count` unchanged
    /// when a steering QP fails).
    pub(super) fn steered_qp(
        &mut self,
        h: &Model,
        grad: &[f64],
        mut rows: Vec<usize>,
        viol0: f64,
        infeas_count: usize,
    ) -> Result<(QpSol, Vec<usize>, usize), String> {
        let lin_tol = 1e-2 * self.settings.feasibility_tol;
        let c0 = self.c.clone();
        let mut sol = self.solve_qp(h, grad, &c0, &mut rows, self.nu, true)?;
        if sol.lin_viol <= lin_tol {
            return Ok((sol, rows, 0));
        }
        // The plain QP does not depend on the penalty: when it was
        // inconsistent here, the steering QPs go to the elastic QP directly.
        let plain = !sol.elastic;
        let nu_inf = (self.nu * 1e4)
            .max(1e6)
            .min(self.opts.penalty_max.max(self.nu) * 100.0);
        let mut rows_inf = rows.clone();
        // The steering QPs only refine the step: if one fails (clarabel
        // can struggle with the very large slack weights), keep the step
        // we have.
        let Ok(sol_inf) = self.solve_qp(h, grad, &c0, &mut rows_inf, nu_inf, plain) else {
            return Ok((sol, rows, infeas_count));
        };
        let dec_inf = (viol0 - sol_inf.lin_viol).max(0.0);
        // Inconsistent linearization and no first-order decrease of the
        // violation possible: a candidate infeasible stationary point.
        let candidate = sol_inf.lin_viol > lin_tol && dec_inf <= 1e-8 * viol0.max(1.0);
        let consistent = sol_inf.lin_viol <= lin_tol;
        self.blame = candidate.then(|| self.blame(&sol_inf, &rows_inf, nu_inf));
        let mut tries = 0;
        loop {
            let dec = viol0 - sol.lin_viol;
            let good = if consistent {
                sol.lin_viol <= lin_tol
            } else {
                dec >= 0.1 * dec_inf - 1e-12 * viol0.max(1.0)
            };
            if good {
                break;
            }
            if tries >= 4 || self.nu >= self.opts.penalty_max {
                if !consistent || sol_inf.lin_viol < sol.lin_viol {
                    // Fall back on the feasibility-biased step.
                    self.nu = self.nu.max(nu_inf.min(self.opts.penalty_max));
                    let mut rows_f = rows_inf.clone();
                    if let Ok(sf) = self.solve_qp(h, grad, &c0, &mut rows_f, self.nu, plain) {
                        sol = sf;
                        rows = rows_f;
                    }
                }
                break;
            }
            tries += 1;
            self.nu = (self.nu * 10.0).min(self.opts.penalty_max);
            let mut rows_t = rows.clone();
            match self.solve_qp(h, grad, &c0, &mut rows_t, self.nu, plain) {
                Ok(st) => {
                    sol = st;
                    rows = rows_t;
                }
                Err(_) => break,
            }
        }
        Ok((sol, rows, if candidate { infeas_count + 1 } else { 0 }))
    }
}
