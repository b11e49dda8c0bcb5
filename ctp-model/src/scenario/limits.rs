//! Documented upper bounds on the sizes of a scenario (`scenarios/README.md`,
//! "Limits"). Larger sizes are refused before anything is built, with the
//! memory the NLP would need.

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
