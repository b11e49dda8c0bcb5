//! The mission in SI units, as every problem statement and term reads it.

use crate::flatness::Controls;
use crate::terms::{Radar, Weapon};

/// Table 1 limits, SI (angles in rad).
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    /// Altitude h, m.
    pub h: [f64; 2],
    /// Speed v, m/s.
    pub v: [f64; 2],
    /// Flight-path angle gamma, rad.
    pub gamma: [f64; 2],
    /// Bank angle mu, rad.
    pub mu: [f64; 2],
    /// Longitudinal load factor n_x.
    pub n_x: [f64; 2],
    /// Normal load factor n_h.
    pub n_h: [f64; 2],
}

/// A named hemispherical threat.
#[derive(Clone, Debug, PartialEq)]
pub struct Threat {
    /// Name.
    pub name: String,
    /// Centre, m.
    pub center: [f64; 3],
    /// Radius, m.
    pub radius: f64,
}

/// A named no-fly zone (vertical cylinder).
#[derive(Clone, Debug, PartialEq)]
pub struct NoFlyZone {
    /// Name.
    pub name: String,
    /// Centre (x, y), m.
    pub center: [f64; 2],
    /// Radius, m.
    pub radius: f64,
}

/// Release conditions and tolerances (section 2.1, eq 6).
#[derive(Clone, Debug, PartialEq)]
pub struct Release {
    /// Release speed v_r, m/s.
    pub speed: f64,
    /// Release flight-path angle gamma_r, rad.
    pub gamma: f64,
    /// AAR half widths (dx, dy, dh), m.
    pub half_widths: [f64; 3],
    /// |v(1) - v_r| tolerance, m/s.
    pub tol_speed: f64,
    /// |gamma(1) - gamma_r| tolerance, rad.
    pub tol_gamma: f64,
    /// Release-heading tolerance, rad.
    pub tol_heading: f64,
}

/// One aircraft.
#[derive(Clone, Debug, PartialEq)]
pub struct Vehicle {
    /// Name.
    pub name: String,
    /// Initial point, m.
    pub ip: [f64; 3],
    /// Initial speed, m/s.
    pub speed: f64,
    /// Initial flight-path angle, rad.
    pub gamma: f64,
    /// Initial heading, rad.
    pub heading: f64,
    /// Initial controls.
    pub controls: Controls,
    /// Target name.
    pub target_name: String,
    /// Target position, m.
    pub target: [f64; 3],
    /// AAR centre, m.
    pub aar_center: [f64; 3],
    /// Gamma_j = |IP - AAR centre| / v_min, s.
    pub gamma_s: f64,
}

/// Arrival-time coordination (eq 8).
#[derive(Clone, Debug, PartialEq)]
pub enum Timing {
    /// All T_j equal.
    Simultaneous,
    /// Consecutive vehicles of `order` (indices) arrive `interval` s apart
    /// (exactly when `tight`, at least otherwise).
    Sequence {
        /// Vehicle indices in arrival order.
        order: Vec<usize>,
        /// Interval, s.
        interval: f64,
        /// Exact interval.
        tight: bool,
    },
}

impl Timing {
    /// Arrival rank of each vehicle (0 = first); all 0 when simultaneous.
    pub fn ranks(&self, n: usize) -> Vec<usize> {
        match self {
            Timing::Simultaneous => vec![0; n],
            Timing::Sequence { order, .. } => {
                let mut r = vec![0; n];
                for (k, &j) in order.iter().enumerate() {
                    r[j] = k;
                }
                r
            }
        }
    }
}

/// Discretization of Problem 4.
#[derive(Clone, Debug, PartialEq)]
pub struct Discretization {
    /// Control points per vehicle, m.
    pub control_points: usize,
    /// Collocation intervals N_c.
    pub collocation_intervals: usize,
    /// Coarse-to-fine grids.
    pub multiresolution: Vec<usize>,
}

/// The whole mission, SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct Mission {
    /// Scenario name.
    pub name: String,
    /// Gravity, m/s^2.
    pub g: f64,
    /// Area: x range and y range, m.
    pub area: [[f64; 2]; 2],
    /// Table 1.
    pub limits: Limits,
    /// Weights (time, radar, damage).
    pub weights: [f64; 3],
    /// Safety radius d_safe, m.
    pub safety_radius: f64,
    /// Threats.
    pub threats: Vec<Threat>,
    /// No-fly zones.
    pub no_fly_zones: Vec<NoFlyZone>,
    /// Radars (name, model).
    pub radars: Vec<(String, Radar)>,
    /// Release conditions.
    pub release: Release,
    /// Weapon model; its `target` is set per vehicle.
    pub weapon: Weapon,
    /// Vehicles.
    pub vehicles: Vec<Vehicle>,
    /// Timing.
    pub timing: Timing,
    /// Discretization.
    pub discretization: Discretization,
}

impl Mission {
    /// The radar models alone.
    pub fn radar_models(&self) -> Vec<Radar> {
        self.radars.iter().map(|(_, r)| *r).collect()
    }
    /// The weapon model aimed at vehicle `j`'s target.
    pub fn weapon_for(&self, j: usize) -> Weapon {
        Weapon {
            target: self.vehicles[j].target,
            ..self.weapon.clone()
        }
    }
}

impl Mission {
    /// The mission of a (validated) scenario, in SI units.
    pub fn from_scenario(s: &crate::scenario::Scenario) -> Self {
        use crate::scenario as sc;
        let l = &s.limits;
        let w = &s.weapon;
        let vehicles = s
            .vehicles
            .iter()
            .enumerate()
            .map(|(j, v)| Vehicle {
                name: v.name.clone(),
                ip: v.initial_position,
                speed: v.initial_speed,
                gamma: v.initial_gamma_rad(),
                heading: v.initial_heading_rad(),
                controls: Controls::from_mu(
                    v.initial_controls.mu_rad(),
                    v.initial_controls.n_x,
                    v.initial_controls.n_h,
                ),
                target_name: v.target.clone(),
                target: s.target_of(j).position,
                aar_center: s.aar_center(j),
                gamma_s: s.gamma(j),
            })
            .collect();
        let timing = match &s.timing {
            sc::Timing::Simultaneous => Timing::Simultaneous,
            sc::Timing::Sequence {
                interval_s, tight, ..
            } => Timing::Sequence {
                order: s.arrival_order(),
                interval: *interval_s,
                tight: *tight,
            },
        };
        Mission {
            name: s.name.clone(),
            g: s.gravity,
            area: [s.area.x, s.area.y],
            limits: Limits {
                h: l.h,
                v: l.v,
                gamma: l.gamma_rad(),
                mu: l.mu_rad(),
                n_x: l.n_x,
                n_h: l.n_h,
            },
            weights: [s.weights.time, s.weights.radar, s.weights.damage],
            safety_radius: s.safety_radius,
            threats: s
                .threats
                .iter()
                .map(|t| Threat {
                    name: t.name.clone(),
                    center: t.center,
                    radius: t.radius,
                })
                .collect(),
            no_fly_zones: s
                .no_fly_zones
                .iter()
                .map(|z| NoFlyZone {
                    name: z.name.clone(),
                    center: z.center,
                    radius: z.radius,
                })
                .collect(),
            radars: s
                .radars
                .iter()
                .map(|r| {
                    (
                        r.name.clone(),
                        Radar {
                            position: r.position,
                            c1: r.c1,
                            c2: r.c2,
                            rcs: r.rcs,
                        },
                    )
                })
                .collect(),
            release: Release {
                speed: w.release_speed,
                gamma: w.release_gamma_rad(),
                half_widths: w.aar_half_widths,
                tol_speed: w.terminal_tolerance.speed,
                tol_gamma: w.terminal_tolerance.gamma_rad(),
                tol_heading: w.terminal_tolerance.heading_rad(),
            },
            weapon: Weapon {
                target: [0.0; 3],
                sigma: w.release_sigma.as_si_array(),
                samples: w
                    .samples
                    .iter()
                    .map(|r| std::array::from_fn(|k| r[k]))
                    .collect(),
                lethal_radius: w.lethal_radius,
            },
            vehicles,
            timing,
            discretization: Discretization {
                control_points: s.discretization.control_points,
                collocation_intervals: s.discretization.collocation_intervals,
                multiresolution: s.discretization.multiresolution.clone(),
            },
        }
    }
}
