//! `ctp generate`: synthetic scenarios with N vehicles for scaling studies.
//!
//! The limits, weights, weapon model, radar model, release samples and
//! discretization are those of `scenarios/scenario1.json` (embedded at
//! compile time). What changes with N:
//!
//! * the area is `15 km * max(N, 2)` wide and 40 km deep, so the density of
//!   vehicles, threats, no-fly zones and radars stays that of scenario 1;
//! * vehicle j starts on the south edge at `x = (j + 1/2) * width / N`,
//!   `y = 2 km`, heading north at 2 km altitude;
//! * its target lies 32-38 km north, within 2 km east or west of its start
//!   column, attacked on a heading of 75-105 degrees (roughly north);
//! * `round(1.5 N)` threats, no-fly zones and radars each are placed by a
//!   seeded PRNG (the `rand` crate's Xoshiro256++, seeded by the seed). A threat or
//!   no-fly zone is rejected if its edge comes within [`CLEARANCE_M`] of
//!   any IP, AAR centre or target, or within [`GAP_M`] of another obstacle
//!   (so a way between them always exists); after 200 rejected draws an
//!   obstacle is left out;
//! * the arrival is simultaneous.
//!
//! The `crossing` layout ([`Layout::Crossing`]) makes the aircraft
//! interact: the area is [`CROSSING_WIDTH_PER_VEHICLE_M`] per vehicle
//! wide, the aircraft start spread along the south edge heading for their
//! AAR centres, and their targets are clustered around the middle of the
//! north side, [`CLUSTER_SPACING_M`] apart, in reversed order (the
//! westernmost aircraft attacks the easternmost target), so every path
//! crosses every other; the arrival is simultaneous or in sequence
//! ([`Arrival::Sequence`]: shortest straight path first, at least
//! [`SEQUENCE_INTERVAL_S`] apart). Obstacles and radars are drawn as for
//! the lanes.
//!
//! The result passes [`Scenario::validate`] and the same `(N, seed)` always
//! gives the same bytes (coordinates are whole metres, angles tenths of a
//! degree).

use crate::CtpError;
use ctp_model::scenario::{Area, NoFlyZone, Radar, Scenario, Target, Threat, Timing, Vehicle};

/// The template: limits, weights, weapon, radar model, samples.
const TEMPLATE: &str = include_str!("../../scenarios/scenario1.json");

/// Width of the area per vehicle, m.
pub const WIDTH_PER_VEHICLE_M: f64 = 15_000.0;
/// Depth of the area, m.
pub const DEPTH_M: f64 = 40_000.0;
/// Smallest distance between an obstacle's edge and any IP, AAR centre or
/// target, m.
pub const CLEARANCE_M: f64 = 3_000.0;
/// Smallest gap between the edges of two obstacles, m.
pub const GAP_M: f64 = 2_000.0;
/// Largest number of vehicles accepted.
pub const MAX_VEHICLES: usize = 64;

/// Width of the area per vehicle in the crossing layout, m.
pub const CROSSING_WIDTH_PER_VEHICLE_M: f64 = 6_000.0;
/// Spacing of the clustered targets of the crossing layout, m.
pub const CLUSTER_SPACING_M: f64 = 1_500.0;
/// Smallest interval between arrivals of a generated sequence, s.
pub const SEQUENCE_INTERVAL_S: f64 = 10.0;

/// Where the aircraft and their targets are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// One lane per aircraft, from the south edge to a target north of it.
    #[default]
    Lanes,
    /// Aircraft spread along the south edge, targets clustered in the
    /// north in reversed order: every path crosses every other.
    Crossing,
}

impl std::str::FromStr for Layout {
    type Err = CtpError;
    fn from_str(s: &str) -> Result<Self, CtpError> {
        match s {
            "lanes" => Ok(Layout::Lanes),
            "crossing" => Ok(Layout::Crossing),
            _ => Err(CtpError::Usage(format!(
                "unknown layout `{s}` (lanes or crossing)"
            ))),
        }
    }
}

/// The timing of a generated scenario.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arrival {
    /// Every aircraft at the same time.
    #[default]
    Simultaneous,
    /// One after another, shortest straight path first, at least
    /// [`SEQUENCE_INTERVAL_S`] apart.
    Sequence,
}

impl std::str::FromStr for Arrival {
    type Err = CtpError;
    fn from_str(s: &str) -> Result<Self, CtpError> {
        match s {
            "simultaneous" => Ok(Arrival::Simultaneous),
            "sequence" => Ok(Arrival::Sequence),
            _ => Err(CtpError::Usage(format!(
                "unknown arrival `{s}` (simultaneous or sequence)"
            ))),
        }
    }
}

/// What [`generate_with`] makes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Generate {
    /// Number of vehicles (1 to [`MAX_VEHICLES`]).
    pub vehicles: usize,
    /// PRNG seed.
    pub seed: u64,
    /// Layout.
    pub layout: Layout,
    /// Timing.
    pub arrival: Arrival,
}

/// The generator's draws: the workspace's seeded PRNG
/// (`rand::rngs::Xoshiro256PlusPlus` seeded by `seed_from_u64`, the one the
/// tests use), uniform in half-open ranges.
#[derive(Clone, Debug)]
pub struct Draws(rand::rngs::Xoshiro256PlusPlus);

impl Draws {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Self(rand::SeedableRng::seed_from_u64(seed))
    }
    /// Uniform in `[lo, hi)` (`lo < hi`).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        rand::RngExt::random_range(&mut self.0, lo..hi)
    }
}

fn round_m(v: f64) -> f64 {
    v.round()
}

fn round_deg(v: f64) -> f64 {
    (v * 10.0).round() / 10.0
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// A scenario with `vehicles` UCAVs generated from `seed` (lanes,
/// simultaneous arrival).
pub fn generate(vehicles: usize, seed: u64) -> Result<Scenario, CtpError> {
    generate_with(&Generate {
        vehicles,
        seed,
        layout: Layout::Lanes,
        arrival: Arrival::Simultaneous,
    })
}

/// The command line that makes `g`.
fn command_line(g: &Generate) -> String {
    let mut c = format!("ctp generate --vehicles {} --seed {}", g.vehicles, g.seed);
    if g.layout == Layout::Crossing {
        c += " --layout crossing";
    }
    if g.arrival == Arrival::Sequence {
        c += " --arrival sequence";
    }
    c
}

/// A generated scenario ([`Generate`]).
pub fn generate_with(g: &Generate) -> Result<Scenario, CtpError> {
    let (n, seed) = (g.vehicles, g.seed);
    if n == 0 || n > MAX_VEHICLES {
        return Err(CtpError::Usage(format!(
            "--vehicles {n}: must be between 1 and {MAX_VEHICLES}"
        )));
    }
    let mut sc = Scenario::from_json_str(TEMPLATE)?;
    let mut rng = Draws::new(seed);
    let per = match g.layout {
        Layout::Lanes => WIDTH_PER_VEHICLE_M,
        Layout::Crossing => CROSSING_WIDTH_PER_VEHICLE_M,
    };
    let width = per * n.max(2) as f64;
    name_and_describe(&mut sc, g);
    sc.paper = None;
    sc.area = Area {
        x: [0.0, width],
        y: [0.0, DEPTH_M],
    };
    place_vehicles(&mut sc, g, &mut rng, width);
    sc.timing = arrival_timing(&sc, g);
    place_obstacles(&mut sc, &mut rng, width);
    sc.validate()?;
    Ok(sc)
}

/// The generated scenario's name and description, from `g`.
fn name_and_describe(sc: &mut Scenario, g: &Generate) {
    let (n, seed) = (g.vehicles, g.seed);
    sc.name = match (g.layout, g.arrival) {
        (Layout::Lanes, Arrival::Simultaneous) => format!("generated-n{n}-s{seed}"),
        (Layout::Lanes, Arrival::Sequence) => format!("generated-sequence-n{n}-s{seed}"),
        (Layout::Crossing, Arrival::Simultaneous) => format!("generated-crossing-n{n}-s{seed}"),
        (Layout::Crossing, Arrival::Sequence) => {
            format!("generated-crossing-sequence-n{n}-s{seed}")
        }
    };
    let what = match g.layout {
        Layout::Lanes => format!("{n} UCAV(s) from the south edge to targets in the north"),
        Layout::Crossing => format!(
            "{n} UCAV(s) spread along the south edge attacking targets clustered in the north in reversed order (every path crosses every other)"
        ),
    };
    let when = match g.arrival {
        Arrival::Simultaneous => "simultaneous arrival".to_string(),
        Arrival::Sequence => format!(
            "arrival in sequence, shortest path first, at least {SEQUENCE_INTERVAL_S} s apart"
        ),
    };
    sc.description = Some(format!(
        "Generated by `{}`: {what}, {when}; limits, weapon and radar model of scenario 1",
        command_line(g)
    ));
}

/// The vehicles and their targets: vehicle `j` starts in the middle of
/// its column of the south edge; its target is drawn near its column
/// (lanes) or in the northern cluster in reversed order (crossing).
fn place_vehicles(sc: &mut Scenario, g: &Generate, rng: &mut Draws, width: f64) {
    let n = g.vehicles;
    let column = width / n as f64;
    let proto = sc.vehicles[0].clone();
    sc.vehicles.clear();
    sc.targets.clear();
    for j in 0..n {
        let cx = (j as f64 + 0.5) * column;
        let (tx, ty, heading) = match g.layout {
            Layout::Lanes => (
                round_m(cx + rng.range(-2_000.0, 2_000.0)),
                round_m(rng.range(32_000.0, 38_000.0)),
                round_deg(rng.range(75.0, 105.0)),
            ),
            Layout::Crossing => {
                // reversed: vehicle j attacks the cluster's (n-1-j)-th target
                let slot = (n - 1 - j) as f64 - 0.5 * (n - 1) as f64;
                (
                    round_m(0.5 * width + slot * CLUSTER_SPACING_M + rng.range(-200.0, 200.0)),
                    round_m(rng.range(33_000.0, 35_000.0)),
                    round_deg(rng.range(85.0, 95.0)),
                )
            }
        };
        sc.targets.push(Target {
            name: format!("T{}", j + 1),
            position: [tx, ty, 0.0],
        });
        sc.vehicles.push(Vehicle {
            name: format!("UCAV{}", j + 1),
            initial_position: [round_m(cx), 2_000.0, 2_000.0],
            target: format!("T{}", j + 1),
            attack_heading_deg: heading,
            ..proto.clone()
        });
    }
    if g.layout == Layout::Crossing {
        // each aircraft starts heading for its AAR centre
        for j in 0..n {
            let a = sc.aar_center(j);
            let p = sc.vehicles[j].initial_position;
            let psi = (a[1] - p[1]).atan2(a[0] - p[0]).to_degrees();
            sc.vehicles[j].initial_heading_deg = round_deg(psi);
        }
    }
}

/// The timing condition of `g.arrival` (in sequence: shortest path to
/// the AAR centre first).
fn arrival_timing(sc: &Scenario, g: &Generate) -> Timing {
    let n = g.vehicles;
    match g.arrival {
        Arrival::Simultaneous => Timing::Simultaneous,
        Arrival::Sequence => {
            let mut order: Vec<(f64, usize)> = (0..n)
                .map(|j| {
                    let a = sc.aar_center(j);
                    let p = sc.vehicles[j].initial_position;
                    (dist2([a[0], a[1]], [p[0], p[1]]), j)
                })
                .collect();
            order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            Timing::Sequence {
                order: order
                    .iter()
                    .map(|&(_, j)| sc.vehicles[j].name.clone())
                    .collect(),
                interval_s: SEQUENCE_INTERVAL_S,
                tight: false,
            }
        }
    }
}

/// `1.5 n` threats, no-fly zones and radars drawn clear of the starts,
/// the AAR centres, the targets and each other.
fn place_obstacles(sc: &mut Scenario, rng: &mut Draws, width: f64) {
    let n = sc.vehicles.len();
    // Points every obstacle keeps clear of (horizontal, m).
    let mut keep: Vec<[f64; 2]> = Vec::new();
    for (j, v) in sc.vehicles.iter().enumerate() {
        let a = sc.aar_center(j);
        let t = sc.target_of(j).position;
        keep.push([v.initial_position[0], v.initial_position[1]]);
        keep.push([a[0], a[1]]);
        keep.push([t[0], t[1]]);
    }
    let count = (1.5 * n as f64).round() as usize;
    let mut placed: Vec<([f64; 2], f64)> = Vec::new();
    let mut draw = |rng: &mut Draws, r_lo: f64, r_hi: f64| -> Option<([f64; 2], f64)> {
        for _ in 0..200 {
            let r = round_m(rng.range(r_lo, r_hi));
            let c = [
                round_m(rng.range(r, width - r)),
                round_m(rng.range(6_000.0, 30_000.0)),
            ];
            let clear = keep.iter().all(|&p| dist2(c, p) >= r + CLEARANCE_M)
                && placed.iter().all(|&(q, rq)| dist2(c, q) >= r + rq + GAP_M);
            if clear {
                placed.push((c, r));
                return Some((c, r));
            }
        }
        None
    };
    sc.threats.clear();
    sc.no_fly_zones.clear();
    for i in 0..count {
        if let Some((c, r)) = draw(rng, 2_500.0, 4_000.0) {
            sc.threats.push(Threat {
                name: format!("TH{}", i + 1),
                center: [c[0], c[1], 0.0],
                radius: r,
            });
        }
        if let Some((c, r)) = draw(rng, 2_000.0, 3_000.0) {
            sc.no_fly_zones.push(NoFlyZone {
                name: format!("NF{}", i + 1),
                center: c,
                radius: r,
            });
        }
    }
    let radar = sc.radars[0].clone();
    sc.radars = (0..count)
        .map(|i| Radar {
            name: format!("RD{}", i + 1),
            position: [
                round_m(rng.range(0.0, width)),
                round_m(rng.range(8_000.0, DEPTH_M)),
                0.0,
            ],
            ..radar.clone()
        })
        .collect();
}

/// [`generate`] as the bytes `ctp generate` writes (pretty JSON, newline).
pub fn generate_json(vehicles: usize, seed: u64) -> Result<String, CtpError> {
    let sc = generate(vehicles, seed)?;
    Ok(sc.to_json_string()? + "\n")
}

/// [`generate_with`] as the bytes `ctp generate` writes.
pub fn generate_json_with(g: &Generate) -> Result<String, CtpError> {
    Ok(generate_with(g)?.to_json_string()? + "\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_deterministic_and_in_range() {
        let mut a = Draws::new(7);
        let mut b = Draws::new(7);
        for _ in 0..1000 {
            let u = a.range(-2.0, 3.0);
            assert_eq!(u, b.range(-2.0, 3.0));
            assert!((-2.0..3.0).contains(&u));
        }
        assert_ne!(Draws::new(1).range(0.0, 1.0), Draws::new(2).range(0.0, 1.0));
    }

    #[test]
    fn obstacles_keep_clear_of_ips_aars_and_targets() {
        for n in [1, 2, 5, 16] {
            for seed in 0..5 {
                let sc = generate(n, seed).unwrap();
                assert_eq!(sc.vehicles.len(), n);
                assert!(
                    !sc.threats.is_empty(),
                    "n {n} seed {seed}: no threat placed"
                );
                let mut keep = Vec::new();
                for j in 0..n {
                    let ip = sc.vehicles[j].initial_position;
                    let a = sc.aar_center(j);
                    let t = sc.target_of(j).position;
                    keep.extend([[ip[0], ip[1]], [a[0], a[1]], [t[0], t[1]]]);
                    assert!(a[1] > ip[1] + 20_000.0, "AAR north of the IP");
                }
                let obstacles = sc
                    .threats
                    .iter()
                    .map(|t| ([t.center[0], t.center[1]], t.radius))
                    .chain(sc.no_fly_zones.iter().map(|z| (z.center, z.radius)));
                for (c, r) in obstacles {
                    for &p in &keep {
                        assert!(dist2(c, p) >= r + CLEARANCE_M - 1e-9);
                    }
                }
            }
        }
    }

    #[test]
    fn crossing_paths_cross_and_targets_are_clustered_in_reversed_order() {
        for arrival in [Arrival::Simultaneous, Arrival::Sequence] {
            let g = Generate {
                vehicles: 4,
                seed: 3,
                layout: Layout::Crossing,
                arrival,
            };
            let sc = generate_with(&g).unwrap();
            assert_eq!(
                generate_json_with(&g).unwrap(),
                generate_json_with(&g).unwrap()
            );
            let xs: Vec<(f64, f64)> = (0..4)
                .map(|j| {
                    (
                        sc.vehicles[j].initial_position[0],
                        sc.target_of(j).position[0],
                    )
                })
                .collect();
            for w in xs.windows(2) {
                // starts west to east, targets east to west, within the cluster
                assert!(w[0].0 < w[1].0 && w[0].1 > w[1].1, "{xs:?}");
                assert!((w[0].1 - w[1].1).abs() < 2.0 * CLUSTER_SPACING_M);
            }
            match (&sc.timing, arrival) {
                (Timing::Simultaneous, Arrival::Simultaneous) => {}
                (Timing::Sequence { order, tight, .. }, Arrival::Sequence) => {
                    assert_eq!(order.len(), 4);
                    assert!(!tight);
                }
                (t, a) => panic!("{a:?} gave {t:?}"),
            }
        }
        assert!(matches!(
            "diagonal".parse::<Layout>(),
            Err(CtpError::Usage(_))
        ));
    }

    #[test]
    fn bad_vehicle_counts_are_usage_errors() {
        assert!(matches!(generate(0, 1), Err(CtpError::Usage(_))));
        assert!(matches!(
            generate(MAX_VEHICLES + 1, 1),
            Err(CtpError::Usage(_))
        ));
    }
}
