//! Scenario files: the mission data of `MODEL.md` ("Scenario data").
//!
//! The types mirror the JSON schema of `scenarios/*.json` key by key
//! (documented in `scenarios/README.md`). Every struct denies unknown keys,
//! and every key is required except `description` and `paper`.
//! Values are stored exactly as in the file (keys ending in `_deg` are
//! degrees); the `*_rad` helpers and [`Scenario::aar_center`] /
//! [`Scenario::gamma`] give SI values.
//!
//! This module is plain data and the rules of the schema
//! ([`Scenario::schema_errors`]). [`Scenario::load`] and
//! [`Scenario::from_json_str`] parse and then run [`Scenario::validate`],
//! which also compiles the user terms: they are defined a layer above, in
//! [`crate::validate`], with the term compiler ([`crate::expr`]). A
//! scenario built in code should be validated before use (the helpers
//! assume a valid scenario).

use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::PathBuf;

/// Degrees to radians.
pub fn deg2rad(deg: f64) -> f64 {
    deg.to_radians()
}

/// Radians to degrees.
pub fn rad2deg(rad: f64) -> f64 {
    rad.to_degrees()
}

/// Both ends of a `[min, max]` pair in degrees to radians.
pub fn deg2rad_pair(pair: [f64; 2]) -> [f64; 2] {
    [deg2rad(pair[0]), deg2rad(pair[1])]
}

/// The only sample order accepted in `weapon.samples_order`.
pub const SAMPLES_ORDER: [&str; 6] = ["x", "y", "h", "v", "gamma", "psi"];

/// The only B-spline degree implemented (cubic).
pub const SUPPORTED_DEGREE: usize = 3;

/// Fewest control points per vehicle when there are two or more vehicles:
/// the collision terms read a window of 6 control points of the later
/// vehicle (`declare::SEP_WINDOW`).
pub const MIN_CONTROL_POINTS_WITH_COLLISIONS: usize = 6;

/// Documented upper bounds on the sizes of a scenario (`scenarios/README.md`,
/// "Limits"). Larger sizes are refused before anything is built, with the
/// memory the NLP would need.
pub mod limits {
    /// Control points per vehicle.
    pub const MAX_CONTROL_POINTS: usize = 500;
    /// Collocation intervals N_c (the check samples 20 N_c points).
    pub const MAX_COLLOCATION_INTERVALS: usize = 5000;
    /// Vehicles.
    pub const MAX_VEHICLES: usize = 64;
    /// Entries of each of `threats`, `no_fly_zones`, `radars`, `targets`.
    pub const MAX_OBSTACLES: usize = 200;
    /// Rows of `weapon.samples`.
    pub const MAX_WEAPON_SAMPLES: usize = 1000;
    /// Largest estimated memory of the NLP (bytes): 4 GiB.
    pub const MAX_NLP_BYTES: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;
    /// Largest |coordinate| anywhere (m): 10 000 km.
    pub const MAX_COORDINATE_M: f64 = 1e7;
    /// Plausible gravity, m/s^2.
    pub const GRAVITY: [f64; 2] = [0.1, 100.0];
    /// Largest objective weight.
    pub const MAX_WEIGHT: f64 = 1e6;
    /// Largest speed limit, m/s.
    pub const MAX_SPEED: f64 = 1e4;
    /// Smallest positive v_min (`limits.v[0]`), m/s: Gamma_j divides by
    /// it (a v_min of 5e-324 made Gamma infinite).
    pub const MIN_SPEED: f64 = 1.0;
    /// Largest |load factor| limit, g.
    pub const MAX_LOAD_FACTOR: f64 = 100.0;
    /// Largest radar exponent c1.
    pub const MAX_RADAR_EXPONENT: f64 = 10.0;
    /// Largest |standard-normal sample|.
    pub const MAX_SAMPLE: f64 = 10.0;
    /// Lowest target height, m (the deepest point on Earth is about -11 km).
    pub const MIN_TARGET_HEIGHT_M: f64 = -11_000.0;
    /// Durations are bounded by this multiple of Gamma_j in Problem 4.
    pub const DURATION_BOUND_GAMMAS: f64 = 10.0;
}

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

/// A number as `{}` prints it, unless that is longer than 16 characters
/// (`1e-300` rather than 300 zeros): for messages.
#[derive(Clone, Copy, Debug)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let plain = format!("{}", self.0);
        if plain.len() > 16 {
            write!(f, "{:e}", self.0)
        } else {
            f.write_str(&plain)
        }
    }
}

/// Errors from reading or validating a scenario. Every validation message
/// starts with the field path (e.g. `vehicles[1].target`) and names the value.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// JSON syntax error, or a key/type mismatch with the schema (unknown
    /// key, missing key, wrong type). `origin` is the file path or `<string>`.
    #[error("{origin}: line {line}, column {column}: {message}")]
    Json {
        origin: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// Serialisation failed (only possible for non-finite numbers).
    #[error("cannot write scenario: {0}")]
    Serialize(String),
    /// A number that must be finite is NaN or infinite.
    #[error("{path}: {} is not finite", Num(*value))]
    NotFinite { path: String, value: f64 },
    /// A `[min, max]` pair with min > max.
    #[error("{path}: min {} > max {}", Num(*min), Num(*max))]
    MinAboveMax { path: String, min: f64, max: f64 },
    /// A value that must be > 0.
    #[error("{path}: {} must be positive", Num(*value))]
    NotPositive { path: String, value: f64 },
    /// A value that must be >= 0.
    #[error("{path}: {} must not be negative", Num(*value))]
    Negative { path: String, value: f64 },
    /// A value outside an allowed interval.
    #[error("{path}: {} is outside {what} [{}, {}]", Num(*value), Num(*min), Num(*max))]
    OutOfRange {
        path: String,
        value: f64,
        what: String,
        min: f64,
        max: f64,
    },
    /// A reference to a name that does not exist.
    #[error("{path}: {value:?} is not a {kind} (known: {known})")]
    UnknownName {
        path: String,
        value: String,
        kind: &'static str,
        known: String,
    },
    /// A name used twice in one list.
    #[error("{path}: duplicate name {name:?} (first at {first})")]
    DuplicateName {
        path: String,
        name: String,
        first: String,
    },
    /// Any other rule; the message names the value and the rule.
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

impl ScenarioError {
    /// The field path the error is about (`None` for I/O, JSON and
    /// serialisation errors, which carry a file/line instead).
    pub fn field_path(&self) -> Option<&str> {
        match self {
            ScenarioError::Io { .. } | ScenarioError::Json { .. } | ScenarioError::Serialize(_) => {
                None
            }
            ScenarioError::NotFinite { path, .. }
            | ScenarioError::MinAboveMax { path, .. }
            | ScenarioError::NotPositive { path, .. }
            | ScenarioError::Negative { path, .. }
            | ScenarioError::OutOfRange { path, .. }
            | ScenarioError::UnknownName { path, .. }
            | ScenarioError::DuplicateName { path, .. }
            | ScenarioError::Invalid { path, .. } => Some(path),
        }
    }
}

/// Mission area (horizontal box), metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Area {
    /// `[x_min, x_max]`, m (east).
    pub x: [f64; 2],
    /// `[y_min, y_max]`, m (north).
    pub y: [f64; 2],
}

/// Table 1 path limits, each `[min, max]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Altitude, m.
    pub h: [f64; 2],
    /// Speed, m/s (`v[0]` is the v_min of Gamma, eq 10).
    pub v: [f64; 2],
    /// Flight-path angle, degrees.
    pub gamma_deg: [f64; 2],
    /// Bank angle, degrees.
    pub mu_deg: [f64; 2],
    /// Tangential load factor, g.
    pub n_x: [f64; 2],
    /// Normal load factor, g.
    pub n_h: [f64; 2],
}

impl Limits {
    /// `gamma_deg` in radians.
    pub fn gamma_rad(&self) -> [f64; 2] {
        deg2rad_pair(self.gamma_deg)
    }
    /// `mu_deg` in radians.
    pub fn mu_rad(&self) -> [f64; 2] {
        deg2rad_pair(self.mu_deg)
    }
}

/// Objective weights w_t, w_r, w_d (eq 23).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    pub time: f64,
    pub radar: f64,
    pub damage: f64,
}

/// Threat: hemisphere |p - center| < radius is forbidden (eq 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Threat {
    pub name: String,
    /// `[x, y, h]`, m.
    pub center: [f64; 3],
    /// m.
    pub radius: f64,
}

/// No-fly zone: infinite vertical cylinder (eq 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoFlyZone {
    pub name: String,
    /// `[x, y]`, m.
    pub center: [f64; 2],
    /// m.
    pub radius: f64,
}

/// Radar: P_d = 1 / (1 + (c2 R^4 / rcs)^c1), R slant range in m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Radar {
    pub name: String,
    /// `[x, y, h]`, m.
    pub position: [f64; 3],
    pub c1: f64,
    /// 1/m^4 times m^2 (so that c2 R^4 / rcs is dimensionless).
    pub c2: f64,
    /// Radar cross-section, m^2.
    pub rcs: f64,
}

/// Terminal tolerances on the release state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerminalTolerance {
    /// m/s.
    pub speed: f64,
    /// degrees.
    pub gamma_deg: f64,
    /// degrees.
    pub heading_deg: f64,
}

impl TerminalTolerance {
    pub fn gamma_rad(&self) -> f64 {
        deg2rad(self.gamma_deg)
    }
    pub fn heading_rad(&self) -> f64 {
        deg2rad(self.heading_deg)
    }
}

/// Standard deviations of the release-state errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReleaseSigma {
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// m.
    pub h: f64,
    /// m/s.
    pub v: f64,
    /// degrees.
    pub gamma_deg: f64,
    /// degrees.
    pub psi_deg: f64,
}

impl ReleaseSigma {
    /// Sigmas in SI, in the sample order (x, y, h, v, gamma, psi): m, m, m,
    /// m/s, rad, rad.
    pub fn as_si_array(&self) -> [f64; 6] {
        [
            self.x,
            self.y,
            self.h,
            self.v,
            deg2rad(self.gamma_deg),
            deg2rad(self.psi_deg),
        ]
    }
}

/// Weapon and release model (section 2.1, eq 12).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weapon {
    /// v_r, m/s.
    pub release_speed: f64,
    /// gamma_r, degrees.
    pub release_gamma_deg: f64,
    /// h_r, m.
    pub release_altitude: f64,
    /// `[dx, dy, dh]`, m.
    pub aar_half_widths: [f64; 3],
    pub terminal_tolerance: TerminalTolerance,
    /// L, m.
    pub lethal_radius: f64,
    pub release_sigma: ReleaseSigma,
    /// Must be exactly `["x","y","h","v","gamma","psi"]`.
    pub samples_order: Vec<String>,
    /// Standard-normal samples xi_s, each of length 6 (checked by validate).
    pub samples: Vec<Vec<f64>>,
}

impl Weapon {
    /// gamma_r in radians.
    pub fn release_gamma_rad(&self) -> f64 {
        deg2rad(self.release_gamma_deg)
    }
}

/// Target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    pub name: String,
    /// `[x, y, h]`, m.
    pub position: [f64; 3],
}

/// Discretisation of the B-spline flat outputs and the collocation grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Discretization {
    /// B-spline degree; must be 3.
    pub degree: usize,
    /// m, number of control points per vehicle (>= degree + 1).
    pub control_points: usize,
    /// N_c, number of collocation intervals (>= 1).
    pub collocation_intervals: usize,
    /// Coarse-to-fine grids (numbers of intervals), strictly increasing,
    /// each >= 1, ending with `collocation_intervals`.
    pub multiresolution: Vec<usize>,
}

impl Discretization {
    /// The clamped uniform knot vector of MODEL.md:
    /// `[0; degree+1], 1/(m-degree), ..., (m-degree-1)/(m-degree), [1; degree+1]`,
    /// length m + degree + 1. Requires m >= degree + 1.
    pub fn uniform_clamped_knots(&self) -> Vec<f64> {
        let p = self.degree;
        let m = self.control_points;
        let spans = m - p;
        let mut k = Vec::with_capacity(m + p + 1);
        k.extend(std::iter::repeat_n(0.0, p + 1));
        for i in 1..spans {
            k.push(i as f64 / spans as f64);
        }
        k.extend(std::iter::repeat_n(1.0, p + 1));
        k
    }
}

/// Initial controls (Phi_0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialControls {
    /// degrees.
    pub mu_deg: f64,
    pub n_x: f64,
    pub n_h: f64,
}

impl InitialControls {
    pub fn mu_rad(&self) -> f64 {
        deg2rad(self.mu_deg)
    }
}

/// One UCAV.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vehicle {
    pub name: String,
    /// IP `[x, y, h]`, m.
    pub initial_position: [f64; 3],
    /// m/s.
    pub initial_speed: f64,
    /// degrees.
    pub initial_gamma_deg: f64,
    /// degrees, from +x towards +y.
    pub initial_heading_deg: f64,
    pub initial_controls: InitialControls,
    /// Name of a target in `targets`.
    pub target: String,
    /// psi_a, degrees, from +x towards +y.
    pub attack_heading_deg: f64,
}

impl Vehicle {
    pub fn initial_gamma_rad(&self) -> f64 {
        deg2rad(self.initial_gamma_deg)
    }
    pub fn initial_heading_rad(&self) -> f64 {
        deg2rad(self.initial_heading_deg)
    }
    pub fn attack_heading_rad(&self) -> f64 {
        deg2rad(self.attack_heading_deg)
    }
}

/// Arrival-time coordination (eq 8). In JSON: `{"kind": "simultaneous"}`
/// or `{"kind": "sequence", "order": [...], "interval_s": 30, "tight": true}`;
/// any other key (or a sequence key on `simultaneous`) is an error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawTiming", into = "RawTiming")]
pub enum Timing {
    /// T_j = T_1 for all j.
    Simultaneous,
    /// For consecutive vehicles of `order`: T_next - T_prev = interval_s
    /// (`tight`) or >= interval_s.
    Sequence {
        order: Vec<String>,
        interval_s: f64,
        tight: bool,
    },
}

/// The JSON shape of [`Timing`] (serde's internally tagged enums do not
/// reject unknown keys on unit variants, so the check is done by hand).
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTiming {
    kind: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    order: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    interval_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tight: Option<bool>,
}

impl TryFrom<RawTiming> for Timing {
    type Error = String;
    fn try_from(r: RawTiming) -> Result<Timing, String> {
        match r.kind.as_str() {
            "simultaneous" => {
                let extra: Vec<&str> = [
                    ("order", r.order.is_some()),
                    ("interval_s", r.interval_s.is_some()),
                    ("tight", r.tight.is_some()),
                ]
                .iter()
                .filter(|(_, present)| *present)
                .map(|(k, _)| *k)
                .collect();
                if extra.is_empty() {
                    Ok(Timing::Simultaneous)
                } else {
                    Err(format!(
                        "timing: unknown field `{}` for kind \"simultaneous\" (it takes no other key)",
                        extra.join("`, `")
                    ))
                }
            }
            "sequence" => {
                let missing =
                    |k: &str| format!("timing: missing field `{k}` for kind \"sequence\"");
                Ok(Timing::Sequence {
                    order: r.order.ok_or_else(|| missing("order"))?,
                    interval_s: r.interval_s.ok_or_else(|| missing("interval_s"))?,
                    tight: r.tight.ok_or_else(|| missing("tight"))?,
                })
            }
            other => Err(format!(
                "timing.kind: {other:?} is not a timing kind (known: simultaneous, sequence)"
            )),
        }
    }
}

impl From<Timing> for RawTiming {
    fn from(t: Timing) -> RawTiming {
        match t {
            Timing::Simultaneous => RawTiming {
                kind: "simultaneous".into(),
                order: None,
                interval_s: None,
                tight: None,
            },
            Timing::Sequence {
                order,
                interval_s,
                tight,
            } => RawTiming {
                kind: "sequence".into(),
                order: Some(order),
                interval_s: Some(interval_s),
                tight: Some(tight),
            },
        }
    }
}

/// The paper's reported figures (for side-by-side tables only). Free-form:
/// the known keys are typed, any other key is kept in `extra`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PaperFigures {
    /// Gamma_j per vehicle, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma_s: Option<Vec<f64>>,
    /// Mean detection probability per vehicle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_detection: Option<Vec<f64>>,
    /// Damage probability per vehicle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damage: Option<Vec<f64>>,
    /// Any other key, kept as is.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Free text describing the units (informative only).
    pub units: String,
    /// g, m/s^2.
    pub gravity: f64,
    pub area: Area,
    pub limits: Limits,
    pub weights: Weights,
    /// Minimum pairwise separation, m (eq 7).
    pub safety_radius: f64,
    pub threats: Vec<Threat>,
    pub no_fly_zones: Vec<NoFlyZone>,
    pub radars: Vec<Radar>,
    pub weapon: Weapon,
    pub targets: Vec<Target>,
    pub discretization: Discretization,
    pub vehicles: Vec<Vehicle>,
    pub timing: Timing,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper: Option<PaperFigures>,
    /// User terms: expression constraints and costs (`crate::expr`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub terms: Vec<crate::termspec::TermSpec>,
}

/// serde_json's message without its trailing " at line L column C".
pub(crate) fn json_message(e: &serde_json::Error) -> String {
    let full = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    full.strip_suffix(&suffix).unwrap_or(&full).to_string()
}

/// The text without a leading UTF-8 byte-order mark (editors on some
/// systems write one; JSON readers must accept it).
pub(crate) fn strip_bom(s: &str) -> &str {
    s.strip_prefix('\u{feff}').unwrap_or(s)
}

fn json_error(origin: &str, e: &serde_json::Error) -> ScenarioError {
    ScenarioError::Json {
        origin: origin.to_string(),
        line: e.line(),
        column: e.column(),
        message: json_message(e),
    }
}

impl Scenario {
    /// Parse without validating (for tools that want to report every
    /// problem via [`Scenario::validation_errors`]).
    pub fn from_json_str_unvalidated(s: &str) -> Result<Scenario, ScenarioError> {
        Self::parse_json(s, "<string>")
    }

    /// Parse the JSON of a scenario file (`origin`: its path, or
    /// `<string>`), checking no rule beyond the schema's keys and types.
    pub(crate) fn parse_json(s: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        serde_json::from_str(strip_bom(s)).map_err(|e| json_error(origin, &e))
    }

    /// Pretty JSON in the file schema; `from_json_str(to_json_string())`
    /// gives back an equal scenario. Fails only on non-finite numbers.
    pub fn to_json_string(&self) -> Result<String, ScenarioError> {
        if let Some(e) = self
            .schema_errors()
            .into_iter()
            .find(|e| matches!(e, ScenarioError::NotFinite { .. }))
        {
            return Err(ScenarioError::Serialize(e.to_string()));
        }
        serde_json::to_string_pretty(self).map_err(|e| ScenarioError::Serialize(e.to_string()))
    }

    /// Every rule of the file schema violated, in a fixed order (empty if
    /// none), without compiling the terms: [`Scenario::validation_errors`]
    /// adds those.
    pub fn schema_errors(&self) -> Vec<ScenarioError> {
        let mut v = Validator::default();
        v.run(self);
        v.errors
    }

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

    /// Index of the vehicle with this name.
    pub fn vehicle_index(&self, name: &str) -> Option<usize> {
        self.vehicles.iter().position(|v| v.name == name)
    }

    /// Index of the target with this name.
    pub fn target_index(&self, name: &str) -> Option<usize> {
        self.targets.iter().position(|t| t.name == name)
    }

    /// The target of vehicle `j`. Panics if `j` is out of range or the
    /// target is unknown (cannot happen in a validated scenario).
    pub fn target_of(&self, j: usize) -> &Target {
        let name = &self.vehicles[j].target;
        self.targets
            .iter()
            .find(|t| &t.name == name)
            .unwrap_or_else(|| panic!("vehicles[{j}].target {name:?} is not a target"))
    }

    /// Bomb fall time t_fall from the release state onto a target at height
    /// `target_h` (MODEL.md): (v_r sin g_r + sqrt(v_r^2 sin^2 g_r + 2 g (h_r - h_T))) / g, s.
    pub fn fall_time(&self, target_h: f64) -> f64 {
        let w = &self.weapon;
        let g = self.gravity;
        let vs = w.release_speed * w.release_gamma_rad().sin();
        (vs + (vs * vs + 2.0 * g * (w.release_altitude - target_h)).sqrt()) / g
    }

    /// Horizontal bomb range R_b = v_r cos(gamma_r) t_fall, m.
    pub fn release_range(&self, target_h: f64) -> f64 {
        let w = &self.weapon;
        w.release_speed * w.release_gamma_rad().cos() * self.fall_time(target_h)
    }

    /// AAR centre (x_a, y_a, h_a) of vehicle `j`, m:
    /// (x_T - R_b cos psi_a, y_T - R_b sin psi_a, h_r). Panics like
    /// [`Scenario::target_of`].
    pub fn aar_center(&self, vehicle_index: usize) -> [f64; 3] {
        let t = self.target_of(vehicle_index).position;
        let psi = self.vehicles[vehicle_index].attack_heading_rad();
        let rb = self.release_range(t[2]);
        [
            t[0] - rb * psi.cos(),
            t[1] - rb * psi.sin(),
            self.weapon.release_altitude,
        ]
    }

    /// Gamma_j = |IP_j - AAR centre_j| / v_min (eq 10), s.
    pub fn gamma(&self, vehicle_index: usize) -> f64 {
        let c = self.aar_center(vehicle_index);
        let p = self.vehicles[vehicle_index].initial_position;
        let d = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
        d / self.limits.v[0]
    }

    /// Vehicle indices in arrival order: the `sequence` order, or file order
    /// for `simultaneous`. Panics on unknown names (validate first).
    pub fn arrival_order(&self) -> Vec<usize> {
        match &self.timing {
            Timing::Simultaneous => (0..self.vehicles.len()).collect(),
            Timing::Sequence { order, .. } => order
                .iter()
                .map(|n| {
                    self.vehicle_index(n)
                        .unwrap_or_else(|| panic!("timing.order: {n:?} is not a vehicle"))
                })
                .collect(),
        }
    }
}

#[derive(Default)]
struct Validator {
    errors: Vec<ScenarioError>,
}

impl Validator {
    fn push(&mut self, e: ScenarioError) {
        self.errors.push(e);
    }

    fn invalid(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.push(ScenarioError::Invalid {
            path: path.into(),
            message: message.into(),
        });
    }

    /// Returns true if finite.
    fn finite(&mut self, path: &str, value: f64) -> bool {
        if value.is_finite() {
            true
        } else {
            self.push(ScenarioError::NotFinite {
                path: path.to_string(),
                value,
            });
            false
        }
    }

    fn finite_all(&mut self, path: &str, values: &[f64]) -> bool {
        let mut ok = true;
        for (i, &x) in values.iter().enumerate() {
            ok &= self.finite(&format!("{path}[{i}]"), x);
        }
        ok
    }

    fn positive(&mut self, path: &str, value: f64) {
        if self.finite(path, value) && value <= 0.0 {
            self.push(ScenarioError::NotPositive {
                path: path.to_string(),
                value,
            });
        }
    }

    fn non_negative(&mut self, path: &str, value: f64) {
        if self.finite(path, value) && value < 0.0 {
            self.push(ScenarioError::Negative {
                path: path.to_string(),
                value,
            });
        }
    }

    /// `[min, max]` with min <= max (or min < max if `strict`). Returns true
    /// if the pair is usable.
    fn pair(&mut self, path: &str, p: [f64; 2], strict: bool) -> bool {
        if !self.finite_all(path, &p) {
            return false;
        }
        if p[0] > p[1] {
            self.push(ScenarioError::MinAboveMax {
                path: path.to_string(),
                min: p[0],
                max: p[1],
            });
            return false;
        }
        if strict && p[0] == p[1] {
            self.invalid(
                path,
                format!("min {} == max {}: the interval is empty", p[0], p[1]),
            );
            return false;
        }
        true
    }

    /// Coordinates (or lengths) finite and within the documented bound.
    fn coords(&mut self, path: &str, values: &[f64]) -> bool {
        if !self.finite_all(path, values) {
            return false;
        }
        let mut ok = true;
        for (i, &x) in values.iter().enumerate() {
            if x.abs() > limits::MAX_COORDINATE_M {
                let p = if values.len() == 1 {
                    path.to_string()
                } else {
                    format!("{path}[{i}]")
                };
                self.push(ScenarioError::OutOfRange {
                    path: p,
                    value: x,
                    what: "the plausible coordinates and lengths (m)".into(),
                    min: -limits::MAX_COORDINATE_M,
                    max: limits::MAX_COORDINATE_M,
                });
                ok = false;
            }
        }
        ok
    }

    /// A finite value within a documented plausibility range.
    /// Skipped when `path` already has an error (e.g. "must be positive").
    fn within_limit(&mut self, path: &str, value: f64, what: &str, range: [f64; 2]) {
        if self.errors.iter().any(|e| e.field_path() == Some(path)) {
            return;
        }
        self.within(path, value, what, range, true);
    }

    /// A list no longer than its documented bound.
    fn count(&mut self, path: &str, n: usize, max: usize, what: &str) {
        if n > max {
            self.invalid(
                path,
                format!("{n} {what} exceed the limit of {max} (scenarios/README.md, Limits)"),
            );
        }
    }

    /// Cross-checks of a scenario that passed every other rule: AAR boxes
    /// inside the area, initial separation, arrival times reachable.
    fn consistency(&mut self, s: &Scenario) {
        let hw = s.weapon.aar_half_widths;
        let mut t_range = Vec::with_capacity(s.vehicles.len());
        for (j, v) in s.vehicles.iter().enumerate() {
            let c = s.aar_center(j);
            let p = format!("vehicles[{j}].attack_heading_deg");
            for (axis, k, range) in [("area.x", 0, s.area.x), ("area.y", 1, s.area.y)] {
                if c[k] + hw[k] < range[0] || c[k] - hw[k] > range[1] {
                    self.invalid(
                        p.clone(),
                        format!(
                            "the AAR box of {} ({:.0} +- {} m in {}, from target {} at release range {:.0} m on attack heading {} deg) lies outside {axis} [{}, {}]",
                            v.name,
                            c[k],
                            hw[k],
                            ["x", "y"][k],
                            v.target,
                            s.release_range(s.target_of(j).position[2]),
                            v.attack_heading_deg,
                            range[0],
                            range[1]
                        ),
                    );
                }
            }
            // duration bounds of Problem 4: the straight line at v_max to
            // the nearest corner of the AAR box, and 10 Gamma
            let ip = v.initial_position;
            let dist =
                ((ip[0] - c[0]).powi(2) + (ip[1] - c[1]).powi(2) + (ip[2] - c[2]).powi(2)).sqrt();
            let reach = (dist - (hw[0] * hw[0] + hw[1] * hw[1] + hw[2] * hw[2]).sqrt()).max(0.0);
            let lo = (reach / s.limits.v[1]).max(1.0);
            let hi = limits::DURATION_BOUND_GAMMAS * s.gamma(j);
            t_range.push([lo, hi]);
            for (k, u) in s.vehicles.iter().enumerate().take(j) {
                let q = u.initial_position;
                let d = ((ip[0] - q[0]).powi(2) + (ip[1] - q[1]).powi(2) + (ip[2] - q[2]).powi(2))
                    .sqrt();
                if d < s.safety_radius {
                    self.invalid(
                        format!("vehicles[{j}].initial_position"),
                        format!(
                            "{} starts {d:.1} m from {} (vehicles[{k}]), closer than safety_radius {} m",
                            v.name, u.name, s.safety_radius
                        ),
                    );
                }
            }
        }
        let fmt = |r: [f64; 2]| format!("[{:.1}, {:.1}] s", r[0], r[1]);
        match &s.timing {
            Timing::Simultaneous => {
                let lo = t_range.iter().map(|r| r[0]).fold(f64::MIN, f64::max);
                let hi = t_range.iter().map(|r| r[1]).fold(f64::MAX, f64::min);
                if lo > hi {
                    let jl = t_range.iter().position(|r| r[0] == lo).unwrap_or(0);
                    let jh = t_range.iter().position(|r| r[1] == hi).unwrap_or(0);
                    self.invalid(
                        "timing.kind",
                        format!(
                            "simultaneous arrival is impossible: {} needs at least {lo:.1} s, {} may take at most {hi:.1} s ({} Gamma)",
                            s.vehicles[jl].name,
                            s.vehicles[jh].name,
                            limits::DURATION_BOUND_GAMMAS
                        ),
                    );
                }
            }
            Timing::Sequence {
                interval_s, tight, ..
            } => {
                let order = s.arrival_order();
                let mut r = t_range[order[0]];
                for w in order.windows(2) {
                    let b = t_range[w[1]];
                    let shifted = if *tight {
                        [r[0] + interval_s, r[1] + interval_s]
                    } else {
                        [r[0] + interval_s, f64::INFINITY]
                    };
                    let next = [shifted[0].max(b[0]), shifted[1].min(b[1])];
                    if next[0] > next[1] {
                        self.invalid(
                            "timing.interval_s",
                            format!(
                                "{interval_s} s cannot be met: {} would arrive within {} after {}, but its duration is bounded to {} (at most {} Gamma)",
                                s.vehicles[w[1]].name,
                                fmt(shifted),
                                s.vehicles[w[0]].name,
                                fmt(b),
                                limits::DURATION_BOUND_GAMMAS
                            ),
                        );
                        return;
                    }
                    r = next;
                }
            }
        }
    }

    fn within(&mut self, path: &str, value: f64, what: &str, range: [f64; 2], ok: bool) {
        if ok && value.is_finite() && (value < range[0] || value > range[1]) {
            self.push(ScenarioError::OutOfRange {
                path: path.to_string(),
                value,
                what: what.to_string(),
                min: range[0],
                max: range[1],
            });
        }
    }

    fn names<'a>(&mut self, list: &str, names: impl Iterator<Item = &'a str>) {
        let mut seen: HashMap<&str, usize> = HashMap::new();
        for (i, n) in names.enumerate() {
            let path = format!("{list}[{i}].name");
            if n.trim().is_empty() {
                self.invalid(path, format!("{n:?} is empty"));
                continue;
            }
            if let Some(&first) = seen.get(n) {
                self.push(ScenarioError::DuplicateName {
                    path,
                    name: n.to_string(),
                    first: format!("{list}[{first}].name"),
                });
            } else {
                seen.insert(n, i);
            }
        }
    }

    fn run(&mut self, s: &Scenario) {
        // Scalars and pairs.
        if s.name.trim().is_empty() {
            self.invalid("name", format!("{:?} is empty", s.name));
        }
        self.positive("gravity", s.gravity);
        self.within_limit(
            "gravity",
            s.gravity,
            "the plausible gravity (m/s^2)",
            limits::GRAVITY,
        );
        let area_x = self.pair("area.x", s.area.x, true) && self.coords("area.x", &s.area.x);
        let area_y = self.pair("area.y", s.area.y, true) && self.coords("area.y", &s.area.y);
        let l = &s.limits;
        let lh = self.pair("limits.h", l.h, false) && self.coords("limits.h", &l.h);
        let lv = self.pair("limits.v", l.v, false);
        if lv {
            self.within_limit(
                "limits.v[1]",
                l.v[1],
                "the plausible speeds (m/s)",
                [0.0, limits::MAX_SPEED],
            );
        }
        if lv && l.v[0] <= 0.0 {
            self.push(ScenarioError::NotPositive {
                path: "limits.v[0]".into(),
                value: l.v[0],
            });
        } else if lv {
            self.within_limit(
                "limits.v[0]",
                l.v[0],
                "the plausible speeds (m/s)",
                [limits::MIN_SPEED, limits::MAX_SPEED],
            );
        }
        let lg = self.pair("limits.gamma_deg", l.gamma_deg, false);
        if lg {
            for (i, &x) in l.gamma_deg.iter().enumerate() {
                self.within(
                    &format!("limits.gamma_deg[{i}]"),
                    x,
                    "the flight-path angle range",
                    [-90.0, 90.0],
                    true,
                );
            }
        }
        let lmu = self.pair("limits.mu_deg", l.mu_deg, false);
        if lmu {
            for (i, &x) in l.mu_deg.iter().enumerate() {
                if x.abs() >= 90.0 {
                    self.invalid(
                        format!("limits.mu_deg[{i}]"),
                        format!("{x} must lie strictly between -90 and 90 (the smooth bank-limit form needs |mu| < 90 deg)"),
                    );
                }
            }
        }
        let lnx = self.pair("limits.n_x", l.n_x, false);
        let lnh = self.pair("limits.n_h", l.n_h, false);
        for (k, pair, ok) in [("n_x", l.n_x, lnx), ("n_h", l.n_h, lnh)] {
            if ok {
                for (i, &x) in pair.iter().enumerate() {
                    self.within_limit(
                        &format!("limits.{k}[{i}]"),
                        x,
                        "the plausible load factors (g)",
                        [-limits::MAX_LOAD_FACTOR, limits::MAX_LOAD_FACTOR],
                    );
                }
            }
        }
        for (k, w) in [
            ("time", s.weights.time),
            ("radar", s.weights.radar),
            ("damage", s.weights.damage),
        ] {
            let path = format!("weights.{k}");
            self.non_negative(&path, w);
            self.within_limit(&path, w, "the allowed weights", [0.0, limits::MAX_WEIGHT]);
        }
        self.positive("safety_radius", s.safety_radius);
        if area_x && area_y && s.safety_radius.is_finite() {
            let diag = (s.area.x[1] - s.area.x[0]).hypot(s.area.y[1] - s.area.y[0]);
            if s.safety_radius >= diag {
                self.invalid(
                    "safety_radius",
                    format!(
                        "{} m is not smaller than the diagonal of the area ({diag:.0} m): no two vehicles could ever be that far apart",
                        s.safety_radius
                    ),
                );
            }
        }
        for (list, n) in [
            ("threats", s.threats.len()),
            ("no_fly_zones", s.no_fly_zones.len()),
            ("radars", s.radars.len()),
            ("targets", s.targets.len()),
        ] {
            self.count(list, n, limits::MAX_OBSTACLES, "entries");
        }
        self.count(
            "vehicles",
            s.vehicles.len(),
            limits::MAX_VEHICLES,
            "vehicles",
        );
        self.count(
            "weapon.samples",
            s.weapon.samples.len(),
            limits::MAX_WEAPON_SAMPLES,
            "samples",
        );

        // Obstacles and radars.
        self.names("threats", s.threats.iter().map(|t| t.name.as_str()));
        for (i, t) in s.threats.iter().enumerate() {
            self.coords(&format!("threats[{i}].center"), &t.center);
            self.positive(&format!("threats[{i}].radius"), t.radius);
            self.coords(&format!("threats[{i}].radius"), &[t.radius]);
        }
        self.names(
            "no_fly_zones",
            s.no_fly_zones.iter().map(|z| z.name.as_str()),
        );
        for (i, z) in s.no_fly_zones.iter().enumerate() {
            self.coords(&format!("no_fly_zones[{i}].center"), &z.center);
            self.positive(&format!("no_fly_zones[{i}].radius"), z.radius);
            self.coords(&format!("no_fly_zones[{i}].radius"), &[z.radius]);
        }
        self.names("radars", s.radars.iter().map(|r| r.name.as_str()));
        for (i, r) in s.radars.iter().enumerate() {
            self.coords(&format!("radars[{i}].position"), &r.position);
            self.positive(&format!("radars[{i}].c1"), r.c1);
            self.within_limit(
                &format!("radars[{i}].c1"),
                r.c1,
                "the allowed radar exponents",
                [0.0, limits::MAX_RADAR_EXPONENT],
            );
            self.positive(&format!("radars[{i}].c2"), r.c2);
            self.positive(&format!("radars[{i}].rcs"), r.rcs);
        }

        // Weapon.
        let w = &s.weapon;
        self.positive("weapon.release_speed", w.release_speed);
        self.within("weapon.release_speed", w.release_speed, "limits.v", l.v, lv);
        if self.finite("weapon.release_gamma_deg", w.release_gamma_deg) {
            self.within(
                "weapon.release_gamma_deg",
                w.release_gamma_deg,
                "limits.gamma_deg",
                l.gamma_deg,
                lg,
            );
        }
        if self.finite("weapon.release_altitude", w.release_altitude) {
            self.within(
                "weapon.release_altitude",
                w.release_altitude,
                "limits.h",
                l.h,
                lh,
            );
        }
        for (i, &x) in w.aar_half_widths.iter().enumerate() {
            self.non_negative(&format!("weapon.aar_half_widths[{i}]"), x);
        }
        let tt = &w.terminal_tolerance;
        self.non_negative("weapon.terminal_tolerance.speed", tt.speed);
        self.non_negative("weapon.terminal_tolerance.gamma_deg", tt.gamma_deg);
        self.non_negative("weapon.terminal_tolerance.heading_deg", tt.heading_deg);
        self.positive("weapon.lethal_radius", w.lethal_radius);
        let rs = &w.release_sigma;
        for (k, x) in [
            ("x", rs.x),
            ("y", rs.y),
            ("h", rs.h),
            ("v", rs.v),
            ("gamma_deg", rs.gamma_deg),
            ("psi_deg", rs.psi_deg),
        ] {
            self.non_negative(&format!("weapon.release_sigma.{k}"), x);
        }
        if w.samples_order.iter().map(String::as_str).ne(SAMPLES_ORDER) {
            self.invalid(
                "weapon.samples_order",
                format!("{:?} must be exactly {:?}", w.samples_order, SAMPLES_ORDER),
            );
        }
        if w.samples.is_empty() {
            self.invalid("weapon.samples", "no samples (J_dest needs at least one)");
        }
        for (i, row) in w.samples.iter().enumerate() {
            if row.len() != 6 {
                self.invalid(
                    format!("weapon.samples[{i}]"),
                    format!(
                        "has {} entries, expected 6 (x, y, h, v, gamma, psi)",
                        row.len()
                    ),
                );
            }
            if self.finite_all(&format!("weapon.samples[{i}]"), row) {
                if let Some((k, &x)) = row
                    .iter()
                    .enumerate()
                    .find(|(_, x)| x.abs() > limits::MAX_SAMPLE)
                {
                    self.push(ScenarioError::OutOfRange {
                        path: format!("weapon.samples[{i}][{k}]"),
                        value: x,
                        what: "the plausible standard-normal samples".into(),
                        min: -limits::MAX_SAMPLE,
                        max: limits::MAX_SAMPLE,
                    });
                }
            }
        }
        for (k, x) in [
            ("lethal_radius", w.lethal_radius),
            ("release_altitude", w.release_altitude),
            ("release_sigma.x", w.release_sigma.x),
            ("release_sigma.y", w.release_sigma.y),
            ("release_sigma.h", w.release_sigma.h),
        ] {
            self.coords(&format!("weapon.{k}"), &[x]);
        }
        self.coords("weapon.aar_half_widths", &w.aar_half_widths);

        // Targets.
        self.names("targets", s.targets.iter().map(|t| t.name.as_str()));
        for (i, t) in s.targets.iter().enumerate() {
            let path = format!("targets[{i}].position");
            if self.coords(&path, &t.position) && t.position[2] < limits::MIN_TARGET_HEIGHT_M {
                self.invalid(
                    format!("{path}[2]"),
                    format!(
                        "target height {} m is more than {} km below sea level (the deepest point on Earth is about 11 km down)",
                        t.position[2],
                        -limits::MIN_TARGET_HEIGHT_M / 1000.0
                    ),
                );
            }
            if self.finite_all(&path, &t.position)
                && w.release_altitude.is_finite()
                && w.release_altitude <= t.position[2]
            {
                self.invalid(
                    format!("{path}[2]"),
                    format!(
                        "target height {} is not below weapon.release_altitude {} (the fall time needs h_r > h_T)",
                        t.position[2], w.release_altitude
                    ),
                );
            }
        }

        // Discretisation.
        let d = &s.discretization;
        if d.degree != SUPPORTED_DEGREE {
            self.invalid(
                "discretization.degree",
                format!(
                    "{} is not supported: only cubic B-splines (degree 3) are implemented",
                    d.degree
                ),
            );
        }
        if d.control_points < d.degree + 1 {
            self.invalid(
                "discretization.control_points",
                format!(
                    "{} is fewer than degree + 1 = {} needed by a degree-{} B-spline",
                    d.control_points,
                    d.degree + 1,
                    d.degree
                ),
            );
        }
        if d.control_points > d.degree {
            if let Err(e) = s.check_discretization(d.control_points, d.collocation_intervals) {
                self.push(e);
            }
        }
        if d.collocation_intervals < 1 {
            self.invalid(
                "discretization.collocation_intervals",
                format!("{} must be at least 1", d.collocation_intervals),
            );
        }
        if d.multiresolution.is_empty() {
            self.invalid(
                "discretization.multiresolution",
                "is empty (give at least [collocation_intervals])",
            );
        }
        for (i, &n) in d.multiresolution.iter().enumerate() {
            let path = format!("discretization.multiresolution[{i}]");
            if n == 0 {
                self.invalid(path, "0 intervals (each entry must be at least 1)");
            } else if i > 0 && n <= d.multiresolution[i - 1] {
                self.invalid(
                    path,
                    format!(
                        "{n} is not greater than the previous entry {} (entries must increase strictly)",
                        d.multiresolution[i - 1]
                    ),
                );
            }
        }
        if let Some(&last) = d.multiresolution.last() {
            if last != d.collocation_intervals {
                self.invalid(
                    format!(
                        "discretization.multiresolution[{}]",
                        d.multiresolution.len() - 1
                    ),
                    format!(
                        "last entry {last} must equal discretization.collocation_intervals {}",
                        d.collocation_intervals
                    ),
                );
            }
        }

        // Vehicles.
        if s.vehicles.is_empty() {
            self.invalid("vehicles", "no vehicles");
        }
        self.names("vehicles", s.vehicles.iter().map(|v| v.name.as_str()));
        let target_names: Vec<&str> = s.targets.iter().map(|t| t.name.as_str()).collect();
        for (j, v) in s.vehicles.iter().enumerate() {
            let p = format!("vehicles[{j}]");
            let pos_path = format!("{p}.initial_position");
            let pos_ok = self.coords(&pos_path, &v.initial_position);
            if pos_ok {
                let ip = v.initial_position;
                self.within(&format!("{pos_path}[0]"), ip[0], "area.x", s.area.x, area_x);
                self.within(&format!("{pos_path}[1]"), ip[1], "area.y", s.area.y, area_y);
                self.within(&format!("{pos_path}[2]"), ip[2], "limits.h", l.h, lh);
                for t in &s.threats {
                    let dist = ((ip[0] - t.center[0]).powi(2)
                        + (ip[1] - t.center[1]).powi(2)
                        + (ip[2] - t.center[2]).powi(2))
                    .sqrt();
                    if dist < t.radius {
                        self.invalid(
                            pos_path.clone(),
                            format!(
                                "{:?} is inside threat {:?} (distance {dist} < radius {})",
                                ip, t.name, t.radius
                            ),
                        );
                    }
                }
                for z in &s.no_fly_zones {
                    let dist =
                        ((ip[0] - z.center[0]).powi(2) + (ip[1] - z.center[1]).powi(2)).sqrt();
                    if dist < z.radius {
                        self.invalid(
                            pos_path.clone(),
                            format!(
                                "{:?} is inside no-fly zone {:?} (horizontal distance {dist} < radius {})",
                                ip, z.name, z.radius
                            ),
                        );
                    }
                }
            }
            let sp = format!("{p}.initial_speed");
            self.positive(&sp, v.initial_speed);
            self.within(&sp, v.initial_speed, "limits.v", l.v, lv);
            let gp = format!("{p}.initial_gamma_deg");
            if self.finite(&gp, v.initial_gamma_deg) {
                self.within(
                    &gp,
                    v.initial_gamma_deg,
                    "limits.gamma_deg",
                    l.gamma_deg,
                    lg,
                );
            }
            self.finite(&format!("{p}.initial_heading_deg"), v.initial_heading_deg);
            let c = &v.initial_controls;
            let mp = format!("{p}.initial_controls.mu_deg");
            if self.finite(&mp, c.mu_deg) {
                self.within(&mp, c.mu_deg, "limits.mu_deg", l.mu_deg, lmu);
            }
            let xp = format!("{p}.initial_controls.n_x");
            if self.finite(&xp, c.n_x) {
                self.within(&xp, c.n_x, "limits.n_x", l.n_x, lnx);
            }
            let hp = format!("{p}.initial_controls.n_h");
            if self.finite(&hp, c.n_h) {
                self.within(&hp, c.n_h, "limits.n_h", l.n_h, lnh);
            }
            if !target_names.contains(&v.target.as_str()) {
                self.push(ScenarioError::UnknownName {
                    path: format!("{p}.target"),
                    value: v.target.clone(),
                    kind: "target",
                    known: target_names.join(", "),
                });
            }
            self.finite(&format!("{p}.attack_heading_deg"), v.attack_heading_deg);
        }

        // Timing.
        if let Timing::Sequence {
            order, interval_s, ..
        } = &s.timing
        {
            self.non_negative("timing.interval_s", *interval_s);
            let vehicle_names: Vec<&str> = s.vehicles.iter().map(|v| v.name.as_str()).collect();
            let mut seen: HashMap<&str, usize> = HashMap::new();
            for (i, n) in order.iter().enumerate() {
                let path = format!("timing.order[{i}]");
                if !vehicle_names.contains(&n.as_str()) {
                    self.push(ScenarioError::UnknownName {
                        path,
                        value: n.clone(),
                        kind: "vehicle",
                        known: vehicle_names.join(", "),
                    });
                } else if let Some(&first) = seen.get(n.as_str()) {
                    self.push(ScenarioError::DuplicateName {
                        path,
                        name: n.clone(),
                        first: format!("timing.order[{first}]"),
                    });
                } else {
                    seen.insert(n, i);
                }
            }
            let missing: Vec<&str> = vehicle_names
                .iter()
                .copied()
                .filter(|n| !order.iter().any(|o| o == n))
                .collect();
            if !missing.is_empty() {
                self.invalid(
                    "timing.order",
                    format!(
                        "{:?} does not name every vehicle exactly once (missing: {})",
                        order,
                        missing.join(", ")
                    ),
                );
            }
        }

        // Geometry and timing that only make sense on an otherwise valid
        // scenario (they use the AAR centres and Gamma).
        if self.errors.is_empty() {
            self.consistency(s);
        }

        // Paper figures (optional, informative): numbers must be finite.
        if let Some(paper) = &s.paper {
            for (k, list) in [
                ("gamma_s", &paper.gamma_s),
                ("mean_detection", &paper.mean_detection),
                ("damage", &paper.damage),
            ] {
                if let Some(list) = list {
                    self.finite_all(&format!("paper.{k}"), list);
                }
            }
        }
    }
}

impl Scenario {
    /// Content hash of the scenario: `sha256:` and the hex SHA-256 of its
    /// canonical JSON (the file schema, compact, keys in schema order)
    /// without `description` and `paper`, which do not change the mission.
    /// Formatting, key order, a byte-order mark or comments in `paper` do
    /// not change it; any mission number does. Solution files written by
    /// ctp store it as `scenario_sha256`, and `ctp check` compares it.
    pub fn content_hash(&self) -> String {
        let mut s = self.clone();
        s.description = None;
        s.paper = None;
        // non-finite numbers cannot be serialised; hash their debug form
        let text = serde_json::to_string(&s).unwrap_or_else(|_| format!("{s:?}"));
        fingerprint(text.as_bytes())
    }
}

/// The project's one fingerprint of bytes: `sha256:` and the hex SHA-256
/// of `data` (scenario content hashes, solution files' parents, suite runs,
/// the single-NLP mode's NLP).
pub fn fingerprint(data: &[u8]) -> String {
    format!("sha256:{}", sha256_hex(data))
}

/// SHA-256 (FIPS 180-4, the `sha2` crate) of `data` as lowercase hex.
pub fn sha256_hex(data: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(data)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[cfg(test)]
mod hash_tests {
    use super::sha256_hex;

    #[test]
    fn sha256_test_vectors() {
        assert_eq!(
            sha256_hex(b""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(
            sha256_hex(b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"
        );
    }
}
