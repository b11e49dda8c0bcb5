//! The acceptance tests of a trial point: the filter of Waechter and
//! Biegler (2005; theta = l1 violation; switching condition, Armijo on
//! `f` for f-type steps, filter augmented on h-type steps), or the l1
//! exact penalty `f + nu * ||viol||_1` (Armijo).

/// Line-search acceptance tests.
#[derive(Clone, Copy, Debug)]
pub(in crate::sqp) enum LsMode {
    Filter,
    Merit,
}

pub(super) const GAMMA_THETA: f64 = 1e-5;
pub(super) const GAMMA_F: f64 = 1e-5;
pub(super) const ETA: f64 = 1e-4;

/// Acceptance test of a trial point `(f, theta)` (theta = l1 violation).
#[derive(Clone, Copy, Debug)]
pub(in crate::sqp) struct LsTest {
    pub(super) mode: LsMode,
    pub(super) f0: f64,
    pub(super) th0: f64,
    /// `g'd` (linear model of the objective change for the full step).
    pub(super) gd: f64,
    pub(super) phi0: f64,
    pub(super) dphi: f64,
    pub(super) nu: f64,
    pub(super) theta_max: f64,
    pub(super) theta_min: f64,
    pub(super) tiny: bool,
}

impl LsTest {
    /// Waechter-Biegler switching condition (s_theta = 1.1, s_f = 2.3, delta = 1).
    fn switching(&self, alpha: f64) -> bool {
        self.gd < 0.0 && alpha * (-self.gd).powf(2.3) > self.th0.powf(1.1)
    }
    fn armijo_f(&self, f: f64, alpha: f64) -> bool {
        f <= self.f0 + ETA * alpha * self.gd + 1e-14 * self.f0.abs().max(1.0)
    }
    pub(super) fn accepts(&self, filter: &[(f64, f64)], f: f64, th: f64, alpha: f64) -> bool {
        if self.tiny {
            return true;
        }
        match self.mode {
            LsMode::Merit => {
                f + self.nu * th
                    <= self.phi0 + ETA * alpha * self.dphi + 1e-14 * self.phi0.abs().max(1.0)
            }
            LsMode::Filter => {
                if th > self.theta_max {
                    return false;
                }
                if filter.iter().any(|&(tf, ff)| th >= tf && f >= ff) {
                    return false;
                }
                if self.th0 <= self.theta_min && self.switching(alpha) {
                    return self.armijo_f(f, alpha);
                }
                th <= (1.0 - GAMMA_THETA) * self.th0 || f <= self.f0 - GAMMA_F * self.th0
            }
        }
    }
    /// Whether an accepted step adds the current point to the filter.
    pub(super) fn augments_filter(&self, f: f64, alpha: f64) -> bool {
        match self.mode {
            LsMode::Merit => false,
            LsMode::Filter => !(self.switching(alpha) && self.armijo_f(f, alpha)),
        }
    }
}
