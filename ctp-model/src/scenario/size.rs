//! The size of a scenario's NLP: its estimated memory and the check of a
//! discretization against [`super::limits`].

use super::{limits, Scenario, ScenarioError, MIN_CONTROL_POINTS_WITH_COLLISIONS};

/// Estimated memory (bytes) of the NLP of `vehicles` aircraft with `m`
/// control points on `n_c` collocation intervals with `obstacles` threats
/// and no-fly zones, every collision row kept: row specifications, sparse
/// Jacobian and Hessian, and the SQP's dense matrices in the variables.
/// A rough upper estimate (within a factor of a few), computed in f64 so
/// that absurd sizes do not overflow.
pub fn estimated_nlp_bytes(vehicles: usize, m: usize, n_c: usize, obstacles: usize) -> f64 {
    let nv = vehicles as f64;
    let points = n_c as f64 + 1.0;
    let n = nv * (3.0 * m as f64 + 1.0);
    let path_rows = nv * points * (10.0 + obstacles as f64);
    let pairs = nv * (nv - 1.0) / 2.0;
    let sep_rows = pairs * points;
    let rows = path_rows + sep_rows;
    let jac = path_rows * 13.0 + sep_rows * 32.0;
    let hess = path_rows * 91.0 / 10.0 + sep_rows * 528.0 / 4.0;
    // per row: its name and spec (~150 B); per nonzero: value and index
    // (16 B); per variable pair: the dense QP's matrices (~4 x 8 B)
    rows * 150.0 + (jac + hess) * 16.0 + 32.0 * n * n + 8.0 * n * 6.0 * (3.0 * m as f64)
}

/// "12.3 GB", "45 MB" for messages.
pub fn human_bytes(b: f64) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < units.len() {
        v /= 1000.0;
        u += 1;
    }
    if u + 1 == units.len() && v >= 1000.0 {
        return format!("{b:.1e} B");
    }
    format!("{v:.1} {}", units[u])
}

impl Scenario {
    /// Check a discretization (the scenario's, or a command-line override)
    /// against the documented limits: at most
    /// [`limits::MAX_CONTROL_POINTS`] control points, at most
    /// [`limits::MAX_COLLOCATION_INTERVALS`] intervals, and an estimated NLP
    /// memory ([`estimated_nlp_bytes`]) of at most [`limits::MAX_NLP_BYTES`];
    /// at least 6 control points with two or more vehicles. The message
    /// states the memory the NLP would need.
    pub fn check_discretization(
        &self,
        control_points: usize,
        collocation_intervals: usize,
    ) -> Result<(), ScenarioError> {
        let obstacles = self.threats.len() + self.no_fly_zones.len();
        let bytes = estimated_nlp_bytes(
            self.vehicles.len(),
            control_points,
            collocation_intervals,
            obstacles,
        );
        let need = |what: &str, v: usize, max: usize| {
            ScenarioError::Invalid {
            path: format!("discretization.{what}"),
            message: format!(
                "{v} exceeds the limit of {max} (scenarios/README.md, Limits): with {} vehicles, {control_points} control points and {collocation_intervals} intervals the NLP would need about {} of memory",
                self.vehicles.len(),
                human_bytes(bytes)
            ),
        }
        };
        if control_points > limits::MAX_CONTROL_POINTS {
            return Err(need(
                "control_points",
                control_points,
                limits::MAX_CONTROL_POINTS,
            ));
        }
        if collocation_intervals > limits::MAX_COLLOCATION_INTERVALS {
            return Err(need(
                "collocation_intervals",
                collocation_intervals,
                limits::MAX_COLLOCATION_INTERVALS,
            ));
        }
        if self.vehicles.len() >= 2 && control_points < MIN_CONTROL_POINTS_WITH_COLLISIONS {
            return Err(ScenarioError::Invalid {
                path: "discretization.control_points".into(),
                message: format!(
                    "{control_points} is fewer than {MIN_CONTROL_POINTS_WITH_COLLISIONS}: with {} vehicles the collision terms need at least {MIN_CONTROL_POINTS_WITH_COLLISIONS} control points per vehicle",
                    self.vehicles.len()
                ),
            });
        }
        if bytes > limits::MAX_NLP_BYTES && self.vehicles.len() <= limits::MAX_VEHICLES {
            return Err(ScenarioError::Invalid {
                path: "discretization".into(),
                message: format!(
                    "{} vehicles with {control_points} control points on {collocation_intervals} intervals would need about {} of memory, above the limit of {} (scenarios/README.md, Limits)",
                    self.vehicles.len(),
                    human_bytes(bytes),
                    human_bytes(limits::MAX_NLP_BYTES)
                ),
            });
        }
        Ok(())
    }
}
