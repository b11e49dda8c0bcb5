//! The ALM's inner solve: projected Newton iterations with a projected
//! Armijo search along the arc `P(x + a d)` on the augmented Lagrangian
//! over the variable bounds (Bertsekas 1982; module docs of [`super`],
//! "Inner solver").

// Index loops over several parallel arrays read more clearly here.
#![allow(clippy::needless_range_loop)]

use super::cache::Cache;
use super::project;
use crate::eval::{norm_inf, Evaluator};

/// Why an inner solve stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Inner {
    Converged,
    IterLimit,
    Stalled,
    EvalError,
    TimeLimit,
    /// A count of the evaluation budget is used up.
    EvalLimit,
}

/// How a line search ended.
enum Search {
    /// A step of length `alpha` was taken (`x`, `g`, `psi` are the new
    /// point's).
    Accepted(f64),
    /// No acceptable step; whether some trial had non-finite values.
    Failed { nonfinite: bool },
}

impl Cache {
    /// Minimize `psi` over the bounds from the current point, to projected
    /// gradient `omega`. On return `g`, `grad`, `yhat` are those of `x`.
    pub(super) fn inner(
        &mut self,
        ev: &mut Evaluator<'_>,
        y: &[f64],
        rho: f64,
        omega: f64,
        max_iter: usize,
        deadline: &dyn Fn() -> bool,
    ) -> (Inner, String) {
        if !self.eval_point(ev, y, rho) {
            return (
                Inner::EvalError,
                "non-finite function values at the current point".into(),
            );
        }
        if !self.eval_grad(ev, y, rho) {
            return (
                Inner::EvalError,
                "non-finite derivatives at the current point".into(),
            );
        }
        for _ in 0..max_iter {
            let pg = self.proj_grad();
            if pg <= omega {
                return (Inner::Converged, String::new());
            }
            if deadline() {
                return (Inner::TimeLimit, String::new());
            }
            if let Some(kind) = ev.budget_reached() {
                return (Inner::EvalLimit, ev.budget.stop_message(kind, &ev.stats));
            }
            if !self.eval_hess(ev) {
                return (
                    Inner::EvalError,
                    "non-finite Hessian at an accepted point".into(),
                );
            }
            let mut newton = self.newton_dir(y, rho);
            self.passes_total += self.passes;
            let alpha = match self.line_search(ev, y, rho, &mut newton) {
                Search::Accepted(alpha) => alpha,
                Search::Failed { nonfinite: true } => {
                    return (
                        Inner::EvalError,
                        "every trial step had non-finite function values".into(),
                    )
                }
                Search::Failed { nonfinite: false } => {
                    return (Inner::Stalled, "no step gives sufficient decrease".into())
                }
            };
            self.inner_iters += 1;
            if self.debug {
                self.print_inner(y, rho, pg, alpha, newton);
            }
            if !self.eval_grad(ev, y, rho) {
                return (
                    Inner::EvalError,
                    "non-finite derivatives at an accepted point".into(),
                );
            }
        }
        if self.proj_grad() <= omega {
            (Inner::Converged, String::new())
        } else {
            (Inner::IterLimit, String::new())
        }
    }

    /// Projected Armijo search along the arc x(a) = P(x + a d): the
    /// decrease must be at least 1e-4 of the linear prediction
    /// grad . (x(a) - x) (negative for the projected Newton direction, see
    /// `newton_dir`). Non-finite trial values cut the step by 4,
    /// insufficient decrease by 2. When the projection destroys descent,
    /// `newton` turns false and the scaled steepest-descent direction is
    /// searched instead.
    fn line_search(
        &mut self,
        ev: &mut Evaluator<'_>,
        y: &[f64],
        rho: f64,
        newton: &mut bool,
    ) -> Search {
        let n = self.n;
        let noise = 10.0 * f64::EPSILON * self.psi.abs().max(1.0);
        let xnorm = norm_inf(&self.x);
        let mut alpha = 1.0;
        let mut saw_nonfinite = false;
        for _ in 0..100 {
            let mut lin = 0.0;
            let mut moved: f64 = 0.0;
            for i in 0..n {
                let t = project(self.x[i] + alpha * self.d[i], self.xl[i], self.xu[i]);
                self.xt[i] = t;
                lin += self.grad[i] * (t - self.x[i]);
                moved = moved.max((t - self.x[i]).abs());
            }
            if moved <= 1e-16 * (1.0 + xnorm) {
                break;
            }
            if lin >= 0.0 {
                if *newton {
                    // Projection destroyed descent: fall back on the
                    // scaled steepest-descent direction (descent under
                    // projection component by component).
                    self.steepest(self.tau.min(1e300));
                    *newton = false;
                    alpha = 1.0;
                    continue;
                }
                break;
            }
            let pt = self.trial_psi(ev, y, rho);
            if !pt.is_finite() {
                saw_nonfinite = true;
                alpha *= 0.25;
                continue;
            }
            if pt <= self.psi + 1e-4 * lin || (-lin <= noise && pt <= self.psi + noise) {
                std::mem::swap(&mut self.x, &mut self.xt);
                std::mem::swap(&mut self.g, &mut self.gt);
                self.psi = pt;
                return Search::Accepted(alpha);
            }
            alpha *= 0.5;
        }
        Search::Failed {
            nonfinite: saw_nonfinite,
        }
    }

    /// One line per inner iteration (print level 2).
    fn print_inner(&self, y: &[f64], rho: f64, pg: f64, alpha: f64, newton: bool) {
        println!(
            "    inner {:5}  psi {:+.10e}  pg {:.2e}  free {}/{}  rows {} -> {} ({} passes)  eig {} (+{:.1e})  tau {:.1e}  alpha {:.2e}{}",
            self.inner_iters,
            self.psi,
            pg,
            self.free.len(),
            self.n,
            self.n_active,
            (0..self.m)
                .filter(|&i| {
                    let s = self.g[i] + y[i] / rho;
                    self.gl[i] == self.gu[i] || s < self.gl[i] || s > self.gu[i]
                })
                .count(),
            self.passes,
            self.eig_count,
            self.eig_added,
            self.tau,
            alpha,
            if newton { "" } else { "  (gradient)" }
        );
    }
}
