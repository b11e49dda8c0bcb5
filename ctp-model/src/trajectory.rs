//! What the two transcriptions of the mission share: one vehicle's
//! trajectory (flat output spline and duration), the errors of building an
//! NLP, and the bounds of a duration variable. Used by
//! [`crate::problems`] (Problem 4, the B-spline NLP), by
//! [`crate::collocation`] (the trapezoidal baseline that branches from
//! Problem 2) and by the checks.

use crate::bspline::Spline;
use crate::flatness::{flat_state, FlatState};
use crate::geometry::dist3;
use crate::mission::Mission;
use ctp_autodiff::BuildError;
use thiserror::Error;

/// Errors building the NLP.
#[derive(Debug, Error)]
pub enum ModelError {
    /// The term framework rejected the problem.
    #[error("building the NLP: {0}")]
    Build(#[from] BuildError),
    /// The discretization cannot represent the problem.
    #[error("discretization: {0}")]
    Discretization(String),
    /// A start trajectory does not fit the layout.
    #[error("start trajectory: {0}")]
    Start(String),
    /// A term is inconsistent (e.g. two terms of one name).
    #[error("term `{name}`: {reason}")]
    Term {
        /// Term name.
        name: String,
        /// What went wrong.
        reason: String,
    },
}

/// One vehicle's trajectory: flat output spline (metres) and duration (s).
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Vehicle name.
    pub name: String,
    /// Duration T, s.
    pub duration: f64,
    /// rho(tau).
    pub spline: Spline,
}

impl Trajectory {
    /// The full state (what declared terms read) at virtual time `tau`.
    pub fn at(&self, tau: f64, g: f64) -> crate::declare::VehicleAt<f64> {
        crate::declare::VehicleAt::from_flat(&self.spline.eval(tau), self.duration, tau, g)
    }
    /// State and controls at virtual time `tau`.
    pub fn state(&self, tau: f64, g: f64) -> FlatState<f64> {
        flat_state(&self.spline.eval(tau), self.duration, g)
    }
}

/// The bounds of a duration variable: T cannot beat the straight line at
/// v_max to the nearest corner of the AAR box; 10 Gamma is far beyond any
/// use. Returns `(lo, hi)` in seconds.
pub fn duration_bounds(ms: &Mission, j: usize) -> (f64, f64) {
    let v = &ms.vehicles[j];
    let hw = ms.release.half_widths;
    let reach = (dist3(&v.ip, &v.aar_center)
        - (hw[0] * hw[0] + hw[1] * hw[1] + hw[2] * hw[2]).sqrt())
    .max(0.0);
    let t_lo = (reach / ms.limits.v[1]).max(1.0);
    (t_lo, 10.0 * v.gamma_s)
}
