//! Second-order corrections (Maratos effect; as Ipopt, Waechter and
//! Biegler 2006, section 2.4): when the full step is rejected with no
//! decrease of the violation, re-linearize the rows at the trial point,
//! `c_soc = c(x + d_k) - J d_k`, and solve the QP again, up to
//! [`MAX_SOC`] times.

use super::filter::LsTest;
use super::Trial;
use crate::eval::all_finite;
use crate::sqp::hessian::Model;
use crate::sqp::observe::Event;
use crate::sqp::qp::QpSol;
use crate::sqp::SqpRun;

/// Most second-order corrections per iteration.
const MAX_SOC: usize = 4;

impl SqpRun<'_> {
    /// Second-order corrections of the full step `sol.d` that `test`
    /// rejected at `(ct, vt)`; the first corrected point `test` accepts.
    pub(super) fn second_order_corrections(
        &mut self,
        test: &LsTest,
        sol: &QpSol,
        rows: &[usize],
        ct: &[f64],
        vt: f64,
        h: &Model,
    ) -> Option<Trial> {
        let (n, m) = (self.n, self.m);
        let d = &sol.d;
        let mut d_k = d.clone();
        let mut c_k = ct.to_vec();
        let mut viol_k = vt;
        let grad = self.grad.clone();
        for _ in 0..MAX_SOC {
            // (every row: the screened-out ones are checked by the row
            // generation with these constants)
            let csoc: Vec<f64> = (0..m)
                .map(|i| c_k[i] - self.csr.row_dot(i, &self.jac, &d_k))
                .collect();
            let mut rows_soc = rows.to_vec();
            let Ok(soc) = self.solve_qp(h, &grad, &csoc, &mut rows_soc, self.nu, true) else {
                break;
            };
            let xs: Vec<f64> = (0..n).map(|j| self.x[j] + soc.d[j]).collect();
            let fs = self.ev.objective(&xs);
            let mut cs = vec![0.0; m];
            self.ev.constraints(&xs, &mut cs);
            if !fs.is_finite() || !all_finite(&cs) {
                break;
            }
            let vs = self.viol_l1(&cs);
            self.emit(Event::Soc {
                distance: (0..n)
                    .map(|j| (soc.d[j] - d[j]).abs())
                    .fold(0.0f64, f64::max),
                f: fs,
                viol: vs,
                merit: fs + self.nu * vs,
            });
            if test.accepts(&self.filter, fs, vs, 1.0) {
                self.emit(Event::SocAccepted);
                return Some(Trial {
                    x: xs,
                    f: fs,
                    c: cs,
                    alpha: 1.0,
                });
            }
            if vs > 0.99 * viol_k {
                break;
            }
            viol_k = vs;
            d_k = soc.d;
            c_k = cs;
        }
        None
    }
}
