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

mod consistency;
mod error;
mod hash;
mod json;
pub mod limits;
mod schema;
mod size;

pub(crate) use error::{json_error, json_message, strip_bom};
pub use error::{Num, ScenarioError};
pub use hash::{fingerprint, sha256_hex};
pub use size::{estimated_nlp_bytes, human_bytes};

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

impl Scenario {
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
