//! The flown trajectories judged against the mission's rows (MODEL.md,
//! "Constraints"), on every integration step: the area, Table 1's state
//! limits (h, v, gamma; v and gamma air-relative), every threat (eq 4) and
//! no-fly zone (eq 5) — a pop-up one from the time it appears — and the
//! separation of every pair (eq 7) at the common step times while both
//! fly. A row's margin is its distance to the bound in SI units (m, m/s,
//! degrees); a margin below minus the check's tolerance (1e-5 in the
//! scaled units of MODEL.md: 1 cm, 1 mm/s, 1e-5 rad) is a violation.
//!
//! At release, the bomb's impact point comes from the flown state (ground
//! velocity: airspeed plus wind) by the vacuum drop of MODEL.md, and the
//! miss distance is its horizontal distance to the target.

use ctp_model::mission::Mission;
use serde::{Deserialize, Serialize};

/// The smallest margin of one row over the flight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RowMargin {
    /// Row, e.g. `UCAV1.h_min`, `UCAV2.threat[TH1]`, `UCAV1-UCAV2.separation`.
    pub row: String,
    /// Smallest distance to the bound (negative: violated).
    pub margin: f64,
    /// `m`, `m/s` or `deg`.
    pub unit: String,
    /// The tolerance of the row, in its unit.
    pub tolerance: f64,
    /// When, s.
    pub t_s: f64,
}

/// The verdict on the flown trajectories.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FlownCheck {
    /// Every row's smallest margin, in row order.
    pub margins: Vec<RowMargin>,
    /// The rows with a margin below minus their tolerance, worst first.
    pub violations: Vec<RowMargin>,
    /// Smallest pairwise separation flown, m (`None` with one aircraft).
    pub min_separation_m: Option<f64>,
    /// No row is violated.
    pub holds: bool,
}

/// A pop-up obstacle: active from `from_s` on.
#[derive(Clone, Debug)]
pub enum PopUp {
    /// Hemisphere `center`, `radius`.
    Threat(String, [f64; 3], f64),
    /// Cylinder `center`, `radius`.
    Zone(String, [f64; 2], f64),
}

enum Kind {
    Lower(usize, f64),
    Upper(usize, f64),
    Ball([f64; 3], f64, f64),
    Cylinder([f64; 2], f64, f64),
}

struct Row {
    name: String,
    unit: &'static str,
    kind: Kind,
    min: f64,
    t: f64,
}

/// Accumulates the smallest margins as the flight is integrated.
pub struct Monitor {
    rows: Vec<Vec<Row>>,
    pairs: Vec<(usize, usize, Row)>,
    /// The check's tolerance, scaled units.
    tol: f64,
}

/// Index of a monitored quantity in [`Monitor::observe`]'s vector:
/// x, y, h, v, gamma (deg).
const X: usize = 0;
const Y: usize = 1;
const H: usize = 2;
const V: usize = 3;
const GAMMA: usize = 4;

/// The tolerance of a row in `unit` for the check's scaled tolerance.
fn tolerance(tol: f64, unit: &str) -> f64 {
    match unit {
        "m" => tol * ctp_model::scaling::KM,
        "m/s" => tol * ctp_model::scaling::SPEED,
        _ => tol.to_degrees(),
    }
}

fn row(name: String, unit: &'static str, kind: Kind) -> Row {
    Row {
        name,
        unit,
        kind,
        min: f64::INFINITY,
        t: 0.0,
    }
}

impl Monitor {
    /// The rows of `mission`'s vehicles, with the pop-up obstacles
    /// `(from_s, obstacle)`.
    pub fn new(mission: &Mission, popups: &[(f64, PopUp)]) -> Monitor {
        let l = &mission.limits;
        let deg = 180.0 / std::f64::consts::PI;
        let mut rows = Vec::new();
        for v in &mission.vehicles {
            let n = &v.name;
            let mut r = vec![
                row(
                    format!("{n}.x_min"),
                    "m",
                    Kind::Lower(X, mission.area[0][0]),
                ),
                row(
                    format!("{n}.x_max"),
                    "m",
                    Kind::Upper(X, mission.area[0][1]),
                ),
                row(
                    format!("{n}.y_min"),
                    "m",
                    Kind::Lower(Y, mission.area[1][0]),
                ),
                row(
                    format!("{n}.y_max"),
                    "m",
                    Kind::Upper(Y, mission.area[1][1]),
                ),
                row(format!("{n}.h_min"), "m", Kind::Lower(H, l.h[0])),
                row(format!("{n}.h_max"), "m", Kind::Upper(H, l.h[1])),
                row(format!("{n}.v_min"), "m/s", Kind::Lower(V, l.v[0])),
                row(format!("{n}.v_max"), "m/s", Kind::Upper(V, l.v[1])),
                row(
                    format!("{n}.gamma_min"),
                    "deg",
                    Kind::Lower(GAMMA, l.gamma[0] * deg),
                ),
                row(
                    format!("{n}.gamma_max"),
                    "deg",
                    Kind::Upper(GAMMA, l.gamma[1] * deg),
                ),
            ];
            for t in &mission.threats {
                let name = format!("{n}.threat[{}]", t.name);
                r.push(row(name, "m", Kind::Ball(t.center, t.radius, 0.0)));
            }
            for z in &mission.no_fly_zones {
                let name = format!("{n}.no_fly[{}]", z.name);
                r.push(row(name, "m", Kind::Cylinder(z.center, z.radius, 0.0)));
            }
            for (from, p) in popups {
                r.push(match p {
                    PopUp::Threat(name, c, rad) => row(
                        format!("{n}.threat[{name}]"),
                        "m",
                        Kind::Ball(*c, *rad, *from),
                    ),
                    PopUp::Zone(name, c, rad) => row(
                        format!("{n}.no_fly[{name}]"),
                        "m",
                        Kind::Cylinder(*c, *rad, *from),
                    ),
                });
            }
            rows.push(r);
        }
        let mut pairs = Vec::new();
        let vs = &mission.vehicles;
        for j in 0..vs.len() {
            for k in j + 1..vs.len() {
                let name = format!("{}-{}.separation", vs[j].name, vs[k].name);
                let r = row(name, "m", Kind::Lower(0, mission.safety_radius));
                pairs.push((j, k, r));
            }
        }
        let tol = ctp_model::verify::CheckOptions::for_mission(mission).tolerance;
        Monitor { rows, pairs, tol }
    }

    /// Aircraft `j` at time `t`: position, airspeed and gamma (rad).
    pub fn observe(&mut self, j: usize, t: f64, pos: [f64; 3], v: f64, gamma: f64) {
        let q = [pos[0], pos[1], pos[2], v, gamma.to_degrees()];
        for r in &mut self.rows[j] {
            let m = match r.kind {
                Kind::Lower(i, lo) => q[i] - lo,
                Kind::Upper(i, hi) => hi - q[i],
                Kind::Ball(c, rad, from) if t >= from => {
                    (0..3).map(|i| (pos[i] - c[i]).powi(2)).sum::<f64>().sqrt() - rad
                }
                Kind::Cylinder(c, rad, from) if t >= from => {
                    (pos[0] - c[0]).hypot(pos[1] - c[1]) - rad
                }
                _ => continue,
            };
            // NaN counts as a violation
            if m < r.min || m.is_nan() {
                r.min = if m.is_nan() { f64::NEG_INFINITY } else { m };
                r.t = t;
            }
        }
    }

    /// The positions of every aircraft at the common time `t` (`None`: not
    /// flying).
    pub fn observe_pairs(&mut self, t: f64, pos: &[Option<[f64; 3]>]) {
        for (j, k, r) in &mut self.pairs {
            let (Some(a), Some(b)) = (pos[*j], pos[*k]) else {
                continue;
            };
            let d = (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
            let Kind::Lower(_, lo) = r.kind else { continue };
            if d - lo < r.min {
                r.min = d - lo;
                r.t = t;
            }
        }
    }

    /// The verdict.
    pub fn finish(&self, safety_radius: f64) -> FlownCheck {
        let margin = |r: &Row| RowMargin {
            row: r.name.clone(),
            margin: r.min,
            unit: r.unit.to_string(),
            tolerance: tolerance(self.tol, r.unit),
            t_s: r.t,
        };
        let margins: Vec<RowMargin> = self
            .rows
            .iter()
            .flatten()
            .chain(self.pairs.iter().map(|(_, _, r)| r))
            .filter(|r| r.min.is_finite() || r.min == f64::NEG_INFINITY)
            .map(margin)
            .collect();
        let mut violations: Vec<RowMargin> = margins
            .iter()
            .filter(|m| m.margin < -m.tolerance || m.margin.is_nan())
            .cloned()
            .collect();
        violations.sort_by(|a, b| a.margin.total_cmp(&b.margin));
        let min_sep = self
            .pairs
            .iter()
            .map(|(_, _, r)| r.min)
            .filter(|m| m.is_finite())
            .fold(None, |a: Option<f64>, m| Some(a.map_or(m, |a| a.min(m))));
        FlownCheck {
            holds: violations.is_empty(),
            violations,
            margins,
            min_separation_m: min_sep.map(|m| m + safety_radius),
        }
    }
}

/// The horizontal miss distance of a vacuum drop from `pos` with ground
/// velocity `vel` on a target at `target` (`None` when the release is
/// below the target).
pub fn miss_distance(pos: [f64; 3], vel: [f64; 3], target: [f64; 3], g: f64) -> Option<f64> {
    let disc = vel[2] * vel[2] + 2.0 * g * (pos[2] - target[2]);
    if disc.is_nan() || disc < 0.0 {
        return None;
    }
    let t = (vel[2] + disc.sqrt()) / g;
    let ix = pos[0] + vel[0] * t;
    let iy = pos[1] + vel[1] * t;
    Some((ix - target[0]).hypot(iy - target[1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_level_drop_lands_at_the_designed_range() {
        // from 1000 m above the target at 200 m/s: t = sqrt(2000 / g)
        let g: f64 = 9.81;
        let t = (2.0 * 1000.0 / g).sqrt();
        let r = 200.0 * t;
        let m = miss_distance([-r, 0.0, 1000.0], [200.0, 0.0, 0.0], [0.0; 3], g).unwrap();
        assert!(m < 1e-9, "{m}");
        assert_eq!(
            miss_distance([0.0, 0.0, -5.0], [1.0, 0.0, 0.0], [0.0; 3], g),
            None
        );
    }
}
