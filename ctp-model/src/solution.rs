//! Interchange solution files (MODEL.md, "Solution file (interchange)").
//!
//! ```json
//! {"scenario": "scenario1", "objective": 1.23,
//!  "vehicles": [{"name": "UCAV1", "duration_s": 480.0, "degree": 3,
//!                "knots": [0,0,0,0, ..., 1,1,1,1],
//!                "control_points": [[x, y, h], ...]}]}
//! ```
//!
//! SI units (m, s). Unknown keys are allowed at the top level and in each
//! vehicle (other tools may add figures); they are kept in `extra` and
//! written back unchanged.

use crate::bspline::Knots;
use crate::scenario::{strip_bom, Scenario, SUPPORTED_DEGREE};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// Top-level key of the scenario content hash ([`Scenario::content_hash`])
/// in solution files written by ctp.
pub const SCENARIO_HASH_KEY: &str = "scenario_sha256";

/// Errors from reading, writing or checking a solution file.
#[derive(Debug, thiserror::Error)]
pub enum SolutionError {
    /// The file could not be read.
    #[error("cannot read solution file {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file could not be written.
    #[error("cannot write solution file {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// JSON syntax error or schema mismatch (missing key, wrong type).
    /// `origin` is the file path or `<string>`.
    #[error("{origin}: line {line}, column {column}: {message}")]
    Json {
        origin: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// Serialisation failed (non-finite numbers cannot be written as JSON).
    #[error("cannot serialise solution: {0}")]
    Serialize(String),
    /// A field breaks a rule; `path` is e.g. `vehicles[0].knots[3]`.
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

/// One vehicle's trajectory: a clamped B-spline rho(tau), tau in [0, 1],
/// flown in `duration_s` seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleSolution {
    pub name: String,
    /// T_j, s.
    pub duration_s: f64,
    /// B-spline degree (3).
    pub degree: usize,
    /// Knot vector on [0, 1], length control_points.len() + degree + 1.
    pub knots: Vec<f64>,
    /// Control points `[x, y, h]`, m.
    pub control_points: Vec<[f64; 3]>,
    /// Any other key, kept as is.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// A solution file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolutionFile {
    /// Scenario name (`Scenario::name`).
    pub scenario: String,
    /// J (eq 23).
    pub objective: f64,
    pub vehicles: Vec<VehicleSolution>,
    /// Any other key, kept as is.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

fn json_error(origin: &str, e: &serde_json::Error) -> SolutionError {
    SolutionError::Json {
        origin: origin.to_string(),
        line: e.line(),
        column: e.column(),
        message: crate::scenario::json_message(e),
    }
}

fn invalid(path: impl Into<String>, message: impl Into<String>) -> SolutionError {
    SolutionError::Invalid {
        path: path.into(),
        message: message.into(),
    }
}

impl VehicleSolution {
    /// A vehicle solution with no extra keys.
    pub fn new(
        name: impl Into<String>,
        duration_s: f64,
        degree: usize,
        knots: Vec<f64>,
        control_points: Vec<[f64; 3]>,
    ) -> Self {
        VehicleSolution {
            name: name.into(),
            duration_s,
            degree,
            knots,
            control_points,
            extra: serde_json::Map::new(),
        }
    }

    /// Check this vehicle alone (degree, knots, control points, duration);
    /// `path` prefixes the error paths (e.g. `vehicles[0]`).
    pub fn validate(&self, path: &str) -> Result<(), SolutionError> {
        if !self.duration_s.is_finite() || self.duration_s <= 0.0 {
            return Err(invalid(
                format!("{path}.duration_s"),
                format!("{} must be positive and finite", self.duration_s),
            ));
        }
        if self.degree != SUPPORTED_DEGREE {
            return Err(invalid(
                format!("{path}.degree"),
                format!("{} is not 3 (only cubic B-splines are used)", self.degree),
            ));
        }
        let m = self.control_points.len();
        let p = self.degree;
        if m < p + 1 {
            return Err(invalid(
                format!("{path}.control_points"),
                format!(
                    "{m} control points, a degree-{p} B-spline needs at least {}",
                    p + 1
                ),
            ));
        }
        for (i, cp) in self.control_points.iter().enumerate() {
            for (k, &x) in cp.iter().enumerate() {
                if !x.is_finite() {
                    return Err(invalid(
                        format!("{path}.control_points[{i}][{k}]"),
                        format!("{x} is not finite"),
                    ));
                }
            }
        }
        let n = self.knots.len();
        if n != m + p + 1 {
            return Err(invalid(
                format!("{path}.knots"),
                format!(
                    "has {n} knots, expected control_points + degree + 1 = {m} + {p} + 1 = {}",
                    m + p + 1
                ),
            ));
        }
        for (i, &k) in self.knots.iter().enumerate() {
            if !k.is_finite() {
                return Err(invalid(
                    format!("{path}.knots[{i}]"),
                    format!("{k} is not finite"),
                ));
            }
            if i > 0 && k < self.knots[i - 1] {
                return Err(invalid(
                    format!("{path}.knots[{i}]"),
                    format!(
                        "{k} is less than the previous knot {} (knots must not decrease)",
                        self.knots[i - 1]
                    ),
                ));
            }
        }
        for i in 0..=p {
            if self.knots[i] != 0.0 {
                return Err(invalid(
                    format!("{path}.knots[{i}]"),
                    format!(
                        "{} must be 0 (clamped on [0, 1]: the first {} knots are 0)",
                        self.knots[i],
                        p + 1
                    ),
                ));
            }
            let j = n - 1 - i;
            if self.knots[j] != 1.0 {
                return Err(invalid(
                    format!("{path}.knots[{j}]"),
                    format!(
                        "{} must be 1 (clamped on [0, 1]: the last {} knots are 1)",
                        self.knots[j],
                        p + 1
                    ),
                ));
            }
        }
        // Interior knots strictly inside (0, 1): a knot repeated more than
        // `degree` times inside would break continuity of the spline.
        for i in (p + 1)..(n - p - 1) {
            let k = self.knots[i];
            if k <= 0.0 || k >= 1.0 {
                return Err(invalid(
                    format!("{path}.knots[{i}]"),
                    format!("interior knot {k} must lie strictly inside (0, 1)"),
                ));
            }
            if i >= p + 1 + p && self.knots[i - p] == k {
                return Err(invalid(
                    format!("{path}.knots[{i}]"),
                    format!(
                        "interior knot {k} is repeated more than {p} times (the spline would be discontinuous)"
                    ),
                ));
            }
        }
        // the evaluator accepts exactly what the rules above accept
        Knots::from_vec(self.knots.clone()).map_err(|why| invalid(format!("{path}.knots"), why))?;
        Ok(())
    }

    /// This vehicle's spline on its own knot vector (after
    /// [`VehicleSolution::validate`]).
    pub fn spline(&self) -> Result<crate::bspline::Spline, SolutionError> {
        crate::bspline::Spline::with_knots(self.knots.clone(), self.control_points.clone())
            .map_err(|why| invalid("knots", why))
    }
}

impl SolutionFile {
    /// Parse (no scenario check; see [`SolutionFile::validate_against`]).
    pub fn from_json_str(s: &str) -> Result<SolutionFile, SolutionError> {
        serde_json::from_str(strip_bom(s)).map_err(|e| json_error("<string>", &e))
    }

    /// Read and parse a solution file.
    pub fn load(path: impl AsRef<Path>) -> Result<SolutionFile, SolutionError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| SolutionError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_str(strip_bom(&text))
            .map_err(|e| json_error(&path.display().to_string(), &e))
    }

    /// The scenario content hash the file was written for
    /// ([`SCENARIO_HASH_KEY`], [`Scenario::content_hash`]), if it has one.
    pub fn scenario_hash(&self) -> Option<&str> {
        self.extra.get(SCENARIO_HASH_KEY).and_then(|v| v.as_str())
    }

    /// Record the content hash of the scenario this file solves.
    pub fn set_scenario_hash(&mut self, scenario: &Scenario) {
        self.extra.insert(
            SCENARIO_HASH_KEY.into(),
            serde_json::Value::String(scenario.content_hash()),
        );
    }

    /// Pretty JSON; fails on non-finite numbers (JSON cannot hold them).
    pub fn to_json_string(&self) -> Result<String, SolutionError> {
        if !self.objective.is_finite() {
            return Err(SolutionError::Serialize(format!(
                "objective: {} is not finite",
                self.objective
            )));
        }
        for (j, v) in self.vehicles.iter().enumerate() {
            let finite = v.duration_s.is_finite()
                && v.knots.iter().all(|k| k.is_finite())
                && v.control_points.iter().flatten().all(|x| x.is_finite());
            if !finite {
                return Err(SolutionError::Serialize(format!(
                    "vehicles[{j}] ({}): non-finite number",
                    v.name
                )));
            }
        }
        serde_json::to_string_pretty(self).map_err(|e| SolutionError::Serialize(e.to_string()))
    }

    /// Write pretty JSON to `path`.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SolutionError> {
        let path = path.as_ref();
        let mut text = self.to_json_string()?;
        text.push('\n');
        std::fs::write(path, text).map_err(|source| SolutionError::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The vehicle with this name.
    pub fn vehicle(&self, name: &str) -> Option<&VehicleSolution> {
        self.vehicles.iter().find(|v| v.name == name)
    }

    /// Check the file against its scenario: `scenario` equals the scenario's
    /// name; the vehicle names are the scenario's vehicles (same set, each
    /// once, any order); each vehicle passes [`VehicleSolution::validate`];
    /// `objective` is finite.
    pub fn validate_against(&self, scenario: &Scenario) -> Result<(), SolutionError> {
        if self.scenario != scenario.name {
            return Err(invalid(
                "scenario",
                format!(
                    "{:?} is not the scenario {:?}",
                    self.scenario, scenario.name
                ),
            ));
        }
        if !self.objective.is_finite() {
            return Err(invalid(
                "objective",
                format!("{} is not finite", self.objective),
            ));
        }
        let known: Vec<&str> = scenario.vehicles.iter().map(|v| v.name.as_str()).collect();
        let mut seen = HashSet::new();
        for (j, v) in self.vehicles.iter().enumerate() {
            let path = format!("vehicles[{j}].name");
            if !known.contains(&v.name.as_str()) {
                return Err(invalid(
                    path,
                    format!(
                        "{:?} is not a vehicle of {} (known: {})",
                        v.name,
                        scenario.name,
                        known.join(", ")
                    ),
                ));
            }
            if !seen.insert(v.name.as_str()) {
                return Err(invalid(path, format!("duplicate vehicle {:?}", v.name)));
            }
        }
        let missing: Vec<&str> = known
            .iter()
            .copied()
            .filter(|n| !seen.contains(n))
            .collect();
        if !missing.is_empty() {
            return Err(invalid(
                "vehicles",
                format!(
                    "missing vehicle(s) of {}: {}",
                    scenario.name,
                    missing.join(", ")
                ),
            ));
        }
        for (j, v) in self.vehicles.iter().enumerate() {
            v.validate(&format!("vehicles[{j}]"))?;
        }
        Ok(())
    }
}
