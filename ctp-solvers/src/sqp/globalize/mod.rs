//! Globalization of the SQP step: a backtracking line search with the
//! filter ([`filter`]), falling back on the l1 exact penalty (Armijo)
//! when the filter search fails (option `line_search = merit`: the merit
//! test only); second-order corrections of a rejected full step
//! ([`soc`], Maratos effect); the step box and the screening radius after
//! the step ([`SqpRun::update_radii`]).
//!
//! The filter matters on the trajectory problems: rows with very different
//! scales (speed rows ~1e4, obstacles ~1) make a single-`nu` merit reject
//! good Newton steps for second-order violations of rows with tiny
//! multipliers.

pub(super) mod filter;
mod soc;

use super::hessian::Model;
use super::observe::Event;
use super::qp::QpSol;
use super::rows::row_viol;
use super::SqpRun;
use crate::eval::{all_finite, norm_inf};
use filter::{LsMode, LsTest, GAMMA_F, GAMMA_THETA};

/// A trial point the tests accepted: x, f, c, alpha.
pub(super) struct Trial {
    x: Vec<f64>,
    f: f64,
    c: Vec<f64>,
    alpha: f64,
}

/// A point the line search accepted, with its derivatives.
pub(super) struct Accepted {
    pub(super) x: Vec<f64>,
    pub(super) f: f64,
    pub(super) c: Vec<f64>,
    pub(super) grad: Vec<f64>,
    pub(super) jac: Vec<f64>,
    pub(super) alpha: f64,
}

/// The line search's result.
pub(super) struct Search {
    pub(super) accepted: Option<Accepted>,
    /// A trial point had non-finite values.
    pub(super) nonfinite_seen: bool,
    /// `|d|_inf` of the QP step, `|x|_inf`, the merit slope.
    pub(super) dnorm: f64,
    pub(super) xnorm: f64,
    pub(super) dphi: f64,
}

impl SqpRun<'_> {
    /// Line search along the QP step `sol` (rows `rows`, l1 violation
    /// `viol0` at the current point, model `h` for the corrections):
    /// filter or l1 merit, with second-order corrections; the l1 merit
    /// test is the fallback when the filter search fails. Then the
    /// derivatives at the accepted point (backtracking further if they are
    /// non-finite) and the filter's new entry.
    pub(super) fn line_search(
        &mut self,
        sol: &QpSol,
        rows: &[usize],
        viol0: f64,
        h: &Model,
    ) -> Search {
        let dnorm = norm_inf(&sol.d);
        let xnorm = norm_inf(&self.x);
        let phi0 = self.f + self.nu * viol0;
        let mut dphi = sol.gd + self.nu * (sol.lin_viol - viol0);
        if dphi >= 0.0 || dphi.is_nan() {
            dphi = -0.5 * sol.dhd.max(0.0);
        }
        let modes: &[LsMode] = if self.opts.filter {
            &[LsMode::Filter, LsMode::Merit]
        } else {
            &[LsMode::Merit]
        };
        let mut nonfinite_seen = false;
        let mut found = None;
        for &mode in modes {
            let test = LsTest {
                mode,
                f0: self.f,
                th0: viol0,
                gd: sol.gd,
                phi0,
                dphi,
                nu: self.nu,
                theta_max: self.theta_max,
                theta_min: self.theta_min,
                tiny: dnorm <= 1e-14 * (1.0 + xnorm),
            };
            if let Some(t) = self.backtrack(&test, sol, rows, viol0, h, &mut nonfinite_seen) {
                found = Some((t, test));
                break;
            }
        }
        let accepted = found.and_then(|(trial, test)| {
            let a = self.derivatives_at(trial, &test, &sol.d, &mut nonfinite_seen)?;
            if test.augments_filter(a.f, a.alpha) {
                self.filter
                    .push(((1.0 - GAMMA_THETA) * viol0, self.f - GAMMA_F * viol0));
            }
            Some(a)
        });
        Search {
            accepted,
            nonfinite_seen,
            dnorm,
            dphi,
            xnorm,
        }
    }

    /// Backtracking by halves from the full step under `test`, with the
    /// second-order corrections of a rejected full step that did not
    /// decrease the violation.
    fn backtrack(
        &mut self,
        test: &LsTest,
        sol: &QpSol,
        rows: &[usize],
        viol0: f64,
        h: &Model,
        nonfinite_seen: &mut bool,
    ) -> Option<Trial> {
        let (n, m) = (self.n, self.m);
        let d = &sol.d;
        let mut xt = vec![0.0; n];
        let mut ct = vec![0.0; m];
        let mut alpha = 1.0;
        let mut first = true;
        while alpha >= 1e-12 {
            for j in 0..n {
                xt[j] = self.x[j] + alpha * d[j];
            }
            let ft = self.ev.objective(&xt);
            self.ev.constraints(&xt, &mut ct);
            if !ft.is_finite() || !all_finite(&ct) {
                *nonfinite_seen = true;
                alpha *= 0.5;
                first = false;
                continue;
            }
            let vt = self.viol_l1(&ct);
            if self.observer_level() >= 3 {
                self.emit_trial(test, alpha, ft, &ct, vt);
            }
            if test.accepts(&self.filter, ft, vt, alpha) {
                return Some(Trial {
                    x: xt,
                    f: ft,
                    c: ct,
                    alpha,
                });
            }
            if first && self.opts.soc && vt >= viol0 && vt > 0.0 {
                let soc = self.second_order_corrections(test, sol, rows, &ct, vt, h);
                if soc.is_some() {
                    return soc;
                }
            }
            first = false;
            alpha *= 0.5;
        }
        None
    }

    /// The gradient and Jacobian at the accepted `trial`; where they are
    /// non-finite, backtrack further along `d` from the current point
    /// (under `test`) until they are finite (`None`: no such point).
    fn derivatives_at(
        &mut self,
        trial: Trial,
        test: &LsTest,
        d: &[f64],
        nonfinite_seen: &mut bool,
    ) -> Option<Accepted> {
        let n = self.n;
        let Trial {
            x: mut xa,
            f: mut fa,
            c: mut ca,
            alpha: mut aa,
        } = trial;
        loop {
            let mut ga = vec![0.0; n];
            let mut ja = vec![0.0; self.jac.len()];
            self.ev.gradient(&xa, &mut ga);
            self.ev.jacobian(&xa, &mut ja);
            if all_finite(&ga) && all_finite(&ja) {
                return Some(Accepted {
                    x: xa,
                    f: fa,
                    c: ca,
                    grad: ga,
                    jac: ja,
                    alpha: aa,
                });
            }
            *nonfinite_seen = true;
            aa *= 0.5;
            let mut found = false;
            while aa >= 1e-12 {
                xa = (0..n).map(|j| self.x[j] + aa * d[j]).collect();
                fa = self.ev.objective(&xa);
                self.ev.constraints(&xa, &mut ca);
                if fa.is_finite()
                    && all_finite(&ca)
                    && test.accepts(&self.filter, fa, self.viol_l1(&ca), aa)
                {
                    found = true;
                    break;
                }
                aa *= 0.5;
            }
            if !found {
                return None;
            }
        }
    }

    /// Print level 3: one trial point of the line search, with its most
    /// violated row.
    fn emit_trial(&self, test: &LsTest, alpha: f64, f: f64, ct: &[f64], viol: f64) {
        let (gl, gu) = self.nlp.con_bounds();
        let (mut worst, mut wv) = (0, 0.0);
        let mut nviol = 0;
        for i in 0..self.m {
            let v = row_viol(ct[i], gl[i], gu[i]);
            if v > 0.0 {
                nviol += 1;
            }
            if v > wv {
                (worst, wv) = (i, v);
            }
        }
        self.emit(Event::Trial {
            merit: matches!(test.mode, LsMode::Merit),
            alpha,
            f,
            viol,
            merit_value: f + self.nu * viol,
            phi0: test.phi0,
            slope: test.dphi,
            rows_violated: nviol,
            worst_row: self.nlp.con_name(worst),
            worst_violation: wv,
        });
    }

    /// The step-size box and the screening radius after a step of length
    /// `alpha` along `d` (`dnorm = |d|_inf`).
    pub(super) fn update_radii(&mut self, alpha: f64, dnorm: f64, xnorm: f64) {
        // After a backtracking line search, limit the next QP step to
        // twice the accepted one (weak curvature of the convexified model
        // otherwise yields long steps that are cut back again); widen it
        // after full steps that reach it.
        let boxed = self.opts.step_box;
        if boxed && alpha < 1.0 {
            self.tr_radius = (2.0 * alpha * dnorm)
                .max(0.25 * self.tr_radius.min(dnorm))
                .max(1e-8 * (1.0 + xnorm));
        } else if boxed && dnorm >= 0.5 * self.tr_radius {
            self.tr_radius *= 2.0;
            if self.tr_radius > 1e3 * (1.0 + xnorm) {
                self.tr_radius = f64::INFINITY;
            }
        }
        self.radius = if self.opts.screening {
            (3.0 * dnorm).max(1e-6 * (1.0 + xnorm))
        } else {
            f64::INFINITY
        };
    }
}
